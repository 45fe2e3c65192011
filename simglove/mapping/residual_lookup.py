"""The data residual at reproduction time: each frame's features, their nearest captured rows, the
weighted, gated correction (:mod:`simglove.mapping.data_residual` for what the rows are).

Finding the neighbours: every finger's rows trace a loop in the plane of their first two principal
axes, one lap a cycle, so the rows nearest a query lie near its angle there. The rows are sorted by that
angle once; a query's :data:`WINDOW` rows nearest in angle are its candidates, and the
:data:`~simglove.mapping.data_residual.K_NEAREST` nearest of them (Euclidean, all features) its
neighbours. One frame in :data:`SEARCH_EVERY` searches so; the frames after it take the rows that follow
those in time (the capture's next frames) with the search's weights. Against an exact k-d tree search:
held-out takes of three base motions ~0.15 deg RMS worse, at a quarter of the cost (``docs/mapping.md``).

All fingers are looked up together, in one set of array operations per block (on a 2-core machine
the number of NumPy calls, not the arithmetic, dominated). Arrays keep the axis they sum over first
(features, neighbours), so every sum adds whole planes in order: fast, and each element's arithmetic
is the same whatever the block's length, so a block gives exactly what as many single frames give
(``tests/test_mapping_block.py``).
"""

from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES, joint
from simglove.mapping.data_residual import EPS, MIN_ROWS, DataResidual, FingerResidual

F = NDArray[np.float64]
Ix = NDArray[np.intp]

#: Candidates per search: the rows nearest in angle (at most MIN_ROWS, every finger's least).
WINDOW = min(32, MIN_ROWS)
#: Frames per search; the frames after one take the rows that follow its neighbours in time.
SEARCH_EVERY = 4


def _sum0(a: F) -> F:
    """``a.sum(axis=0)``, adding the planes one after the other: NumPy's own sum pairs up the terms
    of a short contiguous axis (a block of one frame of one finger), which would round differently
    from a longer block."""
    out = a[0].copy()
    for i in range(1, a.shape[0]):
        out += a[i]
    return out


def _angles(feats: F, mu: F, ax: F) -> F:
    """Angle (rad) of ``feats (K, S, M)`` in each finger's principal plane (``mu (K, S)``,
    ``ax (K, S, 2)``): ``(S, M)``."""
    p = _sum0((feats - mu[:, :, None])[..., None] * ax[:, :, None, :])  # (S, M, 2)
    return np.arctan2(p[..., 1], p[..., 0])


