"""The capture and perform commands end to end: a mapping file, an edited BVH, the low-pass switch."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simglove.cli import main
from simglove.motion.bvh import read_bvh


@pytest.fixture(scope="module")
def mapping_file(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("cap") / "mapping.json"
    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk",
                 "--out", str(out)]) == 0
    assert "curves" in json.loads(out.read_text())
    return str(out)


def _knee_steps(path) -> float:
    """Largest frame-to-frame rotation (deg) of either knee joint in a BVH file."""
    m = read_bvh(path).motion
    knees = [m.skeleton.names.index(n) for n in ("LeftLeg", "RightLeg")]
    q = m.rotations[:, knees]  # (T, 2, 4) unit quaternions
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=-1)).clip(0.0, 1.0)
    return float(np.degrees(2 * np.arccos(dots)).max())


def test_perform_writes_an_edited_bvh_and_smooths_it_by_default(mapping_file, tmp_path, capsys) -> None:
    smooth, raw = tmp_path / "hop.bvh", tmp_path / "hop_raw.bvh"
    # --hops off: the hop fit re-solves the stance legs of both alike, and the low-pass is under test here
    args = ["perform", "--mapping", mapping_file, "--glove", "virtual:hop", "--seconds", "4", "--hops", "off"]
    assert main([*args, "--out", str(smooth)]) == 0
    assert "us per frame (p50/p99)" in capsys.readouterr().out
    assert main([*args, "--out", str(raw), "--smooth-hz", "0"]) == 0
    m = read_bvh(smooth).motion
    assert m.fps == pytest.approx(60.0) and m.n_frames == pytest.approx(4 * 60, abs=30)
    assert _knee_steps(smooth) < _knee_steps(raw)
    capsys.readouterr()
    high = tmp_path / "hop_high.bvh"  # a cut-off past 30 Hz smooths nothing, and says so
    assert main([*args, "--out", str(high), "--smooth-hz", "1000"]) == 0
    assert "reaches the take's Nyquist frequency (30 Hz" in capsys.readouterr().err
    assert high.read_text() == raw.read_text()


def test_perform_rejects_a_bad_cut_off_and_a_too_short_take(mapping_file, tmp_path, capsys) -> None:
    args = ["perform", "--mapping", mapping_file, "--glove", "virtual:hop", "--out", str(tmp_path / "x.bvh")]
    assert main([*args, "--seconds", "2", "--smooth-hz", "-1"]) == 2
    assert "cut-off" in capsys.readouterr().err
    assert main([*args, "--seconds", "0.1"]) == 2
    assert "must be >= 1 s in perform mode" in capsys.readouterr().err  # the virtual hand's own floor
    from simglove.glove.take import save_take
    from simglove.hand import synthesize_take

    short = synthesize_take("hop", duration_s=1.0).take.first_seconds(0.1)  # a file take of 7 frames
    path = save_take(short, tmp_path / "short.npz")
    out = tmp_path / "short.bvh"
    assert main(["perform", "--mapping", mapping_file, "--glove", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "too short to edit" in err and f"got {short.n_frames}" in err
    assert not out.exists()


def test_perform_help_names_the_low_pass(capsys) -> None:
    assert main(["perform", "--help"]) == 0
    assert "--smooth-hz" in capsys.readouterr().out


def test_capture_keeps_or_leaves_out_the_data_residual(mapping_file, tmp_path, capsys) -> None:
    from pathlib import Path

    rows = json.loads(Path(mapping_file).read_text())["data_residual"]["fingers"]
    assert set(rows) == {"index", "middle"} and all(len(r["rows"]) > 500 for r in rows.values())
    out = tmp_path / "plain.json"
    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk", "--out", str(out),
                 "--no-data-residual"]) == 0
    assert "data residual" not in capsys.readouterr().out
    assert "data_residual" not in json.loads(out.read_text())


@pytest.mark.parametrize(("flag", "scenario", "default"),
                         [("--hops", "hop", "auto"), ("--runs", "run", "off")])
def test_perform_rebuilds_hops_and_runs_as_told(mapping_file, tmp_path, capsys, flag: str, scenario: str,
                                                default: str) -> None:
    """``--hops auto`` (the default) rebuilds the virtual hop as ``on`` does, ``--runs auto`` the virtual
    run (by default runs stay foot-locked); ``off`` keeps the mapping's foot-locked legs (the root
    differs); a value that is not a choice names the valid ones."""
    out = {k: tmp_path / f"{scenario}_{k}.bvh" for k in ("default", "auto", "on", "off")}
    base = ["perform", "--mapping", mapping_file, "--glove", f"virtual:{scenario}", "--seconds", "4"]
    for k, path in out.items():
        assert main([*base, "--out", str(path), *([] if k == "default" else [flag, k])]) == 0
    motion = {k: read_bvh(p).motion for k, p in out.items()}
    assert np.array_equal(motion["auto"].root_pos, motion["on"].root_pos)
    assert not np.allclose(motion["on"].root_pos, motion["off"].root_pos)
    assert np.array_equal(motion["default"].root_pos, motion[default].root_pos)
    assert main([*base, "--out", str(out["on"]), flag, "sometimes"]) == 2
    assert "auto" in capsys.readouterr().err


def test_capture_warns_when_the_take_does_not_mimic_the_motion(tmp_path, capsys) -> None:
    """A hop performed against the walk syncs badly (score 0.15-0.3): the capture says so on stderr and
    still writes the mapping; the mimic syncs well and gets no warning."""
    from simglove.mapping.sync import SYNC_SCORE_MIN

    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:hop",
                 "--out", str(tmp_path / "bad.json")]) == 0
    cap = capsys.readouterr()
    assert f"< {SYNC_SCORE_MIN}: the take does not follow the base motion's cycles" in cap.err
    assert (tmp_path / "bad.json").exists()
    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk",
                 "--out", str(tmp_path / "good.json")]) == 0
    assert "warning" not in capsys.readouterr().err
