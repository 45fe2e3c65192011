"""Contact-consistent balance (``BalanceConfig(mode="wrench")``): a desired centroidal wrench distributed
over the simulated stance feet's contact points and turned into leg joint torques.

Every balance tick (:data:`~simglove.sim.balance.BALANCE_DT`):

* **Desired wrench** about the COM: force ``m·(g + a_des)`` with ``a_des`` a PD toward the reference
  COM course (horizontal, saturated) and height (vertical), and a PD torque toward the reference pelvis
  orientation.
* **Contact points**: the bottom corners of the foot boxes (heel/sole and toe boxes) within
  ``contact_band`` of the floor, as the simulation has them (not the clip's timing).
* **Distribution**: non-negative edge forces of a linearised friction pyramid (4 edges, ``mu``) at each
  point, by active-set passes of a regularised least squares (``exact``: NNLS, SciPy) on the 6 wrench
  rows (torque rows weighted ``torque_weight``), regularised so the load spreads and biased away from
  hovering corners -- the ideas of the gravity feed-forward's
  :func:`simglove.sim.reference.inverse_dynamics`, with the simulated contacts.
* **Joint torques**: ``τ_j = g_j − a_j·Σ_i (p_i − x_j) × f_i`` for each leg hinge ``j`` (hips, knee,
  ankle, toe) over the contact points ``i`` below it: the static torque that holds the leg's own weight
  (``g_j``) and pushes the floor with ``−f`` (``−J_cᵀ f`` with the point Jacobian columns of a hinge,
  ``a_j × (p − x_j)``; :func:`contact_jacobian_torques` checks it against ``mj_jac``).
* They *replace* the playback's gravity feed-forward on the legs (which used the clip's contacts):
  the offset is ``(τ − τ_ff) / kp``; the swing leg keeps SIMBICON foot placement
  (:class:`~simglove.sim.balance.BalanceController`).

These functions are the reference; the playback's tick runs :class:`~simglove.sim.wrench_tick.WrenchTick`
(the same problem in preallocated buffers, ~10× cheaper, equal to rounding) from
:class:`~simglove.sim.balance_wrench.WrenchMode`, mixed into :class:`~simglove.sim.balance.BalanceController`.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from simglove.canonical import GRAVITY

F = NDArray[np.float64]

#: A reference foot body this far (m) above its flat height starts to count as swinging for
#: ``BalanceConfig.w_swing_reg`` (fully at twice this).
SWING_LIFT_M = 0.02
_BOTTOM = np.array([[x, y, -1.0] for x in (-1.0, 1.0) for y in (-1.0, 1.0)])


def pyramid_edges(mu: float) -> F:
    """``(4, 3)`` unit edges of the linearised friction cone ``|f_x|, |f_y| <= mu·f_z`` (floor normal z)."""
    return np.array([[mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]]) / np.sqrt(1 + mu * mu)


def foot_corners(d: mujoco.MjData, geoms: NDArray[np.int64], local: F) -> F:
    """``(G·4, 3)`` world bottom corners of the foot boxes ``geoms`` (``local (G, 4, 3)`` their offsets)."""
    R = d.geom_xmat[geoms].reshape(-1, 3, 3)
    return (d.geom_xpos[geoms][:, None, :] + local @ R.transpose(0, 2, 1)).reshape(-1, 3)


def distribute_wrench(points: F, com: F, force: F, torque: F, mu: float = 0.8, *, reg: float = 0.05,
                      torque_weight: float = 1.0, heights: F | None = None, hover_m: float = 0.005,
                      exact: bool = False, passes: int = 8, force_xy_weight: float = 1.0,
                      yaw_weight: float | None = None, pitch: tuple[float, float, float] | None = None
                      ) -> tuple[F, F]:
    """Contact forces at ``points (n, 3)`` that best produce the wrench ``force`` (N) and ``torque``
    (N·m about ``com``), inside friction pyramids of coefficient ``mu``.

    ``argmin |W (A λ − w)|² + |r ⊙ λ|²`` over edge magnitudes ``λ >= 0`` (exact NNLS), ``W`` weighting
    the torque rows by ``torque_weight`` (the yaw row by ``yaw_weight`` if given) and the horizontal force
    rows by ``force_xy_weight``; ``pitch = (hx, hy, weight)``: the two horizontal torque rows taken about
    the heading ``(hx, hy)`` (roll) and the horizontal axis across it (pitch), the pitch row weighted
    ``weight``; ``r = reg·(1 + (h / hover_m)²)`` with ``h`` the point's height
    (``heights``) so load spreads and prefers the points on the floor. ``exact``: SciPy's NNLS (~0.6 ms
    for 16 points); else active-set passes of the closed form ``λ = R⁻²Aᵀ(A R⁻² Aᵀ + I)⁻¹ b`` (6×6
    solves; negative edges dropped and the rest solved again, what is still negative after ``passes``
    clipped), as the feed-forward's batched solver. Returns ``(n, 3)`` forces and the achieved ``(6,)``
    wrench (force, torque about ``com``)."""
    n = points.shape[0]
    if n == 0:
        return np.zeros((0, 3)), np.zeros(6)
    E = pyramid_edges(mu)  # (4, 3)
    r = points - com
    rx, ry, rz = r[:, 0:1], r[:, 1:2], r[:, 2:3]  # (n, 1)
    ex, ey, ez = E[:, 0], E[:, 1], E[:, 2]  # (4,)
    A = np.empty((6, n, 4))  # rows: unit edge forces and their torques about the COM
    A[0], A[1], A[2] = ex, ey, ez
    A[3], A[4], A[5] = ry * ez - rz * ey, rz * ex - rx * ez, rx * ey - ry * ex
    A = A.reshape(6, 4 * n)
    b = np.concatenate([force, torque])
    yw = torque_weight if yaw_weight is None else yaw_weight
    w = np.array([force_xy_weight, force_xy_weight, 1.0, torque_weight, torque_weight, yw])
    rr = np.full(n, reg) if heights is None else reg * (1.0 + (np.maximum(heights, 0.0) / hover_m) ** 2)
    if pitch is not None:  # (hx, hy, weight): the torque row about the horizontal axis ⟂ heading
        hx, hy, pw = pitch
        R = np.array([[hx, hy], [-hy, hx]])  # world (x, y) -> (roll, pitch)
        A[3:5] = R @ A[3:5]
        b[3:5] = R @ b[3:5]
        w[4] = pw
    Aw, bw = A * w[:, None], b * w
    if exact:
        M = np.vstack([Aw, np.diag(np.repeat(rr, 4))])
        lam = nnls(M, np.concatenate([bw, np.zeros(4 * n)]), maxiter=20 * n)[0]
    else:
        wi = np.repeat(1.0 / rr**2, 4)
        eye = np.eye(6)
        for _ in range(passes):
            G = (Aw * wi) @ Aw.T + eye
            lam = wi * (Aw.T @ np.linalg.solve(G, bw))
            neg = lam < 0
            if not neg.any():
                break
            wi = np.where(neg, 0.0, wi)
        lam = np.maximum(lam, 0.0)
    f = lam.reshape(n, 4) @ E
    ach = A @ lam
    if pitch is not None:
        ach[3:5] = R.T @ ach[3:5]  # back to world
    return f, ach


def contact_jacobian_torques(m: mujoco.MjModel, d: mujoco.MjData, points: F, bodies: NDArray[np.int64],
                             forces: F) -> F:
    """``(nv,)`` generalised force ``Σ J_c(p_i)ᵀ f_i`` of forces ``f_i`` at world points ``p_i`` on
    ``bodies`` (MuJoCo ``mj_jac``; the reference the controller's closed form is tested against)."""
    out = np.zeros(m.nv)
    jp = np.zeros((3, m.nv))
    for p, b, f in zip(points, bodies, forces, strict=True):
        mujoco.mj_jac(m, d, jp, None, p, int(b))
        out += jp.T @ f
    return out


class WrenchDistributor:
    """Per-tick wrench distribution and leg torques for one model (see the module docstring).

    ``leg_j (2, L)`` joint ids of each leg's hinges from the hip down; the foot geoms per side come from
    ``foot_geoms``."""

    def __init__(self, m: mujoco.MjModel, foot_geoms: dict[str, NDArray[np.int64]], sides: tuple[str, str],
                 leg_j: NDArray[np.int64]) -> None:
        self.m = m
        self.geoms = np.array([g for s in sides for g in foot_geoms[s]], dtype=np.int64)
        self.local = _BOTTOM[None, :, :] * m.geom_size[self.geoms][:, None, :]  # (G, 4, 3)
        gside = np.repeat(np.arange(2), [len(foot_geoms[s]) for s in sides])
        self.side = np.repeat(gside, 4)  # side of each corner
        self.side_idx = (np.flatnonzero(self.side == 0), np.flatnonzero(self.side == 1))
        self.cbody = np.repeat(m.geom_bodyid[self.geoms], 4)
        self.leg_j = leg_j
        L = leg_j.shape[1]
        # below[k, j, i]: corner i is on a body at or below leg joint j of side k.
        below = np.zeros((2, L, self.side.shape[0]), dtype=bool)
        for k in range(2):
            for jj in range(L):
                jb = int(m.jnt_bodyid[leg_j[k, jj]])
                for i, cb in enumerate(self.cbody.tolist()):
                    b = cb
                    while b > 0 and b != jb:
                        b = int(m.body_parentid[b])
                    below[k, jj, i] = b == jb
        self.below = below.reshape(2 * L, -1).astype(np.float64)
        self.flat = leg_j.reshape(-1)
        self.jbody = m.jnt_bodyid[self.flat]
        self.sub_mass = m.body_subtreemass[self.jbody]

    def corners(self, d: mujoco.MjData) -> F:
        return foot_corners(d, self.geoms, self.local)

    def gravity_torques(self, d: mujoco.MjData) -> F:
        """``(2L,)`` static torque each leg hinge needs to hold its free-hanging subtree (N·m)."""
        ax = d.xaxis[self.flat]
        rr = d.subtree_com[self.jbody] - d.xanchor[self.flat]
        # τ = M g a·((c − x) × ẑ) = M g (a_x r_y − a_y r_x)
        return self.sub_mass * GRAVITY * (ax[:, 0] * rr[:, 1] - ax[:, 1] * rr[:, 0])

    def leg_torques(self, d: mujoco.MjData, pts: F, sel: NDArray[np.int64], f: F) -> F:
        """``(2L,)`` ``−Σ_i a_j·((p_i − x_j) × f_i)`` over the selected corners ``sel`` below each joint."""
        if sel.shape[0] == 0:
            return np.zeros(self.flat.shape[0])
        B = self.below[:, sel]  # (2L, n)
        Fs = B @ f  # (2L, 3) force below each joint
        p = pts[sel]
        pxf = np.empty_like(f)
        pxf[:, 0] = p[:, 1] * f[:, 2] - p[:, 2] * f[:, 1]
        pxf[:, 1] = p[:, 2] * f[:, 0] - p[:, 0] * f[:, 2]
        pxf[:, 2] = p[:, 0] * f[:, 1] - p[:, 1] * f[:, 0]
        Ms = B @ pxf  # Σ p × f
        x = d.xanchor[self.flat]
        a = d.xaxis[self.flat]
        # a·(Σ p × f − x × Σ f), the cross product written out (np.cross costs ~0.1 ms a call here)
        m0 = Ms[:, 0] - (x[:, 1] * Fs[:, 2] - x[:, 2] * Fs[:, 1])
        m1 = Ms[:, 1] - (x[:, 2] * Fs[:, 0] - x[:, 0] * Fs[:, 2])
        m2 = Ms[:, 2] - (x[:, 0] * Fs[:, 1] - x[:, 1] * Fs[:, 0])
        return -(a[:, 0] * m0 + a[:, 1] * m1 + a[:, 2] * m2)
