"""Body dimensions measured from a clip's skeleton, in the canonical frame (x forward, y left, z up).

Limbs hang straight at the humanoid's zero configuration, so only their lengths matter; the trunk keeps the
clip's rest-pose offsets (hip width, shoulder width, spine proportions) rotated into the canonical frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.body.anthropometry import HEIGHT_FRACTION
from simglove.canonical import SIDES
from simglove.errors import SkeletonError
from simglove.motion.skeleton import Skeleton

Vec = NDArray[np.float64]


def rest_frame(left: Vec) -> NDArray[np.float64]:
    """Rotation whose columns are forward, left, up for a body whose left is ``left`` (Z up)."""
    lv = np.array([left[0], left[1], 0.0])
    n = np.linalg.norm(lv)
    if n < 1e-9:
        raise SkeletonError("cannot tell left from right: the hips are not side by side")
    lv /= n
    up = np.array([0.0, 0.0, 1.0])
    fwd = np.cross(lv, up)
    return np.column_stack([fwd, lv, up])


@dataclass(frozen=True, eq=False)
class BodyDims:
    """Segment geometry of one humanoid (metres, canonical frame).

    Attributes:
        height: standing height (floor to head top).
        rest_rotation: ``(3, 3)`` skeleton-rest → world (columns forward, left, up of the clip).
        hip, shoulder: per side, joint centre relative to its parent body origin (pelvis, torso).
        lumbar: lumbar joint relative to the pelvis origin; ``neck``: neck joint relative to lumbar;
        chest: top of the torso capsule relative to lumbar; ``head_top``: relative to the neck joint.
        thigh, shin, upper_arm, forearm, hand: per side lengths.
        toe: per side, toe joint relative to the ankle (foot frame at zero configuration).
        toe_tip: per side, toe tip relative to the toe joint.
        ankle_height: ankle above the sole.
    """

    height: float
    rest_rotation: NDArray[np.float64]
    hip: dict[str, Vec]
    lumbar: Vec
    chest: Vec
    neck: Vec
    head_top: Vec
    shoulder: dict[str, Vec]
    thigh: dict[str, float]
    shin: dict[str, float]
    upper_arm: dict[str, float]
    forearm: dict[str, float]
    hand: dict[str, float]
    toe: dict[str, Vec]
    toe_tip: dict[str, Vec]
    ankle_height: float

    def __post_init__(self) -> None:
        lengths = [self.height, *self.thigh.values(), *self.shin.values(), *self.upper_arm.values()]
        lengths += [*self.forearm.values()]
        if not all(np.isfinite(v) and v > 0.01 for v in lengths):
            raise SkeletonError(f"degenerate body: a segment is shorter than 1 cm ({lengths})")

    def radius(self, key: str) -> float:
        """Capsule radius for ``key`` in :data:`HEIGHT_FRACTION` (m)."""
        return HEIGHT_FRACTION[key] * self.height


def _end_site_of(skel: Skeleton, joint: int) -> Vec | None:
    hits = np.flatnonzero(skel.end_site_parents == joint)
    return None if hits.size == 0 else skel.end_site_offsets[hits[0]]


def _tip(skel: Skeleton, rest: NDArray[np.float64], joint: int, min_len: float = 0.02) -> Vec | None:
    """Rest position of the segment tip below ``joint``: its End Site, else its first child, walking
    down through zero-length joints (CMU's ``LeftFingerBase``) until the tip is ``min_len`` away."""
    j = joint
    while True:
        es = _end_site_of(skel, j)
        if es is not None and np.linalg.norm(rest[j] + es - rest[joint]) > min_len:
            return rest[j] + es
        kids = skel.children(j)
        if not kids:
            return rest[j] + es if es is not None and np.linalg.norm(es) > 1e-6 else None
        if np.linalg.norm(rest[kids[0]] - rest[joint]) > min_len:
            return rest[kids[0]]
        j = kids[0]


def dims_from_skeleton(skel: Skeleton, roles: dict[str, int]) -> BodyDims:
    """Measure a :class:`BodyDims` from a skeleton's rest pose and its role → joint index map."""
    rest = skel.rest_positions()

    def p(role: str) -> Vec:
        return rest[roles[role]]

    R = rest_frame(p("left_hip") - p("right_hip"))

    def c(v: Vec) -> Vec:
        return R.T @ v

    head_tip = _tip(skel, rest, roles["head"])
    ankles = [p(f"{s}_ankle") for s in SIDES]
    floor = min(a[2] for a in ankles)
    toe_tips: dict[str, Vec] = {}
    toes: dict[str, Vec] = {}
    for s in SIDES:
        ankle = p(f"{s}_ankle")
        if f"{s}_toe" in roles:
            toe_j = p(f"{s}_toe")
            tip = _tip(skel, rest, roles[f"{s}_toe"])
        else:
            tip = _tip(skel, rest, roles[f"{s}_ankle"])
            toe_j = ankle + 0.7 * (tip - ankle) if tip is not None else None
        if toe_j is None or tip is None or np.linalg.norm(toe_j - ankle) < 0.02:
            raise SkeletonError(f"{s} foot: the clip gives no toe or foot end site to size the foot")
        toes[s] = c(toe_j - ankle)
        toe_tips[s] = c(tip - toe_j)
        floor = min(floor, tip[2], toe_j[2])
    top = head_tip[2] if head_tip is not None else p("head")[2] + 0.1 * (p("head")[2] - floor)
    height = float(top - floor)
    ankle_h = HEIGHT_FRACTION["ankle_height"] * height
    # Toe joint height above the sole may not be negative.
    for s in SIDES:
        toes[s][2] = max(toes[s][2], -ankle_h + 0.01)
    lumbar = p("spine_base") if "spine_base" in roles else p("pelvis")
    neck = p("neck") if "neck" in roles else 0.5 * (p("chest") + p("head"))
    head_top = (head_tip - neck) if head_tip is not None else p("head") - neck + [0, 0, 0.1]
    return BodyDims(
        height=height,
        rest_rotation=R,
        hip={s: c(p(f"{s}_hip") - p("pelvis")) for s in SIDES},
        lumbar=c(lumbar - p("pelvis")),
        chest=c(p("chest") - lumbar),
        neck=c(neck - lumbar),
        head_top=c(head_top),
        shoulder={s: c(p(f"{s}_shoulder") - lumbar) for s in SIDES},
        thigh={s: float(np.linalg.norm(p(f"{s}_knee") - p(f"{s}_hip"))) for s in SIDES},
        shin={s: float(np.linalg.norm(p(f"{s}_ankle") - p(f"{s}_knee"))) for s in SIDES},
        upper_arm={s: float(np.linalg.norm(p(f"{s}_elbow") - p(f"{s}_shoulder"))) for s in SIDES},
        forearm={s: float(np.linalg.norm(p(f"{s}_wrist") - p(f"{s}_elbow"))) for s in SIDES},
        hand={
            s: float(np.linalg.norm(t - p(f"{s}_wrist")))
            if (t := _tip(skel, rest, roles[f"{s}_wrist"])) is not None
            else 0.1 * height
            for s in SIDES
        },
        toe=toes,
        toe_tip=toe_tips,
        ankle_height=ankle_h,
    )
