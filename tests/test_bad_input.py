"""The library's public boundaries refuse bad input by name (a review's probes of the Python API): a
frame time passed as a rate, a zero quaternion, a NaN in a series, a pause in a take, absurd sizes, an
output that cannot be written. Each case is checked by its message."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from simglove.body.retarget import QposTrajectory
from simglove.errors import MappingError, OutputError, ValidationError, check_fps
from simglove.glove.take import save_take
from simglove.motion.gait import builtin_walk
from simglove.pipeline import edit, glove_take, loop_trajectory, lowpass, prepare_base
from simglove.sim.sampling_config import UPPER_BOUNDS, SamplingConfig


@pytest.fixture(scope="module")
def walk():
    return prepare_base(builtin_walk(duration=3.0))


@pytest.mark.parametrize(("fps", "message"), [
    (1 / 60, r"from 1 to 1e\+06 Hz, got 0\.01666.*a frame time of 60 s: was the frame time passed"),
    (0.0, "from 1 to 1e"), (float("nan"), "got nan"), (-60.0, "got -60"), (2e6, "got 2000000"),
    ("abc", "must be a number"), (None, "must be a number"),
])
def test_frame_rates_outside_a_real_range_are_refused(fps, message: str) -> None:
    for make in (lambda: check_fps(fps), lambda: replace(builtin_walk(duration=1.0), fps=fps),
                 lambda: QposTrajectory(np.zeros((3, 35)), fps)):
        with pytest.raises(ValidationError, match=message):
            make()
    assert check_fps(120.0) == 120.0 and check_fps(np.float32(60)) == 60.0


def test_a_trajectory_needs_frames_of_coordinates() -> None:
    with pytest.raises(ValidationError, match=r"qpos must be \(T, nq\), got shape \(35,\)"):
        QposTrajectory(np.zeros(35), 60.0)


def test_physical_playback_refuses_a_zero_root_quaternion(walk) -> None:
    from simglove.sim.physical import play_physical

    q = walk.trajectory.qpos.copy()
    q[40:, 3:7] = 0.0
    with pytest.raises(ValidationError, match="reference frame 40 has a zero root quaternion"):
        play_physical(walk.humanoid, replace(walk.trajectory, qpos=q))


def test_lowpass_refuses_nan_and_bad_rates() -> None:
    x = np.sin(np.linspace(0, 6, 200))[:, None]
    assert np.allclose(lowpass(list(x[:, 0]), 60.0, 6.0), lowpass(x, 60.0, 6.0)[:, 0])  # a list too
    y = x.copy()
    y[57] = np.nan
    with pytest.raises(ValidationError, match="NaN/inf \\(first at frame 57\\)"):
        lowpass(y, 60.0, 6.0)
    for fps in (0.0, -60.0, float("nan"), float("inf")):
        with pytest.raises(ValidationError, match="low-pass sampling rate must be a frame rate"):
            lowpass(x, fps, 6.0)
    with pytest.raises(ValidationError, match="cut-off must be a finite number > 0 Hz, got inf"):
        lowpass(x, 60.0, float("inf"))
    with pytest.raises(ValidationError, match="got a single number"):
        lowpass(np.float64(1.0), 60.0, 6.0)


@pytest.mark.parametrize("seconds", [float("nan"), float("inf"), -1.0, 0.0, 1e9, True, "5"])
def test_loop_seconds_must_be_a_real_length(walk, seconds) -> None:
    with pytest.raises(ValidationError, match=r"loop_seconds must be a number of seconds in \(0, 3600\]"):
        loop_trajectory(walk.humanoid, walk.trajectory, seconds)


def test_edit_refuses_a_bad_length_and_joins_a_pause_in_the_take(walk_capture) -> None:
    """A take that pauses (the glove sent nothing for 30 s) used to be edited with 28 s of invented,
    nearly still motion; the pause is closed, as the live path does, with a warning."""
    base, cap = walk_capture
    take = glove_take("virtual:zigzag", duration_s=4.0)
    for seconds in (float("nan"), 0.0, -1.0):
        message = f"seconds must be a positive number of seconds, got {seconds}$"
        with pytest.raises(MappingError, match=message):
            edit(base, cap.mapping, take, seconds=seconds)
    t = np.array(take.t)
    t[120:] += 30.0  # the glove stopped sending for 30 s (an unplug and a reconnect)
    paused = replace(take, t=t)
    with pytest.warns(UserWarning, match=r"the take pauses \(30 s at t = 1\.98 s: the glove sent nothing"):
        joined = edit(base, cap.mapping, paused)
    whole = edit(base, cap.mapping, take)
    assert joined.trajectory.n_frames == whole.trajectory.n_frames  # 4 s of motion, not 34
    assert np.allclose(joined.performance.poses, whole.performance.poses, atol=1e-9)  # the same frames
    assert edit(base, cap.mapping, paused, seconds=1.9).trajectory.n_frames < 120  # the part before it


@pytest.mark.parametrize("name", sorted(UPPER_BOUNDS))
def test_sampling_sizes_are_bounded(name: str) -> None:
    most = UPPER_BOUNDS[name]
    big = type(getattr(SamplingConfig(), name))(most * 10)
    with pytest.raises(ValidationError, match=f"SamplingConfig {name} must be at most {most:g}"):
        SamplingConfig(**{name: big})
    assert getattr(SamplingConfig(**{name: type(big)(most)}), name) == most  # the bound itself is allowed


def test_a_take_that_cannot_be_written_is_an_output_error(tmp_path) -> None:
    take = glove_take("virtual:zigzag", duration_s=1.0)
    with pytest.raises(OutputError, match="it is a folder"):
        save_take(take, tmp_path)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputError, match=r"cannot write .*afile/x\.npz"):
        save_take(take, tmp_path / "afile" / "x.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing left behind


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"end_site_offsets": [[0, 0], [1, 1], [1, 1]]},
     r"end_site_offsets must have shape \(E, 3\), got \(3, 2\)"),
    ({"parents": [-1, 0.5]}, "parents must be whole joint indices"),
    ({"names": "ab"}, "names must be a sequence of joint names"),
    ({"names": ("a", 7)}, "names must be a sequence of joint names"),
])
def test_a_skeleton_is_not_reshaped_or_rounded_into_another(kwargs: dict, message: str) -> None:
    """Wrong input used to be reshaped (3 x 2 end-site offsets read as 2 x 3), rounded (a parent 0.5
    became 0) or split (the names "ab" read as two joints)."""
    from simglove.motion.skeleton import Skeleton

    good = {"names": ("a", "b"), "parents": [-1, 0], "offsets": [[0, 0, 0], [0, 0, 1]],
            "channels": (("Xrotation", "Yrotation", "Zrotation"),) * 2}
    ok = Skeleton(**good, end_site_parents=[1], end_site_offsets=[[0, 0, 0.1]])
    assert ok.end_site_offsets.shape == (1, 3) and ok.parents.tolist() == [-1, 0]
    with pytest.raises(ValidationError, match=message):
        Skeleton(**{**good, "end_site_parents": [0, 1, 1], **kwargs})


def test_playback_options_that_would_be_ignored_are_refused(walk) -> None:
    from simglove.playback import play, trim
    from simglove.sim.physical import play_physical

    clip = builtin_walk(duration=1.0)
    with pytest.raises(ValidationError, match=r"physics options \(assist\) are for mode='physical'"):
        play(clip, assist="bogus")
    for seconds in ("abc", float("nan"), -1.0, True):
        with pytest.raises(ValidationError, match="must be a positive number of seconds"):
            trim(clip, seconds)
    for push in ((0.1, 0.1, 5.0), (0.1, -0.2, (1.0, 0, 0)), (float("nan"), 0.1, (1.0, 0, 0)), "push"):
        with pytest.raises(ValidationError, match=r"push must be \(start s >= 0, duration s > 0"):
            play_physical(walk.humanoid, walk.trajectory, push=push)
    with pytest.raises(ValidationError, match="swing_clearance must be True, False or a SwingClearance"):
        play_physical(walk.humanoid, walk.trajectory, swing_clearance="x")


def test_a_folder_is_named_as_a_folder_not_a_missing_file(tmp_path) -> None:
    from simglove.errors import ScenarioError, TakeFormatError
    from simglove.hand.scenario import load_scenario

    with pytest.raises(TakeFormatError, match="a folder, not a take file"):
        glove_take(str(tmp_path))
    with pytest.raises(ScenarioError, match="is a folder"):
        load_scenario(str(tmp_path) + "/")


def test_bad_argument_types_are_named_not_type_errors(tmp_path) -> None:
    from simglove.glove.take import load_take, take_to_csv
    from simglove.hand.synth import synthesize_take

    take = glove_take("virtual:zigzag", duration_s=1.0)
    with pytest.raises(ValidationError, match="seconds must be a positive number, got None"):
        take.first_seconds(None)
    with pytest.raises(ValidationError, match="seed must be a whole number or None, got 'x'"):
        synthesize_take("zigzag", seed="x", duration_s=1.0)
    path = take_to_csv(take, tmp_path / "t.csv")
    lines = path.read_text().splitlines()
    import json

    meta = json.loads(lines[0][2:])
    del meta["rate_hz"], meta["calibration"]
    path.write_text("\n".join([f"# {json.dumps(meta)}", *lines[1:]]) + "\n")
    from simglove.errors import TakeFormatError

    with pytest.raises(TakeFormatError, match="the metadata line lacks rate_hz and calibration"):
        load_take(path)


def test_a_source_failing_with_an_os_error_ends_the_recording_with_its_frames_kept(tmp_path) -> None:
    from simglove.glove.file import FileSource
    from simglove.glove.recorder import record

    take = glove_take("virtual:zigzag", duration_s=1.0)
    src_path = save_take(take, tmp_path / "src.npz")

    class Failing(FileSource):
        n = 0

        def read(self, timeout=None):
            self.n += 1
            if self.n > 20:
                raise OSError(5, "Input/output error")
            return super().read(timeout)

    res = record(Failing(src_path), tmp_path / "out.npz", flush_s=0.0)
    assert res.stopped_by == "unplug" and "Input/output error" in res.error and res.take.n_frames == 20


def test_a_stretch_of_a_take_gets_its_own_rate_where_the_takes_does_not_fit() -> None:
    """A recording's rate is measured over the whole take: its first second at 30 Hz of a take at
    60 Hz overall gets the stretch's 30 Hz (it was refused as contradicting its frames)."""
    take = glove_take("virtual:zigzag", duration_s=4.0)  # 60 Hz
    t = np.concatenate([np.arange(30) / 30.0, 1.0 + np.arange(1, take.n_frames - 29) / 60.0])
    mixed = replace(take, t=t)
    assert mixed.rate_hz == 60.0 and mixed.first_seconds(0.99).rate_hz == pytest.approx(30.0)
    assert mixed.first_seconds(3.0).rate_hz == 60.0 and mixed.head(5).n_frames == 5


