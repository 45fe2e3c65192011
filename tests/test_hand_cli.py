"""``simglove hand``: writes a take, renders a video that decodes, reports bad input in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simglove.cli import main
from simglove.glove.take import load_take
from simglove.hand import render_performance, synthesize_take
from simglove.render import read_video


def test_hand_writes_a_take_and_a_video(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, video = tmp_path / "take.npz", tmp_path / "hand.mp4"
    rc = main(["hand", "--scenario", "hop", "--duration", "1.5", "--seed", "3",
               "--out", str(out), "--render", str(video)])
    assert rc == 0
    take = load_take(out)
    assert take.device == "virtual:hop" and take.n_frames == 90
    frames, fps = read_video(video)
    assert fps == 30.0 and frames.shape[1:] == (480, 640, 3) and len(frames) >= 40
    assert frames.std() > 10  # a picture, not a blank
    assert "hop (perform, seed 3)" in capsys.readouterr().out


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hand", "--scenario", "moonwalk", "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "walk" in err[0]
    assert main(["hand", "--scenario", "walk", "--motion", "clip.bvh",
                 "--out", str(tmp_path / "x.npz")]) == 2
    assert "clip.bvh" in capsys.readouterr().err


def test_mimic_a_real_clip(tmp_path: Path, cmu_clip: Path) -> None:
    out = tmp_path / "m.npz"
    assert main(["hand", "--scenario", "mimic-walk", "--motion", str(cmu_clip), "--out", str(out)]) == 0
    take = load_take(out)
    assert "mode=mimic" in take.source
    assert 2.0 < take.duration < 2.7  # the clip's length: the CMU walks are 2.3 and 2.6 s


def test_mimic_the_builtin_walk(tmp_path: Path) -> None:
    out = tmp_path / "w.npz"
    assert main(["hand", "--scenario", "walk", "--motion", "builtin:walk", "--duration", "3",
                 "--out", str(out)]) == 0
    take = load_take(out)
    assert "mode=mimic" in take.source and take.duration == pytest.approx(3.0, abs=0.05)


def test_render_needs_states(tmp_path: Path) -> None:
    from simglove.errors import RenderError

    p = synthesize_take("walk", duration_s=1.0)
    with pytest.raises(RenderError, match="record_states"):
        render_performance(p, tmp_path / "x.mp4")
    q = synthesize_take("walk", duration_s=1.0, record_states=True)
    assert q.qpos is not None and q.qpos.shape[0] == q.t.shape[0]
    assert np.isfinite(q.qpos).all()
