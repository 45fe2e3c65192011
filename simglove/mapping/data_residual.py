"""The capture's data residual: what the mapper still misses, looked up by the finger's recent course.

The curves (and their phase residuals) say where a joint is from the finger's flex, its direction and
its time into the half-cycle; where the finger is flat while the joint still moves (a knee around the
finger's tip) and where the base motion varies from cycle to cycle, they are off by several degrees
(``docs/mapping.md``). This layer learns those misses from the capture itself: the capture take is
run through the mapper, and every frame of the matched span gives one row, a *feature* vector (the
finger's smoothed flex at :data:`OFFSETS_S` around the answered moment, scaled by the finger's
captured domain; the latest of them is the newest smoothed value the delay leaves) and the
*correction* that frame needed per joint (the base motion at the warped time minus the mapper's
output). During reproduction the mapper looks its features up among the rows (the :data:`K_NEAREST`
nearest, :mod:`simglove.mapping.residual_lookup`) and adds their corrections, weighted by the inverse
of the distance plus :data:`EPS`.

A performance unlike the capture (a hop, a run, larger strides) has features far from every row:
the correction fades out with the mean distance of the neighbours (full below ``gate[0]``, none above
``gate[1]``), so edits keep what the curves and Eq. (1) make of them. Measured (built-in walk's
mapping): new walks, zigzags and turns have mean distances of 0.15-0.19 (median), hops, runs and big
strides 0.55-0.9; with the gate at 0.2-0.3, 95 % of a walk's frames are corrected, 11 % of a hop's
(by 0.1 deg on average), 6 % of big strides', none of a run's.

It is a final additive layer: the mapper's own state (switch offsets, trackers) never sees it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError

F = NDArray[np.float64]

#: Feature times (s) relative to the answered moment (the pose's time); the positive ones are within
#: the mapper's delay (at 60 Hz: frames -24, -16, -8, -4, 0, +3, +5, the last the newest smoothed value).
OFFSETS_S = (-0.4, -16 / 60, -8 / 60, -4 / 60, 0.0, 0.05, 5 / 60)
#: Neighbours averaged per lookup.
K_NEAREST = 8
#: Mean neighbour distance (feature units: flex over the captured domain) below which the correction
#: is applied in full, and above which not at all.
GATE = (0.2, 0.3)
#: Rows a finger needs at least (a search looks at 32 candidates; a capture has hundreds).
MIN_ROWS = 32
#: Added to the distances before inverting them (an exact match does not take all the weight).
EPS = 0.005


@dataclass(frozen=True, eq=False)
class FingerResidual:
    """One finger's rows.

    Attributes:
        joints: the joints corrected, in the order of the correction columns.
        features: ``(N, K)`` feature rows (flex at :attr:`DataResidual.offsets_s`, scaled).
        corrections: ``(N, len(joints))`` corrections, rad.
    """

    joints: tuple[str, ...]
    features: F
    corrections: F

    def __post_init__(self) -> None:
        f, c = np.asarray(self.features, dtype=np.float64), np.asarray(self.corrections, dtype=np.float64)
        if f.ndim != 2 or c.ndim != 2 or f.shape[0] != c.shape[0] or c.shape[1] != len(self.joints):
            raise MappingError(f"data residual: features (N, K) and corrections (N, {len(self.joints)}) "
                               f"needed, got {f.shape} and {c.shape}")
        if f.shape[0] < MIN_ROWS or f.shape[1] < 2 or not (np.isfinite(f).all() and np.isfinite(c).all()):
            raise MappingError(f"data residual: rows must be finite, at least {MIN_ROWS} of at least 2 "
                               f"features, got {f.shape[0]} of {f.shape[1]}")
        if len(set(self.joints)) != len(self.joints):
            raise MappingError(f"data residual: joints must be distinct, got {list(self.joints)}")
        object.__setattr__(self, "features", f)
        object.__setattr__(self, "corrections", c)


@dataclass(frozen=True, eq=False)
class DataResidual:
    """The rows of every mapped finger, and how to look them up.

    Attributes:
        fingers: ``{finger: FingerResidual}``.
        offsets_s: feature times relative to the answered moment, s (increasing).
        k: neighbours averaged (at most :data:`MIN_ROWS`); gate: ``(full, none)`` mean neighbour
            distances (see module doc).
        rate_hz: the capture take's frame rate: consecutive rows are ``1 / rate_hz`` s apart.
    """

    fingers: dict[str, FingerResidual]
    offsets_s: tuple[float, ...] = OFFSETS_S
    k: int = K_NEAREST
    gate: tuple[float, float] = GATE
    rate_hz: float = 60.0

    def __post_init__(self) -> None:
        off = tuple(float(o) for o in self.offsets_s)
        if not off or any(b <= a for a, b in itertools.pairwise(off)) or not np.isfinite(off).all():
            raise MappingError(f"data residual: offsets_s must increase, got {self.offsets_s}")
        object.__setattr__(self, "offsets_s", off)
        if len(off) < 2:
            raise MappingError(f"data residual: offsets_s needs at least 2 times, got {list(off)}")
        if isinstance(self.k, bool) or not isinstance(self.k, int) or not 1 <= self.k <= MIN_ROWS:
            raise MappingError(f"data residual: k must be an integer in [1, {MIN_ROWS}], got {self.k!r}")
        g0, g1 = (float(g) for g in self.gate)
        if not 0 <= g0 < g1 < math.inf:
            raise MappingError(f"data residual: gate must be 0 <= full < none, finite, got {self.gate}")
        object.__setattr__(self, "gate", (g0, g1))
        rate = float(self.rate_hz)
        if not (math.isfinite(rate) and rate > 0):
            raise MappingError(f"data residual: rate_hz must be a positive number, got {self.rate_hz!r}")
        object.__setattr__(self, "rate_hz", rate)
        for name, fr in self.fingers.items():
            if fr.features.shape[1] != len(off):
                raise MappingError(f"data residual: finger {name!r} has {fr.features.shape[1]} features "
                                   f"per row, offsets_s gives {len(off)}")

    def to_dict(self) -> dict[str, Any]:
        return {"offsets_s": list(self.offsets_s), "k": self.k, "gate": list(self.gate),
                "rate_hz": self.rate_hz,
                "fingers": {f: {"joints": list(r.joints),
                                "rows": np.hstack([r.features, r.corrections]).tolist()}
                            for f, r in self.fingers.items()}}

    @classmethod
    def from_dict(cls, d: Any) -> DataResidual:
        try:
            if not isinstance(d["offsets_s"], list) or not all(
                    isinstance(o, (int, float)) and not isinstance(o, bool) for o in d["offsets_s"]):
                raise MappingError(f"data residual: offsets_s must be a list of numbers (s), got "
                                   f"{d['offsets_s']!r}")
            off = tuple(float(o) for o in d["offsets_s"])
            fingers = {}
            for f, r in d["fingers"].items():
                joints = tuple(str(j) for j in r["joints"])
                if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for row in r["rows"]
                           for v in row):
                    raise MappingError(f"data residual: finger {f!r}'s rows must hold numbers only")
                rows = np.array(r["rows"], dtype=np.float64)
                if rows.ndim != 2 or rows.shape[1] != len(off) + len(joints):
                    raise MappingError(f"data residual: finger {f!r}'s rows must have {len(off)} features "
                                       f"and {len(joints)} corrections each, got shape {rows.shape}")
                fingers[str(f)] = FingerResidual(joints, rows[:, :len(off)], rows[:, len(off):])
            return cls(fingers, off, d["k"], tuple(d["gate"]), d.get("rate_hz", 60.0))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise MappingError(f"malformed data residual: {type(exc).__name__}: {exc}") from None


def learn_data_residual(mapping: Any, take: Any, base: Any, syncs: dict[str, Any]) -> DataResidual:
    """The rows of ``mapping`` (a capture's, without a data residual) on its capture ``take``: the
    base motion (``BaseSignals``) at each answered moment's warped time (``syncs``: per finger its
    ``SyncResult``; only the span it matched) minus the mapper's output there."""
    from simglove.mapping.online import tracker_frames
    from simglove.mapping.perform import StreamingMapper

    sm = StreamingMapper(mapping, rate_hz=take.rate_hz)
    blk = sm.step_block(take.t, take.flex, take.wrist_pos, take.tracked)  # as perform_take, in one block
    window, delay = tracker_frames(take.rate_hz)
    lead = delay - (window - 1) // 2
    back = np.array([min(lead, round(o * take.rate_hz)) for o in OFFSETS_S], dtype=np.intp) - lead
    n = take.n_frames
    tp = blk.t  # each pose's moment (the frame the mapper's delay reaches back to)
    fingers = {}
    for i, f in enumerate(sm.fingers):
        sync = syncs.get(f)
        if sync is None:
            continue
        joints = mapping.topology.joints_of(f)
        x0, x1 = mapping.finger_domains[f]
        a = (blk.flex_smooth[:, i] - x0) * (1.0 / (x1 - x0))  # as the lookup scales them
        idx = np.maximum(np.arange(n)[:, None] + back, 0)
        use = (tp > sync.t_finger[0]) & (tp < sync.t_finger[-1])
        rows = np.flatnonzero(use)
        if rows.size < MIN_ROWS:
            continue
        tw = sync.warp(tp[rows])
        corr = np.stack([np.interp(tw, base.t, base.angle(j)) - blk.poses[rows, 7 + JOINT_NAMES.index(j)]
                         for j in joints], axis=1)
        fingers[f] = FingerResidual(joints, np.round(a[idx[rows]], 5), np.round(corr, 6))
    return DataResidual(fingers, rate_hz=float(take.rate_hz))
