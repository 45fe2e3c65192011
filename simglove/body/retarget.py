"""Retargeting: a :class:`Motion` on any biped skeleton becomes a ``(T, nq)`` qpos trajectory of the
canonical humanoid built for it.

Per frame (vectorised over frames): the pelvis takes the clip's root orientation; the torso is a least-
squares (Kabsch) fit to the clip's chest, neck and shoulder points; each limb is solved analytically so
the humanoid's knee/elbow and ankle/wrist land on the clip's (hip or shoulder twist puts the distal joint
in the hinge plane); the ankle's two hinges aim the foot at the clip's toe joint; the toe hinge pitches
toward the toe tip. Losses: the 1-DoF knee/elbow (no varus or forearm twist), the 1-DoF toe (no toe
yaw), and trunk bending inside the clip's spine chain (one lumbar joint here). :func:`fk_errors` reports
them against the clip's own forward kinematics.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from simglove.body.builder import Humanoid
from simglove.canonical import JOINT_NAMES, JOINTS, SIDES, joint
from simglove.errors import ValidationError, check_fps
from simglove.motion.motion import Motion
from simglove.motion.rotations import mat_to_quat, quat_rotate, quat_to_mat

F = NDArray[np.float64]
_EPS_TWIST = 0.005  # weight of the reference axis when a limb is nearly straight


@dataclass(frozen=True, eq=False)
class QposTrajectory:
    """A humanoid trajectory. Frame ``i`` at ``t = i / fps``.

    Attributes:
        qpos: ``(T, nq)`` generalised coordinates (free root: position m, quaternion wxyz; hinges rad).
        fps: frames per second.
        ground_offset: metres added to the root height so the feet meet the floor.
    """

    qpos: F
    fps: float
    ground_offset: float = 0.0

    def __post_init__(self) -> None:
        if np.ndim(self.qpos) != 2:
            raise ValidationError(f"QposTrajectory qpos must be (T, nq), got shape {np.shape(self.qpos)}")
        object.__setattr__(self, "fps", check_fps(self.fps, "QposTrajectory fps"))

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])


def _unit(v: F) -> F:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _euler_signs(body: str) -> tuple[str, NDArray[np.float64], list[str]]:
    """Intrinsic Euler sequence, per-axis signs and hinge names of ``body``'s hinges."""
    seq, signs, names = "", [], []
    for js in JOINTS:
        if js.body == body:
            k = int(np.argmax(np.abs(js.axis)))
            seq += "XYZ"[k]
            signs.append(float(np.sign(js.axis[k])))
            names.append(js.name)
    return seq, np.array(signs), names


def _set_ball(q: dict[str, F], body: str, R_local: F) -> None:
    seq, signs, names = _euler_signs(body)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock warnings (e.g. a T-pose shoulder)
        ang = Rotation.from_matrix(R_local).as_euler(seq)
    for i, n in enumerate(names):
        q[n] = ang[:, i] * signs[i]


def _hinge_frame(d1: F, d2: F, y_ref: F, flip: float) -> tuple[F, F]:
    """Limb frame ``(T, 3, 3)`` whose -z is ``d1`` and whose hinge plane holds ``d2``; and the angle.

    ``flip`` = +1 when positive flexion is a rotation about +y (knee), -1 about -y (elbow).
    """
    c = flip * np.cross(d1, d2)
    y_perp = _unit(y_ref - np.sum(y_ref * d1, -1, keepdims=True) * d1)
    c = np.where(np.sum(c * y_perp, -1, keepdims=True) < 0, -c, c)  # hyperextension keeps the twist
    y = c + _EPS_TWIST * y_perp
    y = _unit(y - np.sum(y * d1, -1, keepdims=True) * d1)
    z = -d1
    x = np.cross(y, z)
    R = np.stack([x, y, z], axis=-1)
    ang = np.arctan2(np.sum(np.cross(d1, d2) * y, -1) * flip, np.sum(d1 * d2, -1))
    return R, ang


def _rot_y(a: F) -> F:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    R[..., 0, 0] = c
    R[..., 0, 2] = s
    R[..., 1, 1] = 1.0
    R[..., 2, 0] = -s
    R[..., 2, 2] = c
    return R


