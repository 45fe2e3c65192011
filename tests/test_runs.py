"""Runs rebuilt physically: alternating single-leg stances on planted feet, ballistic flights between."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from simglove.body.runs import (
    MAX_SPEED_M_S,
    RUN_DUTY,
    SWING_CLEAR_M,
    consistent_runs,
    running,
    stances,
    stride_hz,
)
from simglove.canonical import GRAVITY, JOINT_NAMES
from simglove.errors import RunFitError, ValidationError
from simglove.pipeline import edit, glove_take
from simglove.sim.record import foot_corners

SIDES = ("left", "right")


@pytest.fixture(scope="module")
def run(walk_capture):
    """The foot-locked edited run (6 s) and the rebuilt one, with each frame's COM and foot data."""
    base, cap = walk_capture
    h = base.humanoid
    e = edit(base, cap.mapping, glove_take("virtual:run", duration_s=6.0), runs=False)
    fps = e.trajectory.fps
    q_in = e.trajectory.qpos
    q = consistent_runs(h, q_in, fps)
    return h, q_in, fps, q, _kinematics(h, q)


def _kinematics(h, q: np.ndarray) -> dict[str, np.ndarray]:
    """MuJoCo's kinematics per frame: the COM, each foot's lowest corner and ball (toes body) position."""
    m = h.model
    d = mujoco.MjData(m)
    toes = [m.body(f"{s}_toes").id for s in SIDES]
    com, low, ball = [], [], []
    for f in range(q.shape[0]):
        d.qpos[:] = q[f]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com.append(d.subtree_com[0].copy())
        low.append(foot_corners(m, d, h)[..., 2].min(axis=1))
        ball.append(d.xpos[toes].copy())
    return {"com": np.array(com), "low": np.array(low), "ball": np.array(ball)}


def _on_floor(st: list[tuple[str, int, int]], T: int) -> np.ndarray:
    on = np.zeros((T, 2), dtype=bool)
    for s, a, b in st:
        on[max(a, 0):min(b, T), SIDES.index(s)] = True
    return on


def test_the_virtual_run_is_a_run_and_walks_and_hops_are_not(walk_capture, run) -> None:
    base, cap = walk_capture
    h, q_in, fps, _, _ = run
    assert running(h, q_in, fps)
    assert stride_hz(h, q_in, fps) == pytest.approx(2.0, abs=0.15)  # the scenario's cadence
    for sc in ("walk", "zigzag", "big-strides", "hop"):
        e = edit(base, cap.mapping, glove_take(f"virtual:{sc}", duration_s=6.0), hops=False, runs=False)
        assert not running(h, e.trajectory.qpos, fps), sc


def test_stances_alternate_at_the_run_s_duty_with_a_flight_between(run) -> None:
    h, q_in, fps, _, _ = run
    st = stances(h, q_in, fps)
    T = q_in.shape[0]
    assert [s for s, _, _ in st] == [SIDES[(i + SIDES.index(st[0][0])) % 2] for i in range(len(st))]
    assert st[0][1] <= 0 < st[0][2] and st[-1][2] >= T  # a foot carries the body at both ends
    period = fps / stride_hz(h, q_in, fps)
    lengths = np.array([b - a for _, a, b in st])
    assert np.all(np.abs(lengths - RUN_DUTY * period) <= 1.0)
    flights = np.array([a1 - b0 for (_, _, b0), (_, a1, _) in itertools.pairwise(st)])
    # Evened out (the mapped sweeps gave flights of 2 next to 8 frames); the first, before the glove's
    # first step, may be shorter: the take starts on a foot.
    assert flights[0] >= 3 and flights[1:].min() >= 4 and np.ptp(flights[1:]) <= 3


def test_the_rebuilt_run_flies_free_fall_arcs_with_both_feet_off_the_floor(run) -> None:
    h, q_in, fps, q, kin = run
    st = stances(h, q_in, fps)
    T = q.shape[0]
    on = _on_floor(st, T)
    air = ~on.any(axis=1)
    assert air.mean() > 0.3
    assert kin["low"][air].min() > 0.0  # nothing touches in a flight
    com = kin["com"]
    # Inside each flight (both neighbours in the air too) the COM accelerates at -g and not at all across
    # (the flights cut by the take's ends: not fitted).
    from simglove.metrics import runs

    inner = np.array([f for a, b in runs(air) if a >= 1 and b < T for f in range(a + 1, b - 1)])
    acc = (com[inner + 1] - 2 * com[inner] + com[inner - 1]) * fps**2
    assert np.abs(acc[:, 2] + GRAVITY).max() < 1.5
    assert np.abs(acc[:, :2]).max() < 1.5
    # A body that flies has to push: the COM leaves each stance rising at the speed its arc starts with,
    # g·T/2 for a flight of T (its arc from the last stance frame to the first).
    inside = [(a, b) for a, b in runs(air) if a >= 1 and b < T]
    for i, (a, b) in enumerate(inside):
        dur = (b - a + 1) / fps
        v_off = (com[a] - com[a - 1])[2] * fps  # the arc's mean speed over its first frame
        chord = (com[b, 2] - com[a - 1, 2]) / dur
        assert v_off == pytest.approx(chord + 0.5 * GRAVITY * (dur - 1.0 / fps), abs=0.02)
        assert v_off > 0.2 or i == 0  # (the first flight, before the glove's first step, is shorter)


