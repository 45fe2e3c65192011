"""Two-footed hops rebuilt physically: free-fall flights, fixed flat feet, the mapped legs in the air."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.body.hops import (
    BLEND_S,
    LONG_STANCE,
    MAX_FLIGHT_S,
    MAX_SPEED_M_S,
    STAND_UP_S,
    consistent_hops,
    hop_phases,
    stance_height,
    two_footed,
)
from simglove.body.retarget import QposTrajectory
from simglove.canonical import GRAVITY, JOINT_NAMES
from simglove.errors import ValidationError
from simglove.pipeline import edit, glove_take
from simglove.sim.kinematic import play_kinematic


@pytest.fixture(scope="module")
def hop(walk_capture):
    """The foot-locked edited hop (8 s), its lift and wrist course, and the fitted hop."""
    base, cap = walk_capture
    e = edit(base, cap.mapping, glove_take("virtual:hop", duration_s=8.0), hops=False)
    fps = e.trajectory.fps
    T = e.trajectory.qpos.shape[0]
    lift = np.interp(np.arange(T) / fps, e.performance.t, e.performance.lift)
    travel = e.wrist_trajectory.qpos[:, 0:2]
    fitted = consistent_hops(base.humanoid, e.trajectory.qpos, fps, lift, travel)
    return base.humanoid, e.trajectory.qpos, fps, lift, travel, fitted


def test_hop_phases_close_gaps_drop_short_lifts_and_cap_long_ones() -> None:
    fps = 60.0
    lift = np.zeros(200)
    lift[20:30] = lift[31:40] = 0.05  # one flight with a one-frame tracker dip in it
    lift[60:63] = 0.05  # a run's lift: too short for a flight
    lift[80:150] = 0.05  # 70 frames: capped at MAX_FLIGHT_S
    lift[190:] = 0.05  # cut by the take's end: stays stance
    flights, stances = hop_phases(lift, fps)
    assert flights == [(20, 40), (80, 80 + round(MAX_FLIGHT_S * fps))]
    assert stances == [(0, 20), (40, 80), (110, 200)]
    assert hop_phases(np.zeros(50), fps) == ([], [(0, 50)])


@settings(max_examples=40, deadline=None)
@given(st.integers(15, 40), st.floats(0.5, 2.5), st.floats(0.5, 2.5))
def test_a_stance_dip_meets_the_landing_and_take_off_speeds(n: int, v_in: float, v_out: float) -> None:
    fps, z0 = 60.0, 0.9
    z = stance_height(n, fps, v_in, v_out, n / fps, z0)
    dt = 1.0 / fps
    # The end slopes are the two speeds (the samples lie half a frame inside the stance; the dip's
    # curvature vanishes at its ends):
    assert (z[1] - z[0]) / dt == pytest.approx(-v_in, abs=0.04 * (v_in + v_out))
    assert (z[-1] - z[-2]) / dt == pytest.approx(v_out, abs=0.04 * (v_in + v_out))
    assert z[0] == pytest.approx(z0, abs=v_in * dt) and z[-1] == pytest.approx(z0, abs=v_out * dt)
    if v_in == v_out:  # hypothesis tries it: then one half sine, v·T/π deep
        assert z.min() == pytest.approx(z0 - v_in * (n / fps) / np.pi, rel=0.01)


def test_a_stance_dip_stays_within_what_the_legs_reach() -> None:
    """A slow big hop (0.5 s flights, 1 s stances) would dip 0.78 m; capped at 0.3 m it stands up
    between a shallower landing and push, with the same end speeds and no speed jump."""
    fps = 60.0
    z = stance_height(60, fps, 2.45, 2.45, 1.0, 0.9, max_dip=0.3)
    assert z.min() == pytest.approx(0.9 - 0.3, abs=1e-3)
    assert (z[1] - z[0]) * fps == pytest.approx(-2.45, rel=0.05)
    assert np.abs(np.diff(z, 2)).max() * fps**2 < 4 * GRAVITY


@pytest.mark.parametrize("ratio", [1.5, 1.67, 1.83, 1.97, 2.03, 2.5])
def test_stances_of_any_length_keep_the_speed_continuous(ratio: float) -> None:
    """Between one and two typical stances the landing's recovery and the push's crouch used to meet
    at a corner (speed jumps of 0.7-1.8 m/s in one frame)."""
    fps, typical = 60.0, 0.5
    z = stance_height(round(ratio * typical * fps), fps, 1.5, 1.5, typical, 0.9)
    assert np.abs(np.diff(z, 2)).max() * fps**2 < 3 * GRAVITY


def test_a_long_stance_stands_up_between_landing_and_take_off() -> None:
    fps, typical, z0 = 60.0, 0.4, 0.9
    n = round(3 * LONG_STANCE * typical * fps)
    z = stance_height(n, fps, 1.5, 1.2, typical, z0)
    t = (np.arange(n) + 0.5) / fps
    edge = 0.5 * typical + max(0.5 * typical, STAND_UP_S) + 0.02  # a quarter sine, then a rise
    standing = (t > edge) & (t < n / fps - edge)
    assert np.all(z[standing] == z0)
    assert z[: n // 2].min() == pytest.approx(z0 - 1.5 * typical / np.pi, rel=0.01)  # the landing's dip
    assert z[n // 2:].min() == pytest.approx(z0 - 1.2 * typical / np.pi, rel=0.01)  # the push's crouch
    assert np.abs(np.diff(z, 2)).max() * fps**2 < 3 * GRAVITY  # no velocity jump anywhere


def test_the_fitted_hop_flies_free_fall_arcs_and_never_jumps_in_speed(hop) -> None:
    """MuJoCo's whole-body COM as the oracle: in every flight it falls at g and moves at a constant
    horizontal speed from the take-off frame to the landing frame (the legs tuck and extend in the air,
    so the pelvis does not: a pelvis on the arc gave a COM at up to ±1 m/s horizontally in the air)."""
    h, _, fps, lift, _, q = hop
    flights, _ = hop_phases(lift, fps)
    assert len(flights) >= 5
    com = play_kinematic(h, QposTrajectory(q, fps)).com
    v_all = np.diff(com, axis=0) * fps  # row i: frame i to i + 1
    for a, b in flights:
        t = np.arange(a - 1, b + 1) / fps  # the arc runs through the take-off and landing frames
        assert np.polyfit(t, com[a - 1:b + 1, 2], 2)[0] == pytest.approx(-0.5 * GRAVITY, rel=1e-6)
        v = np.diff(com[a - 1:b + 1, :2], axis=0) * fps
        assert np.ptp(v, axis=0).max() < 1e-6
        # The stance leaves and meets the arc at its horizontal speed (the jump was 0.15-0.17 m/s at
        # every take-off after the feet moved under the COM; one speed-match round left 0.1).
        assert np.linalg.norm(v_all[a - 1, :2] - v_all[a - 2, :2]) < 0.03
        assert np.linalg.norm(v_all[b, :2] - v_all[b - 1, :2]) < 0.03
    # Stance dips meet the flights' speeds: the COM's vertical acceleration stays bounded (a speed
    # jump of 0.5 m/s in one frame would read 30 m/s²).
    assert np.abs(np.diff(com[:, 2], 2)).max() * fps**2 < 3 * GRAVITY


def test_the_fitted_hop_stands_over_its_feet(hop) -> None:
    """In every stance the COM is over the touching part of the feet (MuJoCo's kinematics: the corners
    within 5 mm of the floor), averaged over the stance, to within 1 cm along and across the heading
    (planted under the pelvis, the crouched hop's balls and toes lay 7-17 cm ahead of its COM: a pose
    that tips over backwards)."""
    h, _, fps, lift, _, q = hop
    _, stances = hop_phases(lift, fps)
    rec = play_kinematic(h, QposTrajectory(q, fps))
    w, x, y, z = q[:, 3:7].T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    for a, b in stances:
        rel = []
        for f in range(a, b):
            pts = rec.feet[f].reshape(-1, 3)
            on = pts[pts[:, 2] < pts[:, 2].min() + 5e-3, :2] - rec.com[f, :2]
            c, sn = np.cos(yaw[f]), np.sin(yaw[f])
            local = on @ np.array([[c, -sn], [sn, c]])  # (along, across) the heading
            rel.append(0.5 * (local.min(axis=0) + local.max(axis=0)))
        assert np.abs(np.mean(rel, axis=0)).max() < 0.01


def _assert_feet_planted(h, q: np.ndarray, fps: float, lift: np.ndarray, first: int = 0,
                         last: int | None = None, drift: float = 1e-3, rise: float = 5e-3) -> None:
    """MuJoCo's kinematics as the oracle: in every stance the balls of both feet stay where they were
    planted on the floor, within ``drift`` (m) across and ``rise`` (m) up (a raised heel turns about
    them; a sole the hip's rotation rolls rests on its lower edge, the ball raised by as much), and no
    foot goes under the floor. ``first``, ``last``: the stances checked, as a slice."""
    import mujoco

    stances = hop_phases(lift, fps)[1][first:last]
    rec = play_kinematic(h, QposTrajectory(q, fps))
    assert rec.feet[..., 2].min() > -5e-4
    m = h.model
    d = mujoco.MjData(m)
    toes = [m.body(f"{s}_toes").id for s in ("left", "right")]
    for a, b in stances:
        balls = []
        for f in range(a, b):
            d.qpos[:] = q[f]
            mujoco.mj_kinematics(m, d)
            balls.append(d.xpos[toes].copy())
        balls = np.array(balls)  # (frames, 2, 3)
        assert np.linalg.norm(balls[..., :2] - balls[:1, :, :2], axis=-1).max() < drift
        assert np.abs(balls[..., 2] - balls[:1, :, 2]).max() < rise


def test_the_fitted_hop_keeps_its_feet_fixed_and_out_of_the_floor(hop) -> None:
    """(A leg the solve failed on went 130 mm under the floor; without the raise, rolled edges 3.6 mm.)"""
    h, _, fps, lift, _, q = hop
    _assert_feet_planted(h, q, fps, lift)


def _lifts(T: int, *runs: tuple[int, int]) -> np.ndarray:
    x = np.zeros(T)
    for a, b in runs:
        x[a:b] = 0.08
    return x


@pytest.mark.parametrize("case", ["rest first", "rest last", "rest between", "two flights", "slow big hops",
                                  "held up", "no time to stand"])
def test_rests_and_odd_hops_keep_the_feet_reachable(hop, case: str) -> None:
    """The hand resting before, after or between its hops, only two hops, slow big hops (0.5 s flights,
    1 s stances), a hand held up: the body stops travelling while it stands, and its dips stay within
    the legs' reach (from a review: the pelvis travelled on over feet planted 0.6-1.4 m behind, and a
    1 s stance dipped to 9 cm, the feet up to 24 cm under the floor)."""
    h, q_in, fps, lift, travel, _ = hop
    T = lift.shape[0]
    lifts = {
        "rest first": np.where(np.arange(T) < 130, 0.0, lift),
        "rest last": np.where(np.arange(T) >= 300, 0.0, lift),
        "rest between": np.where((np.arange(T) >= 150) & (np.arange(T) < 294), 0.0, lift),
        "two flights": _lifts(T, (100, 118), (150, 168)),
        "slow big hops": _lifts(T, *[(40 + i * 90, 70 + i * 90) for i in range(5)]),
        "held up": _lifts(T, (40, 100), (130, 150), (180, 200), (230, 250)),
        # 0.5 s flights round a 0.52 s stance: too deep for one dip, too short to stand up in between
        # (a fuzz found a 0.34 m rise and fall within three frames there: 1000 m/s²)
        "no time to stand": _lifts(T, (6, 36), (67, 97), (168, 198)),
    }
    q = consistent_hops(h, q_in, fps, lifts[case], travel)
    _assert_feet_planted(h, q, fps, lifts[case])
    com = play_kinematic(h, QposTrajectory(q, fps)).com
    acc = np.abs(np.diff(com[:, 2], 2)) * fps**2  # frame i + 1's
    # From the first flight on the COM's vertical acceleration stays within 3 g; a first stance shorter
    # than its push ("no time to stand": 0.1 s into a 0.5 s flight) starts part-way into it and pushes
    # harder (3.9 g).
    first = hop_phases(lifts[case], fps)[0][0][0]
    assert acc[first - 1:].max() < 3 * GRAVITY
    assert acc.max() < 5 * GRAVITY
    assert q[:, 2].min() > 0.5


def test_the_fitted_hop_flies_the_mapped_legs_and_keeps_everything_else(hop) -> None:
    h, q_in, fps, lift, _, q = hop
    flights, _ = hop_phases(lift, fps)
    n = round(BLEND_S * fps)
    legs = [h.hinge_qpos[JOINT_NAMES.index(f"{s}_{j}")] for s in ("left", "right")
            for j in ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex", "toe")]
    for a, b in flights:
        mid = slice(a + n, b - n)
        assert np.array_equal(q[mid][:, legs], q_in[mid][:, legs])
    rest = [c for c in range(7, q.shape[1]) if c not in legs]
    assert np.array_equal(q[:, rest], q_in[:, rest])  # spine, arms, ankle inversion: the input's
    assert np.array_equal(q[:, 3:7], q_in[:, 3:7])  # so is the root's orientation


def test_feet_on_the_floor_do_not_turn_with_the_body(hop) -> None:
    """The body turning above its planted feet (the input's heading turned at 60 deg/s: ~30 deg per
    stance): the hips' rotation takes most of the turn, and the feet keep their direction (they turned
    with the pelvis before; what is left is the rotation's axis tilting with the flexed hip)."""
    import mujoco

    from simglove.motion.rotations import axis_angle_quat, quat_mul

    h, q_in, fps, lift, travel, _ = hop
    q_turn = q_in.copy()
    t = np.arange(q_in.shape[0]) / fps
    q_turn[:, 3:7] = quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), np.radians(60.0) * t), q_in[:, 3:7])
    q = consistent_hops(h, q_turn, fps, lift, travel)
    _, stances = hop_phases(lift, fps)
    m = h.model
    d = mujoco.MjData(m)
    for side in ("left", "right"):  # (the right hip's rotation once turned its foot twice as far)
        foot = m.body(f"{side}_foot").id
        for a, b in stances[1:-1]:
            yaws = []
            for f in range(a, b):
                d.qpos[:] = q[f]
                mujoco.mj_kinematics(m, d)
                R = d.xmat[foot].reshape(3, 3)
                yaws.append(np.arctan2(R[1, 0], R[0, 0]))
            turned = np.radians(60.0) * (b - a) / fps  # the pelvis's turn in this stance (28-32 deg)
            assert np.ptp(np.unwrap(yaws)) < 0.5 * turned  # measured 0.2-0.44 of it (0.9-1.0 before)


