"""Recording that loses nothing: journal chunks, torn tails, recover, the kill test, the CLI."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from simglove.cli_glove import register
from simglove.errors import GloveError, OutputError, TakeFormatError
from simglove.glove.file import FileSource
from simglove.glove.recorder import (
    JournalWriter,
    journal_take,
    partial_path,
    read_journal,
    record,
    recover,
)
from simglove.glove.source import GloveFrame
from simglove.glove.take import GloveTake, load_take
from simglove.glove.udp import send_frame

REPO = Path(__file__).resolve().parents[1]
META = {"format_version": 1, "device": "test", "rate_hz": 50.0,
        "calibration": [[0, 63]] * 5, "source": "unit test"}


def frame(i: int) -> GloveFrame:
    raw = np.full(5, i % 64)
    return GloveFrame(i * 0.02, raw, raw / 63, np.array([i, 0, 0.0]), np.array([1.0, 0, 0, 0]),
                      i % 2 == 0, i % 8)


def synthetic_take(n: int = 200) -> GloveTake:
    return GloveTake.from_frames([frame(i) for i in range(n)], rate_hz=50.0, device="test")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="simglove")
    register(ap.add_subparsers(dest="command", required=True))
    return ap


def cli(*argv: str) -> int:
    args = parser().parse_args(list(argv))
    return int(args.func(args))


def test_journal_round_trip_and_torn_tail(tmp_path: Path) -> None:
    path = tmp_path / "j.partial"
    w = JournalWriter(path, META, flush_s=0.0)
    for i in range(100):
        w.append(frame(i))
    w.append(frame(50))  # time went backwards: dropped and counted
    w.close()
    assert w.n_frames == 100 and w.n_flushed == 100 and w.n_nonmonotonic == 1
    meta, rec, torn = read_journal(path)
    assert meta["device"] == "test" and len(rec) == 100 and torn == 0
    data = path.read_bytes()
    path.write_bytes(data[:-50])  # a torn last chunk (killed mid-write)
    _, rec2, torn2 = read_journal(path)
    assert len(rec2) == 99 and torn2 > 0
    take = journal_take(path)
    assert take.n_frames == 99 and take.tracked[::2].all()
    with pytest.raises(GloveError, match="recover"):
        JournalWriter(path, META)  # never overwrites a journal


def test_journal_rejects_garbage(tmp_path: Path) -> None:
    bad = tmp_path / "x.partial"
    bad.write_bytes(b"hello")
    with pytest.raises(TakeFormatError, match="not a simglove"):
        read_journal(bad)
    empty = tmp_path / "e.partial"
    JournalWriter(empty, META).close()
    with pytest.raises(TakeFormatError, match="no frames"):
        journal_take(empty)


def test_record_file_source_and_recover(tmp_path: Path) -> None:
    take = synthetic_take()
    out = tmp_path / "rec.npz"
    res = record(FileSource(take), out)
    assert res.stopped_by == "end" and not partial_path(out).exists()
    got = load_take(out)
    np.testing.assert_array_equal(got.flex_raw, take.flex_raw)
    np.testing.assert_array_equal(got.t, take.t)
    assert got.rate_hz == pytest.approx(50.0)


def test_record_seconds_and_stop(tmp_path: Path) -> None:
    src = FileSource(synthetic_take(), realtime=True, loop=True)
    t0 = time.monotonic()
    res = record(src, tmp_path / "a.npz", seconds=0.5)
    assert res.stopped_by == "seconds" and 0.4 < time.monotonic() - t0 < 2.0
    assert 5 <= res.take.n_frames <= 30  # 50 Hz for 0.5 s, paced by the wall clock
    # A file source reads far faster than its clock: --seconds is the take's time, not the wall's.
    fast = record(FileSource(synthetic_take()), tmp_path / "fast.npz", seconds=0.5)
    assert fast.stopped_by == "seconds" and fast.take.t[-1] <= 0.5 < fast.take.t[-1] + 0.04
    stop = threading.Event()
    stop.set()
    with pytest.raises(GloveError, match="no frames"):
        record(FileSource(synthetic_take(), realtime=True), tmp_path / "b.npz", stop=stop)
    assert not partial_path(tmp_path / "b.npz").exists()


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return int(port)


def test_kill_recording_subprocess_then_recover(tmp_path: Path) -> None:
    port = free_udp_port()
    out = tmp_path / "killed.npz"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "simglove.glove.recorder", "--source", f"udp:{port}",
         "--out", str(out)], stdout=subprocess.PIPE, text=True, env=env, cwd=REPO,
    )
    flushed = 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))
        reader.daemon = True
        reader.start()
        i = 0
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            send_frame(sock, ("127.0.0.1", port), i * 0.005, [(i % 100) / 100] * 5)
            i += 1
            time.sleep(0.002)
            counts = [int(x.split()[1]) for x in list(lines) if x.startswith("flushed")]
            if counts and counts[-1] >= 150:
                break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        reader.join(timeout=2)
        counts = [int(x.split()[1]) for x in lines if x.startswith("flushed")]
        flushed = counts[-1] if counts else 0
    finally:
        sock.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert flushed >= 150
    assert not out.exists() and partial_path(out).exists()
    assert cli("take", "recover", str(partial_path(out))) == 0
    take = load_take(out)
    assert flushed <= take.n_frames <= i
    np.testing.assert_allclose(np.diff(take.t), 0.005, atol=1e-9)  # no frame missing in between


def test_cli_record_udp_info_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    port = free_udp_port()
    out = tmp_path / "u.npz"

    def sender() -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        time.sleep(0.2)
        for i in range(40):
            send_frame(s, ("127.0.0.1", port), i / 100, [0.5] * 5, [0.0, 0.0, 0.1], [1, 0, 0, 0])
            if i == 20:
                s.sendto(b"garbage", ("127.0.0.1", port))  # skipped, and said so at the end
            time.sleep(0.005)
        s.close()

    th = threading.Thread(target=sender)
    th.start()
    assert cli("record", "--glove", f"udp:{port}", "--out", str(out), "--seconds", "1.0") == 0
    th.join()
    assert "skipped 1 malformed and 0 out-of-order datagram(s)" in capsys.readouterr().err
    take = load_take(out)
    assert 10 <= take.n_frames <= 40 and take.device == f"udp:{port}"
    assert cli("take", "info", str(out)) == 0
    text = capsys.readouterr().out
    assert "frames" in text and "tracking 100.0%" in text and "thumb" in text
    assert cli("take", "export-csv", str(out)) == 0
    assert out.with_suffix(".csv").is_file()
    assert cli("take", "info", str(tmp_path / "missing.npz")) == 2
    assert "error:" in capsys.readouterr().err
    assert cli("record", "--glove", "nope:1", "--out", str(tmp_path / "n.npz")) == 2


def test_recover_default_name(tmp_path: Path) -> None:
    path = tmp_path / "x.npz.partial"
    w = JournalWriter(path, META)
    for i in range(10):
        w.append(frame(i))
    w.close()
    take, out = recover(path)
    assert out == tmp_path / "x.npz" and take.n_frames == 10 and not path.exists()


def test_a_damaged_chunk_loses_only_its_own_frames_and_the_journal_is_kept(tmp_path: Path) -> None:
    """One flipped byte inside the journal used to end the read there (90 of 100 frames lost, and the
    journal then deleted). Now the scan skips the damaged chunk, keeps every chunk after it, and
    ``recover`` keeps the journal as evidence."""
    from simglove.glove.recorder import scan_journal

    path = tmp_path / "j.partial"
    w = JournalWriter(path, META, flush_s=1e9)
    for i in range(100):
        w.append(frame(i))
        if i % 10 == 9:
            w.flush()  # ten chunks of ten frames
    w.close()
    data = bytearray(path.read_bytes())
    first = data.find(b"CK")
    chunk = (len(data) - first) // 10
    data[first + 2 * chunk + 40] ^= 0xFF  # one byte inside the third chunk's payload
    path.write_bytes(bytes(data))
    sc = scan_journal(path)
    assert len(sc.records) == 90 and sc.corrupt_chunks == 1 and sc.corrupt_bytes == chunk
    assert sc.torn_bytes == 0
    take, out = recover(path)
    assert take.n_frames == 90 and out.exists() and path.exists()  # the journal is kept
    assert np.all(np.diff(take.t) > 0) and take.t[-1] == pytest.approx(99 * 0.02)


def test_an_invalid_frame_is_dropped_not_fatal_and_nothing_is_overwritten(tmp_path: Path) -> None:
    """A frame with NaN flex used to make the whole recording unsaveable (recover failed the same way);
    it is dropped and counted, the other 99 saved. A recording or a recovery never overwrites a file."""
    path = tmp_path / "n.partial"
    w = JournalWriter(path, META, flush_s=0.0)
    for i in range(100):
        f = frame(i)
        if i == 50:
            f = GloveFrame(f.t, f.flex_raw, np.full(5, np.nan), f.wrist_pos, f.wrist_quat, f.tracked,
                           f.buttons)
        w.append(f)
    w.close()
    take, out = recover(path, tmp_path / "n.npz")
    assert take.n_frames == 99 and 50 * 0.02 not in take.t.tolist() and path.exists()
    again = tmp_path / "again.partial"
    again.write_bytes(path.read_bytes())
    with pytest.raises(OutputError, match="exists"):
        recover(again, out)  # the take is there already: nothing is replaced
    assert load_take(out).n_frames == 99 and again.exists()
    with pytest.raises(OutputError, match="exists"):
        record(FileSource(out), out)  # record into an existing take: refused before anything starts


def test_cli_perform_on_udp_says_what_it_skipped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A live performance reports the datagrams it skipped, as ``record`` does."""
    from simglove.cli import main

    port = free_udp_port()
    mapping = tmp_path / "m.json"
    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk",
                 "--out", str(mapping)]) == 0

    def sender() -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        time.sleep(0.3)
        for i in range(60):
            send_frame(s, ("127.0.0.1", port), i / 60, [0.5 + 0.2 * np.sin(i / 5)] * 5, [0.0, 0.0, 0.1],
                       [1, 0, 0, 0])
            if i in (20, 30):
                s.sendto(b"garbage", ("127.0.0.1", port))
            time.sleep(0.01)
        s.close()

    th = threading.Thread(target=sender)
    th.start()
    capsys.readouterr()
    rc = main(["perform", "--mapping", str(mapping), "--glove", f"udp:{port}", "--seconds", "1.2",
               "--out", str(tmp_path / "e.bvh")])
    th.join()
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "skipped 2 malformed and 0 out-of-order datagram(s) (last: not JSON" in err


