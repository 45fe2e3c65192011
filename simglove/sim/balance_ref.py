"""What the balance layer needs of the reference, at the playback's segment bounds: stance weights of
the clip's feet, its COM course and speed, foot positions, pelvis orientation, and (optionally) the
offsets to a smoothed copy of the clip (:func:`balance_reference`). Used by
:mod:`simglove.sim.balance`, which re-exports all of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES
from simglove.motion.rotations import quat_continuous

F = NDArray[np.float64]

#: A reference foot this low (m, lowest corner above the clip floor) stands fully; weight fades to 0 at
#: twice the band.
STANCE_BAND_M = 0.02
#: Gaussian smoothing (s, sigma) of the reference COM course: a kinematic clip's intra-step COM motion
#: is often unphysical (the built-in walk's forward speed swings 0.5-2.7 m/s every step); the balance
#: layer tracks the course and speed the motion asks for, about one step's average.
COM_SMOOTH_S = 0.25
#: A reference foot moving slower than this (m/s, horizontally) stands fully; faster than the max, it
#: swings.
STANCE_SPEED_MIN = 0.25
STANCE_SPEED_MAX = 0.6
#: Window (s) over which the COM course's edge velocity is fitted (least squares) for the padding
#: before smoothing. The built-in walk's COM speed swings 0.5-2.7 m/s within a step: over 0.2 s (the
#: first version) the start speed of the course was 0.8-1.8 m/s depending on where in the step the
#: clip starts; over 1.5 s it is 1.28-1.33 m/s.
COM_PAD_FIT_S = 1.5
#: Gaussian smoothing (s, sigma) of the reference the balance layer plays (:func:`balance_reference`):
#: the glove-edited clips jump between frames (root height by 5 cm, joints at 30-65 rad/s in one
#: frame); the layer offsets the servo targets to the smoothed angles and velocity leads and takes the
#: stance, course and orientation from the smoothed clip. ``BalanceConfig.ref_smooth_s`` overrides it.
REF_SMOOTH_S = 0.05


@dataclass(frozen=True, eq=False)
class BalanceReference:
    """Reference quantities at the playback's segment bounds.

    Attributes:
        stance: ``(B, 2)`` stance weight of the left / right foot (0 swing .. 1 stance).
        com: ``(B, 3)`` reference COM (m); ``com_vel``: ``(B, 3)`` its velocity (m/s).
        foot: ``(B, 2, 3)`` reference foot body positions (m).
        quat: ``(B, 4)`` reference pelvis orientation (wxyz).
        foot_z0: ``(2,)`` height of each foot body when the foot is flat on the floor (m).
        hinge_dq, hinge_dv: ``(B, H)`` smoothed minus played hinge angle (rad) and velocity (rad/s),
            hinge order (zeros without smoothing).
        smooth_s: the smoothing they were made with (s); qtgt, fps, fi: the inputs (to redo it).
        touch: ``(B, 2)`` the stance weight's height part alone (a clip foot near the floor, moving or
            not: heel strikes and push-offs, which the speed test counts as swinging).
        foot_fwd: ``(B, 2)`` each clip foot's horizontal velocity relative to the pelvis along the COM
            course's heading (m/s; the speed of the relative velocity where the course is slower than
            0.2 m/s): negative on a planted foot, heel strike and push-off included; positive on a
            swinging one, also where it skims the floor.
        foot_pitch: ``(B, 2)`` each clip foot's pitch: the elevation of its sole box's heel-to-toe axis
            (rad, toes up positive, 0 on a flat sole; the played, smoothed clip's).
    """

    stance: F
    com: F
    com_vel: F
    foot: F
    quat: F
    foot_z0: F
    hinge_dq: F | None = None
    hinge_dv: F | None = None
    smooth_s: float = 0.0
    qtgt: F | None = None
    fps: float = 0.0
    fi: F | None = None
    touch: F | None = None
    foot_fwd: F | None = None
    foot_pitch: F | None = None


def _slope(x: F) -> F:
    """Least-squares velocity (per frame) of the rows ``x (n, 3)``."""
    t = np.arange(x.shape[0], dtype=np.float64)
    t -= t.mean()
    return (t @ (x - x.mean(axis=0))) / max(float(t @ t), 1e-12)


def smooth_reference(qtgt: F, fps: float, smooth_s: float) -> F:
    """``qtgt (T, nq)`` Gaussian-smoothed over time (sigma ``smooth_s``; root quaternion sign-aligned,
    smoothed and renormalised)."""
    from scipy.ndimage import gaussian_filter1d

    if smooth_s <= 0 or qtgt.shape[0] < 3:
        return qtgt.copy()
    sig = smooth_s * fps
    q = gaussian_filter1d(qtgt, sig, axis=0, mode="nearest")
    qq = gaussian_filter1d(quat_continuous(qtgt[:, 3:7]), sig, axis=0, mode="nearest")
    q[:, 3:7] = qq / np.linalg.norm(qq, axis=1, keepdims=True)
    return q


def _hinge_velocities(q: F, fps: float, smooth_s: float) -> F:
    """``(T, H)`` velocities of the hinge angles ``q (T, H)`` as
    :func:`~simglove.sim.reference.reference_velocities` has them (central differences, a hinge's
    ``mj_differentiatePos`` being ``(q_b − q_a) / dt``; Gaussian-smoothed), without its per-frame loop."""
    from scipy.ndimage import gaussian_filter1d

    T = q.shape[0]
    i = np.arange(T)
    a, b = np.maximum(i - 1, 0), np.minimum(i + 1, T - 1)
    v = (q[b] - q[a]) / ((b - a) / fps)[:, None]
    return gaussian_filter1d(v, smooth_s * fps, axis=0, mode="nearest") if smooth_s > 0 else v


def balance_reference(humanoid: Humanoid, qtgt: F, fps: float, fi: F,
                      smooth_s: float = 0.0) -> BalanceReference:
    """What the balance layer needs of the (floor-corrected) reference ``qtgt (T, nq)`` at ``fps``,
    sampled at fractional frames ``fi (B,)``; ``smooth_s``: taken from the clip smoothed by this much
    (:func:`smooth_reference`), with the hinge offsets to it."""
    from simglove.sim.reference import _CORNERS, SMOOTH_S, _lerp_rows, foot_geometry

    m = humanoid.model
    raw = qtgt
    hinge_dq = hinge_dv = None
    if smooth_s > 0 and qtgt.shape[0] >= 3:
        qtgt = smooth_reference(raw, fps, smooth_s)
        hq = humanoid.hinge_qpos
        # reference_velocities' hinge columns (the hinge dofs in hinge order), from the hinge angles alone
        dv = _hinge_velocities(qtgt[:, hq], fps, SMOOTH_S) - _hinge_velocities(raw[:, hq], fps, SMOOTH_S)
        hinge_dq = _lerp_rows(qtgt[:, hq] - raw[:, hq], fi)
        hinge_dv = _lerp_rows(dv, fi)
    d = mujoco.MjData(m)
    geoms, sizes = foot_geometry(humanoid, m)
    feet_b = [m.body(f"{s}_foot").id for s in SIDES]
    T = qtgt.shape[0]
    # Whole arrays copied per frame and the rows picked after: the per-frame Python work is most of the cost.
    gp_all = np.empty((T, m.ngeom, 3))
    gm_all = np.empty((T, m.ngeom, 9))
    xp_all = np.empty((T, m.nbody, 3))
    com = np.empty((T, 3))
    qpos, gxpos, gxmat, xpos, scom = d.qpos, d.geom_xpos, d.geom_xmat, d.xpos, d.subtree_com
    kinematics, com_pos = mujoco.mj_kinematics, mujoco.mj_comPos
    for t, q in enumerate(qtgt):
        qpos[:] = q
        kinematics(m, d)
        com_pos(m, d)
        gp_all[t] = gxpos
        gm_all[t] = gxmat
        com[t] = scom[0]
        xp_all[t] = xpos
    gp, gm, foot = gp_all[:, geoms], gm_all[:, geoms], xp_all[:, feet_b]
    # The rearfoot (sole) boxes, geoms 0 and 2: x along the sole heel-to-toe, its z component the pitch.
    pitch = np.arcsin(np.clip(gm[:, [0, 2], 6], -1.0, 1.0))
    # (T, 2) lowest corner per foot: feet_from's corners, their heights only (its einsum's z row)
    local = _CORNERS[None, :, :] * sizes[:, None, :]  # (G, 8, 3)
    z = gp[:, :, None, 2] + np.einsum("gkj,tgj->tgk", local, gm.reshape(T, -1, 3, 3)[:, :, 2, :])
    h = z.reshape(T, 2, -1).min(axis=2)
    h = h - h.min(axis=1, keepdims=True).clip(max=0.0)  # a sunk clip frame: relative to its lowest
    st = np.clip(2.0 - h / STANCE_BAND_M, 0.0, 1.0)
    touch = st.copy()
    if T > 1:  # a low foot that moves is swinging (the clip's swing feet may skim the floor)
        sp = np.linalg.norm(np.gradient(foot[..., :2], 1.0 / fps, axis=0), axis=-1)
        st *= np.clip((STANCE_SPEED_MAX - sp) / (STANCE_SPEED_MAX - STANCE_SPEED_MIN), 0.0, 1.0)
    if T > 1:
        from scipy.ndimage import gaussian_filter1d

        # Padded by linear extrapolation (the edge velocity held, not zeroed), smoothed, cropped.
        sig = COM_SMOOTH_S * fps
        n = int(np.ceil(3 * sig))
        k = min(T - 1, max(1, round(COM_PAD_FIT_S * fps)))
        v0, v1 = _slope(com[:k + 1]), _slope(com[-1 - k:])
        pad = np.concatenate([com[0] - v0 * np.arange(n, 0, -1)[:, None], com,
                              com[-1] + v1 * np.arange(1, n + 1)[:, None]])
        com = gaussian_filter1d(pad, sig, axis=0, mode="nearest")[n:n + T]
        cv = np.gradient(com, 1.0 / fps, axis=0)
        rel = np.gradient(foot[..., :2] - qtgt[:, None, :2], 1.0 / fps, axis=0)  # (T, 2, 2)
        sc = np.linalg.norm(cv[:, :2], axis=1)
        hd = cv[:, :2] / np.maximum(sc, 1e-9)[:, None]
        fwd = np.where(sc[:, None] > 0.2, np.einsum("tkx,tx->tk", rel, hd), np.linalg.norm(rel, axis=-1))
    else:
        cv = np.zeros_like(com)
        fwd = np.zeros((T, 2))
    quat = _lerp_rows(qtgt[:, 3:7], fi)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return BalanceReference(_lerp_rows(st, fi), _lerp_rows(com, fi), _lerp_rows(cv, fi),
                            _lerp_rows(foot, fi), quat, np.percentile(foot[..., 2], 5, axis=0),
                            hinge_dq, hinge_dv, float(smooth_s) if hinge_dq is not None else 0.0, raw,
                            float(fps), np.asarray(fi), _lerp_rows(touch, fi),
                            _lerp_rows(fwd, fi), _lerp_rows(pitch, fi))


def smooth_start(m: mujoco.MjModel, ref: BalanceReference, d: mujoco.MjData) -> None:
    """Start velocities from the smoothed reference (in place, ``mj_forward`` after): hinge and root
    angular velocities of the smoothed clip's first frame, vertical COM velocity of the course. Nothing
    without a smoothed reference (``ref.smooth_s`` 0) or with fewer than 3 frames."""
    if ref.qtgt is None or ref.smooth_s <= 0 or ref.qtgt.shape[0] < 3:
        return
    from simglove.sim.reference import reference_velocities

    n = min(ref.qtgt.shape[0], max(3, int(np.ceil(8 * ref.smooth_s * ref.fps))))
    qv = reference_velocities(m, smooth_reference(ref.qtgt[:n], ref.fps, ref.smooth_s), ref.fps)[0]
    d.qvel[3:] = qv[3:]
    d.qvel[2] = float(ref.com_vel[0, 2])
    mujoco.mj_forward(m, d)


#: The support weight (:func:`support_weights`) fades from full to none over this much of the foot's
#: forward speed relative to the pelvis (m/s), ending at ``BalanceConfig.support_fwd_v``.
SUPPORT_RAMP_V = 0.4


def support_weights(ref: BalanceReference, fwd_v: float, stance_share: float) -> tuple[F, F | None]:
    """Stance and touch weights the layer uses (``BalanceConfig.support_fwd_v`` / ``support_stance``).

    ``fwd_v > 0``: the touch weight is gated by the foot's forward speed relative to the pelvis
    (:attr:`BalanceReference.foot_fwd`; full below ``fwd_v − SUPPORT_RAMP_V``, none from ``fwd_v``) and
    never below the stance weight: a heel strike or a push-off (planted, moving backward under the
    pelvis) touches, a swing foot skimming the floor (moving forward faster than the pelvis) does not.
    ``stance_share``: the stance weight becomes ``max(stance, stance_share · support)`` (double
    support). ``fwd_v`` 0: the reference's own weights."""
    st, touch = ref.stance, ref.touch
    if fwd_v <= 0 or touch is None or ref.foot_fwd is None:
        return st, touch
    sup = np.maximum(st, touch * np.clip((fwd_v - ref.foot_fwd) / SUPPORT_RAMP_V, 0.0, 1.0))
    if stance_share > 0:
        st = np.maximum(st, np.minimum(1.0, stance_share) * sup)
    return st, sup
