"""Humanoid coordinates back to a :class:`Motion` on the humanoid's own skeleton (for BVH export).

Each body becomes a joint named by its role's export name (``Hips``, ``LeftUpLeg``, …); its local
rotation is the product of its hinge rotations, and its rest offset is the body's position in its parent,
so the exported skeleton's forward kinematics reproduce MuJoCo's body positions exactly.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import BODIES, JOINTS
from simglove.motion.motion import Motion
from simglove.motion.rotations import axis_angle_quat, quat_mul
from simglove.motion.skeleton import Skeleton

#: Export joint name of each canonical body (CMU/Mixamo style).
BODY_EXPORT_NAMES = {
    "pelvis": "Hips", "torso": "Spine", "head": "Head",
    **{
        f"{s}_{b}": f"{s.capitalize()}{n}"
        for s in ("left", "right")
        for b, n in (("thigh", "UpLeg"), ("shin", "Leg"), ("foot", "Foot"), ("toes", "ToeBase"),
                     ("upper_arm", "Arm"), ("forearm", "ForeArm"))
    },
}

_ROT = ("Zrotation", "Yrotation", "Xrotation")


#: Length (m) of the exported hands: the humanoid has none, but BVH tools (and simglove's own reader)
#: expect a wrist joint, so each forearm ends in a rigid ``LeftHand`` / ``RightHand`` at its wrist site.
HAND_LENGTH_M = 0.08


@lru_cache(maxsize=8)
def _skeleton(h: Humanoid) -> Skeleton:
    m = h.model
    names = [BODY_EXPORT_NAMES[b] for b, _ in BODIES]
    index = {b: i for i, (b, _) in enumerate(BODIES)}
    parents = [index[p] if p is not None else -1 for _, p in BODIES]
    offsets = [np.array(m.body(b).pos) for b, _ in BODIES]
    offsets[0] = np.zeros(3)
    ends_p, ends_o = [], []
    for site, body in (("head_top", "head"), ("left_toe_tip", "left_toes"), ("right_toe_tip", "right_toes")):
        ends_p.append(index[body])
        ends_o.append(m.site(site).pos)
    for side in ("left", "right"):  # hand joints at the wrists (no rotation of their own)
        wrist = np.array(m.site(f"{side}_wrist").pos)
        names.append(f"{side.capitalize()}Hand")
        parents.append(index[f"{side}_forearm"])
        offsets.append(wrist)
        ends_p.append(len(names) - 1)
        ends_o.append(HAND_LENGTH_M * wrist / max(float(np.linalg.norm(wrist)), 1e-9))
    chans = [("Xposition", "Yposition", "Zposition", *_ROT)] + [_ROT] * (len(names) - 1)
    return Skeleton(tuple(names), np.array(parents), np.array(offsets), tuple(chans), np.array(ends_p),
                    np.array(ends_o))


def qpos_to_motion(h: Humanoid, qpos: NDArray[np.float64], fps: float, name: str = "") -> Motion:
    """A :class:`Motion` on the humanoid's skeleton from ``(T, nq)`` coordinates."""
    skel = _skeleton(h)
    T = qpos.shape[0]
    rot = np.zeros((T, skel.n_joints, 4))
    rot[..., 0] = 1.0
    rot[:, 0] = qpos[:, 3:7]
    body_index = {b: i for i, (b, _) in enumerate(BODIES)}
    for i, js in enumerate(JOINTS):
        k = body_index[js.body]
        rot[:, k] = quat_mul(rot[:, k], axis_angle_quat(np.array(js.axis), qpos[:, h.hinge_qpos[i]]))
    root = qpos[:, 0:3]
    return Motion(skeleton=skel, fps=fps, root_pos=root, rotations=rot, name=name)
