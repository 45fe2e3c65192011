"""``simglove compare``: kinematic and physical playback of one motion, side by side.

A plugin of :mod:`simglove.cli` (``register(subparsers)``). Motions: a BVH file, ``builtin:walk`` (with
parameters), or a probe motion ``probe:walk|turn|zigzag|hop|run`` (``probe:hop?duration=20``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from simglove.cli import seconds_arg


def _cmd_compare(args: argparse.Namespace) -> int:
    from simglove import playback
    from simglove.cli import load_motion_arg
    from simglove.metrics import fmt
    from simglove.sim.compare import compare, render_side_by_side, write_report

    motion = load_motion_arg(args.motion, length_unit=args.unit, seconds=args.seconds)
    t0 = time.perf_counter()
    cmp = compare(motion, assist=args.assist, mass_kg=args.mass, progress=not args.quiet)
    mk, mp = cmp.metrics["kinematic"], cmp.metrics["physical"]
    fall = f"FELL at {mp['fall_time_s']:.2f} s ({mp['fall_cause']})" if mp["fell"] else "no fall"
    print(f"compare {motion.name or args.motion}: {mp['duration_s']:.2f} s of {motion.duration:.2f} s "
          f"played in {time.perf_counter() - t0:.1f} s")
    print(f"  kinematic: skate {fmt(mk['foot_skate_mm_per_frame'])} / touching "
          f"{fmt(mk['foot_skate_touch_mm_per_frame'])} mm/frame, "
          f"penetration {mk['penetration_max_mm']:.1f} mm, "
          f"root residual {mk['root_residual_rms_mg']:.2f} m·g RMS")
    print(f"  physical:  skate {fmt(mp['foot_skate_mm_per_frame'])} / touching "
          f"{fmt(mp['foot_skate_touch_mm_per_frame'])} mm/frame, "
          f"penetration {mp['penetration_max_mm']:.1f} mm, "
          f"tracking {mp['tracking_rms_deg']:.1f} deg, {fall}; assist {args.assist}: active "
          f"{100 * mp['assist_active_share']:.0f} %, force RMS {mp['assist_force_rms_mg']:.2f} m·g "
          f"(peak {mp['assist_force_peak_mg']:.2f}), torque RMS {mp['assist_torque_rms_nm']:.0f} N·m; "
          f"real-time factor {mp.get('real_time_factor', 0.0):.0f}x")
    if args.metrics:
        playback.write_json(cmp.metrics, args.metrics)
        print(f"metrics -> {args.metrics}")
    if args.out:
        playback.export_recording_bvh(cmp.humanoid, cmp.physical, args.out, motion.name)
        print(f"physical BVH -> {args.out}")
    figures: list[Path] = []
    if args.report or args.plots:
        from simglove.plots import comparison_figures

        folder = Path(args.plots) if args.plots else Path(args.report).parent
        figures = comparison_figures(cmp, folder, stem=Path(args.report).stem if args.report else "compare")
        print(f"figures -> {', '.join(str(f) for f in figures)}")
    if args.render:
        n = render_side_by_side(cmp, args.render, progress=not args.quiet)
        print(f"side-by-side video ({n} frames) -> {args.render}")
    if args.report:
        write_report(cmp, args.report, video=args.render, figures=figures)
        print(f"report -> {args.report}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``compare`` to the ``simglove`` command line."""
    p = subparsers.add_parser(
        "compare", help="play a motion kinematically and physically and compare them",
        description="Retarget a motion, play it kinematically and physically (PD servos, gravity, "
        "contact, measured root assist), and report both with the same metrics.")
    p.add_argument("--motion", required=True,
                   help="a BVH file, builtin:walk[?speed=..&cadence=..], or probe:walk|turn|zigzag|hop|run")
    p.add_argument("--assist", choices=("off", "auto", "full"), default="auto",
                   help="root assist of the physical playback (default: auto)")
    p.add_argument("--seconds", type=seconds_arg, help="play only the first S seconds")
    p.add_argument("--unit", help="BVH length unit (inferred when omitted)")
    p.add_argument("--mass", type=float, default=70.0, help="body mass, kg (default 70)")
    p.add_argument("--render", metavar="SIDE_BY_SIDE.mp4", help="render both playbacks side by side")
    p.add_argument("--metrics", metavar="OUT.json", help="write both columns of metrics as JSON")
    p.add_argument("--report", metavar="OUT.md", help="write a Markdown report (and its PNG figures)")
    p.add_argument("--plots", metavar="DIR", help="write the PNG figures into DIR")
    p.add_argument("--out", metavar="OUT.bvh", help="export the physical result as BVH")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_compare)
