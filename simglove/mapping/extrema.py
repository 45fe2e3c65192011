"""Tips and pits (paper Sec. 4.2): where a smoothed curve's tangent is zero.

Hysteresis relative to the signal's range keeps 6-bit quantisation plateaus and noise from producing
spurious extrema; tips and pits always alternate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import MappingError
from simglove.mapping.fourier import FloatArray, _series


@dataclass(frozen=True, eq=False)
class Extrema:
    """Alternating tips (maxima, kind +1) and pits (minima, kind -1) of a signal.

    Attributes:
        times: ``(n,)`` s, strictly increasing (sub-sample refined).
        values: ``(n,)`` signal values there (signal units).
        kinds: ``(n,)`` int8, +1 tip / -1 pit, strictly alternating.
        indices: ``(n,)`` nearest sample index (-1 when built by hand; default).
    """

    times: FloatArray
    values: FloatArray
    kinds: NDArray[np.int8]
    indices: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))

    def __post_init__(self) -> None:
        t, v = np.array(self.times, dtype=np.float64), np.array(self.values, dtype=np.float64)
        k, idx = np.array(self.kinds, dtype=np.int8), np.array(self.indices, dtype=np.intp)
        if idx.size == 0:
            idx = np.full(t.shape, -1, dtype=np.intp)
        if t.ndim != 1 or not (v.shape == k.shape == idx.shape == t.shape):
            raise MappingError("extrema: times, values, kinds, indices must be 1-D, equal length")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise MappingError("extrema: times and values must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise MappingError("extrema: times must be strictly increasing")
        if not np.all(np.isin(k, (-1, 1))) or np.any(k[1:] == k[:-1]):
            raise MappingError("extrema: kinds must be +1 (tip) / -1 (pit) and alternate")
        for name, a in (("times", t), ("values", v), ("kinds", k), ("indices", idx)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.times.size)

    @property
    def tip_times(self) -> FloatArray:
        return self.times[self.kinds == 1]

    @property
    def pit_times(self) -> FloatArray:
        return self.times[self.kinds == -1]


def _zigzag(v: list[float], h: float) -> list[int]:
    """Indices of alternating turning points of ``v`` whose swings are >= ``h`` (hysteresis)."""
    out: list[int] = []
    hi = lo = state = 0
    for i in range(1, len(v)):
        x = v[i]
        if state >= 0 and x > v[hi]:
            hi = i
        elif state <= 0 and x < v[lo]:
            lo = i
        if state >= 0 and x < v[hi] - h:
            out.append(hi)
            state, lo = -1, i
        elif state <= 0 and x > v[lo] + h:
            out.append(lo)
            state, hi = 1, i
    return out


def _prune(t: list[float], v: list[float], min_gap: float) -> list[int]:
    """Drop locally smallest swings until same-kind neighbours are >= ``min_gap`` s apart.

    Removing a pair whose swing is no larger than its neighbours' keeps a valid zigzag (the kept
    neighbours are the more extreme ones), so alternation survives.
    """
    keep = list(range(len(t)))

    def swing(j: int) -> float:
        return abs(v[keep[j + 1]] - v[keep[j]]) if 0 <= j < len(keep) - 1 else math.inf

    while True:
        bad = next((i for i in range(len(keep) - 2) if t[keep[i + 2]] - t[keep[i]] < min_gap), None)
        if bad is None:
            return keep
        j = min((bad, bad + 1), key=swing)
        while swing(nxt := min((j - 1, j + 1), key=swing)) < swing(j):
            j = nxt
        del keep[j : j + 2]


def find_extrema(t: ArrayLike, x_smooth: ArrayLike, *, prominence: float = 0.15,
                 period: float | None = None, min_spacing: float = 0.6) -> Extrema:
    """Tips and pits (zero tangent) of a smoothed signal ``x_smooth(t)`` ``(N,)``.

    Hysteresis: a turning point counts once the signal has moved ``prominence`` times its robust
    range (1st..99th percentile) back from it, so quantisation plateaus and noise give no spurious
    extrema; a plateau resolves to its centre; the endpoints never count. With ``period`` (s),
    extrema closer than ``min_spacing * period`` to a same-kind neighbour are pruned in pairs,
    smallest swing first (twitches, a knee's stance bump). Single-sample extrema are refined by the
    parabola through their 3 samples (time and value).
    """
    ta, xa = _series(t, x_smooth, min_len=3)
    if not 0.0 < prominence < 1.0:
        raise MappingError(f"prominence must be in (0, 1) (of the range), not {prominence}")
    p1, p99 = np.percentile(xa, [1.0, 99.0])
    h = prominence * max(float(p99 - p1), 1e-12)
    starts = np.flatnonzero(np.concatenate(([True], xa[1:] != xa[:-1])))  # plateau starts
    ends = np.concatenate((starts[1:] - 1, [xa.size - 1]))
    vc = xa[starts]
    cand = np.flatnonzero(np.concatenate(([True], (vc[1:-1] - vc[:-2]) * (vc[2:] - vc[1:-1]) < 0,
                                          [True])))  # only local extrema can be turning points
    turns = cand[[i for i in _zigzag(vc[cand].tolist(), h) if 0 < cand[i] < starts.size - 1]]
    lo_i, hi_i = starts[turns], ends[turns]
    tt, vv = 0.5 * (ta[lo_i] + ta[hi_i]), xa[lo_i].copy()
    kinds = np.where(xa[lo_i] > xa[lo_i - 1], 1, -1).astype(np.int8)
    single = np.flatnonzero(lo_i == hi_i)
    if single.size:
        i = lo_i[single]
        a, b = ta[i - 1] - ta[i], ta[i + 1] - ta[i]
        fa, fb = xa[i - 1] - xa[i], xa[i + 1] - xa[i]
        qa = (fa / a - fb / b) / (a - b)
        qb = fa / a - qa * a
        tau = np.clip(-qb / np.where(qa != 0.0, 2.0 * qa, np.inf), a, b)
        tt[single], vv[single] = ta[i] + tau, xa[i] + (qa * tau + qb) * tau
    idx = ((lo_i + hi_i) // 2).astype(np.intp)
    if period is not None:
        if not period > 0.0:
            raise MappingError(f"period must be positive, got {period}")
        keep = _prune(tt.tolist(), vv.tolist(), min_spacing * float(period))
        tt, vv, kinds, idx = tt[keep], vv[keep], kinds[keep], idx[keep]
    return Extrema(tt, vv, kinds, idx)
