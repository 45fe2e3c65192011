"""Fourier series fits (the numerical core of :mod:`simglove.mapping.signal`): validated series, the
design matrix of a truncated Fourier series, weighted least squares with Tukey's robust weights, the
fundamental period (:func:`estimate_period`), and the cos²-blended windowed fits' evaluation.

Times ``t`` ``(N,)`` in s, strictly increasing, possibly non-uniform; values ``x`` ``(N,)`` in signal units.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from simglove.errors import MappingError

FloatArray = NDArray[np.float64]


def _series(t: ArrayLike, x: ArrayLike, *, min_len: int = 4) -> tuple[FloatArray, FloatArray]:
    """Validated float copies of ``t``, ``x``: same length >= ``min_len``, finite, t increasing."""
    ta, xa = np.asarray(t, dtype=np.float64), np.asarray(x, dtype=np.float64)
    if ta.ndim != 1 or xa.shape != ta.shape:
        raise MappingError(f"t and x must be 1-D of equal length, got {ta.shape} and {xa.shape}")
    if ta.size < min_len:
        raise MappingError(f"need at least {min_len} samples, got {ta.size}")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(xa))):
        raise MappingError("t and x must be finite (NaN/inf found)")
    if np.any(np.diff(ta) <= 0.0):
        raise MappingError("t must be strictly increasing")
    return ta, xa


def _design(t: FloatArray, period: Any, nh: int, tc: float, trend: bool) -> FloatArray:
    """Design matrix ``(..., N, 1 + trend + 2 nh)``: 1, u, cos(2 pi k u), sin(2 pi k u), k = 1..nh,
    with ``u = (t - tc) / period`` (``period`` a float, or ``(Q, 1)`` for a batch of Q designs)."""
    u = (t - tc) / period
    c0 = 1 + int(trend)
    a = np.empty((*u.shape, c0 + 2 * nh))
    a[..., 0] = 1.0
    if trend:
        a[..., 1] = u
    w = 2.0 * math.pi * u
    c1, s1 = np.cos(w), np.sin(w)
    a[..., c0], a[..., c0 + nh] = c1, s1
    for k in range(1, nh):  # angle addition: cos/sin((k+1) w) from cos/sin(k w)
        ck, sk = a[..., c0 + k - 1], a[..., c0 + nh + k - 1]
        a[..., c0 + k] = ck * c1 - sk * s1
        a[..., c0 + nh + k] = sk * c1 + ck * s1
    return a


def estimate_period(t: ArrayLike, x: ArrayLike, *, min_period: float = 0.2,
                    max_period: float | None = None, min_correlation: float = 0.5) -> float:
    """Fundamental period (s) of ``x(t)``.

    Autocorrelation (unbiased, normalised) of the linearly detrended signal resampled at its median
    step: the first peak past the first zero crossing that reaches 90 % of the highest one, weighed by
    its overlap (or the peak at a half or a third of its lag if that one is nearly as high: the
    fundamental), refined
    by a parabola, then by the best least-squares fit of a 3-harmonic series within half a spectral
    bin. Lags are searched in [``min_period``, min(duration / 1.5, ``max_period``)].

    Raises:
        MappingError: flat signal, fewer than ~1.5 cycles, or no autocorrelation peak reaching
            ``min_correlation`` (noise only).
    """
    ta, xa = _series(t, x, min_len=8)
    dur = float(ta[-1] - ta[0])
    if np.ptp(xa) <= 1e-12 * max(1.0, float(np.max(np.abs(xa)))):
        raise MappingError("no periodicity: the signal is flat")
    dt = float(np.median(np.diff(ta)))
    tu = ta[0] + dt * np.arange(int(dur / dt) + 1)
    xu = np.interp(tu, ta, xa)
    xu -= np.polyval(np.polyfit(tu - tu[0], xu, 1), tu - tu[0])
    n = xu.size
    lmax = int(min(dur / 1.5, math.inf if max_period is None else max_period) / dt)
    if lmax * dt < min_period or lmax < 4:
        raise MappingError(f"no periodicity: {dur:.2f} s is too short for 1.5 cycles")
    spec = np.fft.rfft(xu, 2 * n)
    r = np.fft.irfft(spec * spec.conj(), 2 * n)[: lmax + 2] / (n - np.arange(lmax + 2))
    if r[0] <= 0.0:
        raise MappingError("no periodicity: the detrended signal is flat")
    r /= r[0]
    neg = np.flatnonzero(r[: lmax + 1] < 0.0)
    if neg.size == 0:
        raise MappingError("no periodicity: autocorrelation never crosses zero (< 1.5 cycles?)")
    lo = max(int(neg[0]), math.ceil(min_period / dt), 1)
    seg = r[lo - 1 : lmax + 2]
    peaks = lo + np.flatnonzero((seg[1:-1] > seg[:-2]) & (seg[1:-1] >= seg[2:]))
    best = float(np.max(r[peaks])) if peaks.size else float("nan")
    if not best >= min_correlation:
        raise MappingError(f"no periodicity: best autocorrelation peak {best:.2f} < "
                           f"{min_correlation} (noise only, or < 1.5 cycles in {dur:.2f} s)")
    # The choice weighs each peak by its overlap (the biased estimate, r (n - lag) / n): at long lags
    # few samples overlap and the unbiased estimate is noisy, so a chance peak at 12 s of a 20 s take
    # could outscore the 1.1 s cycle (0.95 against 0.83) and no sub-multiple check reaches back.
    wpk = r[peaks] * (n - peaks) / n
    k = int(peaks[np.argmax(wpk >= 0.9 * float(np.max(wpk)))])
    # A sub-harmonic check: when the first zero crossing comes late (a strong second harmonic, or a
    # slow drift), the first accepted peak can be two or three cycles; a near-equal peak at k/2 or k/3
    # is the fundamental.
    changed = True
    while changed:  # repeat: a fourfold period halves twice
        changed = False
        for m in (3, 2):
            lo_m, hi_m = max(round(k / m) - 2, math.ceil(min_period / dt), 1), round(k / m) + 3
            if hi_m - lo_m >= 3:
                km = lo_m + int(np.argmax(r[lo_m:hi_m]))
                if lo_m < km < hi_m - 1 and r[km] >= 0.8 * r[k]:
                    k, changed = km, True
                    break
    den = r[k - 1] - 2.0 * r[k] + r[k + 1]
    frac = float(np.clip(0.5 * (r[k - 1] - r[k + 1]) / den, -0.5, 0.5)) if den < 0 else 0.0
    p0 = (k + frac) * dt
    half, tc = max(0.5 * p0 * p0 / dur, 1.5 * dt), 0.5 * float(tu[0] + tu[-1])
    stride = max(1, int(p0 / dt / 16.0))  # >= 16 samples a period is plenty for 3 harmonics
    ts, xs = tu[::stride], xu[::stride]

    def resid(p: float) -> float:
        a = _design(ts, p, 3, tc, True)
        return float(np.sum((xs - a @ _wlstsq(a, xs, None)) ** 2))

    res = minimize_scalar(resid, bounds=(max(p0 - half, 0.5 * p0), p0 + half), method="bounded",
                          options={"xatol": 1e-4 * p0})
    return float(res.x) if res.success else p0


def _slices(t: FloatArray, centres: FloatArray, length: float) -> list[tuple[int, int]]:
    """Index ranges of sorted ``t`` strictly inside each window ``|t - c| < length / 2``."""
    lo = np.searchsorted(t, centres - 0.5 * length, side="right")
    hi = np.searchsorted(t, centres + 0.5 * length, side="left")
    return list(zip(lo.tolist(), hi.tolist(), strict=True))


def _blend(t: FloatArray, c: float, length: float) -> FloatArray:
    """cos² window of ``length`` s at ``c``; with hop ``length / 2`` they sum to 1."""
    return np.cos(math.pi * (t - c) / length) ** 2


def _eval_windowed(t: FloatArray, periods: FloatArray, nh: int, trend: bool, centres: FloatArray,
                   length: float, coefs: FloatArray) -> FloatArray:
    """Blend of the local fits at any times ``t``; beyond every window, the nearest local fit."""
    order = np.argsort(t, kind="stable")
    ts = t[order]
    num, den = np.zeros_like(ts), np.zeros_like(ts)
    for (lo, hi), c, co, p in zip(_slices(ts, centres, length), centres, coefs, periods,
                                  strict=True):
        if hi > lo:
            w = _blend(ts[lo:hi], c, length)
            num[lo:hi] += w * (_design(ts[lo:hi], p, nh, c, trend) @ co)
            den[lo:hi] += w
    out = np.empty_like(ts)
    out[order] = num / np.where(den > 0.0, den, 1.0)
    if np.any(den <= 0.0):
        far = order[den <= 0.0]
        near = np.clip(np.searchsorted(centres, t[far]), 0, centres.size - 1)
        for k, j in zip(far.tolist(), near.tolist(), strict=True):
            out[k] = (_design(t[k : k + 1], periods[j], nh, centres[j], trend) @ coefs[j])[0]
    return out


def _tukey(r: FloatArray, floor: float) -> FloatArray:
    """Tukey biweights ``(N,)`` of residuals ``r`` (c = 4.685 robust sigmas, sigma >= floor)."""
    u = r / (4.685 * max(1.4826 * float(np.median(np.abs(r))), floor))
    return np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)


def _wlstsq(a: FloatArray, x: FloatArray, w: FloatArray | None) -> FloatArray:
    """Weighted least squares by the normal equations (the Fourier columns are near-orthogonal)."""
    aw = a if w is None or np.count_nonzero(w) <= a.shape[1] + 2 else a * w[:, None]
    try:
        return np.linalg.solve(aw.T @ a, aw.T @ x)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(a, x, rcond=None)[0]


#: The local period search's candidates (:func:`_local_period`), relative to the whole signal's period.
_GRID = np.array([0.8, 0.87, 0.94, 1.0, 1.07, 1.15, 1.25])


def _local_period(t: FloatArray, x: FloatArray, p: float, nh: int, c: float, trend: bool) -> float:
    """Best period of one window on a grid of 0.8..1.25 ``p``, refined by a parabola."""
    q = p * _GRID
    a = _design(t, q[:, None], nh, c, trend)  # (Q, n, C): all candidates in one batched solve
    at = a.transpose(0, 2, 1)
    atx = at @ x
    try:
        co = np.linalg.solve(at @ a, atx[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return p
    sse = float(x @ x) - np.sum(co * atx, axis=1)  # residual at the least-squares solution
    k = int(np.argmin(sse))
    if not 0 < k < q.size - 1:
        return float(q[k])
    (x0, x1, x2), (y0, y1, y2) = q[k - 1 : k + 2], sse[k - 1 : k + 2]
    d0, d2 = (y0 - y1) / (x0 - x1), (y2 - y1) / (x2 - x1)
    curv = (d2 - d0) / (x2 - x0)
    return float(np.clip(0.5 * (x1 + x0 - d0 / curv) if curv > 0 else x1, x0, x2))
