"""The :class:`Mapping` the capture stage produces and the reproduction stage uses, and its JSON file.

The file is versioned, human-readable JSON: topology, the rising and falling curves of every
(finger, joint) pair (knots, coefficients, domain, range, limits), filter settings, sync quality,
calibration, the base motion's phase-indexed cycle (for the degrees of freedom the glove does not
drive), the wrist → root scale factors, and provenance.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES
from simglove.errors import CalibrationError, MappingError, is_number, unknown_choice
from simglove.glove.calibration import check_calibration
from simglove.mapping.curves import DIRECTIONS, MappingCurve
from simglove.mapping.data_residual import DataResidual
from simglove.mapping.signal import SmoothingSettings
from simglove.mapping.topology import Topology

#: Written by this simglove. Version 2 added the curves' optional ``phase_residual``, version 3 the
#: optional ``data_residual``; older files still load, without them.
MAPPING_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
MAPPING_KIND = "simglove.mapping"
F = NDArray[np.float64]
#: Top-level keys of the file: required, then optional (``provenance``; ``data_residual`` from version 3).
_KEYS = ("kind", "version", "topology", "curves", "finger_domains", "base_cycle", "root", "smoothing",
         "sync", "calibration")
_OPTIONAL_KEYS = ("provenance", "data_residual")
#: ``BaseCycle`` attribute -> its key under ``base_cycle`` in the file (besides ``hinge_names``).
_BASE_KEYS = {"hinges": "hinges", "root_height": "root_height", "root_tilt": "root_tilt",
              "tip_phase": "tip_phase", "period": "period_s", "speed": "speed_m_per_s"}
#: ``RootScale`` attribute -> its key under ``root`` in the file; ``lift_deadband_m`` may be absent (files
#: written before it was measured: the old fixed 6 mm).
_ROOT_KEYS = {"scale": "scale", "heading_offset": "heading_offset_rad", "wrist_height": "wrist_height_m",
              "wrist_speed": "wrist_speed_m_per_s", "lift_scale": "lift_scale",
              "lift_deadband": "lift_deadband_m"}
_CURVE_ENTRY_KEYS = ("finger", "joint", "rising", "falling")


def _check_number(where: str, name: str, key: str, v: Any, rule: str = "finite") -> None:
    """Raise :class:`MappingError` unless ``v`` is a finite real number (not a bool) obeying ``rule``:
    ``"finite"`` (any), ``"> 0"``, ``">= 0"`` or ``"in (0, 1)"``. ``name`` is the attribute, ``key`` its
    key in the file, both named in the message."""
    ok = is_number(v)
    if ok and rule == "> 0":
        ok = v > 0
    elif ok and rule == ">= 0":
        ok = v >= 0
    elif ok and rule == "in (0, 1)":
        ok = 0 < v < 1
    if not ok:
        valid = "a finite number" + ("" if rule == "finite" else f" {rule}")
        raise MappingError(f"{where}: {name} ({key} in the file) must be {valid}, got {v!r}")


def _number(v: Any, key: str) -> float:
    """A JSON number as a float (``inf`` if too large for one); :class:`MappingError` for anything else
    (a string, a bool, null), naming ``key``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MappingError(f"{key} must be a number, got {v!r}")
    try:
        return float(v)
    except OverflowError:  # an integer beyond a float: the range checks reject it by name
        return math.inf


def _floats(v: Any, key: str) -> F:
    """A JSON (nested) list of numbers as a float array; :class:`MappingError` for ragged lists,
    strings, null or bools, naming ``key`` (shapes are checked by the dataclasses)."""
    try:
        a = np.asarray(v)
    except (ValueError, OverflowError):  # ragged, or an int beyond a float
        a = np.zeros(0, dtype=object)
    if a.dtype.kind not in "iuf":
        raise MappingError(f"{key} must be a (nested) list of numbers, got {type(v).__name__} {_short(v)}")
    return a.astype(np.float64)


def _short(v: Any, n: int = 80) -> str:
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


