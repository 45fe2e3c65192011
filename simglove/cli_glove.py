"""Glove subcommands of the ``simglove`` CLI: record, devices, take (info/recover/export-csv),
calibrate. :func:`register` adds them to the main parser; each handler returns an exit code:
0 ok, 1 the device failed mid-way (what was recorded is saved), 2 bad input or a device error
(one ``error:`` line on stderr)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from simglove.cli import seconds_arg, seconds_or_zero_arg
from simglove.errors import CalibrationError, DeviceError, DeviceNotFoundError, SimgloveError
from simglove.glove.source import FINGERS, GloveSource, SourceStatus, open_source, source_prefixes

if TYPE_CHECKING:
    from simglove.glove.recorder import RecordResult


def _err(msg: str) -> None:
    print(f"simglove: error: {msg}", file=sys.stderr)


def _guard(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except SimgloveError as err:
            _err(str(err))
            return 2

    run.__name__ = fn.__name__
    run.__doc__ = fn.__doc__
    return run


def _status(st: SourceStatus) -> None:
    """Print a live source's status event on stderr (kinds: see :class:`~simglove.glove.live.LiveSource`)."""
    if st.kind == "disconnected":
        text = (f"glove unplugged: {st.message}\nwaiting for it to come back "
                "(Ctrl-C stops and saves what was recorded)...")
    elif st.kind == "reconnected":
        text = f"glove reconnected: {st.message}; recording goes on"
    elif st.kind == "resumed":
        text = f"glove: {st.message}"
    else:  # "stalled", "warning" and any kind added later
        text = f"warning: {st.message}"
    print(f"\n{text}", file=sys.stderr, flush=True)


def _driver_note(src: GloveSource) -> str:
    """What a driver with :meth:`diagnostics` (the P5) received and skipped; "" for other sources."""
    diagnostics = getattr(src, "diagnostics", None)
    if diagnostics is None:
        return ""
    note = f"the {src.device} driver: {diagnostics()}"
    if not getattr(src, "n_reports", 0) and not getattr(src, "n_skipped", 0):
        note += "; nothing at all came from the glove: is it switched on (button D)?"
    return note


def _noted(err: SimgloveError, src: GloveSource) -> SimgloveError:
    """``err`` with :func:`_driver_note` appended (same type), or ``err`` itself when there is none
    (other sources; "no glove found", where nothing was read)."""
    note = "" if isinstance(err, DeviceNotFoundError) else _driver_note(src)
    return type(err)(f"{err}; {note}") if note else err


def open_glove(spec: str, *, reconnect: bool = True, **extra: Any) -> GloveSource:
    """Build the source for ``--glove SPEC``; a P5 gets the user's calibration and reconnects."""
    prefix = spec.partition(":")[0]
    kw: dict[str, Any] = dict(extra)
    if prefix == "p5":
        from simglove.glove.calibration import load_calibration

        kw.setdefault("calibration", load_calibration("p5"))
        kw.setdefault("reconnect", reconnect)
    if prefix in ("p5", "udp"):
        kw.setdefault("on_status", _status)
    return open_source(spec, **kw)


