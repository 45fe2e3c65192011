"""Benchmark of physical playback: real-time factor, and cost against a bare ``mj_step`` loop.

The motion is the built-in walk, 20 s at 60 Hz, played physically (no render) with the assist ``auto``
(the default) and ``off``. The *bare loop* runs the same model over the same trajectory: for every
recorded frame it restores that frame's state (positions, velocities, targets, assist controls) and
then calls ``mujoco.mj_step`` once per physics step in a plain Python loop, timing only those calls,
with as many impact sub-steps (:mod:`simglove.sim.impact`) in each frame as the playback took, over
the same time. So
both sides integrate the same contacts and constraints; the ratio is what playback adds (preparation,
inverse dynamics, ticks, records), best of :data:`REPEATS` alternating runs of each side. Run
``python bench/bench_physics.py``; ``run()`` returns the rows.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import simglove  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from simglove.body import retarget_motion
from simglove.motion.gait import builtin_walk
from simglove.sim.assist import ASSIST_ACTUATORS, AssistConfig
from simglove.sim.impact import fine_solref
from simglove.sim.physical import physics_model, play_physical
from simglove.sim.record import Recording

DURATION_S = 20.0


def bare_loop_s(model: mujoco.MjModel, rec: Recording, nh: int) -> tuple[float, int]:
    """Seconds spent in a plain per-step ``mj_step`` loop over ``rec``'s trajectory, and the steps."""
    d = mujoco.MjData(model)
    dt = model.opt.timestep
    first = model.actuator(ASSIST_ACTUATORS[0]).id
    model.actuator_biasprm[first:first + 6, 2] = 0.0
    steps = np.rint(np.arange(rec.n_frames) / rec.fps / dt).astype(np.int64)
    tgt = rec.extras["target"]
    fine = rec.extras.get("fine_steps", np.zeros(rec.n_frames)).astype(np.int64)
    covered = rec.extras.get("fine_covered", np.zeros(rec.n_frames)).astype(np.int64)
    solref = model.geom_solref.copy()
    total = 0.0
    n_total = 0
    for j in range(rec.n_frames - 1):
        n = int(steps[j + 1] - steps[j])
        nf, nc = int(fine[j]), int(covered[j])  # the playback's impact sub-steps in this frame
        d.qpos[:] = rec.qpos[j]
        d.qvel[:] = rec.extras["qvel"][j]
        d.act[:nh] = tgt[j]
        d.ctrl[:nh] = (tgt[j + 1] - tgt[j]) / (n * dt)
        d.ctrl[first:first + 3] = rec.extras["assist_force"][j]
        k = max(1, round(nf / nc)) if nc else 1  # the frame's sub-step factor (its fine steps' mean)
        t0 = time.perf_counter()
        for _ in range(n - nc):
            mujoco.mj_step(model, d)
        if nf:
            model.opt.timestep, model.geom_solref[:] = nc * dt / nf, fine_solref(solref, dt, k)
            try:
                for _ in range(nf):
                    mujoco.mj_step(model, d)
            finally:
                model.opt.timestep, model.geom_solref[:] = dt, solref
        total += time.perf_counter() - t0
        n_total += n - nc + nf
    return total, n_total


#: Repeats of each side. The machines are shared and noisy, so two figures: the best of each side (the
#: cost without interference) and the median of the ratios of adjacent pairs (each playback run and the
#: bare loop right after it share the machine's state, so slow drift cancels within a pair).
REPEATS = 7


def run() -> list[dict]:
    h, ref = retarget_motion(builtin_walk(duration=DURATION_S))
    rows: list[dict] = []
    for assist in ("auto", "off"):
        model = physics_model(h, AssistConfig(mode=assist))
        walls, bares = [], []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            rec = play_physical(h, ref, assist=assist, stop_on_fall=False)
            walls.append(time.perf_counter() - t0)
            bares.append(bare_loop_s(model, rec, len(h.hinge_qpos))[0])
        wall, bare = min(walls), min(bares)
        paired = float(np.median(np.array(walls) / np.array(bares)))
        sim_s = (rec.n_frames - 1) / rec.fps
        rows += [
            {"name": f"physical playback, assist {assist}: real-time factor", "value": sim_s / wall,
             "unit": "x", "target": ">= 30"},
            {"name": f"physical playback, assist {assist}: cost / bare mj_step loop", "value": wall / bare,
             "unit": "x", "target": "<= 1.3"},
            {"name": f"  assist {assist}: the same, median of adjacent pairs' ratios", "value": paired,
             "unit": "x", "target": "<= 1.3"},
            {"name": "  bare mj_step loop on the same trajectory: real-time factor",
             "value": sim_s / bare, "unit": "x", "target": "-"},
        ]
    return rows


#: The acceptance set: (label, motion spec) played 20 s (CMU clips: their whole length, ~2.5 s).
SUITE = (
    ("walk", "probe:walk?duration=20"),
    ("walk fast (1.8 m/s, 130/min)", "builtin:walk?duration=20&speed=1.8&cadence=130"),
    ("walk slow (1.1 m/s, 100/min)", "builtin:walk?duration=20&speed=1.1&cadence=100"),
    ("turn (r = 3 m)", "probe:turn?duration=20"),
    ("zigzag", "probe:zigzag?duration=20"),
    ("hop", "probe:hop?duration=20"),
    ("run (2.2 m/s)", "probe:run?duration=20"),
)

