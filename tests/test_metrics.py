"""Metrics on constructed cases with known answers."""

from __future__ import annotations

import re

import numpy as np
import pytest

from simglove.errors import FPS_RANGE, ValidationError
from simglove.metrics import foot_metrics, foot_series, jitter, resample, runs

FPS = 60.0
RATE_MESSAGE = "{} must be a frame rate from {:g} to {:g} Hz, got {!r}"  # errors.check_fps


def test_standing_still_is_clean(box_feet) -> None:
    m = foot_metrics(box_feet(120), FPS)
    assert m["foot_skate_mm_per_frame"] == 0.0
    assert m["skate_ratio"] == 0.0
    assert m["penetration_max_mm"] == 0.0
    assert m["float_mean_mm"] == 0.0
    assert m["flight_phases"] == 0
    assert m["contact_share"] == [1.0, 1.0]


def test_sliding_foot_skates_at_its_speed(box_feet) -> None:
    feet = box_feet(121)
    feet[:, 0, :, 0] += np.arange(121)[:, None] * (0.6 / FPS)  # left foot slides at 0.6 m/s
    m = foot_metrics(feet, FPS)
    # Per in-contact foot-frame: left moves 10 mm, right 0 -> mean 5 mm.
    assert m["foot_skate_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)
    assert m["skate_ratio"] == pytest.approx(1.0)


def test_skate_is_resampled_to_60hz(box_feet) -> None:
    feet = box_feet(241)
    feet[:, :, :, 0] += np.arange(241)[:, None, None] * (0.3 / 120.0)  # both at 0.3 m/s, 120 Hz
    m = foot_metrics(feet, 120.0)
    assert m["foot_skate_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)  # 0.3 m/s / 60 Hz


def test_sinking_foot_penetrates(box_feet) -> None:
    feet = box_feet(60)
    feet[:, 1, :, 2] -= np.linspace(0, 0.012, 60)[:, None]
    m = foot_metrics(feet, FPS)
    assert m["penetration_max_mm"] == pytest.approx(12.0, rel=1e-6)


def test_hovering_support_floats_and_jump_flies(box_feet) -> None:
    m = foot_metrics(box_feet(60, z=0.015), FPS)  # 15 mm above: inside the 2 cm band, not touching
    assert m["float_mean_mm"] == pytest.approx(10.0, rel=1e-6)
    feet = box_feet(120)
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


def test_bad_input(box_feet) -> None:
    with pytest.raises(ValidationError):
        foot_metrics(np.zeros((10, 2, 3)), FPS)
    bad = box_feet(10)
    bad[3, 0, 0, 0] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        foot_metrics(bad, FPS)


def test_contact_and_flight_are_taken_on_the_frames_as_sampled(box_feet) -> None:
    """A 30 Hz foot exchange (one foot lifts on the frame the other lands) has no flight, though a
    60 Hz resampling would invent a frame with both feet up between them; a one-frame 5 mm dip at 120
    Hz is 5 mm of penetration (resampled to 60 Hz it fell between samples)."""
    feet = box_feet(60)
    for i in range(60):
        up = 0 if (i // 6) % 2 else 1  # feet swap every 6 frames (0.2 s at 30 Hz)
        feet[i, up, :, 2] += 0.05
    m = foot_metrics(feet, 30.0)
    assert m["flight_phases"] == 0 and m["flight_time_mean_ms"] is None and m["flight_share"] == 0.0
    dip = box_feet(240)
    dip[101, 0, :, 2] -= 0.005
    assert foot_metrics(dip, 120.0)["penetration_max_mm"] == pytest.approx(5.0)
    hop = box_feet(120)
    hop[30:45, :, :, 2] += 0.1  # 15 frames at 30 Hz: 500 ms
    assert foot_metrics(hop, 30.0)["flight_time_max_ms"] == pytest.approx(500.0)


def test_figures_that_do_not_apply_are_none_and_skate_ratio_counts_contact_frames(box_feet) -> None:
    """Feet that never touch have no skate and no float (None, not 0); a walk without flight has no
    flight time. The skate ratio is the share of the frames with a foot in contact: a foot that slides
    on every ground frame of a run that is half flight skates on all of them (1.0, not 0.5)."""
    air = foot_metrics(box_feet(60, z=0.3), FPS)
    assert air["foot_skate_mm_per_frame"] is None and air["skate_ratio"] is None
    assert air["float_mean_mm"] is None and air["flight_phases"] == 1
    assert foot_metrics(box_feet(60), FPS)["flight_time_mean_ms"] is None
    feet = box_feet(241)
    feet[..., 0] += (np.arange(241) * (0.6 / FPS))[:, None, None]  # both feet slide at 0.6 m/s
    for a in range(0, 241, 20):
        feet[a + 10:a + 20, :, :, 2] += 0.1  # every other 10 frames in the air
    m = foot_metrics(feet, FPS)
    assert 0.4 < m["flight_share"] < 0.6
    assert m["skate_ratio"] == pytest.approx(1.0)
    assert jitter(np.zeros((2, 3)), FPS) is None


_BAD_RATES = [0, 0.0, -30.0, 1 / 60, float("nan"), float("inf"), "abc"]


@pytest.mark.parametrize("fps", _BAD_RATES)
@pytest.mark.parametrize("fn", [foot_metrics, foot_series, jitter, resample])
def test_bad_fps_is_named(box_feet, fn, fps) -> None:
    """A frame rate that is zero, negative, NaN or inf has no frame times (and 1/60 is a frame time passed
    as the rate): an error naming ``fps`` and its value (the library's rule, ``errors.check_fps``), not
    an OverflowError, a ValueError from int(nan) or a silent inf."""
    x = box_feet(10)[:, :, 0, :2].reshape(10, 4) if fn is jitter else box_feet(10)
    message = ("fps must be a number (frames per second), got 'abc'" if isinstance(fps, str)
               else RATE_MESSAGE.format("fps", *FPS_RANGE, fps))
    with pytest.raises(ValidationError, match=re.escape(message)):
        fn(x, fps)


def _nan_at(a: np.ndarray, t: int) -> np.ndarray:
    a = a.copy()
    a.reshape(a.shape[0], -1)[t, -1] = np.nan
    return a


@pytest.mark.parametrize("call, message", [
    (lambda f: foot_metrics(f[:, :, 0], FPS), "feet must be (T, n_feet, K, 3), got shape (10, 2, 3)"),
    (lambda f: foot_metrics(f[:0], FPS), "feet has no frames: shape (0, 2, 8, 3)"),
    (lambda f: foot_metrics(f[:, :0], FPS), "feet has no feet: shape (10, 0, 8, 3)"),
    (lambda f: foot_metrics(f[:, :, :0], FPS), "feet has no corners: shape (10, 2, 0, 3)"),
    (lambda f: foot_metrics(_nan_at(f, 3), FPS), "feet holds NaN/inf (first at frame 3)"),
    (lambda f: foot_series(f[:, :0], FPS), "feet has no feet"),
    (lambda f: jitter(_nan_at(np.zeros((10, 3)), 4), FPS), "qpos_hinges holds NaN/inf (first at frame 4)"),
    (lambda f: jitter(np.zeros((0, 3)), FPS), "qpos_hinges has no frames: shape (0, 3)"),
    (lambda f: jitter(np.zeros((10, 0)), FPS), "qpos_hinges has no hinges: shape (10, 0)"),
    (lambda f: jitter(np.zeros(10), FPS), "qpos_hinges must be (T, n) hinge angles, got shape (10,)"),
    (lambda f: resample(f, FPS, 0.0), RATE_MESSAGE.format("rate", *FPS_RANGE, 0.0)),
    (lambda f: resample(np.float64(1.0), FPS), "x must be an array of (T, ...) samples, got a scalar"),
    (lambda f: runs(np.ones((3, 2), dtype=bool)), "mask must be 1-D, got shape (3, 2)"),
])
def test_bad_feet_and_hinges_are_named(box_feet, call, message) -> None:
    """Malformed feet, hinge angles or resampling input: an error naming the argument and what is valid,
    not numpy's "zero-size array" ValueError or a silent NaN."""
    with pytest.raises(ValidationError, match=re.escape(message)):
        call(box_feet(10))


def test_valid_rates_of_any_real_type_and_short_clips_still_work(box_feet) -> None:
    """numpy and integer rates are rates (the figures unchanged); one or two frames are not an error
    (jitter: None)."""
    ref = foot_metrics(box_feet(30), 60.0)
    assert foot_metrics(box_feet(30), np.float32(60.0)) == ref and foot_metrics(box_feet(30), 60) == ref
    assert foot_metrics(box_feet(1), FPS)["flight_phases"] == 0
    assert jitter(np.zeros((1, 3)), FPS) is None
