"""Recording that loses nothing: an append-only journal, finalised atomically into a take.

While recording, frames go to ``OUT.partial`` (the *journal*): a magic line, one JSON metadata line,
then chunks ``b"CK" + uint32 n + uint32 crc32 + n records`` (little-endian, :data:`RECORD_DTYPE`).
A chunk is written and flushed to the OS at least every ``flush_s`` (0.1 s), and fsynced at least
every ``fsync_s`` (0.5 s). A killed process therefore loses at most the last ``flush_s`` of frames
(none that were reported flushed); a power cut at most ``fsync_s``. At the end the journal is read
back, saved as ``OUT`` (.npz, atomic rename) and deleted. A journal left behind by a crash is
turned into a take by :func:`recover` (``simglove take recover OUT.partial``); a torn last chunk is
detected by its length and CRC and dropped, a damaged chunk inside is skipped (the chunks after it are
kept), and frames a take cannot hold (a NaN) are dropped, not fatal; a recording never overwrites a
file.

``python -m simglove.glove.recorder --source SPEC --out PATH [--seconds S]`` records and prints
``flushed N`` after every chunk (used by the kill test).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import struct
import sys
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simglove.errors import DeviceError, GloveError, OutputError, SimgloveError, TakeFormatError
from simglove.glove.source import GloveFrame, GloveSource
from simglove.glove.take import FORMAT_VERSION, GloveTake, check_calibration, measured_rate, save_take

MAGIC = b"SIMGLOVE-JOURNAL 1\n"
_CHUNK = struct.Struct("<2sII")
RECORD_DTYPE = np.dtype(
    [
        ("t", "<f8"),
        ("flex", "<f8", (5,)),
        ("flex_raw", "<i4", (5,)),
        ("wrist_pos", "<f8", (3,)),
        ("wrist_quat", "<f8", (4,)),
        ("tracked", "u1"),
        ("buttons", "<i4"),
    ]
)


def partial_path(out: str | os.PathLike[str]) -> Path:
    """The journal path of a recording into ``out``."""
    return Path(f"{out}.partial")


class JournalWriter:
    """Append-only journal of frames (see module docstring). Refuses to overwrite a journal."""

    def __init__(
        self, path: str | os.PathLike[str], meta: dict, *, flush_s: float = 0.1,
        fsync_s: float = 0.5,
    ) -> None:
        self.path = Path(path)
        self.flush_s, self.fsync_s = float(flush_s), float(fsync_s)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._fh = open(self.path, "xb")  # noqa: SIM115 - held open for the recording
        except FileExistsError:
            raise GloveError(
                f"{self.path} exists (an interrupted recording?); recover it with "
                f"`simglove take recover {self.path}` or delete it"
            ) from None
        self._fh.write(MAGIC + json.dumps(meta).encode("utf-8") + b"\n")
        self._sync()
        self._buf: list[bytes] = []  # records (RECORD_DTYPE), checked by append
        self.n_frames = 0  # accepted
        self.n_flushed = 0  # written and flushed to the OS
        self.n_nonmonotonic = 0
        self.n_malformed = 0  # frames that fit no record (a source's bug): skipped, the rest kept
        self.last_malformed = ""
        self._last_t = -np.inf
        self._last_flush = self._last_fsync = time.monotonic()

    def _sync(self) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._last_fsync = time.monotonic()

    def append(self, f: GloveFrame) -> None:
        """Buffer one frame (flushed when due). A frame whose time is not after the last one's is
        counted in ``n_nonmonotonic``, one that fits no record (wrong shapes, a value of the wrong
        kind) in ``n_malformed``; both are skipped, never fatal: the frames around them are kept."""
        try:
            bad = [f"{k} has shape {np.shape(v)}, not {n}" for k, v, n in (
                ("flex", f.flex, (5,)), ("flex_raw", f.flex_raw, (5,)), ("wrist_pos", f.wrist_pos, (3,)),
                ("wrist_quat", f.wrist_quat, (4,)), ("t", f.t, ())) if np.shape(v) != n]
            if bad:
                raise ValueError("; ".join(bad))
            row = np.array((f.t, f.flex, f.flex_raw, f.wrist_pos, f.wrist_quat, f.tracked, f.buttons),
                           dtype=RECORD_DTYPE)
        except (TypeError, ValueError, OverflowError, AttributeError) as err:
            self.n_malformed += 1
            self.last_malformed = f"frame at t = {getattr(f, 't', '?')}: {err}"
            return
        if not row["t"] > self._last_t:
            self.n_nonmonotonic += 1
            return
        self._last_t = float(row["t"])
        self._buf.append(row.tobytes())
        self.n_frames += 1
        self.tick()

    def tick(self) -> bool:
        """Flush if due; returns whether a chunk was written."""
        now = time.monotonic()
        wrote = False
        if self._buf and now - self._last_flush >= self.flush_s:
            self.flush()
            wrote = True
        if now - self._last_fsync >= self.fsync_s:
            self._sync()
        return wrote

    def flush(self, fsync: bool = False) -> None:
        if self._buf:
            payload = b"".join(self._buf)
            self._fh.write(_CHUNK.pack(b"CK", len(self._buf), zlib.crc32(payload)) + payload)
            self._fh.flush()
            self.n_flushed += len(self._buf)
            self._buf.clear()
        self._last_flush = time.monotonic()
        if fsync:
            self._sync()

    def close(self) -> None:
        if not self._fh.closed:
            self.flush(fsync=True)
            self._fh.close()

    def write_error(self, err: OSError) -> OutputError:
        """The error to raise when writing the journal failed with ``err`` (a full disk): what it
        holds, and how to get the take out of it."""
        return OutputError(f"cannot write the journal {self.path} ({err.strerror or err}); the "
                           f"{self.n_flushed} frames flushed before are in it: free space, then "
                           f"`simglove take recover {self.path}`")

    def abandon(self) -> None:
        """Close the journal without writing what is buffered (after a write failed)."""
        self._buf.clear()
        with contextlib.suppress(OSError):
            self._fh.close()


@dataclass(frozen=True)
class JournalScan:
    """What a journal holds (:func:`scan_journal`).

    Attributes:
        meta: the metadata line.
        records: the frames of every intact chunk, :data:`RECORD_DTYPE`.
        torn_bytes: bytes of a torn last chunk (a recording killed mid-write), dropped.
        corrupt_bytes: bytes of damaged chunks *inside* the journal (a flipped bit), skipped: the
            chunks after them are kept.
        corrupt_chunks: how many such stretches were skipped.
    """

    meta: dict
    records: np.ndarray
    torn_bytes: int
    corrupt_bytes: int
    corrupt_chunks: int


def _chunk_at(data: bytes, pos: int) -> np.ndarray | None:
    """The records of an intact chunk starting at ``pos`` (tag, length and CRC check out), else None."""
    if pos + _CHUNK.size > len(data):
        return None
    tag, n, crc = _CHUNK.unpack_from(data, pos)
    size = n * RECORD_DTYPE.itemsize
    payload = data[pos + _CHUNK.size : pos + _CHUNK.size + size]
    if tag != b"CK" or len(payload) != size or zlib.crc32(payload) != crc:
        return None
    return np.frombuffer(payload, dtype=RECORD_DTYPE)


def scan_journal(path: str | os.PathLike[str]) -> JournalScan:
    """Read a journal: every intact chunk, also those after a damaged one (the scan resynchronises on
    the next chunk whose header and CRC check out); a torn tail is dropped and counted."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise TakeFormatError(f"{path}: cannot read journal ({err.strerror})") from None
    if not data.startswith(MAGIC):
        raise TakeFormatError(f"{path}: not a simglove recording journal")
    end = data.find(b"\n", len(MAGIC))
    try:
        meta = json.loads(data[len(MAGIC):end])
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise TakeFormatError(f"{path}: journal metadata is not JSON ({err})") from None
    if not isinstance(meta, dict):
        raise TakeFormatError(f"{path}: journal metadata must be a JSON object, got {type(meta).__name__}")
    pos, chunks, corrupt, stretches = end + 1, [], 0, 0
    while pos + _CHUNK.size <= len(data):
        rec = _chunk_at(data, pos)
        if rec is not None:
            chunks.append(rec)
            pos += _CHUNK.size + rec.nbytes
            continue
        nxt = data.find(b"CK", pos + 1)  # the next intact chunk, if any
        while nxt != -1 and _chunk_at(data, nxt) is None:
            nxt = data.find(b"CK", nxt + 1)
        if nxt == -1:
            break  # nothing intact follows: a torn (or damaged) tail
        corrupt += nxt - pos
        stretches += 1
        pos = nxt
    records = np.concatenate(chunks) if chunks else np.zeros(0, dtype=RECORD_DTYPE)
    return JournalScan(meta, records, len(data) - pos, corrupt, stretches)


