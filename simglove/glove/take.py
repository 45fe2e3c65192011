"""The :class:`GloveTake`: the one glove data format, its ``.npz`` file and its CSV export.

Every key, dtype, shape and unit is documented in ``docs/glove.md``. Files are read with
``allow_pickle=False`` and validated on load; a malformed file raises
:class:`~simglove.errors.TakeFormatError` naming the file and the problem.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import InvalidTakeError, TakeFormatError, is_number
from simglove.files import atomic_write
from simglove.glove.source import FINGERS, P5_DEFAULT_CALIBRATION, GloveFrame

#: Version of the take layout written by this code; older versions are read, newer ones refused.
FORMAT_VERSION = 1
#: Value of the ``kind`` key, so a stray ``.npz`` is recognised as "not a take".
TAKE_KIND = "simglove.glove_take"
_QUAT_TOL = 1e-6
_FLEX_TOL = 1e-9

#: ``(key, dtype, trailing shape)`` of the per-frame arrays, in file and CSV order.
ARRAY_KEYS: tuple[tuple[str, type, tuple[int, ...]], ...] = (
    ("t", np.float64, ()),
    ("flex", np.float64, (5,)),
    ("flex_raw", np.int32, (5,)),
    ("wrist_pos", np.float64, (3,)),
    ("wrist_quat", np.float64, (4,)),
    ("tracked", np.bool_, ()),
    ("buttons", np.int32, ()),
)
_KINDS = {np.float64: "fiu", np.int32: "iuf", np.bool_: "biuf"}


#: How far (as a fraction) a take's ``rate_hz`` may differ from its frames' median rate.
RATE_TOL = 0.25


def check_calibration(calibration: ArrayLike) -> NDArray[np.int32]:
    """``calibration`` as a read-only ``(5, 2)`` int32 array of [straight, fist] counts per finger.

    Raises:
        InvalidTakeError: another shape, non-integer values, or straight == fist for a finger (the
            flex of that finger would divide by zero).
    """
    cal = _array("calibration", calibration, np.int32, (5, 2))
    if np.any(cal[:, 0] == cal[:, 1]):
        bad = [FINGERS[i] for i in np.flatnonzero(cal[:, 0] == cal[:, 1])]
        raise InvalidTakeError(f"calibration has straight == fist for {', '.join(bad)}")
    return cal


def _array(name: str, value: ArrayLike, dtype: type, shape: tuple[int, ...]) -> NDArray:
    a = np.asarray(value)
    if a.dtype.kind not in _KINDS[dtype]:
        raise InvalidTakeError(f"{name} must have a {np.dtype(dtype).name} dtype, got {a.dtype}")
    if a.shape != shape:
        raise InvalidTakeError(f"{name} must have shape {shape}, got {a.shape}")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        idx = np.argwhere(~np.isfinite(a))[0]
        raise InvalidTakeError(f"{name} has NaN/inf at index {tuple(int(i) for i in idx)}")
    if dtype is not np.float64 and a.dtype.kind == "f" and np.any(a != np.round(a)):
        raise InvalidTakeError(f"{name} must hold whole numbers (integers)")
    if dtype is np.bool_ and np.any((a != 0) & (a != 1)):
        raise InvalidTakeError(f"{name} must hold booleans (0/1)")
    lim = np.iinfo(np.int32)
    if dtype is np.int32 and a.size and (np.max(a) > lim.max or np.min(a) < lim.min):  # would wrap
        raise InvalidTakeError(f"{name} holds values beyond a 32-bit integer (largest {int(np.max(a))}, "
                               f"smallest {int(np.min(a))})")
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class GloveTake:
    """A glove recording: per-frame arrays plus metadata. Arrays are read-only after validation.

    Attributes:
        t: ``(T,)`` float64 seconds from take start, strictly increasing.
        flex: ``(T, 5)`` float64 bend in [0, 1] (0 straight, 1 fist), thumb..little.
        flex_raw: ``(T, 5)`` int32 sensor counts (P5: 0..63).
        wrist_pos: ``(T, 3)`` float64 metres, take frame (Z up, X toward the tower, Y left).
        wrist_quat: ``(T, 4)`` float64 unit wxyz, take frame.
        tracked: ``(T,)`` bool, wrist pose valid this frame. Untracked frames repeat the last valid
            pose (origin and identity before the first valid one).
        buttons: ``(T,)`` int32 button bit field.
        rate_hz: the frames' rate, Hz (nominal or measured; within :data:`RATE_TOL` of ``1 /
            median(diff(t))``: the mapper counts frames at this rate).
        device: device label (``"p5"``, ``"udp:9000"``, ``"virtual:..."``).
        calibration: ``(5, 2)`` int32 raw [straight, fist] counts per finger that produced ``flex``.
        source: free-form provenance (host, user, scenario, notes).
        format_version: layout version (:data:`FORMAT_VERSION`).
    """

    t: NDArray[np.float64]
    flex: NDArray[np.float64]
    flex_raw: NDArray[np.int32]
    wrist_pos: NDArray[np.float64]
    wrist_quat: NDArray[np.float64]
    tracked: NDArray[np.bool_]
    buttons: NDArray[np.int32]
    rate_hz: float
    device: str
    calibration: NDArray[np.int32]
    source: str = ""
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        t = np.asarray(self.t)
        if t.ndim != 1 or t.shape[0] == 0:
            raise InvalidTakeError(f"t must have shape (T>0,), got {t.shape}")
        T = t.shape[0]
        for name, dtype, shape in ARRAY_KEYS:
            object.__setattr__(self, name, _array(name, getattr(self, name), dtype, (T, *shape)))
        dt = np.diff(self.t)
        if np.any(dt <= 0.0):
            i = int(np.argmax(dt <= 0.0))
            raise InvalidTakeError(
                f"t must be strictly increasing; frame {i + 1} is at t = {float(self.t[i + 1]):.6g} s, "
                f"not after frame {i}'s {float(self.t[i]):.6g} s"
            )
        if np.any(self.flex < -_FLEX_TOL) or np.any(self.flex > 1.0 + _FLEX_TOL):
            frame = int(np.argwhere((self.flex < 0.0) | (self.flex > 1.0))[0, 0])
            raise InvalidTakeError(f"flex must lie in [0, 1]; frame {frame} is {self.flex[frame]}")
        norms = np.linalg.norm(self.wrist_quat, axis=1)
        if np.any(np.abs(norms - 1.0) > _QUAT_TOL):
            frame = int(np.argmax(np.abs(norms - 1.0) > _QUAT_TOL))
            raise InvalidTakeError(
                f"wrist_quat must be unit quaternions; frame {frame} has norm {norms[frame]:.6f}"
            )
        object.__setattr__(self, "calibration", check_calibration(self.calibration))
        try:
            rate = float(self.rate_hz)
        except (TypeError, ValueError):
            raise InvalidTakeError(f"rate_hz must be a number (Hz), got {self.rate_hz!r}") from None
        if not math.isfinite(rate) or rate <= 0.0:
            raise InvalidTakeError(f"rate_hz must be positive and finite, got {self.rate_hz!r}")
        if T >= 3:  # the frames' own rate: a wrong rate_hz would stretch every edit in time
            measured = measured_rate(self.t, rate)
            if abs(rate / measured - 1.0) > RATE_TOL:
                raise InvalidTakeError(
                    f"rate_hz {rate:g} Hz disagrees with the frame times (median interval "
                    f"{1.0 / measured:.6g} s: {measured:.4g} Hz); give the frames' rate"
                )
        object.__setattr__(self, "rate_hz", rate)
        fv = np.asarray(self.format_version)
        if fv.ndim != 0 or fv.dtype.kind not in "iu":  # a 0-d array from an .npz, or an int
            raise InvalidTakeError(f"format_version must be a whole number, got {self.format_version!r}")
        version = int(self.format_version)
        if not 1 <= version <= FORMAT_VERSION:
            raise InvalidTakeError(
                f"format_version {version} is not supported (readable: 1..{FORMAT_VERSION})"
            )
        object.__setattr__(self, "format_version", version)
        object.__setattr__(self, "device", str(self.device))
        object.__setattr__(self, "source", str(self.source))

    @property
    def n_frames(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return float(self.t[-1] - self.t[0])

    def first_seconds(self, seconds: float) -> GloveTake:
        """The frames within ``seconds`` of the first one (a new take; ``self`` if it is no longer).

        Raises:
            InvalidTakeError: ``seconds`` not positive and finite.
        """
        if not is_number(seconds) or seconds <= 0:
            raise InvalidTakeError(f"seconds must be a positive number, got {seconds!r}")
        return self.head(int(np.searchsorted(self.t, self.t[0] + seconds, side="right")))

    def between(self, start_s: float, end_s: float | None = None) -> GloveTake:
        """The frames from ``start_s`` to ``end_s`` (s after the first frame; ``None``: to the end) as a
        new take whose clock starts at 0 at its first frame; its ``source`` says what it was cut from.

        Raises:
            InvalidTakeError: ``start_s`` negative or not before ``end_s``, or no frame between them.
        """
        end = math.inf if end_s is None else end_s
        for name, v in (("start", start_s), ("end", end)):
            if not (is_number(v) or v == math.inf):
                raise InvalidTakeError(f"{name} must be a number of seconds, got {v!r}")
        if not 0 <= start_s < end:
            raise InvalidTakeError(f"the stretch must start at 0 s or later and before its end, got "
                                   f"{start_s} to {end_s} s")
        rel = self.t - self.t[0]
        rows = np.flatnonzero((rel >= start_s - 1e-9) & (rel <= end + 1e-9))
        if rows.size == 0:
            until = "the end" if end_s is None else f"{end_s} s"
            raise InvalidTakeError(f"no frame between {start_s} s and {until} (the take lasts "
                                   f"{self.duration:.3f} s)")
        cut = self._subset(rows, self.t[rows] - self.t[rows[0]])
        note = f"{start_s:g}-{'end' if end_s is None else f'{end_s:g}'} s of a take"
        return replace(cut, source=f"{self.source}; {note}" if self.source else note)

    def head(self, n: int) -> GloveTake:
        """The first ``n`` frames (>= 1) as a new take (``self`` if it has no more)."""
        if n >= self.n_frames:
            return self
        if n < 1:
            raise InvalidTakeError(f"a take needs at least 1 frame, got {n}")
        return self._subset(np.arange(n))

    def _subset(self, rows: NDArray[np.intp], t: NDArray[np.float64] | None = None) -> GloveTake:
        """The take of frames ``rows`` (in order; ``t``: their new times), its ``rate_hz`` kept unless
        it no longer fits their frame times (a recording's rate, measured over the whole take, need not
        fit a stretch of it)."""
        t = self.t[rows] if t is None else t
        rate = self.rate_hz
        if t.shape[0] >= 3 and abs(rate / measured_rate(t, rate) - 1.0) > RATE_TOL:
            rate = measured_rate(t, rate)
        arrays = {k: getattr(self, k)[rows] for k, _, _ in ARRAY_KEYS}
        return replace(self, **{**arrays, "t": t}, rate_hz=rate)

    def without_pauses(self, max_gap_s: float) -> tuple[GloveTake, list[tuple[float, float]]]:
        """The take with every pause between frames longer than ``max_gap_s`` (s) closed to one frame
        interval (``1 / rate_hz``; the frames after it moved earlier), and the pauses as ``(t, length
        s)`` (``t`` the last frame before it, on this take's clock). ``self`` when there is none."""
        dt = np.diff(self.t)
        gaps = np.flatnonzero(dt > max_gap_s)
        if gaps.size == 0:
            return self, []
        cut = np.zeros(self.n_frames)
        cut[gaps + 1] = dt[gaps] - 1.0 / self.rate_hz
        pauses = [(float(self.t[i]), float(dt[i])) for i in gaps]
        return self._subset(np.arange(self.n_frames), self.t - np.cumsum(cut)), pauses

    @classmethod
    def from_frames(
        cls,
        frames: Sequence[GloveFrame],
        *,
        rate_hz: float | None = None,
        device: str = "unknown",
        calibration: ArrayLike = P5_DEFAULT_CALIBRATION,
        source: str = "",
    ) -> GloveTake:
        """Stack frames into a take. ``rate_hz=None`` measures it as ``1 / median(dt)``.

        Untracked frames get the last valid wrist pose (origin / identity before the first).
        """
        if len(frames) == 0:
            raise InvalidTakeError("cannot build a take from zero frames")
        try:
            arrays = frames_to_arrays(frames)
        except (ValueError, TypeError) as err:
            raise InvalidTakeError(f"frames do not stack into take arrays ({err})") from None
        if rate_hz is None:
            rate_hz = measured_rate(arrays["t"], default=60.0)
        return cls(
            **arrays, rate_hz=rate_hz, device=device, calibration=calibration, source=source
        )


def measured_rate(t: NDArray[np.float64], default: float) -> float:
    """``1 / median(diff(t))`` (robust to reconnect gaps); ``default`` below 2 frames."""
    if len(t) < 2:
        return float(default)
    return float(1.0 / np.median(np.diff(t)))


def hold_last_pose(
    pos: NDArray[np.float64], quat: NDArray[np.float64], tracked: NDArray[np.bool_]
) -> None:
    """In place: untracked rows repeat the last tracked row (origin / identity before the first)."""
    idx = np.where(tracked, np.arange(len(tracked)), -1)
    np.maximum.accumulate(idx, out=idx)
    before = idx < 0
    src = np.maximum(idx, 0)
    pos[:] = pos[src]
    quat[:] = quat[src]
    pos[before] = 0.0
    quat[before] = (1.0, 0.0, 0.0, 0.0)


def frames_to_arrays(frames: Sequence[GloveFrame]) -> dict[str, NDArray]:
    """Per-frame arrays (:data:`ARRAY_KEYS`) from frames, with :func:`hold_last_pose` applied."""
    tracked = np.array([f.tracked for f in frames], dtype=bool)
    pos = np.array([f.wrist_pos for f in frames], dtype=np.float64).reshape(-1, 3)
    quat = np.array([f.wrist_quat for f in frames], dtype=np.float64).reshape(-1, 4)
    hold_last_pose(pos, quat, tracked)
    return {
        "t": np.array([f.t for f in frames], dtype=np.float64),
        "flex": np.array([f.flex for f in frames], dtype=np.float64).reshape(-1, 5),
        "flex_raw": np.array([f.flex_raw for f in frames], dtype=np.int32).reshape(-1, 5),
        "wrist_pos": pos,
        "wrist_quat": quat,
        "tracked": tracked,
        "buttons": np.array([f.buttons for f in frames], dtype=np.int32),
    }


def take_frames(take: GloveTake) -> list[GloveFrame]:
    """The take as a list of frames (for sources replaying it)."""
    return [
        GloveFrame(
            float(take.t[i]), take.flex_raw[i], take.flex[i], take.wrist_pos[i],
            take.wrist_quat[i], bool(take.tracked[i]), int(take.buttons[i]),
        )
        for i in range(take.n_frames)
    ]


def _metadata(take: GloveTake) -> dict[str, object]:
    return {
        "kind": TAKE_KIND,
        "format_version": take.format_version,
        "rate_hz": take.rate_hz,
        "device": take.device,
        "source": take.source,
        "calibration": take.calibration.tolist(),
    }


def save_take(take: GloveTake, path: str | os.PathLike[str]) -> Path:
    """Write ``take`` to ``path`` (``.npz``, no pickles) atomically; returns the path. A ``.csv`` path
    is written as :func:`~simglove.glove.take_csv.take_to_csv` writes it, which :func:`load_take` reads
    back by the same suffix (an ``.npz`` archive under a ``.csv`` name read as neither)."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        from simglove.glove.take_csv import take_to_csv

        return take_to_csv(take, path)
    buf = io.BytesIO()
    arrays = {name: getattr(take, name) for name, _, _ in ARRAY_KEYS}
    np.savez(
        buf,
        kind=np.array(TAKE_KIND),
        format_version=np.array(take.format_version, dtype=np.int32),
        rate_hz=np.array(take.rate_hz, dtype=np.float64),
        device=np.array(take.device),
        source=np.array(take.source),
        calibration=take.calibration,
        **arrays,
    )
    atomic_write(path, buf.getvalue())
    return path


def _scalar(data: dict[str, NDArray], key: str, kinds: str, path: Path) -> object:
    a = data[key]
    if a.shape != () or a.dtype.kind not in kinds:
        raise TakeFormatError(
            f"{path}: key {key!r} must be a scalar of kind {kinds!r}, got {a.dtype} {a.shape}"
        )
    return a.item()


def is_take(path: str | os.PathLike[str]) -> bool:
    """Whether the file at ``path`` holds a take, by its content whatever its name: an ``.npz`` archive
    whose ``kind`` is :data:`TAKE_KIND`, or a CSV whose first line is a take's metadata."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    if head.startswith(b"# {"):
        try:
            meta = json.loads(head[2:].split(b"\n", 1)[0])
        except ValueError:
            return False
        return isinstance(meta, dict) and meta.get("kind") == TAKE_KIND
    if head.startswith(b"PK"):
        try:
            with zipfile.ZipFile(path) as z, z.open("kind.npy") as fh:
                return TAKE_KIND.encode("utf-32-le") in fh.read(4096)  # NumPy's unicode is UTF-32
        except (OSError, KeyError, zipfile.BadZipFile):
            return False
    return False


def load_take(path: str | os.PathLike[str]) -> GloveTake:
    """Read and validate a take written by :func:`save_take` (or following docs/glove.md); a ``.csv``
    path is read as :func:`~simglove.glove.take_csv.take_to_csv` wrote it."""
    path = Path(path)
    if not path.is_file():
        what = "a folder, not a take file" if path.is_dir() else "no such take file"
        raise TakeFormatError(f"{path}: {what}")
    if path.suffix.lower() == ".csv":
        from simglove.glove.take_csv import take_from_csv

        return take_from_csv(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(6)
    except OSError as err:
        raise TakeFormatError(f"{path}: cannot read ({err.strerror})") from None
    if not head.startswith((b"PK", b"\x93NUMPY")):  # neither a zip archive (.npz) nor a NumPy array
        what = ("a CSV take: name it .csv" if head.startswith(b"# {") else
                "an empty file" if not head else "neither a zip archive (.npz) nor a CSV take")
        raise TakeFormatError(f"{path}: not a readable .npz take: it is {what}")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):  # an .npy array saved under the take's name
            raise TakeFormatError(f"{path}: a single NumPy array, not a .npz take (several named arrays)")
        with loaded as npz:
            data = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
        raise TakeFormatError(f"{path}: not a readable .npz take ({err})") from None
    needed = ["kind", "format_version", "rate_hz", "device", "calibration"]
    missing = [k for k in needed + [k for k, _, _ in ARRAY_KEYS] if k not in data]
    if missing:
        raise TakeFormatError(f"{path}: missing key(s) {', '.join(missing)}")
    if _scalar(data, "kind", "U", path) != TAKE_KIND:
        raise TakeFormatError(f"{path}: kind is {data['kind'].item()!r}, expected {TAKE_KIND!r}")
    version = int(_scalar(data, "format_version", "iu", path))  # type: ignore[call-overload]
    if version > FORMAT_VERSION:
        raise TakeFormatError(
            f"{path}: format_version {version} is newer than this simglove reads ({FORMAT_VERSION})"
        )
    try:
        return GloveTake(
            **{k: data[k] for k, _, _ in ARRAY_KEYS},
            rate_hz=_scalar(data, "rate_hz", "fiu", path),  # type: ignore[arg-type]
            device=str(_scalar(data, "device", "U", path)),
            calibration=data["calibration"],
            source=str(_scalar(data, "source", "U", path)) if "source" in data else "",
            format_version=version,
        )
    except InvalidTakeError as err:
        raise TakeFormatError(f"{path}: {err}") from None


def __getattr__(name: str) -> Any:
    """``take_to_csv`` / ``take_from_csv`` (defined in :mod:`simglove.glove.take_csv`)."""
    if name in ("take_to_csv", "take_from_csv", "csv_columns"):
        from simglove.glove import take_csv

        return getattr(take_csv, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "ARRAY_KEYS",
    "FORMAT_VERSION",
    "TAKE_KIND",
    "GloveTake",
    "frames_to_arrays",
    "hold_last_pose",
    "load_take",
    "measured_rate",
    "save_take",
    "take_frames",
]
