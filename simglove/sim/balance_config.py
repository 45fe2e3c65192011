"""The configuration of the balance layer (:class:`BalanceConfig`, its tick :data:`BALANCE_DT` and modes
:data:`BALANCE_MODES`); :mod:`simglove.sim.balance` re-exports all of it."""

from __future__ import annotations

from dataclasses import dataclass, fields

from simglove.errors import ValidationError, check_nonnegative, unknown_choice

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
            smoothed reference's and its vertical velocity to the course's
            (:meth:`~simglove.sim.balance.BalanceController.start_state`; the edited clips' first-frame
            velocities made the zigzag crouch and fall).
        ref_smooth_s: smoothing of the played reference (s, sigma; None:
            :data:`~simglove.sim.balance_ref.REF_SMOOTH_S` for ``wrench``, 0 (off) for ``simbicon``,
            which measured worse with it).
        w_fxy_weight, w_yaw_weight: ``wrench``: weight of the horizontal force rows (1) and of the yaw
            torque row (None: ``torque_weight``) in the distribution (3-10 / 0-3 measured no better).
        w_swing_reg: ``wrench``: extra regularisation (×(1 + w_swing_reg)) of the contact points of a
            foot the reference swings (its foot body more than
            :data:`~simglove.sim.wrench.SWING_LIFT_M` above its flat height, fully at twice that; with
            ``support_fwd_v``: by one minus the clip foot's support weight): a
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
        swing_touch: share of the clip foot's touch weight
            (:attr:`~simglove.sim.balance_ref.BalanceReference.touch`, the stance weight's height part:
            heel strikes and push-offs, which the speed test counts as swinging)
            by which the swing clearance and the toes-up turn are held off (the CMU walks have no
            double support in the stance weights; 1 lost the built-in walk's skimming swing feet).
        swing_touch_clear, swing_touch_toe: whether the touch hold acts on the clearance / on the
            toes-up turn.
        support_fwd_v: the touch weight of ``swing_touch`` (and of ``w_swing_reg``) gated by the clip
            foot's forward speed relative to the pelvis: full below ``support_fwd_v`` − 0.4, none from
            it (m/s; 0: the height part alone), so heel strikes and push-offs hold the swing offsets
            off and skimming swing feet do not (:func:`~simglove.sim.balance_ref.support_weights`).
            0.5 (the default): CMU 08_10 looped 3.4-10.6 -> 4.0-14.1 s over the grid's starts.
        support_stance: share of that support weight counted as stance (double support) by the swing
            placement, the landing lead and the swing-foot choice; 0 (off): 0.5 / 1 lost the edited walk.
        stance_pitch: share of a clip-stance foot's pitch error corrected through the ankle
            (:meth:`~simglove.sim.balance_swing.SwingPlacement._stance_pitch`): the turn
            ``stance_pitch · w · (p_ref − p_sim)`` (rad; ``p`` the sole's heel-to-toe elevation of the
            clip's and of the simulated foot, world; ``w`` the clip foot's stance weight), so a foot the
            clip stands flat on stands flat, and one it pushes off with keeps the clip's heel rise. Off
            (0) by default: 0.5 with ``stance_pitch_up`` keeps the edited zigzag up 5.5 s against 3.9 s
            (mean over 9 starts, 3 repeats) but the built-in walk tracks its hips 0.7° worse
            (``docs/physics.md``, Balance); 0.3-1 in both directions measured worse (grid 9.9-11.8 s).
        stance_pitch_up: only toes-up turns (a simulated heel above the clip's is brought down; one below
            is left to the servos).
        stance_pitch_max_deg: clamp of the pitch error (degrees).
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
    support_fwd_v: float = 0.5
    support_stance: float = 0.0
    stance_pitch: float = 0.0
    stance_pitch_up: bool = False
    stance_pitch_max_deg: float = 20.0

    def __post_init__(self) -> None:
        if self.mode not in BALANCE_MODES:
            raise ValidationError(unknown_choice("balance mode", self.mode, BALANCE_MODES))
        check_nonnegative("balance", self, [f.name for f in fields(self)
                                            if f.type in ("float", "float | None")])
