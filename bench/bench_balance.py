"""Balance layer (issue 7): cost, and the figures of the motions played with the assist off.

``python bench/bench_balance.py`` prints the benchmark rows (``run()``: real-time factor of physical
playback with the balance layer, and its cost against a bare ``mj_step`` loop over the same trajectory,
as ``bench/bench_physics.py`` measures it; for the sampling controller also the same with its rollouts on
the played step, and the speed-up of its default longer step against that baseline); ``--figures`` the
motion table (fell / fall time, skate, hip and knee tracking RMS against the mapped targets, lean ratio,
assist RMS, RTF, flight phases and their mean length); ``--seeds N`` the seed-robustness fall rate (walk,
zigzag, turn, cadence and stride varied ±30 %; ``--first K``: seeds from K on; ``--jobs J``: J at once,
in worker processes; a line per seed as it finishes, then the figures); ``--push`` the 200 N, 0.2
s pelvis push mid-walk. ``--grid``: the figures of the five-motion grid only (:data:`GRID`); ``--starts
0,5,10,15``: each motion also started that many frames in (the fall time depends on the start phase; the
grid's mean is over all starts); ``--only "label;label"``: those motions only (e.g. ``--only "built-in
walk" --starts 0,3,5,...``); ``--takes 20,20.5,21,22``: the edited motions from takes of those lengths
(s), a row each (the edited starts depend on the take: ``docs/physics.md``, *The edited starts*);
``--mode wrench`` / ``--set k=v,...`` pick the controller and its :class:`BalanceConfig` fields.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

import simglove  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from simglove.body import retarget_motion
from simglove.errors import SimgloveError
from simglove.motion.gait import builtin_walk
from simglove.sim.assist import ASSIST_MODES, AssistConfig
from simglove.sim.balance import BalanceConfig
from simglove.sim.balance_config import BALANCE_MODES
from simglove.sim.physical import physics_model, play_physical
from simglove.sim.sampling import SamplingConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cli import parse_args
from bench_physics import bare_loop_s

DURATION_S = 20.0
MOCAP = Path("/work/shared/mocap")


def run(balance: bool | BalanceConfig | SamplingConfig | None = None) -> list[dict]:
    """The benchmark rows: the per-tick balance layer (``wrench``) on the 20 s built-in walk and the
    predictive-sampling controller on its first :data:`SAMPLING_BENCH_S` s, each against a bare
    ``mj_step`` loop over the same trajectory (one mode only when ``balance`` is given); for the
    sampling controller also its baseline with rollouts on the played step (``plan_step=1``), and the
    speed-up against it."""
    rows: list[dict] = []
    for label, cfg, duration in (("balance on", True, DURATION_S),
                                 ("sampling", SamplingConfig(), SAMPLING_BENCH_S)):
        if balance is not None and isinstance(cfg, SamplingConfig) != isinstance(balance, SamplingConfig):
            continue  # the other controller
        rows += _cost_rows(label, balance if balance is not None else cfg, duration)
    if balance is None or isinstance(balance, SamplingConfig):
        # The baseline of the rollouts' longer step, in the same run: rollouts on the played step.
        cfg = dataclasses.replace(balance or SamplingConfig(), plan_step=1)
        rtf = rows[-2]["value"]  # the sampling controller's real-time factor, as configured
        base = _cost_rows("sampling, rollouts on the played step", cfg, SAMPLING_BENCH_S)
        rows += base
        rows.append({"name": "sampling: speed-up of the rollouts' step (plan_step "
                             f"{(balance or SamplingConfig()).plan_step} against 1)",
                     "value": rtf / base[0]["value"], "unit": "x", "target": "-"})
    return rows


#: Length (s) of the sampling controller's benchmark clip (it runs near real time, not at 30×).
SAMPLING_BENCH_S = 6.0


def _cost_rows(label: str, balance: bool | BalanceConfig | SamplingConfig, duration: float) -> list[dict]:
    h, ref = retarget_motion(builtin_walk(duration=duration))
    t0 = time.perf_counter()
    rec = play_physical(h, ref, assist="off", balance=balance, stop_on_fall=False)
    wall = time.perf_counter() - t0
    sim_s = (rec.n_frames - 1) / rec.fps
    model = physics_model(h, AssistConfig(mode="off"), balance=True,  # the played friction cone
                          coulomb=True if isinstance(balance, SamplingConfig) else None)
    bare = min(bare_loop_s(model, rec, len(h.hinge_qpos))[0]
               for _ in range(2))
    return [
        {"name": f"physical playback, {label}, assist off: real-time factor", "value": sim_s / wall,
         "unit": "x", "target": ">= 30"},
        {"name": f"physical playback, {label}, assist off: cost / bare mj_step loop",
         "value": wall / bare, "unit": "x", "target": "<= 1.3"},
    ]


#: The virtual hand's takes are this much longer than ``duration`` and edited for half of it more (as
#: ``bench/bench_physics.py --edited``): the edited motions play ``duration`` s, not their scenario's
#: own length (12 s walk, 16 s zigzag).
TAKE_EXTRA_S = 1.0


def motions(duration: float = DURATION_S, takes: tuple[float, ...] | None = None,
            only: tuple[str, ...] | None = None):
    """``(label, humanoid, trajectory)`` of the acceptance motions; the edited ones from takes of
    ``duration`` + :data:`TAKE_EXTRA_S` s, or one of each of ``takes`` (s; labelled ``"edited walk
    (virtual hand) [21 s take]"``), each edited for its length less half :data:`TAKE_EXTRA_S`;
    ``only``: just the motions it picks (:func:`selected`), the others not built."""
    from simglove.motion.bvh import read_bvh
    from simglove.motion.probes import load_any
    from simglove.pipeline import capture_stage, edit, glove_take, loop_trajectory, prepare_base

    out = []
    base = prepare_base(builtin_walk(duration=duration))
    if selected("built-in walk", only):
        out.append(("built-in walk", base.humanoid, base.trajectory))
    cap = None
    for sc in ("walk", "zigzag", "turn", "hop", "run"):
        for length in takes or (duration + TAKE_EXTRA_S,):
            label = take_label(f"edited {sc} (virtual hand)", None if takes is None else length)
            if not selected(label, only):
                continue
            cap = cap or capture_stage(base, glove_take("virtual:mimic-walk", base=base))
            take = glove_take(f"virtual:{sc}", duration_s=length)
            ed = edit(base, cap.mapping, take, seconds=length - 0.5 * TAKE_EXTRA_S, runs=None)  # runs rebuilt
            out.append((label, base.humanoid, ed.trajectory))
    for p in sorted(MOCAP.glob("*.bvh")):
        plain, looped = f"CMU {p.stem}", f"CMU {p.stem} looped"
        if not (selected(plain, only) or selected(looped, only)):
            continue
        b = prepare_base(read_bvh(p).motion.slice(1))
        if selected(plain, only):
            out.append((plain, b.humanoid, b.trajectory))
        if selected(looped, only):
            out.append((looped, b.humanoid, loop_trajectory(b.humanoid, b.trajectory, duration)))
    for name in ("turn", "zigzag", "hop", "run"):
        if selected(f"probe {name}", only):
            h, ref = retarget_motion(load_any(f"probe:{name}?duration={duration:g}"))
            out.append((f"probe {name}", h, ref))
    return out


def take_label(label: str, length: float | None) -> str:
    """A motion's label, with its take's length (s) where one was asked for (``--takes``)."""
    return label if length is None else f"{label} [{length:g} s take]"


def selected(label: str, only: tuple[str, ...] | None) -> bool:
    """Whether ``--only``'s labels pick the motion ``label``: all without ``only``; a label also picks
    its rows of other take lengths (:func:`take_label`)."""
    return only is None or any(label == o or label.startswith(f"{o} [") for o in only)


GRID = ("built-in walk", "edited walk (virtual hand)", "edited zigzag (virtual hand)", "CMU 07_01 looped",
        "CMU 08_10 looped")


def figures(duration: float = DURATION_S, balance: bool | BalanceConfig = True, assist: str = "off",
            only: tuple[str, ...] | None = None, starts: tuple[int, ...] = (0,),
            takes: tuple[float, ...] | None = None) -> list[dict]:
    """The motion table; ``only``: these labels (e.g. :data:`GRID`, ``--grid``; :func:`selected`);
    ``starts``: each motion played from these frames on (a row per start); ``takes``: the edited
    motions from takes of these lengths (s; a row per length, :func:`motions`)."""
    from simglove.body.retarget import QposTrajectory
    from simglove.metrics import physical_metrics

    rows = []
    for label, h, full in motions(duration, takes, only):
        for k in starts:
            ref = full if k == 0 else QposTrajectory(qpos=np.asarray(full.qpos)[k:], fps=full.fps,
                                                     ground_offset=full.ground_offset)
            rows.append(_figure_row(label if k == 0 else f"{label} @{k}", h, ref, assist, balance,
                                    physical_metrics))
    return rows


def _figure_row(label: str, h, ref, assist: str, balance: bool | BalanceConfig, physical_metrics) -> dict:
    rec = play_physical(h, ref, assist=assist, balance=balance)
    m = physical_metrics(rec, ref, h)
    return {"motion": label, "length_s": (ref.n_frames - 1) / ref.fps, "fell": m["fell"],
            "fall_s": m["fall_time_s"], "skate_touch": m["foot_skate_touch_mm_per_frame"],
            "hip_rms": m["tracking_hip_rms_deg"], "knee_rms": m["tracking_knee_rms_deg"],
            "lean_ratio": m["lean_ratio"], "assist_rms": m["assist_force_rms_mg"],
            "assist_share": m["assist_active_share"], "rtf": m["real_time_factor"],
            "flights": m["flight_phases"], "flight_ms": m["flight_time_mean_ms"]}


def seed_motion(kind: str, seed: int, duration: float = DURATION_S):
    """One robustness motion: the built-in walk with cadence and stride each scaled by a random factor
    in [0.7, 1.3] (speed = stride·cadence), walked straight (``walk``), on a 3 m circle (``turn``) or
    on the zigzag probe's path (``zigzag``, turns alternating every 1.5 s)."""
    from simglove.motion.probes import bend_path

    rng = np.random.default_rng(seed)
    cad_f, stride_f = rng.uniform(0.7, 1.3, size=2)
    walk = builtin_walk(duration=duration, speed=1.3 * cad_f * stride_f, cadence=110.0 * cad_f)
    if kind == "walk":
        return walk
    t = np.arange(walk.n_frames) / walk.fps
    k = np.full(t.shape, 1.0 / 3.0) if kind == "turn" else np.sin(np.pi * t / 1.5) / 3.0
    return bend_path(walk, k)


#: The robustness seeds' motions, seed by seed in turn (:func:`seed_motion`).
SEED_KINDS = ("walk", "zigzag", "turn")


def seed_run(seed: int, duration: float = DURATION_S,
             balance: bool | BalanceConfig | SamplingConfig = True) -> dict:
    """One robustness seed (:func:`seed_motion`, kind ``SEED_KINDS[seed % 3]``), assist
    off: its fall time (None: stood), its lean ratio (zigzags and turns that stand) and, where playing
    it raised, the error (``"Type: message"``; counted, not raised: the robustness figure)."""
    from simglove.lean import lean_metrics

    row = _seed_row(seed)
    kind = row["kind"]
    try:
        h, ref = retarget_motion(seed_motion(kind, seed, duration))
        rec = play_physical(h, ref, assist="off", balance=balance)
    except Exception as e:  # counted and reported: the figure's point
        row["error"] = f"{type(e).__name__}: {e}"
        return row
    f = rec.extras["fallen"]
    if f.any():
        row["fall_s"] = float(np.argmax(f > 0) / rec.fps)
    elif kind != "walk":
        row["lean_ratio"] = lean_metrics(rec.com, rec.feet, rec.fps)["lean_ratio"]
    return row


def _seed_row(seed: int, error: str | None = None) -> dict:
    """A seed's row before it is played (or where playing it raised ``error``)."""
    return {"seed": seed, "kind": SEED_KINDS[seed % len(SEED_KINDS)], "fall_s": None, "lean_ratio": None,
            "error": error}


def seeds(n: int, duration: float = DURATION_S, balance: bool | BalanceConfig | SamplingConfig = True,
          first: int = 0, jobs: int = 1, report=None) -> dict:
    """Fall rate over ``n`` seeds from ``first`` on (:func:`seed_run`), and the lean ratios of the
    zigzags and turns that stand (their range and mean, and how many are within 30 % of 1).

    ``jobs`` > 1 plays that many seeds at once in worker processes (the sampling controller's rollouts
    then on one thread each, ``SamplingConfig(threads=1)``); ``report(row)`` is called with each seed's
    row as it finishes (in finishing order)."""
    if jobs < 1 or n < 0:
        raise ValueError(f"seeds needs n >= 0 and jobs >= 1, got n={n}, jobs={jobs}")
    ids = range(first, first + n)
    if jobs == 1:
        rows = []
        for i in ids:
            rows.append(seed_run(i, duration, balance))
            if report is not None:
                report(rows[-1])
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        if isinstance(balance, SamplingConfig):
            balance = dataclasses.replace(balance, threads=1)
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(seed_run, i, duration, balance): i for i in ids}
            rows = []
            for fut in as_completed(futures):
                try:
                    rows.append(fut.result())
                except Exception as e:  # a worker that died (its seed's error, as seed_run reports one)
                    rows.append(_seed_row(futures[fut], f"{type(e).__name__}: {e}"))
                if report is not None:
                    report(rows[-1])
        rows.sort(key=lambda r: r["seed"])
    return seed_summary(rows)


