"""Vectorised P5 decoding: ``(N, 24)`` reports at once, same results as :class:`P5Decoder`.

:func:`unpack_reports` is the stateless bit unpacking; :func:`decode_batch` adds the decoder's
stateful steps (overflow correction against each LED's previous reading, the pairwise LED check,
the least-squares pose fit, holding the last pose) and updates the decoder as if each report had
gone through :meth:`P5Decoder.decode` in order. Only the overflow correction of readings near the
10-bit edges (``|v| >= 409``, rare) runs in a Python loop.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import ReportError, ValidationError
from simglove.glove.p5_codec import (
    _WRAP_EDGE,
    _WRAP_JUMP,
    N_SLOTS,
    REPORT_ID,
    REPORT_LEN,
    P5Decoder,
)
from simglove.glove.p5_fit import fit_pose
from simglove.glove.p5_geometry import N_LEDS
from simglove.glove.source import normalise_flex

_W = {w: (1 << np.arange(w - 1, -1, -1)).astype(np.int64) for w in (4, 6, 10)}


def unpack_reports(reports: ArrayLike) -> dict[str, NDArray[np.int64]]:
    """Stateless fields of ``(N, 24)`` uint8 reports.

    Returns ``bends (N, 5)`` (P5 order), ``buttons (N,)``, ``leds (N, 4)`` and
    ``readings (N, 4, 3)`` signed ``(v2, v1, h)``. Raises :class:`ReportError` on a wrong shape
    or report ID (naming the first bad row).
    """
    r = np.asarray(reports)
    if r.ndim != 2 or r.shape[1] != REPORT_LEN or r.dtype != np.uint8:
        raise ReportError(f"reports must be (N, {REPORT_LEN}) uint8, got {r.dtype} {r.shape}")
    bad = np.flatnonzero(r[:, 0] != REPORT_ID)
    if bad.size:
        raise ReportError(f"report {bad[0]} has ID {r[bad[0], 0]}, expected {REPORT_ID}")
    bits = np.unpackbits(r, axis=1).astype(np.int64)
    n = r.shape[0]
    bends = bits[:, 8:38].reshape(n, 5, 6) @ _W[6]
    nib = bits[:, 40:60].reshape(n, 5, 4) @ _W[4]
    vals = bits[:, 60:180].reshape(n, 12, 10) @ _W[10]
    vals = np.where(vals >= 512, vals - 1024, vals).reshape(n, N_SLOTS, 3)
    return {"bends": bends, "buttons": nib[:, 0], "leds": nib[:, 1:], "readings": vals}


def _correct_overflow(dec: P5Decoder, seen: NDArray[np.bool_], vals: NDArray[np.int64]) -> None:
    """In place on ``vals (N, 8, 3)`` where ``seen (N, 8)``: the section 3 correction."""
    for led in range(N_LEDS):
        idx = np.flatnonzero(seen[:, led])
        if idx.size == 0:
            continue
        seq = vals[idx, led, :]  # (M, 3) copy
        edge = np.flatnonzero(np.any(np.abs(seq) >= _WRAP_EDGE, axis=1))
        prev0 = dec.prev[led]
        for k in edge.tolist():
            old = seq[k - 1] if k > 0 else (None if prev0 is None else np.asarray(prev0))
            if old is None:
                continue
            for a in range(3):
                new = int(seq[k, a])
                if new <= -_WRAP_EDGE and int(old[a]) - new >= _WRAP_JUMP:
                    seq[k, a] = new + 1024
                elif new >= _WRAP_EDGE and int(old[a]) - new <= -_WRAP_JUMP:
                    seq[k, a] = new - 1024
        vals[idx, led, :] = seq
        dec.prev[led] = [int(v) for v in seq[-1]]


def decode_batch(
    dec: P5Decoder, reports: ArrayLike, t: ArrayLike | None = None
) -> dict[str, NDArray]:
    """Decode ``(N, 24)`` uint8 reports in order through ``dec`` (its state is updated).

    Returns the take arrays ``t, flex, flex_raw, wrist_pos, wrist_quat, tracked, buttons``
    (``t`` defaults to ``arange(N) / 60``), ready for :class:`~simglove.glove.take.GloveTake`.
    """
    f = unpack_reports(reports)
    n = f["bends"].shape[0]
    tt = np.arange(n) / 60.0 if t is None else np.asarray(t, dtype=np.float64)
    if tt.shape != (n,):
        raise ValidationError(f"t must have shape ({n},), got {tt.shape}")
    g = dec.geometry
    leds, rd = f["leds"], f["readings"]
    seen = np.zeros((n, N_LEDS), dtype=bool)
    vals = np.zeros((n, N_LEDS, 3), dtype=np.int64)
    for s in range(N_SLOTS - 1, -1, -1):  # reverse so the first slot wins a duplicate
        rows = np.flatnonzero(leds[:, s] < 8)
        seen[rows, leds[rows, s]] = True
        vals[rows, leds[rows, s]] = rd[rows, s]
    _correct_overflow(dec, seen, vals)
    pts, ok = g.triangulate(vals)
    use = seen & ok
    d = np.linalg.norm(pts[:, :, None, :] - pts[:, None, :, :], axis=-1)
    ref = g.ref_dist[None]
    pair = use[:, :, None] & use[:, None, :] & ~np.eye(N_LEDS, dtype=bool)[None]
    badpair = pair & ((ref <= 0.0) | (np.abs(d - ref) > dec.distance_tol * ref))
    count = use.sum(axis=1, keepdims=True)
    keep = use & ~((count >= 3) & (badpair.sum(axis=2) >= count - 1))
    mask = (keep * (1 << np.arange(N_LEDS))).sum(axis=1)
    tracked = (keep.sum(axis=1) >= 3) & g.fit_ok[mask]
    pos = np.zeros((n, 3))
    quat = np.zeros((n, 4))
    rows = np.flatnonzero(tracked)
    if rows.size:
        Q = np.broadcast_to(g.leds, (rows.size, N_LEDS, 3))
        pos[rows], quat[rows] = fit_pose(pts[rows], Q, keep[rows].astype(np.float64))
    last = np.where(tracked, np.arange(n), -1)
    np.maximum.accumulate(last, out=last)
    before = last < 0
    pos, quat = pos[np.maximum(last, 0)], quat[np.maximum(last, 0)]
    pos[before], quat[before] = dec._pos, dec._quat
    if n:
        dec._pos, dec._quat = pos[-1].copy(), quat[-1].copy()
        dec._pos.setflags(write=False)
        dec._quat.setflags(write=False)
    dec.n_reports += n
    dec.n_tracked += int(tracked.sum())
    flex_raw = f["bends"][:, [4, 0, 1, 2, 3]].astype(np.int32)
    return {
        "t": tt,
        "flex": normalise_flex(flex_raw, dec.calibration),
        "flex_raw": flex_raw,
        "wrist_pos": pos,
        "wrist_quat": quat,
        "tracked": tracked,
        "buttons": f["buttons"].astype(np.int32),
    }
