"""What a playback leaves behind: a :class:`Recording` of the humanoid's state over time.

Kinematic and physical playback fill the same record, so metrics, plots, video and BVH export treat
both alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES
from simglove.errors import ValidationError

F = NDArray[np.float64]

_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Recording:
    """A played-back trajectory. Frame ``i`` at ``t = i / fps``.

    Attributes:
        qpos: ``(T, nq)`` humanoid coordinates.
        fps: frames per second.
        xpos: ``(T, nbody, 3)`` body origins, m.
        feet: ``(T, 2, 16, 3)`` corners of the left and right foot geometry (rearfoot + toes), m.
        com: ``(T, 3)`` whole-body centre of mass, m.
        mode: ``"kinematic"`` or ``"physical"``.
        extras: per-frame logs a playback adds (e.g. ``assist_force``), each ``(T, ...)``.
    """

    qpos: F
    fps: float
    xpos: F
    feet: F
    com: F
    mode: str
    extras: dict[str, F] = field(default_factory=dict)

    def __post_init__(self) -> None:
        T = self.qpos.shape[0]
        if T == 0:
            raise ValidationError("empty recording")
        for name, a in (("xpos", self.xpos), ("feet", self.feet), ("com", self.com)):
            if a.shape[0] != T:
                raise ValidationError(f"recording: {name} has {a.shape[0]} frames, qpos has {T}")
        for name, a in self.extras.items():
            if a.shape[0] != T:
                raise ValidationError(f"recording: extra {name!r} has {a.shape[0]} frames, qpos has {T}")

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def times(self) -> F:
        return np.arange(self.n_frames) / self.fps


def foot_corners(model: mujoco.MjModel, data: mujoco.MjData, humanoid: Humanoid) -> F:
    """``(2, 16, 3)`` world corners of each foot's two boxes at ``data``'s current kinematics."""
    out = np.empty((2, 16, 3))
    for k, s in enumerate(SIDES):
        pts = []
        for g in humanoid.foot_geoms[s]:
            R = data.geom_xmat[g].reshape(3, 3)
            pts.append(data.geom_xpos[g] + (_CORNERS * model.geom_size[g]) @ R.T)
        out[k] = np.concatenate(pts)
    return out


class Recorder:
    """Collects one frame at a time from a live ``MjData`` (after kinematics have been computed)."""

    def __init__(self, humanoid: Humanoid, model: mujoco.MjModel, n_frames: int) -> None:
        self.h = humanoid
        self.m = model
        self.qpos = np.empty((n_frames, model.nq))
        self.xpos = np.empty((n_frames, model.nbody, 3))
        self.feet = np.empty((n_frames, 2, 16, 3))
        self.com = np.empty((n_frames, 3))
        self.n = 0

    def add(self, data: mujoco.MjData) -> None:
        i = self.n
        self.qpos[i] = data.qpos
        self.xpos[i] = data.xpos
        self.feet[i] = foot_corners(self.m, data, self.h)
        self.com[i] = data.subtree_com[1]
        self.n += 1

    def finish(self, fps: float, mode: str, extras: dict[str, F] | None = None) -> Recording:
        n = self.n
        ex = {k: v[:n] for k, v in (extras or {}).items()}
        return Recording(self.qpos[:n], fps, self.xpos[:n], self.feet[:n], self.com[:n], mode, ex)