def seed_summary(rows: list[dict]) -> dict:
    """The figures of seed rows (:func:`seed_run`): runs, falls, errors, fall rate, median and first
    fall time (s), the lean ratios' min / mean / max and how many are within 30 % of 1."""
    times = [r["fall_s"] for r in rows if r["fall_s"] is not None]
    lean = np.asarray([r["lean_ratio"] for r in rows if r["lean_ratio"] is not None], dtype=np.float64)
    falls = len(times)
    return {"runs": len(rows), "falls": falls, "errors": sum(r["error"] is not None for r in rows),
            "fall_rate": falls / max(len(rows), 1),
            "median_fall_s": float(np.median(times)) if times else None,
            "min_fall_s": float(np.min(times)) if times else None,
            "lean_ratio_min_mean_max": ([round(float(x), 3) for x in (lean.min(), lean.mean(), lean.max())]
                                        if lean.size else None),
            "lean_within_30pct": f"{int(np.sum(np.abs(lean - 1.0) <= 0.3))} of {lean.size}"}


def push(balance: bool | BalanceConfig | SamplingConfig = True, force: float = 200.0,
         at: float = 2.0) -> dict:
    h, ref = retarget_motion(builtin_walk(duration=at + 3.0))
    rec = play_physical(h, ref, assist="off", balance=balance, push=(at, 0.2, (force, 0.0, 0.0)))
    f = rec.extras["fallen"]
    ft = float(np.argmax(f > 0) / rec.fps) if f.any() else None
    return {"push_at_s": at, "fell": ft is not None, "fall_s": ft}


