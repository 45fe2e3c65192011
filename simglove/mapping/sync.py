"""Synchronise the finger's tips and pits with a joint's (paper Sec. 3.2, 4.2), and cut half-cycles.

The finger mimics the body with a reaction delay, so a finger extremum at ``t_f`` answers the joint
extremum at about ``t_j = t_f - lag`` (``lag`` > 0: the finger is late). :func:`sync_extrema`
matches tips to tips and pits to pits *in order* by dynamic programming (a small Needleman-Wunsch):

* a match costs ``((t_f - lag_k - t_j) / (time_scale * period))**2 + amplitude_weight *
  (z_f - z_j)**2`` where ``z`` is an extremum's value normalised by its own signal's median tip
  and pit levels (a tip sits near +0.5, a pit near -0.5, a twitch's small tip near 0); matches
  further apart than half a period are not allowed;
* skipping one extremum on either side costs ``skip_cost`` (a missed cycle skips a tip and a pit on
  the joint side, a spurious one on the finger side), so a match is kept only when it costs less
  than ``2 * skip_cost``. Unmatched extrema before the first or after the last match (the two
  recordings need not start together) are reported as *trimmed*, not *skipped*.

``lag_k`` is the global lag of the extremum's kind: the median, over finger tips (pits), of the
offset to the nearest joint tip (pit) within half a period of ``expected_lag``, which resolves the
one-period ambiguity. Tips and pits get their own lag because a joint's profile need not be as
symmetric as the finger's (a knee flexes faster than it extends), which shifts its tips and pits
differently against the finger's.
The matched pairs define a piecewise-linear, strictly increasing warp ``t_f -> t_j`` (slope 1 past
the ends) and its inverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import MappingError
from simglove.mapping.extrema import Extrema

FloatArray = NDArray[np.float64]
Direction = Literal["rising", "falling"]


@dataclass(frozen=True)
class HalfCycle:
    """A matched half-cycle: ``rising`` = pit -> tip ("incremental"), ``falling`` = tip -> pit.

    ``finger`` and ``joint`` are its ``(start, end)`` times in each signal's time base, seconds.
    """

    direction: Direction
    finger: tuple[float, float]
    joint: tuple[float, float]

    def __post_init__(self) -> None:
        if self.direction not in ("rising", "falling"):
            raise MappingError(f"unknown direction {self.direction!r}; valid: falling, rising")
        if not (self.finger[0] < self.finger[1] and self.joint[0] < self.joint[1]):
            raise MappingError(f"half-cycle must end after it starts: {self.finger}, {self.joint}")


#: Sync score (:attr:`SyncResult.score`) below which a capture's take did not follow the base motion's
#: cycles: the capture warns, ``simglove regress`` fails (the virtual hand's mimic scores 0.9 or more).
SYNC_SCORE_MIN = 0.6


@dataclass(frozen=True, eq=False)
class SyncResult:
    """Matched extrema, the time warp and the quality report of :func:`sync_extrema`.

    Attributes:
        pairs: ``(n, 2)`` indices (finger extremum, joint extremum) of the matches, in order.
        t_finger, t_joint: ``(n,)`` matched times, s, both strictly increasing.
        kinds: ``(n,)`` +1 tip / -1 pit.
        period: joint cycle period used for the scales, s.
        lag: global lag (median over both kinds) found before matching, s (finger late: > 0).
        mean_lag, tip_lag, pit_lag: mean of ``t_finger - t_joint`` over all / tip / pit matches, s.
        residual_rms: RMS of ``t_finger - t_joint`` about its kind's mean lag, s.
        skipped_finger, skipped_joint: unmatched extrema between the first and last match.
        trimmed_finger, trimmed_joint: unmatched extrema before the first / after the last match.
        score: ``coverage * exp(-0.5 (residual_rms / (0.1 period))**2)`` in [0, 1], coverage being
            ``2 n / (n_finger + n_joint)`` counted between the first and last matches.
    """

    pairs: NDArray[np.intp]
    t_finger: FloatArray
    t_joint: FloatArray
    kinds: NDArray[np.int8]
    period: float
    lag: float
    mean_lag: float
    tip_lag: float
    pit_lag: float
    residual_rms: float
    skipped_finger: int
    skipped_joint: int
    trimmed_finger: int
    trimmed_joint: int
    score: float

    def __repr__(self) -> str:  # the report, not hundreds of matched times
        return (f"SyncResult({self.n_matched} matched extrema, score {self.score:.2f}, mean lag "
                f"{self.mean_lag:.3f} s, residual {self.residual_rms:.3f} s, period {self.period:.3f} s, "
                f"skipped {self.skipped_finger}/{self.skipped_joint})")

    def __post_init__(self) -> None:
        n = self.t_finger.shape[0]
        if self.pairs.shape != (n, 2) or self.t_joint.shape != (n,) or self.kinds.shape != (n,):
            raise MappingError("sync result: pairs, times and kinds disagree in length")
        if n < 2 or np.any(np.diff(self.t_finger) <= 0) or np.any(np.diff(self.t_joint) <= 0):
            raise MappingError("sync result: matched times must be >= 2 and strictly increasing")

    @property
    def n_matched(self) -> int:
        return int(self.t_finger.size)

    def warp(self, t_finger: ArrayLike) -> FloatArray:
        """Finger time(s) -> joint time(s), s; piecewise linear, slope 1 beyond the matches."""
        return _pwl(np.asarray(t_finger, dtype=np.float64), self.t_finger, self.t_joint)

    def inverse(self, t_joint: ArrayLike) -> FloatArray:
        """Joint time(s) -> finger time(s), s: the exact inverse of :meth:`warp`."""
        return _pwl(np.asarray(t_joint, dtype=np.float64), self.t_joint, self.t_finger)

    def _clean(self, direction: Direction | None) -> NDArray[np.intp]:
        """Match indices ``k`` where ``(k, k+1)`` is a clean half-cycle of ``direction``."""
        d = np.diff(self.pairs, axis=0)
        ok = (d[:, 0] == 1) & (d[:, 1] == 1)
        if direction is not None:
            if direction not in ("rising", "falling"):
                raise MappingError(f"unknown direction {direction!r}; valid: falling, rising")
            ok &= self.kinds[:-1] == (-1 if direction == "rising" else 1)
        return np.flatnonzero(ok)

    def half_cycles(self, direction: Direction | None = None) -> tuple[HalfCycle, ...]:
        """Half-cycles between consecutive matches with nothing skipped in between, in order."""
        tf, tj, kinds = self.t_finger.tolist(), self.t_joint.tolist(), self.kinds.tolist()
        return tuple(HalfCycle("rising" if kinds[k] == -1 else "falling", (tf[k], tf[k + 1]),
                               (tj[k], tj[k + 1])) for k in self._clean(direction).tolist())

    def mask(self, t_finger: ArrayLike, direction: Direction) -> NDArray[np.bool_]:
        """Which finger times ``(M,)`` (s) lie in a clean half-cycle of ``direction`` (ends in)."""
        t = np.asarray(t_finger, dtype=np.float64)
        k = self._clean(direction)
        starts, ends = self.t_finger[k], self.t_finger[k + 1]
        i = np.searchsorted(starts, t, side="right") - 1
        return (i >= 0) & (t <= ends[np.maximum(i, 0)]) if k.size else np.zeros(t.shape, bool)

    def report(self) -> dict[str, Any]:
        """The quality report, JSON-safe."""
        return {"matched": self.n_matched, "skipped_finger": self.skipped_finger,
                "skipped_joint": self.skipped_joint, "trimmed_finger": self.trimmed_finger,
                "trimmed_joint": self.trimmed_joint, "residual_rms_s": self.residual_rms,
                "mean_lag_s": self.mean_lag, "tip_lag_s": self.tip_lag,
                "pit_lag_s": self.pit_lag, "lag_s": self.lag, "period_s": self.period,
                "half_cycles": len(self.half_cycles()), "score": self.score}


def _pwl(t: FloatArray, xk: FloatArray, yk: FloatArray) -> FloatArray:
    """Piecewise-linear through knots ``(xk, yk)``, extended with slope 1 at both ends."""
    y = np.interp(t, xk, yk)
    y = np.where(t < xk[0], yk[0] + (t - xk[0]), y)
    return np.where(t > xk[-1], yk[-1] + (t - xk[-1]), y)


def _levels(e: Extrema) -> FloatArray:
    """Values normalised so the median tip is +0.5 and the median pit -0.5."""
    tips, pits = e.values[e.kinds == 1], e.values[e.kinds == -1]
    hi = float(np.median(tips)) if tips.size else float(np.max(e.values))
    lo = float(np.median(pits)) if pits.size else float(np.min(e.values))
    span = hi - lo if hi - lo > 1e-12 else max(float(np.ptp(e.values)), 1e-12)
    return (e.values - 0.5 * (hi + lo)) / span


def _period(e: Extrema) -> float:
    gaps = [np.diff(e.times[e.kinds == k]) for k in (1, -1)]
    gaps = np.concatenate(gaps)
    if gaps.size == 0:
        raise MappingError("sync: the joint has fewer than 2 tips or pits; cannot tell its period")
    return float(np.median(gaps))


def _global_lag(tf: FloatArray, kf: NDArray[np.int8], tj: FloatArray, kj: NDArray[np.int8],
                expected: float, period: float) -> tuple[float, float, float]:
    """(tip lag, pit lag, overall lag), s: medians of the offsets near ``expected``."""
    d = []
    for kind in (1, -1):
        a, b = tf[kf == kind], tj[kj == kind]
        d.append(np.zeros(0))
        if a.size and b.size:
            i = np.clip(np.searchsorted(b, a - expected), 1, max(b.size - 1, 1))
            lo, hi = b[i - 1], b[np.minimum(i, b.size - 1)]
            near = np.where(np.abs(a - expected - lo) <= np.abs(a - expected - hi), lo, hi)
            off = a - near
            d[-1] = off[np.abs(off - expected) <= 0.5 * period]
    if d[0].size + d[1].size == 0:
        raise MappingError(f"sync: no finger extremum lies within half a period "
                           f"({0.5 * period:.2f} s) of a joint one at lag {expected:.2f} s")
    lag = float(np.median(np.concatenate(d)))
    tip, pit = (float(np.median(x)) if x.size else lag for x in d)
    return tip, pit, lag


def sync_extrema(finger: Extrema, joint: Extrema, *, expected_lag: float = 0.15,
                 period: float | None = None, time_scale: float = 0.15,
                 amplitude_weight: float = 1.0, skip_cost: float = 2.0,
                 min_cycles: int = 2, band: float = 3.0) -> SyncResult:
    """Match ``finger`` to ``joint`` extrema (tips to tips, pits to pits, in order); see module doc.

    Args:
        expected_lag: prior reaction delay, s; the lag found is within half a period of it.
        period: joint cycle period, s (default: median same-kind spacing of ``joint``).
        time_scale: timing tolerance as a fraction of the period.
        amplitude_weight, skip_cost: the cost terms (dimensionless).
        min_cycles: fewest full cycles (pairs of clean matched half-cycles) accepted.
        band: the alignment may drift at most ``band`` periods from the global lag (runs of
            more than ~2 band missed cycles in a row are not bridged).

    Raises:
        MappingError: fewer than ``min_cycles`` full cycles matched, or nothing alignable.
    """
    if len(finger) < 2 or len(joint) < 2:
        raise MappingError(f"sync: need >= 2 extrema on each side, got finger {len(finger)}, "
                           f"joint {len(joint)}")
    p = _period(joint) if period is None else float(period)
    if not (p > 0.0 and math.isfinite(p)) or not time_scale > 0.0 or not skip_cost > 0.0:
        raise MappingError("sync: period, time_scale and skip_cost must be positive")
    tf, kf, tj, kj = finger.times, finger.kinds, joint.times, joint.kinds
    tip_lag, pit_lag, lag = _global_lag(tf, kf, tj, kj, float(expected_lag), p)
    dt = (tf - np.where(kf == 1, tip_lag, pit_lag))[:, None] - tj[None, :]
    cost = (dt / (time_scale * p)) ** 2
    cost += amplitude_weight * (_levels(finger)[:, None] - _levels(joint)[None, :]) ** 2
    cost[(kf[:, None] != kj[None, :]) | (np.abs(dt) > 0.5 * p)] = math.inf
    c = cost.tolist()
    nf, nj, sk, inf = len(tf), len(tj), float(skip_cost), math.inf
    # D[i][j]: least cost aligning finger[:i] with joint[:j] (a global alignment), computed in a
    # band of +-(band) periods around the global lag (Sakoe-Chiba); outside it D is infinite.
    lo_j = np.searchsorted(tj, tf - lag - band * p).tolist()
    hi_j = np.searchsorted(tj, tf - lag + band * p, side="right").tolist()
    D = [[sk * j for j in range(nj + 1)]] + [[sk * i] + [inf] * nj for i in range(1, nf + 1)]
    B = [[0] * (nj + 1) for _ in range(nf + 1)]  # 1 diagonal, 2 skip finger, 3 skip joint
    for i in range(1, nf + 1):
        Di, Dp, ci, Bi = D[i], D[i - 1], c[i - 1], B[i]
        lo, hi = max(1, lo_j[i - 1]), min(hi_j[i - 1] + 1, nj + 1)
        # The last column and the last row are filled whole: the path may leave the band there.
        cols = range(lo, nj + 1) if i == nf else (*range(lo, hi), *((nj,) if hi <= nj else ()))
        for j in cols:
            best, how = Dp[j - 1] + ci[j - 1], 1
            if (v := Dp[j] + sk) < best:
                best, how = v, 2
            if (v := Di[j - 1] + sk) < best:
                best, how = v, 3
            Di[j], Bi[j] = best, how
    if D[nf][nj] == inf:
        raise MappingError("sync: no monotone alignment of the extrema within the band")
    i, j = nf, nj
    pairs: list[tuple[int, int]] = []
    while i > 0 and j > 0:
        how = B[i][j]
        if how == 1:
            pairs.append((i - 1, j - 1))
            i, j = i - 1, j - 1
        elif how == 2:
            i -= 1
        else:
            j -= 1
    pairs.reverse()
    return _result(pairs, finger, joint, p, lag, min_cycles)


def _result(pairs: list[tuple[int, int]], finger: Extrema, joint: Extrema, p: float, lag: float,
            min_cycles: int) -> SyncResult:
    if len(pairs) < 2:
        raise MappingError(f"sync: only {len(pairs)} extrema matched; need {2 * min_cycles} "
                           f"clean half-cycles ({min_cycles} full cycles)")
    pr = np.array(pairs, dtype=np.intp)
    t_f, t_j = finger.times[pr[:, 0]], joint.times[pr[:, 1]]
    d, kinds = t_f - t_j, finger.kinds[pr[:, 0]]
    mean_lag = float(np.mean(d))
    kl = [float(np.mean(d[kinds == k])) if np.any(kinds == k) else mean_lag for k in (1, -1)]
    rms = float(np.sqrt(np.mean((d - np.where(kinds == 1, kl[0], kl[1])) ** 2)))
    span_f = int(pr[-1, 0] - pr[0, 0] + 1)
    span_j = int(pr[-1, 1] - pr[0, 1] + 1)
    n = len(pairs)
    score = 2.0 * n / (span_f + span_j) * math.exp(-0.5 * (rms / (0.1 * p)) ** 2)
    res = SyncResult(pr, t_f, t_j, kinds, p, lag, mean_lag, kl[0], kl[1], rms, span_f - n,
                     span_j - n, len(finger) - span_f, len(joint) - span_j, float(score))
    n_half = len(res.half_cycles())
    if n_half < 2 * min_cycles:
        raise MappingError(f"sync: only {n_half} clean half-cycles matched ({n} extrema); need "
                           f"{2 * min_cycles} ({min_cycles} full cycles). Mimic more cycles (a longer "
                           f"take, or capture --loop S to play a short clip longer), following the clip "
                           f"more closely (the finger lagged it by {lag:.2f} s)")
    return res


def half_cycles(sync: SyncResult, direction: Direction | None = None) -> tuple[HalfCycle, ...]:
    """The rising (pit -> tip) and falling (tip -> pit) half-cycles of ``sync``, in order."""
    return sync.half_cycles(direction)
