"""The :class:`Mapping` the capture stage produces and the reproduction stage uses, and its JSON file.

The file is versioned, human-readable JSON: topology, the rising and falling curves of every
(finger, joint) pair (knots, coefficients, domain, range, limits), filter settings, sync quality,
calibration, the base motion's phase-indexed cycle (for the degrees of freedom the glove does not
drive), the wrist → root scale factors, and provenance.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError
from simglove.mapping.curves import MappingCurve
from simglove.mapping.data_residual import DataResidual
from simglove.mapping.signal import SmoothingSettings
from simglove.mapping.topology import Topology

#: Written by this simglove. Version 2 added the curves' optional ``phase_residual``, version 3 the
#: optional ``data_residual``; older files still load, without them.
MAPPING_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
MAPPING_KIND = "simglove.mapping"
F = NDArray[np.float64]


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
        n = self.hinges.shape[0]
        if self.hinges.shape != (n, len(JOINT_NAMES)) or n < 8:
            raise MappingError(f"base cycle: hinges must be (N>=8, {len(JOINT_NAMES)}), got "
                               f"{self.hinges.shape}")
        if self.root_height.shape != (n,) or self.root_tilt.shape != (n, 4):
            raise MappingError("base cycle: root_height/root_tilt disagree with hinges in length")
        if not (0.0 < self.tip_phase < 1.0 and 0.0 < self.period < np.inf and np.isfinite(self.speed)):
            raise MappingError(f"base cycle: bad tip_phase {self.tip_phase} / period {self.period} / "
                               f"speed {self.speed}")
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
        try:
            if list(d["hinge_names"]) != list(JOINT_NAMES):
                raise MappingError("base cycle: hinge_names do not match this simglove's joints")
            return cls(np.array(d["hinges"], float), np.array(d["root_height"], float),
                       np.array(d["root_tilt"], float), float(d["tip_phase"]), float(d["period_s"]),
                       float(d["speed_m_per_s"]))
        except KeyError as exc:
            raise MappingError(f"base cycle: missing key {exc}") from None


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
        vals = (self.scale, self.heading_offset, self.wrist_height, self.wrist_speed, self.lift_scale,
                self.lift_deadband)
        if not all(np.isfinite(v) for v in vals) or self.scale <= 0 or self.lift_scale <= 0 \
                or self.lift_deadband < 0:
            raise MappingError(f"root scale: invalid values {vals}")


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
        calibration: ``(5, 2)`` raw min/max of the glove used.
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
        for pair in self.topology:
            c = self.curves.get(tuple(pair))
            if c is None or set(c) != {"rising", "falling"}:
                raise MappingError(f"mapping: pair {pair} lacks its rising and falling curves")
        for f in self.topology.fingers:
            if f not in self.finger_domains:
                raise MappingError(f"mapping: no flex domain for finger {f!r}")
            lo, hi = self.finger_domains[f]
            if not (0.0 <= lo < hi <= 1.0):  # NaN fails too
                raise MappingError(f"mapping: finger {f!r}'s flex domain must satisfy 0 <= x0 < x1 <= 1, "
                                   f"got ({lo}, {hi})")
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
            "root": {"scale": self.root.scale, "heading_offset_rad": self.root.heading_offset,
                     "wrist_height_m": self.root.wrist_height, "wrist_speed_m_per_s": self.root.wrist_speed,
                     "lift_scale": self.root.lift_scale, "lift_deadband_m": self.root.lift_deadband},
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
        try:
            curves = {
                (c["finger"], c["joint"]): {k: MappingCurve.from_dict(c[k]) for k in ("rising", "falling")}
                for c in d["curves"]
            }
            r = d["root"]
            return cls(
                topology=Topology.from_dict(d["topology"]),
                curves=curves,
                finger_domains={f: (float(v[0]), float(v[1])) for f, v in d["finger_domains"].items()},
                base=BaseCycle.from_dict(d["base_cycle"]),
                root=RootScale(float(r["scale"]), float(r["heading_offset_rad"]),
                               float(r["wrist_height_m"]), float(r["wrist_speed_m_per_s"]),
                               float(r["lift_scale"]), float(r.get("lift_deadband_m", 0.006))),
                smoothing=SmoothingSettings.from_dict(d["smoothing"]),
                sync=dict(d["sync"]),
                calibration=np.array(d["calibration"], dtype=np.int64).reshape(5, 2),
                provenance=dict(d.get("provenance", {})),
                data_residual=DataResidual.from_dict(d["data_residual"]) if "data_residual" in d else None,
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise MappingError(f"malformed mapping: {type(exc).__name__}: {exc}") from None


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
    """Write ``mapping`` as indented JSON (atomically: a temporary file, then a rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(_dumps(mapping.to_dict()) + "\n")
    os.replace(tmp, p)
    return p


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
