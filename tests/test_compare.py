"""Kinematic vs physical comparison: metrics of both with the same definitions, report, figures,
side-by-side video, the CLI, and the probe motions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simglove.cli import main
from simglove.errors import ValidationError
from simglove.motion.probes import load_any, probe_motion
from simglove.sim.compare import compare, metrics_table, render_side_by_side, write_report


@pytest.fixture(scope="module")
def walk_cmp():
    return compare(probe_motion("walk", duration=2.5), assist="auto")


def test_both_columns_share_the_definitions(walk_cmp) -> None:
    mk, mp = walk_cmp.metrics["kinematic"], walk_cmp.metrics["physical"]
    common = ("foot_skate_mm_per_frame", "foot_skate_touch_mm_per_frame", "skate_ratio",
              "penetration_max_mm", "float_mean_mm", "flight_phases", "flight_time_mean_ms",
              "jitter_rad_per_s2", "lean_in_turn_deg", "lean_expected_deg", "duration_s")
    for key in common:
        assert key in mk and key in mp, key
    assert mk["mode"] == "kinematic" and mp["mode"] == "physical"
    assert mk["root_residual_rms_mg"] > 0.1  # the built-in walk is kinematically clean, dynamically not
    assert mp["assist_mode"] == "auto" and not mp["fell"]
    assert mp["penetration_max_mm"] <= 6.0 and mp["foot_skate_touch_mm_per_frame"] <= 2.0
    table = metrics_table(walk_cmp.metrics)
    assert "| metric | kinematic | physical |" in table
    assert "assist force RMS (m·g)" in table and "inverse-dynamics root residual RMS (m·g)" in table


def test_report_figures_and_side_by_side_video(walk_cmp, tmp_path) -> None:
    from simglove.plots import comparison_figures
    from simglove.render import read_video

    figs = comparison_figures(walk_cmp, tmp_path / "fig")
    assert [f.name for f in figs] == ["compare-feet.png", "compare-lean.png", "compare-assist.png"]
    assert all(f.stat().st_size > 10_000 for f in figs)
    short = compare(probe_motion("walk", duration=1.0), assist="full")
    video = tmp_path / "sbs.mp4"
    n = render_side_by_side(short, video, fps=10.0, width=160, height=120)
    frames, fps = read_video(video)
    assert n == 11 and frames.shape == (11, 120, 320, 3) and fps == pytest.approx(10.0)
    assert frames[:, :, :160].mean() > 20 and frames[:, :, 160:].mean() > 20  # both halves drawn
    rep = write_report(walk_cmp, tmp_path / "report.md", video=str(video), figures=figs)
    text = rep.read_text()
    assert "assist was active in" in text and "sbs.mp4" in text and "fig/compare-feet.png" in text


def test_cli_compare_writes_metrics_report_and_bvh(tmp_path, capsys) -> None:
    out = tmp_path / "m.json"
    rc = main(["compare", "--motion", "probe:hop?duration=2", "--metrics", str(out), "--report",
               str(tmp_path / "hop.md"), "--out", str(tmp_path / "hop.bvh"), "--quiet"])
    assert rc == 0
    data = json.loads(out.read_text())
    assert set(data) == {"kinematic", "physical"}
    assert data["kinematic"]["flight_phases"] >= 2
    assert data["physical"]["flight_phases"] >= 1 and data["physical"]["flight_time_max_ms"] >= 80.0
    assert (tmp_path / "hop.md").is_file() and (tmp_path / "hop-assist.png").is_file()
    assert (tmp_path / "hop.bvh").read_text().startswith("HIERARCHY")
    text = capsys.readouterr().out
    assert "assist auto: active" in text and "root residual" in text


def test_cli_play_physical_reports_assist(tmp_path) -> None:
    out = tmp_path / "m.json"
    assert main(["play", "--motion", "builtin:walk", "--mode", "physical", "--assist", "full",
                 "--seconds", "1.5", "--metrics", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["mode"] == "physical" and m["assist_active_share"] == 1.0
    assert m["assist_force_rms_mg"] > 0 and "tracking_rms_deg" in m and "real_time_factor" in m


def test_cli_compare_bad_input_is_one_line(capsys) -> None:
    assert main(["compare", "--motion", "probe:moonwalk"]) == 2
    err = capsys.readouterr().err
    assert "probe motion" in err and "hop" in err and err.count("\n") == 1


def test_probe_motions() -> None:
    from simglove.body import retarget_motion
    from simglove.lean import lean_metrics
    from simglove.metrics import foot_metrics
    from simglove.sim.kinematic import play_kinematic

    hop = probe_motion("hop", duration=2.0)
    h, ref = retarget_motion(hop)
    fm = foot_metrics(play_kinematic(h, ref).feet, ref.fps)
    assert fm["flight_phases"] >= 3 and fm["flight_time_min_ms"] >= 120.0
    run = probe_motion("run", duration=2.0)
    h, ref = retarget_motion(run)
    fm = foot_metrics(play_kinematic(h, ref).feet, ref.fps)
    assert fm["flight_phases"] >= 4 and fm["flight_time_mean_ms"] >= 100.0
    assert run.root_pos[-1, 0] / run.duration == pytest.approx(2.2, rel=0.01)
    turn = probe_motion("turn", duration=4.0, radius=3.0)
    h, ref = retarget_motion(turn)
    kin = play_kinematic(h, ref)
    lm = lean_metrics(kin.com, kin.feet, kin.fps)
    assert lm["turn_share"] > 0.4 and lm["lean_expected_deg"] == pytest.approx(
        np.degrees(np.arctan(1.3**2 / (9.81 * 3.0))), rel=0.25)
    assert abs(lm["lean_in_turn_deg"]) < 1.0  # bending the path does not lean the body
    zig = probe_motion("zigzag", duration=6.0)
    yaw = np.unwrap(2 * np.arctan2(zig.rotations[:, 0, 3], zig.rotations[:, 0, 0]))
    assert yaw.max() > 0.2 and yaw[-1] == pytest.approx(yaw[0], abs=0.3)  # turns left, then back


def test_load_any() -> None:
    m = load_any("probe:walk?duration=3", seconds=1.0)
    assert m.duration == pytest.approx(1.0)
    assert load_any("builtin:walk", seconds=2.0).duration == pytest.approx(2.0)
    with pytest.raises(ValidationError, match="parameter"):
        load_any("probe:hop?height=tall")
    with pytest.raises(ValidationError, match="probe:hop parameter"):
        load_any("probe:hop?colour=1")


def test_cmu_clip_tracks_without_glove(cmu_clip) -> None:
    from simglove.motion.bvh import read_bvh

    cmp = compare(read_bvh(cmu_clip).motion.slice(1), assist="auto")
    mp = cmp.metrics["physical"]
    assert not mp["fell"]
    assert mp["tracking_rms_deg"] < 8.0 and mp["penetration_max_mm"] <= 6.0
    assert mp["foot_skate_touch_mm_per_frame"] <= 2.5