@_guard
def cmd_record(args: argparse.Namespace) -> int:
    """Record a take from a glove, streaming every frame to disk."""
    from tqdm import tqdm

    from simglove.glove.recorder import record

    if args.seconds is not None and not args.seconds > 0:
        raise SimgloveError(f"--seconds must be positive, got {args.seconds}")
    src = open_glove(args.glove, reconnect=not args.no_reconnect)
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    fmt = "{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.0f} s{postfix}"
    bar = tqdm(total=args.seconds, desc=f"recording {args.glove}", file=sys.stderr,
               mininterval=0.5, bar_format=fmt if args.seconds else "{desc}: {postfix}")
    shown = [0.0]

    def progress(n: int, elapsed: float) -> None:
        bar.set_postfix_str(f"{n} frames", refresh=False)
        bar.update(elapsed - shown[0])
        shown[0] = elapsed

    try:
        res = record(src, args.out, seconds=args.seconds, stop=stop, on_progress=progress)
        progress(res.take.n_frames, args.seconds if res.stopped_by == "seconds" else shown[0])
    except DeviceError as err:  # e.g. "no frames arrived": say what the driver saw and skipped
        noted = _noted(err, src)
        if noted is err:
            raise
        raise noted from None
    finally:
        bar.close()
        signal.signal(signal.SIGTERM, old)
    tk = res.take
    print(f"saved {tk.n_frames} frames ({tk.duration:.1f} s, {tk.rate_hz:.1f} Hz, "
          f"tracked {tk.tracked.mean():.0%}) to {res.path}")
    print_source_warnings(src, res)
    if res.stopped_by == "unplug":
        _err(f"the glove failed ({res.error}); everything received before that is saved")
        return 1
    return 0


@_guard
def cmd_devices(args: argparse.Namespace) -> int:
    """List HID devices; mark the P5 and its data interface."""
    from simglove.glove.p5 import list_devices

    devs = list_devices()
    if not devs:
        print("no HID devices found (a P5 needs the udev rule; see docs/glove.md)")
        return 0
    for d in devs:
        mark = ""
        if d["is_p5"]:
            mark = "  <- P5 data interface (use --glove p5)" if d["p5_data"] else "  <- P5 (mouse)"
        name = " ".join(s for s in (d.get("manufacturer_string"), d.get("product_string")) if s)
        print(f"{d['vendor_id']:04x}:{d['product_id']:04x}  if {d.get('interface_number', -1):>2}"
              f"  {name or '-'}  {d['path'].decode(errors='replace')}{mark}")
    if not any(d["is_p5"] for d in devs):
        print("no P5 glove (0d7f:0100) among them")
    return 0


def take_summary(path: str) -> str:
    """The text of ``simglove take info``."""
    from simglove.glove.take import load_take

    tk = load_take(path)
    lines = [
        f"{path}: {tk.n_frames} frames, {tk.duration:.2f} s, {tk.rate_hz:.2f} Hz "
        f"(format {tk.format_version})",
        f"device {tk.device!r}" + (f", source {tk.source!r}" if tk.source else ""),
        f"tracking {tk.tracked.mean():.1%} of frames; buttons pressed in "
        f"{np.count_nonzero(tk.buttons):d} frames",
        "finger   flex min..max   raw min..max   calibration [straight, fist]",
    ]
    for i, name in enumerate(FINGERS):
        lines.append(
            f"{name:<8} {tk.flex[:, i].min():.2f}..{tk.flex[:, i].max():.2f}      "
            f"{tk.flex_raw[:, i].min():>4}..{tk.flex_raw[:, i].max():<4}      "
            f"{tk.calibration[i].tolist()}"
        )
    if tk.tracked.any():
        p = tk.wrist_pos[tk.tracked]
        lines.append("wrist range (m): " + ", ".join(
            f"{a} {p[:, k].min():+.3f}..{p[:, k].max():+.3f}" for k, a in enumerate("xyz")))
    return "\n".join(lines)


@_guard
def cmd_take_info(args: argparse.Namespace) -> int:
    """Print a take's summary."""
    print(take_summary(args.path))
    return 0


@_guard
def cmd_take_recover(args: argparse.Namespace) -> int:
    """Turn an interrupted recording's journal into a take."""
    from simglove.glove.recorder import recover, scan_journal

    sc = scan_journal(args.partial)
    tk, path = recover(args.partial, args.out, keep_journal=args.keep, scan=sc)
    notes = []
    if sc.torn_bytes:
        notes.append(f"dropped a torn last chunk of {sc.torn_bytes} bytes")
    if sc.corrupt_bytes:
        notes.append(f"skipped {sc.corrupt_chunks} damaged stretch(es) of {sc.corrupt_bytes} bytes inside "
                     "the journal")
    if tk.n_frames < len(sc.records):
        notes.append(f"dropped {len(sc.records) - tk.n_frames} invalid frame(s) (NaN, out of range or "
                     "out of time order)")
    if sc.corrupt_bytes or tk.n_frames < len(sc.records):
        notes.append(f"the journal {args.partial} is kept")
    print(f"recovered {tk.n_frames} frames ({tk.duration:.1f} s) to {path}"
          + "".join(f"; {n}" for n in notes))
    return 0


