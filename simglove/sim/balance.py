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
(:mod:`simglove.sim.wrench`, whose :class:`~simglove.sim.wrench.WrenchMode` holds that tick); the
swing-hip placement is kept.

Everything is in world / geometry terms (joint axes from ``xaxis``), so no sign convention of the joint
table is needed. The hip torque offsets are converted to target offsets by ``/kp`` (the servos are PD on
the target) and clamped to the servo's ``forcerange``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import SIDES
from simglove.errors import ValidationError, check_nonnegative, unknown_choice
from simglove.sim.balance_ref import (  # noqa: F401 (re-exported)
    COM_SMOOTH_S,
    REF_SMOOTH_S,
    STANCE_BAND_M,
    STANCE_SPEED_MAX,
    STANCE_SPEED_MIN,
    BalanceReference,
    balance_reference,
    smooth_reference,
)
from simglove.sim.balance_sole import sole_level_offsets
from simglove.sim.balance_swing import SwingPlacement
from simglove.sim.clock import ClockWarp
from simglove.sim.wrench import WrenchMode

F = NDArray[np.float64]

#: Control tick of the balance layer (s); the playback's segments are cut at least this often.
BALANCE_DT = 0.008
#: Controllers of :class:`BalanceConfig` ``mode``.
BALANCE_MODES = ("simbicon", "wrench")


