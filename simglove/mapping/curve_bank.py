"""The block path's curve banks: many mapping curves, and their phase residuals, evaluated in one pass.

A mapper's captured curves' lookup tables lie side by side in one array (:class:`CurveBank`), and the
pairs' phase residual tables likewise (:class:`ResidualBank`), so that
:func:`~simglove.mapping.block.map_block` looks up every driven pair at every frame of a block at once,
with the scalar path's own arithmetic (``MappingCurve.__call__``, ``RescaledCurve``,
:func:`~simglove.mapping.residual.residual_at`): the block and the frame-by-frame mapper agree to
rounding.
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from simglove.mapping.curves import TABLE_SIZE, MappingCurve, RescaledCurve

if TYPE_CHECKING:
    from simglove.mapping.perform import _Pair

F = NDArray[np.float64]


#: Each captured curve's lookup table (shared by every mapper of the same mapping).
_TABLES: weakref.WeakKeyDictionary[MappingCurve, F] = weakref.WeakKeyDictionary()


def _table(c: MappingCurve) -> F:
    """``c``'s :data:`TABLE_SIZE` lookup table: its values at the table's nodes (exact there)."""
    ys = _TABLES.get(c)
    if ys is None:
        ys = _TABLES[c] = np.asarray(c(np.linspace(*c.domain, TABLE_SIZE)), dtype=np.float64)
    return ys


class CurveBank:
    """A mapper's captured curves' lookup tables side by side, to evaluate many curves in one pass with
    the arithmetic of the scalar ``MappingCurve.__call__`` (and ``RescaledCurve``'s around it).

    Each table gets one more entry, a copy of its last, with a step of 0 after it: clamping ``u`` to
    ``[0, TABLE_SIZE - 1]`` then gives the end values exactly, as the scalar path's tests do. A curve's
    parameters: its table's ``offset`` (int) and ``(x0, scale, u0, 1/s, offset, s, lo, hi)``, of
    ``Y = offset + s f(u0 + x / s)`` clipped to ``[lo, hi]`` (the identity for a captured curve).
    Row ``2 p + rising`` of :attr:`cap_x` / :attr:`cap_off` is pair ``p``'s captured curve.
    """

    def __init__(self, pairs: list[_Pair]) -> None:
        self._base: dict[int, tuple[int, float, float]] = {}
        self._keep: list[MappingCurve] = []  # keeps the ids in _base valid
        tabs: list[F] = []
        for pr in pairs:
            for c in pr.curves.values():
                if id(c) not in self._base:
                    x0, x1 = c.domain
                    self._base[id(c)] = (len(tabs) * (TABLE_SIZE + 1), x0, (TABLE_SIZE - 1) / (x1 - x0))
                    self._keep.append(c)
                    ys = _table(c)
                    tabs.append(np.append(ys, ys[-1]))
        self.tab = np.concatenate(tabs) if tabs else np.zeros(0)
        self.step = np.append(np.diff(self.tab), 0.0)  # tab[i + 1] - tab[i]
        cap = [self._base[id(pr.curves[d])] for pr in pairs for d in ("falling", "rising")]
        self.cap_off = np.array([e[0] for e in cap], dtype=np.intp)[:, None]
        self.cap_x = np.array([e[1:] for e in cap]).T[:, :, None].copy()
        self.two = np.repeat(np.arange(len(pairs)), 2)  # row 2 p + rising is pair p's
        self._rescaled: weakref.WeakKeyDictionary[RescaledCurve, tuple[int, tuple[float, ...]]] = \
            weakref.WeakKeyDictionary()

    def params(self, c: MappingCurve | RescaledCurve) -> tuple[int, tuple[float, ...]]:
        """``(table offset, (x0, scale, u0, 1/s, offset, s, lo, hi))`` of ``c`` (class doc)."""
        if not isinstance(c, RescaledCurve):
            off, x0, sc = self._base[id(c)]
            return off, (x0, sc, 0.0, 1.0, 0.0, 1.0, -math.inf, math.inf)
        e = self._rescaled.get(c)
        if e is None:
            off, x0, sc = self._base[id(c.base)]
            e = self._rescaled[c] = (off, (x0, sc, x0 - c.X0 / c.scale, 1.0 / c.scale, c.offset, c.scale,
                                           *c.limits))
        return e

    def __call__(self, off: NDArray[np.intp], prm: F, x: F) -> F:
        """The curves at ``x (...)``: table offsets ``off (...)`` and parameters ``prm (2 or 8, ...)``;
        with 2 (``x0, scale``), the captured curves themselves."""
        rescaled = prm.shape[0] > 2
        u = ((prm[2] + x * prm[3] - prm[0]) if rescaled else (x - prm[0])) * prm[1]
        u = np.minimum(np.maximum(u, 0.0), TABLE_SIZE - 1.0)
        i = u.astype(np.intp)
        g = i + off
        y = self.tab[g] + (u - i) * self.step[g]
        if rescaled:
            y = np.minimum(np.maximum(prm[4] + prm[5] * y, prm[6]), prm[7])
        return y


class ResidualBank:
    """The pairs' phase residual tables (:func:`~simglove.mapping.residual.residual_table`) side by
    side: row ``2 p + rising`` is pair ``p``'s, ``off`` its first entry, ``last`` its last bin and ``k``
    its bins per unit of ``elapsed`` (a pair without one gets a table of zeros); evaluated with the
    arithmetic of :func:`~simglove.mapping.residual.residual_at`, then added as ``step`` adds it."""

    def __init__(self, pairs: list[_Pair]) -> None:
        vals: list[float] = []
        steps: list[float] = []
        off, last, k = [], [], []
        for pr in pairs:
            for d in ("falling", "rising"):
                tab = pr.res[d] or ([0.0, 0.0], [0.0, 0.0], 1.0)
                off.append(len(vals))
                last.append(len(tab[0]) - 2.0)
                k.append(tab[2])
                vals += tab[0]
                steps += tab[1]
        self.val, self.step = np.array(vals), np.array(steps)
        self.off = np.array(off, dtype=np.intp).reshape(-1, 2)
        self.last, self.k = np.array(last).reshape(-1, 2), np.array(k).reshape(-1, 2)
        self.lo = np.array([[pr.hard[0]] for pr in pairs])
        self.hi = np.array([[pr.hard[1]] for pr in pairs])
        # step clamps only where it added a residual: (pairs, 2) falling / rising has one
        self.has = np.array([[pr.res[d] is not None for d in ("falling", "rising")] for pr in pairs],
                            dtype=bool).reshape(-1, 2)

    def add(self, y: F, up: NDArray[np.bool_], elapsed: F, scale: F | None) -> None:
        """Add each pair's residual at ``elapsed (pairs, N)`` in direction ``up`` to ``y (pairs, N)``,
        times ``scale (pairs, N)`` (Eq. 1's ``s``; None: the captured curves), clamped, in place."""
        col = up.astype(np.intp)
        rows = np.arange(y.shape[0])[:, None]
        u = np.minimum(np.maximum(elapsed * self.k[rows, col] - 0.5, 0.0), self.last[rows, col])
        i = u.astype(np.intp)
        g = self.off[rows, col] + i
        r = self.val[g] + (u - i) * self.step[g]
        if scale is not None:
            r *= scale
        y += r
        np.copyto(y, np.minimum(np.maximum(y, self.lo), self.hi), where=self.has[rows, col])
