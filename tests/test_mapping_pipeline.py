"""The capture and reproduction stages end to end, on the built-in walk, a CMU walk and the virtual hand."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from simglove.body.retarget import foot_lowest_z
from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError
from simglove.glove.take import GloveTake
from simglove.mapping.capture import RESIDUAL_BINS, wrist_rise
from simglove.mapping.curves import RescaledCurve
from simglove.mapping.model import load_mapping, save_mapping
from simglove.mapping.perform import DELAY_FRAMES, StreamingMapper
from simglove.mapping.performance import perform_take
from simglove.metrics import foot_metrics
from simglove.motion.bvh import read_bvh
from simglove.pipeline import CAPTURE_SECONDS, capture_stage, edit, glove_take, identity_rms, prepare_base
from simglove.sim.kinematic import play_kinematic

LEGS = ("left_hip_flex", "right_hip_flex", "left_knee", "right_knee")


@pytest.fixture(scope="module")
def walk(walk_take_capture):
    return walk_take_capture


def _rom(y: np.ndarray) -> float:
    return float(np.percentile(y, 98) - np.percentile(y, 2))


def _cadence(t: np.ndarray, y: np.ndarray) -> float:
    f = np.fft.rfftfreq(len(y), t[1] - t[0])
    p = np.abs(np.fft.rfft(y - y.mean()))
    band = (f > 0.3) & (f < 4.0)
    return float(f[band][np.argmax(p[band])])


def _joint(ed, name: str) -> np.ndarray:
    return ed.performance.poses[:, 7 + JOINT_NAMES.index(name)]


def test_capture_syncs_a_noisy_take_with_twitches(walk) -> None:
    _base, _take, cap = walk
    for r in cap.mapping.sync.values():
        assert r["score"] > 0.7 and r["half_cycles"] >= 30
        assert r["mean_lag_s"] == pytest.approx(0.15, abs=0.1)  # the mimic's reaction lag, plus profile
    assert set(cap.mapping.curves) == {(f, j) for f, j in cap.mapping.topology}


def test_identity_reproduces_the_base(walk) -> None:
    base, take, cap = walk
    ed = edit(base, cap.mapping, take)
    rms = identity_rms(base, cap, ed.performance, take)
    # Measured 2.6 / 2.0 deg (hips), 4.2 / 3.0 deg (knees), shoulders 1.6 / 1.2: the capture's data
    # residual; with the curves and phase residuals alone 5.0 / 4.4, 7.6 / 8.0, 3.0 / 2.6.
    assert max(rms[j] for j in LEGS) <= 5.0, rms
    assert max(rms["left_shoulder_flex"], rms["right_shoulder_flex"]) < 3.0, rms


@pytest.mark.parametrize("seed", [1, 2])
def test_identity_on_other_takes_of_the_mimic(walk, seed: int) -> None:
    """Other seeds of the mimic scenario, each captured and performed (the issue's identity)."""
    base = walk[0]
    take = glove_take("virtual:mimic-walk", base=base, seed=seed)
    cap = capture_stage(base, take)
    rms = identity_rms(base, cap, perform_take(cap.mapping, take), take)
    assert max(rms[j] for j in LEGS) <= 5.0, rms


@pytest.mark.parametrize("seed", [1, 2])
def test_data_residual_helps_a_take_it_was_not_learnt_on(walk, seed: int) -> None:
    """Captured on one take, performed on another (its own sync gives the time warp): the data residual
    is not a memory of its take. Measured (left / right), hips and knees with it: seed 1 5.1 / 4.1,
    7.8 / 7.8 against 6.0 / 4.6, 8.4 / 8.9 without; seed 2 3.0 / 5.2, 5.1 / 10.8 against 4.2 / 5.6,
    6.2 / 11.5 deg: gains of 0.5-1.1 and 0.3-1.2, means 0.77 and 0.82. (Before the curves read the
    flex held monotone within its half-cycle, ``DelayedPhase.x_held``, the mean gains were 0.83 and
    0.82: holding improved the mapping without the data residual more than with it, seed 1's right hip
    4.9 to 4.6 against 4.2 to 4.1.)"""
    base, take, cap = walk
    plain = capture_stage(base, take, data_residual=False).mapping
    other = glove_take("virtual:mimic-walk", base=base, seed=seed)
    warp = capture_stage(base, other, data_residual=False)
    with_dr = identity_rms(base, warp, perform_take(cap.mapping, other), other)
    without = identity_rms(base, warp, perform_take(plain, other), other)
    gains = [without[j] - with_dr[j] for j in LEGS]
    assert min(gains) > 0.3 and np.mean(gains) > 0.7, (with_dr, without)


def test_data_residual_leaves_performances_unlike_the_capture_alone(walk) -> None:
    """A run's features are far from every captured row (mean neighbour distance 0.6-0.9 against the
    gate's 0.3): the curves and Eq. (1) make the edit, as without the data residual; a walk is near
    the rows and is corrected. Only the mapped joints change."""
    from dataclasses import replace

    _base, _take, cap = walk
    plain = replace(cap.mapping, data_residual=None)
    mapped = [7 + JOINT_NAMES.index(j) for _, j in cap.mapping.topology]
    legs = [7 + JOINT_NAMES.index(j) for j in LEGS]
    diff = {}
    for name in ("run", "walk"):
        take = glove_take(f"virtual:{name}")
        a, b = perform_take(cap.mapping, take).poses, perform_take(plain, take).poses
        np.testing.assert_array_equal(np.delete(a, mapped, axis=1), np.delete(b, mapped, axis=1))
        diff[name] = float(np.degrees(np.mean(np.abs(a[:, legs] - b[:, legs]))))
    assert diff["run"] < 0.1 < 1.0 < diff["walk"], diff


def test_identity_on_a_cmu_walk(cmu_clip) -> None:
    base = prepare_base(read_bvh(cmu_clip).motion.slice(1), loop_seconds=CAPTURE_SECONDS)
    take = glove_take("virtual:mimic-walk", base=base)
    cap = capture_stage(base, take)
    rms = identity_rms(base, cap, edit(base, cap.mapping, take).performance, take)
    # Measured (hips, knees): 07_01 2.2 / 2.9, 3.1 / 3.5; 08_10 1.9 / 2.3, 3.1 / 3.5 deg (without the
    # data residual 4.6 / 7.0, 6.6 / 9.1 and 4.7 / 5.0, 6.7 / 8.7).
    assert max(rms[j] for j in LEGS) <= 5.0, rms


def test_mapping_json_round_trip(walk, tmp_path) -> None:
    _, _take, cap = walk
    p = save_mapping(cap.mapping, tmp_path / "m.json")
    back = load_mapping(p)
    x = np.linspace(0.2, 0.6, 50)
    for key, c in cap.mapping.curves.items():
        for d in ("rising", "falling"):
            assert np.allclose(back.curves[key][d](x), c[d](x), atol=1e-12)
            assert c[d].phase_residual.shape == (RESIDUAL_BINS,)
            np.testing.assert_array_equal(back.curves[key][d].phase_residual, c[d].phase_residual)
    assert np.allclose(back.base.hinges, cap.mapping.base.hinges, atol=1e-6)
    assert back.root == cap.mapping.root and back.topology.to_dict() == cap.mapping.topology.to_dict()
    d = json.loads(p.read_text())
    assert d["version"] == 3 and d["kind"] == "simglove.mapping"
    # The data residual's rows come back exactly, so a loaded mapping performs as the captured one (to
    # the file's rounding of the base cycle, 1e-6).
    for f, r in cap.mapping.data_residual.fingers.items():
        np.testing.assert_array_equal(back.data_residual.fingers[f].features, r.features)
        np.testing.assert_array_equal(back.data_residual.fingers[f].corrections, r.corrections)
    np.testing.assert_allclose(perform_take(back, _take, seconds=5).poses,
                               perform_take(cap.mapping, _take, seconds=5).poses, atol=1e-5)
    assert len(p.read_text().splitlines()) < 8000  # a row to a line, not a number
    # A version 2 file (no data residual) loads without one; a broken table is named.
    v2 = dict(d, version=2)
    v2.pop("data_residual")
    (tmp_path / "v2.json").write_text(json.dumps(v2))
    assert load_mapping(tmp_path / "v2.json").data_residual is None
    bads = (({"offsets_s": d["data_residual"]["offsets_s"][::-1]}, "offsets_s must increase"),
            ({"k": 0}, "k must be"), ({"gate": [0.5, 0.2]}, "gate"),
            ({"fingers": {"index": {"joints": ["left_knee"], "rows": [[0.0, 1.0]]}}}, "rows"),
            ({"fingers": {"thumb": {"joints": ["left_knee"], "rows": [[0.0] * 8] * 40}}}, "topology"),
            ({"fingers": {"index": {"joints": ["left_knee"], "rows": [["1"] * 8] * 40}}}, "numbers"))
    for bad, match in bads:
        broken = dict(d, data_residual={**d["data_residual"], **bad})
        (tmp_path / "bad_dr.json").write_text(json.dumps(broken))
        with pytest.raises(MappingError, match=match):
            load_mapping(tmp_path / "bad_dr.json")
    d["curves"][0]["rising"].pop("knots")
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(MappingError, match="knots"):
        load_mapping(tmp_path / "bad.json")
    # A mapping written before the lift deadband was measured loads with the old fixed 6 mm.
    d = json.loads(p.read_text())
    d["root"].pop("lift_deadband_m")
    (tmp_path / "old.json").write_text(json.dumps(d))
    assert load_mapping(tmp_path / "old.json").root.lift_deadband == pytest.approx(0.006)
    # A version 1 file (no phase residuals) loads, its curves without them; an unknown version does not.
    d = json.loads(p.read_text())
    d["version"] = 1
    for c in d["curves"]:
        for k in ("rising", "falling"):
            c[k].pop("phase_residual")
    (tmp_path / "v1.json").write_text(json.dumps(d))
    v1 = load_mapping(tmp_path / "v1.json")
    assert all(c[k].phase_residual.size == 0 for c in v1.curves.values() for k in ("rising", "falling"))
    d["version"] = 4
    (tmp_path / "v4.json").write_text(json.dumps(d))
    with pytest.raises(MappingError, match="versions 1, 2, 3"):
        load_mapping(tmp_path / "v4.json")
    (tmp_path / "nojson.json").write_text("{")
    with pytest.raises(MappingError, match="not JSON"):
        load_mapping(tmp_path / "nojson.json")


@pytest.mark.parametrize("scenario", ["big-strides", "hop"])
def test_big_moves_extend_the_range_of_motion(walk, scenario: str) -> None:
    base, _, cap = walk
    ed = edit(base, cap.mapping, glove_take(f"virtual:{scenario}"))
    for j in ("left_hip_flex", "right_hip_flex", "left_knee", "right_knee", "left_shoulder_flex",
              "right_shoulder_flex"):
        assert _rom(_joint(ed, j)) >= 1.2 * _rom(base.signals.angle(j)), j


def test_cadence_follows_the_hand(walk) -> None:
    base, _, cap = walk
    base_cad = _cadence(base.signals.t, base.signals.angle("left_hip_flex"))
    for scenario, hand_cad in (("walk", 1.0), ("big-strides", 0.7), ("run", 2.0)):
        ed = edit(base, cap.mapping, glove_take(f"virtual:{scenario}"))
        cad = _cadence(ed.performance.t, _joint(ed, "left_hip_flex"))
        assert cad == pytest.approx(hand_cad, rel=0.08), scenario
        assert cad != pytest.approx(base_cad, rel=0.05) or scenario == "walk"


def test_run_flexes_the_knee_more_in_swing(walk) -> None:
    base, _, cap = walk
    ed = edit(base, cap.mapping, glove_take("virtual:run"))
    for j in ("left_knee", "right_knee"):
        assert np.percentile(_joint(ed, j), 98) > np.percentile(base.signals.angle(j), 98)


def test_hop_lifts_the_root_with_the_wrist(walk) -> None:
    base, _, cap = walk
    hop = glove_take("virtual:hop")
    ed = edit(base, cap.mapping, hop)
    z = ed.performance.poses[:, 2]
    assert _rom(z) > _rom(base.signals.root_pos[:, 2]) + 0.03
    # The lift comes from the wrist: the root is high when the wrist was, a mapper delay earlier.
    wz = np.interp(ed.performance.t + hop.t[0], hop.t, hop.wrist_pos[:, 2])
    high, low = wz > np.percentile(wz, 75), wz < np.percentile(wz, 25)
    # Only the rise beyond the capture's walking bob lifts (the lift deadband): ~2 cm between quartiles,
    assert z[high].mean() > z[low].mean() + 0.015
    # which, on the foot-locked root, takes both feet off the floor for real flights.
    fm = foot_metrics(play_kinematic(base.humanoid, ed.trajectory).feet, ed.trajectory.fps)
    assert fm["flight_phases"] >= 10 and fm["flight_time_mean_ms"] >= 80.0
    # Both legs move together in a hop.
    assert np.corrcoef(_joint(ed, "left_hip_flex"), _joint(ed, "right_hip_flex"))[0, 1] > 0.5


def test_wrist_rise_follows_the_desk_down_at_once_and_up_slowly() -> None:
    t = np.arange(5) / 10.0
    z = np.array([0.10, 0.08, 0.09, 0.09, 0.07])
    # Level: 0.10, 0.08 (down at once), then up by dt/tau = 0.05 of the gap each frame, then down to 0.07.
    lvl2 = 0.08 + 0.05 * 0.01
    lvl3 = lvl2 + 0.05 * (0.09 - lvl2)
    expect = [0.0, 0.0, 0.09 - lvl2, 0.09 - lvl3, 0.0]
    assert np.allclose(wrist_rise(t, z, desk_tau_s=2.0), expect)


def test_a_walking_hand_does_not_lift_the_body(walk) -> None:
    """The hand's bob while its fingers walk is the capture's deadband, not a hop: the walk keeps a
    foot on the floor (the foot lock), while the hop's wrist still lifts the body (test above)."""
    base, take, cap = walk
    # This hand bobs more than the 6 mm floor (measured 15.6 mm), and no rise exceeds its height range.
    assert 0.006 < cap.mapping.root.lift_deadband <= np.ptp(take.wrist_pos[:, 2])
    for name in ("walk", "zigzag"):
        ed = edit(base, cap.mapping, glove_take(f"virtual:{name}"))
        assert np.mean(ed.performance.lift > 0.001) < 0.03, name
        lowest = foot_lowest_z(base.humanoid, ed.trajectory.qpos)
        assert np.mean(lowest.min(axis=1) > 0.01) < 0.02, name  # both feet off the floor: a walk does not fly
    hop = edit(base, cap.mapping, glove_take("virtual:hop"))
    assert np.mean(hop.performance.lift > 0.01) > 0.2


def test_zigzag_turns_the_heading_with_the_wrist(walk) -> None:
    base, _, cap = walk
    ed = edit(base, cap.mapping, glove_take("virtual:zigzag"))
    q = ed.performance.poses[:, 3:7]
    yaw = np.unwrap(2 * np.arctan2(q[:, 3], q[:, 0]))
    t = ed.performance.t
    yaw -= np.polyval(np.polyfit(t, yaw, 1), t)
    steady = t > 2.0
    assert np.ptp(np.degrees(yaw[steady])) > 30.0
    signs = np.sign(yaw[steady])
    assert np.count_nonzero(np.diff(signs) != 0) >= 3  # alternates, not one turn
    straight = edit(base, cap.mapping, glove_take("virtual:walk")).performance.poses[:, 3:7]
    syaw = np.unwrap(2 * np.arctan2(straight[:, 3], straight[:, 0]))
    assert np.ptp(np.degrees(syaw[t[: len(syaw)] > 2.0])) < 25.0


def test_streaming_mapper_rescales_out_of_domain(walk) -> None:
    _base, _, cap = walk
    sm = StreamingMapper(cap.mapping)
    hop = glove_take("virtual:big-strides")
    for k in range(hop.n_frames):
        sm.step(float(hop.t[k]), hop.flex[k], hop.wrist_pos[k], bool(hop.tracked[k]))
    assert any(isinstance(c, RescaledCurve) for pr in sm._pairs for c in pr.live.values())
    assert sm.delay_s == pytest.approx(DELAY_FRAMES / 60.0)


def _take_like(take: GloveTake, **arrays) -> GloveTake:
    return replace(take, **arrays)


def test_robustness_errors_say_what_is_missing(walk) -> None:
    base, take, _ = walk
    n = take.n_frames
    flat = _take_like(take, flex=np.full((n, 5), 0.4), flex_raw=np.full((n, 5), 25))
    with pytest.raises(MappingError, match="index finger"):
        capture_stage(base, flat)
    keys = ("t", "flex", "flex_raw", "wrist_pos", "wrist_quat", "tracked", "buttons")
    # 40 frames pass the length guard and hold less than a cycle; 10 do not pass it.
    short = _take_like(take, **{k: getattr(take, k)[:40] for k in keys})
    with pytest.raises(MappingError, match="index finger: no periodicity"):
        capture_stage(base, short)
    shorter = _take_like(take, **{k: getattr(take, k)[:10] for k in keys})
    with pytest.raises(MappingError, match="10 frames is too short for a capture"):
        capture_stage(base, shorter)
    blind = _take_like(take, tracked=np.zeros(n, bool))
    with pytest.raises(MappingError, match="wrist"):
        capture_stage(base, blind)


def test_curve_switches_do_not_pop(walk, monkeypatch) -> None:
    """The rising and falling curves disagree where they meet (the finger is flat at a tip while the
    knee still moves); the jump decays over SWITCH_BLEND_S (a large one no faster than
    SWITCH_SHED_RAD_S) instead of popping, in walks and rescaled (Eq. 1) strides alike."""
    import simglove.mapping.blend as blend

    base, _take, cap = walk

    def legs(name: str) -> np.ndarray:
        perf = edit(base, cap.mapping, glove_take(f"virtual:{name}"), block=None).performance
        return perf.poses[:, [7 + JOINT_NAMES.index(j) for j in LEGS]]

    def pops(y: np.ndarray) -> int:
        return int(np.sum(np.abs(np.diff(y, axis=0)) > np.radians(15)))

    smooth = {n: legs(n) for n in ("walk", "big-strides")}
    monkeypatch.setattr(blend, "_INV_BLEND", 1e12)  # offsets gone the frame after a switch
    monkeypatch.setattr(blend, "SWITCH_SHED_RAD_S", math.inf)  # however large
    raw = {n: legs(n) for n in ("walk", "big-strides")}
    assert pops(smooth["walk"]) <= 1 < 10 <= pops(raw["walk"])
    assert pops(smooth["big-strides"]) < min(30, 0.8 * pops(raw["big-strides"]))  # 20 of 84 (36 before)
    # Only the frames after switches change: measured 30 % in the walk, 55 % in big strides, whose
    # rescaled curves disagree by 40-90 deg at a switch (shed over up to ~0.5 s).
    for n, most in (("walk", 0.4), ("big-strides", 0.65)):
        changed = np.any(np.abs(smooth[n] - raw[n]) > 1e-9, axis=1)
        assert 0.05 < changed.mean() < most, n
