"""Two-footed hops rebuilt physically: free-fall flights, fixed flat feet, the mapped legs in the air."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.body.hops import (
    BLEND_S,
    LONG_STANCE,
    MAX_FLIGHT_S,
    MAX_SPEED_M_S,
    consistent_hops,
    hop_phases,
    stance_height,
    two_footed,
)
from simglove.body.retarget import QposTrajectory
from simglove.canonical import GRAVITY, JOINT_NAMES
from simglove.errors import ValidationError
from simglove.motion.gait import builtin_walk
from simglove.pipeline import CAPTURE_SECONDS, capture_stage, edit, glove_take, prepare_base
from simglove.sim.kinematic import play_kinematic


@pytest.fixture(scope="module")
def capture():
    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    return base, capture_stage(base, glove_take("virtual:mimic-walk", base=base))


@pytest.fixture(scope="module")
def hop(capture):
    """The foot-locked edited hop (8 s), its lift and wrist course, and the fitted hop."""
    base, cap = capture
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
    # The half sine's end slopes (its samples lie half a frame inside the stance):
    assert (z[1] - z[0]) / dt == pytest.approx(-0.5 * (v_in + v_out), rel=0.05 + 3.0 / n**2)
    assert (z[-1] - z[-2]) / dt == pytest.approx(0.5 * (v_in + v_out), rel=0.05 + 3.0 / n**2)
    assert z.min() == pytest.approx(z0 - 0.5 * (v_in + v_out) * (n / fps) / np.pi, rel=0.01)


def test_a_long_stance_stands_up_between_landing_and_take_off() -> None:
    fps, typical, z0 = 60.0, 0.4, 0.9
    n = round(3 * LONG_STANCE * typical * fps)
    z = stance_height(n, fps, 1.5, 1.2, typical, z0)
    t = (np.arange(n) + 0.5) / fps
    standing = (t > typical + 0.02) & (t < n / fps - typical - 0.02)
    assert np.all(z[standing] == z0)
    assert z[: n // 2].min() == pytest.approx(z0 - 1.5 * typical / np.pi, rel=0.01)  # the landing's dip
    assert z[n // 2:].min() == pytest.approx(z0 - 1.2 * typical / np.pi, rel=0.01)  # the push's crouch
    assert np.abs(np.diff(z, 2)).max() * fps**2 < 3 * GRAVITY  # no velocity jump anywhere


def test_the_fitted_hop_flies_free_fall_arcs_and_never_jumps_in_speed(hop) -> None:
    _, _, fps, lift, _, q = hop
    flights, _ = hop_phases(lift, fps)
    assert len(flights) >= 5
    for a, b in flights:
        t = np.arange(a, b) / fps
        assert np.polyfit(t, q[a:b, 2], 2)[0] == pytest.approx(-0.5 * GRAVITY, rel=1e-6)
    # Stance dips meet the flights' speeds: the pelvis's vertical acceleration stays bounded (a speed
    # jump of 0.5 m/s in one frame would read 30 m/s²).
    assert np.abs(np.diff(q[:, 2], 2)).max() * fps**2 < 3 * GRAVITY


def test_the_fitted_hop_keeps_its_feet_fixed_and_out_of_the_floor(hop) -> None:
    """MuJoCo's kinematics as the oracle: in every stance the balls of both feet stay where they were
    planted (a raised heel turns about them), and no foot goes more than its sole's roll under the
    floor (the legs keep the input's hip rotation, which rolls the sole a little: an edge 1.2-2.2 mm
    down on the virtual hop's takes; a leg the solve failed on went 130 mm under)."""
    h, _, fps, lift, _, q = hop
    _, stances = hop_phases(lift, fps)
    rec = play_kinematic(h, QposTrajectory(q, fps))
    assert rec.feet[..., 2].min() > -3e-3
    import mujoco

    m = h.model
    d = mujoco.MjData(m)
    toes = [m.body(f"{s}_toes").id for s in ("left", "right")]
    for a, b in stances[1:-1]:
        balls = []
        for f in range(a, b):
            d.qpos[:] = q[f]
            mujoco.mj_kinematics(m, d)
            balls.append(d.xpos[toes].copy())
        balls = np.array(balls)  # (frames, 2, 3)
        assert np.linalg.norm(balls - balls[:1], axis=-1).max() < 1e-3


def test_the_fitted_hop_flies_the_mapped_legs_and_keeps_everything_else(hop) -> None:
    h, q_in, fps, lift, _, q = hop
    flights, _ = hop_phases(lift, fps)
    n = round(BLEND_S * fps)
    legs = [h.hinge_qpos[JOINT_NAMES.index(f"{s}_{j}")] for s in ("left", "right")
            for j in ("hip_flex", "hip_add", "knee", "ankle_flex", "toe")]
    for a, b in flights:
        mid = slice(a + n, b - n)
        assert np.array_equal(q[mid][:, legs], q_in[mid][:, legs])
    rest = [c for c in range(7, q.shape[1]) if c not in legs]
    assert np.array_equal(q[:, rest], q_in[:, rest])  # spine, arms, hip rotation: the input's
    assert np.array_equal(q[:, 3:7], q_in[:, 3:7])  # so is the root's orientation


def test_the_fitted_hop_travels_the_hand_s_way_at_a_hop_s_speed(hop) -> None:
    _, _, fps, _, travel, q = hop
    speed = np.linalg.norm(np.diff(q[:, 0:2], axis=0), axis=1) * fps
    assert speed.max() <= MAX_SPEED_M_S + 1e-9
    way = q[-1, 0:2] - q[0, 0:2]
    hand = travel[-1] - travel[0]
    assert np.dot(way, hand) > 0.9 * np.linalg.norm(way) * np.linalg.norm(hand)


def test_edit_fits_the_hop_and_leaves_gaits_alone(capture, hop) -> None:
    base, cap = capture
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


def test_the_fitted_hop_plays_physically_without_sliding_its_feet(capture) -> None:
    """End to end (issue 6): the glove-edited hop, foot-locked, slid its lightly loaded feet at 5-7
    mm/frame in physical playback (the mapped legs flex on the floor and extend in the air); rebuilt
    around a ballistic body over fixed feet it skates 1.2-1.4 (10 s take), with real flights."""
    from simglove.metrics import physical_metrics
    from simglove.sim.physical import play_physical

    base, cap = capture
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
