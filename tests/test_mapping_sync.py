"""simglove.mapping.sync: tip/pit matching, the time warp, half-cycles; and the topology table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError
from simglove.mapping.extrema import Extrema, find_extrema
from simglove.mapping.signal import SmoothingSettings, smooth_signal
from simglove.mapping.sync import HalfCycle, half_cycles, sync_extrema
from simglove.mapping.topology import FINGERS, Topology

P = 1.1


def lag(t: np.ndarray) -> np.ndarray:
    """The animator's drifting reaction delay, s."""
    return 0.15 + 0.04 * np.sin(2 * np.pi * t / 13.0)


def finger_time(t_joint: np.ndarray) -> np.ndarray:
    """Solve ``t_f - lag(t_f) = t_joint`` (the finger answers the joint late)."""
    tf = t_joint + 0.15
    for _ in range(30):
        tf = t_joint + lag(tf)
    return tf


def joint_extrema(n: int = 50, t0: float = 0.3) -> Extrema:
    k = np.where(np.arange(n) % 2 == 0, 1, -1)
    return Extrema(t0 + 0.5 * P * np.arange(n), np.where(k == 1, 1.0, 0.1), k)


def test_recovers_a_known_warp_with_a_dropped_and_a_spurious_cycle() -> None:
    j = joint_extrema()
    tf, kf, vf = finger_time(j.times), j.kinds.copy(), np.where(j.kinds == 1, 0.8, 0.2)
    keep = np.ones(tf.size, bool)
    keep[[10, 11]] = False  # the animator missed a cycle (a tip and a pit)
    tf, kf, vf = tf[keep], kf[keep], vf[keep]
    at = int(np.searchsorted(tf, finger_time(j.times[30:31])[0])) + 1  # after a tip: pit, tip
    tf = np.insert(tf, at, tf[at - 1] + [0.2, 0.3])
    kf, vf = np.insert(kf, at, [-1, 1]), np.insert(vf, at, [0.55, 0.6])  # a small twitch
    res = sync_extrema(Extrema(tf, vf, kf), j)
    assert (res.n_matched, res.skipped_finger, res.skipped_joint) == (48, 2, 2)
    assert (res.trimmed_finger, res.trimmed_joint) == (0, 0)
    tt = np.linspace(tf[0], tf[-1], 3000)
    assert np.max(np.abs(res.warp(tt) - (tt - lag(tt)))) < 1 / 60  # within one finger sample
    np.testing.assert_allclose(res.inverse(res.warp(tt)), tt, atol=1e-12)
    assert res.mean_lag == pytest.approx(np.mean(lag(res.t_finger)), abs=1e-9)
    assert 0.1 < res.mean_lag < 0.2 and res.residual_rms == pytest.approx(0.028, abs=0.005)
    assert 0.8 < res.score <= 1.0
    json.dumps(res.report())


def test_unequal_starts_are_trimmed_and_warp_is_monotone_with_slope_one_outside() -> None:
    j = joint_extrema(40)
    f = Extrema(j.times[6:] + 0.12, j.values[6:], j.kinds[6:])  # the finger joined late
    res = sync_extrema(f, j)
    assert res.trimmed_joint == 6 and res.trimmed_finger == 0 and res.skipped_joint == 0
    assert res.mean_lag == pytest.approx(0.12) and res.residual_rms == pytest.approx(0, abs=1e-12)
    t = np.linspace(-5.0, 40.0, 500)
    assert np.all(np.diff(res.warp(t)) > 0)
    assert res.warp(np.array([-5.0]))[0] == pytest.approx(-5.12)


def test_expected_lag_resolves_the_one_period_ambiguity() -> None:
    j = joint_extrema(30)
    f = Extrema(j.times + 0.2, j.values, j.kinds)
    assert sync_extrema(f, j).mean_lag == pytest.approx(0.2)
    assert sync_extrema(f, j, expected_lag=0.2 + P).mean_lag == pytest.approx(0.2 + P)


def test_asymmetric_joint_gets_separate_tip_and_pit_lags() -> None:
    j = joint_extrema(30)
    shift = np.where(j.kinds == 1, 0.25, 0.05)  # the knee's tips come later than its pits
    res = sync_extrema(Extrema(j.times + shift, j.values, j.kinds), j)
    assert res.skipped_finger == res.skipped_joint == 0 and res.n_matched == 30
    assert (res.tip_lag, res.pit_lag) == (pytest.approx(0.25), pytest.approx(0.05))
    assert res.residual_rms == pytest.approx(0.0, abs=1e-12)


def test_half_cycles_and_sample_mask() -> None:
    j = joint_extrema(12)
    res = sync_extrema(Extrema(j.times + 0.1, j.values, j.kinds), j)
    hcs = half_cycles(res)
    assert len(hcs) == 11 and hcs == res.half_cycles()
    assert [h.direction for h in hcs[:2]] == ["falling", "rising"]  # joint starts at a tip
    for h in res.half_cycles("rising"):
        assert h.direction == "rising"
        assert h.finger[0] == pytest.approx(h.joint[0] + 0.1)
    t = np.linspace(0.0, 8.0, 801)
    m = res.mask(t, "rising")
    inside = np.zeros_like(m)
    for h in res.half_cycles("rising"):
        inside |= (t >= h.finger[0]) & (t <= h.finger[1])
    np.testing.assert_array_equal(m, inside)
    with pytest.raises(MappingError, match="direction"):
        HalfCycle("up", (0.0, 1.0), (0.0, 1.0))  # type: ignore[arg-type]


