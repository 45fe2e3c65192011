"""Online phase tracking for the streaming mapper: :class:`DelayedPhase`, a finger's direction known
exactly up to its extrema at a fixed delay (on :class:`~simglove.mapping.tracker.PhaseTracker`, the
causal rising/falling tracker with hysteresis), frame by frame or in blocks."""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from simglove.errors import MappingError
from simglove.mapping.curves import Direction
from simglove.mapping.tracker import PhaseTracker

F = NDArray[np.float64]


def _median(v: list[float]) -> float:
    """``statistics.median`` (the same arithmetic) without its overhead, for a handful of values."""
    s = sorted(v)
    i = len(s) // 2
    return s[i] if len(s) % 2 else (s[i - 1] + s[i]) / 2


def _put(ring: list[float], vals: list[float], slot: int) -> None:
    """Write ``vals`` (at most ``len(ring)``) into ``ring`` from ``slot`` on, wrapping around."""
    n, e = len(ring), slot + len(vals)
    if e <= n:
        ring[slot:e] = vals
    else:
        ring[slot:] = vals[:n - slot]
        ring[:e - n] = vals[n - slot:]


def _hold(held: float, held_rising: bool | None, x: float, rising: bool | None) -> tuple[float, bool | None]:
    """:attr:`DelayedPhase.x_held` after a delayed moment of flex ``x`` in direction ``rising`` (None
    before the first dated extremum, where the direction is a guess: nothing is held): reset to ``x``
    where the direction changed, else the running maximum (rising) or minimum (falling)."""
    if rising is None or held_rising is None or rising != held_rising:
        return x, rising
    return (x if x > held else held) if rising else (x if x < held else held), rising


#: A half-cycle shorter than this (s) and than a third of the median of the kept ones is a twitch
#: (:func:`_duration`): the mimic's twitches last 0.03-0.1 s, a 180 steps/min run's half-cycles ~0.17 s,
#: and without the absolute bound a threefold rise in tempo read as a row of twitches.
TWITCH_MAX_S = 0.15


def _untwitched(ts: list[float], cap: float = math.inf) -> list[int]:
    """Indices into the increasing times ``ts`` (tips and pits, or flips) outside twitches: an element
    goes when the gap to either neighbour is at most a third of the median gap (and at most ``cap``
    s), so a twitch's tip-pit pair goes together and the half-cycle it interrupted counts whole."""
    gaps = [b - a for a, b in itertools.pairwise(ts)]
    g3 = min(_median(gaps) / 3, cap)
    last = len(ts) - 1
    return [i for i in range(len(ts)) if (i == 0 or gaps[i - 1] > g3) and (i == last or gaps[i] > g3)]


def _duration(ft: list[float], fr: list[bool], half_period: float) -> float:
    """What :meth:`DelayedPhase._phase_at` divides by for the half-cycle that starts at the newest of the
    flip times ``ft`` (``fr``: rising after each): the mean of the last two earlier half-cycles of its
    direction among the kept flips, twitches left out, else ``half_period``; always positive (a clock
    that stalls or steps back can make the flips' spacing zero or negative: then ``half_period``, or
    0.5 s where that is not positive either).

    A twitch is a pair of flips closer than :data:`TWITCH_MAX_S` and a third of the median spacing of
    the kept ones (as :meth:`DelayedPhase.typical_range` drops them): its two flips are removed, so the
    half-cycle it interrupted counts whole. Dividing by the twitch's own 0.03-0.1 s instead (the
    previous half-cycle of that direction, taken as it came) ran ``elapsed`` through the phase residual
    in a few frames and popped the knees by up to 36° in one frame (docs/mapping.md)."""
    fallback = half_period if half_period > 0.0 else 0.5
    n = len(ft) - 1  # the flips before the newest
    if n < 2:
        return fallback
    keep = [i for i in _untwitched(ft, TWITCH_MAX_S) if i < n]
    up = fr[-1]
    dd = [ft[b] - ft[a] for a, b in itertools.pairwise(keep) if fr[a] == up and fr[b] != up]
    d = (dd[-1] if len(dd) == 1 else 0.5 * (dd[-1] + dd[-2])) if dd else 0.0
    return d if d > 0.0 else fallback


