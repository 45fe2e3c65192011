"""The balance layer (issue 7, :mod:`simglove.sim.balance`): stance detection, the layer in the
physical loop, and what it achieves so far with the assist off (see docs/physics.md, Balance)."""

from __future__ import annotations

import numpy as np
import pytest

from simglove.body import retarget_motion
from simglove.metrics import physical_metrics
from simglove.motion.gait import builtin_walk
from simglove.sim.balance import BalanceConfig, balance_reference
from simglove.sim.physical import play_physical


@pytest.fixture(scope="module")
def walk():
    return retarget_motion(builtin_walk(duration=3.0))


def _fall_time(rec) -> float | None:
    f = rec.extras["fallen"]
    return float(np.argmax(f > 0) / rec.fps) if f.any() else None


def test_stance_alternates_on_the_builtin_walk(walk):
    h, ref = walk
    T = ref.n_frames
    br = balance_reference(h, np.asarray(ref.qpos), ref.fps, np.arange(T, dtype=np.float64))
    st = br.stance
    assert st.shape == (T, 2) and np.all((st >= 0) & (st <= 1))
    # Some foot stands most of the time, and each foot both stands and swings.
    assert np.mean(st.max(axis=1) > 0.5) > 0.7
    for k in range(2):
        assert np.mean(st[:, k] > 0.9) > 0.2 and np.mean(st[:, k] < 0.1) > 0.2
    # The smoothed course keeps the clip's mean speed, not its intra-step swings.
    v = np.linalg.norm(br.com_vel[:, :2], axis=1)
    assert 1.0 < np.median(v) < 1.6 and np.std(v[30:-30]) < 0.3


def test_balance_layer_logs_offsets_and_keeps_targets(walk):
    h, ref = walk
    rec = play_physical(h, ref, assist="off", balance=True, seconds=0.5)
    off = rec.extras["balance_offset"]
    assert off.shape == (rec.n_frames, len(h.hinge_qpos))
    assert np.all(np.isfinite(off)) and np.abs(off).max() > 0
    plain = play_physical(h, ref, assist="off", seconds=0.5)
    assert "balance_offset" not in plain.extras


def test_balance_outlasts_plain_servos_assist_off(walk):
    h, ref = walk
    # The foundation's servos (no swing clearance either: the balance layer has its own).
    plain = _fall_time(play_physical(h, ref, assist="off", swing_clearance=False))
    bal = _fall_time(play_physical(h, ref, assist="off", balance=True))
    assert plain is not None and plain < 1.0  # the foundation's servos alone fall at ~0.6 s
    # Measured: no fall in the 3 s clip (the 20 s walk falls at ~7 s, docs/physics.md).
    assert bal is None or bal > 2.0 * plain


def test_balance_config_and_push_are_accepted(walk):
    h, ref = walk
    cfg = BalanceConfig(cd=0.2, cv=0.2)
    a = play_physical(h, ref, assist="off", balance=cfg, seconds=1.0, stop_on_fall=False)
    b = play_physical(h, ref, assist="off", balance=cfg, seconds=1.0, stop_on_fall=False,
                      push=(0.4, 0.2, (200.0, 0.0, 0.0)))
    # The 200 N push moves the pelvis forward against the unpushed run.
    assert b.qpos[-1, 0] > a.qpos[-1, 0] + 0.02


@pytest.mark.parametrize("kind", ["walk", "zigzag", "turn"])
def test_random_seeds_raise_nothing(kind):
    """A few of bench/bench_balance.py's robustness seeds (cadence and stride ±30 %): no exception."""
    seed_motion = _bench_balance().seed_motion
    for seed in (1, 2):
        h, ref = retarget_motion(seed_motion(kind, seed, duration=2.0))
        rec = play_physical(h, ref, assist="off", balance=True)
        assert np.all(np.isfinite(rec.qpos))


def _bench_balance():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import bench_balance

    return bench_balance


