"""The ``simglove hand`` subcommand: synthesise a glove take with the virtual hand.

``simglove hand --scenario NAME|FILE.toml [--motion M.bvh|builtin:walk] --out take.npz
[--render hand.mp4]``. Exit codes: 0 ok, 2 bad input (one ``error:`` line on stderr).

``--motion`` puts the performer in mimic mode. A BVH needs :data:`MOTION_LOADER`, a hook the motion
code sets (``spec -> MimicReference``); without it only ``builtin:walk`` (the virtual hand's own
synthetic walk reference) is available.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

from simglove.errors import ScenarioError, SimgloveError

#: ``spec -> MimicReference`` for ``--motion``; set by the motion/body code. ``None``: only
#: ``builtin:walk`` is understood.
MOTION_LOADER: Callable[[str], Any] | None = None


def _reference(spec: str, duration: float | None) -> Any:
    from simglove.hand.mimic import MimicReference

    if MOTION_LOADER is not None:
        return MOTION_LOADER(spec)
    if spec == "builtin:walk":
        return MimicReference.synthetic(duration_s=(duration or 12.0) + 0.5)
    raise ScenarioError(
        f"--motion {spec!r}: no motion loader is installed in this build (only builtin:walk "
        "works without one)"
    )


def run_hand(args: argparse.Namespace) -> int:
    """Handler of ``simglove hand``; 0 ok, 2 on a :class:`SimgloveError` (one stderr line)."""
    try:
        return _run(args)
    except SimgloveError as err:
        print(f"error: {err}", file=sys.stderr)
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
    p.add_argument("--out", required=True, metavar="TAKE.npz", help="output take")
    p.add_argument("--render", metavar="HAND.mp4", help="also render the hand to a video")
    p.add_argument("--render-seconds", type=float, default=None,
                   help="render only the first S seconds (default: all)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--duration", type=float, help="take length in seconds")
    p.add_argument("--rate", type=float, help="glove frame rate in Hz (default 60)")
    p.set_defaults(func=run_hand)
