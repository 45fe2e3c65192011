"""``simglove capture`` and ``simglove perform``: the paper's two stages on the command line."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from simglove.cli import seconds_arg
from simglove.errors import MappingError, ValidationError


def _base(spec: str, loop_seconds: float | None = None):
    from simglove.cli import load_motion_arg
    from simglove.pipeline import prepare_base

    return prepare_base(load_motion_arg(spec), loop_seconds=loop_seconds)


def _is_live(spec: str) -> bool:
    """Whether ``--glove SPEC`` is a device (``p5``, ``udp:PORT``), not a take file or the virtual hand;
    a device's name wins over a file of that name, as in :func:`~simglove.glove.source.open_source`."""
    from simglove.glove.source import source_prefixes

    prefix = spec.partition(":")[0]
    if prefix in source_prefixes() and prefix not in ("file", "virtual"):
        return True
    if spec.startswith(("virtual:", "file:")) or spec.lower().endswith((".npz", ".csv")):
        return False
    return not Path(spec).is_file()  # a take file of another name is still a file


def _take(args: argparse.Namespace, base, seconds: float | None):
    """``--glove``'s take: from a file or the virtual hand (saved to ``--take-out`` if given), or
    recorded live from ``p5`` / ``udp:PORT``, journalled to ``--take-out`` (default ``OUT.take.npz``)
    as it arrives (:func:`simglove.glove.recorder.record`): on disk before anything is done with it,
    also when the glove unplugs or Ctrl-C stops it early."""
    from simglove.pipeline import glove_take

    spec = args.glove
    if not _is_live(spec):
        take = glove_take(spec, base=base, seed=args.seed, duration_s=seconds)
        if args.take_out:
            from simglove.glove.take import save_take

            save_take(take, args.take_out)
        return take
    import sys

    from simglove.cli_glove import open_glove, print_source_warnings
    from simglove.glove.recorder import record

    if seconds is None:
        raise MappingError(f"--glove {spec}: a live glove needs --seconds (how long to perform)")
    keep = Path(args.take_out) if args.take_out else Path(args.out).with_suffix(".take.npz")
    src = open_glove(spec)  # a P5 gets the user's calibration and reconnects
    print(f"performing on {spec} for {seconds:g} s (recording to {keep}) ...")
    res = record(src, keep, seconds=seconds)
    take = res.take
    print(f"take: {take.n_frames} frames, {take.duration:.1f} s at {take.rate_hz:.1f} Hz -> {res.path}")
    print_source_warnings(src, res)
    if res.stopped_by == "unplug":
        print(f"warning: the glove failed ({res.error}); going on with the frames recorded before",
              file=sys.stderr)
    elif res.stopped_by == "interrupt":
        print("stopped early (Ctrl-C); going on with the frames recorded", file=sys.stderr)
    if take.n_frames < 16:
        raise MappingError(f"--glove {spec}: only {take.n_frames} frames arrived in {seconds:g} s "
                           f"(saved to {res.path})")
    return take


def _spec_path(spec: str) -> str:
    """A motion spec as a mapping records it: a file by its absolute path, so that ``perform`` and
    ``live`` find it from any folder; ``builtin:`` specs as they are."""
    return str(Path(spec).resolve()) if Path(spec).is_file() else spec


def _mapping_and_base(args: argparse.Namespace):
    """The mapping file and its base motion (``--motion`` overrides the one it was captured with)."""
    from simglove.mapping.model import load_mapping

    mapping = load_mapping(args.mapping)
    spec = args.motion or mapping.provenance.get("base_motion_spec")
    if spec is not None and not isinstance(spec, str):
        raise MappingError(f"the mapping's provenance.base_motion_spec must be a motion spec (text), got "
                           f"{spec!r}; pass --motion")
    if not spec:
        raise MappingError("the mapping does not name its base motion; pass --motion")
    if args.motion is None:  # as recorded, else beside the mapping (a folder moved with its clip)
        from simglove.cli_paths import base_motion_file

        found = base_motion_file(spec, args.mapping)
        if found is None:
            raise MappingError(f"the base motion the mapping was captured with, {spec}, is not there, "
                               f"nor beside {args.mapping} as {Path(spec).name}; pass --motion PATH")
        spec = found
    return mapping, _base(spec)


