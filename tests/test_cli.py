"""The command line: exit codes, outputs, messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simglove.cli import main
from simglove.motion.bvh import read_bvh


def test_play_kinematic_writes_metrics_and_bvh(tmp_path, capsys) -> None:
    metrics = tmp_path / "m.json"
    bvh = tmp_path / "out.bvh"
    rc = main(["play", "--motion", "builtin:walk", "--seconds", "1.5", "--metrics", str(metrics),
               "--out", str(bvh)])
    assert rc == 0
    m = json.loads(metrics.read_text())
    assert m["mode"] == "kinematic" and m["duration_s"] == pytest.approx(1.5)
    assert m["foot_skate_mm_per_frame"] < 5.0
    back = read_bvh(bvh).motion
    assert back.n_frames == 91 and back.fps == pytest.approx(60.0)
    assert "LeftUpLeg" in back.skeleton.names
    assert "foot skate" in capsys.readouterr().out


def test_play_cmu_clip(cmu_clip, tmp_path) -> None:
    """A shared CMU clip plays kinematically for the seconds asked, its metrics file saying so, with
    the retargeted feet on the floor (measured: retarget error 1.9-4.8 mm mean, penetration 3-4 mm)."""
    import json

    out = tmp_path / "m.json"
    assert main(["play", "--motion", str(cmu_clip), "--seconds", "0.5", "--metrics", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["mode"] == "kinematic"
    assert m["duration_s"] == pytest.approx(0.5, abs=1.0 / 60.0)
    assert m["retarget_error_mean_mm"] < 10.0 and m["penetration_max_mm"] < 10.0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["play", "--motion", "/nonexistent.bvh"], "nonexistent"),
        (["play", "--motion", "builtin:run"], "builtin:walk"),
        (["play", "--motion", "builtin:walk?speed=fast"], "not a number"),
        (["play", "--motion", "builtin:walk", "--seconds", "-1"], "positive"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, needle, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("simglove: error:") and needle in err and "\n" not in err


def test_broken_bvh_is_a_clean_error(tmp_path, capsys) -> None:
    p = tmp_path / "broken.bvh"
    p.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    assert main(["play", "--motion", str(p)]) == 2
    assert "broken.bvh" in capsys.readouterr().err


def test_help_is_friendly(capsys) -> None:
    assert main(["--help"]) == 0  # main returns argparse's exit code (it does not raise SystemExit)
    out = capsys.readouterr().out
    assert "demo" in out and "play" in out
    assert main([]) == 2


def test_cmu_reference_tpose_is_dropped(cmu_clip) -> None:
    from simglove.motion.gait import builtin_walk
    from simglove.playback import drop_reference_frame, load_motion

    raw = read_bvh(cmu_clip).motion
    m = load_motion(str(cmu_clip))
    assert m.n_frames == raw.n_frames - 1
    assert np.allclose(m.rotations, raw.rotations[1:], atol=1e-12)
    walk = builtin_walk(duration=2.0)
    assert drop_reference_frame(walk).n_frames == walk.n_frames  # a motion that starts moving keeps frame 0


def test_play_physical_with_balance(tmp_path) -> None:
    """``--balance`` alone turns the assist off: the body stands on its own, no newton of help."""
    metrics = tmp_path / "p.json"
    assert main(["play", "--motion", "builtin:walk", "--mode", "physical", "--balance",
                 "--seconds", "2", "--metrics", str(metrics)]) == 0
    m = json.loads(metrics.read_text())
    assert m["mode"] == "physical" and m["assist_force_rms_mg"] == 0.0 and m["fell"] is False


def test_assist_follows_balance_unless_given(capsys) -> None:
    from simglove.cli import _assist_of

    assert _assist_of(None, None) == "auto" and _assist_of("sampling", None) == "off"
    assert _assist_of(None, "full") == "full" and _assist_of("wrench", "off") == "off"
    assert capsys.readouterr().err == ""
    assert _assist_of("sampling", "auto") == "auto"  # given: kept, with a warning that it still helps
    assert "the assist still holds the body up" in capsys.readouterr().err


def test_play_physical_says_when_the_humanoid_falls(capsys) -> None:
    """With the assist off and no balance controller the walk falls (at 1.38 s): the command says so,
    when, why and what keeps it up; with the assist it stands and says nothing of a fall."""
    args = ["play", "--motion", "builtin:walk", "--mode", "physical", "--seconds", "3"]
    assert main([*args, "--assist", "off"]) == 0
    out = capsys.readouterr().out
    assert "FELL at 1." in out and "(pelvis height)" in out and "--balance keeps it up" in out
    assert main(args) == 0
    assert "FELL" not in capsys.readouterr().out


def test_play_physical_balance_modes(tmp_path, capsys) -> None:
    from simglove.cli import _BALANCE_MODES
    from simglove.sim.balance import BALANCE_MODES

    assert ("sampling", *BALANCE_MODES) == _BALANCE_MODES
    metrics = tmp_path / "w.json"
    assert main(["play", "--motion", "builtin:walk", "--mode", "physical", "--assist", "off", "--balance",
                 "wrench", "--seconds", "1", "--metrics", str(metrics)]) == 0
    assert json.loads(metrics.read_text())["fell"] is False
    assert main(["play", "--motion", "builtin:walk", "--mode", "physical", "--balance", "qp"]) == 2
    assert "simbicon" in capsys.readouterr().err
    assert main(["play", "--motion", "builtin:walk", "--mode", "physical", "--assist", "off", "--balance",
                 "simbicon", "--seconds", "1"]) == 0
