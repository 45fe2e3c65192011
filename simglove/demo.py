"""``simglove demo``: the whole product on the built-in default, no files and no glove needed.

The built-in walk plays; the virtual hand mimics it (capture stage) and the mapping is fitted; the hand
then performs a scenario (reproduction stage); the edited motion plays kinematically and physically;
everything lands in one folder with a report.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from simglove.errors import ValidationError, unknown_choice
from simglove.glove.take import save_take
from simglove.mapping.model import save_mapping
from simglove.metrics import motion_metrics, reference_metrics
from simglove.motion.bvh import write_bvh
from simglove.motion.gait import builtin_walk
from simglove.pipeline import (
    CAPTURE_SECONDS,
    Base,
    Edit,
    capture_stage,
    edit,
    glove_take,
    identity_rms,
    prepare_base,
)
from simglove.playback import export_recording_bvh
from simglove.render import VideoWriter, caption, make_renderer, render_rgb
from simglove.report import metrics_table, write_report
from simglove.sim.kinematic import play_kinematic
from simglove.sim.record import Recording

#: Title of the demo's report.md (its first line, as a heading), and the file the demo writes first
#: into its folder: how ``simglove demo`` knows a folder of its own, an interrupted one's too
#: (:func:`simglove.cli_paths.is_demo_folder`).
DEMO_TITLE = "simglove demo"
DEMO_MARKER = ".simglove-demo"
DEMO_SCENARIOS = ("hop", "run", "zigzag", "big-strides")
Say = Callable[[str], None]


def render_pair(
    base: Base, kin: Recording, phys: Recording, folder: Path, *, fps: float = 30.0,
    width: int = 640, height: int = 480, assist_note: str = "", progress: bool = True,
) -> dict[str, Path]:
    """Render kinematic and physical playback with the same camera in one pass: ``kinematic.mp4``,
    ``physical.mp4`` and ``compare.mp4`` (side by side, labelled)."""
    from tqdm import tqdm

    m = base.humanoid.model
    dk, dp = mujoco.MjData(m), mujoco.MjData(m)
    r = make_renderer(m, width, height)
    n = int(np.floor(min(kin.times[-1], phys.times[-1]) * fps + 1e-9)) + 1
    paths = {k: folder / f"{k}.mp4" for k in ("kinematic", "physical", "compare")}
    active = phys.extras.get("assist_active")
    try:
        with VideoWriter(paths["kinematic"], fps) as vk, VideoWriter(paths["physical"], fps) as vp, \
                VideoWriter(paths["compare"], fps) as vc:
            for i in tqdm(range(n), desc="render videos", unit="frame", disable=not progress, leave=False):
                t = i / fps
                dk.qpos[:] = kin.qpos[min(round(t * kin.fps), kin.n_frames - 1)]
                k_phys = min(round(t * phys.fps), phys.n_frames - 1)
                dp.qpos[:] = phys.qpos[k_phys]
                mujoco.mj_forward(m, dk)
                mujoco.mj_forward(m, dp)
                fk = caption(render_rgb(r, dk, "track"), ["kinematic (foot-locked root)", f"t = {t:5.2f} s"])
                on = bool(active[k_phys]) if active is not None else False
                fp = caption(render_rgb(r, dp, "track"),
                             ["physical (MuJoCo)", f"assist: {'ON' if on else 'off'} {assist_note}",
                              f"t = {t:5.2f} s"])
                vk.write(fk)
                vp.write(fp)
                vc.write(np.hstack([fk, fp]))
    finally:
        r.close()
    return paths


def _rom_ratios(base: Base, ed: Edit) -> dict[str, float]:
    from simglove.canonical import JOINT_NAMES

    out = {}
    for j in ("left_hip_flex", "right_hip_flex", "left_knee", "right_knee", "left_shoulder_flex",
              "right_shoulder_flex"):
        a = ed.performance.poses[:, 7 + JOINT_NAMES.index(j)]
        b = base.signals.angle(j)
        out[j] = float(np.ptp(np.percentile(a, [2, 98])) / np.ptp(np.percentile(b, [2, 98])))
    return out


def run_demo(out: str | Path = "videos/demo", scenario: str = "hop", *, progress: bool = True,
             say: Say = print, assist: str = "auto", seconds: float | None = None,
             balance: bool = False) -> dict[str, Any]:
    """Run the demo into ``out``; returns the report data. ``scenario`` may be ``all``."""
    from simglove.hand import render_performance, synthesize_take
    from simglove.sim.physical import play_physical

    names = DEMO_SCENARIOS if scenario == "all" else (scenario,)
    for n in names:
        if n not in DEMO_SCENARIOS:
            raise ValidationError(unknown_choice("demo scenario", n, (*DEMO_SCENARIOS, "all")))
    folder = Path(out)
    (folder / "takes").mkdir(parents=True, exist_ok=True)
    (folder / DEMO_MARKER).write_text("written by simglove demo: this folder is the demo's to replace\n")
    t0 = time.perf_counter()
    say(f"1/5 base motion: the built-in walk ({CAPTURE_SECONDS:g} s)")
    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    say("2/5 capture: the virtual hand mimics it; fitting the mapping")
    mimic = glove_take("virtual:mimic-walk", base=base)
    save_take(mimic, folder / "takes" / "mimic-walk.npz")
    spec = f"builtin:walk?duration={CAPTURE_SECONDS:g}"
    cap = capture_stage(base, mimic, provenance={"base_motion_spec": spec})
    save_mapping(cap.mapping, folder / "mapping.json")
    ident = identity_rms(base, cap, edit(base, cap.mapping, mimic).performance, mimic)
    from simglove.mapping.plots import capture_figures, fig_trajectories

    figures = capture_figures(cap, mimic, base.signals, folder / "figures")
    data: dict[str, Any] = {"mapping": {"sync": cap.mapping.sync, "identity_rms_deg": ident},
                            "scenarios": {}}
    tables: dict[str, str] = {}
    for name in names:
        sub = folder if len(names) == 1 else folder / name
        sub.mkdir(parents=True, exist_ok=True)
        say(f"3/5 reproduction: the virtual hand performs '{name}'")
        perf = synthesize_take(name, record_states=True, duration_s=seconds)
        save_take(perf.take, folder / "takes" / f"{name}.npz")
        render_performance(perf, sub / "hand.mp4", progress=progress)
        # Assist-free (balance on), a run is rebuilt physically; with the assist, the foot-locked one.
        ed = edit(base, cap.mapping, perf.take, block=None,  # per-frame latency, as live
                  runs=None if balance else False)
        write_bvh(ed.motion, sub / "edited.bvh")
        figures.append(fig_trajectories(base.signals, ed.performance.t, ed.performance.poses,
                                        sub / f"fig9-{name}.png", title=name))
        say(f"4/5 playback of the edited '{name}': kinematic and physical (assist {assist})")
        kin = play_kinematic(base.humanoid, ed.trajectory)
        paper = _kinematic_metrics(base, ed.wrist_trajectory)
        phys = play_physical(base.humanoid, ed.trajectory, assist=assist, progress=progress, balance=balance)
        export_recording_bvh(base.humanoid, phys, sub / "physical.bvh", ed.motion.name)
        mk = _kinematic_metrics(base, ed.trajectory, kin)
        mp = _physical_metrics(base, ed, phys)
        say("5/5 rendering kinematic.mp4, physical.mp4, compare.mp4")
        render_pair(base, kin, phys, sub, assist_note=f"(mode {assist})", progress=progress)
        tables[f"Edited '{name}': kinematic vs physical playback"] = metrics_table(
            {"kinematic, wrist root (paper)": paper, "kinematic, foot-locked": mk, "physical": mp})
        data["scenarios"][name] = {"kinematic_paper": paper, "kinematic": mk, "physical": mp,
                                   "rom_ratio": _rom_ratios(base, ed),
                                   "mapper_latency_us_p50_p99": np.percentile(
                                       ed.performance.latency_s * 1e6, [50, 99]).tolist(),
                                   "mapper_delay_s": float(-ed.performance.t[0])}
    tables["Capture: identity (mimic take performed back), RMS degrees"] = "\n".join(
        ["| joint | RMS (deg) |", "|---|---|"] + [f"| {j} | {v:.1f} |" for j, v in ident.items()])
    data["wall_s"] = time.perf_counter() - t0
    steps = [
        f"Base motion: the built-in procedural walk (normative gait curves), {CAPTURE_SECONDS:g} s, "
        "retargeted onto a humanoid of its proportions.",
        "Capture stage: the virtual hand mimicked it (index = left leg, middle = right leg, reaction lag, "
        "twitches); signals smoothed (average + Fourier), tips and pits synchronised, rising and falling "
        "B-spline mappings fitted → `mapping.json`, Figs. 5/6 in `figures/`.",
        f"Reproduction stage: the virtual hand performed {', '.join(names)}; the streaming mapper turned "
        "each glove frame into a pose → `edited.bvh`, Fig. 9.",
        "Kinematic playback (the root foot-locked; the paper's wrist-driven root is measured beside it) "
        f"and physical playback (PD targets on a MuJoCo humanoid with gravity and contact, root assist "
        f"`{assist}`) → `physical.bvh`, `kinematic.mp4`, `physical.mp4`, `compare.mp4`; the hand itself "
        "→ `hand.mp4`.",
    ]
    write_report(folder, title=DEMO_TITLE, steps=steps, tables=tables, figures=figures, data=data)
    say(f"demo done in {data['wall_s']:.0f} s -> {folder}/report.md")
    return data


def _kinematic_metrics(base: Base, traj: Any, rec: Recording | None = None) -> dict[str, Any]:
    """A kinematic playback's figures (``rec``, played here if not given) with the lean and the clip's
    inverse-dynamics root residual, as ``simglove compare`` reports them."""
    rec = play_kinematic(base.humanoid, traj) if rec is None else rec
    out = motion_metrics(rec, base.humanoid)
    out.update(reference_metrics(base.humanoid, traj))
    return out


def _physical_metrics(base: Base, ed: Edit, phys: Recording) -> dict[str, Any]:
    from simglove.sim.physical import physical_metrics

    return physical_metrics(phys, ed.trajectory, base.humanoid)