def read_journal(path: str | os.PathLike[str]) -> tuple[dict, np.ndarray, int]:
    """``(metadata, records, n_lost_bytes)`` of a journal (:func:`scan_journal`; the lost bytes are a
    torn tail's and any damaged chunks')."""
    sc = scan_journal(path)
    return sc.meta, sc.records, sc.torn_bytes + sc.corrupt_bytes


def valid_frames(rec: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: the records a take can hold (finite, flex in [0, 1], unit wrist quaternion, time
    after every earlier kept frame's)."""
    ok = np.isfinite(rec["t"]) & np.isfinite(rec["flex"]).all(axis=1)
    ok &= np.isfinite(rec["wrist_pos"]).all(axis=1) & np.isfinite(rec["wrist_quat"]).all(axis=1)
    ok &= ((rec["flex"] >= 0.0) & (rec["flex"] <= 1.0)).all(axis=1)
    ok &= np.abs(np.linalg.norm(np.nan_to_num(rec["wrist_quat"]), axis=1) - 1.0) <= 1e-6
    t = np.where(ok, rec["t"], -np.inf)
    before = np.concatenate([[-np.inf], np.maximum.accumulate(t)[:-1]])
    return ok & (rec["t"] > before)


def journal_take(path: str | os.PathLike[str], scan: JournalScan | None = None) -> GloveTake:
    """The take held by a journal (``scan``: its :func:`scan_journal`, when already read): frames a
    take cannot hold (NaN, flex outside [0, 1], a non-unit quaternion, time not after the last kept
    frame's) are dropped, not fatal (:func:`valid_frames`)."""
    sc = scan_journal(path) if scan is None else scan
    meta, rec = sc.meta, sc.records
    if len(rec) == 0:
        raise TakeFormatError(f"{path}: the journal holds no frames")
    rec = rec[valid_frames(rec)]
    if len(rec) == 0:
        raise TakeFormatError(f"{path}: none of the journal's frames is valid (NaN or out of range)")
    try:
        return GloveTake(
            t=rec["t"], flex=rec["flex"], flex_raw=rec["flex_raw"], wrist_pos=rec["wrist_pos"],
            wrist_quat=rec["wrist_quat"], tracked=rec["tracked"].astype(bool),
            buttons=rec["buttons"], rate_hz=measured_rate(rec["t"], meta.get("rate_hz", 60.0)),
            device=meta.get("device", "unknown"), calibration=meta.get("calibration"),
            source=meta.get("source", ""), format_version=meta.get("format_version", 1),
        )
    except SimgloveError as err:
        raise TakeFormatError(f"{path}: {err}") from None


def recover(partial: str | os.PathLike[str], out: str | os.PathLike[str] | None = None, *,
            keep_journal: bool = False, scan: JournalScan | None = None) -> tuple[GloveTake, Path]:
    """Turn a journal into a take at ``out`` (default: the journal path minus ``.partial``; ``scan``:
    its :func:`scan_journal`, when already read). Never overwrites an existing file; the journal is
    deleted only when nothing but a torn tail was lost (damaged chunks or invalid frames: it is kept,
    as the evidence)."""
    partial = Path(partial)
    if out is None:
        name = str(partial)
        out = Path(name[: -len(".partial")] if name.endswith(".partial") else name + ".npz")
    if Path(out).exists():
        raise OutputError(f"{out} exists: recover into another path (--out) or move it away first")
    sc = scan_journal(partial) if scan is None else scan
    take = journal_take(partial, sc)
    path = save_take(take, out)
    lost = sc.corrupt_bytes > 0 or take.n_frames < len(sc.records)
    if not keep_journal and not lost:
        partial.unlink()
    return take, path


@dataclass
class RecordResult:
    """What :func:`record` did. ``stopped_by``: seconds, stop, interrupt, unplug, end."""

    take: GloveTake
    path: Path
    stopped_by: str
    error: str = ""
    n_dropped: int = 0
    n_malformed: int = 0
    last_malformed: str = ""


def record(
    source: GloveSource,
    out: str | os.PathLike[str],
    *,
    seconds: float | None = None,
    stop: threading.Event | None = None,
    on_progress: Callable[[int, float], None] | None = None,
    on_flush: Callable[[int], None] | None = None,
    flush_s: float = 0.1,
    fsync_s: float = 0.5,
) -> RecordResult:
    """Record ``source`` into ``out`` until ``seconds`` pass, ``stop`` is set, Ctrl-C, or the
    source ends or fails; every frame received is in the take (see module docstring)."""
    out = Path(out)
    if out.exists():
        raise OutputError(f"{out} exists: record into another path or move it away first")
    stop = stop or threading.Event()
    stopped_by, error = "end", ""
    with source:
        try:  # a calibration no take can hold is refused before the performance, not after it
            calibration = check_calibration(source.calibration)
        except SimgloveError as err:
            raise DeviceError(f"{source.device}: {err}; calibrate the glove again") from None
        meta = {"format_version": FORMAT_VERSION, "device": source.device,
                "rate_hz": source.rate_hz, "calibration": calibration.tolist(),
                "source": source.source_info or source.device,
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        writer = JournalWriter(partial_path(out), meta, flush_s=flush_s, fsync_s=fsync_s)
        start = time.monotonic()
        last_report = start
        reported = 0
        try:
            while True:
                if stop.is_set():
                    stopped_by = "stop"
                    break
                elapsed = time.monotonic() - start
                if seconds is not None and elapsed >= seconds:
                    stopped_by = "seconds"
                    break
                try:
                    frame = source.read(timeout=0.05)
                except OSError as err:  # a read that failed below the driver (EIO): the glove is gone
                    raise DeviceError(f"{type(err).__name__}: {err}") from None
                if frame is not None and seconds is not None and frame.t > seconds:
                    stopped_by = "seconds"  # the take's own clock: a file source reads faster than it
                    break
                if frame is not None:
                    writer.append(frame)
                elif source.ended:
                    break
                writer.tick()
                if on_flush is not None and writer.n_flushed != reported:
                    reported = writer.n_flushed
                    on_flush(reported)
                if on_progress is not None and time.monotonic() - last_report >= 0.5:
                    last_report = time.monotonic()
                    on_progress(writer.n_frames, elapsed)
        except DeviceError as err:
            stopped_by, error = "unplug", str(err)
        except OSError as err:  # the journal could not be written (a full disk): not the glove's fault
            raise writer.write_error(err) from None
        except KeyboardInterrupt:
            stopped_by = "interrupt"
        finally:
            try:
                writer.close()
            except OSError as err:  # the last chunk could not be written either: the journal keeps the rest
                writer.abandon()
                if sys.exc_info()[1] is None:  # nothing else on its way out: say so
                    raise writer.write_error(err) from None
            if on_flush is not None:
                on_flush(writer.n_flushed)
        n_dropped = int(getattr(source, "n_dropped", 0))
    if writer.n_frames == 0:
        writer.path.unlink(missing_ok=True)
        raise DeviceError(f"no frames arrived from {source.device}; nothing was recorded"
                          + (f" ({error})" if error else ""))
    take, path = recover(writer.path, out)
    return RecordResult(take, path, stopped_by, error, n_dropped, writer.n_malformed, writer.last_malformed)


def main(argv: list[str] | None = None) -> int:
    """Minimal recorder process (used by the kill test): prints ``ready`` and ``flushed N``."""
    ap = argparse.ArgumentParser(prog="python -m simglove.glove.recorder")
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=None)
    args = ap.parse_args(argv)
    from simglove.glove.source import open_source

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        src = open_source(args.source)
        src.open()  # bind / connect before saying "ready"
        print("ready", flush=True)
        res = record(src, args.out, seconds=args.seconds, stop=stop,
                     on_flush=lambda n: print(f"flushed {n}", flush=True))
    except SimgloveError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(f"saved {res.take.n_frames} {res.path}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
