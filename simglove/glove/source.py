"""Glove frames and the source interface every glove input implements.

A :class:`GloveSource` is a context manager and an iterator of :class:`GloveFrame`. File sources
replay a take; live sources (:class:`LiveSource`: the P5, the UDP stream, the virtual hand) run a
reader thread that fills a bounded queue, so the consumer never waits on the device for longer than
the ``timeout`` it passes to :meth:`GloveSource.read`.

:func:`open_source` builds a source from a spec string (``file:PATH``, ``PATH.npz``, ``p5``,
``udp:PORT``); :func:`register_source` adds prefixes (``virtual:SCENARIO``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.errors import GloveError, unknown_choice

#: Finger order of every ``(5,)`` / ``(T, 5)`` flex array.
FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

#: Raw range of the P5's 6-bit bend sensors: ``(5, 2)`` [straight, fist] counts, thumb..little.
P5_DEFAULT_CALIBRATION: NDArray[np.int32] = np.array([[0, 63]] * 5, dtype=np.int32)
P5_DEFAULT_CALIBRATION.setflags(write=False)

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
_IDENTITY.setflags(write=False)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


@dataclass(frozen=True)
class GloveFrame:
    """One glove sample.

    Attributes:
        t: seconds from take start (monotonic clock of the source).
        flex_raw: ``(5,)`` int sensor counts, thumb..little (P5: 0..63).
        flex: ``(5,)`` float bend in [0, 1], 0 straight, 1 fist (``flex_raw`` via the calibration).
        wrist_pos: ``(3,)`` wrist position, metres, take frame (glossary).
        wrist_quat: ``(4,)`` wrist orientation, unit wxyz, take frame.
        tracked: whether the wrist pose was measured this frame; when False, ``wrist_pos`` and
            ``wrist_quat`` repeat the last valid pose (origin / identity before the first).
        buttons: bit field (P5: A = 1, B = 2, C = 4, D = 8).

    Construction is kept cheap (sources make tens of thousands per second); the take validates.
    """

    t: float
    flex_raw: NDArray[np.int32]
    flex: NDArray[np.float64]
    wrist_pos: NDArray[np.float64]
    wrist_quat: NDArray[np.float64]
    tracked: bool
    buttons: int

    def __post_init__(self) -> None:
        # Cheap coercion only: arrays of the right dtype pass through untouched.
        for name, dtype in (
            ("flex_raw", np.int32),
            ("flex", np.float64),
            ("wrist_pos", np.float64),
            ("wrist_quat", np.float64),
        ):
            value = getattr(self, name)
            if type(value) is not np.ndarray or value.dtype != dtype:
                object.__setattr__(self, name, np.asarray(value, dtype=dtype))


    @classmethod
    def trusted(
        cls,
        t: float,
        flex_raw: NDArray[np.int32],
        flex: NDArray[np.float64],
        wrist_pos: NDArray[np.float64],
        wrist_quat: NDArray[np.float64],
        tracked: bool,
        buttons: int,
    ) -> GloveFrame:
        """Build without coercion, for decoders that already hold arrays of the right dtypes."""
        f = object.__new__(cls)
        f.__dict__.update(
            t=t, flex_raw=flex_raw, flex=flex, wrist_pos=wrist_pos, wrist_quat=wrist_quat,
            tracked=tracked, buttons=buttons,
        )
        return f


def normalise_flex(flex_raw: NDArray[Any], calibration: NDArray[Any]) -> NDArray[np.float64]:
    """Bend in [0, 1] from raw counts ``(..., 5)`` and a ``(5, 2)`` [straight, fist] calibration.

    ``flex = clip((raw - straight) / (fist - straight), 0, 1)``; a sensor whose counts fall as the
    finger bends (fist < straight) works too.
    """
    cal = np.asarray(calibration, dtype=np.float64)
    return np.clip((np.asarray(flex_raw) - cal[:, 0]) / (cal[:, 1] - cal[:, 0]), 0.0, 1.0)


@dataclass(frozen=True)
class SourceStatus:
    """An event of a live source, delivered in stream order: ``kind`` is ``"disconnected"`` or
    ``"reconnected"`` (the connection), ``"stalled"`` (no frame for the source's stall time; the
    recording goes on) and ``"resumed"`` (frames again), or ``"warning"`` (a problem that does not
    stop the stream, e.g. a mouse mode that could not be read). ``t``: ``time.monotonic()``, s."""

    kind: str
    message: str
    t: float


class GloveSource(ABC):
    """Base of every glove input: a context manager and an iterator of :class:`GloveFrame`.

    Attributes:
        rate_hz: nominal (or, for files, recorded) frame rate, Hz.
        device: device label stored in takes (``"p5"``, ``"udp:9000"``, ...).
        calibration: ``(5, 2)`` int [straight, fist] raw counts per finger, thumb..little.
    """

    rate_hz: float = 60.0
    device: str = "unknown"
    calibration: NDArray[np.int32] = P5_DEFAULT_CALIBRATION
    source_info: str = ""

    def open(self) -> None:
        """Acquire the device (no-op by default). Idempotent."""
        return None

    def close(self) -> None:
        """Release the device (no-op by default). Idempotent."""
        return None

    @abstractmethod
    def read(self, timeout: float | None = None) -> GloveFrame | None:
        """Next frame, or ``None`` if none came within ``timeout`` seconds (``None``: wait).

        Returns ``None`` at once when the source has :attr:`ended`. Raises
        :class:`~simglove.errors.DeviceError` when a device fails (frames before it come first).
        """

    @property
    def ended(self) -> bool:
        """True when no further frame will come (end of file, source closed, device gone)."""
        return False

    def __enter__(self) -> GloveSource:
        self.open()
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __iter__(self) -> Iterator[GloveFrame]:
        return self

    def __next__(self) -> GloveFrame:
        while True:
            frame = self.read(timeout=0.1)
            if frame is not None:
                return frame
            if self.ended:
                raise StopIteration


# -- registry ------------------------------------------------------------------------------------
SourceFactory = Callable[..., GloveSource]
_REGISTRY: dict[str, SourceFactory] = {}


def register_source(prefix: str, factory: SourceFactory) -> None:
    """Make ``open_source(f"{prefix}:ARG", **kw)`` call ``factory(ARG, **kw)`` (ARG may be "")."""
    if not prefix or ":" in prefix:
        raise GloveError(f"source prefix must be a non-empty word without ':', got {prefix!r}")
    _REGISTRY[prefix] = factory


def source_prefixes() -> list[str]:
    """Registered spec prefixes, for help texts."""
    return sorted(_REGISTRY)


def open_source(spec: str, **kwargs: Any) -> GloveSource:
    """Build (not yet open) the source named by ``spec``.

    ``file:PATH`` or ``PATH.npz`` (a take), ``p5`` or ``p5:HIDPATH``, ``udp:PORT``, plus whatever
    :func:`register_source` added. Keyword arguments go to the factory.
    """
    prefix, _, arg = spec.partition(":")
    if prefix in _REGISTRY:
        return _REGISTRY[prefix](arg, **kwargs)
    if spec.lower().endswith((".npz", ".csv")) or Path(spec).is_file():
        return _REGISTRY["file"](spec, **kwargs)
    named = [f"{p}:..." for p in _REGISTRY if p != "virtual"]
    raise GloveError(unknown_choice("glove source", spec, [*named, "virtual:SCENARIO (the virtual hand)",
                                                           "PATH.npz or PATH.csv (a take file)"]))


def _file_factory(arg: str, **kw: Any) -> GloveSource:
    from simglove.glove.file import FileSource

    return FileSource(arg, **kw)


def _p5_factory(arg: str, **kw: Any) -> GloveSource:
    from simglove.glove.p5 import P5Glove

    return P5Glove(path=arg.encode() if arg else None, **kw)


def _udp_factory(arg: str, **kw: Any) -> GloveSource:
    from simglove.glove.udp import UdpSource

    try:
        port = int(arg)
    except ValueError:
        raise GloveError(f"udp source needs a port number, e.g. udp:9000, got {arg!r}") from None
    return UdpSource(port, **kw)



def __getattr__(name: str) -> Any:
    """``source.LiveSource`` (defined in :mod:`simglove.glove.live`, loaded on first use)."""
    if name == "LiveSource":
        from simglove.glove.live import LiveSource

        return LiveSource
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


register_source("file", _file_factory)
register_source("p5", _p5_factory)
register_source("udp", _udp_factory)

__all__ = [
    "FINGERS",
    "P5_DEFAULT_CALIBRATION",
    "GloveFrame",
    "GloveSource",
    "SourceStatus",
    "normalise_flex",
    "open_source",
    "register_source",
    "source_prefixes",
]