#: (metric, column label) of the suite table.
SUITE_COLUMNS = (
    ("fell", "fell"), ("foot_skate_touch_mm_per_frame", "skate touch"),
    ("foot_skate_mm_per_frame", "skate 2cm"), ("penetration_max_mm", "pen mm"),
    ("flight_time_mean_ms", "flight ms"), ("tracking_rms_deg", "track deg"), ("mpjpe_mm", "MPJPE"),
    ("lean_in_turn_deg", "lean"), ("lean_expected_deg", "lean exp"),
    ("assist_active_share", "assist act"), ("assist_force_rms_mg", "F rms mg"),
    ("assist_force_peak_mg", "F pk mg"), ("assist_support_mean_mg", "Fz mean mg"),
    ("assist_torque_rms_nm", "T rms Nm"), ("assist_torque_peak_nm", "T pk Nm"),
    ("root_residual_rms_mg", "ID resid mg"), ("real_time_factor", "RTF"),
)


def suite(assist: str = "auto", mocap: str | None = None) -> list[tuple[str, dict, dict]]:
    """Play the acceptance set (and the shared CMU walks when ``mocap`` names their folder) kinematically
    and physically; returns ``(label, kinematic metrics, physical metrics)`` per motion."""
    from pathlib import Path

    from simglove.motion.probes import load_any
    from simglove.sim.compare import compare

    specs = list(SUITE)
    if mocap:
        specs += [(f"CMU {p.stem}", str(p)) for p in sorted(Path(mocap).glob("*.bvh"))]
    out = []
    for label, spec in specs:
        motion = load_any(spec)
        if label.startswith("CMU"):
            motion = motion.slice(1)  # frame 0 is a T-pose
        c = compare(motion, assist=assist)
        out.append((label, c.metrics["kinematic"], c.metrics["physical"]))
    return out


EDITED = ("walk", "zigzag", "hop", "run", "big-strides")


def edited_suite(assist: str = "auto", seconds: float = 20.0, *, ballistic: bool = False,
                 take_s: float = 1.0) -> list[tuple[str, dict, dict]]:
    """Issue 6's edited motions: the virtual hand mimics the built-in walk (capture), then performs each
    scenario of :data:`EDITED` (reproduction, foot-locked root); each plays kinematically and
    physically for ``seconds``. Returns ``(label, kinematic metrics, physical metrics)``. The takes are
    ``seconds + take_s`` long and edited for ``seconds + 0.5`` (the hop's figures move with the take
    length: compare on more than one); ``ballistic``: :func:`~simglove.pipeline.edit`'s option."""
    from simglove.metrics import motion_metrics, physical_metrics
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, edit, glove_take, prepare_base
    from simglove.sim.kinematic import play_kinematic
    from simglove.sim.physical import play_physical

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    cap = capture_stage(base, glove_take("virtual:mimic-walk", base=base))
    h = base.humanoid
    out = []
    for name in EDITED:
        e = edit(base, cap.mapping, glove_take(f"virtual:{name}", duration_s=seconds + take_s),
                 seconds=seconds + 0.5, ballistic=ballistic)
        mk = motion_metrics(play_kinematic(h, e.trajectory), h)
        mp = physical_metrics(play_physical(h, e.trajectory, assist=assist), e.trajectory, h)
        out.append((f"edited {name}", mk, mp))
    return out


def suite_table(rows: list[tuple[str, dict, dict]]) -> str:
    """Markdown table of :func:`suite`: a kinematic and a physical line per motion."""
    from simglove.sim.compare import _fmt

    head = "| motion | playback | " + " | ".join(c for _, c in SUITE_COLUMNS) + " |"
    lines = [head, "|---|---|" + "---|" * len(SUITE_COLUMNS)]
    for label, mk, mp in rows:
        for name, m in (("kinematic", mk), ("physical", mp)):
            cells = " | ".join(_fmt(m.get(k)) for k, _ in SUITE_COLUMNS)
            lines.append(f"| {label} | {name} | {cells} |")
    return "\n".join(lines)


def _options(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--suite", action="store_true",
                      help="the figures table of the acceptance set (and --mocap's clips)")
    what.add_argument("--edited", action="store_true", help="the figures table of the glove-edited motions")
    p.add_argument("--mocap", metavar="DIR", help="--suite: also the shared CMU walks in this folder")
    p.add_argument("--ballistic", action="store_true", help="--edited: the foot lock's ballistic flights")
    p.add_argument("--seconds", type=float, default=20.0, metavar="S", help="--edited: play S s (default 20)")
    p.add_argument("--take", type=float, default=1.0, metavar="S",
                   help="--edited: takes this much longer than played (s, default 1)")


if __name__ == "__main__":
    from _cli import parse_args

    a = parse_args(__doc__, None, _options)
    if a.suite:
        print(suite_table(suite(mocap=a.mocap)))
    elif a.edited:
        print(suite_table(edited_suite(seconds=a.seconds, take_s=a.take, ballistic=a.ballistic)))
    else:
        for row in run():
            print(f"{row['name']:<62} {row['value']:8.2f} {row['unit']:<3} (target {row['target']})")
