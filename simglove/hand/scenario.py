"""Virtual-hand scenarios: what the performer does, read from TOML files in ``scenarios/``.

A scenario file has top-level keys ``name``, ``description``, ``mode``, ``duration_s``, ``seed``,
``rate_hz`` and the tables ``[gait]``, ``[path]``, ``[noise]``, ``[mimic]``; every key is optional
(defaults below) and every unknown key is an error that lists the valid ones. The bundled files
document each key in comments; :data:`SCENARIO_KEYS` is the reference.

Units: seconds, metres, hertz; angles in the file are degrees (``*_deg`` keys) and are converted to
radians by the code that uses them.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from simglove.errors import ScenarioError, unknown_choice
from simglove.resources import scenario_names, scenario_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

STYLES = ("walk", "run", "hop")
PATH_KINDS = ("straight", "zigzag", "turn")
MODES = ("perform", "mimic")


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ScenarioError(msg)


def _finite(name: str, v: float, lo: float | None = None, hi: float | None = None) -> None:
    _check(isinstance(v, (int, float)) and not isinstance(v, bool), f"{name} must be a number")
    _check(math.isfinite(v), f"{name} must be finite, got {v!r}")
    if lo is not None:
        _check(v >= lo, f"{name} must be >= {lo}, got {v!r}")
    if hi is not None:
        _check(v <= hi, f"{name} must be <= {hi}, got {v!r}")


@dataclass(frozen=True)
class GaitParams:
    """How the fingers walk.

    Attributes:
        style: ``walk`` (index and middle alternate, overlapping stance), ``run`` (alternate, short
            stance, the wrist bounces), ``hop`` (both tips together; the hand bounces and the fingers
            spread while the wrist is in the air).
        cadence_hz: gait cycles per second of each finger (one stance + one swing); the bend
            signal's fundamental frequency.
        stride_m: distance the wrist travels per cycle on the desk (the stride amplitude). The wrist
            speed is ``stride_m * cadence_hz``: a planted fingertip does not slip, so the wrist must
            cover exactly one stride per cycle.
        duty: fraction of a cycle a fingertip is planted (walk > 0.5, run < 0.5).
        lift_m: fingertip clearance above the desk at mid-swing.
        bounce_m: vertical wrist excursion: walk/run peak-to-peak per step, hop the flight apex.
        spread_deg: index/middle abduction (each, away from each other) while in the air.
        press_m: how far below the desk surface a planted tip is aimed (sets the press force).
        pitch_deg: the palm's nose-down pitch (fingers point down to the desk).
        phase_jitter: cycle-to-cycle timing wobble, standard deviation in cycles.
        amplitude_jitter: per-cycle variation of the lift, relative standard deviation.
        tremor_deg: physiological tremor on the finger joints, degrees rms (~8-12 Hz).
    """

    style: str = "walk"
    cadence_hz: float = 1.0
    stride_m: float = 0.035
    duty: float = 0.6
    lift_m: float = 0.014
    bounce_m: float = 0.008
    spread_deg: float = 0.0
    press_m: float = 0.003
    pitch_deg: float = 20.0
    phase_jitter: float = 0.015
    amplitude_jitter: float = 0.08
    tremor_deg: float = 0.3

    def __post_init__(self) -> None:
        _check(self.style in STYLES, unknown_choice("gait style", self.style, STYLES))
        _finite("gait.cadence_hz", self.cadence_hz, 0.2, 5.0)
        _finite("gait.stride_m", self.stride_m, 0.0, 0.12)
        _finite("gait.duty", self.duty, 0.15, 0.9)
        _finite("gait.lift_m", self.lift_m, 0.0, 0.04)
        _finite("gait.bounce_m", self.bounce_m, 0.0, 0.06)
        _finite("gait.spread_deg", self.spread_deg, 0.0, 20.0)
        _finite("gait.press_m", self.press_m, 0.0, 0.008)
        _finite("gait.pitch_deg", self.pitch_deg, -10.0, 40.0)
        _finite("gait.phase_jitter", self.phase_jitter, 0.0, 0.1)
        _finite("gait.amplitude_jitter", self.amplitude_jitter, 0.0, 0.5)
        _finite("gait.tremor_deg", self.tremor_deg, 0.0, 3.0)

    @property
    def speed_m_s(self) -> float:
        """Wrist speed over the desk, m/s."""
        return self.stride_m * self.cadence_hz


@dataclass(frozen=True)
class PathParams:
    """Where the wrist goes on the desk (perform mode; mimic mode follows the reference's root).

    Attributes:
        kind: ``straight``, ``zigzag`` (heading alternates every ``zigzag_steps`` steps) or ``turn``
            (heading changes at a steady ``turn_deg_s``).
        heading_deg: initial / mean heading; 0 walks toward the tracking tower (+X of the take).
        zigzag_deg: zigzag heading swing either side of the mean.
        zigzag_steps: steps (half cycles) per zigzag leg.
        turn_deg_s: turn rate, degrees per second, positive = to the left (counter-clockwise).
    """

    kind: str = "straight"
    heading_deg: float = 0.0
    zigzag_deg: float = 25.0
    zigzag_steps: int = 4
    turn_deg_s: float = 12.0

    def __post_init__(self) -> None:
        _check(self.kind in PATH_KINDS, unknown_choice("path kind", self.kind, PATH_KINDS))
        _finite("path.heading_deg", self.heading_deg, -180.0, 180.0)
        _finite("path.zigzag_deg", self.zigzag_deg, 0.0, 60.0)
        _check(
            isinstance(self.zigzag_steps, int) and not isinstance(self.zigzag_steps, bool),
            "path.zigzag_steps must be an integer",
        )
        _check(self.zigzag_steps >= 1, f"path.zigzag_steps must be >= 1, got {self.zigzag_steps}")
        _finite("path.turn_deg_s", self.turn_deg_s, -90.0, 90.0)


@dataclass(frozen=True)
class NoiseParams:
    """Sensor imperfections and unintended motion.

    Attributes:
        bend_counts: bend sensor noise, counts rms (before 6-bit quantisation).
        tracker_mm: wrist position noise, millimetres rms per axis.
        tracker_deg: wrist orientation noise, degrees rms.
        dropout_rate_hz: tracking dropouts (LEDs hidden) per second, a Poisson process.
        dropout_s: mean dropout length, seconds (exponential, at least one frame).
        twitch_rate_hz: unintended finger twitches per second (Poisson).
        twitch_deg: twitch amplitude, degrees of summed MCP+PIP flexion.
    """

    bend_counts: float = 0.6
    tracker_mm: float = 2.0
    tracker_deg: float = 1.0
    dropout_rate_hz: float = 0.1
    dropout_s: float = 0.15
    twitch_rate_hz: float = 0.0
    twitch_deg: float = 45.0

    def __post_init__(self) -> None:
        _finite("noise.bend_counts", self.bend_counts, 0.0, 10.0)
        _finite("noise.tracker_mm", self.tracker_mm, 0.0, 50.0)
        _finite("noise.tracker_deg", self.tracker_deg, 0.0, 20.0)
        _finite("noise.dropout_rate_hz", self.dropout_rate_hz, 0.0, 5.0)
        _finite("noise.dropout_s", self.dropout_s, 0.0, 5.0)
        _finite("noise.twitch_rate_hz", self.twitch_rate_hz, 0.0, 2.0)
        _finite("noise.twitch_deg", self.twitch_deg, 0.0, 90.0)


@dataclass(frozen=True)
class MimicParams:
    """How a person follows a motion on screen (mimic mode, the capture stage).

    Attributes:
        delay_s: mean reaction lag behind the screen, seconds.
        delay_drift_s: slow drift of the lag around ``delay_s`` (amplitude), seconds.
        drift_period_s: time scale of that drift, seconds.
        desk_extent_m: the longest wrist excursion the performer allows on the desk; the body's
            root path is scaled down to fit it.
    """

    delay_s: float = 0.15
    delay_drift_s: float = 0.02
    drift_period_s: float = 5.0
    desk_extent_m: float = 0.45

    def __post_init__(self) -> None:
        _finite("mimic.delay_s", self.delay_s, 0.0, 0.5)
        _finite("mimic.delay_drift_s", self.delay_drift_s, 0.0, 0.1)
        _check(self.delay_drift_s <= self.delay_s, "mimic.delay_drift_s must not exceed delay_s")
        _finite("mimic.drift_period_s", self.drift_period_s, 0.5, 120.0)
        _finite("mimic.desk_extent_m", self.desk_extent_m, 0.05, 1.0)


@dataclass(frozen=True)
class Scenario:
    """A complete virtual-hand performance description.

    Attributes:
        name: label (the file stem for bundled files).
        description: one-line summary.
        mode: ``perform`` (follow ``gait`` and ``path``) or ``mimic`` (follow a reference motion's
            leg phase and root path; needs a :class:`~simglove.hand.mimic.MimicReference`).
        duration_s: take length, seconds (mimic: ``0`` means the reference's length).
        seed: seed of the one random generator; the same seed gives the same take bit for bit.
        rate_hz: glove frame rate, Hz (the P5 reports at 60 Hz).
        gait, path, noise, mimic: the parameter groups.
    """

    name: str = "custom"
    description: str = ""
    mode: str = "perform"
    duration_s: float = 12.0
    seed: int = 0
    rate_hz: float = 60.0
    gait: GaitParams = field(default_factory=GaitParams)
    path: PathParams = field(default_factory=PathParams)
    noise: NoiseParams = field(default_factory=NoiseParams)
    mimic: MimicParams = field(default_factory=MimicParams)

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and bool(self.name), "name must be a non-empty string")
        _check(isinstance(self.description, str), "description must be a string")
        _check(self.mode in MODES, unknown_choice("mode", self.mode, MODES))
        _finite("duration_s", self.duration_s, 0.0, 600.0)
        _check(
            self.mode == "mimic" or self.duration_s >= 1.0,
            f"duration_s must be >= 1 s in perform mode, got {self.duration_s}",
        )
        _check(
            isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
            f"seed must be a non-negative integer, got {self.seed!r}",
        )
        _finite("rate_hz", self.rate_hz, 10.0, 500.0)
        for name, cls in (
            ("gait", GaitParams), ("path", PathParams), ("noise", NoiseParams),
            ("mimic", MimicParams),
        ):
            _check(isinstance(getattr(self, name), cls), f"{name} must be a {cls.__name__}")

    def with_overrides(self, **kw: Any) -> Scenario:
        """A copy with top-level fields replaced (``seed=3``, ``duration_s=30.0``, ...)."""
        valid = [f.name for f in fields(self)]
        bad = [k for k in kw if k not in valid]
        if bad:
            raise ScenarioError(unknown_choice("scenario field", bad[0], valid))
        return replace(self, **kw)


_TABLES: dict[str, type] = {
    "gait": GaitParams, "path": PathParams, "noise": NoiseParams, "mimic": MimicParams,
}
_TOP = ("name", "description", "mode", "duration_s", "seed", "rate_hz")

#: Valid keys: top level and per table.
SCENARIO_KEYS: dict[str, tuple[str, ...]] = {
    "": _TOP + tuple(_TABLES),
    **{t: tuple(f.name for f in fields(cls)) for t, cls in _TABLES.items()},
}


def _coerce(table: str, cls: type, raw: Any) -> Any:
    where = f"[{table}]"
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where} must be a table")
    valid = SCENARIO_KEYS[table]
    for key in raw:
        if key not in valid:
            raise ScenarioError(f"{where}: " + unknown_choice("key", key, valid))
    kw: dict[str, Any] = {}
    for f in fields(cls):
        if f.name not in raw:
            continue
        v = raw[f.name]
        default = getattr(cls(), f.name)
        if isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if type(v) is not type(default):
            raise ScenarioError(
                f"{where} {f.name} must be a {type(default).__name__}, got {v!r}"
            )
        kw[f.name] = v
    return cls(**kw)


def scenario_from_dict(data: dict[str, Any], *, default_name: str = "custom") -> Scenario:
    """Build and validate a :class:`Scenario` from parsed TOML."""
    for key in data:
        if key not in SCENARIO_KEYS[""]:
            raise ScenarioError(unknown_choice("top-level key", key, SCENARIO_KEYS[""]))
    kw: dict[str, Any] = {"name": default_name}
    defaults = Scenario()
    for key in _TOP:
        if key in data:
            v = data[key]
            d = getattr(defaults, key)
            if isinstance(d, float) and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if type(v) is not type(d):
                raise ScenarioError(f"{key} must be a {type(d).__name__}, got {v!r}")
            kw[key] = v
    for table, cls in _TABLES.items():
        if table in data:
            kw[table] = _coerce(table, cls, data[table])
    return Scenario(**kw)


def load_scenario(spec: str | os.PathLike[str]) -> Scenario:
    """A bundled scenario by name (``"walk"``) or a TOML file path (``"my.toml"``; a bare name is a file
    only when no bundled scenario has it).

    Raises:
        ScenarioError: unknown name (the message lists the bundled ones), unreadable file, bad
            TOML, unknown keys (listing the valid ones) or out-of-range values.
    """
    s = os.fspath(spec)
    p = Path(s)
    bundled = not s.endswith(".toml") and os.sep not in s and s in scenario_names()
    # A bundled name wins over a same-named file in the working directory (``bench/run`` is a script).
    if not bundled and (s.endswith(".toml") or os.sep in s or p.is_file()):
        if not p.is_file():
            if os.sep not in s and s.endswith(".toml") and s[:-5] in scenario_names():
                p = scenario_path(s)
            else:
                raise ScenarioError(f"scenario file {s} {'is a folder' if p.is_dir() else 'does not exist'}")
    else:
        p = scenario_path(s)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as err:
        raise ScenarioError(f"{p}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{p}: not a text TOML file (byte {err.start} is not UTF-8)") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{p}: invalid TOML ({err})") from None
    try:
        return scenario_from_dict(data, default_name=p.stem)
    except ScenarioError as err:
        raise ScenarioError(f"{p}: {err}") from None
