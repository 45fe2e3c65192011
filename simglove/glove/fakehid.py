"""A scriptable fake of the ``hid`` module and a P5 behind it, for tests and demos.

It implements exactly what :mod:`simglove.glove.p5` calls: ``hid.enumerate()``, ``hid.device()``
and, on the device, ``open_path``, ``open``, ``read(size, timeout_ms)``, ``get_feature_report``,
``send_feature_report``, ``set_nonblocking`` and ``close``.

A :class:`FakeP5` plays a *script*: each item is a report to deliver (bytes or a list of ints, of
any length or report ID: garbage is allowed), :class:`Stall` (reads time out for a while),
:class:`ReadError` (one read fails, the glove stays) or :class:`Unplug` (reads raise ``OSError``
and ``open_path`` fails for ``down_s`` seconds, after which the glove is "replugged" and the script
continues). After the script, reads time out and
:attr:`FakeP5.finished` is set.

What a real glove may do and the driver must cope with, as options of :class:`FakeP5`:
``packet_size`` (reports arrive as several short reads, one per USB packet, as hidapi's libusb
backend returns them), ``feature5_len`` (the notes disagree on the size of feature 5),
``feature_failures`` (feature reads that fail a few times) and ``feature_delay_s`` (slow feature
reads, e.g. libusb's 1 s control timeout). Calls that overlap on one device (hidapi forbids them)
are counted in :attr:`FakeP5.concurrent_calls`.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from simglove.glove.p5_geometry import DEFAULT_FEATURE6, DEFAULT_FEATURE12

P5_VID, P5_PID = 0x0D7F, 0x0100
DATA_PATH = b"fake-usb:1-1:1.1"
MOUSE_PATH = b"fake-usb:1-1:1.0"


@dataclass(frozen=True)
class Stall:
    """Reads time out (return ``[]``) for ``seconds``."""

    seconds: float


@dataclass(frozen=True)
class ReadError:
    """One read raises ``OSError`` (a transient USB error); the glove stays plugged and usable."""


@dataclass(frozen=True)
class Unplug:
    """The glove disappears for ``down_s`` seconds (``inf``: for good), then comes back."""

    down_s: float = 0.3


ScriptItem = bytes | bytearray | Sequence[int] | Stall | Unplug | ReadError


@dataclass
class FakeP5:
    """The fake glove's state, shared by every fake device opened on it.

    Args:
        script: what the glove does, in order (see module docstring).
        rate_hz: pacing of reports (0: as fast as read).
        feature6, feature12: bytes answered to GET 6 / GET 0x0C.
        two_interfaces: also enumerate the mouse interface (interface 0).
        mouse_mode: the glove's mouse mode byte (``0x01`` on, ``0xFF`` off); SET 5 changes it.
        packet_size: deliver each scripted report as reads of at most this many bytes (the USB
            packets of an interrupt endpoint; ``None``: whole reports).
        feature5_len: length of the answer to GET 5 (``05 mm`` padded with zeros).
        feature_failures: ``{report_id: n}``: the next ``n`` GETs of that feature raise ``OSError``.
        feature_delay_s: every feature GET takes this long (may be changed while running).
        hid_queue: emulate hidapi's libusb input queue of this many reads (hidapi keeps 30): when a
            reader calls ``read`` after a pause, the reports that ``rate_hz`` says arrived meanwhile
            are queued and all but the newest ``hid_queue`` reads (packets) are dropped, counted in
            :attr:`dropped_reads`. Needs ``rate_hz > 0``.
    """

    script: Iterable[ScriptItem] = ()
    rate_hz: float = 0.0
    feature6: bytes = DEFAULT_FEATURE6
    feature12: bytes = DEFAULT_FEATURE12
    two_interfaces: bool = True
    mouse_mode: int = 0x01
    packet_size: int | None = None
    feature5_len: int = 2
    feature_failures: dict[int, int] = field(default_factory=dict)
    feature_delay_s: float = 0.0
    hid_queue: int | None = None
    sent: list[bytes] = field(default_factory=list)
    dropped_reads: int = 0
    delivered: int = 0
    reads: int = 0
    opens: int = 0
    concurrent_calls: int = 0
    finished: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        self._items = list(self.script)
        self._pos = 0
        self._down_until = 0.0
        self._generation = 0
        self._lock = threading.Lock()
        self._next_time = 0.0
        self._stall_until: float | None = None
        self._pieces: list[bytes] = []
        if self.packet_size is not None and self.packet_size < 1:
            raise ValueError(f"packet_size must be >= 1 or None, got {self.packet_size}")

    # -- state used by the fake device ----------------------------------------------------------
    @property
    def plugged(self) -> bool:
        return time.monotonic() >= self._down_until

    def unplug(self, down_s: float = float("inf")) -> None:
        """Unplug now (from any thread); every open device dies."""
        with self._lock:
            self._down_until = time.monotonic() + down_s
            self._generation += 1

    def replug(self) -> None:
        with self._lock:
            self._down_until = 0.0

    def _split(self, data: bytes) -> list[bytes]:
        n = self.packet_size
        if n is None or len(data) <= n:
            return [data]
        return [data[i:i + n] for i in range(0, len(data), n)]

    def _overflow(self, pause_s: float) -> None:
        """hidapi's queue after a reader pause of ``pause_s``: only the newest ``hid_queue`` reads stay."""
        if self.hid_queue is None or self.rate_hz <= 0:
            return
        with self._lock:
            queue = list(self._pieces)  # the rest of the report being read
            pos, n = self._pos, int(pause_s * self.rate_hz)
            while n > 0 and pos < len(self._items) and not isinstance(
                self._items[pos], (Stall, Unplug, ReadError)
            ):
                queue += self._split(bytes(self._items[pos]))  # type: ignore[arg-type]
                pos, n = pos + 1, n - 1
            drop = len(queue) - self.hid_queue
            if drop <= 0:
                return
            self.dropped_reads += drop
            self.delivered += pos - self._pos
            self._pos = pos
            self._pieces = queue[drop:]

    def _next(self, generation: int, timeout_s: float) -> list[int] | None:
        """Next report for a device opened at ``generation``; None on timeout; OSError if dead."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                if generation != self._generation or not self.plugged:
                    self._pieces = []
                    raise OSError("read error (fake: device unplugged)")
                if self._pieces:
                    self.reads += 1
                    return list(self._pieces.pop(0))
                if self._pos >= len(self._items):
                    self.finished.set()
                    item: ScriptItem | None = None
                else:
                    item = self._items[self._pos]
                    if isinstance(item, Unplug):
                        self._pos += 1
                        self._down_until = time.monotonic() + item.down_s
                        self._generation += 1
                        raise OSError("read error (fake: device unplugged)")
                    if isinstance(item, ReadError):
                        self._pos += 1
                        raise OSError("read error (fake: transient)")
                    if isinstance(item, Stall):
                        if self._stall_until is None:
                            self._stall_until = time.monotonic() + item.seconds
                        if time.monotonic() >= self._stall_until:
                            self._stall_until = None
                            self._pos += 1
                            continue
                        item = None
                    else:
                        now = time.monotonic()
                        if self.rate_hz > 0 and now < self._next_time:
                            item = None
                        else:
                            self._pos += 1
                            self.delivered += 1
                            self._next_time = max(now, self._next_time) + (
                                1.0 / self.rate_hz if self.rate_hz > 0 else 0.0
                            )
                            data, *self._pieces = self._split(bytes(item))  # type: ignore[arg-type]
                            self.reads += 1
                            return list(data)
            if time.monotonic() >= deadline:
                return None
            time.sleep(min(0.002, max(0.0, deadline - time.monotonic())))


def _exclusive(method: Callable) -> Callable:
    """Count calls that overlap another call on the same device (hidapi is not thread-safe)."""

    @functools.wraps(method)
    def call(self: FakeHidDevice, *args: object, **kw: object) -> object:
        if not self._busy.acquire(blocking=False):
            with self._glove._lock:
                self._glove.concurrent_calls += 1
            return method(self, *args, **kw)
        try:
            return method(self, *args, **kw)
        finally:
            self._busy.release()

    return call


class FakeHidDevice:
    """Stands in for ``hid.device()`` (the subset of methods the P5 driver calls)."""

    def __init__(self, glove: FakeP5) -> None:
        self._glove = glove
        self._path: bytes | None = None
        self._generation = -1
        self.nonblocking = False
        self._busy = threading.Lock()
        self._read_end: float | None = None

    @_exclusive
    def open_path(self, path: bytes) -> None:
        if path not in (DATA_PATH, MOUSE_PATH):
            raise OSError(f"open failed (fake: no device at {path!r})")
        if not self._glove.plugged:
            raise OSError("open failed (fake: device unplugged)")
        self._path = path
        self._generation = self._glove._generation
        self._glove.opens += 1

    def open(
        self, vendor_id: int = 0, product_id: int = 0, serial_number: str | None = None
    ) -> None:
        if (vendor_id, product_id) != (P5_VID, P5_PID):
            raise OSError("open failed (fake: no such device)")
        self.open_path(MOUSE_PATH if self._glove.two_interfaces else DATA_PATH)

    def _check(self) -> None:
        if self._path is None:
            raise ValueError("not open")
        if self._generation != self._glove._generation or not self._glove.plugged:
            raise OSError("fake: device unplugged")

    @_exclusive
    def set_nonblocking(self, v: int | bool) -> int:
        self._check()
        self.nonblocking = bool(v)
        return 0

    @_exclusive
    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        self._check()
        if self._path == MOUSE_PATH:
            time.sleep(timeout_ms / 1000.0)
            return []
        timeout_s = 0.0 if self.nonblocking else (timeout_ms / 1000.0 if timeout_ms > 0 else 1e9)
        if self._read_end is not None:
            self._glove._overflow(time.monotonic() - self._read_end)
        try:
            out = self._glove._next(self._generation, timeout_s)
        finally:
            self._read_end = time.monotonic()
        return [] if out is None else out[:max_length]

    @_exclusive
    def get_feature_report(self, report_num: int, max_length: int) -> list[int]:
        self._check()
        if self._path == MOUSE_PATH:
            raise OSError("fake: the mouse interface has no feature reports")
        g = self._glove
        if g.feature_delay_s > 0:
            time.sleep(g.feature_delay_s)
        f5 = bytes([5, g.mouse_mode]).ljust(max(2, g.feature5_len), b"\0")
        answers = {6: g.feature6, 0x0C: g.feature12, 5: f5}
        if report_num not in answers:
            raise OSError(f"fake: feature report {report_num} not supported")
        with g._lock:
            if g.feature_failures.get(report_num, 0) > 0:
                g.feature_failures[report_num] -= 1
                raise OSError(f"fake: GET {report_num} failed (scripted)")
        return list(answers[report_num])[:max_length]

    @_exclusive
    def send_feature_report(self, buff: Sequence[int] | bytes) -> int:
        self._check()
        data = bytes(buff)
        self._glove.sent.append(data)
        if data[:1] == b"\x05" and len(data) >= 2:
            self._glove.mouse_mode = data[1]
        return len(data)

    @_exclusive
    def close(self) -> None:
        self._path = None


class FakeHidModule:
    """Stands in for the ``hid`` module: pass it as ``hid_module=`` to the P5 driver."""

    def __init__(self, glove: FakeP5 | None = None, *, others: Sequence[dict] = ()) -> None:
        self.glove = glove
        self.others = list(others)

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict]:
        found = list(self.others)
        g = self.glove
        if g is not None and g.plugged:
            base = {"vendor_id": P5_VID, "product_id": P5_PID, "serial_number": "",
                    "release_number": 0x0400, "manufacturer_string": "",
                    "product_string": "", "usage_page": 0x8C, "usage": 1}
            if g.two_interfaces:
                found.append({**base, "path": MOUSE_PATH, "interface_number": 0,
                              "usage_page": 1, "usage": 2})
            found.append({**base, "path": DATA_PATH, "interface_number": 1})
        return [d for d in found if vendor_id in (0, d["vendor_id"])
                and product_id in (0, d["product_id"])]

    def device(self) -> FakeHidDevice:
        if self.glove is None:
            raise OSError("fake: no glove")
        return FakeHidDevice(self.glove)
