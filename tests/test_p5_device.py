"""The P5 driver against the fake HID device: interface choice, features, garbage, stalls, unplug,
reconnect, and recording through an unplug with zero lost frames."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from simglove.errors import DeviceError, DeviceNotFoundError, DeviceUnpluggedError, GloveError
from simglove.glove.fakehid import DATA_PATH, FakeHidModule, FakeP5, ReadError, Stall, Unplug
from simglove.glove.p5 import MOUSE_OFF, MOUSE_ON, P5Glove, ReportAssembler, list_devices
from simglove.glove.p5_codec import decode_one, encode_report, pack_report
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
    """Read until the script is played and the queue is empty (bounded). A report in pieces is passed
    on when the next read begins a report or reads time out, so wait a read timeout past the end."""
    frames: list[GloveFrame] = []
    end = time.monotonic() + limit_s
    done_at: float | None = None
    while time.monotonic() < end:
        f = glove.read(timeout=0.05)
        if f is not None:
            frames.append(f)
        elif fake.finished.is_set():
            done_at = done_at or time.monotonic()
            if time.monotonic() - done_at > 2.5 * glove.read_timeout_ms / 1000.0:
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
    assert glove.n_bad_length == 6  # the 25-byte reads
    assert glove.n_bad_fragments == 6  # the 10-byte reads: a piece that no other piece completed
    assert glove.n_bad_id == 12  # ID 0x55 and ID 3
    assert glove.n_skipped == 24
    d = glove.diagnostics()
    assert "6 read(s) longer than 24 bytes" in d and "12 report(s) with an ID other than 1" in d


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


# -- reports in pieces (finding: 8-byte interrupt packets) ----------------------------------------
@pytest.mark.parametrize("packet", [8, 12, 16])
def test_reports_in_short_packets_are_reassembled(packet: int) -> None:
    """hidapi's libusb backend returns one USB packet per read: 24-byte reports come in pieces."""
    fake = FakeP5(numbered(60), packet_size=packet, rate_hz=1000)
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        frames = drain(glove, fake)
    assert [number(f) for f in frames] == list(range(60))
    assert all(f.tracked for f in frames)
    assert fake.reads == 60 * -(-24 // packet)
    assert glove.assembler.n_assembled == 60 and glove.n_skipped == 0
    assert "60 of them put together from pieces" in glove.diagnostics()


def _report(rng: np.random.Generator, *, lead: tuple[int, int] | None = None) -> bytes:
    """A random ID-1 report; ``lead`` = (b8, b16) sets the first bytes of its 2nd and 3rd piece."""
    b = bytearray(rng.integers(0, 256, 24, dtype=np.uint8).tobytes())
    b[0] = 1
    b8, b16 = lead if lead is not None else (0x42, 0x99)
    b[8], b[16] = b8, b16
    return bytes(b)


def _pieces(rep: bytes, n: int = 8) -> list[bytes]:
    return [rep[i:i + n] for i in range(0, len(rep), n)]


def _feed(asm: ReportAssembler, reads: list[bytes | None]) -> list[bytes]:
    """Feed reads (``None``: a read timed out); returns the reports passed on."""
    out: list[bytes] = []
    for r in reads:
        got = asm.idle() if r is None else asm.feed(r, time.monotonic)
        out += [rep for rep, _ in got]
    return out


def test_assembler_resynchronises_on_the_report_id() -> None:
    rng = np.random.default_rng(5)
    # continuation pieces that begin with 0x01, the report ID, look like report starts
    a, b = _report(rng, lead=(1, 0x99)), _report(rng, lead=(0x42, 1))
    c, d = _report(rng), _report(rng)
    A, B, C, D = (_pieces(r) for r in (a, b, c, d))

    # joined mid-report: A's 2nd piece looks like a report start; A2+A3+B1 must not pass
    asm = ReportAssembler()
    assert _feed(asm, [A[1], A[2], *B, *C, None]) == [b, c]
    assert asm.n_resyncs >= 1 and asm.n_bad_fragments >= 2

    # one piece lost (B2): B1+B3+C1 would be 24 bytes, but the next read (C2) begins no report;
    # B3 then looks like a start (B3+C1+C2), and C3 does not begin one either: C is found again
    asm = ReportAssembler()
    assert _feed(asm, [*A, B[0], B[2], *C, *D, None]) == [a, c, d]

    # a stray read after a report costs that report (its end is not confirmed); a report of another
    # ID (3) in pieces is passed on as such (the driver counts it as a wrong ID)
    e = _report(rng)
    rep3 = b"\x03" + e[1:]
    asm = ReportAssembler()
    assert _feed(asm, [*C, b"\x77" * 8, *D, *_pieces(rep3), *_pieces(e), None]) == [d, rep3, e]

    # silence confirms a complete report and drops a partial one; a whole read ends an assembly
    asm = ReportAssembler()
    assert _feed(asm, [*A, None]) == [a]
    assert _feed(asm, [B[0], B[1], None]) == [] and asm.n_bad_fragments == 2
    assert _feed(asm, [C[0], d]) == [d] and asm.n_whole == 1
    # pieces of unequal size do not line up; a read longer than a report is counted
    asm = ReportAssembler()
    assert _feed(asm, [a[:8], a[8:12], a[12:24], b + b"\0", *C, None]) == [c]
    assert asm.n_bad_length == 1


def test_assembler_never_stitches_pieces_that_do_not_line_up() -> None:
    """Random streams with lost pieces and stray reads: every report passed on is a real one, in
    order. Out of reach (documented): continuation pieces that begin with a report ID (not made
    here), and anomalies that line up again (a stray read in a lost piece's place, a loss of whole
    reports' worth of pieces), so anomalies here are a clean report apart."""
    rng = np.random.default_rng(11)
    reps = [_report(rng, lead=tuple(int(v) for v in rng.choice([v for v in range(256)
                                                                  if v not in (1, 3, 8)], 2)))
            for _ in range(3000)]
    reads: list[bytes | None] = []
    intact: list[bool] = []
    k = 0
    while k < len(reps):
        pieces = _pieces(reps[k])
        event = rng.uniform() if not (intact and not intact[-1]) else 1.0
        if event < 0.05:  # one piece lost
            del pieces[int(rng.integers(0, 3))]
        elif event < 0.08:  # junk read (not starting with an ID)
            pieces.insert(int(rng.integers(0, 4)), b"\x55" + rng.integers(0, 256, 7, np.uint8).tobytes())
        reads += pieces
        intact.append(event >= 0.08)
        if 0.08 <= event < 0.1:
            reads.append(None)  # a read timeout between reports
        k += 1
    reads.append(None)
    asm = ReportAssembler()
    out = _feed(asm, reads)
    index = {r: i for i, r in enumerate(reps)}
    assert all(r in index for r in out)  # nothing stitched
    order = [index[r] for r in out]
    assert order == sorted(order) and len(set(order)) == len(order)
    assert len(out) > 0.8 * len(reps) and asm.n_resyncs > 0
    assert len(out) <= sum(intact)


def test_reader_pause_with_hidapi_queue_overflow_stitches_nothing() -> None:
    """hidapi's libusb backend keeps the newest packets when nobody reads: after a pause of the
    reader a half-read report must not be completed with pieces of a later one."""
    def pos(k: int) -> list[float]:
        return [0.1 * np.sin(k), 0.1 * np.cos(1.7 * k), 0.05 * np.sin(0.3 * k)]

    reps = [encode_report([k % 64, k // 64, 0, 0, 0], pos(k), [1, 0, 0, 0]) for k in range(300)]
    # a queue of 32 packets makes the overflow cut reports after their first piece: without the
    # pause rule, piece 1 of one report and pieces 2-3 of a later one line up and pass
    fake = FakeP5(reps, rate_hz=200, packet_size=8, hid_queue=32)
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        assert glove.decoder is not None
        decode = glove.decoder.decode

        def slow(rep: bytes, t: float) -> GloveFrame:
            f = decode(rep, t)
            if f.flex_raw[0] in (20, 40, 60):
                time.sleep(0.3)  # the reader thread stalls (GC, a busy machine)
            return f

        glove.decoder.decode = slow  # type: ignore[method-assign]
        frames = drain(glove, fake, limit_s=8.0)
    assert fake.dropped_reads > 0 and glove.n_read_gaps >= 1
    for f in frames:
        want = decode_one(reps[number(f)])
        np.testing.assert_allclose(f.wrist_pos, want.wrist_pos, atol=1e-9)
    nums = [number(f) for f in frames]
    assert nums == sorted(nums) and len(frames) > 50


# -- stalls (finding: a switched-off glove was never noticed) -------------------------------------
def test_stall_is_reported_cleared_and_the_stream_goes_on() -> None:
    events: list[SourceStatus] = []
    fake = FakeP5([*numbered(10), Stall(1.0), *numbered(10, 10)], rate_hz=200)
    glove = P5Glove(hid_module=FakeHidModule(fake), stall_s=0.4, on_status=events.append)
    with glove:
        frames = drain(glove, fake)
    assert [number(f) for f in frames] == list(range(20))
    assert [e.kind for e in events] == ["stalled", "resumed"]
    assert "no reports from the glove for 0.4 s" in events[0].message
    assert "button D" in events[0].message
    assert "again after" in events[1].message


def test_rejected_reports_explain_the_stall() -> None:
    events: list[SourceStatus] = []
    junk = [b"\x55" + bytes(23)] * 100
    fake = FakeP5(junk, rate_hz=200)
    glove = P5Glove(hid_module=FakeHidModule(fake), stall_s=0.3, on_status=events.append)
    with glove:
        assert drain(glove, fake) == []
    assert [e.kind for e in events] == ["stalled"]
    assert "no usable report" in events[0].message and "ID other than 1" in events[0].message


def test_stall_can_be_switched_off_and_is_validated() -> None:
    # The same silence with a 0.2 s stall time reports a stall, and with stall_s=None nothing (the
    # first half shows the second could fail: a silence well past the stall time).
    kinds = {}
    for stall_s in (0.2, None):
        fake = FakeP5([Stall(0.6)])
        glove = P5Glove(hid_module=FakeHidModule(fake), stall_s=stall_s)
        with glove:
            time.sleep(0.5)
            glove.read(timeout=0.0)
        kinds[stall_s] = [st.kind for st in glove.status_log]
    assert "stalled" in kinds[0.2]
    assert kinds[None] == []
    with pytest.raises(GloveError, match="stall_s"):
        P5Glove(hid_module=FakeHidModule(fake), stall_s=0.0)
    with pytest.raises(GloveError, match="read_timeout_ms"):
        P5Glove(hid_module=FakeHidModule(fake), read_timeout_ms=0)


# -- reconnects keep the decoder (finding: the pose jumped to the origin) -------------------------
def test_reconnect_keeps_the_last_pose_and_the_counters() -> None:
    good = [encode_report([1] * 5, [0.05, 0.02, 0.03], [1, 0, 0, 0]) for _ in range(3)]
    hidden = encode_report([1] * 5, [0.05, 0.02, 0.03], [1, 0, 0, 0], hidden_leds=range(6))
    fake = FakeP5([*good, Unplug(0.2), hidden], rate_hz=200)
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05)
    with glove:
        decoder = glove.decoder
        frames = drain(glove, fake)
        assert glove.decoder is decoder
    assert [f.tracked for f in frames] == [True, True, True, False]
    np.testing.assert_array_equal(frames[3].wrist_pos, frames[2].wrist_pos)
    np.testing.assert_array_equal(frames[3].wrist_quat, frames[2].wrist_quat)
    assert np.linalg.norm(frames[3].wrist_pos) > 0.03
    assert glove.n_reports == 4 and decoder is not None and decoder.n_tracked == 3


def test_reconnect_to_another_tower_keeps_the_pose_and_warns() -> None:
    good = [encode_report([1] * 5, [0.05, 0.02, 0.03], [1, 0, 0, 0]) for _ in range(3)]
    empty = pack_report([1] * 5, 0, [], [])
    fake = FakeP5([*good, Unplug(0.3), empty], rate_hz=200)
    events: list[SourceStatus] = []
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05,
                    on_status=events.append)
    with glove:
        time.sleep(0.1)
        fake.feature6 = bytes.fromhex("06 00 00 00 00 50")  # another tower: D = 8.0 in
        frames = drain(glove, fake)
    assert [f.tracked for f in frames] == [True, True, True, False]
    np.testing.assert_array_equal(frames[3].wrist_pos, frames[2].wrist_pos)
    assert glove.geometry is not None and glove.geometry.separation == pytest.approx(0.2032)
    assert glove.n_reports == 4
    assert any(e.kind == "warning" and "changed on reconnect" in e.message for e in events)


# -- close and reopen (findings: the device left open; a source that could not be reopened) -------
def test_close_during_a_slow_reconnect_closes_the_device_and_restores_the_mouse() -> None:
    rep = encode_report([1] * 5, [0, 0, 0], [1, 0, 0, 0])
    fake = FakeP5([rep] * 3 + [Unplug(0.05)] + [rep] * 3, rate_hz=100)
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05)
    glove.open()
    fake.feature_delay_s = 1.2  # after the first open: libusb's control timeout, say
    time.sleep(0.3)  # unplugged; the reader is inside the slow reconnect
    t0 = time.monotonic()
    glove.close()
    assert time.monotonic() - t0 < glove.close_timeout_s
    assert not glove.connected and glove._dev is None
    assert fake.mouse_mode == 0x01  # the user's mode
    assert fake.concurrent_calls == 0
    assert not glove.still_closing and glove._thread is None


def test_close_that_cannot_stop_in_time_says_so_and_the_reader_cleans_up() -> None:
    rep = encode_report([1] * 5, [0, 0, 0], [1, 0, 0, 0])
    fake = FakeP5([rep] * 3 + [Unplug(0.05)] + [rep] * 3, rate_hz=100)
    events: list[SourceStatus] = []
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05,
                    close_timeout_s=0.2, on_status=events.append)
    glove.open()
    fake.feature_delay_s = 1.0
    time.sleep(0.3)
    glove.close()
    assert glove.still_closing
    assert events[-1].kind == "warning" and "did not stop within 0.2 s" in events[-1].message
    with pytest.raises(DeviceError, match="still stuck"):
        glove.open()
    th = glove._thread
    assert th is not None
    th.join(timeout=5.0)
    assert not glove.still_closing and not glove.connected and glove._dev is None
    assert fake.mouse_mode == 0x01 and fake.concurrent_calls == 0
    fake.feature_delay_s = 0.0
    with glove:  # the stuck session is over: a new one opens
        assert glove.connected


