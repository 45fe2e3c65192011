"""``simglove regress``: every scenario through the whole pipeline, checked against documented thresholds.

Thresholds are a table (:data:`THRESHOLDS`): (metric path, comparison, value, why). A run collects the
figures per scenario and seed, compares, and reports every crossing; the command exits 1 if any.
"""

from __future__ import annotations

import functools
import operator
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from simglove.mapping.sync import SYNC_SCORE_MIN
from simglove.metrics import playback_metrics

SCENARIOS = ("walk", "big-strides", "run", "hop", "zigzag", "turn")


@dataclass(frozen=True)
class Threshold:
    """``metric`` (a key of the per-run figures) must satisfy ``op value`` on ``scenarios``."""

    metric: str
    op: str
    value: float
    why: str
    scenarios: tuple[str, ...] = SCENARIOS


_OPS = {"<=": operator.le, ">=": operator.ge, "==": operator.eq}

THRESHOLDS: tuple[Threshold, ...] = (
    Threshold("sync_score_min", ">=", SYNC_SCORE_MIN, "the capture found the mimic's cycles"),
    Threshold("identity_hip_rms_deg", "<=", 7.0, "the capture take maps back onto the base (hips)"),
    Threshold("identity_knee_rms_deg", "<=", 12.0, "the capture take maps back onto the base (knees)"),
    Threshold("hip_rom_ratio_min", ">=", 1.2, "big moves of the hand give big moves of the body",
              ("big-strides", "hop")),
    # A frame's budget at 60 Hz (the mapper's p99 is 0.15-0.45 ms on a quiet 2-core machine, a few ms
    # on a loaded one; 2 ms failed on a busy CI box without any change to the mapper).
    Threshold("mapper_p99_us", "<=", 1e6 / 60.0, "the streaming mapper keeps up with a 60 Hz glove"),
    # Physical playback guards today's level, not the goal: with the assist on auto the edited motions
    # stay up 1.5-4 s before the assist is carrying the body (issues 6 and 7 track the goal).
    Threshold("physical_upright_s", ">=", 1.0, "the physical playback stays up a while (assist auto)"),
    Threshold("physical_penetration_max_mm", "<=", 10.0, "contact holds the feet above the floor"),
)


@functools.lru_cache(maxsize=4)
def _captured(seed: int) -> tuple[Any, Any, dict[str, float]]:
    """The base walk and its capture with the virtual hand's mimic take of ``seed`` (once per seed)."""
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, edit, glove_take, identity_rms, prepare_base

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    mimic = glove_take("virtual:mimic-walk", base=base, seed=seed)
    cap = capture_stage(base, mimic)
    return base, cap, identity_rms(base, cap, edit(base, cap.mapping, mimic).performance, mimic)


def _one(scenario: str, seed: int, *, seconds: float | None, physics: bool) -> dict[str, Any]:
    from simglove.pipeline import edit, glove_take

    base, cap, ident = _captured(seed)
    take = glove_take(f"virtual:{scenario}", seed=seed, duration_s=seconds)
    ed = edit(base, cap.mapping, take, block=None)  # per-frame latency, as live
    P = ed.performance.poses
    from simglove.canonical import JOINT_NAMES

    def rom(y: np.ndarray) -> float:
        return float(np.percentile(y, 98) - np.percentile(y, 2))

    hips = [rom(P[:, 7 + JOINT_NAMES.index(j)]) / rom(base.signals.angle(j))
            for j in ("left_hip_flex", "right_hip_flex")]
    out: dict[str, Any] = {
        "scenario": scenario, "seed": seed,
        "sync_score_min": min(r["score"] for r in cap.mapping.sync.values()),
        "identity_hip_rms_deg": max(ident["left_hip_flex"], ident["right_hip_flex"]),
        "identity_knee_rms_deg": max(ident["left_knee"], ident["right_knee"]),
        "hip_rom_ratio_min": min(hips),
        "mapper_p99_us": float(np.percentile(ed.performance.latency_s, 99) * 1e6),
    }
    if physics:
        from simglove.sim.physical import play_physical

        rec = play_physical(base.humanoid, ed.trajectory, assist="auto")
        m = playback_metrics(rec, base.humanoid.hinge_qpos)
        fallen = rec.extras.get("fallen")
        fell = fallen is not None and bool(np.any(fallen))
        out["physical_fell"] = float(fell)
        out["physical_upright_s"] = (float(np.argmax(fallen > 0)) / rec.fps if fell else
                                     float((rec.n_frames - 1) / rec.fps))
        out["physical_penetration_max_mm"] = m["penetration_max_mm"]
        out["physical_foot_skate_mm_per_frame"] = m["foot_skate_mm_per_frame"]
    return out


def run_regression(
    seeds: int = 1, *, scenarios: tuple[str, ...] = SCENARIOS, seconds: float | None = None,
    physics: bool = True, progress: bool = True,
) -> tuple[list[dict[str, Any]], list[str]]:
    """Run ``scenarios`` × ``seeds``; returns the figures and the violations (human-readable)."""
    from tqdm import tqdm

    runs, bad = [], []
    jobs = [(s, k) for k in range(seeds) for s in scenarios]
    for scenario, seed in tqdm(jobs, desc="regress", disable=not progress, leave=False):
        t0 = time.perf_counter()
        r = _one(scenario, seed, seconds=seconds, physics=physics)
        r["wall_s"] = time.perf_counter() - t0
        runs.append(r)
        for th in THRESHOLDS:
            if scenario in th.scenarios and th.metric in r and not _OPS[th.op](r[th.metric], th.value):
                bad.append(f"{scenario} seed {seed}: {th.metric} = {r[th.metric]:.3g}, needs {th.op} "
                           f"{th.value:g} ({th.why})")
    return runs, bad
