"""Benchmark of the virtual hand: seconds to synthesise a 30 s ``walk`` take (target <= 3 s).

The whole pipeline is timed: scenario load, gait plan and IK, 15,000 MuJoCo steps (2 ms), bend and
tracker synthesis, 1,800 P5 reports through the encoder and the real decoder, the GloveTake. The
figure is the best of a few runs; the rows also break the time down. Run
``python bench/bench_hand.py``; ``run()`` returns the rows ``{"name", "value", "unit", "target"}``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _timing import best_of

from simglove.hand import synthesize_take
from simglove.hand.model import load_hand_model
from simglove.hand.performer import perform
from simglove.hand.scenario import load_scenario

DURATION_S = 30.0
REPEATS = 3


def run() -> list[dict]:
    synthesize_take("walk", duration_s=2.0)  # warm imports and caches
    total = best_of(lambda: synthesize_take("walk", duration_s=DURATION_S))
    hm = load_hand_model()
    sc = load_scenario("walk")
    physics = best_of(lambda: perform(hm, sc, np.random.default_rng(0), duration_s=DURATION_S))
    return [
        {"name": "hand: synthesise a 30 s walk take (all stages)", "value": round(total, 3),
         "unit": "s", "target": "<= 3"},
        {"name": "hand: of which plan + MuJoCo physics", "value": round(physics, 3), "unit": "s",
         "target": "-"},
        {"name": "hand: of which sensors + P5 encode/decode", "value": round(total - physics, 3),
         "unit": "s", "target": "-"},
    ]


if __name__ == "__main__":
    from _cli import parse_args

    parse_args(__doc__)
    for row in run():
        print(f"{row['name']:<50} {row['value']:>8} {row['unit']}  (target {row['target']})")
