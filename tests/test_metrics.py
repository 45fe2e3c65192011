"""Metrics on constructed cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from simglove.errors import ValidationError
from simglove.metrics import foot_metrics, jitter, resample

FPS = 60.0


def _box_feet(T: int, z: float = 0.0) -> np.ndarray:
    """(T, 2, 8, 3) two flat 20 x 8 cm feet with their soles at height z, 30 cm apart."""
    c = np.array([[x, y, h] for x in (-0.1, 0.1) for y in (-0.04, 0.04) for h in (0.0, 0.06)])
    feet = np.stack([c + np.array([0, 0.15, 0]), c + np.array([0, -0.15, 0])])
    out = np.repeat(feet[None], T, axis=0)
    out[..., 2] += z
    return out


def test_standing_still_is_clean() -> None:
    m = foot_metrics(_box_feet(120), FPS)
    assert m["foot_skate_mm_per_frame"] == 0.0
    assert m["skate_ratio"] == 0.0
    assert m["penetration_max_mm"] == 0.0
    assert m["float_mean_mm"] == 0.0
    assert m["flight_phases"] == 0
    assert m["contact_share"] == [1.0, 1.0]


def test_sliding_foot_skates_at_its_speed() -> None:
    feet = _box_feet(121)
    feet[:, 0, :, 0] += np.arange(121)[:, None] * (0.6 / FPS)  # left foot slides at 0.6 m/s
    m = foot_metrics(feet, FPS)
    # Per in-contact foot-frame: left moves 10 mm, right 0 -> mean 5 mm.
    assert m["foot_skate_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)
    assert m["skate_ratio"] == pytest.approx(1.0)


def test_skate_is_resampled_to_60hz() -> None:
    feet = _box_feet(241)
    feet[:, :, :, 0] += np.arange(241)[:, None, None] * (0.3 / 120.0)  # both at 0.3 m/s, 120 Hz
    m = foot_metrics(feet, 120.0)
    assert m["foot_skate_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)  # 0.3 m/s / 60 Hz


def test_sinking_foot_penetrates() -> None:
    feet = _box_feet(60)
    feet[:, 1, :, 2] -= np.linspace(0, 0.012, 60)[:, None]
    m = foot_metrics(feet, FPS)
    assert m["penetration_max_mm"] == pytest.approx(12.0, rel=1e-6)


def test_hovering_support_floats_and_jump_flies() -> None:
    m = foot_metrics(_box_feet(60, z=0.015), FPS)  # 15 mm above: inside the 2 cm band, not touching
    assert m["float_mean_mm"] == pytest.approx(10.0, rel=1e-6)
    feet = _box_feet(120)
    feet[30:45, :, :, 2] += 0.1  # 15 frames = 250 ms in the air
    m = foot_metrics(feet, FPS)
    assert m["flight_phases"] == 1
    assert m["flight_time_max_ms"] == pytest.approx(250.0)


def test_jitter_of_a_parabola() -> None:
    t = np.arange(61) / FPS
    q = 0.5 * 3.0 * t[:, None] ** 2  # constant acceleration 3 rad/s^2
    assert jitter(q, FPS) == pytest.approx(3.0, rel=1e-6)


def test_resample_linear() -> None:
    x = np.arange(5, dtype=float)[:, None]  # 0..4 at 2 Hz, t = 0..2 s
    y = resample(x, 2.0, 4.0)
    assert np.allclose(y[:, 0], np.arange(9) / 2.0)


def test_bad_input() -> None:
    with pytest.raises(ValidationError):
        foot_metrics(np.zeros((10, 2, 3)), FPS)
    bad = _box_feet(10)
    bad[3, 0, 0, 0] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        foot_metrics(bad, FPS)