def test_the_cli_shows_library_warnings_as_warning_lines(tmp_path, walk_capture, capsys) -> None:
    from simglove.cli import main
    from simglove.mapping.model import save_mapping

    cap = walk_capture[1]
    take = glove_take("virtual:zigzag", duration_s=4.0)
    t = np.array(take.t)
    t[120:] += 2.0
    save_take(replace(take, t=t), tmp_path / "paused.npz")
    save_mapping(cap.mapping, tmp_path / "m.json")
    assert main(["perform", "--mapping", str(tmp_path / "m.json"), "--glove", str(tmp_path / "paused.npz"),
                 "--motion", "builtin:walk?duration=20", "--out", str(tmp_path / "e.bvh")]) == 0
    err = capsys.readouterr().err
    assert "\nwarning: the take pauses (2.02 s at t = 1.98 s" in "\n" + err and "UserWarning" not in err


def test_small_type_holes_are_named() -> None:
    from simglove.motion.skeleton import Skeleton

    with pytest.raises(ValidationError, match="must be a number"):
        check_fps(True)
    for names in (None, 5):
        with pytest.raises(ValidationError, match="names must be a sequence of joint names"):
            Skeleton(names, [-1], [[0, 0, 0]], ((),))
    for cut in ("6", None):
        with pytest.raises(ValidationError, match="cut-off must be a finite number > 0 Hz"):
            lowpass(np.zeros((50, 2)), 60.0, cut)


