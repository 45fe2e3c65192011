"""Block mapping: many glove frames through a :class:`~simglove.mapping.perform.StreamingMapper` at once.

:func:`map_block` (``StreamingMapper.step_block``) gives the poses, phase and lift that ``N`` calls of
``StreamingMapper.step`` would give, and leaves the mapper in the state they would leave it, so blocks
and single steps mix freely. What is sequential runs in tight scalar loops on local variables: each
finger's smoothing, hysteresis and dating of the delayed moment
(:meth:`~simglove.mapping.online.DelayedPhase.push_block`) and the root's filters (:func:`_root_block`).
The rest is vectorised over the block: the base-cycle interpolation, the quaternions, and the curves:
the curve of each run of frames over which a finger's direction and typical range hold is asked for
once (which updates the Eq. 1 rescaled-curve cache as the per-frame calls would), then every pair and
frame is looked up at once in a bank of the curves' tables, with the scalar lookup's own arithmetic, and
likewise the curves' phase residuals; the switch offsets run per pair from each switch to the next.

Agreement: the state afterwards is identical; the poses are too, but for the root's yaw, whose
cos/sin come from numpy rather than ``math`` (they may differ in the last bit). Cost on a 30 s take
(``bench/bench_mapping.py``): about 12 µs a frame in blocks of 60, 7 in blocks of 240, against ~55 µs
for ``step``; below about 5 frames a block costs more than as many steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import MappingError
from simglove.mapping.blend import blend_phases, switch_inv
from simglove.mapping.curve_bank import CurveBank, ResidualBank
from simglove.mapping.online import PhaseBlock
from simglove.mapping.perform import (
    DESK_TAU_S,
    DROPOUT_COAST_S,
    HEADING_TAU_S,
    MAX_HEADING_RATE,
    POSE_SIZE,
    StreamingMapper,
)

F = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Block:
    """A block of frames mapped to poses.

    Attributes:
        poses: ``(N, POSE_SIZE)`` the pose of each frame (layout in :mod:`simglove.mapping.perform`).
        phase: ``(N,)`` base-cycle phase used, in [0, 1] (``StreamingMapper.phase`` after each frame).
        lift: ``(N,)`` how far the wrist raised the root, m (``StreamingMapper.lift``).
        flex_smooth: ``(N, fingers)`` each mapped finger's newest smoothed flex after each frame
            (``DelayedPhase.x_new``, the mapper's finger order), or None (an empty block).
        t: ``(N,)`` the moment each pose is of, s on the take's clock (``StreamingMapper.t_pose``), or
            None (an empty block).
    """

    poses: F
    phase: F
    lift: F
    flex_smooth: F | None = None
    t: F | None = None


def _inputs(sm: StreamingMapper, t: ArrayLike, flex: ArrayLike, wrist_pos: ArrayLike, tracked: ArrayLike
            ) -> tuple[F, F, NDArray[np.bool_], list[float], list[list[float]]]:
    """The arrays, checked; also ``t`` and each mapped finger's flex as lists."""
    ta, fa = np.asarray(t, dtype=np.float64), np.asarray(flex, dtype=np.float64)
    wa, tra = np.asarray(wrist_pos, dtype=np.float64), np.asarray(tracked, dtype=bool)
    if ta.ndim != 1:
        raise MappingError(f"step_block: t must have shape (N,), got {ta.shape}")
    n = ta.shape[0]
    for name, a, shape in (("flex", fa, (n, 5)), ("wrist_pos", wa, (n, 3)), ("tracked", tra, (n,))):
        if a.shape != shape:
            raise MappingError(f"step_block: {name} must have shape {shape} (N = {n} from t), got {a.shape}")
    tl, xs = ta.tolist(), [fa[:, c].tolist() for c in sm._col]
    s = sum(tl) + sum(map(sum, xs)) + float(wa.sum())
    if s - s:  # nan: something is not finite (or only the sum overflowed)
        bad = ~np.isfinite(ta) | ~np.isfinite(fa[:, sm._col]).all(axis=1) | ~np.isfinite(wa).all(axis=1)
        if bad.any():
            f = int(np.argmax(bad))
            raise MappingError(sm._bad_frame(float(ta[f]), fa[f], sm._frames + f, wa[f]))
    return ta, wa, tra, tl, xs


def map_block(sm: StreamingMapper, t: ArrayLike, flex: ArrayLike, wrist_pos: ArrayLike,
              tracked: ArrayLike) -> Block:
    """``N`` frames through ``sm``: times ``t (N,)`` s, ``flex (N, 5)`` in [0, 1], ``wrist_pos (N, 3)``
    m, ``tracked (N,)`` bool. Same poses and final state as ``N`` calls of ``sm.step``; 0 frames is a
    no-op. :class:`MappingError` for a shape that does not fit, or a non-finite time or mapped flex
    (naming the frame, before anything changes)."""
    ta, wa, tra, tl, xs = _inputs(sm, t, flex, wrist_pos, tracked)
    n = ta.shape[0]
    if n == 0:
        return Block(np.empty((0, POSE_SIZE)), np.zeros(0), np.zeros(0))
    tb = sm._blk
    if not isinstance(tb, _Tables):
        tb = sm._blk = _Tables(sm)
    pbs = [trk.push_block(x, tl) for trk, x in zip(sm._trk, xs, strict=True)]
    moment = _moments(sm, ta, pbs[sm._lead].t)
    sm._frames += n
    lead = pbs[sm._lead]
    tp = sm.m.base.tip_phase
    raw = [p * tp if up else tp + p * (1.0 - tp) for p, up in zip(lead.progress, lead.rising, strict=True)]
    phase = np.array(blend_phases(sm._ph, raw, lead.t))
    u = phase * sm._n
    i = u.astype(np.intp)  # u >= 0; u = n (phase 1) finds row n, a copy of row 0, as step's i % n
    w = (u - i)[:, None]
    # The base cycle at each frame's phase, every column at once (root x, y are 0 there).
    poses = tb.step[i]
    poses *= w
    poses += tb.cycle[i]
    _curves(sm, tb, pbs, poses)
    if sm._dres is not None:
        sm._dres.apply([pb.x_new for pb in pbs], poses[:, 7:])
    xyh, lift = _delayed_root(sm, ta, wa, tra)
    poses[:, :2] = xyh[:2].T
    poses[:, 2] += lift
    q = poses[:, 3:7]
    sq = q * q
    q *= 1.0 / np.sqrt(sq[:, 0] + sq[:, 1] + sq[:, 2] + sq[:, 3])[:, None]
    h = 0.5 * xyh[2]
    cw, sw = np.cos(h)[:, None], np.sin(h)[:, None]  # yaw(heading) * tilt, as in step
    q[:] = cw * q + sw * q[:, ::-1] * _YAW_SIGN
    sm.pose[:] = poses[-1]
    sm.phase, sm.lift, sm.t_pose = float(phase[-1]), float(lift[-1]), float(moment[-1])
    return Block(poses, phase, lift, np.array([pb.x_new for pb in pbs]).T, moment)


def _moments(sm: StreamingMapper, t: F, delayed: list[float]) -> F:
    """``(N,)`` the moment each frame's pose is of: the trackers' delayed moment once they have seen
    more than ``delay`` frames, before that the frame's time minus the delay (``step``'s rule); call
    before ``sm._frames`` counts the block."""
    out = np.array(delayed, dtype=np.float64)
    early = max(0, min(t.shape[0], sm._wdelay - sm._frames))
    out[:early] = t[:early] - sm.delay_s
    return out


class _Tables:
    """What the block path precomputes for a mapper, on its first block: the base cycle in the pose
    layout (root x, y left 0; row ``n`` repeats row 0) and its steps to the next row, the same numbers
    ``step`` interpolates; each pair's finger and pose column; the curve bank."""

    def __init__(self, sm: StreamingMapper) -> None:
        b = sm.m.base
        cyc = np.zeros((b.n + 1, POSE_SIZE))
        cyc[:, 2] = np.concatenate([b.root_height, b.root_height[:1]])
        cyc[:, 3:7] = np.concatenate([b.root_tilt, b.root_tilt[:1]])
        cyc[:, 7:] = np.concatenate([b.hinges, b.hinges[:1]])
        step = np.diff(cyc, axis=0)
        self.cycle, self.step = cyc, np.concatenate([step, step[:1]])
        self.pair_finger = np.array([pr.finger for pr in sm._pairs], dtype=np.intp)
        self.pair_col = np.array([7 + pr.hinge for pr in sm._pairs], dtype=np.intp)
        self.bank = CurveBank(sm._pairs) if sm._pairs else None
        has_res = any(t is not None for pr in sm._pairs for t in pr.res.values())
        self.res = ResidualBank(sm._pairs) if has_res else None
        self.two_finger = self.pair_finger[self.bank.two] if self.bank is not None else self.pair_finger
        # Each finger's pairs (rows of the curve values): a slice when they are contiguous, as in the
        # default topology, else an index array; and their hard limits as columns.
        self.finger_rows: list[tuple[slice | NDArray[np.intp], list[int], F, F]] = []
        for f in range(len(sm.fingers)):
            rows = [p for p, pr in enumerate(sm._pairs) if pr.finger == f]
            if not rows:
                continue
            sel = slice(rows[0], rows[-1] + 1) if rows == list(range(rows[0], rows[-1] + 1)) \
                else np.array(rows, dtype=np.intp)
            lo = np.array([[sm._pairs[p].hard[0]] for p in rows])
            hi = np.array([[sm._pairs[p].hard[1]] for p in rows])
            self.finger_rows.append((sel, rows, lo, hi))


#: ``yaw * tilt`` per component: ``cw q_k + sign_k sw q_(3-k)``.
_YAW_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])


