"""Video: frames decode, are not blank, and show the humanoid moving."""

from __future__ import annotations

import numpy as np
import pytest

from simglove.errors import RenderError
from simglove.motion.gait import builtin_walk
from simglove.playback import play, render_recording
from simglove.render import VideoWriter, read_video


def test_walk_video_decodes_and_moves(tmp_path) -> None:
    pb = play(builtin_walk(duration=1.0), mode="kinematic")
    path = tmp_path / "walk.mp4"
    n = render_recording(pb, path, width=320, height=240, progress=False, label="test")
    frames, fps = read_video(path)
    assert fps == pytest.approx(30.0)
    assert frames.shape == (n, 240, 320, 3) and n == 31
    assert frames.std() > 10  # not blank
    # The humanoid moves: consecutive frames differ somewhere beyond codec noise.
    assert np.abs(frames[0].astype(int) - frames[15].astype(int)).max() > 50


def test_writer_rejects_bad_frames(tmp_path) -> None:
    with pytest.raises(RenderError, match="even"), VideoWriter(tmp_path / "x.mp4") as vw:
        vw.write(np.zeros((11, 10, 3), np.uint8))
    with pytest.raises(RenderError, match="no frames"), VideoWriter(tmp_path / "y.mp4"):
        pass