def test_the_recorder_refuses_frames_numpy_would_spread_and_blames_a_full_disk_on_it(tmp_path) -> None:
    from simglove.glove.file import FileSource
    from simglove.glove.recorder import JournalWriter, record
    from simglove.glove.source import GloveFrame

    take = glove_take("virtual:zigzag", duration_s=1.0)
    src = save_take(take, tmp_path / "src.npz")
    w = JournalWriter(tmp_path / "j.partial", {"rate_hz": 60.0}, flush_s=0.0)
    one = GloveFrame(0.0, np.zeros(1, np.int32), np.array([0.5]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                     True, 0)
    w.append(one)
    w.close()
    assert w.n_frames == 0 and w.n_malformed == 1 and "flex has shape (1,), not (5,)" in w.last_malformed

    class FullDisk(JournalWriter):
        def flush(self, fsync: bool = False) -> None:
            if self._buf:
                raise OSError(28, "No space left on device")

    import simglove.glove.recorder as rec

    real, rec.JournalWriter = rec.JournalWriter, FullDisk
    try:
        with pytest.raises(OutputError, match=r"cannot write the journal .*No space left on device.*recover"):
            record(FileSource(src), tmp_path / "out.npz", flush_s=0.0)
    finally:
        rec.JournalWriter = real


def test_a_mapping_that_cannot_be_written_is_an_output_error(tmp_path, walk_capture) -> None:
    from simglove.mapping.model import load_mapping, save_mapping

    mapping = walk_capture[1].mapping
    with pytest.raises(OutputError, match="it is a folder"):
        save_mapping(mapping, tmp_path)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputError, match=r"cannot write .*afile/m\.json"):
        save_mapping(mapping, tmp_path / "afile" / "m.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # no .tmp left behind
    path = save_mapping(mapping, tmp_path / "m.json")
    from simglove.files import _umask

    assert load_mapping(path).to_dict() == mapping.to_dict()
    assert path.stat().st_mode & 0o777 == 0o666 & ~_umask()  # the umask's, not mkstemp's 0600