def _curves(sm: StreamingMapper, tb: _Tables, pbs: list[PhaseBlock], poses: F) -> None:
    """Overwrite the driven hinges of ``poses`` with their curves. The curve of each run of frames is
    asked for in order (which keeps the rescaled-curve cache as ``step`` would), then all pairs and
    frames are evaluated at once."""
    bank = tb.bank
    if bank is None:
        return
    xf = np.array([pb.x_held for pb in pbs], dtype=np.float64)
    oks = [[sm._in_range(f, r[3]) for r in pb.runs] for f, pb in enumerate(pbs)]
    used: list[list[object]] = []  # per pair, the curve of each of its finger's runs
    if all(map(all, oks)):  # every finger in its captured range: the captured curves, by direction
        for pr in sm._pairs:
            cs = []
            for _, _, up, _ in pbs[pr.finger].runs:
                d = "rising" if up else "falling"
                c = pr.live[d] = pr.curves[d]
                cs.append(c)
            used.append(cs)
        both = bank(bank.cap_off, bank.cap_x, xf[tb.two_finger])  # each pair's falling and rising curve
        up = np.array([pb.rising for pb in pbs], dtype=bool)[tb.pair_finger]
        y = np.where(up, both[1::2], both[::2])
        scale = None
    else:
        offs: list[int] = []  # one per (pair, run)
        prm: list[tuple[float, ...]] = []
        first: list[int] = []  # each pair's first row
        for pr in sm._pairs:
            first.append(len(prm))
            cs = []
            for (_, _, up, rng), ok in zip(pbs[pr.finger].runs, oks[pr.finger], strict=True):
                d = "rising" if up else "falling"
                if ok:  # _curve's common case, inlined
                    c = pr.live[d] = pr.curves[d]
                else:
                    c = sm._curve(pr, d, rng)
                cs.append(c)
                o, e = bank.params(c)
                offs.append(o)
                prm.append(e)
            used.append(cs)
        # Row of each (pair, frame): the pair's first row plus the frame's run within its finger.
        rix = np.array([np.repeat(np.arange(len(pb.runs)), [b - a for a, b, *_ in pb.runs]) for pb in pbs])
        rows = np.array(first)[:, None] + rix[tb.pair_finger]
        pa = np.array(prm).T[:, rows]
        y = bank(np.array(offs, dtype=np.intp)[rows], pa, xf[tb.pair_finger])
        scale = np.minimum(pa[5], 1.0)
        up = None
    if tb.res is not None:
        if up is None:
            up = np.array([pb.rising for pb in pbs], dtype=bool)[tb.pair_finger]
        tb.res.add(y, up, np.array([pb.elapsed for pb in pbs], dtype=np.float64)[tb.pair_finger], scale)
    _switch_offsets(sm, tb, pbs, y, used)
    poses[:, tb.pair_col] = y.T


