"""Physical playback: it walks, logs every newton of assist, detects falls and numerical trouble, and
its inverse dynamics tells a physical motion from an unphysical one."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simglove.body import retarget_motion
from simglove.body.retarget import QposTrajectory
from simglove.errors import SimulationError, ValidationError
from simglove.metrics import GRAVITY, physical_metrics
from simglove.motion.gait import builtin_walk
from simglove.motion.probes import load_any
from simglove.sim.assist import AssistConfig
from simglove.sim.falls import FALL_HEIGHT_FRAC, FallDetector, check_numerics
from simglove.sim.gains import GAINS
from simglove.sim.physical import AFTER_FALL_S, physics_model, play_physical
from simglove.sim.reference import floor_drift, inverse_dynamics
from simglove.sim.sampling import SamplingConfig


@pytest.fixture(scope="module")
def walk():
    return retarget_motion(builtin_walk(duration=3.0))


def _standing(h, T: int = 120, lift: float = 0.0) -> QposTrajectory:
    """The zero pose held still, feet on the floor, the root ``lift`` m higher."""
    from simglove.body.retarget import foot_lowest_z

    q = np.tile(h.model.qpos0, (T, 1))
    q[:, 2] -= float(foot_lowest_z(h, q[:1]).min()) - lift
    return QposTrajectory(q, 60.0)


def test_walk_plays_without_a_fall_in_auto(walk) -> None:
    h, ref = walk
    rec = play_physical(h, ref, assist="auto")
    assert rec.mode == "physical" and rec.n_frames == ref.n_frames and rec.fps == ref.fps
    T = rec.n_frames
    for key, shape in (("assist_force", (T, 3)), ("assist_torque", (T, 3)), ("assist_weight", (T,)),
                       ("assist_active", (T,)), ("target", (T, 28)), ("actuator_force", (T, 28)),
                       ("contact", (T, 2)), ("trunk_tilt", (T,)), ("fallen", (T,)), ("qvel", (T, h.model.nv)),
                       ("wall_s", (T,)), ("floor", (T,))):
        assert rec.extras[key].shape == shape, key
    m = physical_metrics(rec, ref, h)
    assert not m["fell"]
    assert m["penetration_max_mm"] <= 6.0
    assert m["foot_skate_touch_mm_per_frame"] <= 2.0
    # Tracking is against the reference: it includes the swing clearance's deliberate extra knee and
    # hip flexion (sim/condition.py, up to 20 degrees mid-swing); 6.0 without it.
    assert m["tracking_rms_deg"] < 7.0 and m["mpjpe_mm"] < 80.0
    assert 0.0 < m["assist_active_share"] <= 1.0
    assert m["real_time_factor"] > 5.0
    # Both feet touch the floor at some point, and the contact flags agree with the feet's heights.
    assert rec.extras["contact"].any(axis=0).all()


def test_start_pose_and_velocity_match_the_reference(walk) -> None:
    h, ref = walk
    rec = play_physical(h, ref, assist="off", seconds=0.2)
    assert rec.n_frames == 13
    assert np.allclose(rec.qpos[0, 7:], ref.qpos[0, 7:])  # same hinges
    assert rec.feet[0, ..., 2].min() == pytest.approx(0.0, abs=1e-6)  # lowest foot point on the floor
    v0 = rec.extras["qvel"][0, :3]
    v_ref = (ref.qpos[1, :3] - ref.qpos[0, :3]) * ref.fps
    assert np.linalg.norm(v0 - v_ref) < 0.5  # smoothed finite differences


def test_assist_off_logs_nothing_and_full_logs_the_applied_wrench(walk) -> None:
    h, _ = walk
    up = _standing(h, lift=0.05)  # the reference root 5 cm above where the body starts
    rec = play_physical(h, up, assist="full", assist_parts=("position",), reground=False, seconds=0.5)
    cfg = AssistConfig()
    kz = h.total_mass * (2 * np.pi * cfg.pos_hz_z) ** 2
    fz = rec.extras["assist_force"][1:4, 2]
    assert np.all(fz > 0)  # pulls up, toward the reference
    assert fz[0] == pytest.approx(kz * 0.05, rel=0.1)  # stiffness x error, logged as applied
    assert np.all(rec.extras["assist_weight"] == 1.0) and np.all(rec.extras["assist_active"] == 1.0)
    assert np.allclose(rec.extras["assist_torque"], 0.0)  # orientation part switched off
    limit = cfg.max_force_frac * h.total_mass * GRAVITY
    assert np.abs(rec.extras["assist_force"]).max() <= limit * (1 + 1e-9)  # saturated per axis
    off = play_physical(h, up, assist="off", reground=False, seconds=0.5)
    assert not off.extras["assist_force"].any() and not off.extras["assist_active"].any()
    m = physical_metrics(rec, up, h)
    assert m["assist_active_share"] == 1.0 and m["assist_force_peak_mg"] > 0.3


def test_logged_forces_are_those_of_the_recorded_state_and_targets(walk) -> None:
    """Every frame's logged servo torques are the servo law at that frame's state and targets (kp (target
    - q) - kv q̇, clipped to the torque limit; MuJoCo's own actuator model as the oracle), not the
    previous physics step's; and the first frame of an assist that has just engaged logs its force."""
    h, ref = walk
    rec = play_physical(h, ref, assist="full", swing_clearance=False, seconds=1.0)
    m = physics_model(h, AssistConfig(mode="full"))
    d = mujoco.MjData(m)
    nh = len(h.hinge_qpos)
    worst = 0.0
    for j in range(0, rec.n_frames, 7):
        d.qpos[:] = rec.qpos[j]
        d.qvel[:] = rec.extras["qvel"][j]
        d.act[:nh] = rec.extras["target"][j]
        mujoco.mj_forward(m, d)
        worst = max(worst, float(np.abs(d.actuator_force[:nh] - rec.extras["actuator_force"][j]).max()))
    assert worst < 1e-6
    assert np.all(np.linalg.norm(rec.extras["assist_force"][1:], axis=1) > 0.0)


def test_fall_is_detected_with_its_time_and_the_run_stops(walk) -> None:
    h, ref = walk
    rec = play_physical(h, ref, assist="off")
    m = physical_metrics(rec, ref, h)
    assert m["fell"] and m["fall_cause"] in ("pelvis height", "trunk tilt")
    assert 0.2 < m["fall_time_s"] < 2.5
    assert rec.n_frames < ref.n_frames  # stopped after the fall ...
    assert m["duration_s"] == pytest.approx(m["fall_time_s"] + AFTER_FALL_S, abs=0.05)  # ... 0.5 s after
    go_on = play_physical(h, ref, assist="off", stop_on_fall=False)
    assert go_on.n_frames == ref.n_frames and go_on.extras["fallen"][-1] > 0


def test_fall_detector_thresholds() -> None:
    fd = FallDetector()
    assert not fd.update(0.1, 0.9, 0.9, np.radians(30.0))
    assert fd.update(0.2, FALL_HEIGHT_FRAC * 0.9 - 0.01, 0.9, 0.0)
    assert fd.fall_time == 0.2 and fd.cause == "height" and fd.code == 1
    fd = FallDetector()
    assert fd.update(1.0, 0.9, 0.9, np.radians(61.0)) and fd.cause == "tilt"
    fd = FallDetector()
    for i in range(200):  # the assist carrying 80 % of the weight for 2 s: held up, not standing
        fd.held(i * 0.01, 0.8, 0.01)
    assert fd.fell and fd.cause == "held" and fd.fall_time < 1.5


def test_numerical_trouble_is_an_error_with_time_and_cause(walk) -> None:
    h, ref = walk
    m = physics_model(h, AssistConfig())
    d = mujoco.MjData(m)
    check_numerics(d, 0.0)  # a clean state passes
    d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 1
    with pytest.raises(SimulationError, match=r"t = 1\.250 s.*bad acceleration"):
        check_numerics(d, 1.25)
    d = mujoco.MjData(m)
    d.qvel[3] = np.nan
    with pytest.raises(SimulationError, match="NaN"):
        check_numerics(d, 0.5)
    boom = ref.qpos.copy()
    boom[1:, 0] += 500.0  # a 500 m jump after the first frame: thousands of m/s at the start
    with pytest.raises(SimulationError, match=r"t = 0\.000 s: exploding velocity"):
        play_physical(h, QposTrajectory(boom, ref.fps), assist="off")
    bad = ref.qpos.copy()
    bad[5, 9] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        play_physical(h, QposTrajectory(bad, ref.fps))
    with pytest.raises(ValidationError, match="assist mode"):
        play_physical(h, ref, assist="sometimes")


def test_an_unknown_balance_or_gains_group_is_an_error(walk) -> None:
    """A balance that is not one of the controllers, or a gains group that does not exist, would
    otherwise play something else than asked without a word."""
    h, ref = walk
    for bad in ("sampling", 1, SamplingConfig):
        with pytest.raises(ValidationError, match=r"BalanceConfig.*SamplingConfig"):
            play_physical(h, ref, balance=bad, seconds=0.1)
    with pytest.raises(ValidationError, match=r"unknown gains group 'knees'; valid options: ankle.*knee"):
        play_physical(h, ref, gains={"knees": GAINS["knee"]}, seconds=0.1)


def test_targets_replace_the_reference_hinges(walk) -> None:
    h, ref = walk
    same = play_physical(h, ref, seconds=0.5, targets=ref.qpos[:, h.hinge_qpos])
    base = play_physical(h, ref, seconds=0.5)
    assert np.allclose(same.qpos, base.qpos)
    k = list(h.hinge_qpos).index(h.model.joint("left_elbow").qposadr[0])
    bent = ref.qpos[:, h.hinge_qpos].copy()
    bent[:, k] += 0.5
    rec = play_physical(h, ref, seconds=0.5, targets=bent)
    assert rec.qpos[-1, h.hinge_qpos[k]] - base.qpos[-1, h.hinge_qpos[k]] > 0.3


def test_inverse_dynamics_residual_zero_standing_large_for_hovering(walk) -> None:
    h, _ = walk
    stand = _standing(h)
    idyn = inverse_dynamics(h, stand.qpos, stand.fps)
    mg = h.total_mass * GRAVITY
    assert np.abs(idyn.residual[:, :3]).max() < 0.01 * mg
    assert idyn.contact_force[:, :, 2].sum(axis=1) == pytest.approx(mg, rel=0.01)
    assert idyn.contact_force[5, 0, 2] == pytest.approx(0.5 * mg, rel=0.05)  # shared between the feet
    # The same body held 10 cm above the floor: nothing holds it up; the residual is its weight.
    high = _standing(h, lift=0.1)
    res = inverse_dynamics(h, high.qpos, high.fps).residual
    assert np.linalg.norm(res[:, :3], axis=1) == pytest.approx(np.full(high.n_frames, mg), rel=0.01)


def test_floor_drift_follows_a_sloping_clip(walk) -> None:
    h, ref = walk
    q = ref.qpos.copy()
    t = np.arange(q.shape[0]) / ref.fps
    q[:, 2] += 0.03 * t  # the clip's floor climbs 3 cm/s
    fl = floor_drift(h, q, ref.fps) - floor_drift(h, ref.qpos, ref.fps)
    inner = slice(int(0.5 * ref.fps), -int(0.5 * ref.fps))
    assert np.abs(fl[inner] - 0.03 * t[inner]).max() < 0.005


def test_physical_result_exports_as_bvh(walk, tmp_path) -> None:
    from simglove.motion.bvh import read_bvh
    from simglove.playback import export_recording_bvh
    from simglove.sim.kinematic import play_kinematic

    h, ref = walk
    rec = play_physical(h, ref, seconds=1.0)
    export_recording_bvh(h, rec, tmp_path / "phys.bvh", "walk")
    export_recording_bvh(h, play_kinematic(h, ref), tmp_path / "kin.bvh", "walk")
    back = read_bvh(tmp_path / "phys.bvh").motion
    assert back.n_frames == rec.n_frames and back.fps == pytest.approx(rec.fps)
    assert back.skeleton.names == read_bvh(tmp_path / "kin.bvh").motion.skeleton.names  # same joints
    assert "LeftUpLeg" in back.skeleton.names
    assert np.ptp(back.root_pos[:, 2] - rec.qpos[:, 2]) < 1e-4  # the simulated pelvis, as played


def test_swing_clearance_keeps_a_skimming_walk_up() -> None:
    """The glove-edited motions' failure mode, cheaply: a slow walk whose swing feet skim the floor
    catches them in the simulation, crouches onto a bent knee and hangs on the assist at ~3.4 s; with
    the swing clearance of the targets (sim/condition.py, the default) it walks."""
    from simglove.canonical import JOINT_NAMES
    from simglove.sim.condition import SwingClearance, swing_offsets

    h, ref = retarget_motion(builtin_walk(speed=1.1, cadence=100, duration=6.0))
    off = swing_offsets(h, ref.qpos, ref.fps, np.zeros(ref.n_frames), SwingClearance())
    knee = off[:, JOINT_NAMES.index("left_knee")]
    assert knee.max() > np.radians(15) and (knee == 0).mean() > 0.3  # lifted in swing, zero in stance
    without = physical_metrics(play_physical(h, ref, assist="auto", swing_clearance=False), ref, h)
    assert without["fell"] and without["fall_cause"] == "held up by the assist"
    rec = play_physical(h, ref, assist="auto")
    m = physical_metrics(rec, ref, h)
    assert not m["fell"]
    assert m["assist_support_mean_mg"] < 0.15 and m["foot_skate_touch_mm_per_frame"] <= 2.0
    assert m["penetration_max_mm"] <= 6.0


def test_swing_feedback_lifts_a_swing_foot_the_simulation_drags() -> None:
    """The clearance's feedback part (SwingClearance.feedback_deg): while the clip swings a foot and
    stands on the other, a simulated swing foot within 2 cm of the floor gets extra knee and hip
    flexion at the control tick. Only then; and it cuts the touching skate of the slow walk (1.5 ->
    1.1 mm/frame: the skate of a swing foot dragged along the floor)."""
    from simglove.canonical import JOINT_NAMES
    from simglove.sim.condition import SwingClearance

    h, ref = retarget_motion(builtin_walk(speed=1.1, cadence=100, duration=6.0))
    plain = play_physical(h, ref, assist="auto", swing_clearance=SwingClearance(feedback_deg=0.0))
    assert "clearance_offset" not in plain.extras
    rec = play_physical(h, ref, assist="auto")
    off = rec.extras["clearance_offset"]
    act = h.actuator_of_hinge
    for k, side in enumerate(("left", "right")):
        knee = off[:, act[JOINT_NAMES.index(f"{side}_knee")]]
        hip = off[:, act[JOINT_NAMES.index(f"{side}_hip_flex")]]
        on = knee > 0
        assert 0.01 < on.mean() < 0.3 and np.array_equal(knee, hip)
        assert knee.max() <= np.radians(20.0) + 1e-12
        assert np.all(rec.feet[on, k, :, 2].min(axis=1) < 0.02)  # only a low simulated foot is lifted
        assert not np.any(on & (off[:, act[JOINT_NAMES.index(f"{('right', 'left')[k]}_knee")]] > 0))
    others = np.ones(off.shape[1], dtype=bool)
    legs = [f"{s}_{j}" for s in ("left", "right") for j in ("knee", "hip_flex")]
    others[[act[JOINT_NAMES.index(n)] for n in legs]] = False
    assert not off[:, others].any()
    with_fb = physical_metrics(rec, ref, h)
    without = physical_metrics(plain, ref, h)
    assert not with_fb["fell"] and not without["fell"]
    assert with_fb["foot_skate_touch_mm_per_frame"] < 0.85 * without["foot_skate_touch_mm_per_frame"]


def test_playback_gains_carry_the_edited_hop_on_its_own_legs() -> None:
    """The glove-edited hop (issue 6) asks more of the knees than the foundation's gains table gives
    (knee 160 N·m): on the table its knees sit at their limit for a fifth of the frames or more, they
    lag the reference by several degrees more, and the assist carries more of the body. The playback's
    stronger knees, hip flexors and ankles (sim/gains.py PLAYBACK_GAINS, within an adult's joint
    strength) use more than 160 N·m, track closer and need less support; it stands. (Before the
    mapper's root and joints were of the same moment, the table made this hop fall at 3.9 s.) The
    foot-locked hop, as the mapping gives it (``hops=False``): the hop fit makes it an easier one."""
    from simglove.canonical import JOINT_NAMES
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, edit, glove_take, prepare_base
    from simglove.sim.gains import GAINS, PLAYBACK_GAINS

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    cap = capture_stage(base, glove_take("virtual:mimic-walk", base=base))
    ref = edit(base, cap.mapping, glove_take("virtual:hop", duration_s=21.0), seconds=20.5,
               hops=False).trajectory
    h = base.humanoid
    knee_act = [h.actuator_of_hinge[JOINT_NAMES.index(f"{s}_knee")] for s in ("left", "right")]

    def run(gains: dict | None) -> tuple[dict, np.ndarray, int]:
        rec = play_physical(h, ref, assist="auto", **({} if gains is None else {"gains": gains}))
        return physical_metrics(rec, ref, h), np.abs(rec.extras["actuator_force"][:, knee_act]), rec.n_frames

    table, table_knees, _ = run({})
    m, knees, n = run(None)
    assert not m["fell"] and n == ref.n_frames
    limit = GAINS["knee"].torque_limit
    assert (table_knees >= limit - 1.0).any(axis=1).mean() > 0.15
    assert limit < knees.max() <= PLAYBACK_GAINS["knee"].torque_limit + 1e-6
    assert m["tracking_knee_rms_deg"] < table["tracking_knee_rms_deg"] - 3.0
    assert m["assist_support_mean_mg"] < table["assist_support_mean_mg"]


def test_impact_substeps_keep_a_running_foot_out_of_the_floor() -> None:
    """The probe run's heel strikes sink ~4 mm at the 2 ms step; the impact sub-steps
    (:mod:`simglove.sim.impact`) take a third or more off, and the recording logs the fine steps they
    took."""
    from simglove.motion.probes import load_any

    h, ref = retarget_motion(load_any("probe:run?duration=6"))
    plain = play_physical(h, ref, assist="auto", impact_substeps=1)
    rec = play_physical(h, ref, assist="auto")
    assert plain.extras["fine_steps"].sum() == 0 < rec.extras["fine_steps"].sum()
    pen = [physical_metrics(r, ref, h)["penetration_max_mm"] for r in (plain, rec)]
    assert pen[1] < 0.75 * pen[0]  # measured 4.15 -> 2.72 mm (pyramidal cone, no no-slip: 3.96 -> 1.72)
    assert (rec.extras["fine_steps"] > 0).mean() < 0.35  # only around strikes (measured ~20 % of frames)


def _pushed_box_slide_m(cone_settings: bool, push_frac: float) -> float:
    """How far (m) a 1 kg box on a μ = 1 floor slides in 1 s under a horizontal push of ``push_frac``·m·g
    at 45° to the world axes, with MuJoCo's default contact settings or the playback's."""
    from simglove.sim.model import coulomb_friction

    m = mujoco.MjModel.from_xml_string("""
<mujoco><option timestep="0.002" integrator="implicitfast"/>
  <worldbody><geom type="plane" size="5 5 0.1" friction="1 0.005 0.0001"/>
    <body name="box" pos="0 0 0.05"><freejoint/>
      <geom type="box" size="0.1 0.05 0.05" mass="1" friction="1 0.005 0.0001"/></body>
  </worldbody></mujoco>""")
    if cone_settings:
        coulomb_friction(m)
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, 100)  # settle
    x0 = d.qpos[:2].copy()
    f = push_frac * 9.81 * np.array([1.0, 1.0]) / np.sqrt(2.0)
    d.xfrc_applied[m.body("box").id, :2] = f
    mujoco.mj_step(m, d, 500)
    return float(np.linalg.norm(d.qpos[:2] - x0))


