"""Bad input and failing gloves on the command line: nothing received is lost, every failure is one
clear error line (found by a review of the CLI; each test fails on the code before its fix)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simglove.cli import main
from simglove.errors import DeviceError, RenderError, TakeFormatError
from simglove.glove.file import FileSource
from simglove.glove.source import register_source
from simglove.glove.take import GloveTake, load_take, save_take
from simglove.hand import synthesize_take


class _Unplugging(FileSource):
    """A take's frames that stop with a :class:`DeviceError` after ``n`` frames, as a glove pulled out
    mid-take; ``rate_hz`` claims 60 Hz whatever the frames' spacing (a live source's nominal rate)."""

    def __init__(self, take: GloveTake, n: int) -> None:
        super().__init__(take)
        self.n = n
        self.rate_hz = 60.0
        self.device = "flaky"

    def read(self, timeout: float | None = None):
        if self._i >= self.n:
            raise DeviceError("glove stopped answering (test): unplugged?")
        return super().read(timeout)


@pytest.fixture(scope="module")
def mapping_file(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("cap") / "mapping.json"
    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk",
                 "--out", str(out)]) == 0
    return str(out)


@pytest.fixture(scope="module")
def hop30() -> GloveTake:
    """4 s of the virtual hop at 30 Hz (every other frame)."""
    tk = synthesize_take("hop", duration_s=4.0).take
    keep = np.arange(0, tk.n_frames, 2)
    from dataclasses import replace

    from simglove.glove.take import ARRAY_KEYS

    return replace(tk, rate_hz=30.0, **{k: getattr(tk, k)[keep] for k, _, _ in ARRAY_KEYS})


def test_perform_keeps_a_live_take_when_the_glove_unplugs(mapping_file, hop30, tmp_path, capsys) -> None:
    """The frames that arrived are journalled to OUT.take.npz before anything else happens, at their
    measured rate (30 Hz, not the source's nominal 60), and the edit goes on with them."""
    register_source("flaky", lambda arg, **kw: _Unplugging(hop30, n=100))
    out = tmp_path / "edited.bvh"
    rc = main(["perform", "--mapping", mapping_file, "--glove", "flaky:", "--seconds", "5",
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0 and "the glove failed" in err and "unplugged" in err
    kept = load_take(tmp_path / "edited.take.npz")
    assert kept.n_frames == 100 and kept.rate_hz == pytest.approx(30.0, rel=1e-6)
    assert np.array_equal(kept.flex, hop30.flex[:100])
    assert out.exists()


def test_a_live_take_too_short_to_edit_is_still_saved(mapping_file, hop30, tmp_path, capsys) -> None:
    register_source("flaky", lambda arg, **kw: _Unplugging(hop30, n=3))
    keep = tmp_path / "kept.npz"
    rc = main(["perform", "--mapping", mapping_file, "--glove", "flaky:", "--seconds", "5",
               "--out", str(tmp_path / "x.bvh"), "--take-out", str(keep)])
    assert rc == 2 and "only 3 frames" in capsys.readouterr().err
    assert load_take(keep).n_frames == 3 and not (tmp_path / "x.bvh").exists()


def test_capture_of_a_silent_live_glove_names_it_and_leaves_no_journal(tmp_path, capsys) -> None:
    rc = main(["capture", "--motion", "builtin:walk", "--glove", "udp:0", "--seconds", "0.3",
               "--out", str(tmp_path / "m.json")])
    assert rc == 2 and "no frames arrived" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_capture_seconds_cut_a_take_file(tmp_path) -> None:
    tk = synthesize_take("mimic-walk", duration_s=6.0).take
    cut = tk.first_seconds(2.5)
    assert cut.duration <= 2.5 < cut.duration + 2.0 / tk.rate_hz
    assert np.array_equal(cut.flex, tk.flex[:cut.n_frames]) and tk.first_seconds(60.0) is tk
    from simglove.pipeline import glove_take

    save_take(tk, tmp_path / "t.npz")
    assert glove_take(str(tmp_path / "t.npz"), duration_s=2.5).n_frames == cut.n_frames
    with pytest.raises(TakeFormatError, match="positive"):
        tk.first_seconds(0.0)


def test_a_truncated_take_file_is_a_take_format_error(tmp_path, capsys) -> None:
    good = tmp_path / "good.npz"
    save_take(synthesize_take("walk", duration_s=1.0).take, good)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(TakeFormatError, match=r"bad\.npz"):
        load_take(bad)
    assert main(["take", "info", str(bad)]) == 2
    assert "bad.npz" in capsys.readouterr().err


def test_regress_without_runs_is_a_clear_error(capsys) -> None:
    assert main(["regress", "--seeds", "0", "--no-physics"]) == 2
    assert "--seeds >= 1" in capsys.readouterr().err
    assert main(["regress", "--scenarios", "", "--no-physics"]) == 2
    assert "at least one scenario" in capsys.readouterr().err


def test_unwritable_outputs_are_one_error_line(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")  # a file where a folder is needed
    args = ["play", "--motion", "builtin:walk?duration=1", "--mode", "physical", "--seconds", "0.5"]
    # The command refuses before it plays; the library's writer, called anyway, names the path too.
    assert main([*args, "--metrics", str(blocker / "m.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{blocker} is a file, not a folder" in err
    from simglove.errors import OutputError
    from simglove.playback import write_json

    with pytest.raises(OutputError, match=f"cannot write {blocker / 'm.json'}"):
        write_json({"a": 1}, blocker / "m.json")
    from simglove.render import VideoWriter

    with pytest.raises(RenderError, match="cannot write the video"), VideoWriter(blocker / "v.mp4") as w:
        w.write(np.zeros((16, 16, 3), dtype=np.uint8))


def test_hand_video_of_no_seconds_is_an_error(tmp_path) -> None:
    from simglove.hand.video import render_performance

    perf = synthesize_take("walk", duration_s=1.0, record_states=True)
    with pytest.raises(RenderError, match="positive"):
        render_performance(perf, tmp_path / "h.mp4", duration_s=0.0)


def test_a_non_finite_wrist_is_a_mapping_error_in_both_paths(mapping_file) -> None:
    from simglove.errors import MappingError
    from simglove.mapping.model import load_mapping
    from simglove.mapping.perform import StreamingMapper

    tk = synthesize_take("walk", duration_s=2.0).take
    wrist = tk.wrist_pos.copy()
    wrist[10, 1] = np.nan
    sm = StreamingMapper(load_mapping(mapping_file), rate_hz=tk.rate_hz)
    for k in range(10):
        sm.step(float(tk.t[k]), tk.flex[k], wrist[k])
    with pytest.raises(MappingError, match=r"frame 10 .*wrist"):
        sm.step(float(tk.t[10]), tk.flex[10], wrist[10])
    sb = StreamingMapper(load_mapping(mapping_file), rate_hz=tk.rate_hz)
    with pytest.raises(MappingError, match=r"frame 10 .*wrist"):
        sb.step_block(tk.t, tk.flex, wrist, tk.tracked)


def test_load_mapping_rejects_corrupt_values_and_unreadable_paths(mapping_file, tmp_path) -> None:
    import json
    from pathlib import Path

    from simglove.errors import MappingError
    from simglove.mapping.model import load_mapping

    good = json.loads(Path(mapping_file).read_text())
    for label, edit_ in (("domain", lambda d: d["finger_domains"].update(index=[0.6, 0.2])),
                         ("root_tilt", lambda d: d["base_cycle"].update(
                             root_tilt=[[0.0, 0.0, 0.0, 0.0]] * len(d["base_cycle"]["root_tilt"]))),
                         ("version", lambda d: d.update(version=True))):
        d = json.loads(json.dumps(good))
        edit_(d)
        p = tmp_path / f"{label}.json"
        p.write_text(json.dumps(d))
        with pytest.raises(MappingError):
            load_mapping(p)
    with pytest.raises(MappingError, match="cannot read"):
        load_mapping(tmp_path)  # a folder


def test_probe_specs_are_validated() -> None:
    from simglove.errors import ValidationError
    from simglove.motion.bvh_write import frame_time_text
    from simglove.motion.probes import probe_motion

    for name, kw, msg in (("turn", {"radius": 0.0}, "radius must be a non-zero"),
                          ("turn", {"duration": -1.0}, "duration must be in"),
                          ("turn", {"fps": 1e9}, "fps must be in"),
                          ("turn", {"speed": 0.0}, r"speed must be in \(0, 15\)"),
                          ("run", {"speed": 0.0}, r"speed must be in \(0, 15\)"),
                          ("hop", {"speed": 20.0}, r"speed must be in \(0, 15\)")):
        with pytest.raises(ValidationError, match=f"probe {name}: {msg}"):
            probe_motion(name, **kw)
    assert frame_time_text(np.float64(59.94)) == frame_time_text(59.94)
    assert float(frame_time_text(np.float64(120.0))) == pytest.approx(1 / 120)


def test_every_command_writing_to_an_unwritable_path_says_so_in_one_line(tmp_path, capsys) -> None:
    """Outputs whose writers raise a plain OSError (takes, mappings, CSV exports) end in one error line
    naming the path and code 2, not a traceback."""
    blocker = tmp_path / "file"
    blocker.write_text("x")  # a file where a folder is needed
    assert main(["hand", "--scenario", "walk", "--duration", "1", "--out", str(tmp_path / "t.npz")]) == 0
    cases = (
        ["hand", "--scenario", "walk", "--duration", "1", "--out", str(blocker / "h.npz")],
        ["take", "export-csv", str(tmp_path / "t.npz"), "--out", str(blocker / "t.csv")],
    )
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("simglove: error:") and str(blocker) in err and "Traceback" not in err


@pytest.mark.parametrize("bad", ["nan", "inf", "-1", "0", "1e308", "soon"])
def test_durations_must_be_positive_and_sane(bad, capsys) -> None:
    """``--seconds nan`` made ``live`` run forever and ``1e308`` overflowed a frame count in ``play``;
    every duration option now says what it needs, in one line, before anything runs."""
    for argv in (["play", "--motion", "builtin:walk", "--seconds", bad],
                 ["live", "--mapping", "m.json", "--glove", "virtual:walk", "--seconds", bad],
                 ["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk", "--loop", bad,
                  "--out", "m.json"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("simglove: error:") and "\n" not in err and "seconds" in err and bad in err


def test_bad_files_are_named_errors_not_tracebacks(tmp_path, mapping_file, capsys) -> None:
    """Files that used to escape as TypeError / UnicodeDecodeError / AttributeError: an .npy saved as a
    take, a CSV take or a scenario with a byte that is not UTF-8, a mapping whose finger domains are a
    list or whose provenance names its motion with a number."""
    import json as _json

    from simglove.errors import MappingError, ScenarioError, TakeFormatError
    from simglove.glove.take import load_take
    from simglove.glove.take_csv import take_from_csv
    from simglove.hand.scenario import load_scenario
    from simglove.mapping.model import load_mapping

    npy = tmp_path / "t.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(TakeFormatError, match="single NumPy array"):
        load_take(npy)
    csv = tmp_path / "t.csv"
    csv.write_bytes(b"# simglove take\n\xff\xfe")
    with pytest.raises(TakeFormatError, match="UTF-8"):
        take_from_csv(csv)
    toml = tmp_path / "s.toml"
    toml.write_bytes(b"name = \"x\"\n\xff")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(str(toml))
    d = _json.loads(Path(mapping_file).read_text())
    d["finger_domains"] = [0.1, 0.9]
    bad = tmp_path / "m.json"
    bad.write_text(_json.dumps(d))
    with pytest.raises(MappingError, match="malformed mapping"):
        load_mapping(bad)
    d = _json.loads(Path(mapping_file).read_text())
    d.setdefault("provenance", {})["base_motion_spec"] = 5
    bad.write_text(_json.dumps(d))
    capsys.readouterr()
    assert main(["perform", "--mapping", str(bad), "--glove", "virtual:walk", "--seconds", "2",
                 "--out", str(tmp_path / "e.bvh")]) == 2
    assert "provenance.base_motion_spec must be a motion spec" in capsys.readouterr().err
    assert not (tmp_path / "e.bvh").exists()


def test_raw_counts_beyond_int32_are_refused_and_csv_takes_perform(tmp_path, mapping_file) -> None:
    """A raw count of 1e20 in a take loaded as -2147483648 (silently wrapped); it is an error naming
    the field. A CSV take given to ``perform`` is a take file, not a live glove."""
    from simglove.errors import InvalidTakeError
    from simglove.glove.take import GloveTake
    from simglove.glove.take_csv import take_to_csv
    from simglove.pipeline import glove_take

    take = glove_take("virtual:walk", duration_s=3.0)
    raw = np.array(take.flex_raw, dtype=np.float64)
    raw[5, 1] = 1e20
    with pytest.raises(InvalidTakeError, match="flex_raw holds values beyond a 32-bit integer"):
        GloveTake(**{**{k: getattr(take, k) for k in take.__dataclass_fields__}, "flex_raw": raw})
    csv = tmp_path / "w.csv"
    take_to_csv(take, csv)
    assert glove_take(str(csv)).n_frames == take.n_frames
    assert main(["perform", "--mapping", mapping_file, "--glove", str(csv), "--out",
                 str(tmp_path / "w.bvh")]) == 0


def test_a_numeric_unit_and_a_ragged_csv_row(tmp_path) -> None:
    """``--unit 0.0564`` (metres per unit, as the help says) is a unit, not an unknown name; a CSV take
    with a short row names the line."""
    from simglove.errors import TakeFormatError
    from simglove.glove.take_csv import take_from_csv, take_to_csv
    from simglove.motion.bvh_common import resolve_unit
    from simglove.pipeline import glove_take

    assert resolve_unit("0.0564")[0] == pytest.approx(0.0564)
    take = glove_take("virtual:walk", duration_s=1.0)
    csv = tmp_path / "w.csv"
    take_to_csv(take, csv)
    lines = csv.read_text().splitlines()
    lines[4] = ",".join(lines[4].split(",")[:5])
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(TakeFormatError, match="line 5 has 5 cells"):
        take_from_csv(csv)


def test_every_take_reader_takes_a_csv(tmp_path) -> None:
    """``load_take`` reads a ``.csv`` take as ``take_to_csv`` wrote it, so every command that takes a
    take file (info, export, a file glove replayed live, perform, capture) does."""
    from simglove.glove.file import FileSource
    from simglove.glove.take import load_take
    from simglove.glove.take_csv import take_to_csv
    from simglove.pipeline import glove_take

    take = glove_take("virtual:walk", duration_s=1.0)
    csv = tmp_path / "w.csv"
    take_to_csv(take, csv)
    back = load_take(csv)
    assert back.n_frames == take.n_frames and np.allclose(back.flex, take.flex, atol=1e-6)
    assert FileSource(csv).take.n_frames == take.n_frames
