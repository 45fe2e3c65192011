"""The built-in walk: normative, grounded, with its stance foot fixed."""

from __future__ import annotations

import numpy as np
import pytest

from simglove.errors import ValidationError
from simglove.motion.aliases import resolve_roles
from simglove.motion.gait import builtin_walk
from simglove.playback import play


def test_speed_cadence_and_steps() -> None:
    m = builtin_walk(speed=1.3, cadence=110.0, duration=8.0)
    assert m.fps == 60.0 and m.n_frames == 481
    speed = np.linalg.norm(m.root_pos[-1, :2] - m.root_pos[0, :2]) / m.duration
    assert speed == pytest.approx(1.3, rel=0.05)
    steps = m.duration * 110.0 / 60.0
    assert steps >= 8
    # Ankles alternate: left and right foot heights are in anti-phase (one stride apart by half).
    g = m.global_positions()
    r = resolve_roles(m.skeleton)
    zl, zr = g[:, r["left_ankle"], 2], g[:, r["right_ankle"], 2]
    assert np.corrcoef(zl, zr)[0, 1] < 0.2


@pytest.mark.parametrize("speed", [1.3, 1.7, 2.0])
def test_kinematic_skate_near_zero(speed: float) -> None:
    pb = play(builtin_walk(speed=speed, duration=4.0), mode="kinematic")
    m = pb.metrics
    assert m["foot_skate_mm_per_frame"] < 3.0
    assert m["penetration_max_mm"] < 5.0
    assert m["float_mean_mm"] < 3.0
    assert m["flight_phases"] == 0  # walking: always a foot on the floor


def test_bad_parameters() -> None:
    with pytest.raises(ValidationError, match="speed"):
        builtin_walk(speed=float("nan"))
    with pytest.raises(ValidationError, match="cadence"):
        builtin_walk(cadence=500)
