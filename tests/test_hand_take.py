"""Virtual-hand takes behave like a real hand in a real glove (issue 4's "done when" list)."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from simglove.glove.p5_codec import P5Decoder
from simglove.glove.source import open_source
from simglove.glove.take import load_take, save_take
from simglove.hand import HandPerformance, load_scenario, synthesize_take
from simglove.motion.rotations import quat_to_mat

INDEX, MIDDLE = 1, 2  # take finger columns


@pytest.fixture(scope="module")
def takes() -> dict[str, HandPerformance]:
    """One performance per scenario, shared by the tests below (a few seconds in all)."""
    out = {name: synthesize_take(name) for name in ("walk", "run", "hop", "zigzag")}
    out["turn"] = synthesize_take("turn", duration_s=10.0)
    return out


def dominant_hz(x: np.ndarray, fs: float) -> float:
    y = (x - x.mean()) * np.hanning(len(x))
    nfft = 1 << 17
    spec = np.abs(np.fft.rfft(y, nfft))
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    band = f > 0.2
    return float(f[band][np.argmax(spec[band])])


def fundamental(x: np.ndarray, f0: float, fs: float) -> complex:
    t = np.arange(len(x)) / fs
    return complex(np.sum((x - x.mean()) * np.exp(-2j * np.pi * f0 * t)))


def yaw(quat: np.ndarray) -> np.ndarray:
    R = quat_to_mat(quat)
    return np.arctan2(R[:, 1, 0], R[:, 0, 0])


def test_bends_are_6_bit_and_change_in_single_counts(takes: dict[str, HandPerformance]) -> None:
    for name, p in takes.items():
        tk = p.take
        raw = tk.flex_raw
        assert raw.dtype == np.int32 and raw.min() >= 0 and raw.max() <= 63, name
        cal = tk.calibration.astype(float)
        counts = tk.flex * (cal[:, 1] - cal[:, 0]) + cal[:, 0]
        np.testing.assert_allclose(counts, np.clip(raw, cal[:, 0], cal[:, 1]), atol=1e-9)
        steps = np.abs(np.diff(raw, axis=0))
        assert steps[steps > 0].min() == 1, name  # the quantum is one count
        assert np.all(np.ptp(raw[:, [INDEX, MIDDLE]], axis=0) >= 8), name  # the legs really bend
    steps = np.abs(np.diff(takes["walk"].take.flex_raw, axis=0))
    assert np.mean(steps <= 1) > 0.9  # a 1 Hz walk at 60 Hz moves about a count per frame


@pytest.mark.parametrize("name", ["walk", "run", "hop"])
def test_dominant_frequency_is_the_cadence(takes: dict[str, HandPerformance], name: str) -> None:
    p = takes[name]
    cadence = p.scenario.gait.cadence_hz
    for j in range(5):  # every finger: the held ones follow through finger enslaving
        f = dominant_hz(p.take.flex_raw[:, j].astype(float), p.take.rate_hz)
        assert f == pytest.approx(cadence, rel=0.05), (name, j, f)


@pytest.mark.parametrize("name, expected", [("walk", 180.0), ("run", 180.0), ("hop", 0.0)])
def test_index_middle_phase(takes: dict[str, HandPerformance], name: str, expected: float) -> None:
    p = takes[name]
    f0, fs = p.scenario.gait.cadence_hz, p.take.rate_hz
    x = p.take.flex_raw.astype(float)
    ratio = fundamental(x[:, INDEX], f0, fs) / fundamental(x[:, MIDDLE], f0, fs)
    diff = (np.degrees(np.angle(ratio)) - expected + 180.0) % 360.0 - 180.0
    assert abs(diff) < 20.0, (name, diff)


def test_contacts_alternate_in_walk_and_run(takes: dict[str, HandPerformance]) -> None:
    walk, run = takes["walk"], takes["run"]
    for p in (walk, run):
        period = 1.0 / p.scenario.gait.cadence_hz
        for f in ("index", "middle"):
            iv = p.contacts[f]
            assert len(iv) == pytest.approx(p.scenario.duration_s / period, abs=2)
            stance = np.diff(iv, axis=1)[:, 0]
            assert np.median(stance) == pytest.approx(p.scenario.gait.duty * period, rel=0.2)
        # each touchdown of one finger falls about half a cycle after one of the other's
        ti, tm = p.contacts["index"][:, 0], p.contacts["middle"][:, 0]
        gap = np.min(np.abs(ti[:, None] - tm[None, :] - 0.5 * period), axis=1)
        assert np.median(gap) < 0.1 * period
    t = walk.t[walk.t > 1.0]
    both_off = ~walk.in_contact("index", t) & ~walk.in_contact("middle", t)
    assert both_off.mean() < 0.02  # walking: always a finger on the desk (double support)
    t = run.t[run.t > 1.0]
    both_off = ~run.in_contact("index", t) & ~run.in_contact("middle", t)
    assert both_off.mean() > 0.15  # running: flight phases


def test_stance_holds(takes: dict[str, HandPerformance]) -> None:
    for name in ("walk", "run", "hop"):
        for f in ("index", "middle"):
            slip = takes[name].slip_m[f]
            assert np.median(slip) < 0.002, (name, f, slip)  # < 2 mm per stance


def test_hop_fingers_together_and_off_in_flight(takes: dict[str, HandPerformance]) -> None:
    p = takes["hop"]
    end = p.scenario.duration_s - 0.1  # a landing cut by the take's end is not a landing
    ci, cm = (c[c[:, 0] < end] for c in (p.contacts["index"], p.contacts["middle"]))
    assert len(ci) == len(cm) >= 10
    np.testing.assert_allclose(ci[:, 0], cm[:, 0], atol=0.06)  # land together
    np.testing.assert_allclose(ci[:, 1], cm[:, 1], atol=0.06)  # push off together
    D = p.scenario.gait.duty
    u = p.plan.phase[:, 0] - np.floor(p.plan.phase[:, 0])
    mid_flight = (u > D + 0.25 * (1 - D)) & (u < 1 - 0.25 * (1 - D)) & (p.t > 0.5)
    assert mid_flight.sum() > 100
    t = p.t[mid_flight]
    assert not np.any(p.in_contact("index", t) | p.in_contact("middle", t))
    # the fingers spread in the air: abduction at mid-flight vs in stance
    abd = p.plan.ctrl[:, [0, 3]]
    assert np.degrees(abd[mid_flight].mean()) > 10.0
    assert np.degrees(np.abs(abd[(u < D) & (p.t > 0.5)]).mean()) < 5.0
    # and the wrist bounces
    z = p.palm_pos[:, 2]
    assert z[mid_flight].mean() - z[u < D].mean() > 0.01


def test_zigzag_yaw_alternates_sign(takes: dict[str, HandPerformance]) -> None:
    p = takes["zigzag"]
    tk = p.take
    ok = tk.tracked & (tk.t > 0.5)
    psi = np.degrees(yaw(tk.wrist_quat[ok]))
    t = tk.t[ok]
    leg = p.scenario.path.zigzag_steps / (2.0 * p.scenario.gait.cadence_hz)  # 2 s
    amp = p.scenario.path.zigzag_deg
    signs = []
    for k in range(int(p.scenario.duration_s / leg)):
        sel = (t > (k + 0.4) * leg) & (t < (k + 0.6) * leg)  # the middle of each leg
        if sel.any():
            signs.append(np.sign(np.median(psi[sel])))
            assert abs(np.median(psi[sel])) > 0.6 * amp
    assert len(signs) >= 6
    assert all(a == -b for a, b in itertools.pairwise(signs))


def test_turn_yaw_changes_steadily(takes: dict[str, HandPerformance]) -> None:
    p = takes["turn"]
    tk = p.take
    ok = tk.tracked
    psi = np.unwrap(yaw(tk.wrist_quat[ok]))
    rate = np.polyfit(tk.t[ok], np.degrees(psi), 1)[0]
    assert rate == pytest.approx(p.scenario.path.turn_deg_s, rel=0.1)


def test_tracker_noise_and_dropouts(takes: dict[str, HandPerformance]) -> None:
    p = takes["walk"]
    tk = p.take
    truth = np.column_stack(
        [np.interp(tk.t, p.t, p.palm_pos_take[:, k]) for k in range(3)]
    )
    err = np.linalg.norm(tk.wrist_pos - truth, axis=1)[tk.tracked]
    rms_mm = 1000 * np.sqrt(np.mean(err**2)) / np.sqrt(3.0)
    assert 1.0 < rms_mm < 4.0  # "a few millimetres" (2 mm per axis + the codec's quantisation)
    assert tk.tracked[~p.dropout].mean() > 0.99
    sc = load_scenario("walk")
    sc = replace(sc, noise=replace(sc.noise, dropout_rate_hz=1.0))
    q = synthesize_take(sc, duration_s=4.0)
    blind, tracked = q.dropout, q.take.tracked
    assert blind.sum() > 5
    assert not np.any(tracked[blind])  # the decoder itself reports the hidden LEDs
    assert tracked[~blind].mean() > 0.99
    i = int(np.flatnonzero(~tracked & (np.arange(len(tracked)) > 0))[0])
    np.testing.assert_array_equal(q.take.wrist_pos[i], q.take.wrist_pos[i - 1])  # pose held


def test_take_is_the_p5_decode_of_its_reports(takes: dict[str, HandPerformance]) -> None:
    """The take is what a live P5 driver would read from its reports: decoded one report at a time
    (the live path, not the batch decoder the take was built with)."""
    p = takes["run"]
    dec = P5Decoder(calibration=p.take.calibration)
    frames = [dec.decode(bytes(r), float(t)) for r, t in zip(p.reports, p.take.t, strict=True)]
    for key in ("flex_raw", "flex", "wrist_pos", "wrist_quat", "tracked", "buttons"):
        got = np.array([getattr(f, key) for f in frames])
        np.testing.assert_allclose(got.astype(float), np.asarray(getattr(p.take, key), float), atol=1e-9,
                                   rtol=0, err_msg=key)
    assert 0 < p.take.tracked.mean() < 1  # the run hides LEDs: the tracked flags are exercised too
    assert p.take.device == "virtual:run"


def test_same_seed_same_take_bit_for_bit() -> None:
    a = synthesize_take("walk", seed=11, duration_s=2.0)
    b = synthesize_take("walk", seed=11, duration_s=2.0)
    c = synthesize_take("walk", seed=12, duration_s=2.0)
    for key in ("t", "flex", "flex_raw", "wrist_pos", "wrist_quat", "tracked", "buttons"):
        assert np.array_equal(getattr(a.take, key), getattr(b.take, key)), key
    assert np.array_equal(a.reports, b.reports)
    assert not np.array_equal(a.take.wrist_pos, c.take.wrist_pos)


def test_rate_is_configurable_and_take_round_trips(tmp_path: Path) -> None:
    p = synthesize_take("hop", duration_s=2.0, rate_hz=50.0)
    assert p.take.rate_hz == 50.0 and p.take.n_frames == 100
    np.testing.assert_allclose(np.diff(p.take.t), 0.02)
    path = save_take(p.take, tmp_path / "hop.npz")
    back = load_take(path)
    np.testing.assert_array_equal(back.flex_raw, p.take.flex_raw)
    np.testing.assert_array_equal(back.wrist_quat, p.take.wrist_quat)


def test_virtual_glove_source() -> None:
    with open_source("virtual:walk", duration_s=1.5, seed=2) as src:
        frames = list(src)
    assert len(frames) == 90
    assert src.device == "virtual:walk"
    assert all(0 <= int(v) <= 63 for v in frames[10].flex_raw)
