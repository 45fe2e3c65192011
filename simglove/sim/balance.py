"""Balance layer of physical playback: a SIMBICON-style controller between the mapped joint targets and
the hinge servos (Yin et al. 2007, *SIMBICON*; Coros et al. 2010, *Generalized Biped Walking Control*).

At every control tick (:data:`BALANCE_DT`) it adds offsets to the servo targets; the targets themselves
(and the tracking figures against them) are untouched. The parts:

* **Stance / swing**: the reference's contact timing -- a reference foot within :data:`STANCE_BAND_M`
  of the floor and slower than :data:`STANCE_SPEED_MIN` stands (weights blend over the bands) --
  decides which leg swings; which feet carry the trunk torque and the virtual force is what the
  simulated feet do (near the floor), since a lagging body's feet land later than the clip's.
* **Pelvis (trunk) orientation through the stance hip(s)**: a PD torque on the pelvis toward the
  reference's orientation (``trunk_kp``, ``trunk_kd``) is produced by the stance hip joints (the
  reaction of a hip torque acts on the pelvis), shared between the feet by stance weight. (Subtracting
  the swing hip's torque, ``τ_stance = −τ_torso − τ_swing``, was tried: no better.)
* **Swing-hip foot placement**: ``Δθ = cd·Δd + cv·Δv`` (rad), in both horizontal directions, where
  ``Δd, Δv`` are the centre-of-mass offset from the stance foot and its velocity, minus the
  reference's course (:data:`COM_SMOOTH_S`): the swing thigh rotates about the horizontal axis
  perpendicular to the error, so the foot lands further in the direction the body drifts; the pelvis's
  orientation error is added (the swing thigh is held in the world frame), and a fixed extra knee /
  hip flexion gives the swing foot clearance.
* **Virtual COM force** through the stance leg (Jacobian transpose over the stance leg's hips, knee and
  ankle, foot as the base): a horizontal PD force toward the reference's COM course and velocity.
* Gravity compensation is the playback's own feed-forward (``docs/physics.md``).
* **Swing toes and soles** (both modes): the swing foot is turned toes-up (``swing_ankle_deg``), the
  clearance acts only while the swing foot is low (``clear_m``), and a reference foot near the floor is
  levelled in roll (``sole_level``, :mod:`simglove.sim.balance_sole`); the swing-leg offsets are
  :class:`~simglove.sim.balance_swing.SwingPlacement`.

``BalanceConfig(mode="wrench")`` (the default) replaces the trunk torque and the virtual force by a
desired centroidal wrench distributed over the simulated contact points inside friction pyramids
(:mod:`simglove.sim.wrench`; :class:`~simglove.sim.balance_wrench.WrenchMode` holds that tick, its
solver :class:`~simglove.sim.wrench_tick.WrenchTick`); the swing-hip placement is kept.

The configuration, :class:`BalanceConfig`, lives in :mod:`simglove.sim.balance_config` (re-exported
here).

Everything is in world / geometry terms (joint axes from ``xaxis``), so no sign convention of the joint
table is needed. The hip torque offsets are converted to target offsets by ``/kp`` (the servos are PD on
the target) and clamped to the servo's ``forcerange``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES
from simglove.sim.balance_config import BALANCE_DT, BALANCE_MODES, BalanceConfig  # noqa: F401 (re-exported)
from simglove.sim.balance_ref import (  # noqa: F401 (re-exported)
    COM_SMOOTH_S,
    REF_SMOOTH_S,
    STANCE_BAND_M,
    STANCE_SPEED_MAX,
    STANCE_SPEED_MIN,
    BalanceReference,
    balance_reference,
    smooth_reference,
    smooth_start,
    support_weights,
)
from simglove.sim.balance_sole import sole_level_offsets
from simglove.sim.balance_swing import SwingPlacement
from simglove.sim.balance_wrench import WrenchMode
from simglove.sim.clock import ClockWarp
from simglove.sim.wrench_tick import index_span

F = NDArray[np.float64]


class BalanceController(WrenchMode, ClockWarp, SwingPlacement):
    """The per-tick balance feedback; :meth:`offsets` returns the hinge target offsets (actuator
    order, rad) for the current state (``mode="wrench"``:
    :class:`~simglove.sim.balance_wrench.WrenchMode`)."""

    #: ``mode="wrench"``: the per-tick solver :class:`~simglove.sim.wrench_tick.WrenchTick` (False: the
    #: reference functions of :mod:`simglove.sim.wrench`, ~10× slower, equal to rounding; tests).
    fast_tick = True

    def __init__(self, humanoid: Humanoid, m: mujoco.MjModel, ref: BalanceReference,
                 cfg: BalanceConfig | None = None, tau_ff: F | None = None) -> None:
        self.cfg = cfg or BalanceConfig()
        c = self.cfg
        self.m = m
        self._started = not c.smooth_start
        sm = c.ref_smooth_s
        if sm is None:
            sm = REF_SMOOTH_S if c.mode == "wrench" else 0.0
        if ref.qtgt is not None and ref.fi is not None and abs(sm - ref.smooth_s) > 1e-12:
            ref = balance_reference(humanoid, ref.qtgt, ref.fps, ref.fi, smooth_s=sm)
        self.ref = ref
        s = float(np.sum(m.body_mass)) / 70.0
        self.trunk_kp, self.trunk_kd = c.trunk_kp * s, c.trunk_kd * s
        self.com_kp, self.com_kd, self.com_max = c.com_kp * s, c.com_kd * s, c.com_max * s
        self.max_hip = np.radians(c.max_hip_deg)
        self.trunk_max = c.trunk_max * s
        self.swing_knee, self.swing_hip = np.radians(c.swing_knee_deg), np.radians(c.swing_hip_deg)
        nh = humanoid.actuator_of_hinge.shape[0]
        self.nh = nh
        self.act_of_joint = {int(m.actuator_trnid[a, 0]): a for a in range(nh)}
        self.hip_j = np.array([[m.joint(f"{sd}_hip_{k}").id for k in ("flex", "add", "rot")]
                               for sd in SIDES])  # (2, 3)
        self.leg_j = np.array([[m.joint(f"{sd}_{k}").id for k in
                                ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex", "ankle_inv")]
                               for sd in SIDES])  # (2, 6)
        self.hip_a = np.vectorize(self.act_of_joint.get)(self.hip_j)
        self.leg_a = np.vectorize(self.act_of_joint.get)(self.leg_j)
        self.kp = m.actuator_gainprm[:nh, 0].copy()
        self.lim = m.actuator_forcerange[:nh, 1].copy()
        self.foot_b = np.array([m.body(f"{sd}_foot").id for sd in SIDES])
        self.foot_bl = self.foot_b.tolist()
        self.toe_b = np.array([m.body(f"{sd}_toes").id for sd in SIDES])
        self.toe_bl = self.toe_b.tolist()
        self.swing_ankle = math.radians(c.swing_ankle_deg)
        self.pelvis = m.body("pelvis").id
        self.prev_com: tuple[float, float] | None = None
        self.vx = self.vy = 0.0
        self.off = np.zeros(nh)
        self.leg_flat = self.leg_j.reshape(-1)
        # Each leg's joint rows of xaxis: a slice where the ids are consecutive (a view, not a copy).
        self.leg_rows = [index_span(self.leg_j[k]) for k in range(2)]
        self.leg_act = self.leg_a.reshape(-1)
        self.leg_act_l = self.leg_act.tolist()
        self.hip_rows = np.array([0, 1, 2, 6, 7, 8])
        self.inv_kp_leg = 1.0 / self.kp[self.leg_act]
        self.max_off = c.clamp * self.lim / self.kp
        self.neg_max_off = -self.max_off
        act = humanoid.actuator_of_hinge
        self.base = np.zeros((ref.stance.shape[0], nh))  # (B, nh) smoothing offsets, actuator order
        if ref.hinge_dq is not None:
            kv = -m.actuator_biasprm[:nh, 2]
            self.base[:, act] = ref.hinge_dq + (kv[act] / self.kp[act]) * ref.hinge_dv
        if c.sole_level > 0 and ref.qtgt is not None and ref.fi is not None:
            from simglove.sim.reference import _lerp_rows

            qs = smooth_reference(ref.qtgt, ref.fps, ref.smooth_s) if ref.smooth_s > 0 else ref.qtgt
            self.base[:, act] += c.sole_level * _lerp_rows(sole_level_offsets(humanoid, qs), ref.fi)
        self._pts: F | None = None  # the wrench tick's foot corners, for _foot_low
        st_w, touch_w = support_weights(ref, c.support_fwd_v, c.support_stance)
        self.stance = st_w.tolist()
        # The clip's stance weights land_lead_s ahead (the swing clearance and toes-up fade by them).
        self.stance_lead = self.stance
        self.touch = touch_w.tolist() if touch_w is not None else []
        if c.land_lead_s > 0 and ref.fi is not None and ref.fps > 0:
            fi = np.asarray(ref.fi, dtype=np.float64)
            fl = fi + c.land_lead_s * ref.fps
            self.stance_lead = np.stack([np.interp(fl, fi, st_w[:, k]) for k in range(2)], 1).tolist()
        self.foot_z0 = tuple(float(z) for z in ref.foot_z0)
        self._el, self._tw, self._ew, self._wv = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(12)
        self._tl = np.zeros(3)
        self._dv: mujoco.MjData | None = None  # the MjData whose qpos / qvel views are cached
        self.wrench = c.mode == "wrench"
        if self.wrench:
            self._init_wrench(humanoid, m, tau_ff, fast=self.fast_tick)
        self.warp = c.clock_warp_s > 0 and ref.qtgt is not None and ref.fi is not None
        if self.warp:
            self._init_warp(humanoid, m)
        # The reference rows as lists (a tick reads a few scalars; NumPy's per-element access costs more).
        self.com_l, self.com_vel_l = self.ref.com.tolist(), self.ref.com_vel.tolist()
        self.foot_l = self.ref.foot.tolist()
        self.stance_pitch_max = math.radians(c.stance_pitch_max_deg)
        self.pitch_on = c.stance_pitch > 0 and self.ref.foot_pitch is not None
        self.foot_pitch_l = self.ref.foot_pitch.tolist() if self.pitch_on else []
        self.sole_g = [int(humanoid.foot_geoms[sd][0]) for sd in SIDES]  # the rearfoot (sole) boxes

    def offsets(self, d: mujoco.MjData, s: int, tick_s: float) -> F:
        """Target offsets (actuator order, rad) at segment ``s`` (``mode`` picks the controller)."""
        if not self._started:
            self._started = True
            if s == 0:
                self.start_state(d)
        sr = self._warp_tick(d, s, tick_s) if self.warp else s
        if self.wrench:
            return self._offsets_wrench(d, s, tick_s, sr)
        return self._offsets_simbicon(d, sr, tick_s)

    def start_state(self, d: mujoco.MjData) -> None:
        """Start velocities from the smoothed reference: hinge and root angular velocities of the smoothed
        clip's first frame, vertical COM velocity of the course (``mj_forward`` after). Called at the
        first tick with ``smooth_start`` unless the caller did it before (``play_physical`` does)."""
        self._started = True
        smooth_start(self.m, self.ref, d)

    # --- parts shared by both modes -----------------------------------------------------------------

    def _sim_stance(self, d: mujoco.MjData, st0: float, st1: float
                    ) -> tuple[list[float], list[float], float, float]:
        """Foot positions (m, world ``[x, y, z]``) and where the body actually stands: a foot near its
        flat-on-the-floor height carries load (the reference's timing can be ahead of a lagging body);
        none: the reference's."""
        xp = d.xpos
        b0, b1 = self.foot_bl
        f0, f1 = xp[b0].tolist(), xp[b1].tolist()
        z0, z1 = self.foot_z0
        sa0 = min(1.0, max(0.0, (z0 + 2.0 * STANCE_BAND_M - f0[2]) / STANCE_BAND_M))
        sa1 = min(1.0, max(0.0, (z1 + 2.0 * STANCE_BAND_M - f1[2]) / STANCE_BAND_M))
        sw0, sw1 = (sa0, sa1) if sa0 + sa1 > 0 else (st0, st1)
        return f0, f1, sw0, sw1

    def _trunk_torque(self, d: mujoco.MjData, s: int, yaw_scale: float) -> F:
        """Pelvis orientation PD, world torque on the pelvis (rotation to the reference, MuJoCo's
        quaternion difference in the pelvis frame, turned to the world), yaw part scaled, saturated.
        Also leaves the world orientation error in ``self._ew``."""
        if d is not self._dv:
            self._dv, self._q, self._w = d, d.qpos[3:7], d.qvel[3:6]
        q, el, tl, tw = self._q, self._el, self._tl, self._tw
        mujoco.mju_subQuat(el, self.ref.quat[s], q)
        mujoco.mju_scl(tl, el, self.trunk_kp)  # kp·e − kd·ω
        mujoco.mju_addToScl(tl, self._w, -self.trunk_kd)
        mujoco.mju_rotVecQuat(tw, tl, q)
        mujoco.mju_rotVecQuat(self._ew, el, q)
        t0, t1, t2 = tw.tolist()
        t2 *= yaw_scale
        tw[2] = t2
        nt = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        if nt > self.trunk_max:
            tw *= self.trunk_max / nt
        return tw

    # --- mode="simbicon" -----------------------------------------------------------------------------

    def _offsets_simbicon(self, d: mujoco.MjData, s: int, tick_s: float) -> F:
        """Target offsets (actuator order, rad) at segment ``s``; ``d`` holds a state after
        ``mj_step1`` or a step (positions, ``xaxis``, ``xanchor``, ``subtree_com`` current).

        Written for speed (a few dozen NumPy calls, scalars in plain Python): it runs every
        :data:`BALANCE_DT`."""
        r, c, off = self.ref, self.cfg, self.off
        com = d.subtree_com[0]
        cx, cy = float(com[0]), float(com[1])
        if self.prev_com is None:
            self.vx, self.vy = float(r.com_vel[s, 0]), float(r.com_vel[s, 1])
        elif tick_s > 0:
            a = min(1.0, tick_s / 0.02)  # ~20 ms low-pass of the finite difference
            self.vx += a * ((cx - self.prev_com[0]) / tick_s - self.vx)
            self.vy += a * ((cy - self.prev_com[1]) / tick_s - self.vy)
        self.prev_com = (cx, cy)
        st0, st1 = self.stance[s]
        f0, f1, sw0, sw1 = self._sim_stance(d, st0, st1)
        tot = sw0 + sw1
        off[:] = self.base[s]
        if tot <= 0:
            return off
        w0, w1 = sw0 / tot, sw1 / tot
        tw = self._trunk_torque(d, s, c.yaw_scale)
        # Virtual COM force (horizontal) toward the reference COM course relative to the stance feet.
        rc, rf = r.com[s], r.foot[s]
        dx = cx - (w0 * f0[0] + w1 * f1[0]) - (rc[0] - (w0 * rf[0, 0] + w1 * rf[1, 0]))
        dy = cy - (w0 * f0[1] + w1 * f1[1]) - (rc[1] - (w0 * rf[0, 1] + w1 * rf[1, 1]))
        dvx, dvy = self.vx - float(r.com_vel[s, 0]), self.vy - float(r.com_vel[s, 1])
        Fx, Fy = -self.com_kp * dx - self.com_kd * dvx, -self.com_kp * dy - self.com_kd * dvy
        nf = math.hypot(Fx, Fy)
        if nf > self.com_max:
            Fx, Fy = Fx * self.com_max / nf, Fy * self.com_max / nf
        # Both legs at once: joint axes and anchors of hip (3), knee, ankle (2) per leg.
        ax = d.xaxis[self.leg_flat]  # (12, 3)
        rr = com - d.xanchor[self.leg_flat]
        # Virtual force through the leg, foot as base: τ_j = -((p_com - p_j) × F)·a_j (F horizontal).
        tf = -(ax[:, 0] * (-rr[:, 2] * Fy) + ax[:, 1] * (rr[:, 2] * Fx) + ax[:, 2] * (rr[:, 0] * Fy
                                                                                  - rr[:, 1] * Fx))
        # Stance hips carry the pelvis torque: a hip torque τ_j a_j acts on the pelvis as -τ_j a_j.
        tf[self.hip_rows] -= ax[self.hip_rows] @ tw
        wv = self._wv
        wv[:6], wv[6:] = w0, w1
        off[self.leg_act] += wv * tf * self.inv_kp_leg
        return self._feet_and_clamp(d, s, f0, f1, (sw0, sw1), (st0, st1), cx, cy, dvx, dvy)