def _object(v: Any, key: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict[str, Any]:
    """``v`` as a JSON object holding every key of ``required`` and no key outside ``required`` and
    ``optional`` (a misspelt optional key would otherwise be silently ignored)."""
    if not isinstance(v, dict):
        raise MappingError(f"{key} must be an object with keys {', '.join(required)}, got "
                           f"{type(v).__name__} {_short(v)}")
    for k in required:
        if k not in v:
            raise MappingError(f"{key}: missing key {k!r}")
    if extra := sorted(set(v) - set(required) - set(optional), key=str):
        raise MappingError(unknown_choice(f"key in {key}", extra[0], required + optional))
    return v


@dataclass(frozen=True, eq=False)
class BaseCycle:
    """One averaged gait cycle of the base motion, indexed by phase.

    Phase 0 is the left hip's pit (most extended), ``tip_phase`` its tip (most flexed); the index
    finger's rising half-cycle spans phases [0, tip_phase], its falling half [tip_phase, 1].

    Attributes:
        hinges: ``(N, 28)`` canonical hinge angles (rad) at phases ``i / N``, :data:`JOINT_NAMES` order.
        root_height: ``(N,)`` pelvis height above the floor, m.
        root_tilt: ``(N, 4)`` pelvis orientation relative to the heading frame, wxyz.
        tip_phase: phase of the left hip's tip, in (0, 1).
        period: base cycle duration, s.
        speed: base forward speed, m/s.
    """

    hinges: F
    root_height: F
    root_tilt: F
    tip_phase: float
    period: float
    speed: float

    def __post_init__(self) -> None:
        shape = np.shape(self.hinges)
        n = shape[0] if len(shape) == 2 else 0
        if shape != (n, len(JOINT_NAMES)) or n < 8:
            raise MappingError(f"base cycle: hinges must be (N>=8, {len(JOINT_NAMES)}), got {shape}")
        if np.shape(self.root_height) != (n,) or np.shape(self.root_tilt) != (n, 4):
            raise MappingError(f"base cycle: root_height must be ({n},) and root_tilt ({n}, 4), as long as "
                               f"the hinges; got {np.shape(self.root_height)} and {np.shape(self.root_tilt)}")
        # The speed is a magnitude (m/s); a capture's is > 0, as its root scale (speed over the wrist's) is.
        for name, rule in (("tip_phase", "in (0, 1)"), ("period", "> 0"), ("speed", "> 0")):
            _check_number("base cycle", name, f"base_cycle.{_BASE_KEYS[name]}", getattr(self, name), rule)
        for name in ("hinges", "root_height", "root_tilt"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise MappingError(f"base cycle: {name} holds NaN/inf")
        norms = np.linalg.norm(self.root_tilt, axis=1)
        if np.abs(norms - 1.0).max() > 1e-6:
            raise MappingError(f"base cycle: root_tilt rows must be unit wxyz quaternions (norms "
                               f"{norms.min():.6g}..{norms.max():.6g})")

    @property
    def n(self) -> int:
        return int(self.hinges.shape[0])

    def to_dict(self) -> dict[str, Any]:
        return {"hinges": np.round(self.hinges, 6).tolist(), "root_height": self.root_height.tolist(),
                "root_tilt": self.root_tilt.tolist(), "tip_phase": self.tip_phase,
                "period_s": self.period, "speed_m_per_s": self.speed,
                "hinge_names": list(JOINT_NAMES)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BaseCycle:
        d = _object(d, "base_cycle", (*_BASE_KEYS.values(), "hinge_names"))
        names = d["hinge_names"]
        if not isinstance(names, list) or names != list(JOINT_NAMES):
            raise MappingError("base cycle: hinge_names do not match this simglove's joints "
                               f"({', '.join(JOINT_NAMES)})")
        vals = {name: (_floats if name in ("hinges", "root_height", "root_tilt") else _number)(
            d[key], f"base_cycle.{key}") for name, key in _BASE_KEYS.items()}
        return cls(**vals)


@dataclass(frozen=True)
class RootScale:
    """How the wrist moves the body's root (estimated in the capture stage).

    Attributes:
        scale: body displacement per wrist displacement (horizontal and vertical), m/m.
        heading_offset: yaw (rad) added to the wrist's travel direction to get the body's heading.
        wrist_height: the wrist's mean height (m, take frame) during the capture; lifts are relative.
        wrist_speed: the wrist's mean travel speed during the capture, m/s.
        lift_scale: body rise per wrist rise, m/m: the body's vertical bob over the wrist's during the
            capture (the hand's vertical motion is not scaled like its travel).
        lift_deadband: wrist rise (m, take frame) above the desk level that is still walking, not a
            lift: the 99th percentile of the capture's own rise (the hand's bob while its fingers stay
            on the desk; :func:`~simglove.mapping.capture.wrist_rise`). Only the rise beyond it lifts
            the body, so a walk's bob does not become flight (the legs already bob the body).
    """

    scale: float
    heading_offset: float
    wrist_height: float
    wrist_speed: float
    lift_scale: float = 5.0
    lift_deadband: float = 0.006

    def __post_init__(self) -> None:
        # A capture measures wrist_speed >= 1 mm/s (else it stops: the wrist did not travel); the mapper
        # thresholds the wrist's travel with it, so 0 or less would turn every twitch into a step.
        for name, rule in (("scale", "> 0"), ("heading_offset", "finite"), ("wrist_height", "finite"),
                           ("wrist_speed", "> 0"), ("lift_scale", "> 0"), ("lift_deadband", ">= 0")):
            _check_number("root scale", name, f"root.{_ROOT_KEYS[name]}", getattr(self, name), rule)

    def to_dict(self) -> dict[str, float]:
        """The file's ``root`` object."""
        return {key: getattr(self, name) for name, key in _ROOT_KEYS.items()}

    @classmethod
    def from_dict(cls, d: Any) -> RootScale:
        """Inverse of :meth:`to_dict`; ``lift_deadband_m`` defaults to the old fixed 6 mm."""
        required = tuple(k for k in _ROOT_KEYS.values() if k != "lift_deadband_m")
        d = _object(d, "root", required, ("lift_deadband_m",))
        d = {"lift_deadband_m": 0.006, **d}
        return cls(**{name: _number(d[key], f"root.{key}") for name, key in _ROOT_KEYS.items()})


@dataclass(frozen=True, eq=False)
class Mapping:
    """Everything the reproduction stage needs.

    Attributes:
        topology: finger → joints table.
        curves: ``{(finger, joint): {"rising": curve, "falling": curve}}``.
        finger_domains: per finger, the ``(x0, x1)`` flex range seen in the capture.
        base: the base motion's cycle; root: wrist → root factors.
        smoothing: the filter settings used.
        sync: per finger, the sync quality report.
        calibration: ``(5, 2)`` raw [straight, fist] counts per finger of the glove used (whole counts,
            straight != fist: the take's rule, :func:`~simglove.glove.calibration.check_calibration`).
        provenance: free-form (base motion, take source, date, versions).
        data_residual: the capture's per-frame corrections, looked up by the finger's recent course
            (:mod:`simglove.mapping.data_residual`), or None.
    """

    topology: Topology
    curves: dict[tuple[str, str], dict[str, MappingCurve]]
    finger_domains: dict[str, tuple[float, float]]
    base: BaseCycle
    root: RootScale
    smoothing: SmoothingSettings
    sync: dict[str, dict[str, Any]]
    calibration: NDArray[np.int64]
    provenance: dict[str, Any] = field(default_factory=dict)
    data_residual: DataResidual | None = None

    def __post_init__(self) -> None:
        pairs = set(self.topology)
        for pair in self.topology:
            c = self.curves.get(tuple(pair))
            if c is None or set(c) != {"rising", "falling"}:
                raise MappingError(f"mapping: pair {pair} lacks its rising and falling curves")
        for (f, j), c in self.curves.items():
            if (f, j) not in pairs:  # it would be silently ignored
                raise MappingError(f"mapping: curves for {f} -> {j}, a pair not in the topology "
                                   f"({self.topology.to_dict()['fingers']})")
            for k, curve in c.items():
                if curve.direction != k:
                    raise MappingError(f"mapping: the {k!r} curve of {f} -> {j} has direction "
                                       f"{curve.direction!r}; it must be {k!r}")
        if extra := sorted(set(self.finger_domains) - set(self.topology.fingers), key=str):
            raise MappingError(unknown_choice("finger in finger_domains", extra[0], self.topology.fingers))
        for f in self.topology.fingers:
            if f not in self.finger_domains:
                raise MappingError(f"mapping: no flex domain for finger {f!r}")
            lo, hi = self.finger_domains[f]
            if not (0.0 <= lo < hi <= 1.0):  # NaN fails too
                raise MappingError(f"mapping: finger_domains.{f} (finger {f!r}'s flex domain) must satisfy "
                                   f"0 <= x0 < x1 <= 1, got ({lo}, {hi})")
        object.__setattr__(self, "calibration", _calibration(self.calibration))
        for f, r in (self.data_residual.fingers.items() if self.data_residual is not None else ()):
            if f not in self.topology.fingers or set(r.joints) - set(self.topology.joints_of(f)):
                raise MappingError(f"mapping: the data residual corrects {f!r} -> {list(r.joints)}, not all "
                                   f"of them in the topology ({self.topology.to_dict()['fingers']})")

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": MAPPING_KIND,
            "version": MAPPING_VERSION,
            "topology": self.topology.to_dict(),
            "curves": [
                {"finger": f, "joint": j, "rising": c["rising"].to_dict(), "falling": c["falling"].to_dict()}
                for (f, j), c in self.curves.items()
            ],
            "finger_domains": {f: list(v) for f, v in self.finger_domains.items()},
            "base_cycle": self.base.to_dict(),
            "root": self.root.to_dict(),
            "smoothing": self.smoothing.to_dict(),
            "sync": self.sync,
            "calibration": np.asarray(self.calibration).tolist(),
            "provenance": self.provenance,
            **({"data_residual": self.data_residual.to_dict()} if self.data_residual is not None else {}),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Mapping:
        if d.get("kind") != MAPPING_KIND:
            raise MappingError(f"not a simglove mapping (kind {d.get('kind')!r})")
        version = d.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version not in READABLE_VERSIONS:
            raise MappingError(f"mapping version {d.get('version')!r} not supported (this simglove reads "
                               f"versions {', '.join(map(str, READABLE_VERSIONS))})")
        _object(d, "mapping", _KEYS, _OPTIONAL_KEYS)
        doms = d["finger_domains"]
        if not isinstance(doms, dict):
            raise MappingError(f"malformed mapping: 'finger_domains' must be an object {{finger: [x0, x1]}}, "
                               f"got {type(doms).__name__} {_short(doms)}")
        try:
            return cls(
                topology=Topology.from_dict(d["topology"]),
                curves=_curves_from_list(d["curves"]),
                finger_domains={f: _domain(v, f) for f, v in doms.items()},
                base=BaseCycle.from_dict(d["base_cycle"]),
                root=RootScale.from_dict(d["root"]),
                smoothing=SmoothingSettings.from_dict(d["smoothing"]),
                sync=dict(d["sync"]),
                calibration=d["calibration"],
                provenance=dict(d.get("provenance", {})),
                data_residual=DataResidual.from_dict(d["data_residual"]) if "data_residual" in d else None,
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise MappingError(f"malformed mapping: {type(exc).__name__}: {exc}") from None


def _curves_from_list(v: Any) -> dict[tuple[str, str], dict[str, MappingCurve]]:
    """The file's ``curves`` list as ``{(finger, joint): {"rising": curve, "falling": curve}}``; errors name
    the entry (its index and pair) and the direction."""
    if not isinstance(v, list):
        raise MappingError(f"malformed mapping: 'curves' must be a list of objects with keys "
                           f"{', '.join(_CURVE_ENTRY_KEYS)}, got {type(v).__name__}")
    curves: dict[tuple[str, str], dict[str, MappingCurve]] = {}
    for i, c in enumerate(v):
        c = _object(c, f"curves[{i}]", _CURVE_ENTRY_KEYS)
        pair = (c["finger"], c["joint"])
        if not all(isinstance(u, str) for u in pair):
            raise MappingError(f"curves[{i}]: finger and joint must be names, got {pair!r}")
        if pair in curves:  # the later entry would silently replace the earlier one
            raise MappingError(f"curves[{i}]: a second entry for {pair[0]} -> {pair[1]}")
        curves[pair] = {}
        for k in DIRECTIONS:
            try:
                curves[pair][k] = MappingCurve.from_dict(c[k])
            except MappingError as exc:
                raise MappingError(f"curves[{i}] ({pair[0]} -> {pair[1]}) {k}: {exc}") from None
    return curves


def _domain(v: Any, finger: Any) -> tuple[float, float]:
    """A ``finger_domains`` entry: exactly two numbers ``[x0, x1]`` (their range is checked by
    :class:`Mapping`)."""
    if not isinstance(v, list) or len(v) != 2 or not all(
            isinstance(u, (int, float)) and not isinstance(u, bool) for u in v):
        raise MappingError(f"finger_domains.{finger} must be a pair [x0, x1] of numbers with "
                           f"0 <= x0 < x1 <= 1, got {_short(v)}")
    return _number(v[0], f"finger_domains.{finger}"), _number(v[1], f"finger_domains.{finger}")


def _calibration(v: Any) -> NDArray[np.int64]:
    """``(5, 2)`` int64 [straight, fist] counts per finger, by the glove take's rule
    (:func:`~simglove.glove.calibration.check_calibration`: whole counts, straight != fist, and within a
    32-bit integer); :class:`MappingError` names the value and what is valid."""
    valid = "valid: 5 [straight, fist] pairs (thumb..little) of whole sensor counts with straight != fist"
    try:
        a = np.asarray(v)
    except (ValueError, OverflowError):  # ragged, or an int beyond a float
        a = np.zeros(0, dtype=object)
    shown = _short(a.tolist() if a.dtype.kind in "iuf" else v, 200)
    if a.shape != (5, 2) or a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)):
        raise MappingError(f"mapping: calibration must be (5, 2) numbers, got {shown} ({valid})")
    try:
        checked = check_calibration(a)
    except CalibrationError as exc:
        raise MappingError(f"mapping: {exc}, got {shown} ({valid})") from None
    return checked.astype(np.int64)


def _dumps(d: dict[str, Any]) -> str:
    """Indented JSON, but the data residual's rows one to a line (not a number to a line)."""
    tables = {}
    for f, r in d.get("data_residual", {}).get("fingers", {}).items():
        key = f"\u0000rows:{f}"
        tables[json.dumps(key)], r["rows"] = r["rows"], key
    text = json.dumps(d, indent=1)
    for key, rows in tables.items():
        body = ",\n".join("    " + json.dumps(row, separators=(",", ":")) for row in rows)
        text = text.replace(key, "[\n" + body + "\n   ]", 1)
    return text


def save_mapping(mapping: Mapping, path: str | os.PathLike[str]) -> Path:
    """Write ``mapping`` as indented JSON, atomically (:func:`simglove.files.atomic_write`: a failure is
    an :class:`~simglove.errors.OutputError` naming the path, and leaves nothing behind)."""
    from simglove.files import atomic_write

    return atomic_write(path, (_dumps(mapping.to_dict()) + "\n").encode("utf-8"))


def load_mapping(path: str | os.PathLike[str]) -> Mapping:
    """Read and validate a mapping file; :class:`MappingError` names the problem."""
    p = Path(path)
    try:
        d = json.loads(p.read_text())
    except FileNotFoundError:
        raise MappingError(f"{p}: no such mapping file") from None
    except OSError as exc:  # a folder, no permission, an I/O error
        raise MappingError(f"{p}: cannot read the mapping file ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise MappingError(f"{p}: not JSON ({exc})") from None
    if not isinstance(d, dict):
        raise MappingError(f"{p}: a mapping is a JSON object")
    try:
        return Mapping.from_dict(d)
    except MappingError as exc:
        raise MappingError(f"{p}: {exc}") from None
