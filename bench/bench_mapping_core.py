"""Benchmark of the mapping core: the capture fit of a 30 s take, curve and PhaseTracker speed.

A synthetic take: two fingers at 60 Hz (6-bit quantised, ~1 count noise, a drifting 0.1-0.2 s
reaction delay, two twitches each) mimicking a 1.1 s gait cycle whose six joints (hips, knees,
shoulders; asymmetric knee profile) are sampled at 120 Hz. The capture fit smooths all 8 signals,
finds their extrema, syncs each of the 6 (finger, joint) pairs and fits 12 curves (6 pairs x
rising/falling). Run ``python bench/bench_mapping_core.py``; ``run()`` returns the rows.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from collections.abc import Callable

import numpy as np
from _timing import best_of

from simglove.canonical import joint
from simglove.mapping.curves import fit_mapping_curve, rescale_curve
from simglove.mapping.extrema import find_extrema
from simglove.mapping.online import PhaseTracker
from simglove.mapping.signal import smooth_signal
from simglove.mapping.sync import sync_extrema
from simglove.mapping.topology import Topology

PERIOD = 1.1


def _joint_curve(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """Joint angle (rad) over time (s) for a walk; the right side lags half a cycle."""
    shift = 0.5 * PERIOD if name.startswith("right") != ("shoulder" in name) else 0.0

    def f(t: np.ndarray) -> np.ndarray:
        ph = 2 * np.pi * (t - shift) / PERIOD
        if "knee" in name:
            return 0.55 + 0.45 * np.sin(ph) + 0.2 * np.sin(2 * ph + 0.8)
        if "hip" in name:
            return 0.2 + 0.4 * np.sin(ph + 0.3) + 0.05 * np.sin(2 * ph)
        return 0.05 + 0.3 * np.sin(ph + 0.2)

    return f


def synthetic_take(seed: int = 0, duration: float = 30.0) -> dict[str, tuple[np.ndarray, ...]]:
    """``{name: (t, values)}`` for the 2 fingers (flex) and the 6 default-topology joints (rad)."""
    rng = np.random.default_rng(seed)
    out: dict[str, tuple[np.ndarray, ...]] = {}
    tj = np.arange(int(duration * 120)) / 120.0
    for j in Topology.default().joints:
        out[j] = (tj, _joint_curve(j)(tj))
    for finger, shift in (("index", 0.0), ("middle", 0.5 * PERIOD)):
        tf = np.sort(np.arange(int(duration * 60)) / 60.0 + rng.normal(0, 5e-4, int(duration * 60)))
        lag = 0.15 + 0.04 * np.sin(2 * np.pi * tf / 13.0 + shift)
        x = 0.45 + 0.3 * np.sin(2 * np.pi * (tf - lag - shift) / PERIOD)
        for tw in rng.uniform(2, duration - 2, 2):
            x += 0.12 * np.exp(-0.5 * ((tf - tw) / 0.04) ** 2)
        x = np.clip(np.round((x + rng.uniform(-1, 1, tf.size) / 63) * 63) / 63, 0, 1)
        out[finger] = (tf, x)
    return out


def capture_fit(take: dict[str, tuple[np.ndarray, ...]]) -> list:
    """The whole capture-stage fit; returns the 12 curves."""
    topo = Topology.default()
    sm = {k: smooth_signal(*v) for k, v in take.items()}
    ex = {k: find_extrema(v.t, v.x_smooth, period=v.period) for k, v in sm.items()}
    curves = []
    for finger, jname in topo:
        sy = sync_extrema(ex[finger], ex[jname], period=sm[jname].period)
        tf, xf = take[finger]
        for d in ("rising", "falling"):
            m = sy.mask(tf, d)  # finger samples in clean half-cycles; joint angle at warped times
            curves.append(fit_mapping_curve(xf[m], sm[jname](sy.warp(tf[m])), direction=d,
                                            y_limits=joint(jname).range))
    return curves


def run() -> list[dict]:
    take = synthetic_take()
    fit_s = best_of(lambda: capture_fit(take), 5)
    curve = capture_fit(take)[2]
    n = 100_000
    xs = np.random.default_rng(1).uniform(0.1, 0.9, n).tolist()

    def eval_loop(f: Callable[[float], float]) -> None:
        for x in xs:
            f(x)

    base_loop = best_of(lambda: eval_loop(float), 3)  # loop overhead with a trivial call
    curve_us = (best_of(lambda: eval_loop(curve), 3) - base_loop) / n * 1e6
    resc = rescale_curve(curve, curve.domain[0] - 0.05, curve.domain[1] + 0.1,
                         hard_limits=curve.limits)
    resc_us = (best_of(lambda: eval_loop(resc), 3) - base_loop) / n * 1e6
    tf, xf = take["index"]
    pairs = list(zip(xf.tolist(), tf.tolist(), strict=True)) * 10

    def track() -> None:
        pt = PhaseTracker()
        for x, t in pairs:
            pt.update(x, t)

    pt_us = best_of(track, 3) / len(pairs) * 1e6
    return [
        {"name": "capture fit, 30 s take (8 signals, 6 syncs, 12 curves)", "value": fit_s * 1e3,
         "unit": "ms", "target": 100.0},
        {"name": "MappingCurve scalar call", "value": curve_us, "unit": "us", "target": 5.0},
        {"name": "RescaledCurve (Eq. 1) scalar call", "value": resc_us, "unit": "us",
         "target": 5.0},
        {"name": "PhaseTracker.update", "value": pt_us, "unit": "us", "target": 5.0},
    ]


if __name__ == "__main__":
    from _cli import parse_args

    parse_args(__doc__)
    for row in run():
        print(f"{row['name']:<56} {row['value']:8.2f} {row['unit']:<3} (<= {row['target']:g})")
