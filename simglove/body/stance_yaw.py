"""A planted foot does not turn with the body above it: the hip's rotation takes the pelvis's turn.

The mapping and the wrist's heading turn the whole body, the foot on the floor with it: in the edited
zigzag each stance foot turned 29-35° (median; 43-56° at the 90th percentile) while it carried the
body, which no loaded foot does and which the simulated one, held by friction, cannot follow. Here
each foot's stance (the frames it is not swinging) holds the body's heading of :data:`AHEAD_S` after its
touch-down: the hip's rotation takes the pelvis's turn away from it, back (the foot lands turned part
of the way toward where the body goes, as in a turning step); through each swing the foot's heading
eases from its stance's to the body's. Angles in radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import JOINT_NAMES, SIDES, joint
from simglove.metrics import runs

F = NDArray[np.float64]
#: A planted foot keeps the body's heading of this long (s) after its touch-down: it lands turned part of
#: the way toward where the body goes (a turning step), and the foot lock's look-ahead
#: (:func:`~simglove.body.footlock.lookahead_frames`) stays what it was.
AHEAD_S = 0.15
#: Through a swing the foot's heading eases over this long (s) from its stance's to the body's.
EASE_S = 0.15


def pelvis_yaw(qpos: F) -> F:
    """``(T,)`` heading (rad, unwrapped) of the root quaternions (wxyz) of ``qpos (T, nq)``."""
    w, x, y, z = qpos[:, 3:7].T
    return np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def hip_turn_sign(humanoid: Humanoid, side: str) -> float:
    """The hip-rotation angle per radian of the pelvis's turn that keeps the ``side`` foot's heading
    (the hips' rotation axes point +z on one side, -z on the other)."""
    m = humanoid.model
    col = int(humanoid.hinge_qpos[JOINT_NAMES.index(f"{side}_hip_rot")])
    jid = int(np.flatnonzero(m.jnt_qposadr == col)[0])
    return -1.0 / float(m.jnt_axis[jid, 2])


def stance_turn(yaw: F, stance: NDArray[np.bool_], ahead: int, ease: int) -> F:
    """``(T,)`` the pelvis's turn (rad) away from each foot's reference heading: in a run of ``stance (T,)``
    the heading ``ahead`` frames after its touch-down (or at its last frame, if sooner); through a swing
    the heading ``ahead`` frames on, eased in (smoothstep) over the swing's first ``ease`` frames from
    the last stance's. Frame ``t`` looks at most ``ahead`` frames ahead."""
    T = yaw.shape[0]
    ref = np.empty(T)
    for a, b in runs(stance):
        ref[a:b] = yaw[min(a + ahead, b - 1)]
    for a, b in runs(~stance):
        t = np.arange(a, b)
        target = yaw[np.minimum(t + ahead, T - 1)]
        if a == 0:
            ref[a:b] = target
            continue
        u = np.clip((t - a + 1.0) / max(ease, 1), 0.0, 1.0)
        u = u * u * (3.0 - 2.0 * u)
        ref[a:b] = (1.0 - u) * ref[a - 1] + u * target
    return yaw - ref


def hold_stance_yaw(humanoid: Humanoid, qpos: F, swing: NDArray[np.bool_], fps: float) -> F:
    """``(T, nq)``: ``qpos`` at ``fps`` Hz with each hip's rotation taking the pelvis's turn in its foot's
    stance (``swing (T, 2)``: left, right foot swinging), back, within the joint's range
    (:func:`stance_turn` with :data:`AHEAD_S`, :data:`EASE_S`)."""
    out = qpos.copy()
    yaw = pelvis_yaw(qpos)
    ahead, ease = round(AHEAD_S * fps), round(EASE_S * fps)
    for k, s in enumerate(SIDES):
        name = f"{s}_hip_rot"
        col = int(humanoid.hinge_qpos[JOINT_NAMES.index(name)])
        lo, hi = joint(name).range
        turn = hip_turn_sign(humanoid, s) * stance_turn(yaw, ~swing[:, k], ahead, ease)
        out[:, col] = np.clip(qpos[:, col] + turn, lo, hi)
    return out
