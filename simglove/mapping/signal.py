"""Capture-stage signal processing (paper Sec. 4.2): average filter, Fourier series, tips and pits.

Signals are 1-D: times ``t`` ``(N,)`` s, strictly increasing, possibly non-uniform; values ``x``
``(N,)`` (finger flex in [0, 1], or joint angles in rad). Pipeline: :func:`moving_average`, then
:func:`fourier_smooth` (a truncated Fourier series fitted by least squares, period from
:func:`estimate_period`), then :func:`find_extrema`. :func:`smooth_signal` runs the first two.

The Fourier series' numerical core (design matrix, least squares, :func:`estimate_period`, the
windowed fits' evaluation) is :mod:`simglove.mapping.fourier`; ``estimate_period`` is re-exported here.

Harmonic rule (:func:`harmonics_for`): ``n = min(harmonic_ratio, floor(max_freq_hz * period),
floor(period / (4 dt)))``, at least 1. With the defaults (5, 6 Hz) a 1.1 s gait cycle keeps 5
harmonics (up to 4.5 Hz), a 0.6 s run 3; the last bound keeps >= 4 samples per shortest wave.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from simglove.errors import MappingError, unknown_choice
from simglove.mapping.fourier import (
    FloatArray,
    _blend,
    _design,
    _eval_windowed,
    _local_period,
    _series,
    _slices,
    _tukey,
    _wlstsq,
    estimate_period,
)

_MODES = ("auto", "global", "windowed")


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
