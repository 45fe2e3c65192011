"""The P5 driver against the fake HID device: interface choice, features, garbage, stalls, unplug,
reconnect, and recording through an unplug with zero lost frames."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from simglove.errors import DeviceNotFoundError, DeviceUnpluggedError
from simglove.glove.fakehid import DATA_PATH, FakeHidModule, FakeP5, Stall, Unplug
from simglove.glove.p5 import MOUSE_OFF, P5Glove, list_devices
from simglove.glove.p5_codec import encode_report, pack_report
from simglove.glove.recorder import record
from simglove.glove.source import GloveFrame, SourceStatus
from simglove.glove.take import load_take


def numbered(n: int, start: int = 0) -> list[bytes]:
    """Reports whose bends spell their number (base 64 over index, middle, ring), trackable."""
    out = []
    for k in range(start, start + n):
        bends = [k % 64, k // 64 % 64, k // 4096 % 64, 0, 5]  # thumb..little: thumb = k % 64
        out.append(encode_report(bends, [0.0, 0.01 * (k % 7), 0.0], [1.0, 0, 0, 0], k % 8))
    return out


def number(f: GloveFrame) -> int:
    b = f.flex_raw.tolist()
    return b[0] + 64 * b[1] + 4096 * b[2]


def drain(glove: P5Glove, fake: FakeP5, limit_s: float = 5.0) -> list[GloveFrame]:
    """Read until the script is played and the queue is empty (bounded)."""
    frames: list[GloveFrame] = []
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        f = glove.read(timeout=0.05)
        if f is not None:
            frames.append(f)
        elif fake.finished.is_set():
            break
    return frames


def test_list_devices_marks_the_data_interface() -> None:
    other = {"vendor_id": 0x046D, "product_id": 0xC077, "path": b"mouse", "interface_number": 0}
    devs = list_devices(FakeHidModule(FakeP5(), others=[other]))
    assert [(d["is_p5"], d["p5_data"]) for d in devs] == [(False, False), (True, False),
                                                           (True, True)]
    assert list_devices(FakeHidModule(None)) == []


def test_opens_data_interface_reads_features_and_switches_mouse_off() -> None:
    fake = FakeP5(numbered(20))
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        frames = drain(glove, fake)
        assert glove.opened_path == DATA_PATH
        assert glove.geometry is not None and glove.geometry.separation == pytest.approx(0.20066)
        assert fake.sent == [MOUSE_OFF]
    assert [number(f) for f in frames] == list(range(20))
    assert all(f.tracked for f in frames)
    assert fake.mouse_mode == 0x01  # restored on close
    t = np.array([f.t for f in frames])
    assert np.all(np.diff(t) > 0)


def test_garbage_short_and_wrong_id_are_skipped_and_counted() -> None:
    rng = np.random.default_rng(0)
    good = numbered(30)
    script: list = []
    n_garbage_id1 = 0
    for i, rep in enumerate(good):
        script.append(rep)
        if i % 5 == 0:
            junk = bytes(rng.integers(0, 256, 24, dtype=np.uint8))
            script += [b"\x55" + junk[1:], rep[:10], b"\x03" + rep[1:], rep + b"\x00", b""]
        if i % 10 == 0:  # random bytes that happen to carry ID 1: decoded, must not crash
            script.append(b"\x01" + bytes(rng.integers(0, 256, 23, dtype=np.uint8)))
            n_garbage_id1 += 1
    fake = FakeP5(script)
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        frames = drain(glove, fake)
    assert len(frames) == 30 + n_garbage_id1
    it = iter(number(f) for f in frames)
    assert all(k in it for k in range(30))  # the good reports, in order (a subsequence)
    assert glove.n_bad_length == 12  # 10-byte and 25-byte reports, 6 times each
    assert glove.n_bad_id == 12  # ID 0x55 and ID 3


def test_stall_then_data() -> None:
    fake = FakeP5([*numbered(5), Stall(0.3), *numbered(5, 5)])
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        t0 = time.monotonic()
        first = glove.read(timeout=0.0)  # never blocks
        assert time.monotonic() - t0 < 0.05
        frames = ([first] if first is not None else []) + drain(glove, fake)
    assert [number(f) for f in frames] == list(range(10))
    gaps = np.diff([f.t for f in frames])
    assert gaps.max() >= 0.25


def test_not_found_is_clear() -> None:
    with pytest.raises(DeviceNotFoundError, match="udev"):
        P5Glove(hid_module=FakeHidModule(None)).open()


def test_unplug_without_reconnect_delivers_everything_then_raises() -> None:
    fake = FakeP5([*numbered(25), Unplug(float("inf")), *numbered(5, 25)])
    glove = P5Glove(hid_module=FakeHidModule(fake))
    got: list[int] = []
    with glove, pytest.raises(DeviceUnpluggedError, match="unplugged"):
        for f in glove:
            got.append(number(f))
    assert got == list(range(25))


def test_unplug_and_reconnect_loses_no_frame() -> None:
    events: list[SourceStatus] = []
    script = [*numbered(40), Unplug(0.3), *numbered(40, 40), Unplug(0.2), *numbered(20, 80)]
    fake = FakeP5(script, rate_hz=2000)
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05,
                    on_status=events.append)
    with glove:
        frames = drain(glove, fake)
    assert [number(f) for f in frames] == list(range(100))
    assert [e.kind for e in events] == ["disconnected", "reconnected"] * 2
    assert fake.opens == 3 and glove.n_dropped == 0


def test_reports_through_the_bad_interface_are_rejected() -> None:
    # the mouse interface answers no feature report: opening it by path is refused clearly
    glove = P5Glove(path=b"fake-usb:1-1:1.0", hid_module=FakeHidModule(FakeP5()))
    with pytest.raises(DeviceNotFoundError, match="0x0C"):
        glove.open()


def test_record_through_unplug_counts_every_frame(tmp_path: Path) -> None:
    script = [*numbered(60), Unplug(0.3), *numbered(60, 60)]
    fake = FakeP5(script, rate_hz=1000)
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05)
    out = tmp_path / "take.npz"
    import threading

    stop = threading.Event()
    watcher = threading.Thread(target=lambda: (fake.finished.wait(5.0), time.sleep(0.3),
                                               stop.set()))
    watcher.start()
    res = record(glove, out, stop=stop, flush_s=0.02)
    watcher.join()
    take = load_take(out)
    assert res.stopped_by == "stop"
    nums = take.flex_raw[:, 0] + 64 * take.flex_raw[:, 1] + 4096 * take.flex_raw[:, 2]
    assert nums.tolist() == list(range(120))
    assert take.device == "p5" and take.tracked.all()


def test_record_unplug_for_good_saves_what_came(tmp_path: Path) -> None:
    fake = FakeP5([*numbered(33), Unplug(float("inf"))])
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=False)
    res = record(glove, tmp_path / "t.npz", seconds=5.0)
    assert res.stopped_by == "unplug" and "unplugged" in res.error
    assert res.take.n_frames == 33
    assert not (tmp_path / "t.npz.partial").exists()


def test_untracked_report_holds_pose() -> None:
    hidden = encode_report([1] * 5, [0, 0, 0], [1, 0, 0, 0], hidden_leds=range(6))
    empty = pack_report([1] * 5, 0, [], [])
    fake = FakeP5([*numbered(3), hidden, empty])
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        frames = drain(glove, fake)
    assert [f.tracked for f in frames] == [True, True, True, False, False]
    np.testing.assert_array_equal(frames[-1].wrist_pos, frames[2].wrist_pos)


def test_cli_devices_and_record_p5_with_fake_hid(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import argparse
    import sys

    from simglove.cli_glove import register

    monkeypatch.setenv("SIMGLOVE_CONFIG_DIR", str(tmp_path / "cfg"))
    fake = FakeP5([*numbered(30), Unplug(float("inf"))], rate_hz=500)
    monkeypatch.setitem(sys.modules, "hid", FakeHidModule(fake))
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers(dest="cmd", required=True))

    def cli(*argv: str) -> int:
        args = ap.parse_args(list(argv))
        return int(args.func(args))

    assert cli("devices") == 0
    out = capsys.readouterr().out
    assert "0d7f:0100" in out and "<- P5 data interface" in out
    take_path = tmp_path / "p5.npz"
    assert cli("record", "--glove", "p5", "--out", str(take_path), "--no-reconnect") == 1
    err = capsys.readouterr().err
    assert "unplugged" in err and "saved" in err
    assert load_take(take_path).n_frames == 30
    monkeypatch.setitem(sys.modules, "hid", FakeHidModule(None))
    assert cli("record", "--glove", "p5", "--out", str(tmp_path / "none.npz")) == 2
    assert "no P5 glove found" in capsys.readouterr().err