def _aim_flex_axis(v0: F, axis: F, target: F) -> tuple[F, F]:
    """Angles (α about y, then β about unit ``axis``) with ``Ry(α) R_axis(β) v0`` along ``target``.

    ``Ry`` keeps the y component, so β alone must match it: ``A cos β + B sin β + C = t_y`` (Rodrigues);
    α then turns the result onto the target in the x-z plane. Unreachable targets take the nearest β.
    """
    t = _unit(target) * np.linalg.norm(v0)
    av = float(axis @ v0)
    A = v0[1] - axis[1] * av
    B = float(np.cross(axis, v0)[1])
    C = axis[1] * av
    r = np.hypot(A, B)
    phi = np.arctan2(B, A)
    ac = np.arccos(np.clip((t[:, 1] - C) / r, -1.0, 1.0))
    b1 = (phi + ac + np.pi) % (2 * np.pi) - np.pi
    b2 = (phi - ac + np.pi) % (2 * np.pi) - np.pi
    beta = np.where(np.abs(b1) < np.abs(b2), b1, b2)
    v1 = (np.cos(beta)[:, None] * v0 + np.sin(beta)[:, None] * np.cross(axis, v0)
          + (1 - np.cos(beta))[:, None] * axis * av)
    alpha = np.arctan2(t[:, 0], t[:, 2]) - np.arctan2(v1[:, 0], v1[:, 2])
    return (alpha + np.pi) % (2 * np.pi) - np.pi, beta


def _kabsch(a: F, b: F) -> F:
    """``(T, 3, 3)`` rotations minimising ``sum |R a_i - b_i|^2``; a ``(N, 3)``, b ``(T, N, 3)``."""
    Hm = np.einsum("ni,tnj->tij", a, b)
    U, _, Vt = np.linalg.svd(Hm)
    d = np.sign(np.linalg.det(np.einsum("tji,tkj->tik", Vt, U)))
    D = np.zeros((len(d), 3, 3))
    D[:, 0, 0] = 1
    D[:, 1, 1] = 1
    D[:, 2, 2] = d
    return np.einsum("tji,tjk,tlk->til", Vt, D, U)


def _tip_path(motion: Motion, gpos: F, gquat: F, joint: int) -> F:
    """``(T, 3)`` path of the segment tip below ``joint`` (its End Site or first child), rigid with it."""
    from simglove.body.dims import _tip

    rest = motion.skeleton.rest_positions()
    tip = _tip(motion.skeleton, rest, joint)
    off = (tip - rest[joint]) if tip is not None else np.zeros(3)
    return gpos[:, joint] + quat_rotate(gquat[:, joint], off)


