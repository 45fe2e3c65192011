"""The canonical humanoid: segment roles and the hinge joint set every clip is retargeted to.

This is a table, not code. Body frames at the zero configuration are parallel to the world: x forward,
y left, z up (the humanoid stands facing +x). Sign conventions, positive meaning:

* ``*_flex``: hip, shoulder: limb forward; knee, elbow: bend; ankle: dorsiflexion (toes up);
  toe: extension (toes up); lumbar/neck: bend forward.
* ``*_add``: toward the midline (adduction); ankle ``*_inv``: inversion (sole turns inward).
* ``*_rot``: internal rotation (toes/forearm turn toward the midline); lumbar/neck ``_rot``: turn left.
* lumbar/neck ``_lat``: bend to the left.
* ``*_ankle_inv`` turns about the oblique subtalar axis (inversion with adduction).

The mapping (:mod:`simglove.mapping`) refers to joints by these names only; :mod:`simglove.body` turns them
into MuJoCo ids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIDES = ("left", "right")
#: Gravity (m/s², MuJoCo's default, along −z): the one value every module uses.
GRAVITY = 9.81

#: Skeleton roles that naming conventions resolve to (see :mod:`simglove.motion.aliases`).
#: Required roles must be present in a clip; optional ones improve the fit when they are.
REQUIRED_ROLES = (
    "pelvis", "chest", "head",
    "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle",
    "left_shoulder", "left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist",
)
OPTIONAL_ROLES = ("spine_base", "neck", "left_toe", "right_toe", "left_collar", "right_collar")
ROLES = REQUIRED_ROLES + OPTIONAL_ROLES


@dataclass(frozen=True)
class JointSpec:
    """One hinge of the canonical humanoid.

    Attributes:
        name: canonical name, e.g. ``"left_knee"``.
        body: the MuJoCo body the hinge moves.
        axis: unit axis in the body frame (x forward, y left, z up at zero configuration).
        range_deg: (lower, upper) limit in degrees; only this table uses degrees.
        group: the gains/limits group (:mod:`simglove.sim.gains`).
    """

    name: str
    body: str
    axis: tuple[float, float, float]
    range_deg: tuple[float, float]
    group: str

    @property
    def range(self) -> tuple[float, float]:
        """(lower, upper) limit, radians."""
        return (float(np.radians(self.range_deg[0])), float(np.radians(self.range_deg[1])))


def _side(side: str) -> float:
    """+1 for left, -1 for right: mirrors axes whose sign depends on the side."""
    return 1.0 if side == "left" else -1.0


#: Subtalar axis: 42 degrees up from the sole and 23 degrees medial from the foot's long axis
#: (Inman 1976, *The Joints of the Ankle*). Rotation about it couples inversion with adduction
#: (supination), which lets the foot point where the knee's hinge plane does not.
SUBTALAR_ELEVATION_DEG = 42.0
SUBTALAR_DEVIATION_DEG = 23.0


def _subtalar(s: float) -> tuple[float, float, float]:
    """Inversion-positive subtalar axis of the left (``s`` = 1) or right (``s`` = -1) foot."""
    el, dev = np.radians(SUBTALAR_ELEVATION_DEG), np.radians(SUBTALAR_DEVIATION_DEG)
    # Pointing forward, medial and up is eversion-positive; inversion is the opposite sense.
    fwd_med_up = np.array([np.cos(el) * np.cos(dev), -s * np.cos(el) * np.sin(dev), np.sin(el)])
    a = -fwd_med_up
    return (float(a[0]), float(a[1]), float(a[2]))


def _build_table() -> tuple[JointSpec, ...]:
    j: list[JointSpec] = [
        JointSpec("lumbar_flex", "torso", (0.0, 1.0, 0.0), (-30.0, 60.0), "spine"),
        JointSpec("lumbar_lat", "torso", (-1.0, 0.0, 0.0), (-35.0, 35.0), "spine"),
        JointSpec("lumbar_rot", "torso", (0.0, 0.0, 1.0), (-45.0, 45.0), "spine"),
        JointSpec("neck_flex", "head", (0.0, 1.0, 0.0), (-50.0, 60.0), "neck"),
        JointSpec("neck_lat", "head", (-1.0, 0.0, 0.0), (-40.0, 40.0), "neck"),
        JointSpec("neck_rot", "head", (0.0, 0.0, 1.0), (-70.0, 70.0), "neck"),
    ]
    for side in SIDES:
        s = _side(side)
        j += [
            JointSpec(f"{side}_hip_flex", f"{side}_thigh", (0.0, -1.0, 0.0), (-30.0, 120.0), "hip_flex"),
            JointSpec(f"{side}_hip_add", f"{side}_thigh", (-s, 0.0, 0.0), (-45.0, 30.0), "hip_other"),
            JointSpec(f"{side}_hip_rot", f"{side}_thigh", (0.0, 0.0, -s), (-45.0, 45.0), "hip_other"),
            JointSpec(f"{side}_knee", f"{side}_shin", (0.0, 1.0, 0.0), (-5.0, 150.0), "knee"),
            JointSpec(f"{side}_ankle_flex", f"{side}_foot", (0.0, -1.0, 0.0), (-50.0, 30.0), "ankle"),
            JointSpec(f"{side}_ankle_inv", f"{side}_foot", _subtalar(s), (-30.0, 35.0), "ankle"),
            JointSpec(f"{side}_toe", f"{side}_toes", (0.0, -1.0, 0.0), (-40.0, 70.0), "toe"),
            JointSpec(
                f"{side}_shoulder_flex", f"{side}_upper_arm", (0.0, -1.0, 0.0), (-60.0, 180.0), "shoulder"
            ),
            JointSpec(
                f"{side}_shoulder_add", f"{side}_upper_arm", (-s, 0.0, 0.0), (-170.0, 45.0), "shoulder"
            ),
            JointSpec(
                f"{side}_shoulder_rot", f"{side}_upper_arm", (0.0, 0.0, -s), (-90.0, 90.0), "shoulder"
            ),
            JointSpec(f"{side}_elbow", f"{side}_forearm", (0.0, -1.0, 0.0), (-5.0, 150.0), "elbow"),
        ]
    return tuple(j)


#: Every hinge, in the order of the humanoid's qpos after the 7 free-joint coordinates.
JOINTS: tuple[JointSpec, ...] = _build_table()
JOINT_NAMES: tuple[str, ...] = tuple(js.name for js in JOINTS)
_BY_NAME = {js.name: js for js in JOINTS}

#: Bodies in kinematic-tree order with their parent (``None`` for the free-floating pelvis).
BODIES: tuple[tuple[str, str | None], ...] = (
    ("pelvis", None),
    ("torso", "pelvis"),
    ("head", "torso"),
    *(
        pair
        for side in SIDES
        for pair in (
            (f"{side}_thigh", "pelvis"),
            (f"{side}_shin", f"{side}_thigh"),
            (f"{side}_foot", f"{side}_shin"),
            (f"{side}_toes", f"{side}_foot"),
        )
    ),
    *(
        pair
        for side in SIDES
        for pair in ((f"{side}_upper_arm", "torso"), (f"{side}_forearm", f"{side}_upper_arm"))
    ),
)

#: Generalised coordinates of the humanoid: 7 for the free root (position, wxyz) plus one per hinge.
#: The qpos address of each hinge comes from the built model (:mod:`simglove.body`), not from this table.
NQ = 7 + len(JOINTS)


def joint(name: str) -> JointSpec:
    """The :class:`JointSpec` called ``name``; the error lists the valid names."""
    from simglove.errors import SkeletonError, unknown_choice

    try:
        return _BY_NAME[name]
    except KeyError:
        raise SkeletonError(unknown_choice("canonical joint", name, JOINT_NAMES)) from None


def joint_limits() -> np.ndarray:
    """``(n_hinges, 2)`` lower/upper limits in radians, in :data:`JOINT_NAMES` order."""
    return np.radians(np.array([js.range_deg for js in JOINTS], dtype=np.float64))