class _Tables:
    """The angle-sorted tables of all fingers, one after the other, each padded by half a window at
    either end (wrapping round): features ``tab (K, total)``, corrections ``corr (J, total)``, and
    ``ahead (SEARCH_EVERY, total)``: for each column the column of the row 0, 1, ... frames later in
    the capture; per finger the mean ``mu (K, S)`` and principal axes ``ax (K, S, 2)``, and the
    sorted angles ``ang`` of all."""

    def __init__(self, dr: DataResidual, rows: list[FingerResidual], rate_hz: float) -> None:
        self.w = w = WINDOW  # every finger has at least MIN_ROWS >= WINDOW rows (DataResidual checks)
        self.k = min(dr.k, w)
        self.every = SEARCH_EVERY
        mus, axes, angs, tabs, corrs, succs = [], [], [], [], [], []
        nj = max((r.corrections.shape[1] for r in rows), default=0)
        at = 0
        for r in rows:
            f = r.features
            n = f.shape[0]
            mu = f.mean(axis=0)
            _, _, vt = np.linalg.svd(f - mu, full_matrices=False)
            ax = vt[:2]
            ang = _angles(f.T[:, None, :], mu[:, None], ax.T[:, None, :])[0]
            order = np.argsort(ang, kind="stable")
            wrap = np.concatenate([order[n - w // 2:], order, order[:w - w // 2]])
            column = np.empty(n, dtype=np.intp)
            column[order] = np.arange(n) + w // 2 + at  # each row's unwrapped column
            mus.append(mu)
            axes.append(ax)
            angs.append(ang[order])
            tabs.append(f[wrap])
            c = np.zeros((nj, wrap.size))
            c[:r.corrections.shape[1]] = r.corrections[wrap].T
            corrs.append(c)
            succs.append(column[np.minimum(wrap + 1, n - 1)])  # the next row in time
            at += wrap.size
        # All fingers' sorted angles in one array, finger s's shifted by 8 s rad (past the others'):
        # one searchsorted finds every query's window, the column being the position + s * w.
        self.shift = 8.0 * np.arange(len(rows))[:, None]
        self.ang = np.concatenate([a + 8.0 * s for s, a in enumerate(angs)])
        self.pad = (w * np.arange(len(rows)))[:, None]
        self.mu = np.ascontiguousarray(np.array(mus).T)  # (K, S)
        self.ax = np.ascontiguousarray(np.array(axes).transpose(2, 0, 1))  # (K, S, 2)
        self.tab = np.ascontiguousarray(np.concatenate(tabs).T) if rows else np.zeros((0, 0))  # (K, total)
        self.corr = np.ascontiguousarray(np.concatenate(corrs, axis=1)) if rows else np.zeros((0, 0))
        succ = np.concatenate(succs) if rows else np.zeros(0, dtype=np.intp)
        # ahead[j][c]: the column of the row captured j frames of the performance after column c's (the
        # capture's rows are its frames in order, at dr.rate_hz).
        steps = np.rint(np.arange(self.every) * dr.rate_hz / rate_hz).astype(np.intp)
        moved = [np.arange(succ.size)]
        for _ in range(int(steps[-1])):
            moved.append(succ[moved[-1]])
        self.ahead = np.array([moved[j] for j in steps])
        self.ar = np.arange(w)

    def search(self, feats: F) -> tuple[Ix, F]:
        """The neighbours of ``feats (K, S, M)`` among each finger's window: ``(columns, distances)``,
        both ``(k, M, S)``."""
        pos = np.searchsorted(self.ang, _angles(feats, self.mu, self.ax) + self.shift) + self.pad
        idx = pos[..., None] + self.ar  # (S, M, w): the window's columns
        d = np.take(self.tab, idx, axis=1)  # (K, S, M, w)
        d -= feats[..., None]
        d *= d
        d2 = _sum0(d).reshape(-1, self.w)
        sel = np.argpartition(d2, self.k - 1, axis=-1)[:, :self.k]
        sel += (np.arange(d2.shape[0]) * self.w)[:, None]  # flat positions
        shape = (*idx.shape[:2], self.k)
        cols = idx.ravel()[sel].reshape(shape).transpose(2, 1, 0)
        return cols, np.sqrt(d2.ravel()[sel]).reshape(shape).transpose(2, 1, 0)


#: The tables of each data residual, by finger order; weakly held, they go with their mapping.
_TABLES: weakref.WeakKeyDictionary[DataResidual, dict[tuple, _Tables]] = weakref.WeakKeyDictionary()


class ResidualLookup:
    """The runtime side of a :class:`DataResidual` for one mapper.

    Args:
        dr: the rows; fingers: the mapper's finger order; domains: each finger's captured ``(x0, x1)``;
        rate_hz: glove rate; lead: frames from the answered moment to the newest smoothed value
            (``delay - (window - 1) / 2``).
    """

    def __init__(self, dr: DataResidual, fingers: list[str], domains: dict[str, tuple[float, float]],
                 rate_hz: float, lead: int) -> None:
        self.dr = dr
        slots = [(i, f) for i, f in enumerate(fingers) if f in dr.fingers]
        self.finger = [i for i, _ in slots]
        rows = [dr.fingers[f] for _, f in slots]
        self.x0 = np.array([domains[f][0] for _, f in slots])
        self.inv = 1.0 / (np.array([domains[f][1] for _, f in slots]) - self.x0)
        off = np.array([min(lead, round(o * rate_hz)) for o in dr.offsets_s], dtype=np.intp)
        self.back = off - lead  # <= 0: where each feature sits relative to the newest value
        self.span = int(-self.back.min()) + 1  # values kept per finger
        self.hist: list[list[float]] = [[] for _ in slots]
        self.count = 0  # frames seen
        self.anchor: tuple[Ix, F] | None = None  # (k, 1, S) rows and distances the last search found
        self.last: F | None = None  # (J, 1, S) the last frame's correction before the averaging
        self.cols = [(np.array([JOINT_NAMES.index(j) for j in r.joints], dtype=np.intp),
                      np.array([joint(j).range[0] for j in r.joints]),
                      np.array([joint(j).range[1] for j in r.joints])) for r in rows]
        self.t: _Tables | None = None
        if rows:  # built once per mapping, finger order, rate and settings; mappers share them
            built = _TABLES.setdefault(dr, {})
            key = (tuple(f for _, f in slots), float(rate_hz), WINDOW, SEARCH_EVERY)
            self.t = built[key] if key in built else built.setdefault(key, _Tables(dr, rows, rate_hz))

    def apply(self, x_new: list[list[float]], hinges: F) -> None:
        """Add the corrections of ``N`` frames to ``hinges (N, 28)`` (rad, in place; a view is fine),
        clamped to the joints' limits. ``x_new[finger]``: the newest smoothed flex after each frame,
        per mapper finger."""
        t = self.t
        if t is None:
            return
        n = len(x_new[self.finger[0]])
        if n == 0:
            return
        hist = [h + x_new[i] for h, i in zip(self.hist, self.finger, strict=True)]
        a = (np.array(hist) - self.x0[:, None]) * self.inv[:, None]  # (S, L)
        length = a.shape[1]
        self.hist = [h[max(0, length - self.span):] for h in hist]
        # (K, S, N); at a performance's start the first value stands in for those before it
        feats = a[:, np.maximum(np.arange(length - n, length) + self.back[:, None], 0)].transpose(1, 0, 2)
        every = t.every
        pos = np.arange(n)
        first = (-self.count) % every  # the block's first frame that searches
        if self.anchor is None:
            self.anchor = (np.zeros((t.k, 1, len(self.finger)), dtype=np.intp),
                           np.full((t.k, 1, len(self.finger)), np.inf))
        rows, dist = self.anchor  # (k, 1 + searches, S); index 0: the last search before this block
        if n > first:
            new_rows, new_dist = t.search(feats[..., first::every])  # (k, M, S)
            rows, dist = np.concatenate([rows, new_rows], axis=1), np.concatenate([dist, new_dist], axis=1)
            self.anchor = (rows[:, -1:], dist[:, -1:])
        # Each frame takes its last search's rows, moved on in time by the frames since (0 to every - 1),
        # and their weights.
        at = (pos - first) // every + 1
        ii = t.ahead[((self.count + pos) % every)[None, :, None], rows[:, at]]  # (k, N, S)
        dd = dist[:, at]
        self.count += n
        w = 1.0 / (dd + EPS)  # (k, N, S)
        acc = _sum0(np.moveaxis(np.take(t.corr, ii, axis=1) * w, 1, 0))  # (J, N, S)
        g0, g1 = self.dr.gate
        gate = np.minimum(np.maximum((g1 - _sum0(dd) / t.k) / (g1 - g0), 0.0), 1.0)  # (N, S)
        corr = acc * (gate / _sum0(w))  # (J, N, S)
        # Each frame's correction averaged with the frame's before: where a search finds other rows than
        # the followed ones, the correction moves over two frames (leg frames over 15 deg/frame in 30 s
        # of walks, zigzags and turns: 14 -> 4; the identity and held-out figures within 0.3 deg).
        last = corr[:, :1] if self.last is None else self.last
        self.last = corr[:, -1:].copy()
        corr = (np.concatenate([last, corr[:, :-1]], axis=1) + corr) * 0.5
        for s, (cols, lo, hi) in enumerate(self.cols):
            hinges[:, cols] = np.minimum(np.maximum(hinges[:, cols] + corr[:cols.size, :, s].T, lo), hi)
