"""The canonical humanoid: built from a clip's skeleton, driven by retargeted coordinates."""

from __future__ import annotations

from simglove.body.builder import Humanoid, build_humanoid
from simglove.body.dims import BodyDims, dims_from_skeleton
from simglove.body.retarget import QposTrajectory, retarget
from simglove.motion.aliases import resolve_roles
from simglove.motion.motion import Motion

__all__ = ["BodyDims", "Humanoid", "QposTrajectory", "build_humanoid", "humanoid_for", "retarget_motion"]


def humanoid_for(motion: Motion, *, mass_kg: float = 70.0) -> tuple[Humanoid, dict[str, int]]:
    """The humanoid sized for ``motion``'s skeleton and the skeleton's role → joint map."""
    roles = resolve_roles(motion.skeleton)
    return build_humanoid(dims_from_skeleton(motion.skeleton, roles), mass_kg=mass_kg), roles


def retarget_motion(motion: Motion, *, mass_kg: float = 70.0) -> tuple[Humanoid, QposTrajectory]:
    """Build the humanoid for ``motion`` and retarget the motion onto it (grounded)."""
    h, roles = humanoid_for(motion, mass_kg=mass_kg)
    return h, retarget(motion, h, roles)