def _rodrigues(axis: F, angle: F) -> F:
    """``(T, 3, 3)`` rotations by ``angle`` about unit world ``axis`` (T, 3)."""
    K = np.zeros((*axis.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2] = -axis[..., 2], axis[..., 1]
    K[..., 1, 0], K[..., 1, 2] = axis[..., 2], -axis[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -axis[..., 1], axis[..., 0]
    a = angle[..., None, None]
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)


def _solve_leg(
    q: dict[str, F], s: str, d: object, P: dict[str, F], R_pel: F, pel: F, motion: Motion,
    gpos: F, gquat: F, roles: dict[str, int],
) -> None:
    """Hip (3), knee, ankle (2) and toe angles of one leg.

    The hip twist first puts the ankle in the knee's hinge plane; the ankle's two hinges then aim the foot
    at the clip's toe joint. The ankle can only reach a few centimetres sideways, so a remaining toe miss
    is shared with the hip twist by least squares: twisting the leg about the thigh axis moves the toe a
    lot and, with the knee nearly straight, the ankle hardly at all.
    """
    hip = pel + np.einsum("tij,j->ti", R_pel, d.hip[s])
    d1 = _unit(P[f"{s}_knee"] - hip)
    knee = hip + d.thigh[s] * d1
    d2 = _unit(P[f"{s}_ankle"] - knee)
    R_th, q[f"{s}_knee"] = _hinge_frame(d1, d2, R_pel[:, :, 1], +1.0)
    toe_src = (P[f"{s}_toe"] if f"{s}_toe" in roles
               else _tip_path(motion, gpos, gquat, roles[f"{s}_ankle"]))
    inv_axis = np.array(joint(f"{s}_ankle_inv").axis)
    for it in range(3):
        R_sh = R_th @ _rot_y(q[f"{s}_knee"])
        ankle = knee + d.shin[s] * R_sh[:, :, 2] * -1.0
        f_s = np.einsum("tji,tj->ti", R_sh, toe_src - ankle)
        alpha, beta = _aim_flex_axis(d.toe[s], inv_axis, f_s)
        R_ft = R_sh @ _rot_y(alpha) @ _rodrigues(np.broadcast_to(inv_axis, f_s.shape), beta)
        toe = ankle + np.einsum("tij,j->ti", R_ft, d.toe[s])
        if it == 2:
            break
        a = np.cross(d1, ankle - hip)
        b = np.cross(d1, toe - hip)
        delta = np.sum(b * (toe_src - toe), -1) / (np.sum(a * a, -1) + np.sum(b * b, -1) + 1e-9)
        R_th = _rodrigues(d1, delta) @ R_th
    _set_ball(q, f"{s}_thigh", np.einsum("tji,tjk->tik", R_pel, R_th))
    q[f"{s}_ankle_flex"] = -alpha  # the flexion axis is -y
    q[f"{s}_ankle_inv"] = beta
    if f"{s}_toe" in roles:
        tip = _tip_path(motion, gpos, gquat, roles[f"{s}_toe"])
        v = np.einsum("tji,tj->ti", R_ft, tip - toe)
        v0 = d.toe_tip[s]
        u = _unit(np.array([v0[0], v0[1], 0.0]))  # the toe's horizontal axis; yaw is not a DoF
        pitch = np.arctan2(v @ u, v[:, 2]) - np.arctan2(v0 @ u, v0[2])
        q[f"{s}_toe"] = -((pitch + np.pi) % (2 * np.pi) - np.pi)
    else:
        q[f"{s}_toe"] = np.zeros(pel.shape[0])


def retarget(
    motion: Motion, humanoid: Humanoid, roles: dict[str, int], *, ground: bool = True
) -> QposTrajectory:
    """Joint coordinates of ``humanoid`` following ``motion`` (whose joints ``roles`` names)."""
    d = humanoid.dims
    gpos, gquat = motion.skeleton.forward_kinematics(motion.root_pos, motion.rotations)
    T = motion.n_frames
    P = {r: gpos[:, j] for r, j in roles.items()}
    G = {r: quat_to_mat(gquat[:, j]) for r, j in roles.items()}
    R0 = d.rest_rotation
    q: dict[str, F] = {}

    R_pel = G["pelvis"] @ R0
    pel = P["pelvis"]
    lumbar_src = P["spine_base"] if "spine_base" in roles else pel
    lumbar = pel + np.einsum("tij,j->ti", R_pel, d.lumbar)
    pts_c = np.stack([d.chest, d.neck, d.shoulder["left"], d.shoulder["right"]])
    neck_src = P["neck"] if "neck" in roles else 0.5 * (P["chest"] + P["head"])
    pts_s = np.stack([P["chest"], neck_src, P["left_shoulder"], P["right_shoulder"]], 1)
    R_tor = _kabsch(pts_c, pts_s - lumbar_src[:, None])
    _set_ball(q, "torso", np.einsum("tji,tjk->tik", R_pel, R_tor))
    R_head = G["head"] @ R0
    _set_ball(q, "head", np.einsum("tji,tjk->tik", R_tor, R_head))

    for s in SIDES:
        _solve_leg(q, s, d, P, R_pel, pel, motion, gpos, gquat, roles)
        # Arm.
        sh = lumbar + np.einsum("tij,j->ti", R_tor, d.shoulder[s])
        d1 = _unit(P[f"{s}_elbow"] - sh)
        elbow = sh + d.upper_arm[s] * d1
        d2 = _unit(P[f"{s}_wrist"] - elbow)
        R_ua, q[f"{s}_elbow"] = _hinge_frame(d1, d2, R_tor[:, :, 1], -1.0)
        _set_ball(q, f"{s}_upper_arm", np.einsum("tji,tjk->tik", R_tor, R_ua))

    qpos = np.zeros((T, humanoid.model.nq))
    qpos[:, 0:3] = pel
    qpos[:, 3:7] = mat_to_quat(R_pel)
    lo_hi = np.array([js.range for js in JOINTS])
    for i, name in enumerate(JOINT_NAMES):
        qpos[:, humanoid.hinge_qpos[i]] = np.clip(q[name], lo_hi[i, 0], lo_hi[i, 1])
    traj = QposTrajectory(qpos=qpos, fps=motion.fps)
    return ground_trajectory(humanoid, traj) if ground else traj


def foot_lowest_z(humanoid: Humanoid, qpos: F) -> F:
    """``(T, 2)`` lowest point (m) of the left and right foot geometry per frame (boxes: lowest corner)."""
    m = humanoid.model
    data = mujoco.MjData(m)
    T = qpos.shape[0]
    ids = [np.asarray(humanoid.foot_geoms[s]) for s in SIDES]
    allg = np.concatenate(ids)
    g0, g1 = int(allg.min()), int(allg.max()) + 1  # copy a contiguous block per frame (a memcpy)
    xp = np.empty((T, g1 - g0, 3))
    xm = np.empty((T, g1 - g0, 9))
    kin, xpos, xmat, qp = mujoco.mj_kinematics, data.geom_xpos[g0:g1], data.geom_xmat[g0:g1], data.qpos
    for t in range(T):
        qp[:] = qpos[t]
        kin(m, data)
        xp[t] = xpos
        xm[t] = xmat
    sel = allg - g0
    # A box's lowest corner: its centre minus the half-sizes projected on world z.
    low = xp[:, sel, 2] - np.einsum("tgj,gj->tg", np.abs(xm[:, sel, 6:9]), m.geom_size[allg])
    out = np.empty((T, 2))
    a = 0
    for k, g in enumerate(ids):
        out[:, k] = low[:, a:a + g.size].min(axis=1)
        a += g.size
    return out


def ground_trajectory(humanoid: Humanoid, traj: QposTrajectory, percentile: float = 5.0) -> QposTrajectory:
    """Shift the root height so the feet meet the floor: the ``percentile`` of the per-frame lowest
    foot point goes to z = 0 (robust to a few frames of mocap floor noise)."""
    low = foot_lowest_z(humanoid, traj.qpos).min(axis=1)
    off = -float(np.percentile(low, percentile))
    qpos = traj.qpos.copy()
    qpos[:, 2] += off
    return QposTrajectory(qpos=qpos, fps=traj.fps, ground_offset=traj.ground_offset + off)


#: Humanoid point (body origin or site) that corresponds to each skeleton role.
FK_PAIRS: tuple[tuple[str, str, str], ...] = (
    ("torso", "body", "spine_base"),
    ("head", "body", "neck"),
    *(
        (f"{s}_{b}", kind, f"{s}_{r}")
        for s in SIDES
        for b, kind, r in (
            ("thigh", "body", "hip"), ("shin", "body", "knee"), ("foot", "body", "ankle"),
            ("toes", "body", "toe"), ("upper_arm", "body", "shoulder"), ("forearm", "body", "elbow"),
            ("wrist", "site", "wrist"),
        )
    ),
)


def fk_errors(
    motion: Motion, humanoid: Humanoid, roles: dict[str, int], traj: QposTrajectory
) -> dict[str, tuple[float, float]]:
    """Per role, (mean, max) distance in metres between MuJoCo's ``mj_kinematics`` positions of the
    humanoid following ``traj`` and the clip's own forward kinematics (ground offset removed)."""
    m = humanoid.model
    data = mujoco.MjData(m)
    gpos = motion.global_positions()
    pairs = [(n, k, r) for n, k, r in FK_PAIRS if r in roles]
    err = np.empty((traj.n_frames, len(pairs)))
    for t in range(traj.n_frames):
        data.qpos[:] = traj.qpos[t]
        data.qpos[2] -= traj.ground_offset
        mujoco.mj_kinematics(m, data)
        for i, (name, kind, role) in enumerate(pairs):
            x = data.xpos[m.body(name).id] if kind == "body" else data.site_xpos[m.site(name).id]
            err[t, i] = np.linalg.norm(x - gpos[t, roles[role]])
    return {r: (float(err[:, i].mean()), float(err[:, i].max())) for i, (_, _, r) in enumerate(pairs)}
