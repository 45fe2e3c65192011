"""Mapping benchmarks: the whole capture fit of a 30 s take, and the streaming mapper per frame."""

from __future__ import annotations

import time

import numpy as np


def run() -> list[dict]:
    from simglove.mapping.capture import capture
    from simglove.mapping.perform import StreamingMapper
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import glove_take, prepare_base

    base = prepare_base(builtin_walk(duration=30.0))
    take = glove_take("virtual:mimic-walk", base=base)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        cap = capture(base.signals, take)
        best = min(best, time.perf_counter() - t0)
    sm = StreamingMapper(cap.mapping)
    t, flex, wp, tr = take.t, take.flex, take.wrist_pos, take.tracked
    lat = np.empty(take.n_frames)
    clock = time.perf_counter_ns
    t_all = clock()
    for k in range(take.n_frames):
        t0 = clock()
        sm.step(float(t[k]), flex[k], wp[k], bool(tr[k]))
        lat[k] = clock() - t0
    amort = (clock() - t_all) / take.n_frames / 1000.0
    return [
        {"name": "capture fit, 30 s take", "value": best * 1000.0, "unit": "ms", "target": "<= 100"},
        {"name": "streaming mapper, amortised", "value": amort, "unit": "us/frame", "target": "<= 10"},
        {"name": "streaming mapper, p50", "value": float(np.percentile(lat, 50)) / 1000, "unit": "us",
         "target": ""},
        {"name": "streaming mapper, p99", "value": float(np.percentile(lat, 99)) / 1000, "unit": "us",
         "target": ""},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
