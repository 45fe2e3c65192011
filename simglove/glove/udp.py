"""``udp:PORT``: other gloves and bridges send one JSON datagram per frame to 127.0.0.1.

Datagram (UTF-8 JSON object, at most :data:`MAX_DATAGRAM` bytes)::

    {"t": 12.345, "flex": [0.1, 0.2, 0.3, 0.4, 0.5],
     "wrist_pos": [0.1, 0.0, 0.05], "wrist_quat": [1, 0, 0, 0], "buttons": 0}

``t`` (s, sender's clock, any origin) and ``flex`` (5 floats in [0, 1], thumb..little) are
required; ``wrist_pos`` (m) and ``wrist_quat`` (wxyz, normalised if within 1e-3 of unit) are
optional and must come together; ``tracked`` defaults to "a pose is present"; ``buttons`` to 0.
Frame time is ``t`` minus the first datagram's ``t``. Malformed datagrams and datagrams whose ``t``
is not after the previous one (late, duplicated or reordered) are counted and skipped.
``flex_raw`` is stored as ``round(1000 * flex)`` with calibration [0, 1000] per finger.
"""

from __future__ import annotations

import json
import math
import socket
from collections.abc import Callable

import numpy as np

from simglove.errors import DeviceError, DeviceNotFoundError
from simglove.glove.live import LiveSource
from simglove.glove.source import GloveFrame, SourceStatus

MAX_DATAGRAM = 2048
UDP_SCALE = 1000
UDP_CALIBRATION = np.array([[0, UDP_SCALE]] * 5, dtype=np.int32)
UDP_CALIBRATION.setflags(write=False)


class DatagramError(ValueError):
    """Internal: one malformed datagram (counted, never raised to the consumer)."""