def test_friction_holds_a_diagonal_push_below_mu_n() -> None:
    """Coulomb's cone: a push at 0.85 μ·N between the contact's tangent axes slides a box on MuJoCo's
    default pyramid (it holds only μ·N/√2 there) and not with the playback's elliptic cone and no-slip
    pass; above μ·N it slides with both."""
    assert _pushed_box_slide_m(False, 0.85) > 0.5
    assert _pushed_box_slide_m(True, 0.85) < 1e-3
    assert _pushed_box_slide_m(True, 1.1) > 0.2
    m = physics_model(retarget_motion(builtin_walk(duration=1.0))[0], AssistConfig())
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.noslip_iterations > 0


def test_played_friction_cone_follows_the_controller(monkeypatch) -> None:
    """Playback without balance and with the sampling controller play on Coulomb's cone; the per-tick
    balance layer on MuJoCo's pyramid (docs/physics.md, *Friction*; *The sampling controller on
    Coulomb's cone*)."""
    from simglove.sim import physical
    from simglove.sim.sampling import SamplingConfig

    h, ref = retarget_motion(builtin_walk(duration=1.0))
    seen = []
    real = physical.physics_model

    def spy(*args, **kwargs):
        m = real(*args, **kwargs)
        seen.append((m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC, m.opt.noslip_iterations > 0))
        return m

    monkeypatch.setattr(physical, "physics_model", spy)
    for balance in (False, SamplingConfig(samples=2, elite=1), True):
        physical.play_physical(h, ref, assist="off", balance=balance, seconds=0.05, stop_on_fall=False)
    assert seen == [(True, True), (True, True), (False, False)]


def test_assist_down_limit_caps_only_the_downward_force() -> None:
    """:attr:`AssistConfig.max_down_frac` saturates the vertical assist force downward (the fz
    actuator's lower force range): the logged force never pushes down harder, while upward it keeps its
    full range; the default (1 m·g) leaves it symmetric."""
    h, ref = retarget_motion(load_any("probe:hop?duration=6"))
    mg = h.total_mass * GRAVITY
    fz = {}
    for cap in (1.0, 0.2):
        rec = play_physical(h, ref, assist="full", assist_config=AssistConfig(max_down_frac=cap))
        fz[cap] = rec.extras["assist_force"][:, 2] / mg
    assert fz[0.2].min() >= -0.2 - 1e-9 and fz[0.2].min() < -0.19  # reached, and held
    assert fz[1.0].min() < -0.3 and fz[0.2].max() > 0.3  # the default pushes down harder; upward free
    assert AssistConfig().max_down_frac == 1.0
    with pytest.raises(ValidationError, match="max_down_frac"):
        AssistConfig(max_down_frac=-0.1)