def print_source_warnings(src: GloveSource, result: RecordResult | None = None) -> None:
    """After a live session, say on stderr what the source skipped or warned of: frames the recorder
    dropped (``result``, the recording's) or could not store, a UDP stream's malformed and out-of-order
    datagrams, a P5's unusable reads, driver warnings not shown yet."""
    if result is not None and result.n_dropped:
        print(f"warning: {result.n_dropped} frames were dropped because the recorder fell behind",
              file=sys.stderr)
    if result is not None and result.n_malformed:
        print(f"warning: skipped {result.n_malformed} malformed frame(s) from the source (last: "
              f"{result.last_malformed})", file=sys.stderr)
    bad, late = getattr(src, "n_malformed", 0), getattr(src, "n_out_of_order", 0)
    if bad or late:  # a UDP stream's datagrams that were skipped
        why = f" (last: {src.last_error})" if bad and getattr(src, "last_error", "") else ""
        print(f"warning: skipped {bad} malformed and {late} out-of-order datagram(s){why}",
              file=sys.stderr)
    if getattr(src, "n_skipped", 0):  # a P5's reads that formed no usable report
        print(f"warning: {_driver_note(src)}", file=sys.stderr)
    shown_msgs = {st.message for st in getattr(src, "status_log", [])}
    for w in getattr(src, "warnings", []):  # driver warnings raised after the last status was shown
        if w not in shown_msgs:
            print(f"warning: {w}", file=sys.stderr)


@_guard
def cmd_take_export_csv(args: argparse.Namespace) -> int:
    """Export a take as CSV."""
    from simglove.cli_paths import refuse_existing_take
    from simglove.errors import OutputError
    from simglove.glove.take import load_take, take_to_csv

    out = Path(args.out) if args.out else Path(args.path).with_suffix(".csv")
    if out.suffix.lower() != ".csv":
        raise OutputError(f"--out {out}: a CSV take's name ends in .csv (load_take reads it by its suffix)")
    refuse_existing_take(out, "--out" if args.out else "the CSV (PATH with .csv; --out names another)")
    take_to_csv(load_take(args.path), out)
    print(f"wrote {out}")
    return 0


@_guard
def cmd_take_cut(args: argparse.Namespace) -> int:
    """Write a stretch of a take as a take of its own."""
    from simglove.glove.take import load_take, save_take

    tk = load_take(args.path).between(args.start, args.end)
    path = save_take(tk, args.out)
    print(f"wrote {tk.n_frames} frames ({tk.duration:.2f} s at {tk.rate_hz:.1f} Hz) to {path}")
    return 0


