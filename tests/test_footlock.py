"""Foot-locked root motion: the supporting foot stays put, the legs set the speed, lift raises the body."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.body import humanoid_for
from simglove.body.footlock import (
    ballistic_flights,
    foot_lock,
    free_fall_arcs,
    lookahead_frames,
    smooth_envelope,
)
from simglove.body.retarget import QposTrajectory, retarget
from simglove.canonical import GRAVITY
from simglove.errors import ValidationError
from simglove.metrics import foot_metrics
from simglove.motion.gait import builtin_walk
from simglove.sim.kinematic import play_kinematic


@pytest.fixture(scope="module")
def walk():
    m = builtin_walk(duration=4.0, speed=1.3)
    h, roles = humanoid_for(m)
    return h, retarget(m, h, roles)


def test_reconstructs_the_walk_from_the_legs_alone(walk) -> None:
    h, tr = walk
    q = tr.qpos.copy()
    q[:, 0:3] = 0.0  # forget where the root went: only the leg angles and the heading remain
    locked = foot_lock(h, q, tr.fps)
    speed = np.linalg.norm(locked[-1, :2] - locked[0, :2]) / (tr.n_frames / tr.fps)
    assert speed == pytest.approx(1.3, rel=0.08)
    rec = play_kinematic(h, QposTrajectory(locked, tr.fps))
    m = foot_metrics(rec.feet, tr.fps)
    assert m["penetration_max_mm"] < 0.5  # the supporting foot is put on the floor, not into it
    assert m["foot_skate_mm_per_frame"] < 3.0
    with pytest.raises(ValidationError, match="lift"):
        foot_lock(h, q, tr.fps, np.zeros(5))
    with pytest.raises(ValidationError, match="clearance"):
        foot_lock(h, q, tr.fps, clearance=-0.01)



@pytest.mark.parametrize("start", [128, 135, 163, 170, 198])
def test_foot_lock_looks_ahead_only_as_far_as_it_says(walk, start: int) -> None:
    """With stiff knees the clearance fix acts, and its envelope and ramps reach ahead: a change from
    frame ``start`` on leaves every frame before ``start - lookahead_frames`` untouched (and does
    reach back into the window: the look-ahead is real)."""
    from simglove.canonical import JOINT_NAMES

    h, tr = walk
    q = tr.qpos.copy()
    for s in ("left", "right"):
        q[:, h.hinge_qpos[JOINT_NAMES.index(f"{s}_knee")]] *= 0.3
    base = foot_lock(h, q, tr.fps)
    q2 = q.copy()
    q2[start:, 7:] += 0.05
    changed = np.flatnonzero(np.any(np.abs(foot_lock(h, q2, tr.fps) - base) > 1e-12, axis=1))
    assert start - lookahead_frames(tr.fps) <= changed.min() < start  # measured 3-12 frames back, of 21


def test_lift_raises_the_body_and_it_coasts(walk) -> None:
    h, tr = walk
    lift = np.zeros(tr.n_frames)
    lift[100:130] = 0.15
    locked = foot_lock(h, tr.qpos, tr.fps)
    lifted = foot_lock(h, tr.qpos, tr.fps, lift)
    assert np.allclose(lifted[100:130, 2] - locked[100:130, 2], 0.15)
    v = np.diff(lifted[100:130, 0]) * tr.fps
    assert np.all(v > 0.3)  # carries on forward in the air
    assert np.ptp(v) < 1e-9  # at one velocity (ballistic horizontally)


def test_a_scuffing_swing_foot_is_lifted_clear(walk) -> None:
    from simglove.body.footlock import CLEARANCE_M, SWING_SPEED_M_S
    from simglove.canonical import JOINT_NAMES

    h, tr = walk
    q = tr.qpos.copy()
    for s in ("left", "right"):
        q[:, h.hinge_qpos[JOINT_NAMES.index(f"{s}_knee")]] *= 0.3  # a stiff-kneed mapping: swing feet scuff
    fixed = foot_lock(h, q, tr.fps)
    bare = foot_lock(h, q, tr.fps, clearance=0.0)

    def worst_gap(qq: np.ndarray) -> float:
        rec = play_kinematic(h, QposTrajectory(qq, tr.fps))
        feet = rec.feet
        low = feet[..., 2].min(axis=2)
        fwd = np.diff(feet.mean(axis=2)[:, :, 0] - qq[:, None, 0], axis=0) * tr.fps
        gaps = []
        for k in (0, 1):
            sw = np.flatnonzero(fwd[:, k] > 3 * SWING_SPEED_M_S) + 1  # mid-swing, not toe-off
            gaps.extend(low[sw, k] - low[sw, 1 - k])
        return float(np.min(gaps))

    assert worst_gap(bare) < 0.005  # without the fix the swing foot skims the floor
    assert worst_gap(fixed) > 0.5 * CLEARANCE_M
    # ... and the knees bend into the swing: no more than ~10 deg per frame (the per-frame fix flicked
    # them by 65 deg), against 1.7 deg/frame in the stiff input itself.
    knees = [h.hinge_qpos[JOINT_NAMES.index(f"{s}_knee")] for s in ("left", "right")]
    assert np.degrees(np.abs(np.diff(fixed[:, knees], axis=0))).max() < 12.0


def test_a_lower_foot_moving_forward_is_not_folded_for_clearance(walk) -> None:
    """A foot that moves forward relative to the pelvis while it is the lower one by more than the
    clearance is carrying the body (a long stride's front foot, a knee-hop's landing): the clearance
    fix must not flex its knee toward the other foot's height (it folded the stance leg of the edited
    big strides by up to 120 deg, into a kneel). Here the whole right leg is swung forward while the
    left is raised behind: the right foot moves forward, yet it is the support."""
    from simglove.body.footlock import CLEARANCE_M, MAX_SCUFF_M
    from simglove.canonical import JOINT_NAMES

    h, tr = walk
    T = 60
    q = np.repeat(tr.qpos[:1], T, axis=0)
    names = ("right_hip_flex", "left_hip_flex", "left_knee", "right_knee")
    col = {n: h.hinge_qpos[JOINT_NAMES.index(n)] for n in names}
    q[:, col["right_hip_flex"]] = np.linspace(-0.2, 0.4, T)  # the right foot sweeps forward...
    q[:, col["left_hip_flex"]] = -0.1
    q[:, col["left_knee"]] = 1.6  # ... while the left one is folded up behind, ~38 cm above it
    q[:, col["right_knee"]] = 0.05
    out = foot_lock(h, q, tr.fps)
    assert np.array_equal(out[:, col["right_knee"]], q[:, col["right_knee"]])
    assert np.array_equal(out[:, col["left_knee"]], q[:, col["left_knee"]])
    assert CLEARANCE_M < MAX_SCUFF_M  # (the stiff-kneed walk above shows the fix still acts on scuffs)


@pytest.mark.parametrize("flick_frames", [3, 12])
def test_a_stance_foot_flicking_forward_for_a_few_frames_is_not_a_swing(walk, flick_frames: int) -> None:
    """A supporting foot whose mapped hip flicks forward for a few frames is still the support, not a
    swing to be lifted: in the edited zigzag such a three-frame "swing" of the lower foot made the
    clearance fix bend that knee by 70 deg (the other foot, mid-swing, was the one to clear), and the
    foot lock pivoted on the foot in the air. A forward motion lasting MIN_SWING_S (0.1 s) or longer
    is a swing, and a scuffing one is lifted."""
    from simglove.canonical import JOINT_NAMES

    h, tr = walk
    T = 60
    q = np.repeat(tr.qpos[:1], T, axis=0)
    col = {n: h.hinge_qpos[JOINT_NAMES.index(n)]
           for n in ("right_hip_flex", "right_knee", "left_hip_flex", "left_knee")}
    q[:, col["left_hip_flex"]] = -0.1
    q[:, col["left_knee"]] = 0.8  # the left foot 4.8 cm up behind: a swing foot there would be lifted
    q[:, col["right_knee"]] = 0.05
    hip = np.zeros(T)
    hip[30:30 + flick_frames] = 0.03 * np.arange(1, flick_frames + 1)  # ~1.5 m/s forward at the foot
    hip[30 + flick_frames:] = hip[30 + flick_frames - 1]
    q[:, col["right_hip_flex"]] = hip
    out = foot_lock(h, q, tr.fps)
    bent = np.abs(out[:, col["right_knee"]] - q[:, col["right_knee"]]).max()
    if flick_frames == 3:  # 50 ms at 60 Hz
        assert bent == 0.0
        right = play_kinematic(h, QposTrajectory(out, tr.fps)).feet[:, 1, :, :2]  # (T, corners, 2)
        # ... and it stays the pivot: its lowest corner does not move (the foot in the air was the
        # pivot before, and this one slid 2.3 cm with the flick).
        assert np.linalg.norm(right[40] - right[28], axis=-1).min() < 1e-3
    else:
        assert bent > np.radians(5.0)  # a real swing of the lower foot is lifted clear of the other


def test_edited_big_strides_never_kneel(walk_capture) -> None:
    """End to end: the glove-edited big strides keep the pelvis at a standing height (it dipped to
    0.40 m, a knee on the floor, when the clearance fix folded the stance leg)."""
    from simglove.pipeline import edit, glove_take

    base, cap = walk_capture
    ed = edit(base, cap.mapping, glove_take("virtual:big-strides", duration_s=11.0), seconds=10.5)
    assert ed.trajectory.qpos[:, 2].min() > 0.6


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 2.0), min_size=1, max_size=80), st.integers(1, 5))
def test_smooth_envelope_never_dips_below_and_never_overshoots(vals: list[float], radius: int) -> None:
    x = np.array(vals)
    y = smooth_envelope(x, radius)
    assert np.all(y >= x - 1e-12)
    assert np.all(y <= x.max() + 1e-12)


def test_smooth_envelope_ramps_a_spike() -> None:
    x = np.zeros(41)
    x[20] = 1.0
    y = smooth_envelope(x, 3)
    assert y[20] == pytest.approx(1.0)
    assert np.abs(np.diff(y)).max() <= 1.0 / 7.0 + 1e-9  # ramps over 2·radius + 1 frames at least
    assert y[20 - 12] > 0.0 and y[20 - 13] == 0.0 and y[20 + 13] == 0.0  # reach: 4 radii
    assert np.allclose(smooth_envelope(np.full(9, 0.7), 2), 0.7)


def _push_and_tuck(fps: float = 60.0) -> np.ndarray:
    """A root height (m) rising at 2 m/s for 0.2 s (legs extending), then dropping at 3 m/s (tucking
    faster than free fall), then level."""
    t = np.arange(int(1.5 * fps)) / fps
    return 0.8 + np.interp(t, [0.0, 0.5, 0.7, 0.8, 1.5], [0.0, 0.0, 0.4, 0.1, 0.1])


def test_free_fall_arcs_fall_at_gravity_and_never_below_the_input() -> None:
    fps = 60.0
    z = _push_and_tuck(fps)
    arc, air = free_fall_arcs(z, fps)
    assert np.all(arc >= z - 1e-12)
    assert air.sum() > 0.3 * fps  # 2 m/s at take-off: ~0.4 s in the air before meeting z = 0.9 m
    inner = np.flatnonzero(air[1:-1] & air[:-2] & air[2:]) + 1
    acc = (arc[inner + 1] - 2 * arc[inner] + arc[inner - 1]) * fps**2
    assert acc == pytest.approx(-GRAVITY, abs=1e-6)
    assert np.array_equal(arc[~air], z[~air])
    # A root that only descends (or stands) never takes off.
    _, air2 = free_fall_arcs(np.linspace(1.0, 0.5, 60), fps)
    assert not air2.any()


def test_ballistic_flights_only_where_the_input_lifts() -> None:
    fps = 60.0
    z = _push_and_tuck(fps)
    T = z.shape[0]
    root = np.stack([np.cumsum(np.where(np.arange(T) % 20 < 10, 0.06, 0.0)), np.zeros(T), z], 1)
    # No lift: the arc is not a flight the input asked for; the root is unchanged.
    assert np.array_equal(ballistic_flights(root, np.zeros(T), fps), root)
    lift = np.zeros(T)
    lift[int(0.75 * fps):int(0.95 * fps)] = 0.03  # 0.2 s of wrist lift inside the arc
    out = ballistic_flights(root, lift, fps)
    assert np.all(out[:, 2] >= z - 1e-12) and out[:, 2].max() > z.max() + 0.1
    # Over the flight's frames after the lift the horizontal speed is constant (no pivot steps).
    from simglove.metrics import runs

    v = np.diff(out[:, 0]) * fps
    free = (out[:, 2] > z + 1e-9) & (lift <= 0.01)
    a, b = max(runs(free), key=lambda r: r[1] - r[0])
    assert b - a > 10 and np.ptp(v[a - 1:b - 1]) < 1e-9  # v[t - 1]: the step into frame t


def test_ballistic_lock_leaves_a_walk_alone(walk) -> None:
    h, tr = walk
    assert np.array_equal(foot_lock(h, tr.qpos, tr.fps, ballistic=True), foot_lock(h, tr.qpos, tr.fps))
