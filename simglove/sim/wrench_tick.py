"""The per-tick solver of the wrench mode (:class:`WrenchTick`): the foot corners, the contact-force
distribution of :func:`simglove.sim.wrench.distribute_wrench` (its active-set path) and the leg torques
of :meth:`simglove.sim.wrench.WrenchDistributor.gravity_torques` and
:meth:`~simglove.sim.wrench.WrenchDistributor.leg_torques`, in preallocated buffers.

The same problem as those reference functions (``tests/test_balance_tick.py`` checks them against each
other on random problems), written for the ~10 contact points of a tick, where NumPy's per-call overhead
(~1 µs) and not the arithmetic is the cost:

* The edge columns are ordered edge-major (``e·n + i``, point ``i``, edge ``e``), so the torque rows of
  all points are one product ``M·rᵀ`` (``M (12, 3)``, the cross products with the four edges) written
  into the system matrix in place; the row weights and the pitch rotation are one ``(6, 6)`` product.
* Each active-set pass is ``G = (W A) D (W A)ᵀ + I`` (``D`` the edge weights; one ``mju_sqrMatTD``),
  MuJoCo's Cholesky factor and solve of the ``6×6`` system (``mju_cholFactor`` / ``mju_cholSolve``: ~1 µs
  against ~7 µs for ``np.linalg.solve``) and ``u = (W A)ᵀ y`` (``λ = D u``, so its signs decide the
  drops, done in Python on the list). MuJoCo's vector functions are used over NumPy's where both
  serve: between the physics steps, a NumPy call on these tiny arrays measured ~2× an ``mju_`` call.
* The leg torques come from MuJoCo's motion dofs ``cdof`` (``[axis; axis × (c − x)]`` about the COM
  ``c``; mj_comPos): the torque of a wrench ``(r × f, f)`` about the COM on a hinge is ``cdof·(r × f, f)``.
  The wrenches are the edges' (``A λ``) and the weights of the leg bodies (force ``(0, 0, −m g)`` at each
  body's COM: summed below a hinge, the static torque of its subtree), so all hinges are one product
  with the mask of which columns lie below each hinge (cached per contact set).

The results agree with the reference functions to rounding (different summation order), not bit for bit.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError
from simglove.sim.wrench import GRAVITY, WrenchDistributor, pyramid_edges

F = NDArray[np.float64]

#: Levi-Civita symbol (3, 3, 3).
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0


def index_runs(idx: NDArray[np.int64]) -> list[tuple[slice, slice]]:
    """``idx`` as runs of consecutive indices: ``(slice into the indexed array, slice into idx)`` pairs
    (``a[idx] += x`` as a few view additions, without NumPy's fancy indexing)."""
    idx = np.asarray(idx, dtype=np.int64).tolist()
    out, i = [], 0
    while i < len(idx):
        j = i + 1
        while j < len(idx) and idx[j] == idx[j - 1] + 1:
            j += 1
        out.append((slice(idx[i], idx[j - 1] + 1), slice(i, j)))
        i = j
    return out


def index_span(idx: NDArray[np.int64]) -> slice | NDArray[np.int64]:
    """A slice for consecutive indices (a view instead of a copy each tick), else the indices."""
    idx = np.asarray(idx, dtype=np.int64)
    if idx.shape[0] and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.shape[0])):
        return slice(int(idx[0]), int(idx[0]) + idx.shape[0])
    return idx