@_guard
def cmd_calibrate(args: argparse.Namespace) -> int:
    """Guided bend calibration (open hand, then fist), saved for this user."""
    from simglove.glove.calibration import run_calibration, save_calibration

    if not args.seconds > 0:
        raise SimgloveError(f"--seconds must be positive, got {args.seconds}")
    if args.glove.partition(":")[0] == "udp":
        raise CalibrationError(
            f"cannot calibrate {args.glove}: a UDP sender sends flex already scaled to [0, 1], and UDP "
            "takes use the fixed calibration [0, 1000]; calibrate in the sender, or use --glove p5 "
            "(or p5:HIDPATH)"
        )
    src = open_glove(args.glove, reconnect=False)
    with src:
        try:
            cal = run_calibration(src, seconds=args.seconds, settle_s=args.settle)
        except (CalibrationError, DeviceError) as err:
            noted = _noted(err, src)
            if noted is err:
                raise
            raise noted from None
        device = src.device
    path = save_calibration(cal, device)
    for name, (lo, hi) in zip(FINGERS, cal.tolist(), strict=True):
        print(f"{name:<7} straight {lo:>4}  fist {hi:>4}")
    print(f"saved calibration for {device!r} to {path}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``record``, ``devices``, ``take`` and ``calibrate`` to an argparse subparsers object."""
    specs = ", ".join(f"{p}:..." for p in source_prefixes())
    p = subparsers.add_parser("record", help="record a glove take (every frame goes to disk)",
                              description="Record a take from a P5 glove or a UDP stream. Frames are "
                              "journalled to OUT.partial as they arrive, so an unplugged glove or Ctrl-C "
                              "loses nothing; an existing OUT is never replaced.")
    p.add_argument("--glove", required=True, help=f"p5 or udp:PORT (registered: {specs})")
    p.add_argument("--out", required=True, help="take file to write (.npz, or .csv for text)")
    p.add_argument("--seconds", type=seconds_arg, default=None, help="stop after S seconds")
    p.add_argument("--no-reconnect", action="store_true",
                   help="stop (and save) when the glove unplugs instead of waiting for it")
    p.set_defaults(func=cmd_record)

    p = subparsers.add_parser("devices", help="list HID devices and mark a P5 glove",
                              description="List the HID devices hidapi sees; the P5's 24-byte data "
                              "interface (0d7f:0100) is marked. See docs/glove.md for the udev rule.")
    p.set_defaults(func=cmd_devices)

    p = subparsers.add_parser("take", help="inspect, recover or export glove takes")
    sub = p.add_subparsers(dest="take_command", metavar="{info,recover,export-csv,cut}", required=True)
    q = sub.add_parser("info", help="summary: duration, rate, finger ranges, tracking")
    q.add_argument("path", help="the take (.npz or .csv)")
    q.set_defaults(func=cmd_take_info)
    q = sub.add_parser("recover", help="rebuild a take from an interrupted recording")
    q.add_argument("partial", help="the OUT.npz.partial journal")
    q.add_argument("--out", default=None, help="take to write (default: PARTIAL minus .partial)")
    q.add_argument("--keep", action="store_true", help="keep the journal afterwards")
    q.set_defaults(func=cmd_take_recover)
    q = sub.add_parser("export-csv", help="write the take as CSV")
    q.add_argument("path", help="the take (.npz)")
    q.add_argument("--out", default=None, help="CSV path (default: PATH with .csv; never replaced)")
    q.set_defaults(func=cmd_take_export_csv)
    q = sub.add_parser("cut", help="write a stretch of a take (seconds from its first frame) as a new take",
                       description="Write the frames from --start to --end seconds (from the take's first "
                       "frame) as a take of its own, its clock starting at 0: to edit one part of a long "
                       "performance. The original is never changed; OUT is never an existing take.")
    q.add_argument("path", help="the take (.npz or .csv)")
    q.add_argument("--start", type=seconds_or_zero_arg, default=0.0, help="first second (default 0)")
    q.add_argument("--end", type=seconds_arg, default=None, help="last second (default: the end)")
    q.add_argument("--out", required=True, help="the new take (.npz, or .csv)")
    q.set_defaults(func=cmd_take_cut)

    p = subparsers.add_parser("calibrate", help="guided bend calibration: open hand, then fist",
                              description="Record the open hand, then the fist, and keep each finger's "
                              "range as the user's calibration (used by every later p5 session).")
    p.add_argument("--glove", default="p5", help="glove source spec (default p5)")
    p.add_argument("--seconds", type=seconds_arg, default=3.0,
                   help="seconds recorded per pose (default 3)")
    p.add_argument("--settle", type=seconds_or_zero_arg, default=1.0,
                   help="seconds to get into each pose (default 1)")
    p.set_defaults(func=cmd_calibrate)