def test_the_fitted_hop_travels_the_hand_s_way_at_a_hop_s_speed(hop) -> None:
    """The body's COM covers each hop (take-off to take-off) at most at the travel cap's speed (the
    course is capped; the COM's offset from the pelvis changes a little from hop to hop)."""
    h, _, fps, lift, travel, q = hop
    com = play_kinematic(h, QposTrajectory(q, fps)).com
    flights, _ = hop_phases(lift, fps)
    for (a, _), (b, _) in itertools.pairwise(flights):
        assert np.linalg.norm(com[b, :2] - com[a, :2]) * fps / (b - a) <= 1.05 * MAX_SPEED_M_S
    way = q[-1, 0:2] - q[0, 0:2]
    hand = travel[-1] - travel[0]
    assert np.dot(way, hand) > 0.9 * np.linalg.norm(way) * np.linalg.norm(hand)


def test_edit_fits_the_hop_and_leaves_gaits_alone(walk_capture, hop) -> None:
    base, cap = walk_capture
    h, q_in, fps, lift, _, _ = hop
    assert two_footed(h, q_in, fps, lift)
    walk = glove_take("virtual:walk", duration_s=6.0)
    auto, off = edit(base, cap.mapping, walk), edit(base, cap.mapping, walk, hops=False)
    assert np.array_equal(auto.trajectory.qpos, off.trajectory.qpos)
    lift_w = np.interp(np.arange(off.trajectory.n_frames) / fps, off.performance.t, off.performance.lift)
    assert not two_footed(h, off.trajectory.qpos, fps, lift_w)
    # Forced on a walk (no flights) there is nothing to fit:
    assert np.array_equal(consistent_hops(h, off.trajectory.qpos, fps, lift_w, off.trajectory.qpos[:, :2]),
                          off.trajectory.qpos)