def cmd_capture(args: argparse.Namespace) -> int:
    from simglove.mapping.model import save_mapping
    from simglove.mapping.sync import SYNC_SCORE_MIN
    from simglove.mapping.topology import Topology
    from simglove.pipeline import capture_stage

    t0 = time.perf_counter()
    base = _base(args.motion, args.loop)
    live = _is_live(args.glove)
    take = _take(args, base, args.seconds if args.seconds is not None or not live else args.loop)
    topo = Topology.from_file(args.topology) if args.topology else None
    cap = capture_stage(base, take, topology=topo, data_residual=args.data_residual,
                        provenance={"base_motion_spec": _spec_path(args.motion), "glove_spec": args.glove})
    save_mapping(cap.mapping, args.out)
    for f, r in cap.mapping.sync.items():
        print(f"{f}: {r['matched']} extrema matched, {r['half_cycles']} half-cycles, "
              f"lag {r['mean_lag_s']:.3f} s, sync score {r['score']:.2f}")
        if r["score"] < SYNC_SCORE_MIN:
            print(f"warning: {f}: sync score {r['score']:.2f} < {SYNC_SCORE_MIN}: the take does not follow "
                  f"the base motion's cycles, so this finger's mapping will be poor (mimic the motion as "
                  f"it plays)", file=sys.stderr)
    dr = cap.mapping.data_residual
    if dr is not None:
        rows = ", ".join(f"{f} {r.features.shape[0]}" for f, r in dr.fingers.items())
        print(f"data residual: rows {rows} (the capture's frames, looked up by the finger's course)")
    print(f"mapping -> {args.out} ({time.perf_counter() - t0:.1f} s)")
    if args.plots:
        from simglove.mapping.plots import capture_figures

        print(f"drawing the capture's figures into {args.plots} ...", flush=True)
        paths = capture_figures(cap, take, base.signals, args.plots, progress=True)
        print(f"{len(paths)} figures -> {args.plots}")
    return 0


#: ``perform --hops`` / ``--runs`` -> :func:`simglove.pipeline.edit`'s ``hops`` / ``runs``.
HOPS_CHOICES: dict[str, bool | None] = {"auto": None, "on": True, "off": False}