def _switch_offsets(sm: StreamingMapper, tb: _Tables, pbs: list[PhaseBlock], y: F,
                    used: list[list[object]]) -> None:
    """``step``'s switch offsets (:data:`~simglove.mapping.blend.SWITCH_BLEND_S`) on the curve values
    ``y (pairs, N)``, in place and with ``step``'s arithmetic; writes the switch state back. ``used``:
    per pair, the curve of each run of its finger (:func:`_curves`).

    A switch can only come at the start of a run: where the finger's direction changes, or where the
    pair's curve changes in the same direction (Eq. 1 began, moved or ended). Each pair takes its own
    offset at each of its switches (from its output just before, earlier offsets applied; none at the
    first frame ever) and decays it through the frames to its next switch, stopping where it has
    decayed."""
    pairs = sm._pairs
    n = y.shape[1]
    runs = [([a for a, *_ in pb.runs], ["rising" if up else "falling" for _, _, up, _ in pb.runs])
            for pb in pbs]  # per finger: each run's first frame and direction
    for p, pr in enumerate(pairs):
        pb = pbs[pr.finger]
        tl = pb.t
        events: list[tuple[int, bool]] = []  # (frame, takes an offset)
        pd, pc = pr.dir, pr.c
        starts, dirs = runs[pr.finger]
        for a, d, c in zip(starts, dirs, used[p], strict=True):
            if d != pd or c is not pc:
                events.append((a, pd is not None))
                pd, pc = d, c
        delta, inv, ts = pr.delta, pr.inv, pr.t_sw
        if not delta and not events:
            pr.y = float(y[p, -1])
            continue
        yp = y[p]
        yl = yp.tolist()
        lo, hi = pr.hard
        bounds = [a for a, _ in events] + [n]
        for e_i, (a, offset) in enumerate([(0, False), *events]):
            b = bounds[e_i]
            if e_i:  # an event at frame a
                if offset:
                    delta = (yl[a - 1] if a else pr.y) - yl[a]
                    inv = switch_inv(delta)
                ts = tl[a]
            if not delta:
                continue
            k = a
            while k < b:
                om = 1.0 - (tl[k] - ts) * inv
                if om <= 0.0:
                    delta = 0.0
                    break
                v = yl[k] + delta * om * om
                yl[k] = lo if v < lo else hi if v > hi else v
                k += 1
            yp[a:k] = yl[a:k]
        pr.dir, pr.c, pr.t_sw, pr.delta, pr.inv = pd, pc, ts, delta, inv
        pr.y = yl[-1]


