"""What a reference trajectory asks of the body, computed before it is played.

Velocities (smoothed finite differences), inverse dynamics under the clip's own foot contacts (the joint
torques a kinematic motion needs, and the root residual no contact can supply), one kinematics pass
(lowest foot point, trunk tilt), the drift of the clip's floor, and the foot-geometry helpers and model
cache the playback loop shares. :mod:`simglove.sim.physical` uses them for the feed-forward, the start
state and the floor correction; :mod:`simglove.metrics` for the root residual.
"""

from __future__ import annotations

import copy
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import nnls

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES
from simglove.errors import ValidationError, unknown_choice
from simglove.metrics import CONTACT_HEIGHT_M
from simglove.motion.rotations import quat_sub

F = NDArray[np.float64]

#: Gaussian smoothing (s, sigma) of the reference velocities before differencing to accelerations.
SMOOTH_S = 0.02
#: Friction coefficient the inverse dynamics may use at each foot corner (below the model's 1.0).
ID_FRICTION = 0.8
#: Window (s) of the floor estimate's opening (:func:`floor_drift`): longer than a flight phase.
FLOOR_WINDOW_S = 0.4
#: Gaussian smoothing (s, sigma) of the floor estimate.
FLOOR_SMOOTH_S = 0.1
#: Contact band (m) of the feed-forward's inverse dynamics: wider than the metrics' band, since a foot
#: the clip shows hovering a few centimetres is still the one the body stands on.
FF_BAND_M = 0.03
#: ... and no more than this (m) above the frame's lowest foot corner (the stance foot bears the load).
FF_BAND_ABOVE_LOWEST_M = 0.015
#: Height scale (m) over which the inverse dynamics' preference for a foot corner falls off.
HOVER_SCALE_M = 0.005
#: A foot counts as touching the floor (``extras["contact"]``) when a corner is this low (m).
CONTACT_TOUCH_M = 0.001

_BOTTOM = np.array([[x, y, -1.0] for x in (-1.0, 1.0) for y in (-1.0, 1.0)])
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)


def reference_velocities(model: mujoco.MjModel, qpos: F, fps: float, smooth_s: float = SMOOTH_S) -> F:
    """``(T, nv)`` generalised velocities of ``qpos (T, nq)`` at ``fps``: central differences (one-sided
    at the ends) as ``mj_differentiatePos`` takes them (free-joint angular velocity in the local frame),
    Gaussian-smoothed. A free root followed by hinges (the humanoid) is differenced in one vectorised
    pass; any other model frame by frame through MuJoCo."""
    T = qpos.shape[0]
    qv = np.zeros((T, model.nv))
    if T < 2:
        return qv
    a = np.maximum(np.arange(T) - 1, 0)
    b = np.minimum(np.arange(T) + 1, T - 1)
    if _free_root_then_hinges(model):
        inv = (fps / (b - a))[:, None]
        qv[:, 0:3] = (qpos[b, 0:3] - qpos[a, 0:3]) * inv
        qv[:, 3:6] = quat_sub(qpos[b, 3:7], qpos[a, 3:7]) * inv
        qv[:, 6:] = (qpos[b, 7:] - qpos[a, 7:]) * inv
    else:
        for i in range(T):
            mujoco.mj_differentiatePos(model, qv[i], (b[i] - a[i]) / fps, qpos[a[i]], qpos[b[i]])
    if smooth_s > 0:
        qv = gaussian_filter1d(qv, smooth_s * fps, axis=0, mode="nearest")
    return qv


@dataclass(frozen=True, eq=False)
class InverseDynamics:
    """What the reference asks of the body, frame by frame (frame ``i`` at ``t = i / fps``).

    Attributes:
        qvel, qacc: ``(T, nv)`` smoothed reference velocities and accelerations.
        qfrc: ``(T, nv)`` generalised force the motion needs without contacts (``mj_inverse``).
        contact_force: ``(T, 2, 3)`` best feasible floor force on the left / right foot, N (world).
        residual: ``(T, 6)`` part of the free joint's need no feasible contact force supplies: force (N,
            world) and torque (N·m, root frame). Zero for a physically consistent motion.
        hinge_torque: ``(T, nv)`` joint torques with those contact forces (root entries = residual).
    """

    qvel: F
    qacc: F
    qfrc: F
    contact_force: F
    residual: F
    hinge_torque: F