def test_seed_summary_by_hand():
    """The robustness figures of seed rows: falls, errors, fall times, lean range and the count within
    30 % of 1, by hand."""
    bb = _bench_balance()
    rows = [{"seed": 0, "kind": "walk", "fall_s": None, "lean_ratio": None, "error": None},
            {"seed": 1, "kind": "zigzag", "fall_s": 3.0, "lean_ratio": None, "error": None},
            {"seed": 2, "kind": "turn", "fall_s": None, "lean_ratio": 0.6, "error": None},
            {"seed": 4, "kind": "zigzag", "fall_s": None, "lean_ratio": 1.2, "error": None},
            {"seed": 5, "kind": "turn", "fall_s": 1.0, "lean_ratio": None, "error": None},
            {"seed": 6, "kind": "walk", "fall_s": None, "lean_ratio": None, "error": "ValueError: x"}]
    s = bb.seed_summary(rows)
    assert (s["runs"], s["falls"], s["errors"]) == (6, 2, 1)
    assert s["fall_rate"] == pytest.approx(2 / 6)
    assert (s["median_fall_s"], s["min_fall_s"]) == (2.0, 1.0)
    assert s["lean_ratio_min_mean_max"] == [0.6, 0.9, 1.2]
    assert s["lean_within_30pct"] == "1 of 2"  # 1.2 is within, 0.6 is not
    assert bb.seed_summary([])["lean_ratio_min_mean_max"] is None


def test_bench_labels_pick_their_take_lengths():
    """``--takes`` labels each edited row with its take's length; ``--only`` picks a motion's rows of
    every length by its plain label, and nothing that merely starts alike."""
    bb = _bench_balance()
    turn = "edited turn (virtual hand)"
    assert bb.take_label(turn, None) == turn
    assert bb.take_label(turn, 21.0) == f"{turn} [21 s take]"
    assert bb.take_label(turn, 20.5) == f"{turn} [20.5 s take]"
    for label in (turn, bb.take_label(turn, 22.0)):
        assert bb.selected(label, None) and bb.selected(label, (turn,))
        assert not bb.selected(label, ("edited turn",)) and not bb.selected(label, ("built-in walk",))
    assert bb.selected(bb.take_label(turn, 22.0), (bb.take_label(turn, 22.0),))
    assert not bb.selected(bb.take_label(turn, 22.0), (bb.take_label(turn, 21.0),))


def test_bench_motions_builds_only_what_only_picks():
    """``motions(only=...)`` returns just the picked rows, one per take length, each edited for its
    take's length less half a second (less the mapper's fixed delay, 0.13 s)."""
    bb = _bench_balance()
    rows = bb.motions(6.0, (6.5, 7.0), ("edited turn (virtual hand)",))
    assert [r[0] for r in rows] == ["edited turn (virtual hand) [6.5 s take]",
                                    "edited turn (virtual hand) [7 s take]"]
    lengths = np.array([(r[2].n_frames - 1) / r[2].fps for r in rows])
    assert np.all((lengths > [5.8, 6.3]) & (lengths < [6.0, 6.5]))
    assert lengths[1] - lengths[0] == pytest.approx(0.5, abs=1e-9)
    assert bb.motions(6.0, only=("probe turn",))[0][0] == "probe turn"


def test_seeds_in_worker_processes_match_one_process():
    """``seeds(jobs=2)`` plays the same seeds as one process does, row for row, and reports each (on 6 s
    the per-tick layer, measured: seed 7's zigzag stands and leans, seed 8's circle falls at 5.8 s, so the
    rows carry numbers to compare)."""
    bb = _bench_balance()
    rows1: list[dict] = []
    rows2: list[dict] = []
    one = bb.seeds(2, duration=6.0, balance=True, first=7, report=rows1.append)
    two = bb.seeds(2, duration=6.0, balance=True, first=7, jobs=2, report=rows2.append)
    assert one == two and one["runs"] == 2 and one["errors"] == 0
    assert rows1 == sorted(rows2, key=lambda r: r["seed"])
    assert [(r["seed"], r["kind"]) for r in rows1] == [(7, "zigzag"), (8, "turn")]
    assert any(r["lean_ratio"] is not None or r["fall_s"] is not None for r in rows1)
    with pytest.raises(ValueError, match="jobs"):
        bb.seeds(1, jobs=0)


@pytest.fixture(scope="module")
def walk8():
    return retarget_motion(builtin_walk(duration=8.0))


@pytest.mark.parametrize("force", [(200.0, 0.0, 0.0), (-200.0, 0.0, 0.0)])
def test_200n_push_mid_walk_is_survived(walk8, force):
    """Issue 7: a 200 N push of 0.2 s at the pelvis at 2 s of an 8 s walk (which stands unpushed),
    forward and backward: the body walks on to the end. Sideways pushes are not yet survived (it
    falls 2.4-5 s after them; docs/physics.md), so they are measured, not asserted here."""
    h, ref = walk8
    rec = play_physical(h, ref, assist="off", balance=True, push=(2.0, 0.2, force))
    assert rec.n_frames == ref.n_frames and _fall_time(rec) is None