def test_consistent_hops_names_bad_input(hop) -> None:
    h, q_in, fps, lift, travel, _ = hop
    with pytest.raises(ValidationError, match="lift"):
        consistent_hops(h, q_in, fps, lift[:-1], travel)
    with pytest.raises(ValidationError, match="travel_xy"):
        consistent_hops(h, q_in, fps, lift, travel[:, :1])
    bad = lift.copy()
    bad[5] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        consistent_hops(h, q_in, fps, bad, travel)


def test_the_fitted_hop_plays_physically_without_sliding_its_feet(walk_capture) -> None:
    """End to end (issue 6): the glove-edited hop, foot-locked, slid its lightly loaded feet at 5-7
    mm/frame in physical playback (the mapped legs flex on the floor and extend in the air); rebuilt
    around a ballistic body over fixed feet it skates 1.2-1.4 (10 s take), with real flights."""
    from simglove.metrics import physical_metrics
    from simglove.sim.physical import play_physical

    base, cap = walk_capture
    h = base.humanoid
    take = glove_take("virtual:hop", duration_s=10.0)
    figures = {}
    for hops in (False, True):
        tr = edit(base, cap.mapping, take, hops=hops).trajectory
        figures[hops] = physical_metrics(play_physical(h, tr, assist="auto"), tr, h)
    fitted, locked = figures[True], figures[False]
    assert not fitted["fell"]
    assert fitted["foot_skate_touch_mm_per_frame"] < 2.0
    assert fitted["foot_skate_touch_mm_per_frame"] < 0.5 * locked["foot_skate_touch_mm_per_frame"]
    assert fitted["penetration_max_mm"] < 5.0
    assert fitted["flight_time_mean_ms"] > 150.0