#: The streaming mapper's tracker settings at 60 Hz: frames between a glove frame and the pose it
#: yields, and the centred moving average's window (:class:`DelayedPhase`; ``docs/mapping.md``). Other
#: rates keep the same times (:func:`tracker_frames`): 133 ms of delay, a 117 ms window.
DELAY_FRAMES = 8
SMOOTH_FRAMES = 7


def tracker_frames(rate_hz: float) -> tuple[int, int]:
    """``(window, delay)`` in frames at ``rate_hz``: the times of :data:`SMOOTH_FRAMES` and
    :data:`DELAY_FRAMES` at 60 Hz (exactly those at 60 Hz), the window odd and at least 3, the delay at
    least half the window and one frame (a centred average needs its half window of future)."""
    w = max(3, round(SMOOTH_FRAMES / 60.0 * float(rate_hz)) | 1)
    return w, max(w // 2 + 1, round(DELAY_FRAMES / 60.0 * float(rate_hz)))

#: How many recent flips :class:`DelayedPhase` keeps to date the delayed moment.
_N_FLIPS = 6
#: Where :attr:`DelayedPhase.elapsed` stops: 1.5 half-cycles of the last duration.
ELAPSED_MAX = 1.5


class PhaseBlock(NamedTuple):
    """What :meth:`DelayedPhase.push_block` saw: the attributes :meth:`DelayedPhase.push` would have
    left after each of the ``N`` frames, as plain lists (the block mapper stacks them into arrays).

    Attributes:
        x: ``N`` smoothed flex values of the delayed moments (before ``ready``: the newest smoothed value).
        t: ``N`` times of those moments, s.
        rising: ``N`` directions (True: "rising").
        progress: ``N`` values in [0, 1], time into the half-cycle over the last same-direction duration.
        elapsed: ``N`` values in [0, :data:`ELAPSED_MAX`], the same ratio before it is clipped at 1.
        runs: ``(start, stop, rising, typical range)`` of the maximal runs of frames ``[start, stop)``
            over which the direction and :meth:`DelayedPhase.typical_range` both hold, in order.
        x_new: ``N`` newest smoothed flex values (:attr:`DelayedPhase.x_new` after each frame).
        x_held: ``N`` values of :attr:`DelayedPhase.x_held` (``x`` held monotone within its half-cycle).
    """

    x: list[float]
    t: list[float]
    rising: list[bool]
    progress: list[float]
    elapsed: list[float]
    runs: list[tuple[int, int, bool, tuple[float, float] | None]]
    x_new: list[float]
    x_held: list[float]


class DelayedPhase:
    """A finger's phase known exactly up to its extrema, at a fixed, documented delay.

    A causal tracker only learns of a tip after the finger has come back down by the hysteresis, and
    it learns late by a varying amount. Instead, this answers for the moment ``delay`` frames ago:
    the finger signal is smoothed by a centred ``window``-frame moving average (which needs
    ``(window - 1) / 2`` frames of the future), a :class:`PhaseTracker` with a small hysteresis runs on
    it in real time, and since it dates each tip and pit (when it flips, it knows when the extremum
    was), the direction at the delayed moment is right whenever the flip came within ``delay`` frames
    of the extremum. Defaults (7-frame window, 8-frame delay, 1.2 counts): 133 ms at 60 Hz.
    O(1) per frame.

    Attributes (after :meth:`push`): ``x`` the smoothed flex and ``t`` the time (s) of the delayed
    moment, ``direction``, ``progress`` (in [0, 1], time into the half-cycle over the last same-
    direction duration), ``cycle_range`` (the tracker's, for Eq. 1), ``ready`` (enough frames seen),
    ``x_new`` the newest smoothed flex (centred ``(window - 1) / 2`` frames back, which is ``delay -
    (window - 1) / 2`` frames after the delayed moment), and ``x_held``: ``x`` held monotone within
    its half-cycle (the highest since the last pit while rising, the lowest since the last tip while
    falling), what the mapping curves read.

    Why held: a reversal smaller than the hysteresis is, by the tracker's own reckoning, no extremum,
    so the half-cycle goes on; but read as it is, a finger that stalls near a pit and creeps up by a
    count moves its joint back along the falling curve, which is steep there (up to 6° a count). The
    edited walks' stance hips flexed forward so by 10-13° while the other leg swung: both feet moved
    forward relative to the pelvis at once, which the foot lock turns into a backward recoil of the
    body (``docs/physics.md``, *The flex held within its half-cycle*). Held, a joint moves one way along
    each half-cycle's curve, as the paper's half-cycles of one direction each assume.
    """

    def __init__(self, *, window: int = 7, delay: int = 8, hysteresis_counts: float = 1.2,
                 counts: int = 63, fs: float = 60.0) -> None:
        if window < 1 or window % 2 == 0 or delay < (window - 1) // 2:
            raise MappingError("delayed phase: window must be odd and delay >= (window - 1) / 2")
        self.window, self.delay = window, delay
        self.tracker = PhaseTracker(hysteresis_counts=hysteresis_counts, counts=counts, fs=fs)
        self._raw = [0.0] * window
        self._traw = [0.0] * window
        self._sum = 0.0
        n = delay + 1
        self._xs = [0.0] * n  # smoothed values by centre frame, ring
        self._ts = [0.0] * n
        self._k = 0
        self._flips: list[tuple[float, Direction]] = []  # (extremum time, direction after it)
        self._dur_new = 0.5  # the newest flip's half-cycle duration (_duration), s
        self._dur_old: dict[int, float] = {}  # _duration of older flips, by prefix length (a memo)
        #: Recent extrema of the smoothed signal, ``(t, x, kind)`` with kind +1 tip / -1 pit, oldest first.
        self.extrema: list[tuple[float, float, int]] = []
        self._typical: tuple[float, float] | None = None
        self.x = 0.0
        self.x_new = 0.0
        self.x_held = 0.0
        self._held_rising: bool | None = None  # the direction x_held was held in (None: not yet)
        self.t = 0.0
        self.direction: Direction = "rising"
        self.progress = 0.0
        self.elapsed = 0.0
        self.ready = False

    @property
    def cycle_range(self) -> tuple[float, float] | None:
        return self.tracker.cycle_range

    def typical_range(self) -> tuple[float, float] | None:
        """Median pit and median tip value over the last six of each, ignoring twitches (extrema
        pairs closer than a third of the median spacing); None until two of each are known. Cached:
        recomputed only when a new extremum arrives. Six, not four: a twitch on top of a tip inflates
        that tip, and two such among four tips moved the median by 4 counts, enough to rescale the
        capture's own take by Eq. (1) for seconds."""
        return self._typical

    def _typical_range(self, n: int = 6) -> tuple[float, float] | None:
        ex = self.extrema
        if len(ex) < 4:
            return None
        keep = [ex[i] for i in _untwitched([e[0] for e in ex])]
        tips = [x for _, x, k in keep if k > 0][-n:]
        pits = [x for _, x, k in keep if k < 0][-n:]
        if len(tips) < 2 or len(pits) < 2:
            return None
        return _median(pits), _median(tips)

    def push(self, x: float, t: float) -> None:
        """Feed the newest frame (flex, time in s)."""
        w, k = self.window, self._k
        j = k % w
        self._sum += x - self._raw[j]
        self._raw[j], self._traw[j] = x, t
        self._k = k = k + 1
        half = (w - 1) // 2
        n_avail = min(k, w)
        xs = self.x_new = self._sum / n_avail
        tc = self._traw[(k - 1 - half) % w] if k > half else self._traw[0]
        tr = self.tracker
        tr.update(xs, tc)
        if tr.flipped:
            ext = tr.last_tip if tr.phase == "falling" else tr.last_pit
            if ext is not None:
                self._flips.append((ext[0], tr.phase))
                self.extrema.append((ext[0], ext[1], 1 if tr.phase == "falling" else -1))
                if len(self._flips) > _N_FLIPS:
                    del self._flips[0]
                self._dur_old.clear()
                self._dur_new = self._duration_of(len(self._flips))
                if len(self.extrema) > 12:
                    del self.extrema[0]
                self._typical = self._typical_range()
        n = len(self._xs)
        c = (k - 1 - half) % n  # ring slot of this centre frame
        self._xs[c], self._ts[c] = xs, tc
        d = (k - 1 - self.delay) % n
        self.ready = k > self.delay
        if not self.ready:
            self.x, self.t = xs, tc
            self.x_held, self._held_rising = xs, None
            return
        self.x, self.t = self._xs[d], self._ts[d]
        known = self._phase_at(self.t)
        self.x_held, self._held_rising = _hold(self.x_held, self._held_rising, self.x,
                                               (self.direction == "rising") if known else None)

    def _duration_of(self, n: int) -> float:
        """:func:`_duration` of the half-cycle starting at the ``n``-th kept flip (1-based)."""
        f = self._flips[:n]
        p = self.tracker.period
        return _duration([a for a, _ in f], [b == "rising" for _, b in f], 0.5 * p if p else 0.5)

    def _phase_at(self, ti: float) -> bool:
        """Direction, progress and elapsed at time ``ti``; whether a dated extremum precedes it."""
        start, direction, i = None, self.direction, len(self._flips) - 1
        flips = self._flips
        while i >= 0:
            if flips[i][0] <= ti:
                start, direction = flips[i]
                break
            i -= 1
        self.direction = direction
        if start is None:
            self.progress = self.elapsed = 0.0
            return False
        if i == len(flips) - 1:
            dur = self._dur_new
        else:
            dur = self._dur_old.get(i + 1)
            if dur is None:
                dur = self._dur_old[i + 1] = self._duration_of(i + 1)
        q = (ti - start) / dur
        self.progress = min(1.0, max(0.0, q))
        self.elapsed = min(ELAPSED_MAX, max(0.0, q))
        return True

    def push_block(self, x: F | list[float], t: F | list[float]) -> PhaseBlock:
        """Feed ``N`` frames at once (flex ``x (N,)``, times ``t (N,)`` s; arrays, or lists of floats
        used as they are): the same arithmetic as ``N`` calls of :meth:`push`, leaving the same state,
        with each frame's attributes returned.

        The window sums, the tracker's hysteresis and the dating of the delayed moment run in one
        scalar loop on local variables (no attribute look-ups or calls per frame, ~3x faster); what
        only moves times and values around (which frame's time is the centre's, which smoothed value
        is the delayed moment's) is list slicing around it.
        """
        xl = x if isinstance(x, list) else np.asarray(x, dtype=np.float64).tolist()
        tl = t if isinstance(t, list) else np.asarray(t, dtype=np.float64).tolist()
        n = len(xl)
        if len(tl) != n:
            raise MappingError(f"delayed phase: {n} flex values but {len(tl)} times")
        ranges: list[tuple[float, float] | None] = [self._typical]  # the one after each flip
        if n == 0:
            return PhaseBlock([], [], [], [], [], [], [], [])
        tr = self.tracker
        w, delay = self.window, self.delay
        half = (w - 1) // 2
        lag = delay - half  # pushes between a centre frame's smoothed value and its use
        raw, traw, xsr, tsr = self._raw, self._traw, self._xs, self._ts
        nr, k0 = len(xsr), self._k
        # Values and times from w frames back on, oldest first (the ring's initial zeros at the start).
        j = k0 % w
        xb, tb = raw[j:] + raw[:j] + xl, traw[j:] + traw[:j] + tl
        div = [w] * n  # the window's fill
        for f in range(min(n, w - k0)):
            div[f] = k0 + 1 + f
        tc = tb[w - half:w - half + n]  # each push's centre time
        for f in range(min(n, half - k0)):
            tc[f] = tb[w - k0]  # no centre yet: the first frame's time
        n_wait = max(0, min(n, delay - k0))  # frames before ready
        m, j = min(n, lag), (k0 - delay) % nr  # the delayed moments still in the rings
        out_t = ((tsr[j:] + tsr[:j])[:m] + tc)[:n]
        out_x = (xsr[j:] + xsr[:j])[:m]
        out_t[:n_wait] = tc[:n_wait]
        key = [-math.inf] * n_wait + out_t[n_wait:]  # the delayed moment; before ready, none
        # The tracker's state as locals (PhaseTracker.update and _flip, inlined). Before its first
        # sample, an empty running extreme (-inf, inf) makes the general step do the first one's work.
        h, alpha = tr._h, tr._alpha
        tmax, vmax, tmin, vmin = tr._ext
        if tr._n == 0:
            vmax, vmin = -math.inf, math.inf
        primed, rising = tr.primed, tr.phase == "rising"
        start, dur = tr._start, tr._dur
        period, last_tip, last_pit, prev_range = tr.period, tr.last_tip, tr.last_pit, tr.previous_range
        n_flips = tr.n_flips
        extrema = self.extrema
        ft = [e[0] for e in self._flips]  # the kept flips: extremum time, rising after it
        fr = [e[1] == "rising" for e in self._flips]
        newest = len(ft) - 1
        hp = 0.5 * period if period else 0.5
        # The newest flip's time, direction and half-cycle duration: what most frames need.
        t_new, r_new, dd_new = (ft[-1], fr[-1], self._dur_new) if ft else (math.inf, False, 0.0)
        dur_old = self._dur_old  # valid for the kept flips as they are; cleared at each new one
        d_rise, prog, el = self.direction == "rising", self.progress, self.elapsed
        emax = ELAPSED_MAX
        ssum = self._sum
        xo, ro, po, eo = [0.0] * n, [False] * n, [0.0] * n, [0.0] * n
        ko = [True] * n  # a dated extremum precedes the delayed moment (for x_held)
        flip_frames: list[int] = []
        for f in range(n):
            ssum += xl[f] - xb[f]
            xs = ssum / div[f]
            xo[f] = xs
            if xs > vmax:
                tmax, vmax = tc[f], xs
            if xs < vmin:
                tmin, vmin = tc[f], xs
            if primed:
                if (xs <= vmax - h) if rising else (xs >= vmin + h):  # a flip
                    ext = (tmax, vmax) if rising else (tmin, vmin)
                    st = start if start is not None else ext
                    dur["rising" if rising else "falling"] = ext[0] - st[0]
                    prev_range = (min(st[1], ext[1]), max(st[1], ext[1]))
                    prev = last_tip if rising else last_pit
                    if prev is not None:
                        gap = ext[0] - prev[0]
                        period = gap if period is None else period + alpha * (gap - period)
                    if rising:
                        last_tip = ext
                        tmin, vmin = tc[f], xs
                    else:
                        last_pit = ext
                        tmax, vmax = tc[f], xs
                    start, rising = ext, not rising
                    n_flips += 1
                    hp = 0.5 * period if period else 0.5
                    ft.append(ext[0])
                    fr.append(rising)
                    if len(ft) > _N_FLIPS:
                        del ft[0], fr[0]
                    newest = len(ft) - 1
                    t_new, r_new, dd_new = ext[0], rising, _duration(ft, fr, hp)
                    dur_old.clear()
                    extrema.append((ext[0], ext[1], -1 if rising else 1))
                    if len(extrema) > 12:
                        del extrema[0]
                    ranges.append(self._typical_range())
                    flip_frames.append(f)
            elif xs >= vmin + h:
                primed, rising, start = True, True, (tmin, vmin)
                tmax, vmax = tc[f], xs
            elif xs <= vmax - h:
                primed, rising, start = True, False, (tmax, vmax)
                tmin, vmin = tc[f], xs
            # _phase_at(key[f]), inlined
            ti = key[f]
            if ti >= t_new:  # the newest flip
                d_rise = r_new
                p = (ti - t_new) / dd_new
                prog = (p if p < 1.0 else 1.0) if p > 0.0 else 0.0
                el = (p if p < emax else emax) if p > 0.0 else 0.0
            else:
                i = newest - 1
                while i >= 0 and ft[i] > ti:
                    i -= 1
                if i >= 0:
                    d_rise = fr[i]
                    dd = dur_old.get(i + 1)
                    if dd is None:
                        dd = dur_old[i + 1] = _duration(ft[:i + 1], fr[:i + 1], hp)
                    p = (ti - ft[i]) / dd
                    prog = (p if p < 1.0 else 1.0) if p > 0.0 else 0.0
                    el = (p if p < emax else emax) if p > 0.0 else 0.0
                else:
                    prog = el = 0.0
                    ko[f] = False
            ro[f] = d_rise
            po[f] = prog
            eo[f] = el
        out_x = (out_x + xo)[:n]
        out_x[:n_wait] = xo[:n_wait]
        # x_held (_hold, inlined): before ready and before the first dated extremum, the flex itself.
        held, held_rising = self.x_held, self._held_rising
        if n_wait:
            held, held_rising = out_x[n_wait - 1], None
        ho = out_x[:]
        for f in range(n_wait, n):
            xf, rf = out_x[f], ro[f]
            if not ko[f]:
                held, held_rising = xf, None
            elif held_rising is None or rf != held_rising:
                held, held_rising = xf, rf
            elif (xf > held) if rf else (xf < held):
                held = xf
            ho[f] = held
        self.x_held, self._held_rising = held, held_rising
        # Write the state back: the rings (their last w / nr entries), the tracker, the flips.
        k = k0 + n
        m = min(n, w)
        _put(raw, xl[n - m:], (k - m) % w)
        _put(traw, tl[n - m:], (k - m) % w)
        m = min(n, nr)
        _put(xsr, xo[n - m:], (k - m - half) % nr)
        _put(tsr, tc[n - m:], (k - m - half) % nr)
        self._sum, self._k = ssum, k
        tr._n, tr._t, tr._ext = tr._n + n, tc[-1], (tmax, vmax, tmin, vmin)
        tr.primed, tr.phase, tr._start = primed, ("rising" if rising else "falling"), start
        tr.period, tr.last_tip, tr.last_pit, tr.previous_range = period, last_tip, last_pit, prev_range
        tr.n_flips, tr.flipped = n_flips, bool(flip_frames) and flip_frames[-1] == n - 1
        self._typical = ranges[-1]
        self._flips = [(a, "rising" if b else "falling") for a, b in zip(ft, fr, strict=True)]
        if ft:
            self._dur_new = dd_new
        self.ready = k > delay
        self.x, self.t, self.x_new = out_x[-1], out_t[-1], xo[-1]
        self.direction, self.progress, self.elapsed = ("rising" if d_rise else "falling"), prog, el
        # Runs: cut where the direction changes or a flip brought a new typical range.
        cuts, a = [], 0
        try:
            while True:
                a = ro.index(not ro[a], a)
                cuts.append(a)
        except ValueError:
            pass
        if flip_frames:
            cuts = sorted(set(cuts).union(flip_frames).difference((0,)))
        runs = []
        a, j = 0, 0
        for b in [*cuts, n]:
            while j < len(flip_frames) and flip_frames[j] <= a:
                j += 1
            runs.append((a, b, ro[a], ranges[j]))
            a = b
        return PhaseBlock(out_x, out_t, ro, po, eo, runs, xo, ho)