# --- mode="wrench" (contact-consistent balance, simglove.sim.wrench) ---------------------------------


def _standing(h, q):
    """Model, data posed at ``q`` (kinematics done), the wrench distributor, the leg joints and the
    foot corners there."""
    import mujoco

    from simglove.canonical import SIDES
    from simglove.sim.wrench import WrenchDistributor

    m = h.new_model()
    d = mujoco.MjData(m)
    leg = np.array([[m.joint(f"{sd}_{k}").id for k in ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex",
                                                       "ankle_inv", "toe")] for sd in SIDES])
    wd = WrenchDistributor(m, h.foot_geoms, SIDES, leg)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    return m, d, wd, leg, wd.corners(d)


def test_wrench_distribution_reproduces_a_feasible_wrench_and_respects_friction(walk):
    from simglove.sim.wrench import distribute_wrench

    h, ref = walk
    _, d, _, _, pts = _standing(h, ref.qpos[0])
    pts[:, 2] = 0.0  # both feet flat on the floor
    com = d.subtree_com[0].copy()
    com[:2] = pts[:, :2].mean(axis=0)  # COM above the support
    want = np.array([30.0, -20.0, 700.0, 8.0, -10.0, 2.0])
    for exact in (False, True):
        f, got = distribute_wrench(pts, com, want[:3], want[3:], 0.8, exact=exact)
        assert np.allclose(got, want, atol=0.02 * 700.0)
        # The forces are the ones reported and lie inside the friction pyramid.
        r = pts - com
        assert np.allclose(np.concatenate([f.sum(axis=0), np.cross(r, f).sum(axis=0)]), got)
        assert np.all(f[:, 2] >= -1e-9)
        assert np.all(np.abs(f[:, :2]) <= 0.8 * f[:, 2:3] + 1e-6)
    # An infeasible pull (more than μ·N sideways, or pulling the floor) is cut to the cone.
    f, got = distribute_wrench(pts, com, np.array([900.0, 0.0, 700.0]), np.zeros(3), 0.8)
    assert np.all(np.abs(f[:, :2]) <= 0.8 * f[:, 2:3] + 1e-6) and got[0] < 0.8 * got[2] + 1e-6
    f, got = distribute_wrench(pts, com, np.array([0.0, 0.0, -100.0]), np.zeros(3), 0.8)
    assert np.allclose(f, 0.0)


def test_wrench_leg_torques_match_mj_jac_and_gravity(walk):
    import mujoco

    from simglove.sim.wrench import contact_jacobian_torques

    h, ref = walk
    m, d, wd, leg, pts = _standing(h, ref.qpos[7])
    f = np.random.default_rng(3).normal(size=pts.shape) * 50.0
    dof = m.jnt_dofadr[leg.reshape(-1)]
    gen = contact_jacobian_torques(m, d, pts, wd.cbody, f)
    assert np.allclose(wd.leg_torques(d, pts, np.arange(pts.shape[0]), f), -gen[dof], atol=1e-9)
    # The closed-form gravity torque is MuJoCo's static bias force on the leg hinges.
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    assert np.allclose(wd.gravity_torques(d), d.qfrc_bias[dof], atol=1e-9)


def test_wrench_mode_outlasts_plain_servos_and_reproduces_its_wrench_when_standing(walk):
    from simglove.errors import ValidationError

    h, ref = walk
    plain = _fall_time(play_physical(h, ref, assist="off", swing_clearance=False))
    rec = play_physical(h, ref, assist="off", balance=BalanceConfig(mode="wrench"))
    bal = _fall_time(rec)
    assert plain is not None and plain < 1.0
    assert bal is None or bal > 2.0 * plain  # measured: no fall in the 3 s clip (20 s walk: no fall)
    assert np.all(np.isfinite(rec.extras["balance_offset"]))
    with pytest.raises(ValidationError):
        play_physical(h, ref, assist="off", balance=BalanceConfig(mode="nope"), seconds=0.1)