def test_a_hop_the_legs_cannot_be_solved_for_keeps_the_foot_locked_edit(walk_capture, monkeypatch) -> None:
    """Where the legs cannot reach their planted feet (here: any miss at all counts), ``edit`` warns and
    keeps the foot-locked motion; forced with ``hops=True`` the error names the time."""
    import simglove.body.hops as hops_module
    from simglove.errors import HopFitError

    base, cap = walk_capture
    take = glove_take("virtual:hop", duration_s=4.0)
    locked = edit(base, cap.mapping, take, hops=False).trajectory.qpos
    monkeypatch.setattr(hops_module, "IK_FAIL_M", -1.0)
    with pytest.warns(UserWarning, match="the foot-locked edit is kept"):
        auto = edit(base, cap.mapping, take)
    assert np.array_equal(auto.trajectory.qpos, locked)
    with pytest.raises(HopFitError, match=r"at \d+\.\d\d s"):
        edit(base, cap.mapping, take, hops=True)


def test_a_body_turning_on_the_spot_at_the_start_turns_its_feet(hop) -> None:
    """The mapper's heading starts at rest and swings round at the take's start (48 deg within a tenth
    of a second along the virtual zigzag): further than the hips' rotation reaches, so in the take's
    first stance the feet turn with the body instead of failing the fit (it failed by 11 cm)."""
    from simglove.motion.rotations import axis_angle_quat, quat_mul

    h, q_in, fps, lift, travel, _ = hop
    q_turn = q_in.copy()
    # 150 deg in 6 frames (the hop's own hip rotation is small; along the zigzag, where it is not, 48 deg
    # were too many): the legs missed their feet by more than the fit's 1 cm before.
    swing = np.radians(-150.0) * np.clip(np.arange(q_in.shape[0]) / 6.0, 0.0, 1.0)
    q_turn[:, 3:7] = quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), swing), q_in[:, 3:7])
    q = consistent_hops(h, q_turn, fps, lift, travel)
    _assert_feet_planted(h, q, fps, lift, first=1)  # every later stance planted, no foot under the floor


