"""The Essential Reality P5 glove through hidapi (``import hid``: the pip wheel's libusb backend).

The Linux kernel ignores the P5 (it is on ``hid_ignore_list``), so there is no hidraw node by
default; hidapi's libusb backend talks to the USB device directly and needs the udev rule in
``udev/99-p5glove.rules``. The glove shows two HID interfaces; data and feature reports use the
24-byte one (interface 1), the other is its built-in mouse.

At start the driver reads feature 0x0C (glove type, reference LEDs) and 6 (tower calibration),
reads the user's mouse mode (feature 5) once per session and switches it off (``05 FF``); closing
restores it. hidapi's libusb backend returns one USB packet per read, so if the interrupt endpoint
sends packets shorter than a report, reports arrive in pieces: :class:`ReportAssembler` puts them
back together. Reads that do not form a report are counted and skipped (:meth:`P5Glove.diagnostics`),
and the driver reports a ``"stalled"`` status when no report came for ``stall_s`` seconds.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from numpy.typing import ArrayLike

from simglove.errors import DeviceError, DeviceNotFoundError, DeviceUnpluggedError, ReportError
from simglove.glove.live import CLOSE_TIMEOUT_S, LiveSource
from simglove.glove.p5_codec import REPORT_ID, REPORT_LEN, P5Decoder
from simglove.glove.p5_geometry import FEATURE12_LEN, P5Geometry
from simglove.glove.p5_reports import INPUT_REPORT_IDS, ReportAssembler  # noqa: F401 (re-exported)
from simglove.glove.source import GloveFrame, SourceStatus

P5_VENDOR_ID = 0x0D7F
P5_PRODUCT_ID = 0x0100
P5_DATA_INTERFACE = 1
#: Feature report 5 is the mouse mode, ``05 mm``: 0x01 on, 0xFF off.
MOUSE_FEATURE = 0x05
MOUSE_OFF = bytes([MOUSE_FEATURE, 0xFF])
MOUSE_ON = bytes([MOUSE_FEATURE, 0x01])
#: Buffer size for feature reads: larger than any answer (0x0C is 62 bytes; report 5 is 2 or 5).
FEATURE_BUF = 255
#: Tries of GET 5 (mouse mode) before giving up on switching the mouse off.
MOUSE_READ_TRIES = 3
#: Nominal rate: the notes say 30 or 60 Hz; takes store the measured rate.
P5_NOMINAL_HZ = 60.0
#: Seconds without a usable report before a ``"stalled"`` status (reports come every 17-33 ms).
P5_STALL_S = 1.0
#: A reader that did not call hidapi for longer than this may have let hidapi's libusb backend drop
#: packets (its queue keeps the newest 30); a report half-read before such a gap is dropped. At the
#: P5's rate (<= 60 reports/s, <= 3 packets each: <= 180 packets/s) the queue holds ~167 ms; 0.15 s
#: leaves a margin and does not drop reports over a reader merely slowed by a busy machine.
READ_GAP_S = 0.15


def _hid_module(hid_module: Any = None) -> Any:
    if hid_module is not None:
        return hid_module
    try:
        import hid
    except ImportError as err:  # pragma: no cover - hidapi is a dependency
        raise DeviceError(f"hidapi is not installed (pip install hidapi): {err}") from None
    return hid


def is_p5(info: dict) -> bool:
    """Whether an ``hid.enumerate()`` entry is a P5 interface."""
    return (info.get("vendor_id"), info.get("product_id")) == (P5_VENDOR_ID, P5_PRODUCT_ID)


def list_devices(hid_module: Any = None) -> list[dict]:
    """Every HID device hidapi sees, each entry extended with ``is_p5`` and ``p5_data`` (the
    interface to open). Raises :class:`DeviceError` when hidapi itself fails."""
    hid = _hid_module(hid_module)
    try:
        found = [dict(d) for d in hid.enumerate()]
    except OSError as err:
        raise DeviceError(f"hidapi could not enumerate devices: {err}") from None
    p5_paths = _p5_candidates(found)
    for d in found:
        d["is_p5"] = is_p5(d)
        d["p5_data"] = bool(p5_paths) and d.get("path") == p5_paths[0]
    return found


def _p5_candidates(found: list[dict]) -> list[bytes]:
    """P5 paths, best first: interface 1, then interfaces of unknown number, then the rest."""
    p5 = [d for d in found if is_p5(d)]
    rank = {P5_DATA_INTERFACE: 0, -1: 1}
    p5.sort(key=lambda d: rank.get(int(d.get("interface_number", -1)), 2))
    return [d["path"] for d in p5]


def _bytes(data: Any) -> bytes:
    return bytes(bytearray(data))


class P5Glove(LiveSource):
    """Live P5 source.

    Args:
        path: hidapi path of the data interface; default: find it (:func:`list_devices`).
        hid_module: the ``hid`` module (default) or :class:`~simglove.glove.fakehid.FakeHidModule`.
        calibration: ``(5, 2)`` [straight, fist] raw counts per finger (default 0..63).
        mouse_off: switch the glove's mouse mode off while open (restored on close).
        read_timeout_ms: longest wait of one hidapi read, milliseconds.
        stall_s: seconds without a usable report before a ``"stalled"`` status (None: never).
        reconnect, retry_s, queue_size, on_status, close_timeout_s: see :class:`LiveSource`.

    Counters (per session, kept across reconnects): :attr:`n_reports` decoded, :attr:`n_bad_id`
    (whole reports with an ID other than 1), :attr:`n_bad_length` and :attr:`n_bad_fragments`
    (reads that formed no report, see :class:`ReportAssembler`); :meth:`diagnostics` words them.
    Problems that do not stop the stream are appended to :attr:`warnings` and sent as ``"warning"``
    statuses.
    """

    def __init__(
        self,
        path: bytes | None = None,
        *,
        hid_module: Any = None,
        calibration: ArrayLike | None = None,
        mouse_off: bool = True,
        reconnect: bool = False,
        retry_s: float = 0.5,
        queue_size: int = 4096,
        on_status: Callable[[SourceStatus], None] | None = None,
        read_timeout_ms: int = 100,
        stall_s: float | None = P5_STALL_S,
        close_timeout_s: float = CLOSE_TIMEOUT_S,
    ) -> None:
        super().__init__(
            queue_size=queue_size, reconnect=reconnect, retry_s=retry_s, on_status=on_status,
            stall_s=stall_s, close_timeout_s=close_timeout_s,
        )
        if not (isinstance(read_timeout_ms, int) and 0 < read_timeout_ms <= 1000):
            raise DeviceError(f"read_timeout_ms must be an integer in 1..1000 ms, got {read_timeout_ms!r}")
        self._hid = _hid_module(hid_module)
        self._path = path
        self.device = "p5"
        self.rate_hz = P5_NOMINAL_HZ
        self.calibration = P5Decoder(None, calibration).calibration
        self.mouse_off = mouse_off
        self.read_timeout_ms = read_timeout_ms
        self._dev: Any = None
        self._begin_session()

    # -- per-session state ----------------------------------------------------------------------
    def _begin_session(self) -> None:
        self.geometry: P5Geometry | None = None
        self.decoder: P5Decoder | None = None
        self.opened_path: bytes | None = None
        self.assembler = ReportAssembler()
        self.n_bad_id = 0
        self.last_bad_id: int | None = None
        self.warnings: list[str] = []
        self._ready: deque[GloveFrame] = deque()
        self._error: DeviceError | None = None
        self._mouse_was: int | None = None  # the user's mode, read before we first changed it
        self._mouse_touched = False  # whether this session sent MOUSE_OFF
        self._mouse_unknown_warned = False
        self._read_end: float | None = None
        self.n_read_gaps = 0

    @property
    def n_reports(self) -> int:
        """Reports decoded this session."""
        return 0 if self.decoder is None else self.decoder.n_reports

    @property
    def n_bad_length(self) -> int:
        """Reads longer than a report."""
        return self.assembler.n_bad_length

    @property
    def n_bad_fragments(self) -> int:
        """Short reads (pieces of reports) that formed no report."""
        return self.assembler.n_bad_fragments

    @property
    def n_skipped(self) -> int:
        """Every read or report skipped: wrong length, wrong ID, pieces that formed no report."""
        return self.assembler.n_skipped + self.n_bad_id

    def diagnostics(self) -> str:
        """One sentence: what came from the glove this session and what was skipped, and why."""
        a = self.assembler
        parts = [f"{self.n_reports} report(s) decoded"]
        if a.n_assembled:
            parts.append(f"{a.n_assembled} of them put together from pieces (short USB reads)")
        skipped = []
        if self.n_bad_id:
            skipped.append(f"{self.n_bad_id} report(s) with an ID other than {REPORT_ID} "
                           f"(last: 0x{self.last_bad_id:02x})")
        if a.n_bad_length:
            skipped.append(f"{a.n_bad_length} read(s) longer than {REPORT_LEN} bytes "
                           f"(last: {a.last_bad_length})")
        if a.n_bad_fragments:
            skipped.append(f"{a.n_bad_fragments} short read(s) that formed no {REPORT_LEN}-byte report "
                           f"({a.n_resyncs} resynchronisation(s), {self.n_read_gaps} after the reader "
                           "fell behind)")
        text = "; ".join(parts)
        return text + ("; skipped " + ", ".join(skipped) if skipped else "; nothing skipped")

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        self._status("warning", message)

    # -- LiveSource hooks -----------------------------------------------------------------------
    def _connect(self) -> None:
        paths = [self._path] if self._path else _p5_candidates(list_devices(self._hid))
        if not paths:
            raise DeviceNotFoundError(
                "no P5 glove found (USB 0d7f:0100); is it plugged in, and is the udev rule "
                "udev/99-p5glove.rules installed? `simglove devices` lists what hidapi sees"
            )
        errors = []
        for path in paths:
            try:
                self._open(path)
                return
            except (OSError, ValueError, DeviceError) as err:
                errors.append(f"{path!r}: {err}")
                if self.stopping:  # closing: the end of the session, so the mouse mode is restored
                    self._disconnect()
                else:  # mid-session (a reconnect): the mouse stays off, not on and off again
                    self._close_quietly()
            if self.stopping:
                break
        raise DeviceNotFoundError("could not open the P5 glove: " + "; ".join(errors))

    def _check_stop(self) -> None:
        if self.stopping:
            raise DeviceError("closing: the connection attempt was abandoned")

    def _open(self, path: bytes) -> None:
        dev = self._hid.device()
        dev.open_path(path)
        self._dev = dev
        self._check_stop()
        try:
            f12 = _bytes(dev.get_feature_report(0x0C, FEATURE_BUF))
        except OSError as err:
            raise DeviceError(f"not the P5 data interface (GET 0x0C failed: {err})") from None
        if len(f12) < FEATURE12_LEN:
            raise DeviceError(f"not the P5 data interface (GET 0x0C gave {len(f12)} bytes)")
        self._check_stop()
        try:
            f6 = _bytes(dev.get_feature_report(6, FEATURE_BUF))
        except OSError as err:
            raise DeviceError(f"GET 6 (tower calibration) failed: {err}") from None
        try:
            geometry = P5Geometry.from_features(f6, f12)
        except ReportError as err:
            raise DeviceError(f"P5 feature reports are malformed: {err}") from None
        self._check_stop()
        if self.mouse_off:
            self._switch_mouse_off(dev)
        dev.set_nonblocking(False)
        if self.decoder is None:
            self.decoder = P5Decoder(geometry, self.calibration)
        elif not self.decoder.geometry.same_as(geometry):  # another glove or tower: keep the pose
            self.decoder = self.decoder.with_geometry(geometry)
            self._warn("the glove's calibration (features 6 / 0x0C) changed on reconnect: another "
                       "glove or tower? positions before and after may not match")
        self.decoder.forget_readings()  # readings are stale after a gap
        self.assembler.reset()
        self._read_end = None
        self.geometry = geometry
        self.opened_path = path

    def _read_mouse_mode(self, dev: Any) -> tuple[int | None, str]:
        """The mouse mode byte (GET 5, ``05 mm``), trying :data:`MOUSE_READ_TRIES` times."""
        why = ""
        for _ in range(MOUSE_READ_TRIES):
            try:
                mode = _bytes(dev.get_feature_report(MOUSE_FEATURE, FEATURE_BUF))
            except OSError as err:
                why = f"GET 5 failed: {err}"
                continue
            if len(mode) >= 2 and mode[0] == MOUSE_FEATURE:
                return mode[1], ""
            why = f"GET 5 answered {mode.hex(' ') or 'nothing'}"
        return None, why

    def _switch_mouse_off(self, dev: Any) -> None:
        """Remember the user's mouse mode once per session (before we change it), then switch it off."""
        if self._mouse_was is None and not self._mouse_touched:
            self._mouse_was, why = self._read_mouse_mode(dev)
            if self._mouse_was is None:
                if not self._mouse_unknown_warned:
                    self._mouse_unknown_warned = True
                    self._warn(f"could not read the glove's mouse mode ({why}); leaving it as it is, so "
                               "the glove may move the pointer")
                return
        if self._mouse_was is None:
            return
        self._mouse_touched = True  # even a failed SET may have reached the glove
        try:
            dev.send_feature_report(MOUSE_OFF)
        except OSError as err:
            self._warn(f"could not switch mouse mode off: {err}")

    def _close_quietly(self) -> None:
        if self._dev is not None:
            with contextlib.suppress(Exception):
                self._dev.close()
        self._dev = None

    def _disconnect(self) -> None:
        """End of the session (or a failed open): restore the user's mouse mode, close the device."""
        if self._dev is not None and self._mouse_touched and self._mouse_was is not None:
            try:
                self._dev.send_feature_report(bytes([MOUSE_FEATURE, self._mouse_was]))  # the user's mode
            except Exception as err:
                self.warnings.append(f"could not restore mouse mode 0x{self._mouse_was:02x}: {err}")
        self._close_quietly()

    def _release_after_error(self) -> None:
        """The glove failed and a reconnect follows: close it, leave the mouse mode alone."""
        self._close_quietly()

    def _stall_message(self, silent_s: float) -> str:
        if self.n_skipped:
            return (f"no usable report from the glove for {silent_s:.1f} s ({self.diagnostics()}); "
                    "recording goes on")
        return (f"no reports from the glove for {silent_s:.1f} s: is it switched on (button D) and "
                "in view of the tower? recording goes on")

    def _resume_message(self, silent_s: float) -> str:
        return f"reports from the glove again after {silent_s:.1f} s"

    def _accept(self, reports: list[tuple[bytes, float]]) -> None:
        if self.decoder is None:
            raise DeviceUnpluggedError("P5 glove is not connected")
        for rep, t in reports:
            if rep[0] != REPORT_ID:
                self.n_bad_id += 1
                self.last_bad_id = rep[0]
                continue
            self._ready.append(self.decoder.decode(rep, t))

    def _produce(self) -> GloveFrame | None:
        if self._ready:
            return self._ready.popleft()
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        if self._dev is None or self.decoder is None:
            raise DeviceUnpluggedError("P5 glove is not connected")
        start = time.monotonic()
        if self._read_end is not None and start - self._read_end > READ_GAP_S and self.assembler.partial:
            # hidapi may have dropped packets meanwhile: a complete report stands, a partial one goes
            self.n_read_gaps += not self.assembler.complete
            self._accept(self.assembler.idle())
        try:
            data = self._dev.read(64, self.read_timeout_ms)
        except (OSError, ValueError) as err:
            self._read_end = time.monotonic()
            self._accept(self.assembler.idle())  # a report completed before the failure is kept
            error = DeviceUnpluggedError(f"P5 glove stopped answering ({err}): unplugged or switched off?")
            if not self._ready:
                raise error from None
            self._error = error
            return self._ready.popleft()
        self._read_end = time.monotonic()
        self._accept(self.assembler.feed(data, self._now) if data else self.assembler.idle())
        return self._ready.popleft() if self._ready else None


__all__ = ["MOUSE_OFF", "MOUSE_ON", "P5Glove", "ReportAssembler", "is_p5", "list_devices"]
