"""The causal rising/falling phase tracker of one finger, with hysteresis that survives 6-bit
quantisation (:class:`PhaseTracker`; :class:`~simglove.mapping.online.DelayedPhase` runs it on the
smoothed signal at a fixed delay)."""

from __future__ import annotations

from simglove.errors import MappingError
from simglove.mapping.curves import Direction


class PhaseTracker:
    """Online rising/falling phase of one finger, fed one flex sample at a time (O(1), ~1 µs).

    A turning point is confirmed when the flex moves ``hysteresis_counts / counts`` back from the
    running extreme. With sensor noise under 1 count before rounding to ``1 / counts`` steps, the
    default 3 counts never flips on a monotone stretch (the rounded value is within 1.5 counts of
    the truth), so the phase flips once per half-cycle. Latency: the frames the finger needs to fall
    (rise) h = hysteresis from its tip (pit): about ``fs P / (2 pi) * acos(1 - h / A)`` for a sine
    of amplitude A and period P, ~5 frames at 60 Hz for A = 20 counts, P = 1 s; the phase is
    undetermined (``primed`` False, phase "rising") until the first move of h from the start.

    Attributes (read-only): ``phase``; ``progress`` in [0, 1], time since the half-cycle began over
    the last same-direction duration; ``period`` (s, EMA of tip-tip and pit-pit gaps; None until
    known); ``current_range`` / ``previous_range`` (flex ``(lo, hi)`` of the current-so-far and the
    previous half-cycle); ``cycle_range`` (their union: Eq. 1's ``X0, X1``); ``n_flips``;
    ``flipped`` (the last update flipped); ``last_tip`` / ``last_pit`` (``(t, x)`` or None).
    """

    __slots__ = ("_alpha", "_dur", "_ext", "_fs", "_h", "_n", "_start", "_t", "flipped", "last_pit",
                 "last_tip", "n_flips", "period", "phase", "previous_range", "primed")

    def __init__(self, *, hysteresis_counts: float = 3.0, counts: int = 63, fs: float = 60.0,
                 period_alpha: float = 0.3) -> None:
        if not (hysteresis_counts > 0 and counts > 0 and fs > 0 and 0 < period_alpha <= 1):
            raise MappingError("phase tracker: hysteresis, counts, fs must be > 0, alpha in (0, 1]")
        self._h, self._fs, self._alpha = hysteresis_counts / counts, float(fs), float(period_alpha)
        self._n, self._t = 0, 0.0
        self._start: tuple[float, float] | None = None  # (t, x) where the half-cycle began
        self._ext = (0.0, 0.0, 0.0, 0.0)  # running (t_max, max, t_min, min)
        self._dur: dict[str, float] = {}
        self.phase: Direction = "rising"
        self.primed = self.flipped = False
        self.n_flips = 0
        self.period: float | None = None
        self.last_tip: tuple[float, float] | None = None
        self.last_pit: tuple[float, float] | None = None
        self.previous_range: tuple[float, float] | None = None

    def update(self, x: float, t: float | None = None) -> Direction:
        """Feed flex ``x`` at time ``t`` (s; default ``n / fs``); returns the phase."""
        if t is None:
            t = self._n / self._fs
        self._n += 1
        self._t, self.flipped = t, False
        tmax, vmax, tmin, vmin = self._ext
        if self._n == 1:
            self._ext = (t, x, t, x)
            return self.phase
        if x > vmax:
            tmax, vmax = t, x
        if x < vmin:
            tmin, vmin = t, x
        h = self._h
        if not self.primed:
            if x >= vmin + h:
                self.primed, self.phase, self._start = True, "rising", (tmin, vmin)
                tmax, vmax = t, x
            elif x <= vmax - h:
                self.primed, self.phase, self._start = True, "falling", (tmax, vmax)
                tmin, vmin = t, x
        elif self.phase == "rising" and x <= vmax - h:
            self._flip((tmax, vmax), "falling", is_tip=True)
            tmin, vmin = t, x
        elif self.phase == "falling" and x >= vmin + h:
            self._flip((tmin, vmin), "rising", is_tip=False)
            tmax, vmax = t, x
        self._ext = (tmax, vmax, tmin, vmin)
        return self.phase

    def _flip(self, ext: tuple[float, float], new: Direction, *, is_tip: bool) -> None:
        start = self._start if self._start is not None else ext
        self._dur[self.phase] = ext[0] - start[0]
        self.previous_range = (min(start[1], ext[1]), max(start[1], ext[1]))
        prev = self.last_tip if is_tip else self.last_pit
        if prev is not None:
            gap = ext[0] - prev[0]
            p = self.period
            self.period = gap if p is None else p + self._alpha * (gap - p)
        if is_tip:
            self.last_tip = ext
        else:
            self.last_pit = ext
        self._start, self.phase, self.flipped = ext, new, True
        self.n_flips += 1

    @property
    def current_range(self) -> tuple[float, float] | None:
        if self._start is None:
            return None
        _, vmax, _, vmin = self._ext
        return (self._start[1], vmax) if self.phase == "rising" else (vmin, self._start[1])

    @property
    def cycle_range(self) -> tuple[float, float] | None:
        cur, prev = self.current_range, self.previous_range
        if cur is None or prev is None:
            return cur or prev
        return (min(cur[0], prev[0]), max(cur[1], prev[1]))

    @property
    def progress(self) -> float:
        d = self._dur.get(self.phase)
        if d is None and self.period is not None:
            d = 0.5 * self.period
        if self._start is None or not d or d <= 0.0:
            return 0.0
        return min(1.0, max(0.0, (self._t - self._start[0]) / d))