def test_reopen_starts_a_new_session() -> None:
    fake = FakeP5(numbered(400), rate_hz=400)
    glove = P5Glove(hid_module=FakeHidModule(fake))
    with glove:
        first = [glove.read(timeout=0.5) for _ in range(20)]
        time.sleep(0.1)  # more frames queue up, unread
    assert all(f is not None for f in first)
    delivered = fake.delivered
    with glove:
        assert not glove.ended
        frames = drain(glove, fake)
        assert not glove.ended and glove._thread is not None and glove._thread.is_alive()
    assert glove.ended
    nums = [number(f) for f in frames]
    assert nums == list(range(delivered, 400))  # nothing stale from the first session, nothing lost
    assert frames[0].t < 0.05  # time starts again
    assert glove.n_reports == 400 - delivered


# -- mouse mode (finding: the user's setting could be lost) ---------------------------------------
def test_mouse_mode_survives_transient_read_errors_and_is_restored_once() -> None:
    fake = FakeP5([*numbered(5), ReadError(), *numbered(5, 5)], rate_hz=200)
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05)
    with glove:
        frames = drain(glove, fake)
        assert fake.sent == [MOUSE_OFF, MOUSE_OFF]  # not switched on in between
    assert [number(f) for f in frames] == list(range(10))
    assert fake.sent == [MOUSE_OFF, MOUSE_OFF, MOUSE_ON] and fake.mouse_mode == 0x01