def _nonneg_lsq(A: F, b: F, reg: F) -> F:
    """Exact ``argmin |A x - b|² + |reg ⊙ x|²`` subject to ``x >= 0`` (SciPy NNLS), ``A (m, n)``."""
    n = A.shape[1]
    M = np.vstack([A, np.diag(reg)])
    return nnls(M, np.concatenate([b, np.zeros(n)]), maxiter=10 * n)[0]


def _free_root_then_hinges(model: mujoco.MjModel) -> bool:
    """Whether the model's joints are one free joint at qpos 0 followed by hinges or slides only."""
    jt = mujoco.mjtJoint
    t = model.jnt_type
    one_dof = np.isin(t[1:], (int(jt.mjJNT_HINGE), int(jt.mjJNT_SLIDE)))
    return model.njnt >= 1 and int(t[0]) == int(jt.mjJNT_FREE) and bool(np.all(one_dof))


def _nonneg_lsq_batch(A: F, b: F, w_inv: F, passes: int = 6) -> F:
    """Approximate batched ``argmin |A x - b|² + |x|²_W`` subject to ``x >= 0``.

    ``A (T, m, n)``, ``b (T, m)``, ``w_inv (T, n)`` the inverse regulariser weights (0 removes a
    column). Active-set passes of the closed-form regularised solution ``x = W⁻¹Aᵀ(AW⁻¹Aᵀ + I)⁻¹b``:
    columns that come out negative are dropped and the rest solved again; what is still negative after
    ``passes`` is clipped. Close to the exact NNLS and vectorised over frames.
    """
    act = w_inv > 0
    eye = np.eye(A.shape[1])
    x = np.zeros(w_inv.shape)
    rows = np.arange(A.shape[0])  # the frames still being solved (each frame's solve is its own)
    for _ in range(passes):
        Ar = A[rows]
        Wi = np.where(act[rows], w_inv[rows], 0.0)
        G = (Ar * Wi[:, None, :]) @ Ar.transpose(0, 2, 1) + eye
        y = np.linalg.solve(G, b[rows][..., None])
        xr = Wi * (Ar.transpose(0, 2, 1) @ y)[..., 0]
        x[rows] = xr
        neg = xr < 0
        again = neg.any(axis=1)
        if not again.any():
            break
        act[rows] &= ~neg
        rows = rows[again]
    return np.maximum(x, 0.0)


def _unconstrained_model(humanoid: Humanoid) -> mujoco.MjModel:
    m = humanoid.new_model()
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return m