class _ListSource(FileSource):
    """A file source that plays given frames (possibly malformed ones) with a given calibration."""

    def __init__(self, take_path: Path, frames: list, calibration=None) -> None:
        super().__init__(take_path)
        self._frames = list(frames)
        if calibration is not None:
            self.calibration = calibration

    def read(self, timeout: float | None = None):
        return self._frames.pop(0) if self._frames else None

    @property
    def ended(self) -> bool:
        return not self._frames


def test_a_malformed_frame_from_a_source_loses_only_itself(tmp_path: Path, capsys) -> None:
    """A source's frame with four flex values used to fail the whole chunk it was buffered in: the
    journal then held none of the frames before it. It is skipped and counted; the 30 others are saved."""
    src_take = save_take_for(tmp_path)
    frames = [frame(i) for i in range(31)]
    f = frames[15]
    frames[15] = GloveFrame(f.t, f.flex_raw[:4], f.flex[:4], f.wrist_pos, f.wrist_quat, f.tracked, f.buttons)
    res = record(_ListSource(src_take, frames), tmp_path / "m.npz", flush_s=0.0)
    assert res.take.n_frames == 30 and res.n_malformed == 1
    assert "t = 0.3" in res.last_malformed and 15 * 0.02 not in res.take.t.tolist()
    assert load_take(tmp_path / "m.npz").n_frames == 30 and not partial_path(tmp_path / "m.npz").exists()
    from simglove.cli_glove import print_source_warnings

    print_source_warnings(FileSource(src_take), res)  # what record and perform say after the take
    assert "skipped 1 malformed frame(s) from the source (last: frame at t = 0.3" in capsys.readouterr().err


def test_a_calibration_no_take_can_hold_is_refused_before_recording(tmp_path: Path) -> None:
    from simglove.errors import DeviceError

    src_take = save_take_for(tmp_path)
    bad = np.array([[5, 5]] * 5)
    with pytest.raises(DeviceError, match=r"straight == fist .* calibrate the glove again"):
        record(_ListSource(src_take, [frame(i) for i in range(10)], calibration=bad), tmp_path / "c.npz")
    assert not (tmp_path / "c.npz").exists() and not partial_path(tmp_path / "c.npz").exists()


def save_take_for(tmp_path: Path) -> Path:
    from simglove.glove.take import save_take

    return save_take(synthetic_take(20), tmp_path / "src.npz")
