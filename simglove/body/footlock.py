"""Foot-locked root motion and swing-foot clearance: the kinematic constraints the paper could not keep.

The paper drives the body's root from the wrist (scaled), so the feet slide whenever the legs' stride
and the wrist's travel disagree, and a mapped knee that bends a little less lets the swing foot scuff the
floor — its Sec. 7 names foot contact as the main flaw. Here, frame by frame:

* **Swing clearance.** A foot moving forward relative to the pelvis (faster than :data:`SWING_SPEED_M_S`)
  is swinging; if its lowest point is under the supporting foot's by less than :data:`CLEARANCE_M`, its
  knee (and, by half as much, its hip) flexes until it clears.
* **Foot lock.** The supporting foot — the lowest of the feet that are not swinging — pivots on its
  lowest corner, and the root moves by minus that corner's displacement, so the legs set the speed.
  Heading and orientation stay the input's (the wrist still steers); the height puts the lowest foot
  on the floor (a swing foot the clearance fix could not lift raises the body rather than sink in),
  plus any lift the input asks for. While the input lifts the body (a hop's flight), the
  root carries on at its last velocity.

Causal: frame ``t`` uses frames ``t - 1`` and ``t`` only.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import JOINT_NAMES, SIDES, joint
from simglove.sim.record import foot_corners

F = NDArray[np.float64]
#: Lift (m) above which the body is taken to be airborne (no pivot foot).
AIRBORNE_LIFT_M = 0.01
#: A foot moving forward relative to the pelvis faster than this (m/s) is swinging.
SWING_SPEED_M_S = 0.3
#: Height (m) the swinging foot's lowest point keeps above the supporting foot's.
CLEARANCE_M = 0.015


def _corners(m: mujoco.MjModel, d: mujoco.MjData, h: Humanoid, q: F) -> F:
    d.qpos[:] = q
    d.qpos[0:3] = 0.0
    mujoco.mj_kinematics(m, d)
    return foot_corners(m, d, h)


def foot_lock(humanoid: Humanoid, qpos: F, fps: float, lift: F | None = None, *,
              clearance: float = CLEARANCE_M) -> F:
    """``(T, nq)`` coordinates like ``qpos`` with swing clearance and the root's x, y, z from the feet.

    Args:
        qpos: input coordinates; their root x, y, z are ignored, orientation and hinges kept (but for
            the clearance fix).
        fps: frame rate, Hz.
        lift: ``(T,)`` metres the input raises the body off the floor (default none).
        clearance: swing-foot clearance, m (0 turns the fix off).
    """
    T = qpos.shape[0]
    m = humanoid.model
    d = mujoco.MjData(m)
    out = qpos.copy()
    lift = np.zeros(T) if lift is None else np.asarray(lift, dtype=np.float64)
    knee = {s: int(humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_knee")]) for s in SIDES}
    hip = {s: int(humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_hip_flex")]) for s in SIDES}
    knee_hi = {s: joint(f"{s}_knee").range[1] for s in SIDES}
    rel = np.empty((T, 2, 16, 3))
    swing = np.zeros((T, 2), dtype=bool)
    for t in range(T):
        rel[t] = _corners(m, d, humanoid, out[t])
        if t == 0 or clearance <= 0:
            continue
        # Forward speed of each foot relative to the pelvis, along the pelvis's heading.
        fwd = d.xmat[m.body("pelvis").id].reshape(3, 3)[:, 0]
        v = (rel[t].mean(axis=1) - rel[t - 1].mean(axis=1)) * fps @ fwd
        swing[t] = v > SWING_SPEED_M_S
        for k, s in enumerate(SIDES):
            other = 1 - k
            if not swing[t, k] or swing[t, other]:
                continue
            gain = 0.25  # m of foot rise per knee radian, re-measured after each step (secant)
            for _ in range(6):  # flex the knee (and hip) until the swing foot clears
                z0 = rel[t, k, :, 2].min()
                deficit = rel[t, other, :, 2].min() + clearance - z0
                if deficit <= 0 or out[t, knee[s]] >= knee_hi[s]:
                    break
                step = float(np.clip(deficit / gain, 0.01, 0.35))
                out[t, knee[s]] = min(out[t, knee[s]] + step, knee_hi[s])
                out[t, hip[s]] += 0.5 * step
                rel[t] = _corners(m, d, humanoid, out[t])
                gain = max((rel[t, k, :, 2].min() - z0) / step, 0.03)
    low = rel[..., 2].min(axis=2)  # (T, 2) lowest point per foot, relative to the root
    support = np.where(swing, np.inf, low)
    support = np.where(np.isinf(support).all(axis=1, keepdims=True), low, support)
    out[:, 2] = -low.min(axis=1) + lift  # no foot below the floor, a swinging one included
    xy = np.empty((T, 2))
    xy[0] = qpos[0, 0:2]
    vel = np.zeros(2)
    dt = 1.0 / fps
    for t in range(1, T):
        if lift[t] > AIRBORNE_LIFT_M:
            xy[t] = xy[t - 1] + vel * dt
            continue
        k = int(np.argmin(support[t - 1]))  # the supporting foot
        i = int(np.argmin(rel[t - 1, k, :, 2]))  # its lowest corner is the pivot
        step = rel[t, k, i, :2] - rel[t - 1, k, i, :2]
        xy[t] = xy[t - 1] - step
        vel = 0.8 * vel + 0.2 * (-step / dt)
    out[:, 0:2] = xy
    return out
