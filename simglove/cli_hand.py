"""The ``simglove hand`` subcommand: synthesise a glove take with the virtual hand.

``simglove hand --scenario NAME|FILE.toml [--motion M.bvh|builtin:walk] --out take.npz
[--render hand.mp4]``. Exit codes: 0 ok, 2 bad input (one ``error:`` line on stderr).

``--motion`` (a BVH or ``builtin:walk``) puts the performer in mimic mode: it watches that motion
retargeted onto its humanoid (:func:`simglove.pipeline.mimic_reference`).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from simglove.cli import seconds_arg
from simglove.errors import SimgloveError


def _reference(spec: str, duration: float | None) -> Any:
    from simglove.cli import load_motion_arg
    from simglove.pipeline import mimic_reference, prepare_base

    motion = load_motion_arg(spec, seconds=None if duration is None else duration + 0.5)
    return mimic_reference(prepare_base(motion))


def _rate(text: str) -> float:
    """argparse type of ``--rate``: a glove frame rate in Hz, 10 to 500 (the virtual hand's range)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a frame rate in Hz") from None
    if not 10.0 <= value <= 500.0:  # false for nan too
        raise argparse.ArgumentTypeError(f"{text!r}: a glove frame rate must be 10 to 500 Hz")
    return value


def run_hand(args: argparse.Namespace) -> int:
    """Handler of ``simglove hand``; 0 ok, 2 on a :class:`SimgloveError` (one stderr line)."""
    try:
        return _run(args)
    except SimgloveError as err:
        print(f"simglove: error: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from simglove.glove.take import save_take
    from simglove.hand.scenario import load_scenario
    from simglove.hand.synth import synthesize_take

    sc = load_scenario(args.scenario)
    reference = None
    if args.motion:
        reference = _reference(args.motion, args.duration)
    elif sc.mode == "mimic":
        print("note: mimic scenario without --motion: mimicking the builtin synthetic walk",
              file=sys.stderr)
    t0 = time.perf_counter()
    perf = synthesize_take(
        sc, reference=reference, seed=args.seed, rate_hz=args.rate, duration_s=args.duration,
        record_states=bool(args.render),
    )
    wall = time.perf_counter() - t0
    take = perf.take
    save_take(take, args.out)
    ci, cm = perf.contacts["index"], perf.contacts["middle"]
    print(
        f"{perf.scenario.name} ({perf.scenario.mode}, seed {perf.seed}): {take.n_frames} frames at "
        f"{take.rate_hz:g} Hz, {take.duration:.2f} s in {wall:.2f} s; steps index {len(ci)} / "
        f"middle {len(cm)}; tracked {100.0 * take.tracked.mean():.1f} %; "
        f"twitches {len(perf.twitches)} -> {args.out}"
    )
    if args.render:
        from simglove.hand.video import render_performance

        render_performance(perf, args.render, duration_s=args.render_seconds)
        print(f"video -> {args.render}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``hand`` to the main parser's subcommands."""
    p = subparsers.add_parser(
        "hand",
        help="synthesise a glove take with the virtual hand (no hardware)",
        description="Perform a scenario with the simulated finger-walking hand and write the glove "
        "take the P5 would have produced. Scenarios: walk, big-strides, run, hop, zigzag, turn, "
        "mimic-walk, or a .toml file.",
    )
    p.add_argument("--scenario", required=True, help="bundled scenario name or a .toml file")
    p.add_argument("--motion", help="mimic this motion (a BVH file, or builtin:walk)")
    p.add_argument("--out", required=True, metavar="TAKE.npz",
                   help="output take (.npz, or .csv for text); an existing take is never replaced")
    p.add_argument("--render", metavar="HAND.mp4", help="also render the hand to a video")
    p.add_argument("--render-seconds", type=seconds_arg, default=None,
                   help="render only the first S seconds (default: all)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--seconds", "--duration", dest="duration", type=seconds_arg,
                   help="take length in seconds (default: the scenario's; a mimic: the motion's)")
    p.add_argument("--rate", type=_rate, help="glove frame rate, 10 to 500 Hz (default 60)")
    p.set_defaults(func=run_hand)
