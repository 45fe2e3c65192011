"""Balance layer of physical playback: a SIMBICON-style controller between the mapped joint targets and
the hinge servos (Yin et al. 2007, *SIMBICON*; Coros et al. 2010, *Generalized Biped Walking Control*).

At every control tick (:data:`BALANCE_DT`) it adds offsets to the servo targets; the targets themselves
(and the tracking figures against them) are untouched. The parts:

* **Stance / swing**: from the reference's foot heights (a foot within :data:`STANCE_BAND_M` of the
  floor stands; weights blend over the band), i.e. the reference's contact timing.
* **Pelvis (trunk) orientation through the stance hip(s)**: a PD torque on the pelvis toward the
  reference's orientation (:data:`TRUNK_KP`, :data:`TRUNK_KD`) is produced by the stance hip joints
  (the reaction of a hip torque acts on the pelvis), shared between the feet by stance weight; the
  swing hip's servo torque is subtracted (``τ_stance = −τ_torso − τ_swing``).
* **Swing-hip foot placement**: ``Δθ = cd·Δd + cv·Δv`` (rad), in both horizontal directions, where
  ``Δd, Δv`` are the centre-of-mass offset from the stance foot and its velocity, minus the
  reference's: the swing thigh rotates about the horizontal axis perpendicular to the error, so the
  foot lands further in the direction the body drifts.
* **Virtual COM force** through the stance leg (Jacobian transpose over the stance leg's hips, knee and
  ankle, foot as the base): a horizontal PD force toward the reference's COM course and velocity.
* Gravity compensation is the playback's own feed-forward (``docs/physics.md``).

Everything is in world / geometry terms (joint axes from ``xaxis``), so no sign convention of the joint
table is needed. The hip torque offsets are converted to target offsets by ``/kp`` (the servos are PD on
the target) and clamped to the servo's ``forcerange``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES

F = NDArray[np.float64]

#: Control tick of the balance layer (s); the playback's segments are cut at least this often.
BALANCE_DT = 0.008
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


@dataclass(frozen=True)
class BalanceConfig:
    """Gains of the balance layer (for 70 kg, scaled with mass).

    Attributes:
        trunk_kp, trunk_kd: pelvis orientation PD, N·m/rad and N·m·s/rad.
        cd, cv: swing-hip feedback, rad per m and rad per m/s.
        com_kp, com_kd: virtual COM force, N/m and N·s/m (horizontal).
        com_max: virtual force saturation, N.
        max_hip_deg: clamp of the swing-hip offset, degrees.
    """

    trunk_kp: float = 1000.0
    trunk_kd: float = 100.0
    cd: float = 0.5
    cv: float = 0.3
    com_kp: float = 300.0
    com_kd: float = 150.0
    com_max: float = 250.0
    max_hip_deg: float = 35.0
    trunk_max: float = 250.0
    yaw_scale: float = 0.3
    clamp: float = 1.0
    swing_knee_deg: float = 0.0
    swing_hip_deg: float = 0.0


@dataclass(frozen=True, eq=False)
class BalanceReference:
    """Reference quantities at the playback's segment bounds.

    Attributes:
        stance: ``(B, 2)`` stance weight of the left / right foot (0 swing .. 1 stance).
        com: ``(B, 3)`` reference COM (m); ``com_vel``: ``(B, 3)`` its velocity (m/s).
        foot: ``(B, 2, 3)`` reference foot body positions (m).
        quat: ``(B, 4)`` reference pelvis orientation (wxyz).
    """

    stance: F
    com: F
    com_vel: F
    foot: F
    quat: F


def balance_reference(humanoid: Humanoid, qtgt: F, fps: float, fi: F) -> BalanceReference:
    """What the balance layer needs of the (floor-corrected) reference ``qtgt (T, nq)`` at ``fps``,
    sampled at fractional frames ``fi (B,)``."""
    from simglove.sim.physical import _feet_from, _foot_geometry, _lerp_rows

    m = humanoid.model
    d = mujoco.MjData(m)
    geoms, sizes = _foot_geometry(humanoid, m)
    feet_b = [m.body(f"{s}_foot").id for s in SIDES]
    T = qtgt.shape[0]
    gp = np.empty((T, geoms.shape[0], 3))
    gm = np.empty((T, geoms.shape[0], 9))
    com = np.empty((T, 3))
    foot = np.empty((T, 2, 3))
    for t in range(T):
        d.qpos[:] = qtgt[t]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        gp[t] = d.geom_xpos[geoms]
        gm[t] = d.geom_xmat[geoms]
        com[t] = d.subtree_com[0]
        foot[t] = d.xpos[feet_b]
    h = _feet_from(gp, gm, sizes)[..., 2].min(axis=2)  # (T, 2) lowest corner per foot
    h = h - h.min(axis=1, keepdims=True).clip(max=0.0)  # a sunk clip frame: relative to its lowest
    st = np.clip(2.0 - h / STANCE_BAND_M, 0.0, 1.0)
    if T > 1:  # a low foot that moves is swinging (the clip's swing feet may skim the floor)
        sp = np.linalg.norm(np.gradient(foot[..., :2], 1.0 / fps, axis=0), axis=-1)
        st *= np.clip((STANCE_SPEED_MAX - sp) / (STANCE_SPEED_MAX - STANCE_SPEED_MIN), 0.0, 1.0)
    none = st.sum(axis=1) == 0  # flight: keep the lower foot as the reference one, weight 0
    del none
    if T > 1:
        from scipy.ndimage import gaussian_filter1d

        com = gaussian_filter1d(com, COM_SMOOTH_S * fps, axis=0, mode="nearest")
        cv = np.gradient(com, 1.0 / fps, axis=0)
    else:
        cv = np.zeros_like(com)
    quat = _lerp_rows(qtgt[:, 3:7], fi)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return BalanceReference(_lerp_rows(st, fi), _lerp_rows(com, fi), _lerp_rows(cv, fi),
                            _lerp_rows(foot, fi), quat)


def _quat_mat(q: F) -> F:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class BalanceController:
    """The per-tick balance feedback; :meth:`offsets` returns the hinge target offsets (actuator
    order, rad) for the current state."""

    def __init__(self, humanoid: Humanoid, m: mujoco.MjModel, ref: BalanceReference,
                 cfg: BalanceConfig | None = None) -> None:
        self.cfg = cfg or BalanceConfig()
        self.ref = ref
        s = float(np.sum(m.body_mass)) / 70.0
        c = self.cfg
        self.trunk_kp, self.trunk_kd = c.trunk_kp * s, c.trunk_kd * s
        self.com_kp, self.com_kd, self.com_max = c.com_kp * s, c.com_kd * s, c.com_max * s
        self.max_hip = np.radians(c.max_hip_deg)
        self.trunk_max = c.trunk_max * s
        self.swing_knee, self.swing_hip = np.radians(c.swing_knee_deg), np.radians(c.swing_hip_deg)
        nh = humanoid.actuator_of_hinge.shape[0]
        self.nh = nh
        act_of_joint = {}
        for a in range(nh):
            act_of_joint[int(m.actuator_trnid[a, 0])] = a
        self.hip_j = np.array([[m.joint(f"{sd}_hip_{k}").id for k in ("flex", "add", "rot")]
                               for sd in SIDES])  # (2, 3)
        self.leg_j = np.array([[m.joint(f"{sd}_{k}").id for k in
                                ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex", "ankle_inv")]
                               for sd in SIDES])  # (2, 6)
        self.hip_a = np.vectorize(act_of_joint.get)(self.hip_j)
        self.leg_a = np.vectorize(act_of_joint.get)(self.leg_j)
        self.kp = m.actuator_gainprm[:nh, 0].copy()
        self.lim = m.actuator_forcerange[:nh, 1].copy()
        self.foot_b = np.array([m.body(f"{sd}_foot").id for sd in SIDES])
        self.pelvis = m.body("pelvis").id
        self.prev_com: F | None = None
        self.com_vel = np.zeros(3)
        self.off = np.zeros(nh)
        self.last = {"trunk_torque": np.zeros(3), "com_force": np.zeros(3), "swing": np.zeros(3)}

    def offsets(self, d: mujoco.MjData, s: int, tick_s: float) -> F:
        """Target offsets (actuator order, rad) at segment ``s``; ``d`` holds a state after
        ``mj_step1`` or a step (positions, ``xaxis``, ``xanchor``, ``subtree_com`` current)."""
        r = self.ref
        c = self.cfg
        off = self.off
        off[:] = 0.0
        com = d.subtree_com[0].copy()
        if self.prev_com is None:
            self.com_vel = r.com_vel[s].copy()
        elif tick_s > 0:
            v = (com - self.prev_com) / tick_s
            self.com_vel += min(1.0, tick_s / 0.02) * (v - self.com_vel)  # ~20 ms low-pass
        self.prev_com = com
        st = r.stance[s]
        tot = st.sum()
        w = st / tot if tot > 0 else np.zeros(2)
        feet = d.xpos[self.foot_b]  # (2, 3)
        # Pelvis orientation PD (world torque on the pelvis).
        R = d.xmat[self.pelvis].reshape(3, 3)
        Re = _quat_mat(r.quat[s]) @ R.T
        err = 0.5 * np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]])
        omega = R @ d.qvel[3:6]
        tau_p = self.trunk_kp * err - self.trunk_kd * omega
        tau_p[2] *= c.yaw_scale
        nt = np.linalg.norm(tau_p)
        if nt > self.trunk_max:
            tau_p *= self.trunk_max / nt
        self.last["trunk_torque"] = tau_p
        # Virtual COM force (horizontal), toward the reference COM relative to the stance feet.
        if tot > 0:
            sf = w @ feet
            sf_ref = w @ r.foot[s]
            dd = (com - sf) - (r.com[s] - sf_ref)
        else:
            dd = np.zeros(3)
        dv = self.com_vel - r.com_vel[s]
        dd[2] = dv[2] = 0.0
        Fv = -self.com_kp * dd - self.com_kd * dv
        n = np.linalg.norm(Fv)
        if n > self.com_max:
            Fv *= self.com_max / n
        self.last["com_force"] = Fv
        ax = d.xaxis
        anc = d.xanchor
        for k in range(2):
            if w[k] <= 0:
                continue
            # Stance hips carry the pelvis torque: the reaction of hip torque τ_j a_j on the pelvis
            # is -τ_j a_j.
            hj = self.hip_j[k]
            tq = -(ax[hj] @ tau_p) * w[k]
            # Virtual force through the leg, foot as base: joint torque -((p_com - p_j) × F)·a_j.
            lj = self.leg_j[k]
            tf = -np.einsum("ij,ij->i", np.cross(com - anc[lj], Fv), ax[lj]) * w[k]
            tf[:3] += tq
            off[self.leg_a[k]] += tf / self.kp[self.leg_a[k]]
        # Swing-hip placement feedback for a foot not in stance, relative to the stance foot.
        if tot > 0:
            k_st = int(np.argmax(st))
            for k in range(2):
                if st[k] >= 1.0 or k == k_st:
                    continue
                dd_s = (com - feet[k_st]) - (r.com[s] - r.foot[s][k_st])
                e = c.cd * dd_s + c.cv * dv
                e[2] = 0.0
                rot = np.array([e[1], -e[0], 0.0])  # (e × ẑ): the foot moves along e
                nr = np.linalg.norm(rot)
                if nr > self.max_hip:
                    rot *= self.max_hip / nr
                hj = self.hip_j[k][:2]
                off[self.hip_a[k][:2]] += (ax[hj] @ rot) * (1.0 - st[k])
                # Clearance: a swing foot that skims the floor in the clip catches it in physics.
                off[self.leg_a[k][3]] += self.swing_knee * (1.0 - st[k])
                off[self.leg_a[k][0]] += self.swing_hip * (1.0 - st[k])
                self.last["swing"] = rot
        # Keep within the servo's torque range.
        np.clip(off, -c.clamp * self.lim / self.kp, c.clamp * self.lim / self.kp, out=off)
        return off