@dataclass(frozen=True)
class BalanceConfig:
    """Gains of the balance layer (for 70 kg, scaled with mass). Defaults: a grid search on the
    built-in walk, the edited zigzag, a looped CMU walk, the zigzag and turn probes (8 s each, assist
    off; ``docs/physics.md``, Balance). Published SIMBICON values (cd = cv = 0.2) measured worse here.

    Attributes:
        trunk_kp, trunk_kd: pelvis orientation PD, N·m/rad and N·m·s/rad.
        trunk_max: its saturation, N·m; yaw_scale: share of its yaw part (full yaw made turns worse).
        cd, cv: swing-hip feedback, rad per m and rad per m/s.
        com_kp, com_kd: virtual COM force, N/m and N·s/m (horizontal); com_max: its saturation, N.
        max_hip_deg: clamp of the swing-hip feedback rotation, degrees.
        swing_world: share of the pelvis's orientation error added to the swing hip (1: the swing
            thigh is held in the world frame, SIMBICON).
        swing_knee_deg, swing_hip_deg: extra knee / hip flexion through swing (clearance; without it
            the clip's skimming swing feet catch the floor).
        clamp: offsets are clamped to this fraction of the servo's torque range / kp.
        mode: ``simbicon`` (trunk torque through the stance hips, virtual COM force by Jacobian
            transpose) or ``wrench`` (a desired centroidal wrench distributed over the simulated
            contact points inside friction pyramids, :mod:`simglove.sim.wrench`); both keep the
            swing-hip placement.
        w_kp, w_kd: ``wrench``: horizontal COM acceleration PD toward the reference course, 1/s² and
            1/s; w_amax: its saturation, m/s²; w_relative: the COM offset is taken relative to the
            stance feet (as ``simbicon``'s virtual force) instead of absolute.
        w_z_kp, w_z_kd: ``wrench``: vertical COM acceleration PD toward the course's height.
        mu, contact_band: ``wrench``: friction pyramid coefficient; foot corners within this height
            (m) of the floor may push.
        w_reg, torque_weight: ``wrench``: NNLS regulariser (load spread) and weight of the torque rows
            (the pelvis torque has priority over the COM force: 1-3 measured worse).
        w_yaw_scale: ``wrench``: share of the pelvis torque's yaw part (0.3 measured worse than 0).
        trunk_hips: ``wrench``: share of ``simbicon``'s pelvis torque through the stance hips added on
            top of the distributed wrench (0: none).
        w_torque_scale: ``wrench``: share of the pelvis torque asked of the contacts (the rest, with
            ``trunk_hips``, from the stance hips).
        smooth_start: at the first tick, set the body's joint and root angular velocities to the
            smoothed reference's and its vertical velocity to the course's (:meth:`BalanceController.
            start_state`; the edited clips' first-frame velocities made the zigzag crouch and fall).
        ref_smooth_s: smoothing of the played reference (s, sigma; None: :data:`REF_SMOOTH_S` for
            ``wrench``, 0 (off) for ``simbicon``, which measured worse with it).
        w_fxy_weight, w_yaw_weight: ``wrench``: weight of the horizontal force rows (1) and of the yaw
            torque row (None: ``torque_weight``) in the distribution (3-10 / 0-3 measured no better).
        w_swing_reg: ``wrench``: extra regularisation (×(1 + w_swing_reg)) of the contact points of a
            foot the reference swings (its foot body more than
            :data:`~simglove.sim.wrench.SWING_LIFT_M` above its flat height, fully at twice that): a
            swing toe that drags on the floor is then not asked to carry the trunk torque. Off (0) by
            default: 100 keeps the built-in walk up from any start phase (mean over starts 0/5/10/15:
            6.4 -> 14 s) but the edited walk falls sooner and a +y 200 N push is no longer survived;
            1e4 (dropping those points) loses the push-off.
        clock_warp_s: contact-driven reference clock (s, the phase offset's limit; 0: off). The layer
            plays the clip at ``t + φ``: ``φ`` falls (at ``clock_rate`` s/s) while a clip foot has
            landed and the simulated one, airborne since, has not, and rises while a simulated foot has
            landed first (until the clip's lands); otherwise it relaxes to 0 (time constant
            ``clock_relax_s``). The hinge offsets get the smoothed clip's angles and velocity leads at
            ``t + φ`` minus those at ``t``; stance, course, feet and orientation are taken at ``t + φ``.
            Off by default: 0.15 s with ``clock_rate`` 0.5 measured 3.35 against 3.00 s (mean fall over
            5 motions × starts 0/5/10/15) but 4.45 against 4.91 s on starts 20/25/30 (noise;
            ``docs/physics.md``, Balance).
        swing_ankle_deg: toes-up rotation of a swing foot (degrees, scaled by the swing weight; about
            heel-to-toe × up, through the ankle axes): without it the swing toe drags on the floor and
            catches (CMU 07_01, built-in walk from mid-step).
        clear_m: the swing clearance (``swing_knee_deg``, ``swing_hip_deg``) acts only as far as the
            simulated swing foot's lowest corner is below this height (m; full at the floor; 0: always
            full): the clearance was most of the knee tracking error (12.5° RMS on the built-in walk;
            6.1° with 0.07 m).
        sole_level: share of the sole levelling (:mod:`simglove.sim.balance_sole`): ankle offsets
            that turn a reference foot near the floor level in roll (the CMU walks stand on a right
            foot rolled 16-19°).
        w_pitch_weight: ``wrench``: weight of the pitch torque row, about the horizontal axis across the
            course heading (None: ``torque_weight``, as the roll row); the contacts give pitch torque
            as braking or pushing force, so a lower weight trades the pelvis's pitch for the course
            speed. 5 (against 10): CMU 07_01 looped stands from 4 of 4 starts (3 at 10); 2 keeps CMU
            08_10 up 8-9.5 s (4-6.6) but the built-in walk from 13 of 16 starts (``docs/physics.md``).
        yaw_stance: heading through the stance hip rotation: offset ``−yaw_stance·w·(a·e)`` (rad/rad;
            ``a`` the hip rotation axis, ``e`` the pelvis's world orientation error, ``w`` the stance
            foot's load share), turning the pelvis over the standing thigh toward the reference. Off
            (0) by default: 0.5-1 kept the built-in walk up from more start frames (16 of 16 at 0.5)
            but the CMU walks fell sooner (``docs/physics.md``, Balance).
        land_lead_s: the swing clearance and the toes-up turn fade by the clip's stance weight this far
            ahead (s; the larger of it and the current one): a lagging body's swing foot comes down
            when the clip's lands, not after it (0: the current weight only). Default 0.15 with
            ``swing_touch`` 0.3 (``docs/physics.md``, Balance, "Landing lead and touch hold").
        swing_touch: share of the clip foot's touch weight (:attr:`BalanceReference.touch`, the stance
            weight's height part: heel strikes and push-offs, which the speed test counts as swinging)
            by which the swing clearance and the toes-up turn are held off (the CMU walks have no
            double support in the stance weights; 1 lost the built-in walk's skimming swing feet).
        swing_touch_clear, swing_touch_toe: whether the touch hold acts on the clearance / on the
            toes-up turn.
    """

    trunk_kp: float = 1000.0
    trunk_kd: float = 100.0
    trunk_max: float = 250.0
    yaw_scale: float = 0.3
    cd: float = 0.3
    cv: float = 0.2
    com_kp: float = 300.0
    com_kd: float = 150.0
    com_max: float = 250.0
    max_hip_deg: float = 35.0
    swing_world: float = 1.0
    swing_knee_deg: float = 20.0
    swing_hip_deg: float = 10.0
    clamp: float = 1.0
    mode: str = "wrench"
    w_kp: float = 0.0
    w_kd: float = 2.0
    w_amax: float = 3.0
    w_z_kp: float = 100.0
    w_z_kd: float = 20.0
    w_relative: bool = False
    mu: float = 0.8
    contact_band: float = 0.01
    w_reg: float = 0.05
    torque_weight: float = 10.0
    w_yaw_scale: float = 0.0
    trunk_hips: float = 0.0
    ref_smooth_s: float | None = None
    w_torque_scale: float = 1.0
    smooth_start: bool = True
    w_fxy_weight: float = 1.0
    w_yaw_weight: float | None = None
    w_swing_reg: float = 0.0
    clock_warp_s: float = 0.0
    clock_rate: float = 1.0
    clock_relax_s: float = 0.5
    swing_ankle_deg: float = 20.0
    clear_m: float = 0.07
    sole_level: float = 1.0
    yaw_stance: float = 0.0
    w_pitch_weight: float | None = 5.0
    land_lead_s: float = 0.15
    swing_touch: float = 0.3
    swing_touch_clear: bool = True
    swing_touch_toe: bool = True

    def __post_init__(self) -> None:
        if self.mode not in BALANCE_MODES:
            raise ValidationError(unknown_choice("balance mode", self.mode, BALANCE_MODES))
        check_nonnegative("balance", self, [f.name for f in fields(self)
                                            if f.type in ("float", "float | None")])