def test_wrench_controller_tick_on_the_start_pose(walk):
    """At the first tick (both feet down, the start pose) the distributed contact forces reproduce the
    desired vertical force and the pelvis torque, inside the friction cone."""
    import mujoco

    from simglove.sim.assist import AssistConfig
    from simglove.sim.balance import BalanceController
    from simglove.sim.physical import physics_model

    h, ref = walk
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    d = mujoco.MjData(m)
    q = np.asarray(ref.qpos)
    d.qpos[:] = q[0]
    mujoco.mj_kinematics(m, d)
    # w_swing_reg 0: at the walk's first frame both clip feet are 5 cm up (heel off / before the strike),
    # which the default's swing-foot regularisation reads as swinging and loads less.
    ctl = BalanceController(h, m, balance_reference(h, q, ref.fps, np.zeros(1)),
                            BalanceConfig(mode="wrench", w_swing_reg=0.0))
    d.qpos[2] -= ctl.wd.corners(d)[:, 2].min()
    mujoco.mj_forward(m, d)
    off = ctl.offsets(d, 0, 0.008)
    assert off.shape == (len(h.hinge_qpos),) and np.all(np.abs(off) <= ctl.max_off + 1e-12)
    want, got, f = ctl.last_wrench_des, ctl.last_wrench, ctl.last_force
    assert f.shape[0] >= 4
    assert abs(got[2] - want[2]) < 0.05 * want[2]
    assert np.linalg.norm(got[3:] - want[3:]) < 0.2 * max(np.linalg.norm(want[3:]), 20.0)
    assert np.all(np.abs(f[:, :2]) <= ctl.cfg.mu * f[:, 2:3] + 1e-6)


def test_smoothed_reference_removes_frame_jumps(walk):
    """The wrench mode plays the clip smoothed (REF_SMOOTH_S): a one-frame jump in the clip becomes a
    target offset back toward the smoothed angle; the root quaternion stays unit."""
    from simglove.sim.balance import REF_SMOOTH_S, smooth_reference

    h, ref = walk
    q = np.asarray(ref.qpos)[:90].copy()
    j = h.hinge_qpos[3]
    q[40, j] += 0.5  # a glove-edit style spike
    qs = smooth_reference(q, ref.fps, REF_SMOOTH_S)
    assert abs(qs[40, j] - q[40, j]) > 0.3 and np.allclose(np.linalg.norm(qs[:, 3:7], axis=1), 1.0)
    fi = np.arange(90, dtype=np.float64)
    br = balance_reference(h, q, ref.fps, fi, smooth_s=REF_SMOOTH_S)
    assert br.hinge_dq is not None and br.hinge_dq[40, 3] < -0.3
    assert balance_reference(h, q, ref.fps, fi).hinge_dq is None  # default: played as is


def test_wrench_default_smooth_start_on_a_jittered_clip(walk):
    """Default layer (wrench, smoothed clip, smoothed start velocities): a clip whose first frames jump
    (root height by 5 cm, joints) does not crouch at its start."""
    h, ref = walk
    q = np.asarray(ref.qpos)[:90].copy()
    q[1:4, 2] -= 0.05
    q[1:4, h.hinge_qpos] += 0.15
    from simglove.body.retarget import QposTrajectory

    jit = QposTrajectory(qpos=q, fps=ref.fps, ground_offset=ref.ground_offset)
    assert BalanceConfig().mode == "wrench"
    rec = play_physical(h, jit, assist="off", balance=True, seconds=1.0, stop_on_fall=False)
    raw = play_physical(h, jit, assist="off", balance=BalanceConfig(ref_smooth_s=0.0, smooth_start=False),
                        seconds=1.0, stop_on_fall=False)
    drop = rec.com[0, 2] - rec.com[:30, 2].min()
    drop_raw = raw.com[0, 2] - raw.com[:30, 2].min()
    # Measured: 2.5 cm against 0.71 m (the unsmoothed start crouches and collapses, as the edited zigzag).
    assert drop < 0.1 < 0.3 < drop_raw and not rec.extras["fallen"][:30].any()


def test_wrench_row_weights_trade_torque_for_horizontal_force(walk):
    """A roll torque that one foot cannot produce by its centre of pressure: with the torque rows first
    (default) the contacts make it as sideways force; weighting the horizontal force rows (``w_fxy_weight``)
    keeps the force and gives up torque; ``yaw_weight`` 0 leaves the yaw moment free."""
    from simglove.sim.wrench import distribute_wrench

    h, ref = walk
    _, _, wd, _, pts = _standing(h, ref.qpos[0])
    pts = pts[wd.side == 0]  # the left foot alone
    pts[:, 2] = 0.0
    com = np.array([*pts[:, :2].mean(axis=0), 0.9])
    force, torque = np.array([0.0, 0.0, 700.0]), np.array([200.0, 0.0, 0.0])
    _, a = distribute_wrench(pts, com, force, torque, 0.8, torque_weight=10.0)
    _, b = distribute_wrench(pts, com, force, torque, 0.8, torque_weight=10.0, force_xy_weight=10.0)
    assert abs(a[3] - 200.0) < 20.0 and abs(a[1]) > 150.0  # the torque, at ~200 N sideways
    assert abs(b[1]) < 0.5 * abs(a[1]) and abs(b[3] - 200.0) > abs(a[3] - 200.0)
    twist = np.array([0.0, 0.0, 60.0])
    _, c = distribute_wrench(pts, com, force, twist, 0.8, torque_weight=10.0, yaw_weight=0.0)
    _, e = distribute_wrench(pts, com, force, twist, 0.8, torque_weight=10.0)
    assert abs(c[5]) < 1e-6 + 0.2 * abs(e[5]) and abs(e[5] - 60.0) < 10.0