def inverse_dynamics(
    humanoid: Humanoid, qpos: F, fps: float, *, band: float = CONTACT_HEIGHT_M,
    band_above_lowest: float = np.inf, friction: float = ID_FRICTION, smooth_s: float = SMOOTH_S,
    motion: str = "id", exact: bool = True, qvel: F | None = None, frames: NDArray[np.int64] | None = None,
) -> InverseDynamics:
    """Inverse dynamics of a kinematic trajectory with the best feasible foot contact forces.

    ``mj_inverse`` (constraints disabled) gives the generalised force the motion needs. Each bottom
    corner of a foot box within ``band`` m of the floor (and within ``band_above_lowest`` m of the
    frame's lowest corner) may push with a force inside a friction pyramid (coefficient ``friction``);
    non-negative least squares picks the forces that best supply the free joint's need, lightly
    regularised so double support shares the load, and biased toward the lowest corners
    (:data:`HOVER_SCALE_M`). What is left is the residual: the force an invisible hand would have to
    apply.

    Args:
        humanoid: the humanoid.
        qpos: ``(T, nq)`` trajectory at ``fps``.
        motion: ``id`` (the full motion), ``relative`` (root velocity and acceleration zeroed: the limbs
            move, the pelvis does not accelerate) or ``gravity`` (static: velocities and accelerations
            zeroed; gravity compensation with the clip's contacts).
        exact: exact NNLS per frame (metrics) or the vectorised active-set approximation (feed-forward).
        qvel: ``(T, nv)`` velocities when already known (else :func:`reference_velocities`).
        frames: evaluate only these frame indices (the result has one row per index).
    """
    if motion not in ("id", "relative", "gravity"):
        raise ValidationError(unknown_choice("inverse-dynamics motion", motion,
                                             ("id", "relative", "gravity")))
    m = _cached(humanoid, (-1.0, -1.0), lambda: _unconstrained_model(humanoid))
    d = mujoco.MjData(m)
    nv = m.nv
    if qvel is None:
        qvel = reference_velocities(m, qpos, fps, smooth_s)
    qacc = np.gradient(qvel, 1.0 / fps, axis=0) if qpos.shape[0] > 1 else np.zeros_like(qvel)
    idx = np.arange(qpos.shape[0]) if frames is None else np.asarray(frames, dtype=np.int64)
    qpos, qvel, qacc = qpos[idx], qvel[idx], qacc[idx]
    T = idx.shape[0]
    qv_id, qa_id = qvel.copy(), qacc.copy()
    if motion == "gravity":
        qv_id[:] = 0.0
        qa_id[:] = 0.0
    elif motion == "relative":
        qv_id[:, :6] = 0.0
        qa_id[:, :6] = 0.0
    geoms = np.array([g for s in SIDES for g in humanoid.foot_geoms[s]], dtype=np.int64)
    G = geoms.shape[0]
    side = np.repeat(np.arange(2), [len(humanoid.foot_geoms[s]) for s in SIDES])
    bodies = m.geom_bodyid[geoms]
    local = _BOTTOM[None, :, :] * m.geom_size[geoms][:, None, :]  # (G, 4, 3)
    mu = friction
    edges = np.array([[mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]]) / np.sqrt(1 + mu * mu)
    qfrc = np.zeros((T, nv))
    jac = np.zeros((T, G, 2, 3, nv))  # translational / rotational Jacobian of each geom's body origin
    xpos = np.zeros((T, m.nbody, 3))
    gxpos = np.zeros((T, m.ngeom, 3))
    gxmat = np.zeros((T, m.ngeom, 9))
    static = motion == "gravity"
    # One Jacobian buffer per foot geom's body, copied into ``jac`` each frame (cheaper than views).
    buf = np.zeros((G, 2, 3, nv))
    jac_bufs = [(buf[g, 0], buf[g, 1], int(b)) for g, b in enumerate(bodies)]
    dq, dv, da = d.qpos, d.qvel, d.qacc
    jac_body, inverse = mujoco.mj_jacBody, mujoco.mj_inverse
    for t in range(T):
        dq[:] = qpos[t]
        if not static:
            dv[:] = qv_id[t]
            da[:] = qa_id[t]
        inverse(m, d)
        qfrc[t] = d.qfrc_inverse
        for jpt, jrt, b in jac_bufs:
            jac_body(m, d, jpt, jrt, b)
        jac[t] = buf
        xpos[t] = d.xpos
        gxpos[t] = d.geom_xpos
        gxmat[t] = d.geom_xmat
    borg = xpos[:, bodies]
    gpos = gxpos[:, geoms]
    gmat = gxmat[:, geoms]
    # Corner positions, candidates and point Jacobians, all frames at once.
    pts = gpos[:, :, None, :] + np.einsum("gkj,tgij->tgki", local, gmat.reshape(T, G, 3, 3), optimize=True)
    z = pts[..., 2]  # (T, G, 4)
    zmin = z.reshape(T, -1).min(axis=1)
    sel = z < np.minimum(band, zmin + band_above_lowest)[:, None, None]
    r = pts - borg[:, :, None, :]  # (T, G, 4, 3)
    # Root columns of the corners' point Jacobians (v = J_p q̇ - r × J_r q̇), (T, G·4, 3, 6).
    jp, jr = jac[:, :, None, 0, :, :6], jac[:, :, None, 1, :, :6]  # (T, G, 1, 3, 6)
    rx, ry, rz = (r[..., i, None] for i in range(3))
    J6 = np.stack([jp[..., 0, :] - (ry * jr[..., 2, :] - rz * jr[..., 1, :]),
                   jp[..., 1, :] - (rz * jr[..., 0, :] - rx * jr[..., 2, :]),
                   jp[..., 2, :] - (rx * jr[..., 1, :] - ry * jr[..., 0, :])], axis=-2)
    J6 = J6.reshape(T, G * 4, 3, 6)
    selc = sel.reshape(T, G * 4)
    # Root generalised force per unit edge force: (T, 6, n·4).
    A = (J6.transpose(0, 1, 3, 2) @ edges.T).transpose(0, 2, 1, 3).reshape(T, 6, -1)
    reg = 1e-2 * np.repeat(1.0 + (np.maximum(z.reshape(T, -1), 0.0) / HOVER_SCALE_M) ** 2, 4, axis=1)
    selx = np.repeat(selc, 4, axis=1)
    if exact:
        lam = np.zeros(selx.shape)
        for t in np.flatnonzero(selc.any(axis=1)):
            cols = np.flatnonzero(selx[t])
            lam[t, cols] = _nonneg_lsq(A[t][:, cols], qfrc[t, :6], reg[t, cols])
    else:
        lam = _nonneg_lsq_batch(A, qfrc[:, :6], np.where(selx, 1.0 / reg**2, 0.0))
    f = lam.reshape(T, -1, 4) @ edges  # (T, n, 3) corner forces, world
    # Their generalised force, per foot body: J_pᵀ F + J_rᵀ M with M the moment about the body origin.
    fg = f.reshape(T, G, 4, 3)
    F_b = fg.sum(axis=2)
    M_b = np.cross(r, fg).sum(axis=2)
    gen = (np.einsum("tgkv,tgk->tv", jac[:, :, 0], F_b, optimize=True)
           + np.einsum("tgkv,tgk->tv", jac[:, :, 1], M_b, optimize=True))
    res = qfrc[:, :6] - gen[:, :6]
    tau = qfrc - gen
    own = np.repeat(side, 4)
    cf = np.stack([f[:, own == k].sum(axis=1) for k in range(2)], axis=1)
    return InverseDynamics(qvel, qacc, qfrc, cf, res, tau)