class BalanceController(WrenchMode, ClockWarp, SwingPlacement):
    """The per-tick balance feedback; :meth:`offsets` returns the hinge target offsets (actuator
    order, rad) for the current state (``mode="wrench"``: :class:`~simglove.sim.wrench.WrenchMode`)."""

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
        self.toe_b = np.array([m.body(f"{sd}_toes").id for sd in SIDES])
        self.swing_ankle = math.radians(c.swing_ankle_deg)
        self.pelvis = m.body("pelvis").id
        self.prev_com: tuple[float, float] | None = None
        self.vx = self.vy = 0.0
        self.off = np.zeros(nh)
        self.leg_flat = self.leg_j.reshape(-1)
        self.leg_act = self.leg_a.reshape(-1)
        self.hip_rows = np.array([0, 1, 2, 6, 7, 8])
        self.inv_kp_leg = 1.0 / self.kp[self.leg_act]
        self.max_off = c.clamp * self.lim / self.kp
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
        self.stance = ref.stance.tolist()
        # The clip's stance weights land_lead_s ahead (the swing clearance and toes-up fade by them).
        self.stance_lead = self.stance
        self.touch = ref.touch.tolist() if ref.touch is not None else []
        if c.land_lead_s > 0 and ref.fi is not None and ref.fps > 0:
            fi = np.asarray(ref.fi, dtype=np.float64)
            fl = fi + c.land_lead_s * ref.fps
            self.stance_lead = np.stack([np.interp(fl, fi, ref.stance[:, k]) for k in range(2)], 1).tolist()
        self.foot_z0 = tuple(float(z) for z in ref.foot_z0)
        self._el, self._tw, self._ew, self._wv = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(12)
        self.wrench = c.mode == "wrench"
        if self.wrench:
            self._init_wrench(humanoid, m, tau_ff)
        self.warp = c.clock_warp_s > 0 and ref.qtgt is not None and ref.fi is not None
        if self.warp:
            self._init_warp(humanoid, m)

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
        r = self.ref
        if r.qtgt is None or r.smooth_s <= 0 or r.qtgt.shape[0] < 3:
            return
        from simglove.sim.reference import reference_velocities

        n = min(r.qtgt.shape[0], max(3, int(np.ceil(8 * r.smooth_s * r.fps))))
        qs = smooth_reference(r.qtgt[:n], r.fps, r.smooth_s)
        qv = reference_velocities(self.m, qs, r.fps)[0]
        d.qvel[6:] = qv[6:]
        d.qvel[3:6] = qv[3:6]
        d.qvel[2] = float(r.com_vel[0, 2])
        mujoco.mj_forward(self.m, d)

    # --- parts shared by both modes -----------------------------------------------------------------

    def _sim_stance(self, d: mujoco.MjData, st0: float, st1: float) -> tuple[F, F, float, float]:
        """Foot positions and where the body actually stands: a foot near its flat-on-the-floor height
        carries load (the reference's timing can be ahead of a lagging body); none: the reference's."""
        xp = d.xpos
        f0, f1 = xp[self.foot_b[0]], xp[self.foot_b[1]]
        z0, z1 = self.foot_z0
        sa0 = min(1.0, max(0.0, (z0 + 2.0 * STANCE_BAND_M - float(f0[2])) / STANCE_BAND_M))
        sa1 = min(1.0, max(0.0, (z1 + 2.0 * STANCE_BAND_M - float(f1[2])) / STANCE_BAND_M))
        sw0, sw1 = (sa0, sa1) if sa0 + sa1 > 0 else (st0, st1)
        return f0, f1, sw0, sw1

    def _trunk_torque(self, d: mujoco.MjData, s: int, yaw_scale: float) -> F:
        """Pelvis orientation PD, world torque on the pelvis (rotation to the reference, MuJoCo's
        quaternion difference in the pelvis frame, turned to the world), yaw part scaled, saturated.
        Also leaves the world orientation error in ``self._ew``."""
        q = d.qpos[3:7]
        mujoco.mju_subQuat(self._el, self.ref.quat[s], q)
        tl = self.trunk_kp * self._el - self.trunk_kd * d.qvel[3:6]
        mujoco.mju_rotVecQuat(self._tw, tl, q)
        mujoco.mju_rotVecQuat(self._ew, self._el, q)
        tw = self._tw
        tw[2] *= yaw_scale
        nt = math.sqrt(float(tw @ tw))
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
        self._swing_placement(d, s, f0, f1, (sw0, sw1), (st0, st1), cx, cy, dvx, dvy)
        np.clip(off, -self.max_off, self.max_off, out=off)
        return off
