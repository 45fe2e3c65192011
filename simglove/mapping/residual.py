"""The phase residual of a mapping curve: what the curve misses against the time into the half-cycle.

Learnt in the capture stage (:func:`phase_residuals`, with the streaming mapper's own phase tracker) and
stored with each curve (``MappingCurve.phase_residual``); read back by the mapper per frame
(:func:`residual_table`, :func:`residual_at`; the block path does the same arithmetic on arrays).
``docs/mapping.md``, *Phase residual*.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from simglove.mapping.curves import MappingCurve
from simglove.mapping.online import ELAPSED_MAX, DelayedPhase, tracker_frames
from simglove.mapping.sync import SyncResult

F = NDArray[np.float64]
#: Bins of a curve's :func:`phase_residuals` (per direction) over the tracker's ``elapsed``, [0, 1.5]:
#: 1/24 of a half-cycle each.
RESIDUAL_BINS = 36


def phase_residuals(t: F, x: F, sync: SyncResult, joints: dict[str, tuple[dict[str, MappingCurve], F]],
                    rate_hz: float, bins: int = RESIDUAL_BINS) -> dict[str, dict[str, F]]:
    """What each curve misses, as the streaming mapper will use it: the finger's flex ``x (T,)`` at times
    ``t (T,)`` s goes through the mapper's own phase tracker
    (:class:`~simglove.mapping.online.DelayedPhase`, same smoothing and delay), and for every frame in the
    synchronised span the joint's target (``joints[name] = (curves, target (T,))`` rad: the smoothed joint
    after the time warp) minus the curve of the tracked direction at the tracked flex (held monotone
    within its half-cycle, :attr:`~simglove.mapping.online.DelayedPhase.x_held`, as the mapper reads it)
    is averaged per direction over ``bins`` equal bins of the tracked half-cycle's ``elapsed`` (its
    progress, not clipped at 1 but at :data:`~simglove.mapping.online.ELAPSED_MAX`: a half-cycle that
    outlasts the last one has most likely passed its extremum, not yet confirmed, and what the joint does
    then is learnt too). A bin no frame fell in takes its populated neighbours' values (linearly; held
    past the ends), then the table is smoothed by a (1, 2, 1) / 4 kernel (ends held): bin-to-bin noise
    would otherwise become frame-to-frame steps at a fast cadence. Returns ``{joint: {direction: (bins,)
    rad}}``.

    Where the finger is flat (near a tip or pit) the joint still moves (a knee extends ~50 deg in
    terminal swing), and a real knee's swing is not monotone in the hip's (it flexes and extends within
    one hip half-cycle): the curve's x alone cannot say where the joint is there, the time into the
    half-cycle can. The mean is taken with the online tracker's dating and progress, the very values
    the mapper will see, so its errors in both are part of what is learnt.
    """
    window, delay = tracker_frames(rate_hz)
    dp = DelayedPhase(window=window, delay=delay, fs=rate_hz)
    pb = dp.push_block(x, t)
    tt, xs = np.array(pb.t), np.array(pb.x_held)
    up = np.array(pb.rising, dtype=bool)
    b = np.minimum((np.array(pb.elapsed) * (bins / ELAPSED_MAX)).astype(np.intp), bins - 1)
    ok = (np.arange(t.size) >= delay) & (tt > sync.t_finger[0]) & (tt < sync.t_finger[-1])
    out: dict[str, dict[str, F]] = {}
    for name, (curves, target) in joints.items():
        ys = np.interp(tt, t, target)
        res = {}
        for d, sel in (("rising", ok & up), ("falling", ok & ~up)):
            e = ys[sel] - curves[d](xs[sel])
            cnt = np.bincount(b[sel], minlength=bins)
            r = np.bincount(b[sel], e, minlength=bins) / np.maximum(cnt, 1)
            full = cnt > 0
            if not full.any():
                res[d] = np.zeros(bins)
                continue
            r = np.interp(np.arange(bins), np.flatnonzero(full), r[full])
            rp = np.concatenate([r[:1], r, r[-1:]])
            res[d] = 0.25 * rp[:-2] + 0.5 * rp[1:-1] + 0.25 * rp[2:]
        out[name] = res
    return out



def residual_table(c: MappingCurve) -> tuple[list[float], list[float], float] | None:
    """``c.phase_residual`` as the mapper reads it: ``B`` bins over the tracker's ``elapsed`` in
    ``[0, ELAPSED_MAX]``, bin ``i``'s value at its centre, linear in between and held beyond the first
    and last centres; ``(values + [last], steps + [0], B / ELAPSED_MAX)`` (the repeated last entry makes
    the last centre exact), or None when the curve has none (or only zeros)."""
    r = np.asarray(c.phase_residual, dtype=np.float64)
    if r.size < 2 or not np.any(r):
        return None
    v = np.append(r, r[-1])
    return v.tolist(), np.append(np.diff(v), 0.0).tolist(), r.size / ELAPSED_MAX


def residual_at(tab: tuple[list[float], list[float], float], elapsed: float) -> float:
    """A :func:`residual_table` at ``elapsed`` (rad); the block path (:mod:`~simglove.mapping.block`)
    does the same arithmetic on arrays."""
    v, d, k = tab
    u = elapsed * k - 0.5
    u = 0.0 if u < 0.0 else len(v) - 2.0 if u > len(v) - 2.0 else u
    i = int(u)
    return v[i] + (u - i) * d[i]