def reference_kinematics(humanoid: Humanoid, qpos: F) -> tuple[F, F]:
    """One kinematics pass over ``qpos (T, nq)``: ``(T,)`` lowest foot point (m) and ``(T,)`` trunk tilt
    from vertical (rad)."""
    m = humanoid.model
    d = mujoco.MjData(m)
    geoms, sizes = foot_geometry(humanoid, m)
    torso = m.body("torso").id
    T = qpos.shape[0]
    g0, g1 = int(geoms.min()), int(geoms.max()) + 1  # copy a contiguous block per frame (a memcpy)
    gp = np.empty((T, g1 - g0, 3))
    gm = np.empty((T, g1 - g0, 9))
    cz = np.empty(T)
    kin, qp, xp, xm, tz = mujoco.mj_kinematics, d.qpos, d.geom_xpos[g0:g1], d.geom_xmat[g0:g1], d.xmat[torso]
    for t in range(T):
        qp[:] = qpos[t]
        kin(m, d)
        gp[t] = xp
        gm[t] = xm
        cz[t] = tz[8]
    sel = geoms - g0
    low = feet_from(gp[:, sel], gm[:, sel], sizes)[..., 2].min(axis=(1, 2))
    return low, np.arccos(np.clip(cz, -1.0, 1.0))


