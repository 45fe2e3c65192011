"""Glove benchmarks: P5 decode (stateless and full, per report and batched) and encode.

``run()`` returns rows ``{"name", "value", "unit", "target"}``; run as a script to print them.
"""

from __future__ import annotations

import math
import time

import numpy as np

from simglove.glove.p5_batch import unpack_reports
from simglove.glove.p5_codec import P5Decoder, decode_report, decode_reports, encode_report
from simglove.motion.rotations import axis_angle_quat

N = 3000


def _reports(n: int = N, seed: int = 0) -> list[bytes]:
    """Random frames in the working volume (|x|,|y|,|z| <= 0.15 m, <= 40 deg), LEDs hidden."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        ax = rng.normal(size=3)
        q = axis_angle_quat(ax / np.linalg.norm(ax), math.radians(40.0) * rng.uniform())
        hidden = rng.choice(8, int(rng.integers(0, 4)), replace=False)
        out.append(encode_report(rng.integers(0, 64, 5), rng.uniform(-0.15, 0.15, 3), q, i % 8,
                                 hidden_leds=hidden))
    return out


def _rate(fn, n: int, repeat: int = 3) -> float:  # type: ignore[no-untyped-def]
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n / best


def run() -> list[dict]:
    reps = _reports()
    arr = np.frombuffer(b"".join(reps), dtype=np.uint8).reshape(-1, 24)
    t = np.arange(len(reps)) / 60.0
    rng = np.random.default_rng(1)
    frames = [(rng.integers(0, 64, 5), rng.uniform(-0.15, 0.15, 3),
               axis_angle_quat(np.array([0.0, 0.0, 1.0]), rng.uniform(-0.5, 0.5)))
              for _ in range(1000)]

    def full() -> None:
        d = P5Decoder()
        for r, ti in zip(reps, t, strict=True):
            d.decode(r, ti)

    rows = [
        ("p5 decode_report (stateless unpack)", _rate(lambda: [decode_report(r) for r in reps],
                                                      len(reps)), 100_000),
        ("p5 unpack_reports batch (stateless)", _rate(lambda: unpack_reports(arr), len(reps)),
         100_000),
        ("p5 P5Decoder.decode (full, with pose)", _rate(full, len(reps)), 10_000),
        ("p5 decode_reports batch (full, with pose)",
         _rate(lambda: decode_reports(arr, t), len(reps)), 20_000),
        ("p5 encode_report", _rate(lambda: [encode_report(*f) for f in frames], len(frames)),
         2_000),
    ]
    return [{"name": n, "value": round(v), "unit": "reports/s", "target": f">= {tg}"}
            for n, v, tg in rows]


if __name__ == "__main__":
    from _cli import parse_args

    parse_args(__doc__)
    for row in run():
        print(f"{row['name']:<45} {row['value']:>10,} {row['unit']}  (target {row['target']})")
