"""GloveTake: validation, .npz and CSV round trips, file sources, the registry, calibration."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pytest

from simglove.cli_glove import register
from simglove.errors import CalibrationError, GloveError, InvalidTakeError, TakeFormatError
from simglove.glove.calibration import (
    calibration_path,
    load_calibration,
    run_calibration,
    save_calibration,
)
from simglove.glove.source import GloveFrame, GloveSource, open_source, register_source
from simglove.glove.take import (
    FORMAT_VERSION,
    GloveTake,
    load_take,
    save_take,
    take_from_csv,
    take_to_csv,
)
from simglove.motion.rotations import quat_normalize

CAL = np.array([[2, 60], [1, 61], [0, 63], [5, 50], [3, 58]])


def random_take(n: int = 120, seed: int = 0) -> GloveTake:
    rng = np.random.default_rng(seed)
    raw = rng.integers(0, 64, (n, 5))
    t = np.cumsum(rng.uniform(0.01, 0.03, n))
    return GloveTake(
        t=t,
        flex=np.clip((raw - CAL[:, 0]) / (CAL[:, 1] - CAL[:, 0]), 0, 1),
        flex_raw=raw,
        wrist_pos=rng.normal(size=(n, 3)) * 0.1,
        wrist_quat=quat_normalize(rng.normal(size=(n, 4))),
        tracked=rng.uniform(size=n) > 0.2,
        buttons=rng.integers(0, 16, n),
        rate_hz=float(1.0 / np.median(np.diff(t))) if n > 1 else 50.0,  # the frames' jittered rate
        device="p5",
        calibration=CAL,
        source="unit test, \"quoted\"\nand a newline",
    )


def assert_same(a: GloveTake, b: GloveTake) -> None:
    for key in ("t", "flex", "flex_raw", "wrist_pos", "wrist_quat", "tracked", "buttons",
                "calibration"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.dtype == y.dtype, key
        np.testing.assert_array_equal(x, y, err_msg=key)
    assert (a.rate_hz, a.device, a.source, a.format_version) == (
        b.rate_hz, b.device, b.source, b.format_version)


def test_npz_round_trip(tmp_path: Path) -> None:
    take = random_take()
    path = save_take(take, tmp_path / "sub" / "t.npz")
    back = load_take(path)
    assert_same(take, back)
    assert back.n_frames == 120 and back.duration == pytest.approx(take.t[-1] - take.t[0])
    assert not back.flex.flags.writeable
    with np.load(path, allow_pickle=False) as z:
        assert z["format_version"] == FORMAT_VERSION and str(z["kind"]) == "simglove.glove_take"


def test_csv_round_trip(tmp_path: Path) -> None:
    take = random_take(seed=3)
    path = take_to_csv(take, tmp_path / "t.csv")
    header = path.read_text().splitlines()[1]
    assert header.startswith("t,flex_thumb,") and header.endswith("tracked,buttons")
    assert_same(take, take_from_csv(path))


@pytest.mark.parametrize(
    "change, match",
    [
        ({"t": "reverse"}, "strictly increasing"),
        ({"flex": "nan"}, "NaN"),
        ({"flex": "big"}, r"\[0, 1\]"),
        ({"wrist_quat": "scale"}, "unit quaternions"),
        ({"flex_raw": "float"}, "integers"),
        ({"wrist_pos": "shape"}, "shape"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"calibration": [[0, 0]] * 5}, "straight == fist"),
        ({"format_version": 99}, "format_version"),
    ],
)
def test_validation(change: dict, match: str) -> None:
    take = random_take(10)
    kw = {k: getattr(take, k) for k in ("t", "flex", "flex_raw", "wrist_pos", "wrist_quat",
                                        "tracked", "buttons", "rate_hz", "device", "calibration")}
    key, how = next(iter(change.items()))
    v = kw.get(key)
    kw[key] = {
        "reverse": lambda: v[::-1], "nan": lambda: np.where(np.eye(10, 5) > 0, np.nan, v),
        "big": lambda: v + 2.0, "scale": lambda: v * 2.0, "float": lambda: v + 0.5,
        "shape": lambda: v[:, :2],
    }[how]() if isinstance(how, str) else how
    with pytest.raises(InvalidTakeError, match=match):
        GloveTake(**kw)


def test_empty_take_is_refused() -> None:
    with pytest.raises(InvalidTakeError, match="T>0"):
        random_take(0)
    with pytest.raises(InvalidTakeError, match="zero frames"):
        GloveTake.from_frames([])


def corrupt(tmp_path: Path, name: str, **arrays: object) -> Path:
    take = random_take(10)
    data = {k: getattr(take, k) for k in ("t", "flex", "flex_raw", "wrist_pos", "wrist_quat",
                                          "tracked", "buttons", "calibration")}
    data.update(kind=np.array("simglove.glove_take"), format_version=np.array(1),
                rate_hz=np.array(50.0), device=np.array("p5"), source=np.array(""))
    for k, v in arrays.items():
        if v is None:
            del data[k]
        else:
            data[k] = v
    path = tmp_path / name
    np.savez(path, **data)  # type: ignore[arg-type]
    return path


@pytest.mark.parametrize(
    "arrays, match",
    [
        ({"flex": None}, "missing key"),
        ({"kind": np.array("something else")}, "kind"),
        ({"format_version": np.array(7)}, "newer"),
        ({"t": np.arange(10.0)[::-1].copy()}, "strictly increasing"),
        ({"device": np.array([1, 2], dtype=object)}, "not a readable|scalar"),
        ({"tracked": np.full(10, 3)}, "booleans"),
        ({"rate_hz": np.array("fast")}, "rate_hz"),
    ],
)
def test_load_rejects_malformed(tmp_path: Path, arrays: dict, match: str) -> None:
    path = corrupt(tmp_path, "bad.npz", **arrays)
    with pytest.raises(TakeFormatError, match=match):
        load_take(path)


def test_load_rejects_non_npz(tmp_path: Path) -> None:
    (tmp_path / "x.npz").write_bytes(b"garbage")
    with pytest.raises(TakeFormatError, match="not a readable"):
        load_take(tmp_path / "x.npz")
    with pytest.raises(TakeFormatError, match="no such"):
        load_take(tmp_path / "missing.npz")
    (tmp_path / "x.csv").write_text("t,flex\n1,2\n")
    with pytest.raises(TakeFormatError, match="metadata"):
        take_from_csv(tmp_path / "x.csv")


def test_from_frames_holds_last_pose() -> None:
    q1 = np.array([0.0, 1.0, 0.0, 0.0])
    frames = [
        GloveFrame(0.0, np.zeros(5), np.zeros(5), np.ones(3), q1, False, 0),
        GloveFrame(0.1, np.zeros(5), np.zeros(5), np.full(3, 2.0), q1, True, 0),
        GloveFrame(0.2, np.zeros(5), np.zeros(5), np.full(3, 9.0), np.array([1.0, 0, 0, 0]),
                   False, 1),
    ]
    take = GloveTake.from_frames(frames, device="x")
    assert take.wrist_pos.tolist() == [[0, 0, 0], [2, 2, 2], [2, 2, 2]]
    assert take.wrist_quat.tolist() == [[1, 0, 0, 0], q1.tolist(), q1.tolist()]
    assert take.rate_hz == pytest.approx(10.0)


def test_file_source_and_registry(tmp_path: Path) -> None:
    take = random_take(30)
    path = save_take(take, tmp_path / "a.npz")
    for spec in (str(path), f"file:{path}"):
        with open_source(spec) as src:
            frames = list(src)
        assert len(frames) == 30 and src.calibration.tolist() == CAL.tolist()
        np.testing.assert_array_equal([f.flex_raw for f in frames], take.flex_raw)
    with pytest.raises(GloveError, match="valid options"):
        open_source("bogus:1")

    class Null(GloveSource):
        def read(self, timeout: float | None = None) -> GloveFrame | None:
            return None

        @property
        def ended(self) -> bool:
            return True

    register_source("nulltest", lambda arg, **kw: Null())
    assert list(open_source("nulltest:x")) == []
    with pytest.raises(GloveError):
        register_source("bad:prefix", lambda arg: Null())


def test_calibration_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SIMGLOVE_CONFIG_DIR", str(tmp_path / "cfg"))
    assert calibration_path() == tmp_path / "cfg" / "calibration.json"
    assert load_calibration("p5").tolist() == [[0, 63]] * 5
    save_calibration(CAL, "p5")
    save_calibration(CAL[::-1], "udp:9000")
    assert load_calibration("p5").tolist() == CAL.tolist()
    assert load_calibration("udp:9000").tolist() == CAL[::-1].tolist()
    monkeypatch.delenv("SIMGLOVE_CONFIG_DIR")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    assert calibration_path() == tmp_path / "xdg" / "simglove" / "calibration.json"
    (tmp_path / "xdg" / "simglove").mkdir(parents=True)
    calibration_path().write_text("{nope")
    with pytest.raises(CalibrationError, match="unreadable"):
        load_calibration()


class Scripted(GloveSource):
    """Open hand until ``fist_now`` is set or ``open_s`` seconds passed since the first read."""

    def __init__(self, fist: list[int], open_s: float = 1e9) -> None:
        self.fist, self.open_s, self.fist_now = fist, open_s, False
        self.t0: float | None = None
        self.device = "scripted"

    def read(self, timeout: float | None = None) -> GloveFrame | None:
        now = time.monotonic()
        self.t0 = now if self.t0 is None else self.t0
        time.sleep(0.001)
        fist = self.fist_now or now - self.t0 > self.open_s
        raw = self.fist if fist else [4, 2, 1, 3, 5]
        return GloveFrame(now - self.t0, np.array(raw), np.zeros(5), np.zeros(3),
                          np.array([1.0, 0, 0, 0]), False, 0)


def test_guided_calibration(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SIMGLOVE_CONFIG_DIR", str(tmp_path))
    said: list[str] = []
    src = Scripted([50, 55, 60, 40, 45])

    def say(msg: str) -> None:
        said.append(msg)
        src.fist_now = src.fist_now or "FIST" in msg

    cal = run_calibration(src, seconds=0.05, settle_s=0.0, say=say)
    assert cal.tolist() == [[4, 50], [2, 55], [1, 60], [3, 40], [5, 45]]
    assert "OPEN" in said[0] and "FIST" in said[2]
    with pytest.raises(CalibrationError, match="thumb"):
        run_calibration(Scripted([4, 2, 1, 3, 5]), seconds=0.05, settle_s=0.0, say=said.append)
    register_source("scripted", lambda arg, **kw: Scripted([40] * 5, open_s=float(arg)))
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers(dest="cmd", required=True))
    # phases: settle 0-0.3, open 0.3-0.45 | settle 0.45-0.75, fist 0.75-0.9; hand closes at 0.6
    args = ap.parse_args(["calibrate", "--glove", "scripted:0.6", "--seconds", "0.15",
                          "--settle", "0.3"])
    assert args.func(args) == 0
    assert load_calibration("scripted").tolist() == [[4, 40], [2, 40], [1, 40], [3, 40], [5, 40]]


def test_a_saved_take_has_the_permissions_of_any_new_file(tmp_path) -> None:
    """Written through a private temporary file, a take still gets ``0666 & ~umask`` (as a BVH or JSON
    does), not the temporary file's 0600; the CSV writer too. (A default ACL on the folder would change
    a plain file's mode too; the tests' temporary folders have none.)"""
    import os

    from simglove.hand import synthesize_take

    take = synthesize_take("walk", duration_s=1.0).take
    old = os.umask(0o022)
    try:
        for name in ("t.npz", "t.csv"):
            path = save_take(take, tmp_path / name)
            assert path.stat().st_mode & 0o777 == 0o644, name
    finally:
        os.umask(old)


def test_csv_take_messages_name_the_problem_in_plain_numbers(tmp_path) -> None:
    from simglove.glove.take_csv import take_from_csv, take_to_csv
    from simglove.hand import synthesize_take

    good = take_to_csv(synthesize_take("walk", duration_s=1.0).take, tmp_path / "g.csv")
    lines = good.read_text().splitlines()
    (tmp_path / "empty.csv").write_text("\n".join(lines[:2]) + "\n")
    with pytest.raises(TakeFormatError, match="no frames"):
        take_from_csv(tmp_path / "empty.csv")
    rows = lines[2:]
    rows[10], rows[11] = rows[11], rows[10]  # frames 10 and 11 swapped
    (tmp_path / "swap.csv").write_text("\n".join(lines[:2] + rows) + "\n")
    with pytest.raises(TakeFormatError, match=r"frame 11 is at t = 0\.16666\d* s, not after frame 10's") as e:
        take_from_csv(tmp_path / "swap.csv")
    assert "np.float64" not in str(e.value)


@pytest.mark.parametrize(("change", "message"), [
    ({"rate_hz": 1000.0},
     r"rate_hz 1000 Hz disagrees with the frame times \(median interval 0\.0166667 s: 60 Hz\)"),
    ({"rate_hz": 1.0}, "rate_hz 1 Hz disagrees"),
    ({"rate_hz": None}, "rate_hz must be a number"),
    ({"format_version": 1.7}, "format_version must be a whole number, got 1.7"),
    ({"format_version": "x"}, "format_version must be a whole number"),
])
def test_a_take_whose_metadata_contradicts_its_frames_is_refused(change: dict, message: str) -> None:
    """The mapper counts frames at ``rate_hz``: a take at 60 Hz labelled 1 kHz (or 1 Hz) would be
    edited 16x too short (or a 6-frame motion at 1 Hz), silently."""
    from dataclasses import replace

    take = GloveTake.from_frames([GloveFrame(i / 60.0, np.zeros(5, np.int32), np.zeros(5), np.zeros(3),
                                             np.array([1.0, 0, 0, 0]), True, 0) for i in range(60)],
                                 rate_hz=60.0, device="test")
    assert replace(take, rate_hz=70.0).rate_hz == 70.0  # within RATE_TOL of the frames' 60 Hz
    with pytest.raises(InvalidTakeError, match=message):
        replace(take, **change)


def test_a_stretch_of_a_take_is_cut_into_a_take_of_its_own(tmp_path: Path, capsys) -> None:
    """``between`` (``simglove take cut``): the frames of the stretch, the clock restarted at 0, the
    source noted; the original file untouched and no existing take replaced."""
    from simglove.cli import main
    from simglove.pipeline import glove_take

    take = glove_take("virtual:zigzag", duration_s=4.0)  # 60 Hz, frames at i / 60
    cut = take.between(1.0, 2.5)
    assert cut.n_frames == 91 and cut.t[0] == 0.0 and np.allclose(cut.t, take.t[60:151] - take.t[60])
    np.testing.assert_array_equal(cut.flex, take.flex[60:151])
    assert cut.rate_hz == take.rate_hz and cut.source.endswith("1-2.5 s of a take")
    assert take.between(3.5).n_frames == take.n_frames - 210
    for bad, message in (((2.0, 1.0), "before its end"), ((-1.0, 1.0), "at 0 s or later"),
                         ((9.0, 10.0), "no frame between 9.0 s and 10.0 s"),
                         ((9.0,), r"no frame between 9.0 s and the end \(the take lasts 3.983 s\)"),
                         ((float("nan"), 1.0), "number")):
        with pytest.raises(InvalidTakeError, match=message):
            take.between(*bad)
    src = save_take(take, tmp_path / "long.npz")
    before = src.read_bytes()
    out = str(tmp_path / "c.npz")
    assert main(["take", "cut", str(src), "--start", "1", "--end", "2.5", "--out", out]) == 0
    assert "wrote 91 frames (1.50 s at 60.0 Hz)" in capsys.readouterr().out
    assert load_take(tmp_path / "c.npz").n_frames == 91 and src.read_bytes() == before
    assert main(["take", "cut", str(src), "--start", "1", "--out", out]) == 2
    assert "is a glove take: a take is never overwritten" in capsys.readouterr().err
    assert main(["take", "cut", str(src), "--out", str(src)]) == 2  # its own input
