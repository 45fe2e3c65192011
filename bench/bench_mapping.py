"""Mapping benchmarks: the whole capture fit of a 30 s take, and the streaming mapper on it, frame by
frame (the live path: amortised, p50, p99) and in blocks: of PERFORM_BLOCK frames (how perform_take
and edit map whole takes) and of 60 (a one-second buffer of a live glove)."""

from __future__ import annotations

import time

import numpy as np
from _timing import best_of

BLOCK = 60


def run() -> list[dict]:
    from dataclasses import replace

    from simglove.mapping.capture import capture
    from simglove.mapping.model import Mapping
    from simglove.mapping.perform import StreamingMapper
    from simglove.mapping.performance import PERFORM_BLOCK
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import glove_take, prepare_base

    base = prepare_base(builtin_walk(duration=30.0))
    take = glove_take("virtual:mimic-walk", base=base)
    fit_s = best_of(lambda: capture(base.signals, take), repeat=5)
    mapping = capture(base.signals, take).mapping
    t, flex, wp, tr = take.t, take.flex, take.wrist_pos, take.tracked
    n = take.n_frames

    sm = StreamingMapper(mapping)
    lat = np.empty(n)
    clock = time.perf_counter_ns
    t_all = clock()
    for k in range(n):
        t0 = clock()
        sm.step(float(t[k]), flex[k], wp[k], bool(tr[k]))
        lat[k] = clock() - t0
    step_us = (clock() - t_all) / n / 1000.0

    def blocks(size: int, m: Mapping = mapping) -> float:
        def go() -> None:
            bm = StreamingMapper(m)
            for a in range(0, n, size):
                bm.step_block(t[a:a + size], flex[a:a + size], wp[a:a + size], tr[a:a + size])
        return best_of(go) / n * 1e6

    block_us, take_us = blocks(BLOCK), blocks(PERFORM_BLOCK)
    plain_us = blocks(PERFORM_BLOCK, replace(mapping, data_residual=None))  # curves, phase residuals only
    return [
        {"name": "capture fit, 30 s take", "value": fit_s * 1000.0, "unit": "ms", "target": "<= 100"},
        {"name": "streaming mapper, per-frame step", "value": step_us, "unit": "us/frame", "target": ""},
        {"name": "streaming mapper, per-frame step, p50", "value": float(np.percentile(lat, 50)) / 1000,
         "unit": "us", "target": ""},
        {"name": "streaming mapper, per-frame step, p99", "value": float(np.percentile(lat, 99)) / 1000,
         "unit": "us", "target": ""},
        {"name": f"streaming mapper, perform_take (blocks of {PERFORM_BLOCK})", "value": take_us,
         "unit": "us/frame", "target": "<= 10"},
        {"name": f"streaming mapper, blocks of {PERFORM_BLOCK}, without the data residual", "value": plain_us,
         "unit": "us/frame", "target": ""},
        {"name": "streaming mapper, with / without the data residual", "value": take_us / plain_us,
         "unit": "x", "target": ""},
        {"name": f"streaming mapper, blocks of {BLOCK}", "value": block_us, "unit": "us/frame",
         "target": ""},
        {"name": f"streaming mapper, step / blocks of {BLOCK}", "value": step_us / block_us, "unit": "x",
         "target": ""},
    ]


if __name__ == "__main__":
    from _cli import parse_args

    parse_args(__doc__)
    for row in run():
        print(row)
