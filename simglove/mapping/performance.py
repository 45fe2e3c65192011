"""A whole take through the streaming mapper: :func:`perform_take` and its :class:`Performance`."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.errors import MappingError, is_number
from simglove.glove.take import GloveTake
from simglove.mapping.model import Mapping
from simglove.mapping.perform import POSE_SIZE, StreamingMapper

F = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Performance:
    """A take mapped to poses.

    Attributes:
        t: ``(T,)`` times the poses are for, s from the take's start: the time of the frame the
            mapper's delay reaches back to (:attr:`StreamingMapper.t_pose`; on a take with gaps or
            jitter that is not the frame's own time minus :attr:`StreamingMapper.delay_s`).
        poses: ``(T, POSE_SIZE)`` (layout in the module doc).
        phase: ``(T,)`` base-cycle phase used, in [0, 1].
        latency_s: ``(T,)`` compute time of each frame, s (glove frame in → pose out); amortised over
            each block when :func:`perform_take` mapped in blocks (see there).
        lift: ``(T,)`` how far the wrist raised the root, m (a hop's flight).
        rate_hz: the frame rate the take was mapped at (its ``rate_hz``, or its frames' own where the
            part performed, or the take with its pauses closed, no longer fits that).
    """

    t: F
    poses: F
    phase: F
    latency_s: F
    lift: F
    rate_hz: float


#: Frames per :meth:`StreamingMapper.step_block` call in :func:`perform_take` (4 s at 60 Hz; larger
#: blocks share the per-call cost over more frames: ~12 µs a frame in blocks of 60, 7 in 240).
PERFORM_BLOCK = 240


#: The wrist must first move this many seconds' worth of the capture's wrist speed from where it is
#: first tracked before that travel's direction sets a whole take's start heading (about one gait
#: cycle: the hand's within-step sway cancels over it).
START_TRAVEL_S = 1.0

#: The longest pause (s) between a take's frames that :func:`perform_take` maps as it is: a longer one (a
#: glove that stopped sending and came back) is closed to one frame interval, with a warning, as the live
#: path bridges at most 0.1 s of physics per frame; mapped across, it would be filled with invented
#: motion.
MAX_GAP_S = 1.0


def start_heading(mapping: Mapping, take: GloveTake, n: int | None = None) -> float | None:
    """The heading (rad, in (-π, π]) a whole take's performance starts facing: the direction of the
    wrist's first travel (from its first tracked position to the first tracked frame
    :data:`START_TRAVEL_S` × the capture's wrist speed away from it, among the first ``n`` frames)
    plus the mapping's heading offset, where the mapper's heading would settle; ``None`` where the
    wrist never travels that far, or the capture's wrist did not travel."""
    r = mapping.root
    wp = np.asarray(take.wrist_pos)[:n, :2]
    wp = wp[np.asarray(take.tracked)[:n]]
    if wp.shape[0] < 2 or not r.wrist_speed > 0:
        return None
    d = wp - wp[0]
    far = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) >= START_TRAVEL_S * r.wrist_speed)
    if far.size == 0:
        return None
    dx, dy = d[far[0]]
    h = float(np.arctan2(dy, dx)) + r.heading_offset
    return float(np.pi - (np.pi - h) % (2.0 * np.pi))


def perform_take(mapping: Mapping, take: GloveTake, *, seconds: float | None = None,
                 block: int | None = PERFORM_BLOCK, heading: float | None = None) -> Performance:
    """Run a whole take (or its first ``seconds``) through a :class:`StreamingMapper`.

    ``heading``: the yaw (rad) the performance starts facing; ``None``: :func:`start_heading`, the
    direction the wrist first travels in, its heading filter primed to hold it (a take that sets off
    sideways would otherwise start with the body spinning round to it at up to
    :data:`~simglove.mapping.perform.MAX_HEADING_RATE`); 0 where the wrist never travels. The live
    mapper cannot see ahead and starts at 0, as ``heading=0.0`` does here.

    ``block``: frames mapped per :meth:`StreamingMapper.step_block` call, which gives the same poses as
    frame by frame, several times faster; ``latency_s`` is then each block's compute time shared evenly
    by its frames, an amortised cost and not a live latency. ``block=None`` (or 1) maps frame by frame
    with :meth:`StreamingMapper.step`, as live input would, and ``latency_s`` is each frame's own
    compute time: that is how to measure the live path's per-frame latency (p50, p99).
    """
    if block is not None and (isinstance(block, bool) or not isinstance(block, (int, np.integer))
                              or block < 1):
        raise MappingError(f"perform: block must be a positive number of frames or None, got {block!r}")
    n = take.n_frames
    if seconds is not None:
        if not is_number(seconds) or seconds <= 0:
            raise MappingError(f"perform: seconds must be a positive number of seconds, got {seconds!r}")
        n = int(np.searchsorted(take.t, take.t[0] + seconds, side="right"))
    if n < 2:
        raise MappingError(f"perform: the take has fewer than 2 frames"
                           f"{'' if seconds is None else f' in its first {seconds:g} s'}")
    take, pauses = take.head(n).without_pauses(MAX_GAP_S)
    if pauses:  # as the live path does: the glove's silence is not a stretch of motion to invent
        where = ", ".join(f"{length:.3g} s at t = {t:.2f} s" for t, length in pauses[:3])
        more = f" and {len(pauses) - 3} more" if len(pauses) > 3 else ""
        warnings.warn(f"the take pauses ({where}{more}: the glove sent nothing for over {MAX_GAP_S:g} s); "
                      f"the performance joins the frames either side of each pause", stacklevel=2)
    sm = StreamingMapper(mapping, rate_hz=take.rate_hz)
    if heading is None:
        first = start_heading(mapping, take, n)
        sm.reset(heading=0.0 if first is None else first, travelling=first is not None)
    elif not is_number(heading):
        raise MappingError(f"perform: heading must be a finite yaw in radians or None, got {heading!r}")
    else:
        sm.reset(heading=float(heading))
    poses = np.empty((n, POSE_SIZE))
    phase = np.empty(n)
    lat = np.empty(n)
    lift = np.empty(n)
    moment = np.empty(n)
    t, flex, wp, tr = (np.asarray(a) for a in (take.t, take.flex, take.wrist_pos, take.tracked))
    clock = time.perf_counter
    if block is None or block == 1:
        for k in range(n):
            t0 = clock()
            poses[k] = sm.step(float(t[k]), flex[k], wp[k], bool(tr[k]))
            lat[k] = clock() - t0
            phase[k] = sm.phase
            lift[k] = sm.lift
            moment[k] = sm.t_pose
    else:
        for a in range(0, n, block):
            b = min(n, a + int(block))
            t0 = clock()
            out = sm.step_block(t[a:b], flex[a:b], wp[a:b], tr[a:b])
            lat[a:b] = (clock() - t0) / (b - a)
            poses[a:b], phase[a:b], lift[a:b], moment[a:b] = out.poses, out.phase, out.lift, out.t
    return Performance(moment - t[0], poses, phase, lat, lift, take.rate_hz)
