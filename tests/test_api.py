"""The top-level API: every name of ``simglove.API`` is the object its module defines, loaded on first
use (``import simglove`` imports neither MuJoCo nor SciPy)."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import simglove


@pytest.mark.parametrize("name", sorted(simglove.API))
def test_each_top_level_name_is_its_modules_object(name: str) -> None:
    assert getattr(simglove, name) is getattr(importlib.import_module(simglove.API[name]), name)
    assert name in simglove.__all__ and name in dir(simglove)


def test_unknown_names_are_attribute_errors() -> None:
    with pytest.raises(AttributeError, match="no attribute 'edti'"):
        simglove.edti  # noqa: B018
    assert not hasattr(simglove, "mujoco")


def test_import_simglove_is_cheap() -> None:
    code = ("import sys, simglove; heavy = [m for m in ('mujoco', 'scipy', 'numpy') if m in sys.modules]; "
            "print(','.join(heavy)); simglove.edit; print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["", "True"]


def test_the_python_calls_default_as_the_commands_do(tmp_path) -> None:
    """A balance controller plays without the assist unless one is asked for (as ``--balance`` alone);
    ``compare`` and kinematic ``play`` take ``seconds`` and measure both columns over the same frames."""
    import simglove as sg
    from simglove.sim.physical import default_assist

    assert default_assist(None, False) == "auto" and default_assist(None, True) == "off"
    assert default_assist(None, sg.SamplingConfig()) == "off" and default_assist("full", True) == "full"
    walk = sg.load_motion("builtin:walk?duration=3")
    base = sg.prepare_base(walk)
    rec = sg.play_physical(base.humanoid, base.trajectory, balance=True, seconds=0.5)  # the per-tick layer
    assert sg.physical_metrics(rec, base.trajectory, base.humanoid)["assist_force_rms_mg"] == 0.0
    cmp = sg.compare(walk, seconds=1.0)
    assert cmp.metrics["kinematic"]["duration_s"] == cmp.metrics["physical"]["duration_s"] == 1.0
    assert sg.play(walk, seconds=1.0).metrics["duration_s"] == 1.0  # kinematic, trimmed
    assert sg.render_recording(rec, tmp_path / "r.mp4", humanoid=base.humanoid, fps=10.0, width=160,
                               height=120, progress=False) == 6  # 0.5 s at 10 fps
    with pytest.raises(sg.SimgloveError, match="a Recording with the humanoid= it was played on"):
        sg.render_recording(rec, tmp_path / "s.mp4")


def test_the_pipeline_names_a_wrong_argument_by_what_it_needs(walk_capture) -> None:
    import simglove as sg

    base, cap = walk_capture
    perf = sg.synthesize_take("zigzag", duration_s=2.0)
    assert sg.edit(base, cap.mapping, perf).motion.n_frames > 60  # a HandPerformance gives its take
    with pytest.raises(sg.SimgloveError, match=r"edit needs a GloveTake .* got Mapping"):
        sg.edit(base, perf.take, cap.mapping)
    with pytest.raises(sg.SimgloveError, match=r"needs a Base \(prepare_base\(motion\)\) first, got Motion"):
        sg.edit(base.motion, cap.mapping, perf.take)
    with pytest.raises(sg.SimgloveError, match="capture_stage needs a GloveTake"):
        sg.capture_stage(base, cap.mapping)


def test_a_playback_renders_and_exports_itself(tmp_path) -> None:
    import simglove as sg

    pb = sg.play(sg.load_motion("builtin:walk?duration=1"))
    assert pb.render(tmp_path / "k.mp4", fps=10.0, width=160, height=120, progress=False) == 11
    pb.export_bvh(tmp_path / "k.bvh")
    back = sg.read_bvh(tmp_path / "k.bvh").motion
    assert back.n_frames == pb.recording.n_frames and back.fps == pytest.approx(pb.recording.fps)