_TAUS = np.array([[0.15], [HEADING_TAU_S], [DESK_TAU_S]])


def _delayed_root(sm: StreamingMapper, t: F, wrist: F, tracked: NDArray[np.bool_]) -> tuple[F, F]:
    """The root of ``N`` frames as ``step`` makes it: each frame reads the wrist ``sm._wdelay`` frames
    back (from the mapper's FIFO, then this block); frames with none yet keep the root where it is and
    lift 0. Returns what :func:`_root_block` does and leaves the FIFO as ``N`` steps would."""
    n, q, lag = t.shape[0], sm._wq, sm._wdelay
    rows = np.empty((len(q) + n, 5))
    if q:
        rows[:len(q)] = np.array(q, dtype=np.float64)
    rows[len(q):, 0], rows[len(q):, 1:4], rows[len(q):, 4] = t, wrist, tracked
    start = max(0, lag - len(q))  # the first frame of the block with a delayed wrist
    xyh = np.empty((3, n))
    lift = np.zeros(n)
    xyh[:, :start] = np.array([[sm._xy[0]], [sm._xy[1]], [sm._heading]])
    if start < n:
        d = rows[len(q) + start - lag:len(q) + n - lag]
        xyh[:, start:], lift[start:] = _root_block(sm, d[:, 0], d[:, 1:4], d[:, 4] > 0.5)
    keep = rows[max(0, rows.shape[0] - lag):] if lag else rows[:0]
    q.clear()
    q.extend((float(a), float(b), float(c), float(e), bool(f > 0.5)) for a, b, c, e, f in keep.tolist())
    return xyh, lift


