"""Capture-stage signal processing (paper Sec. 4.2): average filter, Fourier series, tips and pits.

Signals are 1-D: times ``t`` ``(N,)`` s, strictly increasing, possibly non-uniform; values ``x``
``(N,)`` (finger flex in [0, 1], or joint angles in rad). Pipeline: :func:`moving_average`, then
:func:`fourier_smooth` (a truncated Fourier series fitted by least squares, period from
:func:`estimate_period`), then :func:`find_extrema`. :func:`smooth_signal` runs the first two.

Harmonic rule (:func:`harmonics_for`): ``n = min(harmonic_ratio, floor(max_freq_hz * period),
floor(period / (4 dt)))``, at least 1. With the defaults (5, 6 Hz) a 1.1 s gait cycle keeps 5
harmonics (up to 4.5 Hz), a 0.6 s run 3; the last bound keeps >= 4 samples per shortest wave.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from simglove.errors import MappingError, unknown_choice

FloatArray = NDArray[np.float64]
_MODES = ("auto", "global", "windowed")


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


def moving_average(x: ArrayLike, window: int) -> FloatArray:
    """Centred moving average ``(N,)`` of ``x`` ``(N,)`` over ``window`` samples (even: +1).

    Edge-aware: the window shrinks symmetrically at the ends (sample ``i`` averages
    ``x[i-h : i+h+1]``, ``h = min(window // 2, i, N-1-i)``), so the output never lags.
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim != 1 or not np.all(np.isfinite(xa)):
        raise MappingError(f"x must be a finite 1-D array, got shape {xa.shape}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise MappingError(f"window must be a positive int (samples), got {window!r}")
    n, i = xa.size, np.arange(xa.size)
    h = np.minimum(np.minimum(int(window) // 2, i), n - 1 - i)
    c = np.concatenate(([0.0], np.cumsum(xa)))
    return (c[i + h + 1] - c[i - h]) / (2 * h + 1)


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


def harmonics_for(period: float, dt: float, *, harmonic_ratio: int = 5,
                  max_freq_hz: float = 6.0) -> int:
    """Harmonic count for ``period`` (s) sampled every ``dt`` (s); the rule is in the module doc."""
    if not (period > 0.0 and dt > 0.0):
        raise MappingError(f"period and dt must be positive, got {period}, {dt}")
    n = min(harmonic_ratio, math.floor(max_freq_hz * period), math.floor(period / (4.0 * dt)))
    return max(1, int(n))


@dataclass(frozen=True)
class SmoothingSettings:
    """How capture signals are smoothed; JSON-safe via :meth:`to_dict` / :meth:`from_dict`.

    Attributes:
        window: moving-average window, samples (1: none).
        n_harmonics: fixed harmonic count, or ``None`` for :func:`harmonics_for`'s rule, whose
            parameters are ``harmonic_ratio`` and ``max_freq_hz`` (Hz).
        mode: ``"global"`` one series over the take; ``"windowed"`` local fits over
            ``window_periods`` periods blended with cos² windows (slow cadence changes, drifting
            lag); ``"auto"``: global unless its RMS residual over the signal's std exceeds
            ``windowed_threshold`` and the windowed fit cuts the residual by >= 20 %.
        trend: add a linear term (sensor drift) to every fit.
        local_period: windowed fits pick their own period in 0.8..1.25 x the global one (slowly
            varying cadence); False keeps the global period (phase drift only).
        robust_iterations: Tukey-biweight reweightings of each fit (c = 4.685 robust sigmas,
            sigma >= 2 % of the signal's std), so twitches do not pull the curve; 0: plain LSQ.
    """

    window: int = 5
    n_harmonics: int | None = None
    harmonic_ratio: int = 5
    max_freq_hz: float = 6.0
    mode: Literal["auto", "global", "windowed"] = "auto"
    windowed_threshold: float = 0.1
    window_periods: float = 2.0
    trend: bool = True
    robust_iterations: int = 2
    local_period: bool = True

    def __post_init__(self) -> None:
        for name in ("window", "harmonic_ratio", "n_harmonics", "robust_iterations"):
            v = getattr(self, name)
            if v is None and name == "n_harmonics":
                continue
            least = 0 if name == "robust_iterations" else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise MappingError(f"smoothing settings: {name} must be an int >= 1 (>= 0 for "
                                   f"robust_iterations), got {v!r}")
        if self.mode not in _MODES:
            raise MappingError(unknown_choice("smoothing mode", self.mode, _MODES))
        for name in ("max_freq_hz", "windowed_threshold", "window_periods"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 or v == math.inf:
                raise MappingError(f"smoothing settings: {name} must be > 0, not {v!r}")
        if self.window_periods < 1.0 or not isinstance(self.trend, bool) \
                or not isinstance(self.local_period, bool):
            raise MappingError("smoothing settings: window_periods must be >= 1; trend and "
                               "local_period bools")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SmoothingSettings:
        known = [f.name for f in fields(cls)]
        bad = sorted(set(d) - set(known))
        if bad:
            raise MappingError(unknown_choice("smoothing settings key", bad[0], known))
        return cls(**d)


@dataclass(frozen=True, eq=False)
class SmoothResult:
    """A fitted Fourier smoothing, callable at any times ``(M,)`` s -> values ``(M,)``.

    ``x_smooth`` ``(N,)`` is the fit at the input times ``t``. ``coefficients`` is ``(C,)``
    (global) or ``(W, C)`` (windowed: one row per window centred at ``centres`` ``(W,)`` s, each
    ``window_length`` s long). Residuals are RMS, in signal units and relative to its std.
    """

    t: FloatArray
    x_smooth: FloatArray
    period: float
    n_harmonics: int
    method: Literal["global", "windowed"]
    residual_rms: float
    relative_residual: float
    global_relative_residual: float
    coefficients: FloatArray
    tc: float
    trend: bool
    centres: FloatArray = field(default_factory=lambda: np.zeros(0))
    window_length: float = 0.0
    local_periods: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        if self.method not in ("global", "windowed"):
            raise MappingError(unknown_choice("smoothing method", self.method, _MODES[1:]))
        if np.shape(self.t) != np.shape(self.x_smooth) or not self.period > 0.0:
            raise MappingError("smooth result: t and x_smooth must match and the period be > 0")
        rows = np.shape(self.coefficients)[0] if np.ndim(self.coefficients) == 2 else -1
        if self.method == "windowed" and (rows != np.size(self.centres) or self.window_length <= 0
                                          or np.size(self.local_periods) != rows):
            raise MappingError("smooth result: windowed fit needs one coefficient row per centre")

    def __call__(self, t: ArrayLike) -> FloatArray:
        ta = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if self.method == "global":
            a = _design(ta, self.period, self.n_harmonics, self.tc, self.trend)
            return a @ self.coefficients
        return _eval_windowed(ta, self.local_periods, self.n_harmonics, self.trend, self.centres,
                              self.window_length, self.coefficients)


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


def _prepare(t: ArrayLike, x: ArrayLike, period: float | None, n_harmonics: int | None,
             s: SmoothingSettings) -> tuple[FloatArray, FloatArray, float, int]:
    ta, xa = _series(t, x, min_len=8)
    p = estimate_period(ta, xa) if period is None else float(period)
    if not (math.isfinite(p) and p > 0.0):
        raise MappingError(f"period must be positive, got {period!r}")
    dt = float(np.median(np.diff(ta)))
    nh = n_harmonics or s.n_harmonics or harmonics_for(
        p, dt, harmonic_ratio=s.harmonic_ratio, max_freq_hz=s.max_freq_hz)
    if ta.size <= 2 * nh + 4:
        raise MappingError(f"{ta.size} samples are too few for {nh} harmonics")
    return ta, xa, p, nh


def _windowed(ta: FloatArray, xa: FloatArray, p: float, nh: int, s: SmoothingSettings,
              rms_global: float) -> SmoothResult:
    """Robust local fits over ``window_periods`` periods, hop half a window, cos²-blended."""
    length = s.window_periods * p
    centres = ta[0] + 0.5 * length * np.arange(math.ceil((ta[-1] - ta[0]) / (0.5 * length)) + 1)
    sl = _slices(ta, centres, length)
    # A window hanging off the end with too few samples is dropped; its neighbours cover its span.
    keep = [j for j, (lo, hi) in enumerate(sl) if hi - lo > 2 * nh + 4]
    if not keep:
        raise MappingError(f"too few samples for {nh} harmonics in any {length:.2f} s window")
    centres, sl = centres[keep], [sl[j] for j in keep]
    designs, blends, den, periods = [], [], np.zeros_like(ta), np.full(centres.size, p)
    for j, ((lo, hi), c) in enumerate(zip(sl, centres, strict=True)):
        if s.local_period:
            periods[j] = _local_period(ta[lo:hi], xa[lo:hi], p, nh, c, s.trend)
        designs.append(_design(ta[lo:hi], periods[j], nh, c, s.trend))
        blends.append(_blend(ta[lo:hi], c, length))
        den[lo:hi] += blends[-1]
    coefs = np.zeros((centres.size, designs[0].shape[1]))
    std, w = float(np.std(xa)) or 1.0, None
    for it in range(s.robust_iterations + 1):
        num = np.zeros_like(ta)
        for j, (lo, hi) in enumerate(sl):
            coefs[j] = _wlstsq(designs[j], xa[lo:hi], None if w is None else w[lo:hi])
            num[lo:hi] += blends[j] * (designs[j] @ coefs[j])
        fit = num / den
        if it < s.robust_iterations:
            w = _tukey(xa - fit, 0.02 * std)
    rms = float(np.sqrt(np.mean((xa - fit) ** 2)))
    return SmoothResult(ta, fit, p, nh, "windowed", rms, rms / std, rms_global / std, coefs,
                        0.5 * float(ta[0] + ta[-1]), s.trend, centres, length, periods)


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


def windowed_fourier_smooth(t: ArrayLike, x: ArrayLike, *, period: float | None = None,
                            n_harmonics: int | None = None,
                            settings: SmoothingSettings | None = None) -> SmoothResult:
    """The windowed fit alone: local robust Fourier fits over ``settings.window_periods`` periods
    (hop half a window) blended with cos² windows; for slowly varying cadence or drifting lag.

    Arguments as :func:`fourier_smooth`; ``global_relative_residual`` of the result is NaN.
    """
    s = settings or SmoothingSettings()
    ta, xa, p, nh = _prepare(t, x, period, n_harmonics, s)
    return _windowed(ta, xa, p, nh, s, math.nan)


def fourier_smooth(t: ArrayLike, x: ArrayLike, *, period: float | None = None,
                   n_harmonics: int | None = None,
                   settings: SmoothingSettings | None = None) -> SmoothResult:
    """Truncated Fourier series of ``x(t)`` fitted by least squares; see :class:`SmoothingSettings`.

    ``period`` (s) defaults to :func:`estimate_period`, ``n_harmonics`` to the settings or the rule.
    ``method`` in the result reports whether the global or the windowed fit was used.
    """
    s = settings or SmoothingSettings()
    ta, xa, p, nh = _prepare(t, x, period, n_harmonics, s)
    if s.mode == "windowed":
        return _windowed(ta, xa, p, nh, s, math.nan)
    tc = 0.5 * float(ta[0] + ta[-1])
    a = _design(ta, p, nh, tc, s.trend)
    std, w = float(np.std(xa)) or 1.0, None
    for it in range(s.robust_iterations + 1):
        coef = _wlstsq(a, xa, w)
        fit = a @ coef
        if it < s.robust_iterations:
            w = _tukey(xa - fit, 0.02 * std)
    rms_g = float(np.sqrt(np.mean((xa - fit) ** 2)))
    res = SmoothResult(ta, fit, p, nh, "global", rms_g, rms_g / std, rms_g / std, coef, tc, s.trend)
    if s.mode == "global" or rms_g / std <= s.windowed_threshold:
        return res
    res_w = _windowed(ta, xa, p, nh, s, rms_g)
    return res if res_w.residual_rms > 0.8 * rms_g else res_w


def smooth_signal(t: ArrayLike, x: ArrayLike, settings: SmoothingSettings | None = None, *,
                  period: float | None = None) -> SmoothResult:
    """The paper's pre-processing: :func:`moving_average`, then :func:`fourier_smooth`."""
    s = settings or SmoothingSettings()
    ta, xa = _series(t, x, min_len=8)
    return fourier_smooth(ta, moving_average(xa, s.window), period=period, settings=s)
