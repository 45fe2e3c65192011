"""simglove.mapping.signal: moving average, period, Fourier smoothing, tips and pits."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.errors import MappingError
from simglove.mapping.extrema import Extrema, find_extrema
from simglove.mapping.signal import (
    SmoothingSettings,
    estimate_period,
    fourier_smooth,
    harmonics_for,
    moving_average,
    smooth_signal,
    windowed_fourier_smooth,
)

COUNT = 1.0 / 63.0


def glove(t: np.ndarray, clean: np.ndarray, rng: np.random.Generator, noise: float = 1.0,
          twitches: tuple[float, ...] = ()) -> np.ndarray:
    """A 6-bit glove reading of ``clean``: twitches, ``noise`` counts uniform, rounded to counts."""
    x = clean.copy()
    for tw in twitches:
        x += 0.12 * np.exp(-0.5 * ((t - tw) / 0.04) ** 2)
    x += rng.uniform(-noise, noise, t.size) * COUNT
    return np.clip(np.round(x / COUNT) * COUNT, 0.0, 1.0)


def true_extrema(period: float, phase: float, t0: float, t1: float) -> tuple[np.ndarray, ...]:
    """Tip and pit times of ``sin(2 pi t / period + phase)`` in ``(t0, t1)``."""
    k = np.arange(-2, int((t1 - t0) / period) + 4)
    base = t0 - (t0 % period)
    tips = base + ((math.pi / 2 - phase) / (2 * math.pi) % 1.0 + k) * period
    pits = base + ((3 * math.pi / 2 - phase) / (2 * math.pi) % 1.0 + k) * period
    return tips[(tips > t0) & (tips < t1)], pits[(pits > t0) & (pits < t1)]


# --- moving average ---------------------------------------------------------------------------


def test_moving_average_matches_a_naive_centred_oracle() -> None:
    x = np.random.default_rng(0).normal(size=23)
    for w in (1, 3, 5, 6):
        h = (w | 1) // 2  # even windows round up
        want = [np.mean(x[i - min(h, i, 22 - i) : i + min(h, i, 22 - i) + 1]) for i in range(23)]
        np.testing.assert_allclose(moving_average(x, w), want, atol=1e-12)
    np.testing.assert_allclose(moving_average(np.full(9, 0.3), 5), 0.3)
    assert moving_average(x, 1) == pytest.approx(x)


def test_moving_average_does_not_shift_a_ramp() -> None:
    x = np.linspace(0.0, 1.0, 50)  # a centred filter keeps a line exactly, ends included
    np.testing.assert_allclose(moving_average(x, 7), x, atol=1e-12)


@pytest.mark.parametrize("window", [0, -3, 2.5, True])
def test_moving_average_rejects_bad_windows(window: object) -> None:
    with pytest.raises(MappingError, match="window"):
        moving_average(np.zeros(5), window)  # type: ignore[arg-type]


# --- period -------------------------------------------------------------------------------------


def test_period_of_a_quantised_noisy_twitchy_sine_within_2_percent() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(1800) / 60.0
    x = glove(t, 0.45 + 0.3 * np.sin(2 * np.pi * t / 1.1 + 0.4), rng, twitches=(7.3, 19.1))
    assert estimate_period(t, x) == pytest.approx(1.1, rel=0.02)


def test_period_on_non_uniform_samples_with_drift() -> None:
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0.0, 20.0, 1100))
    x = 0.4 + 0.25 * np.sin(2 * np.pi * t / 0.8) + 0.01 * t  # slow sensor drift
    assert estimate_period(t, x) == pytest.approx(0.8, rel=0.01)


def test_period_prefers_the_fundamental_over_a_strong_second_harmonic() -> None:
    t = np.arange(3600) / 120.0
    ph = 2 * np.pi * t / 1.2  # knee-like: swing peak plus a stance bump
    x = 0.55 + 0.45 * np.sin(ph) + 0.3 * np.sin(2 * ph + 0.8)
    assert estimate_period(t, x) == pytest.approx(1.2, rel=0.01)


@settings(max_examples=40, deadline=None)
@given(period=st.floats(0.5, 2.0), amp=st.floats(8.0, 28.0), phase=st.floats(0.0, 6.28),
       fs=st.sampled_from([60.0, 120.0]), seed=st.integers(0, 2**31))
def test_period_property(period: float, amp: float, phase: float, fs: float, seed: int) -> None:
    t = np.arange(int(8 * period * fs)) / fs  # 8 cycles
    x = glove(t, 0.5 + amp * COUNT * np.sin(2 * np.pi * t / period + phase),
              np.random.default_rng(seed))
    assert estimate_period(t, x) == pytest.approx(period, rel=0.02)


def test_period_errors() -> None:
    t = np.arange(600) / 60.0
    with pytest.raises(MappingError, match="flat"):
        estimate_period(t, np.full(t.size, 0.5))
    with pytest.raises(MappingError, match="no periodicity"):  # 1.2 cycles only
        estimate_period(t[:80], np.sin(2 * np.pi * t[:80] / 1.1))
    with pytest.raises(MappingError, match="noise only"):
        estimate_period(t, np.random.default_rng(3).normal(size=t.size))
    with pytest.raises(MappingError, match="strictly increasing"):
        estimate_period(t[::-1], np.sin(t))
    with pytest.raises(MappingError, match="finite"):
        estimate_period(t, np.where(t > 3, np.nan, 0.0))


def test_harmonic_rule_by_hand() -> None:
    assert harmonics_for(1.1, 1 / 60) == 5  # min(5, floor(6.6), floor(16.5))
    assert harmonics_for(0.6, 1 / 60) == 3  # floor(6 * 0.6)
    assert harmonics_for(1.0, 0.1) == 2  # floor(1 / 0.4): sampling-limited
    assert harmonics_for(1.0, 1 / 60, harmonic_ratio=3) == 3
    assert harmonics_for(0.1, 1 / 60) == 1  # never fewer than one


# --- Fourier smoothing --------------------------------------------------------------------------


def test_fourier_fit_recovers_a_known_series_on_irregular_samples() -> None:
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0.0, 12.0, 700))
    f = lambda u: 0.3 + 0.2 * np.sin(2 * np.pi * u) - 0.05 * np.cos(6 * np.pi * u + 1.0)  # noqa: E731
    res = fourier_smooth(t, f(t), period=1.0, n_harmonics=3,
                         settings=SmoothingSettings(mode="global"))
    assert res.method == "global" and res.n_harmonics == 3
    np.testing.assert_allclose(res.x_smooth, f(t), atol=1e-9)
    tt = np.linspace(0.5, 11.5, 50)
    np.testing.assert_allclose(res(tt), f(tt), atol=1e-9)


def test_smoothing_removes_noise_and_twitches() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(1800) / 60.0
    clean = 0.45 + 0.3 * np.sin(2 * np.pi * t / 1.1)
    res = smooth_signal(t, glove(t, clean, rng, twitches=(5.2, 12.9, 21.4)))
    assert res.method == "global" and res.period == pytest.approx(1.1, rel=1e-3)
    assert np.max(np.abs(res.x_smooth - clean)[60:-60]) < 0.02  # 1.3 counts; twitches are 7.5


def test_auto_mode_goes_windowed_for_drifting_cadence_and_reports_it() -> None:
    rng = np.random.default_rng(6)
    t = np.arange(1800) / 60.0
    phase = 2 * np.pi * (t / 1.1 + 0.5 * np.sin(2 * np.pi * t / 15.0))  # cadence varies +-20 %
    clean = 0.45 + 0.3 * np.sin(phase)
    res = smooth_signal(t, glove(t, clean, rng), period=1.1)
    assert res.method == "windowed"
    assert res.global_relative_residual > 0.3 > res.relative_residual
    assert np.sqrt(np.mean((res.x_smooth - clean) ** 2)) < 0.03
    np.testing.assert_allclose(res(t), res.x_smooth, atol=1e-9)  # callable at any time
    assert np.all(np.isfinite(res(np.array([-0.5, 31.0]))))  # beyond the windows: nearest fit
    forced = smooth_signal(t, glove(t, clean, rng), SmoothingSettings(mode="global"), period=1.1)
    assert forced.method == "global"
    alone = windowed_fourier_smooth(t, clean, period=1.1)
    assert alone.method == "windowed" and math.isnan(alone.global_relative_residual)


def test_smoothing_settings_round_trip_and_validation() -> None:
    s = SmoothingSettings(window=7, n_harmonics=4, mode="windowed", robust_iterations=0)
    assert SmoothingSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    with pytest.raises(MappingError, match="'windw'"):
        SmoothingSettings.from_dict({"windw": 3})
    with pytest.raises(MappingError, match="smoothing mode"):
        SmoothingSettings(mode="fancy")  # type: ignore[arg-type]
    for bad in ({"window": 0}, {"n_harmonics": 0}, {"max_freq_hz": -1.0},
                {"window_periods": 0.5}, {"robust_iterations": -1}):
        with pytest.raises(MappingError):
            SmoothingSettings(**bad)  # type: ignore[arg-type]


# --- extrema ------------------------------------------------------------------------------------


def test_extrema_of_a_smoothed_take_are_exact_in_count_and_accurate_in_time() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(1800) / 60.0
    phase = 0.4
    res = smooth_signal(t, glove(t, 0.45 + 0.3 * np.sin(2 * np.pi * t / 1.1 + phase), rng,
                                 twitches=(7.3, 19.1)))
    ex = find_extrema(t, res.x_smooth, period=res.period)
    tips, pits = true_extrema(1.1, phase, t[0], t[-1])
    assert np.all(ex.kinds[1:] != ex.kinds[:-1])
    # all interior extrema found (the last may be unconfirmed when too close to the end)
    assert len(ex.tip_times) in (tips.size, tips.size - (tips[-1] > t[-1] - 0.25))
    np.testing.assert_allclose(ex.tip_times, tips[: len(ex.tip_times)], atol=1 / 60)
    np.testing.assert_allclose(ex.pit_times, pits[: len(ex.pit_times)], atol=1 / 60)


def test_raw_quantised_plateaus_give_one_extremum_at_their_centre() -> None:
    t = np.arange(1200) / 60.0
    x = np.round((0.5 + 10 * COUNT * np.sin(2 * np.pi * t / 2.0)) / COUNT) * COUNT  # plateaus
    ex = find_extrema(t, x)
    tips, pits = true_extrema(2.0, 0.0, t[0], t[-1])
    assert len(ex.tip_times) == tips.size and len(ex.pit_times) == pits.size
    np.testing.assert_allclose(ex.tip_times, tips, atol=1 / 60)  # plateau centre = true peak


def test_sub_sample_parabolic_refinement() -> None:
    t = np.arange(0.0, 3.0, 0.1)
    ex = find_extrema(t, np.cos(2 * np.pi * (t - 0.234)))  # tips at 0.234 + k, between samples
    np.testing.assert_allclose(ex.tip_times, [0.234, 1.234, 2.234], atol=2e-3)  # dt is 0.1 s
    np.testing.assert_allclose(ex.values[ex.kinds == 1], 1.0, atol=2e-3)


def test_period_pruning_removes_a_knee_stance_bump() -> None:
    t = np.arange(1200) / 120.0
    ph = 2 * np.pi * t / 1.0
    knee = 0.55 + 0.45 * np.sin(ph) + 0.3 * np.sin(2 * ph + 0.8)
    assert len(find_extrema(t, knee, prominence=0.05)) > 2 * 10  # stance bumps show up...
    ex = find_extrema(t, knee, prominence=0.05, period=1.0)
    assert np.all(np.diff(ex.tip_times) > 0.9) and len(ex.tip_times) in (9, 10)  # ...not here
    assert np.all(ex.kinds[1:] != ex.kinds[:-1])


@settings(max_examples=40, deadline=None)
@given(period=st.floats(0.6, 1.6), amp=st.floats(10.0, 28.0), phase=st.floats(0.0, 6.28),
       noise=st.floats(0.0, 1.0), fs=st.sampled_from([60.0, 120.0]), seed=st.integers(0, 2**31))
def test_extrema_property_no_spurious_and_none_missed(period: float, amp: float, phase: float,
                                                       noise: float, fs: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(int(10 * period * fs)) / fs
    x = glove(t, 0.5 + amp * COUNT * np.sin(2 * np.pi * t / period + phase), rng, noise=noise)
    for signal in (x, smooth_signal(t, x).x_smooth):  # raw (plateaus) and smoothed
        ex = find_extrema(t, signal, prominence=0.3)
        assert np.all(ex.kinds[1:] != ex.kinds[:-1])
        zeros = (np.arange(-2, 30) * math.pi - phase) / (2 * math.pi) * period  # sin(.) = 0
        lo = zeros[zeros > t[0] + 0.3 * period][0]  # count between zero crossings, away from
        hi = zeros[zeros < t[-1] - 0.3 * period][-1]  # the ends (last extremum unconfirmed)
        tips, pits = true_extrema(period, phase, lo, hi)
        inside = (ex.times > lo) & (ex.times < hi)
        assert np.count_nonzero(inside & (ex.kinds == 1)) == tips.size
        assert np.count_nonzero(inside & (ex.kinds == -1)) == pits.size


def test_extrema_validation() -> None:
    with pytest.raises(MappingError, match="alternate"):
        Extrema(np.array([0.0, 1.0]), np.array([1.0, 2.0]), np.array([1, 1]))
    with pytest.raises(MappingError, match="increasing"):
        Extrema(np.array([1.0, 0.0]), np.array([1.0, 0.0]), np.array([1, -1]))
    with pytest.raises(MappingError, match="prominence"):
        find_extrema(np.arange(5.0), np.arange(5.0), prominence=1.5)
    e = Extrema(np.array([0.0, 1.0]), np.array([1.0, 0.0]), np.array([1, -1]))
    assert len(e) == 2 and e.indices.tolist() == [-1, -1]


def test_period_is_not_taken_from_a_long_lag_chance_peak() -> None:
    """At long lags few samples overlap and the unbiased autocorrelation is noisy: on this 30 Hz mimic
    take a chance peak at 15.6 s outscored the 1.09 s cycle and the capture failed to sync. Peaks are
    weighed by their overlap."""
    from simglove.hand import synthesize_take
    from simglove.mapping.signal import estimate_period
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, mimic_reference, prepare_base

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    tk = synthesize_take("mimic-walk", reference=mimic_reference(base), seed=3, rate_hz=30.0).take
    assert estimate_period(tk.t, tk.flex[:, 1]) == pytest.approx(1.09, abs=0.02)
    capture_stage(base, tk)  # syncs


def test_tracker_keeps_its_times_at_other_glove_rates() -> None:
    """The streaming mapper's smoothing window and delay are times (frames at 60 Hz): at 120 Hz the
    identity (a mimic take performed back) stays as good as at 60 Hz (the knees were ~11.5 deg with
    the 60 Hz frame counts, against ~8 at 60 Hz)."""
    from simglove.hand import synthesize_take
    from simglove.mapping.online import tracker_frames
    from simglove.mapping.performance import perform_take
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, identity_rms, mimic_reference, prepare_base

    assert tracker_frames(60.0) == (7, 8) and tracker_frames(120.0) == (15, 16)
    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    tk = synthesize_take("mimic-walk", reference=mimic_reference(base), seed=7, rate_hz=120.0).take
    cap = capture_stage(base, tk)
    rms = identity_rms(base, cap, perform_take(cap.mapping, tk), tk)
    assert max(rms["left_knee"], rms["right_knee"]) < 9.5
    assert perform_take(cap.mapping, tk).t[0] == pytest.approx(-16 / 120.0)