def _finite_number(x: object) -> bool:
    """Whether ``x`` is a finite int or float (an integer too large for a float is not)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _floats(obj: dict, key: str, n: int) -> list[float]:
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise DatagramError(f"{key} must be a list of {n} numbers")
    out = []
    for x in v:
        if not _finite_number(x):
            raise DatagramError(f"{key} must hold finite numbers")
        out.append(float(x))
    return out


def parse_datagram(data: bytes) -> dict:
    """Validate one datagram; returns ``t, flex, wrist_pos, wrist_quat, tracked, buttons``."""
    try:
        obj = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatagramError(f"not JSON: {err}") from None
    except RecursionError:
        raise DatagramError("JSON nested too deeply") from None
    if not isinstance(obj, dict):
        raise DatagramError("not a JSON object")
    t = obj.get("t")
    if not _finite_number(t):
        raise DatagramError("t must be a finite number")
    flex = _floats(obj, "flex", 5)
    if any(not 0.0 <= f <= 1.0 for f in flex):
        raise DatagramError("flex values must lie in [0, 1]")
    has_pos, has_quat = "wrist_pos" in obj, "wrist_quat" in obj
    if has_pos != has_quat:
        raise DatagramError("wrist_pos and wrist_quat must come together")
    pos = quat = None
    if has_pos:
        pos = _floats(obj, "wrist_pos", 3)
        quat = _floats(obj, "wrist_quat", 4)
        n = math.sqrt(sum(q * q for q in quat))
        if abs(n - 1.0) > 1e-3:
            raise DatagramError(f"wrist_quat must be a unit quaternion (norm {n:.4f})")
        quat = [q / n for q in quat]
    tracked = obj.get("tracked", has_pos)
    if not isinstance(tracked, bool) or (tracked and not has_pos):
        raise DatagramError("tracked must be a boolean, and true only with a pose")
    buttons = obj.get("buttons", 0)
    if isinstance(buttons, bool) or not isinstance(buttons, int) or not 0 <= buttons < 2**31:
        raise DatagramError("buttons must be a non-negative integer")
    return {"t": float(t), "flex": flex, "wrist_pos": pos, "wrist_quat": quat,
            "tracked": tracked, "buttons": buttons}


class UdpSource(LiveSource):
    """Frames from JSON datagrams on ``host:port`` (loopback by default).

    Counters: :attr:`n_received`, :attr:`n_malformed` (with :attr:`last_error`),
    :attr:`n_out_of_order`. ``rate_hz`` is nominal (takes store the measured rate).
    """

    def __init__(
        self,
        port: int,
        *,
        host: str = "127.0.0.1",
        rate_hz: float = 60.0,
        queue_size: int = 4096,
        on_status: Callable[[SourceStatus], None] | None = None,
        reconnect: bool = False,
    ) -> None:
        super().__init__(queue_size=queue_size, reconnect=reconnect, on_status=on_status)
        if not 0 <= int(port) <= 65535:
            raise DeviceError(f"UDP port must be in 0..65535, got {port}")
        self.host = host
        self.port = int(port)
        self.device = f"udp:{port}"
        self.rate_hz = float(rate_hz)
        self.calibration = UDP_CALIBRATION
        self._sock: socket.socket | None = None
        self._begin_session()

    def _begin_session(self) -> None:
        """A new session (each :meth:`open`): counters, the sender's clock and the last pose start over,
        so a sender that restarted its clock is not dropped as out of order."""
        self.n_received = 0
        self.n_malformed = 0
        self.n_out_of_order = 0
        self.last_error = ""
        self._t_first: float | None = None
        self._t_last = -math.inf
        self._pos = np.zeros(3)
        self._quat = np.array([1.0, 0.0, 0.0, 0.0])

    @property
    def address(self) -> tuple[str, int]:
        """The bound address (port 0 binds a free port)."""
        return (self.host, self.port)

    def _connect(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError as err:
            sock.close()
            raise DeviceNotFoundError(
                f"cannot listen on udp {self.host}:{self.port} ({err.strerror})"
            ) from None
        sock.settimeout(0.1)
        self.port = sock.getsockname()[1]
        self.device = f"udp:{self.port}"
        self._sock = sock

    def _disconnect(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _produce(self) -> GloveFrame | None:
        if self._sock is None:
            raise DeviceError("UDP socket is closed")
        try:
            data = self._sock.recv(MAX_DATAGRAM + 1)
        except TimeoutError:
            return None
        except OSError as err:
            raise DeviceError(f"UDP receive failed: {err}") from None
        self.n_received += 1
        try:
            if len(data) > MAX_DATAGRAM:
                raise DatagramError(f"datagram longer than {MAX_DATAGRAM} bytes")
            d = parse_datagram(data)
        except DatagramError as err:
            self.n_malformed += 1
            self.last_error = str(err)
            return None
        if d["t"] <= self._t_last:
            self.n_out_of_order += 1
            return None
        self._t_last = d["t"]
        if self._t_first is None:
            self._t_first = d["t"]
        if d["tracked"]:
            self._pos = np.array(d["wrist_pos"])
            self._quat = np.array(d["wrist_quat"])
        flex = np.array(d["flex"])
        return GloveFrame(
            d["t"] - self._t_first,
            np.rint(flex * UDP_SCALE).astype(np.int32),
            flex,
            self._pos,
            self._quat,
            d["tracked"],
            d["buttons"],
        )


def send_frame(sock: socket.socket, address: tuple[str, int], t: float, flex: list[float],
               wrist_pos: list[float] | None = None, wrist_quat: list[float] | None = None,
               buttons: int = 0) -> None:
    """Send one datagram in the documented format (a helper for bridges and tests)."""
    msg: dict = {"t": t, "flex": list(flex), "buttons": buttons}
    if wrist_pos is not None and wrist_quat is not None:
        msg["wrist_pos"] = list(wrist_pos)
        msg["wrist_quat"] = list(wrist_quat)
    sock.sendto(json.dumps(msg).encode("utf-8"), address)