def test_mouse_mode_read_failures_retry_and_never_capture_our_own_setting() -> None:
    # GET 5 fails on every try of the first open: the mode is left alone (warning), and read later
    fake = FakeP5([*numbered(3), Unplug(0.2), *numbered(3, 3)], rate_hz=200,
                  feature_failures={5: 3})
    events: list[SourceStatus] = []
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05,
                    on_status=events.append)
    with glove:
        assert fake.sent == []
        frames = drain(glove, fake)
        assert fake.sent == [MOUSE_OFF]  # captured on the reconnect, before we changed anything
    assert len(frames) == 6 and fake.mouse_mode == 0x01
    assert any(e.kind == "warning" and "mouse mode" in e.message for e in events)
    # two failures, then an answer of 5 bytes (the notes' table): the retry captures it
    fake = FakeP5(numbered(3), feature_failures={5: 2}, feature5_len=5)
    with P5Glove(hid_module=FakeHidModule(fake)) as glove:
        drain(glove, fake)
        assert fake.sent == [MOUSE_OFF]
    assert fake.mouse_mode == 0x01 and glove.warnings == []


def test_mouse_mode_off_stays_off() -> None:
    fake = FakeP5([*numbered(3), Unplug(0.2), *numbered(3, 3)], rate_hz=200, mouse_mode=0xFF)
    with P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05) as glove:
        drain(glove, fake)
    assert MOUSE_ON not in fake.sent and fake.mouse_mode == 0xFF