def test_wrench_pitch_row_weight_about_the_heading():
    # The horizontal torque rows taken about the heading (roll) and across it (pitch): with the pitch
    # weight equal to the torque weight nothing changes; lower, the pitch torque gives way first.
    from simglove.sim.wrench import distribute_wrench

    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.1, 0.1, (8, 2)), np.zeros(8)]
    com = np.array([0.0, 0.0, 0.9])
    force, torque = np.array([10.0, -5.0, 700.0]), np.array([60.0, -80.0, 1.0])
    h = np.array([0.6, 0.8])
    f1, a1 = distribute_wrench(pts, com, force, torque, torque_weight=10.0)
    f2, a2 = distribute_wrench(pts, com, force, torque, torque_weight=10.0, pitch=(h[0], h[1], 10.0))
    assert np.allclose(f1, f2, atol=1e-8) and np.allclose(a1, a2, atol=1e-8)
    f3, a3 = distribute_wrench(pts, com, force, torque, torque_weight=10.0, pitch=(h[0], h[1], 1.0))
    r = pts - com
    assert np.allclose(np.concatenate([f3.sum(axis=0), np.cross(r, f3).sum(axis=0)]), a3)  # world frame
    across = np.array([-h[1], h[0]])
    err = lambda a: (abs((a[3:5] - torque[:2]) @ h), abs((a[3:5] - torque[:2]) @ across))  # noqa: E731
    assert err(a3)[1] > err(a1)[1]


def test_balance_controller_modes_share_one_class(walk):
    """The wrench tick lives in simglove.sim.balance_wrench (WrenchMode, mixed into BalanceController);
    both modes run from the same controller and only wrench builds the distributor."""
    from simglove.sim.assist import AssistConfig
    from simglove.sim.balance import BalanceController
    from simglove.sim.balance_wrench import WrenchMode
    from simglove.sim.physical import physics_model

    h, ref = walk
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    q = np.asarray(ref.qpos)
    br = balance_reference(h, q, ref.fps, np.zeros(1))
    w = BalanceController(h, m, br, BalanceConfig(mode="wrench"))
    s = BalanceController(h, m, br, BalanceConfig(mode="simbicon"))
    assert isinstance(w, WrenchMode) and w.wrench and hasattr(w, "wd")
    assert not s.wrench and not hasattr(s, "wd")


def test_course_start_speed_does_not_depend_on_the_start_frame(walk):
    # The course's edge velocity is fitted over COM_PAD_FIT_S: started anywhere in the step, the course
    # starts near the walk's mean speed (the 0.2 s end difference gave 0.8-1.8 m/s).
    h, ref = walk
    q = np.asarray(ref.qpos)
    v0 = [balance_reference(h, q[k:], ref.fps, np.arange(3.0)).com_vel[0, 0] for k in range(0, 31, 5)]
    assert min(v0) > 1.05 and max(v0) < 1.45


#: The layer before the swing foot's toes-up turn, the low-foot-only clearance, the sole levelling and
#: the pitch row's weight (``docs/physics.md``, Balance, "Swing toes, low-foot clearance, level soles"),
#: and before the landing lead / touch hold of the swing offsets ("Landing lead and touch hold").
OLD_DEFAULTS = dict(swing_ankle_deg=0.0, clear_m=0.0, sole_level=0.0, w_pitch_weight=None, land_lead_s=0.0,
                    swing_touch=0.0)


