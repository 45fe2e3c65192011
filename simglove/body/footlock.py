"""Foot-locked root motion: move the root so that the foot on the floor stays where it is.

The paper drives the body's root from the wrist (scaled), so the feet slide whenever the legs' stride
and the wrist's travel disagree — its Sec. 7 names this as its main flaw. Here the root's horizontal
motion is solved from the legs instead: frame to frame, the lowest corner of the supporting foot (the
lower one) is the pivot, and the root moves by minus that corner's displacement. Heading and
orientation stay the input's (the wrist still steers), and the height is set so the supporting foot
touches the floor, plus any lift the input asks for. While the input lifts the body (a hop's flight),
the root carries on at its last velocity. Causal: frame ``t`` uses frames ``t - 1`` and ``t`` only.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.sim.record import foot_corners

F = NDArray[np.float64]
#: Lift (m) above which the body is taken to be airborne (no pivot foot).
AIRBORNE_LIFT_M = 0.01


def foot_lock(humanoid: Humanoid, qpos: F, fps: float, lift: F | None = None) -> F:
    """``(T, nq)`` coordinates like ``qpos`` with the root's x, y, z re-solved from the feet.

    Args:
        qpos: input coordinates; their root x, y are ignored, their orientation and hinges kept.
        fps: frame rate, Hz.
        lift: ``(T,)`` metres the input raises the body off the floor (default none).
    """
    T = qpos.shape[0]
    m = humanoid.model
    d = mujoco.MjData(m)
    rel = np.empty((T, 2, 16, 3))
    for t in range(T):
        d.qpos[:] = qpos[t]
        d.qpos[0:3] = 0.0
        mujoco.mj_kinematics(m, d)
        rel[t] = foot_corners(m, d, humanoid)
    lift = np.zeros(T) if lift is None else np.asarray(lift, dtype=np.float64)
    out = qpos.copy()
    low = rel[..., 2].min(axis=2)  # (T, 2) lowest point per foot, relative to the root
    out[:, 2] = -low.min(axis=1) + lift
    xy = np.empty((T, 2))
    xy[0] = qpos[0, 0:2]
    vel = np.zeros(2)
    dt = 1.0 / fps
    for t in range(1, T):
        if lift[t] > AIRBORNE_LIFT_M:
            xy[t] = xy[t - 1] + vel * dt
            continue
        k = int(np.argmin(low[t - 1]))  # the supporting foot
        i = int(np.argmin(rel[t - 1, k, :, 2]))  # its lowest corner is the pivot
        step = rel[t, k, i, :2] - rel[t - 1, k, i, :2]
        xy[t] = xy[t - 1] - step
        vel = 0.8 * vel + 0.2 * (-step / dt)
    out[:, 0:2] = xy
    return out