def test_cli_record_explains_what_the_driver_skipped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import argparse
    import sys

    from simglove.cli_glove import register

    monkeypatch.setenv("SIMGLOVE_CONFIG_DIR", str(tmp_path / "cfg"))
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers(dest="cmd", required=True))

    def cli(*argv: str) -> int:
        args = ap.parse_args(list(argv))
        return int(args.func(args))

    # nothing usable: the error says why, and a stall warning came while recording
    monkeypatch.setitem(sys.modules, "hid", FakeHidModule(FakeP5([b"\x55" + bytes(23)] * 400,
                                                                 rate_hz=200)))
    assert cli("record", "--glove", "p5", "--out", str(tmp_path / "a.npz"), "--seconds", "1.5") == 2
    err = capsys.readouterr().err
    assert "no frames arrived from p5" in err and "ID other than 1" in err
    assert "warning: no usable report from the glove for 1.0 s" in err
    # some junk among good reports: recorded, and the skipped reads are reported
    script = [b"\x55" + bytes(23) if k % 10 == 0 else r for k, r in enumerate(numbered(100))]
    monkeypatch.setitem(sys.modules, "hid", FakeHidModule(FakeP5(script, rate_hz=500)))
    assert cli("record", "--glove", "p5", "--out", str(tmp_path / "b.npz"), "--seconds", "0.6") == 0
    err = capsys.readouterr().err
    assert "warning: the p5 driver: 90 report(s) decoded" in err and "10 report(s) with an ID" in err
    # calibrating a UDP stream is refused: its flex is already scaled
    assert cli("calibrate", "--glove", "udp:9000") == 2
    assert "calibrate in the sender" in capsys.readouterr().err


def test_a_failed_open_during_a_reconnect_does_not_switch_the_mouse_on() -> None:
    # The glove drops out; the first reconnect attempt fails at GET 6 (after our mouse-off went out on
    # the first open), the next succeeds. The failed attempt used to restore the mouse mode (05 01) in
    # the middle of the session; only the close restores it, once.
    fake = FakeP5([*numbered(3), Unplug(0.2), *numbered(3, 3)], rate_hz=200)
    glove = P5Glove(hid_module=FakeHidModule(fake), reconnect=True, retry_s=0.05)
    with glove:
        fake.feature_failures[6] = 1  # the next open's GET 6 fails once
        frames = drain(glove, fake)
        assert MOUSE_ON not in fake.sent
    assert len(frames) == 6
    assert fake.sent.count(MOUSE_ON) == 1 and fake.sent[-1] == MOUSE_ON and fake.mouse_mode == 0x01