@settings(max_examples=12, deadline=None)
@given(st.lists(st.tuples(st.integers(3, 50), st.integers(1, 90)), min_size=2, max_size=10),
       st.integers(0, 60))
def test_any_pattern_of_lifts_keeps_the_feet_planted_or_says_why(hop, pattern, start) -> None:
    """Random flights and stances (3-50 and 1-90 frames): the fit either keeps every stance's feet
    planted within the fit's tolerance (IK_FAIL_M) and out of the floor, or raises HopFitError naming
    the time; nothing else. (The regular hop's stances hold to a millimetre, the tests above; random
    patterns found up to 2 mm of drift in a deep crouch after a 0.1 s flight, 8.5 mm before the feet
    went under the COM, and 1.1 mm in a long last stance; flights of a few frames put a toe 1.6 mm
    into the floor before the body was raised clear of it.)"""
    from simglove.body.hops import IK_FAIL_M
    from simglove.errors import HopFitError

    h, q_in, fps, _, travel, _ = hop
    lift = np.zeros(q_in.shape[0])
    f = start
    for flight, stance in pattern:
        lift[f:f + flight] = 0.05
        f += flight + stance
    try:
        q = consistent_hops(h, q_in, fps, lift, travel)
    except HopFitError as err:
        assert " s (" in str(err)
        return
    assert np.all(np.isfinite(q))
    if len(hop_phases(lift, fps)[0]) >= 2:
        _assert_feet_planted(h, q, fps, lift, drift=IK_FAIL_M, rise=IK_FAIL_M)