def _root_block(sm: StreamingMapper, t: F, wrist: F, tracked: NDArray[np.bool_]) -> tuple[F, F]:
    """``StreamingMapper._root`` for every frame: ``(3, N)`` root x, y (m) and heading (rad), and the
    lift ``(N,)`` m after each frame; writes the root state back. The filter gains are computed for all
    frames first (the same expressions), the filters themselves in one loop on local variables."""
    r = sm.m.root
    n = t.size
    prev = np.empty(n)
    prev[0] = t[0] if sm._t_last is None else sm._t_last
    prev[1:] = t[:-1]
    # np.maximum(a, b) is a if a >= b else b, as Python's max(a, b) for finite values; likewise minimum.
    dt = np.maximum(t - prev, 0.0)
    # The gains of the wrist velocity's ~0.15 s low-pass, the heading's and the desk level's.
    gv, gh, gd = np.minimum(dt / _TAUS, 1.0).tolist()
    ks = (r.scale * dt).tolist()
    dtl, tl, wl, trl = dt.tolist(), t.tolist(), wrist.tolist(), tracked.tolist()
    hoff, fast = r.heading_offset, 0.3 * r.wrist_speed
    c, s = sm._cos_off, sm._sin_off
    lost, desk, heading = sm._lost_since, sm._desk, sm._heading
    x, y = sm._xy
    v0, v1, v2 = sm._vel
    h0, h1 = sm._hvel
    has_w = sm._wrist is not None
    w0, w1, w2 = sm._wrist if sm._wrist is not None else (0.0, 0.0, 0.0)
    first = 0 if has_w else n  # the first frame with a wrist (the lift is 0 before it)
    ox, oy, oh, ow, od = [x] * n, [y] * n, [heading] * n, [0.0] * n, [0.0] * n
    hypot, atan2, copysign, pi, two_pi, rate_max = (math.hypot, math.atan2, math.copysign, math.pi,
                                                     2.0 * math.pi, MAX_HEADING_RATE)
    for f in range(n):
        dt_ = dtl[f]
        if trl[f]:
            lost = None
            wx, wy, wz = wl[f]
            if has_w and dt_ > 0:
                a = gv[f]
                v0 += a * ((wx - w0) / dt_ - v0)
                v1 += a * ((wy - w1) / dt_ - v1)
                v2 += a * ((wz - w2) / dt_ - v2)
            elif not has_w:
                has_w, first = True, f
            w0, w1, w2 = wx, wy, wz
        elif has_w:
            if lost is None:
                lost = tl[f]
            if tl[f] - lost > DROPOUT_COAST_S:
                v0 = v1 = v2 = 0.0
            w0, w1, w2 = w0 + v0 * dt_, w1 + v1 * dt_, w2 + v2 * dt_  # coast
        else:
            continue
        k = ks[f]
        x += k * (c * v0 - s * v1)
        y += k * (s * v0 + c * v1)
        a = gh[f]
        h0 += a * (v0 - h0)
        h1 += a * (v1 - h1)
        if hypot(h0, h1) > fast:  # as step: the shorter way, at most MAX_HEADING_RATE
            turn = (atan2(h1, h0) + hoff - heading + pi) % two_pi - pi
            lim = rate_max * dt_
            heading += turn if -lim <= turn <= lim else copysign(lim, turn)
        if desk is None or w2 < desk:
            desk = w2
        else:
            desk += gd[f] * (w2 - desk)
        ox[f], oy[f], oh[f], ow[f], od[f] = x, y, heading, w2, desk
    sm._t_last, sm._lost_since, sm._desk, sm._heading = tl[-1], lost, desk, heading
    sm._xy = [x, y]
    sm._vel = [v0, v1, v2]
    sm._hvel = [h0, h1]
    sm._wrist = [w0, w1, w2] if has_w else None
    o = np.array((ox, oy, oh, ow, od))
    lift = r.lift_scale * np.maximum(o[3] - o[4] - sm._deadband, 0.0)
    lift[:first] = 0.0
    return o[:3], lift
