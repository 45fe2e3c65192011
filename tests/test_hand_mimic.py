"""Mimic mode: the performer lags the screen by the configured delay, twitches now and then, and
keeps its own symmetric finger profile."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from simglove.errors import ScenarioError, ValidationError
from simglove.hand import HandPerformance, MimicReference, load_scenario, synthesize_take
from simglove.hand.mimic import gait_frequency, hip_phase

DURATION = 20.0


@pytest.fixture(scope="module")
def reference() -> MimicReference:
    return MimicReference.synthetic(duration_s=DURATION)


@pytest.fixture(scope="module")
def runs(reference: MimicReference) -> dict[str, HandPerformance]:
    sc = load_scenario("mimic-walk")
    quiet = replace(sc, noise=replace(sc.noise, twitch_rate_hz=0.0))
    quick = replace(sc, mimic=replace(sc.mimic, delay_s=0.1))
    return {
        "mimic": synthesize_take(sc, reference=reference, seed=1),
        "quiet": synthesize_take(quiet, reference=reference, seed=1),
        "quick": synthesize_take(quick, reference=lambda: reference, seed=2),
    }


def band(x: np.ndarray, fs: float, f0: float) -> np.ndarray:
    sos = butter(2, [0.5 * f0, 1.6 * f0], btype="bandpass", fs=fs, output="sos")
    return sosfiltfilt(sos, x - x.mean())


def lag_of(lead: np.ndarray, follow: np.ndarray, fs: float, max_s: float = 0.45) -> float:
    """Seconds by which ``follow`` lags ``lead`` (cross-correlation peak, parabolic refinement)."""
    lags = np.arange(-int(max_s * fs), int(max_s * fs) + 1)
    n = len(lead)
    c = np.array([np.dot(lead[max(0, -k) : n - max(0, k)], follow[max(0, k) : n - max(0, -k)])
                  for k in lags])
    i = int(np.argmax(c))
    d = 0.5 * (c[i - 1] - c[i + 1]) / (c[i - 1] - 2 * c[i] + c[i + 1])
    return float((lags[i] + d) / fs)


@pytest.mark.parametrize("key, delay", [("mimic", 0.15), ("quick", 0.1)])
def test_fingers_lag_the_hips_by_the_configured_delay(
    runs: dict[str, HandPerformance], reference: MimicReference, key: str, delay: float
) -> None:
    p = runs[key]
    assert p.scenario.mimic.delay_s == delay
    tk = p.take
    fs = tk.rate_hz
    f0 = gait_frequency(reference.t, reference.left_hip_flex)
    keep = (tk.t > 1.0) & (tk.t < tk.t[-1] - 1.0)  # away from the filter edges
    for col, hip in ((1, reference.left_hip_flex), (2, reference.right_hip_flex)):
        h = band(np.interp(tk.t, reference.t, hip), fs, f0)[keep]
        b = band(tk.flex[:, col], fs, f0)[keep]
        assert lag_of(h, b, fs) == pytest.approx(delay, abs=0.03), col
    assert p.lag_s is not None and np.mean(p.lag_s) == pytest.approx(delay, abs=0.01)
    assert np.all(np.abs(p.lag_s - delay) <= p.scenario.mimic.delay_drift_s + 1e-9)


def test_twitches_are_injected_and_recorded(runs: dict[str, HandPerformance]) -> None:
    p, q = runs["mimic"], runs["quiet"]
    assert len(p.twitches) >= 1 and len(q.twitches) == 0
    assert np.all(np.diff(p.twitch_times) > 0)
    t = p.take.t
    diff = p.take.flex_raw.astype(int) - q.take.flex_raw.astype(int)
    near = np.zeros(len(t), dtype=bool)
    for tw in p.twitches:
        col = 1 if tw.finger == "index" else 2
        win = (t >= tw.time) & (t <= tw.time + tw.duration + 0.1)
        assert diff[win, col].max() >= 5, tw  # a flick of several counts on that finger
        near |= (t >= tw.time - 0.1) & (t <= tw.time + tw.duration + 0.3)
    assert np.abs(diff[~near][:, [1, 2]]).max() <= 2  # and nothing else changed


def test_fourier_filtering_exposes_the_twitches(runs: dict[str, HandPerformance]) -> None:
    """The twitches are the high-frequency "problematic motions" the paper filters out."""
    p = runs["mimic"]
    tk = p.take
    sos = butter(3, 3.5, fs=tk.rate_hz, output="sos")
    for col, finger in ((1, "index"), (2, "middle")):
        x = tk.flex_raw[:, col].astype(float)
        res = np.abs(x - sosfiltfilt(sos, x))
        mine = [tw for tw in p.twitches if tw.finger == finger]
        calm = np.ones(len(x), dtype=bool)
        for tw in p.twitches:
            calm &= ~((tk.t >= tw.time - 0.3) & (tk.t <= tw.time + tw.duration + 0.3))
        for tw in mine:
            win = (tk.t >= tw.time) & (tk.t <= tw.time + tw.duration + 0.05)
            assert res[win].max() > res[calm].max(), (finger, tw)


def _rise_fraction(x: np.ndarray, phase: np.ndarray) -> float:
    """Fraction of a cycle from the cycle-averaged waveform's minimum to its maximum."""
    bins = np.floor((phase % 1.0) * 40).astype(int)
    wave = np.array([x[bins == k].mean() for k in range(40)])
    wave = np.convolve(np.tile(wave, 3), np.ones(3) / 3, mode="same")[40:80]
    return float(((np.argmax(wave) - np.argmin(wave)) % 40) / 40)


def test_finger_profile_is_symmetric_where_the_reference_is_not(
    runs: dict[str, HandPerformance], reference: MimicReference
) -> None:
    p = runs["quiet"]
    tk = p.take
    f0 = gait_frequency(reference.t, reference.left_hip_flex)
    ph = hip_phase(reference.t, reference.left_hip_flex, f0)
    keep = (tk.t > 1.0) & (tk.t < tk.t[-1] - 1.0)
    finger_phase = np.interp(tk.t - p.scenario.mimic.delay_s, reference.t, ph)[keep]
    rise_finger = _rise_fraction(tk.flex[keep, 1], finger_phase)
    rise_hip = _rise_fraction(reference.left_hip_flex, ph)
    assert 0.4 <= rise_finger <= 0.6
    assert abs(rise_hip - 0.5) > abs(rise_finger - 0.5) + 0.05


def test_wrist_follows_the_root_path_scaled_to_the_desk(
    runs: dict[str, HandPerformance], reference: MimicReference
) -> None:
    p = runs["quiet"]
    travel = p.palm_pos[-1, :2] - p.palm_pos[0, :2]
    assert travel[0] > 0.2 and abs(travel[1]) < 0.03  # forward, toward the tower
    assert np.linalg.norm(travel) <= p.scenario.mimic.desk_extent_m + 0.05
    body = np.linalg.norm(reference.root_pos[-1, :2] - reference.root_pos[0, :2])
    assert np.linalg.norm(travel) < 0.05 * body


def test_reference_validation_and_mode_errors() -> None:
    t = np.linspace(0, 2, 100)
    with pytest.raises(ValidationError, match="root_pos"):
        MimicReference(t, np.sin(t), np.cos(t), np.zeros((99, 3)), np.zeros(100))
    with pytest.raises(ValidationError, match="increase"):
        MimicReference(t[::-1], np.sin(t), np.cos(t), np.zeros((100, 3)), np.zeros(100))
    with pytest.raises(ScenarioError, match="walk or run"):
        synthesize_take(load_scenario("hop"), reference=MimicReference.synthetic(duration_s=3.0))