def test_walk_started_mid_step_stands_5s():
    # Started mid-step (frames 3, 10, 15, 25, 33, 40 in), the default stands 5 s from five of the six
    # with hip / knee RMS 2.8-4.6° / 4.4-5.3° (measured: frame 10 falls at 3.4 s since the layer no
    # longer places a foot when none stands, which made it left/right symmetric; the 20 s walk stands
    # from 15 of 16 start frames 0-100 either way); the previous defaults stood from two (fell at
    # 1.9-5.0 s).
    from simglove.body.retarget import QposTrajectory

    h, ref = retarget_motion(builtin_walk(duration=5.1))
    stood = old_stood = 0
    for start in (3, 10, 15, 25, 33, 40):
        late = QposTrajectory(qpos=np.asarray(ref.qpos)[start:], fps=ref.fps, ground_offset=ref.ground_offset)
        rec = play_physical(h, late, assist="off", balance=BalanceConfig())
        if _fall_time(rec) is None:
            stood += 1
            m = physical_metrics(rec, late, h)
            assert m["tracking_hip_rms_deg"] < 8.0 and m["tracking_knee_rms_deg"] < 8.0  # issue 7's bound
        old = play_physical(h, late, assist="off", balance=BalanceConfig(**OLD_DEFAULTS))
        old_stood += _fall_time(old) is None
    assert stood >= 5 and old_stood <= 2


def test_cmu_walk_looped_stands_20s_assist_off(mocap_dir):
    # CMU 07_01 looped to 20 s from its first frame: stands, hip / knee RMS within issue 7's 8° (measured
    # 4.3° / 7.3°; it stands from frames 5 / 10 / 15 too; the previous defaults fell at 2.9 s;
    # docs/physics.md, Balance).
    from simglove.motion.bvh import read_bvh
    from simglove.pipeline import loop_trajectory, prepare_base

    b = prepare_base(read_bvh(mocap_dir / "07_01.bvh").motion.slice(1))
    ref = loop_trajectory(b.humanoid, b.trajectory, 20.0)
    rec = play_physical(b.humanoid, ref, assist="off", balance=True)
    assert _fall_time(rec) is None
    m = physical_metrics(rec, ref, b.humanoid)
    assert m["tracking_hip_rms_deg"] < 8.0 and m["tracking_knee_rms_deg"] < 8.0


def test_sole_levelling_flattens_a_rolled_reference_foot(walk):
    # The right ankle inverted 15° more through the clip (the foot rolls 7-12°, as the CMU walks' right
    # foot stands 16-19°): on the frames it stands, the offsets (ankle hinges only) level it within 1°.
    import mujoco

    from simglove.sim.balance_sole import sole_level_offsets

    h, ref = walk
    m = h.model
    d = mujoco.MjData(m)
    q = np.asarray(ref.qpos)[:60].copy()
    q[:, m.jnt_qposadr[m.joint("right_ankle_inv").id]] += np.radians(15.0)
    off = sole_level_offsets(h, q)
    ankles = {int(np.flatnonzero(h.hinge_qpos == m.jnt_qposadr[m.joint(f"{s}_ankle_{k}").id])[0])
              for s in ("left", "right") for k in ("flex", "inv")}
    assert set(np.flatnonzero(np.abs(off).max(axis=0) > 0)) <= ankles
    foot = m.body("right_foot").id

    def roll_and_height(qq):
        d.qpos[:] = qq
        mujoco.mj_kinematics(m, d)
        return np.degrees(np.arcsin(d.xmat[foot].reshape(3, 3)[2, 1])), d.xpos[foot, 2]

    fixed = q.copy()
    fixed[:, h.hinge_qpos] += off
    z = np.array([roll_and_height(qq)[1] for qq in q])
    standing = np.flatnonzero(z < z.min() + 0.02)
    assert standing.size > 5
    for t in standing:
        assert abs(roll_and_height(q[t])[0]) > 5.0 and abs(roll_and_height(fixed[t])[0]) < 1.0