def test_each_stance_foot_stays_planted_and_the_swing_foot_clears_the_floor(run) -> None:
    h, q_in, fps, q, kin = run
    st = stances(h, q_in, fps)
    T = q.shape[0]
    for s, a, b in st:
        a, b, k = max(a, 0), min(b, T), SIDES.index(s)
        if b <= a:
            continue  # (a stance past the take's end)
        ball = kin["ball"][a:b, k]
        assert np.linalg.norm(ball[:, :2] - ball[:1, :2], axis=1).max() < 1e-3, (s, a)
        assert np.abs(kin["low"][a:b, k]).max() < 5e-4, (s, a)  # on the floor, not in it
    on = _on_floor(st, T)
    assert kin["low"].min() > -5e-4
    # Swing feet keep SWING_CLEAR_M away from their take-offs and touch-downs.
    for k in range(2):
        for f in range(T):
            if not on[max(0, f - 5):f + 6, k].any():
                assert kin["low"][f, k] >= SWING_CLEAR_M - 1e-3


def test_the_rebuilt_run_keeps_course_speed_cap_and_everything_above_the_legs(run) -> None:
    h, q_in, fps, q, kin = run
    # The COM's speed over each stride (the pelvis's swings about it within the step).
    n = round(fps / stride_hz(h, q_in, fps))
    com = kin["com"][:, :2]
    v = np.linalg.norm(com[n:] - com[:-n], axis=1) / (n / fps)
    assert v.max() <= MAX_SPEED_M_S * 1.03
    assert np.median(v) > 0.95 * MAX_SPEED_M_S  # the edit is faster than the cap
    # The course's heading is the foot-locked one (the wrist steers).
    d_in, d_out = q_in[-1, :2] - q_in[0, :2], q[-1, :2] - q[0, :2]
    cos = d_in @ d_out / (np.linalg.norm(d_in) * np.linalg.norm(d_out))
    assert cos > 0.99
    legs = {h.hinge_qpos[JOINT_NAMES.index(f"{s}_{n}")] for s in SIDES
            for n in ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex", "toe")}
    keep = [c for c in range(3, q.shape[1]) if c not in legs]
    assert np.array_equal(q[:, keep], q_in[:, keep])


def test_edit_rebuilds_runs_only_when_asked(walk_capture, run) -> None:
    """``runs=None`` rebuilds what :func:`running` finds and nothing else; the default keeps the
    foot-locked run (which plays best with the assist)."""
    base, cap = walk_capture
    q_in, q = run[1], run[3]
    take = glove_take("virtual:run", duration_s=6.0)
    assert np.array_equal(edit(base, cap.mapping, take, runs=None).trajectory.qpos, q)
    assert np.array_equal(edit(base, cap.mapping, take).trajectory.qpos, q_in)
    walk = glove_take("virtual:walk", duration_s=6.0)
    assert np.array_equal(edit(base, cap.mapping, walk, runs=None).trajectory.qpos,
                          edit(base, cap.mapping, walk).trajectory.qpos)


def test_an_unsolvable_run_keeps_the_foot_locked_edit(walk_capture, run, monkeypatch) -> None:
    import simglove.body.runs as runs_module

    base, cap = walk_capture
    _, q_in, _, _, _ = run
    take = glove_take("virtual:run", duration_s=6.0)
    monkeypatch.setattr(runs_module, "IK_FAIL_M", -1.0)
    with pytest.warns(UserWarning, match="the foot-locked edit is kept"):
        auto = edit(base, cap.mapping, take, runs=None)
    assert np.array_equal(auto.trajectory.qpos, q_in)
    with pytest.raises(RunFitError, match=r"the (left|right) leg .* at \d+\.\d\d s"):
        edit(base, cap.mapping, take, runs=True)


def test_consistent_runs_names_bad_input(run) -> None:
    h, q_in, fps, _, _ = run
    bad = q_in.copy()
    bad[7, 9] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        consistent_runs(h, bad, fps)
    with pytest.raises(ValidationError, match=r"\(T, \d+\)"):
        consistent_runs(h, q_in[:, :-1], fps)
    # A standing body has no steps: nothing to fit.
    still = np.repeat(q_in[:1], 60, axis=0)
    assert np.array_equal(consistent_runs(h, still, fps), still)


@pytest.mark.parametrize("start", [2, 5, 9, 13])
def test_a_run_cut_anywhere_starts_on_a_foot_and_keeps_its_feet(run, start: int) -> None:
    """Whatever phase the take starts in (one step is 15 frames here), the rebuilt run's first frame has
    a foot on the floor, its stance balls stay put and nothing goes under the floor."""
    h, q_in, fps, _, _ = run
    q_cut = q_in[start:start + 180]
    q = consistent_runs(h, q_cut, fps)
    kin = _kinematics(h, q)
    assert kin["low"][0].min() == pytest.approx(0.0, abs=5e-4)
    assert kin["low"].min() > -5e-4
    T = q.shape[0]
    for s, a, b in stances(h, q_cut, fps):
        a, b, k = max(a, 0), min(b, T), SIDES.index(s)
        if b > a:
            ball = kin["ball"][a:b, k]
            assert np.linalg.norm(ball[:, :2] - ball[:1, :2], axis=1).max() < 1e-3, (s, a)


def test_a_run_plays_on_stiffer_legs_with_the_balance_layer(walk_capture, run, monkeypatch) -> None:
    """``play_physical`` picks :data:`RUN_BALANCE_GAINS` (knees and ankles stiffer, the same torque
    limits) for a run under either balance controller, :data:`SAMPLING_GAINS` (knees stiffer) for a walk
    under the sampling controller, and nothing else changes its gains: a walk under the per-tick layer
    (``True`` or a config) keeps the balance table, a run without balance keeps the playback table, gains
    given are kept and ``{}`` plays the humanoid's own table. The compiled model's knee and ankle
    servos have the chosen table's kp and torque limit."""
    import simglove.sim.physical as physical
    from simglove.body.retarget import QposTrajectory
    from simglove.sim.balance import BalanceConfig
    from simglove.sim.gains import BALANCE_GAINS, GAINS, PLAYBACK_GAINS, RUN_BALANCE_GAINS, SAMPLING_GAINS
    from simglove.sim.sampling import SamplingConfig

    for g, table in RUN_BALANCE_GAINS.items():
        assert table.torque_limit == BALANCE_GAINS[g].torque_limit
        assert table.kp == (4.0 * BALANCE_GAINS[g].kp if g in ("knee", "ankle") else BALANCE_GAINS[g].kp)
    assert set(SAMPLING_GAINS) == set(BALANCE_GAINS)
    for g, table in SAMPLING_GAINS.items():
        assert (table.kp, table.torque_limit) == ((600.0, 450.0) if g == "knee" else
                                                  (BALANCE_GAINS[g].kp, BALANCE_GAINS[g].torque_limit))
    base, _ = walk_capture
    h, _, fps, q, _ = run
    seen = []
    real = physical.physics_model

    servos = []

    def spy(*args, **kwargs):
        seen.append(kwargs.get("gains"))
        m = real(*args, **kwargs)
        servos.append({g: (float(m.actuator_gainprm[m.actuator(a).id, 0]),
                           float(m.actuator_forcerange[m.actuator(a).id, 1]))
                       for g, a in (("knee", "left_knee"), ("ankle", "right_ankle_flex"))})
        return m

    monkeypatch.setattr(physical, "physics_model", spy)
    ref = QposTrajectory(q, fps)
    given = {"knee": RUN_BALANCE_GAINS["knee"]}
    for kwargs in ({"balance": True}, {}, {"balance": True, "gains": given}):
        physical.play_physical(h, ref, assist="off", seconds=0.1, stop_on_fall=False, **kwargs)
    for b in (True, BalanceConfig()):
        physical.play_physical(h, base.trajectory, assist="off", balance=b, seconds=0.1, stop_on_fall=False)
    physical.play_physical(h, base.trajectory, assist="off", gains={}, seconds=0.1, stop_on_fall=False)
    sampling = SamplingConfig(samples=2, elite=1, horizon_s=0.05)
    for r in (ref, base.trajectory):
        physical.play_physical(h, r, assist="off", balance=sampling, seconds=0.05, stop_on_fall=False)
    assert seen == [RUN_BALANCE_GAINS, None, given, None, None, {}, RUN_BALANCE_GAINS, SAMPLING_GAINS]
    tables = [RUN_BALANCE_GAINS, PLAYBACK_GAINS, {**GAINS, **given}, BALANCE_GAINS, BALANCE_GAINS,
              GAINS, RUN_BALANCE_GAINS, SAMPLING_GAINS]
    assert RUN_BALANCE_GAINS["ankle"].kp == 1200.0 != PLAYBACK_GAINS["ankle"].kp  # the ankle tells them apart
    for servo, table in zip(servos, tables, strict=True):
        for g in ("knee", "ankle"):
            assert servo[g] == pytest.approx((table[g].kp, table[g].torque_limit)), g


def test_the_rebuilt_run_flies_assist_free(run) -> None:
    """Issue 7: with the assist off and predictive sampling, the rebuilt run's first 3 s stay up and the
    body leaves the floor: flights of the metric's (no foot within 1 cm) at least 60 ms on average. With
    the balance table's softer knees and ankles it flew 7 flights of 21 ms in 10 s."""
    from simglove.body.retarget import QposTrajectory
    from simglove.metrics import physical_metrics
    from simglove.sim.physical import play_physical
    from simglove.sim.sampling import SamplingConfig

    h, _, fps, q, _ = run
    ref = QposTrajectory(q, fps)
    rec = play_physical(h, ref, assist="off", balance=SamplingConfig(), seconds=3.0)
    m = physical_metrics(rec, ref, h)
    assert not m["fell"]
    assert m["assist_force_rms_mg"] == 0.0
    assert m["flight_phases"] >= 5 and m["flight_time_mean_ms"] >= 60.0, m