class WrenchTick:
    """Preallocated per-tick corners, distribution and leg torques for one model (see the module
    docstring). ``mu``, ``reg``, ``hover_m``, ``torque_weight``, ``force_xy_weight``, ``yaw_weight``
    and ``passes`` as :func:`~simglove.sim.wrench.distribute_wrench`; ``scale (2L,)``: factors of the
    returned leg torques (e.g. ``1/kp``: servo-target offsets, rad; None: N·m).

    ``cdof`` is about the COM of the legs' tree (``subtree_com[root]``): :meth:`solve`'s ``com`` must be
    that point (``subtree_com[0]`` where the world holds no other mass)."""

    def __init__(self, m: mujoco.MjModel, wd: WrenchDistributor, mu: float, *, reg: float,
                 hover_m: float, torque_weight: float, force_xy_weight: float,
                 yaw_weight: float | None, passes: int = 8, scale: F | None = None) -> None:
        self.E = pyramid_edges(mu)  # (4, 3)
        # (r × E_e)_a = Σ_b M[4a + e, b] r_b
        self.M = np.einsum("abc,ec->aeb", _EPS, self.E).reshape(12, 3)
        if passes < 1:
            raise ValidationError(f"passes must be at least 1, got {passes}")
        self.reg, self.hover_m, self.passes = float(reg), float(hover_m), int(passes)
        self.tw = float(torque_weight)
        self.yw = self.tw if yaw_weight is None else float(yaw_weight)
        self.fw = float(force_xy_weight)
        # Rows [torque; force] (cdof's [angular; linear]); weights, and the pitch turn of rows 0-1, per tick
        # (held transposed: the weighted system is kept as its transpose, one row per edge).
        self.WT = np.diag([self.tw, self.tw, self.yw, self.fw, self.fw, 1.0])
        # Corners: flat (C·3,) = Kx · geom_xmat[g0:g1] + Kp · geom_xpos[g0:g1] (the span of the foot geoms).
        g = wd.geoms
        self.g0, self.g1 = int(g.min()), int(g.max()) + 1
        ng = self.g1 - self.g0
        K = np.zeros((g.shape[0], 4, 3, ng, 12))
        for gi, geom in enumerate(g.tolist()):
            for c in range(4):
                for a in range(3):
                    K[gi, c, a, geom - self.g0, 3 * a:3 * a + 3] = wd.local[gi, c]
                    K[gi, c, a, geom - self.g0, 9 + a] = 1.0
        K = K.reshape(g.shape[0] * 12, ng, 12)
        self.Kx = K[:, :, :9].reshape(-1, ng * 9).copy()
        self.Kp = K[:, :, 9:].reshape(-1, ng * 3).copy()
        self.nc = g.shape[0] * 4
        self.pts = np.empty((self.nc, 3))
        self._flat = self.pts.reshape(-1)
        self._tmp = np.empty(self.nc * 3)
        # Corners per side (contiguous: the geoms are listed side by side).
        s0 = np.flatnonzero(wd.side == 0)
        self.split = int(s0.shape[0])
        if not np.array_equal(s0, np.arange(self.split)):
            raise ValidationError("foot corners must be listed left foot first")
        # Leg hinges: their dofs, the corners below each (per edge column), and the bodies below each
        # (their weights: the hinge's gravity torque, as a contact's, from the weight at each body's COM).
        self.dof = index_span(m.jnt_dofadr[wd.flat])
        self.below = wd.below  # (2L, C)
        jbody = [int(b) for b in wd.jbody]

        def under(b: int, top: int) -> bool:
            while b > 0 and b != top:
                b = int(m.body_parentid[b])
            return b == top

        bodies = [b for b in range(1, m.nbody) if any(under(b, jb) for jb in jbody)]
        self.gb = index_span(np.array(bodies, dtype=np.int64))
        self._dof_fancy, self._gb_fancy = isinstance(self.dof, np.ndarray), isinstance(self.gb, np.ndarray)
        self.nb = len(bodies)
        self.mg = m.body_mass[bodies] * GRAVITY  # (nb,) N
        nj = len(jbody)
        self.scale = np.ones(nj) if scale is None else np.asarray(scale, dtype=np.float64)
        # Which bodies lie below each hinge, times their weights (N); the scale is applied per selection.
        self.Bb = np.array([[float(under(b, jb)) for b in bodies] for jb in jbody]) * self.mg
        self._cd = np.empty((nj, 6))
        self._P = np.empty((nj, 6))
        self._Qt = np.empty((nj, 6))
        self._tau = np.empty(nj)
        self._m1 = -np.ones(6)  # row sums with the sign of τ = −cdof · Σ C
        self.G = np.empty((6, 6))
        self._Gf = self.G.reshape(-1)
        self._eye = np.eye(6).reshape(-1)
        self.y = np.empty(6)
        self._bufs: dict[int, tuple] = {}
        self._sels: dict[tuple[int, ...], tuple[NDArray[np.int64], F]] = {}
        self._d: mujoco.MjData | None = None
        self.n = 0
        self.sel = np.zeros(0, dtype=np.int64)
        self._A = self._lam = np.zeros((6, 0))

    def _bind(self, d: mujoco.MjData) -> None:
        """Views into ``d`` (the same arrays every tick)."""
        self._d = d
        self._xm = d.geom_xmat[self.g0:self.g1].reshape(-1)
        self._xp = d.geom_xpos[self.g0:self.g1].reshape(-1)
        self._cdof = d.cdof if self._dof_fancy else d.cdof[self.dof]
        self._xipos = d.xipos if self._gb_fancy else d.xipos[self.gb]
        self._xix, self._xiy = self._xipos[:, 0], self._xipos[:, 1]

    def _buf(self, n: int) -> tuple:
        """Buffers for ``n`` points: ``A (6, 4n)`` (its torque rows as ``(12, n)``), the weighted
        ``(W A)ᵀ (4n, 6)``, ``Aᵀ y`` and ``λ (4n,)``, the wrench columns ``(6, 4n + nb)`` of the leg
        torques (the edges' ``A λ``, then the body weights) and views of their parts."""
        b = self._bufs.get(n)
        if b is None:
            k = 4 * n
            A = np.empty((6, k))
            A[3:] = np.repeat(self.E.T, n, axis=1)  # unit edge forces, edge-major columns
            C = np.zeros((6, k + self.nb))
            C[5, k:] = -1.0  # a body's unit weight: force (0, 0, −1), moment (c_y − y, x − c_x, 0) about c
            b = (A, A[:3].reshape(12, n), np.empty((k, 6)), np.empty(k), np.empty(k), C, C[:, :k],
                 C[0, k:], C[1, k:])
            self._bufs[n] = b
        return b

    def _selection(self, sel: list[int]) -> tuple[NDArray[np.int64], F]:
        """The corner indices as an array and which wrench columns (edges, then body weights) lie below
        each hinge ``(2L, 4n + nb)``, cached by contact set (it changes only when a corner touches down
        or lifts)."""
        key = tuple(sel)
        v = self._sels.get(key)
        if v is None:
            if len(self._sels) > 4096:
                self._sels.clear()
            a = np.array(sel, dtype=np.int64)
            v = (a, np.hstack([np.tile(self.below[:, a], 4), self.Bb]) * self.scale[:, None])
            self._sels[key] = v
        return v

    def corners(self, d: mujoco.MjData) -> F:
        """``(C, 3)`` world bottom corners of the foot boxes (:func:`~simglove.sim.wrench.foot_corners`'s
        order), in a buffer overwritten each call."""
        if d is not self._d:
            self._bind(d)
        mujoco.mju_mulMatVec(self._flat, self.Kx, self._xm)
        mujoco.mju_mulMatVec(self._tmp, self.Kp, self._xp)
        mujoco.mju_addTo(self._flat, self._tmp)
        return self.pts

    def solve(self, d: mujoco.MjData, sel: list[int], heights: list[float], com: F,
              force: tuple[float, float, float], torque: tuple[float, float, float],
              pitch: tuple[float, float, float] | None) -> F:
        """Distribute the wrench ``force`` (N), ``torque`` (N·m about ``com``) over the corners ``sel`` of
        the last :meth:`corners` (``heights`` theirs, m) and return the ``(2L,)`` leg torques (N·m, times
        ``scale``): the gravity torques plus the reaction of the contact forces
        (``gravity_torques + leg_torques``), in a buffer overwritten each call. The forces and the
        achieved wrench: :attr:`forces`, :attr:`wrench`."""
        if d is not self._d:
            self._bind(d)
        if self._dof_fancy:
            cd = self._cd
            np.take(self._cdof, self.dof, axis=0, out=cd)
        else:
            cd = self._cdof
        n = len(sel)
        self.n = n
        sa, Bx = self._selection(sel)
        self.sel = sa
        A, At, AwT, u, lam, C, Cl, C0, C1 = self._buf(n)
        if self._gb_fancy:
            xi = self._xipos[self.gb]
            xix, xiy = xi[:, 0], xi[:, 1]
        else:
            xix, xiy = self._xix, self._xiy
        cx, cy, _ = com.tolist()
        np.subtract(cy, xiy, out=C0)
        np.subtract(xix, cx, out=C1)
        if n:
            r = self.pts[sa]
            r -= com
            mujoco.mju_mulMatMatT(At, self.M, r)
            WT = self.WT
            fx, fy, fz = force
            tx, ty, tz = torque
            tw, fw = self.tw, self.fw
            if pitch is None:
                WT[0, 0], WT[1, 0], WT[0, 1], WT[1, 1] = tw, 0.0, 0.0, tw
                b0, b1 = tw * tx, tw * ty
            else:  # rows about the heading (roll) and across it (pitch)
                hx, hy, pw = pitch
                WT[0, 0], WT[1, 0], WT[0, 1], WT[1, 1] = tw * hx, tw * hy, -pw * hy, pw * hx
                b0, b1 = tw * (hx * tx + hy * ty), pw * (hx * ty - hy * tx)
            mujoco.mju_mulMatTMat(AwT, A, WT)  # (W A)ᵀ
            bw = np.array([b0, b1, self.yw * tz, fw * fx, fw * fy, fz])
            reg, hv = self.reg, self.hover_m
            wl = []
            for h in heights:
                q = (h / hv if h > 0.0 else 0.0)
                q = reg * (1.0 + q * q)
                wl.append(1.0 / (q * q))
            wi = np.array(wl * 4)  # 1/r² per edge
            G, Gf, eye, y = self.G, self._Gf, self._eye, self.y
            # λ = wi ⊙ (W A)ᵀ y: λ has u's signs; a dropped edge's row of (W A)ᵀ is zeroed (u = 0 there).
            for _ in range(self.passes):
                mujoco.mju_sqrMatTD(G, AwT, wi)
                mujoco.mju_addTo(Gf, eye)
                mujoco.mju_cholFactor(G, 0.0)
                mujoco.mju_cholSolve(y, G, bw)
                mujoco.mju_mulMatVec(u, AwT, y)
                ul = u.tolist()
                if not min(ul) < 0.0:  # (a list's min is cheaper than NumPy's on ~20 values)
                    np.multiply(wi, u, out=lam)
                    break
                for k, v in enumerate(ul):
                    if v < 0.0:
                        AwT[k] = 0.0
            else:
                np.multiply(wi, u, out=lam)
                np.maximum(lam, 0.0, out=lam)  # what is still negative after the passes
            np.multiply(A, lam, out=Cl)
        self._A, self._lam = A, lam
        # τ_j = −cdof_j · Σ_{columns below hinge j} C_col: the edges' wrenches and the body weights
        Qt = self._Qt
        mujoco.mju_mulMatMatT(Qt, Bx, C)
        P = self._P
        np.multiply(cd, Qt, out=P)
        tau = self._tau
        mujoco.mju_mulMatVec(tau, P, self._m1)
        return tau

    @property
    def forces(self) -> F:
        """``(n, 3)`` contact forces of the last :meth:`solve` (N)."""
        n = self.n
        return self._lam.reshape(4, n).T @ self.E if n else np.zeros((0, 3))

    @property
    def wrench(self) -> F:
        """``(6,)`` wrench the last :meth:`solve`'s forces achieve (force N, torque N·m about ``com``)."""
        if not self.n:
            return np.zeros(6)
        w = self._A @ self._lam
        return np.concatenate([w[3:], w[:3]])