def test_contact_clock_warp_is_inert_at_phase_zero_and_bounded(walk, monkeypatch):
    """``clock_warp_s``: with both feet down at the start the phase offset stays 0 and the tick equals
    the unwarped one; through a walk the offset stays within its limit (and moves), and the walk
    stands."""
    import mujoco

    from simglove.sim import balance as bal
    from simglove.sim.assist import AssistConfig
    from simglove.sim.physical import physics_model

    h, ref = walk
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    q = np.asarray(ref.qpos)
    fi = np.arange(0.0, 10.0, 0.5)
    offs = []
    for cfg in (BalanceConfig(), BalanceConfig(clock_warp_s=0.15, clock_rate=0.5)):
        d = mujoco.MjData(m)
        d.qpos[:] = q[0]
        mujoco.mj_kinematics(m, d)
        ctl = bal.BalanceController(h, m, balance_reference(h, q, ref.fps, fi), cfg)
        d.qpos[2] -= ctl.wd.corners(d)[:, 2].min()
        mujoco.mj_forward(m, d)
        offs.append(ctl.offsets(d, 0, 0.008).copy())
    assert ctl.warp and ctl.phase == 0.0
    np.testing.assert_allclose(offs[1], offs[0], atol=1e-12)

    made = []
    init = bal.BalanceController.__init__

    def keep(self, *a, **k):
        init(self, *a, **k)
        made.append(self)

    monkeypatch.setattr(bal.BalanceController, "__init__", keep)
    rec = play_physical(h, ref, assist="off", balance=BalanceConfig(clock_warp_s=0.1, clock_rate=0.5))
    ph = np.asarray(made[-1].phase_log)
    assert np.all(np.abs(ph) <= 0.1 + 1e-12) and np.abs(ph).max() > 0.005  # it moves (9 ms measured)
    assert _fall_time(rec) is None


@pytest.mark.parametrize("bad", [{"mode": "qp"}, {"cd": float("nan")}, {"mu": -0.1},
                                 {"ref_smooth_s": float("inf")}])
def test_balance_config_rejects_bad_values(bad):
    from simglove.errors import ValidationError

    with pytest.raises(ValidationError, match="simbicon, wrench" if "mode" in bad else next(iter(bad))):
        BalanceConfig(**bad)
    BalanceConfig(ref_smooth_s=None, w_yaw_weight=None)  # optional fields may stay unset


def test_landing_lead_reads_the_clips_stance_ahead_and_touch_bounds_stance(walk):
    # land_lead_s: the swing clearance and toes-up fade by the clip's stance weight that far ahead;
    # touch (the stance weight's height part) is never below the stance weight.
    import mujoco  # noqa: F401

    from simglove.sim.assist import AssistConfig
    from simglove.sim.balance import BalanceController
    from simglove.sim.physical import physics_model

    h, ref = walk
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    q = np.asarray(ref.qpos)
    fi = np.arange(0.0, q.shape[0] - 1, 0.5)
    br = balance_reference(h, q, ref.fps, fi)
    assert br.touch is not None and br.touch.shape == br.stance.shape
    assert np.all(br.touch >= br.stance - 1e-12)
    ctl = BalanceController(h, m, br, BalanceConfig(land_lead_s=0.15))
    lead = np.asarray(ctl.stance_lead)
    want = np.interp(fi + 0.15 * ref.fps, fi, ctl.ref.stance[:, 1])  # the smoothed clip's
    assert np.allclose(lead[:, 1], want)
    assert BalanceController(h, m, br, BalanceConfig(land_lead_s=0.0)).stance_lead is not None


def test_support_weight_counts_planted_feet_not_skimming_swing_toes(walk):
    # support_fwd_v: the touch weight gated by the clip foot's forward speed relative to the pelvis
    # (balance_ref.support_weights). The built-in walk's swing feet skim the 2-4 cm band, so its touch
    # weight has both feet down ~60 % of the time; the support weight keeps the double support of the
    # step changes only, and never reads a planted foot (stance) as off.
    from simglove.sim.assist import AssistConfig
    from simglove.sim.balance import BalanceController, support_weights
    from simglove.sim.physical import physics_model

    h, ref = walk
    q = np.asarray(ref.qpos)
    br = balance_reference(h, q, ref.fps, np.arange(q.shape[0], dtype=np.float64), smooth_s=0.05)
    assert br.foot_fwd is not None and br.foot_fwd.shape == br.stance.shape
    st, touch = support_weights(br, 0.0, 1.0)  # off: the reference's own weights
    assert st is br.stance and touch is br.touch
    st, sup = support_weights(br, 0.5, 0.0)
    assert st is br.stance
    assert np.all(sup >= br.stance - 1e-12) and np.all(sup <= np.maximum(br.touch, br.stance) + 1e-12)
    both_touch = np.mean((br.touch >= 0.5).all(axis=1))
    both_sup = np.mean((sup >= 0.5).all(axis=1))
    assert both_touch > 0.4 and 0.0 < both_sup < 0.2
    assert np.mean((sup < 0.5).all(axis=1)) < 0.02  # some foot supports nearly all the time
    st2, _ = support_weights(br, 0.5, 1.0)  # double support in the stance weight
    assert np.allclose(st2, sup) and np.mean((br.stance < 0.5).all(axis=1)) > 0.1
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    ctl = BalanceController(h, m, br, BalanceConfig(support_fwd_v=0.5, support_stance=1.0))
    assert np.allclose(ctl.stance, st2) and np.allclose(ctl.touch, sup)


