"""A whole take's start heading (:func:`~simglove.mapping.performance.start_heading`): the edit starts
facing the wrist's first travel, instead of spinning round to it as the live mapper must."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simglove.errors import MappingError
from simglove.mapping.perform import MAX_HEADING_RATE
from simglove.mapping.performance import START_TRAVEL_S, perform_take, start_heading
from simglove.motion.gait import builtin_walk
from simglove.pipeline import CAPTURE_SECONDS, capture_stage, glove_take, prepare_base


@pytest.fixture(scope="module")
def mapping():
    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    return capture_stage(base, glove_take("virtual:mimic-walk", base=base)).mapping


@pytest.fixture(scope="module")
def turn():
    """The turn scenario sets off at -60° and bends left (scenarios/turn.toml)."""
    return glove_take("virtual:turn", duration_s=4.0)


def _yaw(poses: np.ndarray) -> np.ndarray:
    """``(T,)`` unwrapped yaw (rad) of the poses' root orientation (wxyz; scipy's xyzw)."""
    q = poses[:, 3:7]
    return np.unwrap(Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX")[:, 0])


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def test_a_straight_travel_sets_its_direction_plus_the_offset_by_hand(mapping, turn):
    r = mapping.root
    theta = 2.5  # rad: up and to the left of the tower
    t = np.asarray(turn.t)
    s = r.wrist_speed * (t - t[0])  # at the capture's wrist speed: START_TRAVEL_S s to reach the mark
    wp = np.asarray(turn.wrist_pos).copy()
    wp[:, 0], wp[:, 1] = wp[0, 0] + s * math.cos(theta), wp[0, 1] + s * math.sin(theta)
    take = replace(turn, wrist_pos=wp, tracked=np.ones(turn.n_frames, bool))
    assert start_heading(mapping, take) == pytest.approx(_wrap(theta + r.heading_offset), abs=1e-12)
    # Among the first frames only, before the wrist is START_TRAVEL_S s of travel away: no heading.
    n = int(np.searchsorted(t, t[0] + 0.9 * START_TRAVEL_S))
    assert start_heading(mapping, take, n) is None
    # Untracked frames are not read: the first tracked one is the start.
    tr = np.ones(take.n_frames, bool)
    tr[:5] = False
    wp2 = wp.copy()
    wp2[:5, :2] = (9.0, -9.0)  # garbage while untracked
    assert start_heading(mapping, replace(take, wrist_pos=wp2, tracked=tr)) == pytest.approx(
        _wrap(theta + r.heading_offset), abs=1e-12)


def test_a_still_wrist_starts_at_zero_as_the_live_mapper(mapping, turn):
    wp = np.repeat(np.asarray(turn.wrist_pos)[:1], turn.n_frames, axis=0)
    still = replace(turn, wrist_pos=wp)
    assert start_heading(mapping, still) is None
    a = perform_take(mapping, still)
    b = perform_take(mapping, still, heading=0.0)
    np.testing.assert_array_equal(a.poses, b.poses)


def test_the_turn_starts_facing_its_travel_instead_of_spinning_round(mapping, turn):
    h0 = start_heading(mapping, turn)
    assert h0 is not None and h0 == pytest.approx(math.radians(-60.0), abs=math.radians(25.0))
    first_s = int(1.0 * turn.rate_hz)
    edit = _yaw(perform_take(mapping, turn).poses[:first_s])
    live = _yaw(perform_take(mapping, turn, heading=0.0).poses[:first_s])
    # The edit holds its travel's heading through the first second (the turn bends 12°/s)...
    assert abs(edit[0] - h0) < math.radians(5.0)
    assert np.ptp(edit) < math.radians(20.0)
    # ...where a live start faces the tower and swings round by most of 60° at up to the rate limit.
    assert abs(live[0]) < math.radians(5.0) and np.ptp(live) > math.radians(40.0)
    assert np.max(np.abs(np.diff(live))) * turn.rate_hz <= MAX_HEADING_RATE * 1.05


def test_block_and_frame_by_frame_agree_from_a_primed_start(mapping, turn):
    a = perform_take(mapping, turn, block=None)
    b = perform_take(mapping, turn)
    np.testing.assert_allclose(a.poses, b.poses, atol=1e-9)


def test_an_explicit_heading_of_any_real_type_starts_there(mapping, turn):
    a = perform_take(mapping, turn, heading=np.float32(0.5))
    b = perform_take(mapping, turn, heading=0.5)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert _yaw(a.poses[:1])[0] == pytest.approx(0.5, abs=math.radians(5.0))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), True, "north"])
def test_a_bad_heading_is_refused(mapping, turn, bad):
    with pytest.raises(MappingError, match="heading"):
        perform_take(mapping, turn, heading=bad)
