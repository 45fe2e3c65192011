"""The simglove error family.

Every error the library raises on bad input is a :class:`SimgloveError`, so a caller (and the CLI) can
catch one type. Subclasses name the stage that failed; messages name the problem and, where there is a
choice, list the valid options.
"""

from __future__ import annotations

from collections.abc import Iterable


class SimgloveError(Exception):
    """Root of every error simglove raises on purpose."""


class ValidationError(SimgloveError, ValueError):
    """An argument or data object is malformed (wrong shape, NaN, out of range)."""


class BVHError(SimgloveError):
    """A BVH file could not be read or written. ``line`` is 1-based where known."""

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None) -> None:
        where = ""
        if path is not None:
            where += f"{path}"
        if line is not None:
            where += f":{line}" if where else f"line {line}"
        super().__init__(f"{where}: {message}" if where else message)
        self.path = path
        self.line = line


class SkeletonError(SimgloveError):
    """A skeleton lacks joints the operation needs, or its naming is not recognised."""


class ModelError(SimgloveError):
    """A MuJoCo model could not be built, loaded or found."""


class GloveError(SimgloveError):
    """Glove input failed: a device, a take file, a stream."""


class TakeFormatError(GloveError):
    """A glove take file is malformed."""


class DeviceError(GloveError):
    """A glove device is missing, unplugged, or answered garbage."""


class InvalidTakeError(TakeFormatError, ValidationError):
    """A ``GloveTake`` was built from malformed arrays (shape, dtype, NaN, range)."""


class DeviceNotFoundError(DeviceError):
    """No glove device of the requested kind is connected (or it cannot be opened)."""


class DeviceUnpluggedError(DeviceError):
    """A glove that was streaming stopped answering (unplugged, powered off, read error)."""


class ReportError(DeviceError):
    """A device report is malformed: wrong length, wrong report ID, undecodable bytes."""


class CalibrationError(GloveError):
    """A glove calibration is missing, malformed, or a finger did not move during calibration."""


class ScenarioError(SimgloveError):
    """A virtual-hand scenario is unknown or malformed."""


class MappingError(SimgloveError):
    """The capture or reproduction stage could not build or apply a mapping."""


class HopFitError(MappingError):
    """A two-footed hop could not be rebuilt physically (``simglove.body.hops``); the message names when."""


class RunFitError(MappingError):
    """A run could not be rebuilt physically (``simglove.body.runs``); the message names the leg and when."""


class SimulationError(SimgloveError):
    """Physics went wrong: NaN, instability, MuJoCo warnings."""


class RenderError(SimgloveError):
    """Offscreen rendering or video encoding failed."""


class OutputError(SimgloveError, OSError):
    """An output file (metrics, report, figure) could not be written; the message names the path."""


def unknown_choice(kind: str, value: object, options: Iterable[str]) -> str:
    """Format the standard "unknown X 'v'; valid: a, b, c" message."""
    opts = ", ".join(sorted(options))
    return f"unknown {kind} {value!r}; valid options: {opts}"


def is_number(v: object) -> bool:
    """Whether ``v`` is a finite real number (Python's or numpy's; a ``bool`` is not): the one test
    behind every "must be a number" check at the library's boundaries."""
    import math
    from numbers import Real

    return not isinstance(v, bool) and isinstance(v, Real) and math.isfinite(v)


def check_nonnegative(what: str, obj: object, names: Iterable[str]) -> None:
    """Raise :class:`ValidationError` unless each attribute ``names`` of ``obj`` is a finite number >= 0
    (``None`` passes: an optional field left unset); ``what`` names the object in the message."""
    for name in names:
        v = getattr(obj, name)
        if v is None:
            continue
        if not is_number(v) or v < 0:
            raise ValidationError(f"{what} {name} must be a finite number >= 0, got {v!r}")


#: Accepted frame rates (Hz) of motions and trajectories: a frame time of 1 s (the BVH reader's
#: longest) to 1 us.
FPS_RANGE = (1.0, 1e6)


def check_fps(fps: object, what: str = "fps") -> float:
    """``fps`` as a float, or :class:`ValidationError` unless it is a number in :data:`FPS_RANGE` (a rate
    far below 1 Hz is most often a frame time passed as the rate)."""
    import math

    try:
        if isinstance(fps, bool):
            raise TypeError("a bool is not a rate")
        rate = float(fps)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValidationError(f"{what} must be a number (frames per second), got {fps!r}") from None
    lo, hi = FPS_RANGE
    if not math.isfinite(rate) or not lo <= rate <= hi:
        hint = (f" (a frame time of {1.0 / rate:.4g} s: was the frame time passed as the rate?)"
                if math.isfinite(rate) and 0.0 < rate < lo else "")
        raise ValidationError(f"{what} must be a frame rate from {lo:g} to {hi:g} Hz, got {fps!r}{hint}")
    return rate
