"""A whole take through the streaming mapper: :func:`perform_take` and its :class:`Performance`."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.errors import MappingError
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
    """

    t: F
    poses: F
    phase: F
    latency_s: F
    lift: F


#: Frames per :meth:`StreamingMapper.step_block` call in :func:`perform_take` (4 s at 60 Hz; larger
#: blocks share the per-call cost over more frames: ~12 µs a frame in blocks of 60, 7 in 240).
PERFORM_BLOCK = 240


def perform_take(mapping: Mapping, take: GloveTake, *, seconds: float | None = None,
                 block: int | None = PERFORM_BLOCK) -> Performance:
    """Run a whole take (or its first ``seconds``) through a :class:`StreamingMapper`.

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
        n = int(np.searchsorted(take.t, take.t[0] + seconds, side="right"))
    if n < 2:
        raise MappingError("perform: the take has fewer than 2 frames")
    sm = StreamingMapper(mapping, rate_hz=take.rate_hz)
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
    return Performance(moment - t[0], poses, phase, lat, lift)