def balance_config(mode: str | None = None, settings: str | None = None) -> BalanceConfig | SamplingConfig:
    """The controller of ``--mode simbicon|wrench|sampling`` and ``--set k=v,k=v`` (fields of
    :class:`BalanceConfig`, or of :class:`SamplingConfig` with ``sampling``; a tuple's items joined by
    ``+``, e.g. ``groups=spine+hip_flex+knee``).

    Raises:
        ValueError: a ``--set`` item that is not ``k=v``, or a field the controller does not have
            (naming those it has).
    """
    kw: dict = {}
    cls = SamplingConfig if mode == "sampling" else BalanceConfig
    if mode is not None and cls is BalanceConfig:
        kw["mode"] = mode
    kinds = {f.name: f.type for f in dataclasses.fields(cls)}
    for item in (settings.split(",") if settings else ()):
        k, eq, v = item.partition("=")
        if not eq:
            raise ValueError(f"--set items are k=v, got {item!r}")
        if k not in kinds:
            raise ValueError(f"--set: {cls.__name__} has no field {k!r}; it has {', '.join(kinds)}")
        if str(kinds[k]).startswith("tuple"):
            kw[k] = tuple(v.split("+"))
        elif v.lower() in ("true", "false"):
            kw[k] = v.lower() == "true"
        else:
            kw[k] = int(v) if str(kinds[k]).startswith("int") else float(v)  # int, int | None
    return cls(**kw)


