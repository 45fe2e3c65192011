"""The ``simglove`` command line: parses arguments and calls the library, nothing more.

Exit codes: 0 success, 2 bad input (one-line message on stderr), 1 unexpected failure, 130 interrupted
(Ctrl-C), 141 the output's reader went away (a closed pipe, as a SIGPIPE death reads in a shell).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from simglove import __version__
from simglove.cli_paths import check_outputs
from simglove.errors import SimgloveError

Handler = Callable[[argparse.Namespace], int]

#: Modules that add subcommands through ``register(subparsers)``.
_PLUGINS = ("simglove.cli_glove", "simglove.cli_hand", "simglove.cli_mapping", "simglove.cli_sim")


#: ``--balance MODE`` choices: ``sampling`` (:mod:`simglove.sim.sampling`) and
#: :data:`simglove.sim.balance.BALANCE_MODES` (a copy keeps --help fast).
_BALANCE_MODES = ("sampling", "simbicon", "wrench")


def _balance(mode: str | None) -> Any:
    """``--balance``'s value as ``play_physical``'s ``balance`` argument (False when not given)."""
    if mode is None:
        return False
    if mode == "sampling":
        from simglove.sim.sampling import SamplingConfig

        return SamplingConfig()
    from simglove.sim.balance import BalanceConfig

    return BalanceConfig(mode=mode)


def _assist_of(balance: str | None, assist: str | None) -> str:
    """The root assist of ``--assist`` (None when not given) with ``--balance``: off when balancing
    unless given, else ``auto``; a warning when both are on (the assist still holds the body up)."""
    if assist is None:
        return "off" if balance is not None else "auto"
    if balance is not None and assist != "off":
        print(f"warning: --balance with the root assist on ({assist}): the assist still holds the body up; "
              f"leave --assist out (or give --assist off) for balance without help", file=sys.stderr)
    return assist


def _cmd_play(args: argparse.Namespace) -> int:
    from simglove import playback
    from simglove.metrics import fmt

    if args.mode != "physical" and (args.balance is not None or args.assist is not None):
        from simglove.errors import ValidationError

        raise ValidationError(f"--{'balance' if args.balance is not None else 'assist'} is for physical "
                              f"playback: add --mode physical (the default mode is kinematic)")
    motion = load_motion_arg(args.motion, length_unit=args.unit, seconds=args.seconds)
    physics = {}
    if args.mode == "physical":
        physics = {"assist": _assist_of(args.balance, args.assist), "balance": _balance(args.balance),
                   "progress": not args.quiet}
    t0 = time.perf_counter()
    pb = playback.play(motion, mode=args.mode, **physics)
    wall = time.perf_counter() - t0
    m = pb.metrics
    print(f"{args.mode} playback of {motion.name or args.motion}: {m['duration_s']:.2f} s in {wall:.2f} s; "
          f"foot skate {fmt(m['foot_skate_mm_per_frame'])} mm/frame, "
          f"penetration {m['penetration_max_mm']:.1f} mm; retargeting error "
          f"{m['retarget_error_mean_mm']:.1f} mm mean, {m['retarget_error_max_mm']:.1f} mm max")
    if m.get("fell"):
        hint = (" (--balance keeps it up without the assist)" if args.assist == "off" and args.balance is None
                else "")
        print(f"the humanoid FELL at {m['fall_time_s']:.2f} s ({m['fall_cause']}); the playback stops "
              f"shortly after{hint}")
    if args.metrics:
        playback.write_json(m, args.metrics)
        print(f"metrics -> {args.metrics}")
    if args.out:
        playback.export_recording_bvh(pb.humanoid, pb.recording, args.out, motion.name)
        print(f"BVH -> {args.out}")
    if args.render:
        n = playback.render_recording(pb, args.render, label=f"{args.mode}: {motion.name}",
                                      progress=not args.quiet)
        print(f"video ({n} frames) -> {args.render}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    import filecmp
    import shutil

    from simglove.demo import DEMO_SCENARIOS, run_demo
    from simglove.errors import OutputError
    from simglove.render import is_simglove_video

    out = Path(args.out)
    top = out.resolve()
    # The top-level clip a newcomer looks for first, OUT.mp4 beside OUT: this run's side-by-side clip
    # (with --scenario all, the first scenario's). A file of that name is replaced only if simglove
    # rendered it.
    sibling = top.parent / f"{top.name}.mp4"
    earlier = [out / "compare.mp4", *sorted(out.glob("*/compare.mp4"))]  # a demo's before the tag
    if sibling.exists() and not is_simglove_video(sibling) and not any(
            c.is_file() and filecmp.cmp(c, sibling, shallow=False) for c in earlier):
        raise OutputError(f"{sibling} exists and is not a video simglove rendered (the demo writes OUT.mp4 "
                          f"beside --out {args.out}): move it away or choose another --out")
    data = run_demo(out, args.scenario, assist=_assist_of(args.balance, args.assist), seconds=args.seconds,
                    balance=_balance(args.balance))
    clip = out / DEMO_SCENARIOS[0] / "compare.mp4" if args.scenario == "all" else out / "compare.mp4"
    single = clip if clip.exists() else None
    if single is not None:
        if not (sibling.exists() and sibling.samefile(single)):  # OUT.mp4 may be a link to the clip
            shutil.copyfile(single, sibling)
        print(f"video -> {sibling}")
    print(f"open {out / 'report.md'} ({data['wall_s']:.0f} s)")
    return 0


def load_motion_arg(spec: str, *, length_unit: str | None = None, seconds: float | None = None) -> Any:
    """``--motion SPEC`` as every command reads it (:func:`simglove.motion.probes.load_any`: a BVH file,
    ``builtin:walk``, ``probe:NAME``), trimmed to ``seconds``; what reading it inferred or tolerated
    (a BVH's unit and height, the parser's warnings) is printed on stderr."""
    from simglove.motion.probes import load_any

    notes: list[str] = []
    motion = load_any(spec, length_unit=length_unit, seconds=seconds, notes=notes)
    for line in notes:
        print(line, file=sys.stderr)
    return motion


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's one-line errors (``simglove: error: ...``, code 2), pointing to --help."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"simglove: error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (all subcommands)."""
    p = _Parser(
        prog="simglove",
        description="Edit captured human motion with a data glove; play it back with MuJoCo physics. "
        "Start with `simglove demo`.",
    )
    p.add_argument("--version", action="version", version=f"simglove {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo", help="run the whole pipeline on the built-in walk with the virtual hand",
        description="Built-in walk -> the virtual hand mimics it -> capture -> the hand performs a "
        "scenario -> edited motion -> kinematic and physical playback. Writes mapping.json, the takes, "
        "edited.bvh, physical.bvh, kinematic/physical/compare/hand .mp4 and report.md into OUT, and "
        "OUT.mp4 (the side-by-side comparison).")
    demo.add_argument("--out", default="videos/demo", help="output folder (default: videos/demo)")
    demo.add_argument("--scenario", default="hop", choices=("hop", "run", "zigzag", "big-strides", "all"),
                      help="what the hand performs (default: hop)")
    demo.add_argument("--assist", choices=("off", "auto", "full"), default=None,
                      help="root assist of the physical playback (default: auto; off with --balance)")
    demo.add_argument("--balance", nargs="?", const="sampling", choices=_BALANCE_MODES, metavar="MODE",
                      help="balance the physical playback without help (the assist is then off unless "
                           "--assist is given): "
                           "sampling (the default when MODE is left out: model-predictive, slower than "
                           "real time), or the per-tick layers wrench and simbicon (experimental); "
                           "a run is then rebuilt with flights (perform --runs auto)")
    demo.add_argument("--seconds", type=seconds_arg,
                      help="length of the performance (default: the scenario's)")
    demo.set_defaults(func=_cmd_demo)

    play = sub.add_parser("play", help="play a motion on the humanoid (kinematic or physical)",
                          description="Retarget a motion onto a humanoid sized from it and play it.")
    play.add_argument("--motion", required=True,
                      help="a BVH file, builtin:walk[?speed=M/S&cadence=STEPS/MIN&duration=S], or "
                           "probe:walk|turn|zigzag|hop|run")
    play.add_argument("--mode", choices=("kinematic", "physical"), default="kinematic",
                      help="kinematic: the retargeted clip as it is; physical: MuJoCo physics with PD "
                           "servos on the clip's joints (default: kinematic)")
    play.add_argument("--assist", choices=("off", "auto", "full"), default=None,
                      help="root assist for physical playback (default: auto; off with --balance)")
    play.add_argument("--balance", nargs="?", const="sampling", choices=_BALANCE_MODES, metavar="MODE",
                      help="physical playback: balance without help, the assist off unless --assist is "
                           "given (docs/physics.md): sampling (the default when MODE is left out: "
                           "model-predictive, slower than real time), or the per-tick layers wrench and "
                           "simbicon (experimental)")
    play.add_argument("--seconds", type=seconds_arg, help="play only the first S seconds")
    play.add_argument("--unit", help="BVH length unit (m, cm, mm, inch, cmu or metres per unit); "
                      "inferred from the skeleton's height when omitted")
    play.add_argument("--render", metavar="OUT.mp4", help="render a video")
    play.add_argument("--metrics", metavar="OUT.json", help="write the metrics as JSON")
    play.add_argument("--out", metavar="OUT.bvh", help="export what was played as BVH")
    play.add_argument("--quiet", action="store_true", help="no progress bars")
    play.set_defaults(func=_cmd_play)

    for mod in _PLUGINS:
        try:
            plugin = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
            continue
        plugin.register(sub)
    return p


