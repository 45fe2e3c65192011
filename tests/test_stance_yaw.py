"""A planted foot keeps its heading while the body turns above it (the hip's rotation takes the turn)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.body import humanoid_for
from simglove.body.footlock import foot_lock, lookahead_frames
from simglove.body.retarget import QposTrajectory, retarget
from simglove.body.stance_yaw import AHEAD_S, pelvis_yaw, stance_turn
from simglove.metrics import runs
from simglove.motion.gait import builtin_walk
from simglove.motion.rotations import axis_angle_quat, quat_mul
from simglove.sim.kinematic import play_kinematic


def test_stance_turn_by_hand() -> None:
    """A body turning at 1 rad/s; the foot stands for frames 10-39: its reference heading is the body's
    at touch-down + 5 frames, so the offset runs from -5 to +24 frames' turn; before its first stance
    (a swing from the take's start) it follows the heading 5 frames on; after the stance it eases from
    the stance's reference heading to the heading 5 frames on over 4 frames."""
    fps, T = 60.0, 60
    yaw = np.arange(T) / fps
    stance = np.zeros(T, dtype=bool)
    stance[10:40] = True
    out = stance_turn(yaw, stance, ahead=5, ease=4)
    np.testing.assert_allclose(out[10:40], (np.arange(10, 40) - 15) / fps)
    np.testing.assert_allclose(out[:10], -5 / fps)  # the heading 5 frames on, all the way
    np.testing.assert_allclose(out[44:55], -5 / fps)  # eased in by frame 43 (the take ends at 59)
    # No step beyond the easing's: a smoothstep over 4 frames from +24 to -5 frames' turn.
    assert np.all(np.abs(np.diff(out)) <= (24 + 5) / fps / 4 * 1.5 + 1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(3, 40), min_size=2, max_size=12), st.data())
def test_stance_turn_looks_ahead_only_as_far_as_it_says(lengths: list[int], data: st.DataObject) -> None:
    """A change of the heading at frame ``at`` changes the output (it is not ignored: a step would be
    absorbed where a whole run reads the stepped heading), and nothing before ``at - ahead``."""
    T = sum(lengths)
    at = data.draw(st.integers(0, T - 1), label="at")
    stance = np.concatenate([np.full(n, i % 2 == 0) for i, n in enumerate(lengths)])
    rng = np.random.default_rng(at)
    yaw = np.cumsum(rng.normal(0.0, 0.02, T))
    base = stance_turn(yaw, stance, ahead=9, ease=9)
    yaw2 = yaw.copy()
    yaw2[at] += 0.3
    changed = np.flatnonzero(np.abs(stance_turn(yaw2, stance, ahead=9, ease=9) - base) > 1e-12)
    assert changed.size > 0
    assert changed.min() >= at - 9


@pytest.fixture(scope="module")
def turning_walk():
    """The built-in walk with its root turning left at 40°/s (the legs and feet turn with it), and the
    straight walk."""
    m = builtin_walk(duration=4.0, speed=1.3)
    h, roles = humanoid_for(m)
    tr = retarget(m, h, roles)
    q = tr.qpos.copy()
    turn = np.radians(40.0) * np.arange(tr.n_frames) / tr.fps
    q[:, 3:7] = quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), turn), q[:, 3:7])
    return h, q, tr.fps, tr.qpos


def _stance_spins(h, q: np.ndarray, fps: float) -> list[float]:
    """Each foot's heading range (rad) over each of its floor contacts of at least 0.1 s (MuJoCo's
    kinematics as the oracle)."""
    m = h.model
    d = mujoco.MjData(m)
    low = play_kinematic(h, QposTrajectory(q, fps)).feet[..., 2].min(axis=2)
    out = []
    for k, side in enumerate(("left", "right")):
        fid = m.body(f"{side}_foot").id
        yaw = []
        for f in range(q.shape[0]):
            d.qpos[:] = q[f]
            mujoco.mj_kinematics(m, d)
            R = d.xmat[fid].reshape(3, 3)
            yaw.append(np.arctan2(R[1, 0], R[0, 0]))
        yaw = np.unwrap(yaw)
        out += [float(np.ptp(yaw[a:b])) for a, b in runs(low[:, k] < 0.005) if b - a >= 0.1 * fps]
    return out


def test_the_foot_lock_keeps_planted_feet_from_turning_with_the_body(turning_walk) -> None:
    """Turning with the body, a planted foot turns 40°/s for its whole contact: 19.5° (median) against
    the straight walk's own 4.4°; the foot lock's hip rotation takes all but a fifth of the extra away
    (measured 1.9° of 15), on both sides (the hips' axes point opposite ways), and keeps the heading the
    input's."""
    h, q, fps, straight = turning_walk
    own = np.median(_stance_spins(h, foot_lock(h, straight, fps), fps))
    spun = np.median(_stance_spins(h, foot_lock(h, q, fps, hold_yaw=False), fps))
    held_q = foot_lock(h, q, fps)
    held = _stance_spins(h, held_q, fps)
    assert len(held) >= 6
    assert spun - own > np.radians(12.0)
    assert np.median(held) - own < 0.2 * (spun - own)
    np.testing.assert_allclose(pelvis_yaw(held_q), pelvis_yaw(q), atol=1e-9)


def test_the_foot_lock_still_looks_ahead_only_as_far_as_it_says(turning_walk) -> None:
    """The stance heading's reach (AHEAD_S) is inside the foot lock's look-ahead."""
    h, q, fps, _ = turning_walk
    assert round(AHEAD_S * fps) <= lookahead_frames(fps)
    base = foot_lock(h, q, fps)
    q2 = q.copy()
    start = 150
    q2[start:, 3:7] = quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), np.full(q.shape[0] - start, 0.2)),
                               q[start:, 3:7])
    changed = np.flatnonzero(np.any(np.abs(foot_lock(h, q2, fps) - base) > 1e-12, axis=1))
    assert start - lookahead_frames(fps) <= changed.min()
