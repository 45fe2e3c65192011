"""Mapping curves y = f(x) from finger flex to a joint angle (paper Sec. 4.3), their rescaling for
new finger ranges (Sec. 5, Eq. 1), and the online :class:`PhaseTracker` of the streaming mapper.

One curve per (finger, joint, direction): ``rising`` (pit -> tip, "incremental") and ``falling``
(tip -> pit, "decremental"), as the joints' flexion and extension profiles differ. ``x`` is finger
flex in [0, 1]; ``y`` is radians.

Eq. (1), as implemented (the printed equation is garbled). Let the fitted curve f map the
finger range ``[x0, x1]``, with end values ``a = f(x0)``, ``b = f(x1)`` and chord slope
``k = (b - a) / (x1 - x0)``. For a new finger range ``[X0, X1]``, ``s = (X1 - X0) / (x1 - x0)``::

    u = x0 + (X - X0) / s                      # the new domain mapped back onto the old one
    Y = a + k (X0 - x0) + s (f(u) - a)         # = s f(u) + (1 - s) a + k (X0 - x0)

The graph of f is scaled by ``s`` in *both* axes ("we scale and transform the domain of the
mapping function") and slid so that its end points stay on the extended chord:
``Y(X0) = a + k (X0 - x0)``, ``Y(X1) = a + k (X1 - x0)``. Why this reading:

1. It keeps Eq. (1)'s structure: the factor ``s`` on f and the offset
   ``-(x0 s - X0) (y1 - y0) / (x1 - x0)``. With ``x0 = 0`` and ``a = y0 = 0`` it *is* the
   printed ``y = s f(.) + k X0`` (``k = (y1 - y0) / (x1 - x0)`` for a rising f); only f's
   argument is restored to the inverse domain map ``u`` (the printed ``s x`` leaves the domain).
2. ``[X0, X1] = [x0, x1]`` gives ``s = 1``, ``u = X``, ``Y = f(X)``: the identity; every term is
   continuous in ``X0, X1``, so a slightly wider finger range changes the output only slightly.
3. The output range is the old one scaled by ``s`` with its ends on the chord, so it grows
   monotonically (nested) with the input range: a larger finger swing makes a larger joint swing,
   as in the paper's hop (Sec. 6, "the ranges ... are all extended") and Fig. 6's dashed curve.
4. A linear f is simply extrapolated: ``Y(X) = f(x0) + k (X - x0)``.

The joint limits are mapped by the same affine ``y -> a + k (X0 - x0) + s (y - a)``, then clamped
to the hard anatomical limits, and outputs are clipped to them. Inputs outside ``[X0, X1]`` hold
the end values.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline, make_lsq_spline

from simglove.errors import MappingError, unknown_choice

FloatArray = NDArray[np.float64]
Direction = Literal["rising", "falling"]
DIRECTIONS = ("rising", "falling")
#: Lookup-table size of :class:`MappingCurve`: linear interpolation error is ``h^2 / 8 max|f''|``,
#: under 1e-4 rad for ``|f''| < 3000 rad`` per unit flex squared over a unit domain.
TABLE_SIZE = 4097
_KEYS = ("direction", "degree", "knots", "coefficients", "domain", "range", "limits", "mean_path")
#: Keys a curve's JSON may hold besides :data:`_KEYS` (absent in files written before them).
_OPTIONAL_KEYS = ("phase_residual",)


def _pair(v: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(u) for u in v)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond a float
        raise MappingError(f"mapping curve: {name!r} must be a (low, high) pair: {v!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise MappingError(f"mapping curve: {name!r} must be finite with low <= high, got {v!r}")
    return lo, hi


def _residual(v: Any) -> FloatArray:
    try:
        r = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        r = np.zeros((0, 0))
    if r.ndim != 1 or r.size == 1 or not np.all(np.isfinite(r)):
        raise MappingError("mapping curve: 'phase_residual' must be empty or >= 2 finite numbers")
    return r


@dataclass(frozen=True, eq=False)
class MappingCurve:
    """A cubic (by default) B-spline ``y = f(x)``, clipped to ``limits``, held outside ``domain``.

    Attributes:
        knots: ``(n + degree + 1,)`` knot vector; coefficients: ``(n,)`` rad; degree: 1..5.
        domain: ``(x0, x1)`` finger flex the curve was fitted on; range: ``(y0, y1)`` rad, its
            min/max over the domain; limits: ``(lo, hi)`` rad it is clipped to.
        direction: ``"rising"`` or ``"falling"`` half-cycles.
        mean_x, mean_y: ``(m,)`` the binned mean path the spline was fitted to (may be empty).
        phase_residual: ``(B,)`` rad, the capture's mean of joint minus curve over ``B`` equal bins of
            the streaming mapper's half-cycle progress (:func:`~simglove.mapping.capture.phase_residuals`),
            which the mapper adds back; empty (the default, and in older files): nothing is added.

    ``curve(x)`` uses a :data:`TABLE_SIZE` lookup table with linear interpolation (scalar ~0.5 µs,
    arrays via ``np.interp``); :meth:`spline` evaluates the B-spline itself.
    """

    knots: FloatArray
    coefficients: FloatArray
    degree: int
    domain: tuple[float, float]
    range: tuple[float, float]
    limits: tuple[float, float]
    direction: Direction = "rising"
    mean_x: FloatArray = field(default_factory=lambda: np.zeros(0))
    mean_y: FloatArray = field(default_factory=lambda: np.zeros(0))
    phase_residual: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS:
            raise MappingError(unknown_choice("curve direction", self.direction, DIRECTIONS))
        k = self.degree
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= 5:
            raise MappingError(f"mapping curve: 'degree' must be an int in 1..5, got {k!r}")
        t = np.array(self.knots, dtype=np.float64)
        c = np.array(self.coefficients, dtype=np.float64)
        bad_t = t.ndim != 1 or t.size < 2 * k + 2 or not np.all(np.isfinite(t))
        if bad_t or np.any(np.diff(t) < 0):
            raise MappingError(f"mapping curve: 'knots' needs >= {2 * k + 2} finite sorted values")
        if c.shape != (t.size - k - 1,) or not np.all(np.isfinite(c)):
            raise MappingError(f"mapping curve: 'coefficients' must hold {t.size - k - 1} numbers")
        (x0, x1), lim, rng = _pair(self.domain, "domain"), _pair(self.limits, "limits"), \
            _pair(self.range, "range")
        if not (x0 < x1 and t[k] - 1e-9 <= x0 and x1 <= t[-k - 1] + 1e-9):
            raise MappingError(f"mapping curve: 'domain' {self.domain} must be non-empty, inside "
                               f"the knots' base interval [{t[k]}, {t[-k - 1]}]")
        if not (lim[0] < lim[1] and lim[0] - 1e-9 <= rng[0] and rng[1] <= lim[1] + 1e-9):
            raise MappingError(f"mapping curve: 'range' {self.range} must be within 'limits' {lim}")
        mx, my = np.array(self.mean_x, dtype=np.float64), np.array(self.mean_y, dtype=np.float64)
        if mx.ndim != 1 or mx.shape != my.shape:
            raise MappingError("mapping curve: 'mean_path' x and y must be 1-D of equal length")
        pr = _residual(self.phase_residual)
        spl = BSpline(t, c, int(k), extrapolate=False)
        xs = np.linspace(x0, x1, TABLE_SIZE)
        ys = np.clip(spl(xs), *lim)
        for name, v in (("knots", t), ("coefficients", c), ("mean_x", mx), ("mean_y", my),
                        ("phase_residual", pr), ("degree", int(k)), ("domain", (x0, x1)), ("limits", lim),
                        ("range", rng),
                        ("_spl", spl), ("_xs", xs), ("_ys", ys), ("_tab", ys.tolist()),
                        ("_x0", x0), ("_scale", (TABLE_SIZE - 1) / (x1 - x0))):
            object.__setattr__(self, name, v)

    def __call__(self, x: Any) -> Any:
        """f(x) for a float (returns float) or an array (returns ``(M,)``), rad."""
        if isinstance(x, (float, int)):
            u = (x - self._x0) * self._scale
            if not 0.0 < u < TABLE_SIZE - 1:
                return self._tab[0] if u <= 0.0 else self._tab[-1] if u > 0.0 else math.nan
            i = int(u)
            y0 = self._tab[i]
            return y0 + (u - i) * (self._tab[i + 1] - y0)
        return np.interp(np.asarray(x, dtype=np.float64), self._xs, self._ys)

    def with_phase_residual(self, residual: ArrayLike) -> MappingCurve:
        """This curve with ``phase_residual`` set (validated as the constructor does; the lookup table
        is shared, not rebuilt)."""
        c = copy.copy(self)
        object.__setattr__(c, "phase_residual", _residual(residual))
        return c

    def spline(self, x: ArrayLike) -> FloatArray:
        """The exact B-spline at ``x`` (clamped to the domain), clipped to the limits, rad."""
        xa = np.clip(np.asarray(x, dtype=np.float64), *self.domain)
        return np.clip(self._spl(xa), *self.limits)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (lists and floats); :meth:`from_dict` reads it back."""
        return {"direction": self.direction, "degree": self.degree, "knots": self.knots.tolist(),
                "coefficients": self.coefficients.tolist(), "domain": list(self.domain),
                "range": list(self.range), "limits": list(self.limits),
                "mean_path": {"x": self.mean_x.tolist(), "y": self.mean_y.tolist()},
                "phase_residual": self.phase_residual.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MappingCurve:
        """Inverse of :meth:`to_dict`; ``MappingError`` names a missing, unknown or bad key."""
        if not isinstance(d, dict):
            raise MappingError(f"mapping curve must be a dict, got {type(d).__name__}")
        for key in _KEYS:
            if key not in d:
                raise MappingError(f"mapping curve: missing key {key!r}")
        if extra := sorted(set(d) - set(_KEYS) - set(_OPTIONAL_KEYS)):
            raise MappingError(unknown_choice("mapping curve key", extra[0], _KEYS + _OPTIONAL_KEYS))
        mp = d["mean_path"]
        if not isinstance(mp, dict) or set(mp) != {"x", "y"}:
            raise MappingError("mapping curve: 'mean_path' must be a dict with keys 'x' and 'y'")
        arrays = {}
        for key, v in (("knots", d["knots"]), ("coefficients", d["coefficients"]),
                       ("mean_path", mp["x"]), ("mean_path", mp["y"]),
                       ("phase_residual", d.get("phase_residual", []))):
            try:
                arrays.setdefault(key, []).append(np.array(v, dtype=np.float64))
            except (TypeError, ValueError, OverflowError):
                raise MappingError(f"mapping curve: {key!r} must be a list of numbers") from None
        return cls(arrays["knots"][0], arrays["coefficients"][0], d["degree"], d["domain"],
                   d["range"], d["limits"], d["direction"], *arrays["mean_path"], arrays["phase_residual"][0])


def fit_mapping_curve(x: ArrayLike, y: ArrayLike, *, direction: Direction,
                      y_limits: tuple[float, float], n_knots: int | None = None,
                      n_bins: int = 40, degree: int = 3) -> MappingCurve:
    """Least-squares B-spline ``y = f(x)`` through sample pairs pooled over half-cycles.

    ``x`` ``(N,)`` finger flex, ``y`` ``(N,)`` joint angle (rad), from all half-cycles of one
    ``direction``. Samples are binned by x (exactly per quantisation level when there are at most
    ``n_bins`` distinct values, else in ``n_bins`` equal bins); the bin means form the mean path,
    which a degree-``degree`` spline with ``n_knots`` interior knots (default
    ``min(6, bins // 4)``) at the path's quantiles fits, weighted by bin counts (scipy
    ``make_lsq_spline``). The result is single-valued by construction, clipped to ``y_limits``.
    """
    xa, ya = np.asarray(x, dtype=np.float64).ravel(), np.asarray(y, dtype=np.float64).ravel()
    if xa.shape != ya.shape or xa.size < 4:
        raise MappingError(f"curve fit: x and y need equal length >= 4, got {xa.size}, {ya.size}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise MappingError("curve fit: x and y must be finite")
    if direction not in DIRECTIONS:
        raise MappingError(unknown_choice("curve direction", direction, DIRECTIONS))
    lo, hi = _pair(y_limits, "limits")
    x0, x1 = float(xa.min()), float(xa.max())
    if x1 - x0 < 1e-6:
        raise MappingError(f"curve fit: the finger did not move (flex {x0:.3f}..{x1:.3f})")
    uniq, inv = np.unique(xa, return_inverse=True)
    if uniq.size > n_bins:
        inv = np.minimum(((xa - x0) / (x1 - x0) * n_bins).astype(np.intp), n_bins - 1)
    cnt = np.bincount(inv)
    ok = cnt > 0
    bx = np.clip((np.bincount(inv, xa) / np.maximum(cnt, 1))[ok], x0, x1)  # means may round out
    by = (np.bincount(inv, ya) / np.maximum(cnt, 1))[ok]
    w = np.sqrt(cnt[ok].astype(np.float64))
    if bx.size < 2:
        raise MappingError("curve fit: fewer than 2 distinct finger values")
    k = min(degree, bx.size - 1)
    n_int = min(6, bx.size // 4) if n_knots is None else int(n_knots)
    n_int = max(0, min(n_int, bx.size - k - 1))
    while True:
        inner = np.quantile(bx, np.linspace(0, 1, n_int + 2)[1:-1]) if n_int else np.zeros(0)
        t = np.concatenate(([x0] * (k + 1), inner, [x1] * (k + 1)))
        try:
            spl = make_lsq_spline(bx, by, t, k, w=w)
            break
        except (ValueError, np.linalg.LinAlgError):  # Schoenberg-Whitney failed: fewer knots
            if n_int == 0:
                raise MappingError("curve fit: could not fit a spline to the mean path") from None
            n_int -= 1
    ys = np.clip(spl(np.linspace(x0, x1, 512)), lo, hi)
    return MappingCurve(spl.t, spl.c, k, (x0, x1), (float(ys.min()), float(ys.max())), (lo, hi),
                        direction, bx, by)


@dataclass(frozen=True, eq=False)
class RescaledCurve:
    """``base`` rescaled by Eq. (1) (module doc) for a new finger range ``[X0, X1]``.

    Derived (read-only): ``scale`` s, ``offset`` (``Y = offset + s f(u)``), ``domain`` ``(X0, X1)``,
    ``range`` and ``limits`` (rad; the limits clamped to ``hard_limits``). Callable like the base.
    """

    base: MappingCurve
    X0: float
    X1: float
    hard_limits: tuple[float, float]
    scale: float = field(init=False)
    offset: float = field(init=False)
    domain: tuple[float, float] = field(init=False)
    range: tuple[float, float] = field(init=False)
    limits: tuple[float, float] = field(init=False)

    def __post_init__(self) -> None:
        X0, X1 = float(self.X0), float(self.X1)
        if not (math.isfinite(X0) and math.isfinite(X1) and X1 - X0 > 1e-9):
            raise MappingError(f"rescale: the new finger range needs X0 < X1, got {X0}, {X1}")
        hlo, hhi = _pair(self.hard_limits, "hard_limits")
        (x0, x1), b = self.base.domain, self.base
        s = (X1 - X0) / (x1 - x0)
        a, e = float(b.spline(x0)), float(b.spline(x1))
        off = a + (e - a) / (x1 - x0) * (X0 - x0) - s * a

        def aff(v: float) -> float:
            return off + s * v

        lo, hi = max(aff(b.limits[0]), hlo), min(aff(b.limits[1]), hhi)
        if lo > hi:
            raise MappingError(f"rescale: the rescaled limits [{aff(b.limits[0]):.3f}, "
                               f"{aff(b.limits[1]):.3f}] rad miss the hard limits [{hlo}, {hhi}]")
        rng = (min(max(aff(b.range[0]), lo), hi), min(max(aff(b.range[1]), lo), hi))
        for name, v in (("X0", X0), ("X1", X1), ("hard_limits", (hlo, hhi)), ("scale", s),
                        ("offset", off), ("domain", (X0, X1)), ("range", rng), ("limits", (lo, hi)),
                        ("_u0", x0 - X0 / s), ("_inv", 1.0 / s)):
            object.__setattr__(self, name, v)

    def __call__(self, x: Any) -> Any:
        """Y(X) for a float or an array ``(M,)`` of finger flex, rad."""
        if isinstance(x, (float, int)):
            y = self.offset + self.scale * self.base(self._u0 + x * self._inv)
            lo, hi = self.limits
            return lo if y < lo else hi if y > hi else y
        xa = np.asarray(x, dtype=np.float64)
        y = self.offset + self.scale * self.base(self._u0 + xa * self._inv)
        return np.clip(y, *self.limits)


def rescale_curve(curve: MappingCurve, X0: float, X1: float, *,
                  hard_limits: tuple[float, float]) -> RescaledCurve:
    """Eq. (1): ``curve`` for a new finger range ``[X0, X1]``, limits clamped to ``hard_limits``."""
    return RescaledCurve(curve, X0, X1, hard_limits)