#: Longest duration a command accepts (s): a week; beyond it a typo, and ``seconds · fps`` overflows.
MAX_SECONDS = 7 * 24 * 3600.0


def seconds_arg(text: str, *, zero: bool = False) -> float:
    """argparse type of a duration option: a number of seconds, positive (or 0 with ``zero``), finite,
    at most a week (``--seconds nan`` made ``live`` run forever, ``1e308`` overflowed a frame count)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not ((value >= 0.0 if zero else value > 0.0) and value <= MAX_SECONDS):  # false for nan too
        raise argparse.ArgumentTypeError(f"{text!r}: seconds must be {'>= 0' if zero else 'positive'} "
                                         f"and at most {MAX_SECONDS:g} (a week)")
    return value


def seconds_or_zero_arg(text: str) -> float:
    """:func:`seconds_arg` that accepts 0."""
    return seconds_arg(text, zero=True)


def _stdout_gone() -> bool:
    """Whether stdout's reader has gone away; if so, stdout is pointed at /dev/null, so that nothing
    more fails on it (at the interpreter's exit flush either)."""
    import select

    try:
        fd = sys.stdout.fileno()
        poll = select.poll()
        poll.register(fd, select.POLLOUT)
        if not any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poll.poll(0)):
            return False  # stdout is fine: the broken pipe was another one
    except (OSError, ValueError, AttributeError):  # no descriptor to ask (replaced stdout) or no poll
        pass
    with contextlib.suppress(OSError, ValueError):
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, sys.stdout.fileno())
        finally:
            os.close(null)
    return True


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """The library's warnings as one ``warning:`` line on stderr, as the commands' own (no source line)."""
    print(f"warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``simglove`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, its line printed)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default", UserWarning)  # the library's: shown whatever -W said
            warnings.showwarning = _show_warning
            check_outputs(args)
            rc = int(args.func(args))
        sys.stdout.flush()  # a reader gone away shows here, not at the interpreter's exit
        return rc
    except SimgloveError as exc:
        print(f"simglove: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError as exc:
        if not _stdout_gone():  # a pipe to something else: an error like any other
            print(f"simglove: error: {exc.strerror or exc}", file=sys.stderr)
            return 2
        return 141  # the reader of stdout went away (`simglove take info x | head`): quietly, as SIGPIPE
    except OSError as exc:  # a path the command could not write or read (read-only, missing folder...)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"simglove: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("simglove: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
