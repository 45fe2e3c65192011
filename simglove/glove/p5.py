"""The Essential Reality P5 glove through hidapi (``import hid``: the pip wheel's libusb backend).

The Linux kernel ignores the P5 (it is on ``hid_ignore_list``), so there is no hidraw node by
default; hidapi's libusb backend talks to the USB device directly and needs the udev rule in
``udev/99-p5glove.rules``. The glove shows two HID interfaces; data and feature reports use the
24-byte one (interface 1), the other is its built-in mouse.

At start the driver reads feature 0x0C (glove type, reference LEDs) and 6 (tower calibration),
reads and remembers the mouse mode (feature 5) and switches it off (``05 FF``); :meth:`close`
restores it. Reports whose length or ID is wrong are counted and skipped.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

from numpy.typing import ArrayLike

from simglove.errors import DeviceError, DeviceNotFoundError, DeviceUnpluggedError, ReportError
from simglove.glove.live import LiveSource
from simglove.glove.p5_codec import REPORT_ID, REPORT_LEN, P5Decoder
from simglove.glove.p5_geometry import FEATURE12_LEN, P5Geometry
from simglove.glove.source import GloveFrame, SourceStatus

P5_VENDOR_ID = 0x0D7F
P5_PRODUCT_ID = 0x0100
P5_DATA_INTERFACE = 1
MOUSE_OFF = bytes([0x05, 0xFF])
#: Nominal rate: the notes say 30 or 60 Hz; takes store the measured rate.
P5_NOMINAL_HZ = 60.0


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
        mouse_off: switch the glove's mouse mode off while open.
        reconnect, retry_s, queue_size, on_status: see :class:`LiveSource`.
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
    ) -> None:
        super().__init__(
            queue_size=queue_size, reconnect=reconnect, retry_s=retry_s, on_status=on_status
        )
        self._hid = _hid_module(hid_module)
        self._path = path
        self.device = "p5"
        self.rate_hz = P5_NOMINAL_HZ
        self.calibration = P5Decoder(None, calibration).calibration
        self.mouse_off = mouse_off
        self.read_timeout_ms = int(read_timeout_ms)
        self.geometry: P5Geometry | None = None
        self.decoder: P5Decoder | None = None
        self.opened_path: bytes | None = None
        self.n_bad_length = 0
        self.n_bad_id = 0
        self.warnings: list[str] = []
        self._dev: Any = None
        self._mouse_was: int | None = None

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
                self._close_quietly()
        raise DeviceNotFoundError("could not open the P5 glove: " + "; ".join(errors))

    def _open(self, path: bytes) -> None:
        dev = self._hid.device()
        dev.open_path(path)
        self._dev = dev
        try:
            f12 = _bytes(dev.get_feature_report(0x0C, 64))
        except OSError as err:
            raise DeviceError(f"not the P5 data interface (GET 0x0C failed: {err})") from None
        if len(f12) < FEATURE12_LEN:
            raise DeviceError(f"not the P5 data interface (GET 0x0C gave {len(f12)} bytes)")
        try:
            f6 = _bytes(dev.get_feature_report(6, 8))
        except OSError as err:
            raise DeviceError(f"GET 6 (tower calibration) failed: {err}") from None
        try:
            geometry = P5Geometry.from_features(f6, f12)
        except ReportError as err:
            raise DeviceError(f"P5 feature reports are malformed: {err}") from None
        if self.mouse_off:
            if self._mouse_was is None:  # remember the user's setting once, not our own "off"
                with contextlib.suppress(OSError):
                    mode = _bytes(dev.get_feature_report(5, 2))
                    self._mouse_was = mode[1] if len(mode) >= 2 else None
            try:
                dev.send_feature_report(MOUSE_OFF)
            except OSError as err:
                self.warnings.append(f"could not switch mouse mode off: {err}")
        dev.set_nonblocking(False)
        self.geometry = geometry
        if self.decoder is None or self.decoder.geometry is not geometry:
            self.decoder = P5Decoder(geometry, self.calibration)
        self.decoder.prev = [None] * len(self.decoder.prev)  # readings are stale after a gap
        self.opened_path = path

    def _close_quietly(self) -> None:
        if self._dev is not None:
            with contextlib.suppress(Exception):
                self._dev.close()
        self._dev = None

    def _disconnect(self) -> None:
        if self._dev is not None and self._mouse_was == 0x01:
            with contextlib.suppress(Exception):
                self._dev.send_feature_report(bytes([0x05, 0x01]))
        self._close_quietly()

    def _produce(self) -> GloveFrame | None:
        if self._dev is None or self.decoder is None:
            raise DeviceUnpluggedError("P5 glove is not connected")
        try:
            data = self._dev.read(64, self.read_timeout_ms)
        except (OSError, ValueError) as err:
            raise DeviceUnpluggedError(
                f"P5 glove stopped answering ({err}): unplugged or switched off?"
            ) from None
        if not data:
            return None
        if len(data) != REPORT_LEN:
            self.n_bad_length += 1
            return None
        if data[0] != REPORT_ID:
            self.n_bad_id += 1
            return None
        return self.decoder.decode(_bytes(data), self._now())