def cmd_perform(args: argparse.Namespace) -> int:
    from simglove.motion.bvh import write_bvh
    from simglove.pipeline import edit

    mapping, base = _mapping_and_base(args)
    take = _take(args, base, args.seconds)
    smooth = None if args.smooth_hz == 0 else args.smooth_hz
    from simglove.pipeline import lowpass_filters

    if smooth is not None and not lowpass_filters(take.rate_hz, smooth):
        print(f"warning: --smooth-hz {smooth:g} reaches the take's Nyquist frequency "
              f"({0.5 * take.rate_hz:g} Hz at {take.rate_hz:g} Hz): the joint angles are not smoothed",
              file=sys.stderr)
    ed = edit(base, mapping, take, seconds=args.seconds, block=None,  # per-frame latency, as live
              smooth_hz=smooth, hops=HOPS_CHOICES[args.hops], runs=HOPS_CHOICES[args.runs])
    write_bvh(ed.motion, args.out)
    lat = ed.performance.latency_s * 1e6
    print(f"edited motion ({ed.motion.n_frames} frames, {ed.motion.duration:.1f} s) -> {args.out}; "
          f"mapper {np.percentile(lat, 50):.0f}/{np.percentile(lat, 99):.0f} us per frame (p50/p99) "
          f"+ {ed.performance.t[0] * -1000:.0f} ms fixed delay")
    if args.plots:
        from simglove.mapping.plots import fig_trajectories

        Path(args.plots).mkdir(parents=True, exist_ok=True)
        p = fig_trajectories(base.signals, ed.performance.t, ed.performance.poses,
                             Path(args.plots) / "fig9-trajectories.png", title=args.glove)
        print(f"figure -> {p}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``capture`` and ``perform`` to the ``simglove`` command."""
    from simglove.pipeline import SMOOTH_HZ

    c = sub.add_parser("capture", help="capture stage: learn the finger → joint mapping from a mimic take",
                       description="The animator (or the virtual hand) mimics a base motion; fit the "
                       "per-phase B-spline mappings and save them as JSON.")
    c.add_argument("--motion", required=True, help="base motion: a BVH file or builtin:walk")
    c.add_argument("--glove", required=True, help="the mimic take: take.npz or virtual:mimic-walk")
    c.add_argument("--out", required=True, metavar="mapping.json", help="the fitted mapping to write")
    c.add_argument("--plots", metavar="DIR", help="write the Fig. 5/6-style figures here")
    c.add_argument("--topology", metavar="FILE", help="finger → joint table (JSON/TOML); default the paper's")
    c.add_argument("--seed", type=int, help="seed of the virtual hand")
    c.add_argument("--loop", type=seconds_arg, default=20.0, metavar="S",
                   help="play a shorter base clip in a loop to S seconds while mimicking (default 20)")
    c.add_argument("--seconds", type=seconds_arg, metavar="S",
                   help="how long the mimic take runs (a live glove: default the --loop length; the "
                   "virtual hand: its scenario's length; a take file: its first S seconds)")
    c.add_argument("--take-out", metavar="take.npz",
                   help="also save the mimic take (a live glove's is always kept: default OUT.take.npz)")
    c.add_argument("--no-data-residual", dest="data_residual", action="store_false",
                   help="leave out the data residual (the capture's per-frame corrections, looked up by "
                   "the finger's recent course): the paper's curves with their phase residuals only")
    c.set_defaults(func=cmd_capture)
    p = sub.add_parser("perform", help="reproduction stage: a new hand performance → edited motion (BVH)",
                       description="Map a glove performance through a mapping onto the base motion.")
    p.add_argument("--mapping", required=True, metavar="mapping.json", help="the mapping capture wrote")
    p.add_argument("--glove", required=True, help="take.npz, virtual:SCENARIO, p5 or udp:PORT")
    p.add_argument("--out", required=True, metavar="edited.bvh", help="the edited motion to write (BVH)")
    p.add_argument("--seconds", type=seconds_arg, help="perform only (or, live, for) S seconds")
    p.add_argument("--motion", help="base motion (default: the one the mapping was captured with)")
    p.add_argument("--take-out", metavar="take.npz",
                   help="also save the performed take (a live glove's is always kept, journalled as it "
                   "arrives: default OUT.take.npz)")
    p.add_argument("--plots", metavar="DIR", help="write the Fig. 9-style trajectories here")
    p.add_argument("--seed", type=int, help="seed of the virtual hand")
    p.add_argument("--smooth-hz", type=float, default=SMOOTH_HZ, metavar="HZ",
                   help=f"zero-phase low-pass of the edited joint angles (default {SMOOTH_HZ:g} Hz, "
                   "Winter's gait cut-off; 0 keeps the mapper's raw output)")
    p.add_argument("--hops", choices=tuple(HOPS_CHOICES), default="auto",
                   help="two-footed hops rebuilt around a ballistic body over fixed feet: auto (default: "
                   "where the legs move together and the wrist lifts the body), on, off")
    p.add_argument("--runs", choices=tuple(HOPS_CHOICES), default="off",
                   help="runs rebuilt around alternating single-leg stances and ballistic flights, for "
                   "assist-free physical playback: auto (where the legs alternate at a run's stride "
                   "frequency), on, off (default: the foot-locked run, which plays best with the assist)")
    p.set_defaults(func=cmd_perform)
    register_regress(sub)
    register_live(sub)


def cmd_regress(args: argparse.Namespace) -> int:
    from simglove.playback import write_json
    from simglove.regress import SCENARIOS, THRESHOLDS, run_regression

    scen = tuple(x for x in args.scenarios.split(",") if x) if args.scenarios is not None else SCENARIOS
    if args.seeds < 1 or not scen:
        raise ValidationError(f"regress needs --seeds >= 1 and at least one scenario (of "
                              f"{', '.join(SCENARIOS)}); got --seeds {args.seeds}, --scenarios "
                              f"{args.scenarios!r}")
    unknown = [x for x in scen if x not in SCENARIOS]
    if unknown:  # before the capture, not after it
        from simglove.errors import unknown_choice

        raise ValidationError(unknown_choice("regress scenario", unknown[0], SCENARIOS))
    runs, bad = run_regression(args.seeds, scenarios=scen, seconds=args.seconds,
                               physics=not args.no_physics)
    keys = [k for k in runs[0] if k not in ("scenario", "seed")]
    print("scenario     seed " + " ".join(f"{k[:18]:>18}" for k in keys))
    for r in runs:
        print(f"{r['scenario']:12s} {r['seed']:4d} " + " ".join(f"{r[k]:18.3g}" for k in keys))
    if args.out:
        write_json({"runs": runs, "violations": bad,
                    "thresholds": [t.__dict__ for t in THRESHOLDS]}, args.out)
    if bad:
        print(f"REGRESSION: {len(bad)} threshold(s) crossed:")
        for b in bad:
            print("  " + b)
        return 1
    print(f"all {len(runs)} runs within thresholds")
    return 0


def register_regress(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    r = sub.add_parser("regress", help="headless regression: every scenario through the pipeline",
                       description="Capture with the virtual hand, perform every scenario, play it "
                       "physically, and fail (exit 1) when a metric crosses its documented threshold.")
    r.add_argument("--seeds", type=int, default=1, help="seeds per scenario (default 1)")
    r.add_argument("--scenarios", help="comma-separated subset (default: all)")
    r.add_argument("--seconds", type=seconds_arg, help="shorten each performance to S seconds")
    r.add_argument("--no-physics", action="store_true", help="skip the physical playback")
    r.add_argument("--out", metavar="OUT.json", help="write all figures as JSON")
    r.set_defaults(func=cmd_regress)


def cmd_live(args: argparse.Namespace) -> int:
    import os

    from simglove.cli_glove import open_glove
    from simglove.sim.live import run_live

    mapping, base = _mapping_and_base(args)
    if not _is_live(args.glove):  # a take file or the virtual hand, paced as a glove would be
        import simglove.hand  # noqa: F401  (registers the virtual: source)

        src = open_glove(args.glove, realtime=True)
    else:
        src = open_glove(args.glove)  # a P5 gets the user's calibration and reconnects
    if args.viewer and not os.environ.get("DISPLAY"):
        print("no display: --viewer ignored, printing statistics instead")
        args.viewer = False
    print(f"live: {args.glove} -> {mapping.provenance.get('base_motion', 'humanoid')} "
          f"(assist {args.assist}); Ctrl-C stops")
    stats = run_live(mapping, base.humanoid, src, assist=args.assist, seconds=args.seconds,
                     viewer=args.viewer, record=args.record)  # Ctrl-C ends it with its statistics
    print(stats.line())
    if args.record:
        print(f"take -> {args.record}")
    if args.stats:
        from simglove.playback import write_json

        write_json(stats.summary(), args.stats)
    return 0


def register_live(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    lv = sub.add_parser("live", help="drive the simulated humanoid from a glove in real time",
                        description="Glove frames -> streaming mapper -> PD targets -> MuJoCo, paced by the "
                        "glove. With a display, --viewer opens MuJoCo's viewer; headless, rolling "
                        "statistics are printed.")
    lv.add_argument("--mapping", required=True, metavar="mapping.json", help="the mapping capture wrote")
    lv.add_argument("--glove", required=True,
                    help="p5, udp:PORT, or take.npz / virtual:SCENARIO (paced in real time)")
    lv.add_argument("--viewer", action="store_true", help="show MuJoCo's viewer (needs a display)")
    lv.add_argument("--take-out", "--record", dest="record", metavar="take.npz",
                    help="keep the take (crash-safe journal; never replaces a file)")
    lv.add_argument("--seconds", type=seconds_arg, help="stop after S seconds")
    lv.add_argument("--assist", choices=("off", "auto", "full"), default="auto",
                    help="root assist of the simulated humanoid (default: auto)")
    lv.add_argument("--motion", help="base motion (default: the mapping's)")
    lv.add_argument("--metrics", "--stats", dest="stats", metavar="OUT.json",
                    help="write the final statistics as JSON")
    lv.set_defaults(func=cmd_live)