def floor_drift(humanoid: Humanoid, qpos: F, fps: float, *, lowest: F | None = None) -> F:
    """``(T,)`` height (m) of the floor a trajectory walks on, as its feet show it.

    Mocap floors are rarely level with the grounded clip's z = 0: a tilted capture volume makes the feet
    sink or hover by centimetres over a few metres (the shared CMU walks climb 4-10 cm in 2.5 s). The
    estimate is the morphological opening (running minimum, then running maximum, both over
    :data:`FLOOR_WINDOW_S`) of the lowest foot point: it follows a sloping floor without lag and drops
    the bumps of flight phases shorter than the window; then Gaussian-smoothed (:data:`FLOOR_SMOOTH_S`).
    Physical playback subtracts it from the reference root height, so the real, level floor meets
    the feet. ``lowest`` is the ``(T,)`` lowest foot point when already known.
    """
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    low = reference_kinematics(humanoid, qpos)[0] if lowest is None else lowest
    n = max(1, round(FLOOR_WINDOW_S * fps))
    opened = maximum_filter1d(minimum_filter1d(low, n, mode="nearest"), n, mode="nearest")
    return gaussian_filter1d(opened, FLOOR_SMOOTH_S * fps, mode="nearest")


def _lerp_rows(A: F, fi: F) -> F:
    """Rows of ``A (T, ...)`` at fractional indices ``fi``, linearly interpolated (clamped)."""
    T = A.shape[0]
    if T == 1:
        return np.repeat(A, fi.shape[0], axis=0)
    i0 = np.clip(np.floor(fi).astype(np.int64), 0, T - 2)
    w = np.clip(fi - i0, 0.0, 1.0).reshape(-1, *([1] * (A.ndim - 1)))
    return A[i0] * (1.0 - w) + A[i0 + 1] * w


def _interp_rows(t_src: F, A: F, t_dst: F) -> F:
    """Rows of ``A`` sampled at increasing times ``t_src``, linearly interpolated at ``t_dst``."""
    if t_src.shape[0] == 1:
        return np.repeat(A, t_dst.shape[0], axis=0)
    i0 = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, t_src.shape[0] - 2)
    w = np.clip((t_dst - t_src[i0]) / (t_src[i0 + 1] - t_src[i0]), 0.0, 1.0)[:, None]
    return A[i0] * (1.0 - w) + A[i0 + 1] * w


def foot_geometry(humanoid: Humanoid, model: mujoco.MjModel) -> tuple[NDArray[np.int64], F]:
    """The foot box geoms of ``model`` (``(4,)`` ids, left then right, rearfoot then toes) and their
    ``(4, 3)`` half sizes, m."""
    geoms = np.array([g for s in SIDES for g in humanoid.foot_geoms[s]], dtype=np.int64)
    return geoms, model.geom_size[geoms].copy()


def feet_from(gpos: F, gmat: F, sizes: F) -> F:
    """``(T, 2, 16, 3)`` foot corners from ``(T, 4, 3)`` geom positions and ``(T, 4, 9)`` rotations."""
    T = gpos.shape[0]
    R = gmat.reshape(T, 4, 3, 3)
    local = _CORNERS[None, :, :] * sizes[:, None, :]  # (4, 8, 3)
    pts = gpos[:, :, None, :] + np.einsum("gkj,tgij->tgki", local, R, optimize=True)  # a matmul: ~15x faster
    return pts.reshape(T, 2, 16, 3)


_MODEL_CACHE: weakref.WeakKeyDictionary[Humanoid, dict[tuple[object, ...], mujoco.MjModel]] = (
    weakref.WeakKeyDictionary())


def _cached(humanoid: Humanoid, key: tuple[object, ...], build: Callable[[], mujoco.MjModel],
            ) -> mujoco.MjModel:
    """A copy of the model ``build()`` makes for ``humanoid`` and ``key``, compiled once."""
    per = _MODEL_CACHE.setdefault(humanoid, {})
    if key not in per:
        per[key] = build()
    return copy.copy(per[key])
