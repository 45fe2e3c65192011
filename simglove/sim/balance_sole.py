"""Sole levelling of the balance layer (``BalanceConfig(sole_level=...)``): ankle target offsets that
turn a reference foot near the floor flat in roll.

Retargeted mocap often stands on a rolled foot: the shared CMU walks hold the right foot 16-19° about
its long axis through stance (the built-in walk ±2.6°). Tracked by stiff ankle servos, the simulated
foot then stands on its outer edge (4 of its 8 sole corners down, the inner ones 17-19 mm up), its
centre of pressure at that edge, and the body accelerates sideways (0.7 m/s² in the first stance of
CMU 07_01, against ~0 in the clip). Per clip frame, for each foot whose body is within
:data:`SOLE_FULL_M` of its flat height (fading out by :data:`SOLE_ZERO_M`), the ankle flexion /
inversion offsets ``Δq`` turn the foot by ``φ`` about its long axis ``x_f`` and by nothing about its
lateral axis ``y_f`` (``[x_f·a_j; y_f·a_j] Δq = [φ; 0]``, ``a_j`` the two ankle axes, world; ``φ`` the
turn that brings ``y_f`` level; three Newton passes, the ankle's rotations being linearised): the foot
is levelled in roll and keeps its pitch (heel strike, push-off).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES

F = NDArray[np.float64]

#: A reference foot body this close (m) to its flat height gets the full levelling; none above
#: :data:`SOLE_ZERO_M`.
SOLE_FULL_M = 0.04
SOLE_ZERO_M = 0.08


def sole_level_offsets(humanoid: Humanoid, qpos: F, passes: int = 3) -> F:
    """``(T, H)`` hinge-order ankle offsets (rad) that level each near-floor foot of ``qpos (T, nq)``
    in roll (the module docstring; ``passes`` Newton steps, 3: within 0.25° on the CMU walks)."""
    m = humanoid.model
    d = mujoco.MjData(m)
    T = qpos.shape[0]
    H = humanoid.hinge_qpos.shape[0]
    hinge_of_qpos = {int(a): i for i, a in enumerate(humanoid.hinge_qpos.tolist())}
    foot_b = [m.body(f"{s}_foot").id for s in SIDES]
    ank = [[m.joint(f"{s}_ankle_{k}").id for k in ("flex", "inv")] for s in SIDES]
    ank_h = [[hinge_of_qpos[int(m.jnt_qposadr[j])] for j in js] for js in ank]
    qa = np.array([[int(m.jnt_qposadr[j]) for j in js] for js in ank])  # (2, 2) ankle qpos addresses
    q = np.array(qpos, dtype=np.float64)
    q0 = q[:, qa.reshape(-1)].copy()
    qp, xpos, xmat, xaxis = d.qpos, d.xpos, d.xmat, d.xaxis
    X = np.empty((T, m.nbody, 9))
    Ax = np.empty((T, m.njnt, 3))
    Xp = np.empty((T, m.nbody, 3))
    z = np.zeros((T, 2))  # the foot bodies' heights (pass 0)
    kinematics = mujoco.mj_kinematics
    for it in range(passes):  # Newton: the ankle rotations are linearised
        # Whole arrays copied per frame and the rows picked after (the per-frame Python work is the cost).
        for t, qt in enumerate(q):
            qp[:] = qt
            kinematics(m, d)
            if it == 0:
                Xp[t] = xpos
            X[t] = xmat
            Ax[t] = xaxis
        if it == 0:
            z = Xp[:, foot_b, 2]
        R = X[:, foot_b].reshape(T, 2, 3, 3)
        A = Ax[:, ank]  # (T, 2, 2, 3) the two ankle axes (world) per foot
        # The turn about the long axis x that brings local y level: y·cos α + z·sin α has no rise.
        alpha = np.arctan2(-R[..., 2, 1], R[..., 2, 2])
        # Ankle rotations Δq with that turn about x and none about the foot's lateral axis y (pitch kept):
        # [x·a_j; y·a_j] Δq = [α; 0].
        xf, yf = R[..., :, 0], R[..., :, 1]  # (T, 2, 3)
        M = np.stack([np.einsum("tki,tkji->tkj", xf, A), np.einsum("tki,tkji->tkj", yf, A)], axis=-2)
        rhs = np.stack([alpha, np.zeros_like(alpha)], axis=-1)
        q[:, qa.reshape(-1)] += np.linalg.solve(M + 1e-9 * np.eye(2), rhs[..., None])[..., 0].reshape(T, 4)
    dq = (q[:, qa.reshape(-1)] - q0).reshape(T, 2, 2)
    z0 = np.percentile(z, 5, axis=0)
    w = np.clip((SOLE_ZERO_M - (z - z0)) / (SOLE_ZERO_M - SOLE_FULL_M), 0.0, 1.0)
    out = np.zeros((T, H))
    for k in range(2):
        for i in range(2):
            out[:, ank_h[k][i]] = w[:, k] * dq[:, k, i]
    return out