def _options(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--figures", action="store_true", help="the motion table (assist off unless --assist)")
    what.add_argument("--grid", action="store_true", help="the figures of the five-motion grid only")
    what.add_argument("--seeds", type=int, metavar="N", help="the fall rate over N robustness seeds")
    what.add_argument("--push", action="store_true", help="the 200 N, 0.2 s pelvis push mid-walk")
    p.add_argument("--mode", choices=(*BALANCE_MODES, "sampling"),
                   help="the controller (default: both, for the cost rows; the layer's default otherwise)")
    p.add_argument("--set", dest="settings", metavar="K=V,...",
                   help="controller fields, e.g. samples=16,replan_s=0.04")
    p.add_argument("--assist", default="off", choices=ASSIST_MODES,
                   help="the root assist for --figures / --grid (default off)")
    p.add_argument("--no-balance", action="store_true", help="--figures with no balance controller")
    p.add_argument("--only", metavar='"LABEL;LABEL"', help="those motions only (labels as printed)")
    p.add_argument("--starts", default="0", metavar="F,F,...",
                   help="each motion also started that many frames in (default 0)")
    p.add_argument("--takes", metavar="S,S,...", help="the edited motions from takes of these lengths (s)")
    p.add_argument("--first", type=int, default=0, metavar="K", help="--seeds from seed K on")
    p.add_argument("--jobs", type=int, default=1, metavar="J", help="--seeds J at once, in worker processes")


def main(argv: list[str]) -> None:
    a = parse_args(__doc__, argv, _options)
    try:
        cfg = balance_config(a.mode, a.settings)
    except (ValueError, SimgloveError) as err:
        sys.exit(f"bench_balance.py: error: {err}")
    if a.figures or a.grid:
        bal = False if a.no_balance else cfg
        only = tuple(a.only.split(";")) if a.only else GRID if a.grid else None
        starts = tuple(int(x) for x in a.starts.split(","))
        takes = tuple(float(x) for x in a.takes.split(",")) if a.takes else None
        rows = figures(balance=bal, assist=a.assist, only=only, starts=starts, takes=takes)
        for r in rows:
            print(" | ".join(f"{v:.2f}" if isinstance(v, float) else str(v) for v in r.values()))
        held = [r["length_s"] if r["fall_s"] is None else r["fall_s"] for r in rows]
        print(f"mean fall (length if standing): {np.mean(held):.2f} s; "
              f"standing: {sum(r['fall_s'] is None for r in rows)} of {len(rows)}")
    elif a.seeds is not None:
        print(seeds(a.seeds, balance=cfg, first=a.first, jobs=a.jobs,
                    report=lambda r: print(r, flush=True)))
    elif a.push:
        print(push(cfg))
    else:
        # Without --mode / --set: both controllers' rows.
        for r in run(cfg if a.mode or a.settings else None):
            print(f"{r['name']}: {r['value']:.2f} {r['unit']} (target {r['target']})")


if __name__ == "__main__":
    main(sys.argv[1:])