def test_support_weight_paths_play(walk):
    # The support weight in the touch hold, the stance weights and the wrench's swing regulariser: the
    # layer plays (finite offsets) and the clip's stance weights stay the reference's without it.
    h, ref = walk
    for cfg in (BalanceConfig(support_fwd_v=0.5),
                BalanceConfig(support_fwd_v=0.5, support_stance=1.0, w_swing_reg=10.0)):
        rec = play_physical(h, ref, assist="off", balance=cfg, seconds=0.5)
        assert np.all(np.isfinite(rec.extras["balance_offset"]))


def test_stance_pitch_turns_a_stance_foot_toward_the_clips_pitch(walk):
    # stance_pitch (off by default): the ankle offsets turn a clip-stance foot toward the clip foot's
    # world pitch; applied to the pose they shrink its pitch error and leave its roll.
    import math

    import mujoco

    from simglove.sim.assist import AssistConfig
    from simglove.sim.balance import BalanceController
    from simglove.sim.physical import physics_model

    h, ref = walk
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    q = np.asarray(ref.qpos)
    br = balance_reference(h, q, ref.fps, np.arange(q.shape[0], dtype=np.float64))
    assert br.foot_pitch is not None and br.foot_pitch.shape == br.stance.shape
    assert BalanceController(h, m, br).pitch_on is False  # the default is off
    ctl = BalanceController(h, m, br, BalanceConfig(stance_pitch=1.0))
    st, fp = np.asarray(ctl.stance), ctl.ref.foot_pitch  # the controller's (smoothed) reference
    s = int(np.argmax(st[:, 0] > 0.99))  # a frame the clip stands on its left foot
    d = mujoco.MjData(m)
    d.qpos[:] = q[s]
    ja = m.jnt_qposadr[ctl.leg_j[0, 4]]
    d.qpos[ja] += 0.2  # the simulated left foot turned off the clip's pitch through its ankle
    mujoco.mj_kinematics(m, d)

    def pitch_roll(dd):
        R = dd.geom_xmat[ctl.sole_g[0]]
        return math.asin(R[6]), math.atan2(-R[7], R[8])

    p0, r0 = pitch_roll(d)
    ctl.off[:] = 0.0
    ctl._stance_pitch(d, s)
    for jj in (4, 5):
        d.qpos[m.jnt_qposadr[ctl.leg_j[0, jj]]] += ctl.off[ctl.leg_act_l[jj]]
    mujoco.mj_kinematics(m, d)
    p1, r1 = pitch_roll(d)
    e0, e1 = abs(fp[s, 0] - p0), abs(fp[s, 0] - p1)
    assert st[s, 0] > 0.99 and e0 > math.radians(5) and e1 < 0.1 * e0
    assert abs(r1 - r0) < math.radians(1.0)


def test_no_placement_when_no_foot_stands_either_side(walk):
    """At a step change neither the simulated feet (both off their flat height) nor the clip's stance
    weights say which foot stands; the swing placement then adds nothing to either leg. (It used to take
    the left foot as the stance foot and place the right one, which broke the layer's left/right
    symmetry: a mirrored clip played differently and every left turn fell; 12 % of a walk's ticks.) With
    a stance foot known, it does place: the same call with the left foot standing moves the right hip."""
    import mujoco

    import simglove.sim.physical as physical

    h, ref = walk
    box = {}

    def fake(humanoid, m, d, cfg, bounds, U, *rest):
        box.update(m=m, d=d, ctl=rest[-3])

    orig = physical.simulate
    physical.simulate = fake
    try:
        play_physical(h, ref, assist="off", balance=True)
    finally:
        physical.simulate = orig
    m, d, ctl = box["m"], box["d"], box["ctl"]
    mujoco.mj_forward(m, d)
    f0, f1 = [0.0, 0.1, 0.0], [0.0, -0.1, 0.0]
    for sw, st, moves in (((0.0, 0.0), (0.0, 0.0), False), ((1.0, 0.0), (1.0, 0.0), True)):
        ctl.off[:] = 0.0
        ctl._swing_placement(d, 40, f0, f1, sw, st, 0.3, 0.05, 0.4, 0.2)  # COM ahead and to the left
        assert bool(np.any(ctl.off != 0.0)) == moves, (sw, st)