def test_end_to_end_from_glove_and_joint_signals() -> None:
    rng = np.random.default_rng(0)
    tj = np.arange(3600) / 120.0

    def knee(t: np.ndarray) -> np.ndarray:
        ph = 2 * np.pi * t / P
        return 0.6 + 0.45 * np.sin(ph) + 0.2 * np.sin(2 * ph + 0.8)

    tf = np.sort(np.arange(1800) / 60.0 + rng.normal(0, 5e-4, 1800))
    x = 0.1 + 0.5 * knee(tf - lag(tf)) + rng.uniform(-1, 1, tf.size) / 63
    x = np.round(x * 63) / 63
    sf = smooth_signal(tf, x, SmoothingSettings(mode="windowed"))
    sj = smooth_signal(tj, knee(tj))
    res = sync_extrema(find_extrema(tf, sf.x_smooth, period=sf.period),
                       find_extrema(tj, sj.x_smooth, period=sj.period), period=sj.period)
    assert res.skipped_finger == res.skipped_joint == 0 and res.n_matched >= 52
    err = res.t_joint - (res.t_finger - lag(res.t_finger))
    assert np.sqrt(np.mean(err**2)) < 1 / 60 and abs(np.mean(err)) < 1 / 120
    assert res.mean_lag == pytest.approx(np.mean(lag(res.t_finger)), abs=1 / 60)


@settings(max_examples=25, deadline=None)
@given(lag0=st.floats(0.05, 0.3), drift=st.floats(0.0, 0.06), n=st.integers(10, 40),
       drop=st.integers(2, 6))
def test_sync_property_recovers_knots(lag0: float, drift: float, n: int, drop: int) -> None:
    j = joint_extrema(n)
    tf = j.times + lag0 + drift * np.sin(j.times / 3.0)
    keep = np.ones(n, bool)
    keep[[drop, drop + 1]] = False  # one missed cycle, with >= 2 extrema after it (not a trim)
    res = sync_extrema(Extrema(tf[keep], j.values[keep], j.kinds[keep]), j, expected_lag=lag0)
    assert res.skipped_joint == 2 and res.n_matched == n - 2
    np.testing.assert_allclose(res.warp(tf[keep]), j.times[keep], atol=1e-9)


def test_sync_errors() -> None:
    j = joint_extrema(3)
    with pytest.raises(MappingError, match="half-cycles"):
        sync_extrema(Extrema(j.times + 0.1, j.values, j.kinds), j)  # 1 full cycle only
    j = joint_extrema(20)
    with pytest.raises(MappingError, match="half a period"):
        sync_extrema(Extrema(j.times + 100.0, j.values, j.kinds), j)  # no overlap at all
    with pytest.raises(MappingError, match=">= 2 extrema"):
        sync_extrema(Extrema(np.array([0.0]), np.array([1.0]), np.array([1])), j)


# --- topology -----------------------------------------------------------------------------------


def test_default_topology_is_the_papers_and_lookups_agree() -> None:
    topo = Topology.default()
    assert topo.forward["index"] == ("left_hip_flex", "left_knee", "right_shoulder_flex")
    assert topo.forward["middle"] == ("right_hip_flex", "right_knee", "left_shoulder_flex")
    assert len(topo) == 6 and topo.fingers == ("index", "middle")
    for finger, joint in topo:
        assert topo.finger_of(joint) == finger and joint in topo.joints_of(finger)
    assert sorted(topo.inverse) == sorted(topo.joints)
    assert sum(len(v) for v in topo.forward.values()) == len(topo.inverse)
    assert topo.joints_of("thumb") == ()


def test_topology_files_round_trip(tmp_path: Path) -> None:
    topo = Topology.default()
    pj = tmp_path / "t.json"
    pj.write_text(json.dumps(topo.to_dict()))
    assert Topology.from_file(pj).pairs == topo.pairs
    pt = tmp_path / "t.toml"
    pt.write_text('[fingers]\nring = ["left_elbow"]\nindex = ["left_knee", "right_knee"]\n')
    t2 = Topology.from_file(pt)
    assert t2.pairs == (("ring", "left_elbow"), ("index", "left_knee"), ("index", "right_knee"))
    assert Topology.from_dict(t2.to_dict()).inverse == t2.inverse


def test_topology_errors_list_valid_options(tmp_path: Path) -> None:
    with pytest.raises(MappingError, match="pinky") as e:
        Topology((("pinky", "left_knee"),))
    assert all(f in str(e.value) for f in FINGERS)
    with pytest.raises(MappingError, match="left_kne'") as e:
        Topology((("index", "left_kne"),))
    assert JOINT_NAMES[0] in str(e.value)
    with pytest.raises(MappingError, match="twice"):
        Topology((("index", "left_knee"), ("middle", "left_knee")))
    with pytest.raises(MappingError, match="fingers"):
        Topology.from_dict({"finger": {}})
    with pytest.raises(MappingError, match="list"):
        Topology.from_dict({"fingers": {"index": "left_knee"}})
    bad = tmp_path / "t.yaml"
    bad.write_text("x")
    with pytest.raises(MappingError, match=r"\.toml"):
        Topology.from_file(bad)
    broken = tmp_path / "t.json"
    broken.write_text("{")
    with pytest.raises(MappingError, match="not valid JSON"):
        Topology.from_file(broken)
    with pytest.raises(MappingError, match="cannot read"):
        Topology.from_file(tmp_path / "missing.toml")
    with pytest.raises(MappingError, match="driven joint"):
        Topology.default().finger_of("left_elbow")


def test_a_sync_result_prints_as_its_report(walk_capture) -> None:
    sync = walk_capture[1].sync["index"]
    text = repr(sync)
    assert text.startswith(f"SyncResult({sync.n_matched} matched extrema, score {sync.score:.2f}")
    assert len(text) < 200
