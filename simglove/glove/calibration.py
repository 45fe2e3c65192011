"""Per-user bend calibration: raw [straight, fist] counts per finger, stored as JSON.

File: ``$SIMGLOVE_CONFIG_DIR/calibration.json`` if that variable is set, else
``$XDG_CONFIG_HOME/simglove/calibration.json``, else ``~/.config/simglove/calibration.json``.
One entry per device label (``"p5"``, ``"udp:9000"``, ...)::

    {"format_version": 1,
     "devices": {"p5": {"fingers": ["thumb", ...], "straight": [3, ...], "fist": [58, ...],
                        "created": "2025-01-01T12:00:00+00:00"}}}

The guided step (:func:`run_calibration`, ``simglove calibrate``) records an open hand, then a
fist, and takes each finger's median raw count in each phase.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import CalibrationError, InvalidTakeError
from simglove.files import atomic_write
from simglove.glove.source import FINGERS, P5_DEFAULT_CALIBRATION, GloveSource
from simglove.glove.take import check_calibration as take_calibration

CALIBRATION_VERSION = 1
#: Smallest straight-to-fist difference (raw counts) that counts as "the finger moved".
MIN_RANGE = 3


def config_dir() -> Path:
    """The per-user simglove config folder (not created)."""
    env = os.environ.get("SIMGLOVE_CONFIG_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CONFIG_HOME")
    base = Path(xdg) if xdg else Path.home() / ".config"
    return base / "simglove"


def calibration_path() -> Path:
    return config_dir() / "calibration.json"


def _read_all(path: Path) -> dict:
    if not path.is_file():
        return {"format_version": CALIBRATION_VERSION, "devices": {}}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise CalibrationError(f"{path}: unreadable calibration file ({err})") from None
    if not isinstance(data, dict) or not isinstance(data.get("devices"), dict):
        raise CalibrationError(f"{path}: calibration file must hold a 'devices' object")
    return data


def check_calibration(cal: ArrayLike) -> NDArray[np.int32]:
    """``(5, 2)`` int32 [straight, fist] per finger, or :class:`CalibrationError`: the take's rule
    (:func:`simglove.glove.take.check_calibration`), so that a stored calibration is one a take holds."""
    try:
        return np.array(take_calibration(cal))  # a writable copy
    except InvalidTakeError as err:
        raise CalibrationError(str(err)) from None


def load_calibration(device: str = "p5", *, default: ArrayLike | None = None) -> NDArray[np.int32]:
    """The stored calibration of ``device``; ``default`` (P5: 0..63) when none is stored."""
    path = calibration_path()
    entry = _read_all(path)["devices"].get(device)
    if entry is None:
        return check_calibration(P5_DEFAULT_CALIBRATION if default is None else default)
    try:
        cal = np.stack([np.asarray(entry["straight"]), np.asarray(entry["fist"])], axis=1)
    except (KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: entry {device!r} is malformed ({err})") from None
    return check_calibration(cal)


def save_calibration(cal: ArrayLike, device: str = "p5") -> Path:
    """Store ``cal`` for ``device`` (other devices' entries are kept); returns the file path."""
    a = check_calibration(cal)
    path = calibration_path()
    data = _read_all(path)
    data["format_version"] = CALIBRATION_VERSION
    data["devices"][device] = {
        "fingers": list(FINGERS),
        "straight": a[:, 0].tolist(),
        "fist": a[:, 1].tolist(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    atomic_write(path, (json.dumps(data, indent=2) + "\n").encode("utf-8"))
    return path


def _drain(source: GloveSource, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not source.ended:
        source.read(timeout=max(0.0, min(0.1, end - time.monotonic())))


def _collect(source: GloveSource, seconds: float) -> NDArray[np.int32]:
    raws = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        f = source.read(timeout=max(0.0, min(0.1, end - time.monotonic())))
        if f is not None:
            raws.append(f.flex_raw)
        elif source.ended:
            break
    if not raws:
        raise CalibrationError(f"no frames arrived from {source.device} in {seconds:.1f} s")
    return np.array(raws, dtype=np.int32)


def run_calibration(
    source: GloveSource,
    *,
    seconds: float = 3.0,
    settle_s: float = 1.0,
    say: Callable[[str], None] = print,
) -> NDArray[np.int32]:
    """Guided calibration on an open source: open hand, then fist. Returns ``(5, 2)`` int32.

    Each phase announces itself, waits ``settle_s`` (frames dropped), then records ``seconds``.
    Raises :class:`CalibrationError` when a finger moved fewer than :data:`MIN_RANGE` counts.
    """
    phases = []
    for name in ("OPEN your hand flat, fingers straight", "make a FIST, fingers fully bent"):
        say(f"{name} and hold it ({settle_s + seconds:.0f} s)...")
        _drain(source, settle_s)
        phases.append(np.median(_collect(source, seconds), axis=0))
        say("  ok")
    straight, fist = np.round(phases[0]).astype(int), np.round(phases[1]).astype(int)
    small = [FINGERS[i] for i in range(5) if abs(int(fist[i]) - int(straight[i])) < MIN_RANGE]
    if small:
        raise CalibrationError(
            f"finger(s) {', '.join(small)} moved fewer than {MIN_RANGE} counts between open hand "
            f"and fist (straight {straight.tolist()}, fist {fist.tolist()}); try again"
        )
    return check_calibration(np.stack([straight, fist], axis=1))
