"""Kinematic-versus-physical comparison: both playbacks of one motion, their metrics side by side, a
side-by-side video, plots and a Markdown report. The probe motions it is checked on live in
:mod:`simglove.motion.probes` (re-exported here).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.motion.motion import Motion
from simglove.motion.probes import PROBES, bend_path, load_any, probe_motion  # noqa: F401 (re-exported)
from simglove.sim.assist import GRAVITY

F = NDArray[np.float64]


# --------------------------------------------------------------------------------------------------
# Comparison
# --------------------------------------------------------------------------------------------------

#: Rows of the comparison table: metric key, label. Keys missing from a column show as "–".
REPORT_ROWS: tuple[tuple[str, str], ...] = (
    ("duration_s", "duration played (s)"),
    ("foot_skate_mm_per_frame", "foot skate, 2 cm band (mm/frame)"),
    ("foot_skate_touch_mm_per_frame", "foot skate, touching (5 mm band) (mm/frame)"),
    ("skate_ratio", "skate ratio (2 cm band)"),
    ("penetration_max_mm", "penetration max (mm)"),
    ("float_mean_mm", "float mean (mm)"),
    ("flight_phases", "flight phases"),
    ("flight_time_mean_ms", "flight time mean (ms)"),
    ("flight_time_min_ms", "flight time min (ms)"),
    ("jitter_rad_per_s2", "jitter (rad/s²)"),
    ("tracking_rms_deg", "joint tracking RMS (deg)"),
    ("mpjpe_mm", "MPJPE, root-relative (mm)"),
    ("root_drift_mm", "root drift (mm)"),
    ("turn_share", "share of frames in a turn"),
    ("lean_in_turn_deg", "lean into the turn (deg)"),
    ("lean_expected_deg", "expected lean atan(v·ω/g) (deg)"),
    ("fell", "fell"),
    ("fall_time_s", "fall time (s)"),
    ("fall_cause", "fall cause"),
    ("assist_active_share", "assist active share"),
    ("assist_force_rms_mg", "assist force RMS (m·g)"),
    ("assist_force_peak_mg", "assist force peak (m·g)"),
    ("assist_support_mean_mg", "assist mean vertical support (m·g)"),
    ("assist_torque_rms_nm", "assist torque RMS (N·m)"),
    ("assist_torque_peak_nm", "assist torque peak (N·m)"),
    ("root_residual_rms_mg", "inverse-dynamics root residual RMS (m·g)"),
    ("root_residual_peak_mg", "inverse-dynamics root residual peak (m·g)"),
    ("real_time_factor", "real-time factor"),
)


def assist_caption(rec: Any, i: int, mass_kg: float) -> list[str]:
    """Video caption line saying whether the assist acted at frame ``i`` of ``rec`` and how hard
    (force in N and as a share of body weight); empty for recordings without assist logs."""
    if "assist_weight" not in rec.extras:
        return []
    w = float(rec.extras["assist_weight"][i])
    if w <= 0:
        return ["assist: off"]
    f = float(np.linalg.norm(rec.extras["assist_force"][i]))
    tq = float(np.linalg.norm(rec.extras["assist_torque"][i]))
    return [f"assist: ON {f:.0f} N ({100 * f / (mass_kg * GRAVITY):.0f} % mg), {tq:.0f} N·m"]


@dataclass(frozen=True, eq=False)
class Comparison:
    """Kinematic and physical playback of one motion, with the metrics of each (same definitions).

    Attributes:
        motion: the motion played. humanoid, reference: its humanoid and kinematic reference.
        kinematic, physical: the two recordings. metrics: ``{"kinematic": {...}, "physical": {...}}``.
        assist: the physical playback's assist mode.
    """

    motion: Motion
    humanoid: Any
    reference: Any
    kinematic: Any
    physical: Any
    metrics: dict[str, dict[str, Any]]
    assist: str


def compare(motion: Motion, *, assist: str | None = None, mass_kg: float = 70.0, progress: bool = False,
            seconds: float | None = None, **physics: Any) -> Comparison:
    """Retarget ``motion``, play it kinematically and physically, and measure both over the same
    frames (its first ``seconds`` when given).

    The kinematic column adds the reference's inverse-dynamics root residual
    (:func:`simglove.metrics.reference_metrics`); the physical column tracking, assist, fall and speed
    figures (:func:`simglove.metrics.physical_metrics`). ``assist`` and ``physics`` (``balance``,
    ``push``, ...) go to :func:`simglove.sim.physical.play_physical`; ``assist=None``: ``off`` with a
    balance controller, else ``auto``.
    """
    from simglove.body import humanoid_for
    from simglove.body.retarget import retarget
    from simglove.metrics import motion_metrics, physical_metrics, reference_metrics
    from simglove.playback import trim
    from simglove.sim.kinematic import play_kinematic
    from simglove.sim.physical import default_assist, play_physical

    assist = default_assist(assist, physics.get("balance", False))
    motion = trim(motion, seconds)  # both columns: the same frames
    h, roles = humanoid_for(motion, mass_kg=mass_kg)
    ref = retarget(motion, h, roles)
    kin = play_kinematic(h, ref)
    phys = play_physical(h, ref, assist=assist, progress=progress, **physics)
    mk = motion_metrics(kin, h)
    mk.update(reference_metrics(h, ref))
    mp = physical_metrics(phys, ref, h)
    for m in (mk, mp):
        m["ground_offset_m"] = ref.ground_offset
    mp["assist_mode"] = assist
    return Comparison(motion, h, ref, kin, phys, {"kinematic": mk, "physical": mp}, assist)


def _fmt(v: Any) -> str:
    if v is None or isinstance(v, (bool, np.bool_, str)):
        return "–" if v is None else str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if abs(v) < 1e-9:
        return "0"
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:,.0f}"


def metrics_table(columns: dict[str, dict[str, Any]], rows: tuple[tuple[str, str], ...] = REPORT_ROWS,
                  ) -> str:
    """A Markdown table, one row per metric of ``rows`` present in a column, one column per playback."""
    names = list(columns)
    out = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key, label in rows:
        if any(key in c for c in columns.values()):
            out.append(f"| {label} | " + " | ".join(_fmt(columns[n].get(key)) for n in names) + " |")
    return "\n".join(out)


def render_side_by_side(
    cmp: Comparison, path: str | os.PathLike[str], *, fps: float = 30.0, width: int = 480,
    height: int = 360, progress: bool = False, camera: str = "track",
) -> int:
    """Kinematic (left) and physical (right) playback with the same camera, hstacked into one MP4;
    each half captioned with its mode and the time, the physical half with the assist state
    (:func:`assist_caption`). Returns the frame count."""
    import mujoco
    from tqdm import tqdm

    from simglove.render import VideoWriter, caption, make_renderer, render_rgb

    m = cmp.humanoid.model
    dk, dp = mujoco.MjData(m), mujoco.MjData(m)
    kin, phys = cmp.kinematic, cmp.physical
    n = int(np.floor(min(kin.times[-1], phys.times[-1]) * fps + 1e-9)) + 1
    r = make_renderer(m, width, height)
    mass = cmp.humanoid.total_mass
    try:
        with VideoWriter(path, fps) as vw:
            for i in tqdm(range(n), desc="render side by side", unit="frame", disable=not progress,
                          leave=False):
                t = i / fps
                ik = min(round(t * kin.fps), kin.n_frames - 1)
                ip = min(round(t * phys.fps), phys.n_frames - 1)
                dk.qpos[:] = kin.qpos[ik]
                dp.qpos[:] = phys.qpos[ip]
                mujoco.mj_forward(m, dk)
                mujoco.mj_forward(m, dp)
                fk = caption(render_rgb(r, dk, camera), ["kinematic playback", f"t = {t:5.2f} s"])
                lines = [f"physical playback (assist {cmp.assist})", *assist_caption(phys, ip, mass)]
                if phys.extras.get("fallen") is not None and phys.extras["fallen"][ip] > 0:
                    lines.append("FALLEN")
                fp = caption(render_rgb(r, dp, camera), [*lines, f"t = {t:5.2f} s"])
                vw.write(np.hstack([fk, fp]))
            return vw.n_frames
    finally:
        r.close()


def write_report(cmp: Comparison, path: str | os.PathLike[str], *, video: str | None = None,
                 figures: list[Path] | None = None) -> Path:
    """Markdown report of ``cmp``: what was played, the metrics table (kinematic vs physical), the
    assist and fall in words, links to the video and figures (relative to the report)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    mk, mp = cmp.metrics["kinematic"], cmp.metrics["physical"]
    fall = (f"fell at {mp['fall_time_s']:.2f} s ({mp['fall_cause']})" if mp.get("fell")
            else "did not fall")
    lines = [
        f"# Kinematic vs physical playback: {cmp.motion.name or 'motion'}", "",
        f"{cmp.motion.duration:.2f} s at {cmp.motion.fps:g} Hz, retargeted onto a "
        f"{cmp.humanoid.total_mass:.0f} kg humanoid. Physical playback: PD servos on every hinge, "
        f"gravity and contact, root assist `{cmp.assist}`.", "",
        f"The physical playback {fall}. The assist was active in "
        f"{100 * mp.get('assist_active_share', 0.0):.0f} % of the frames, with an RMS force of "
        f"{mp.get('assist_force_rms_mg', 0.0):.2f} m·g (peak {mp.get('assist_force_peak_mg', 0.0):.2f} "
        f"m·g) and an RMS torque of {mp.get('assist_torque_rms_nm', 0.0):.0f} N·m. The kinematic input "
        f"would need a root force of {mk.get('root_residual_rms_mg', 0.0):.2f} m·g RMS that no "
        "foot contact can supply (inverse dynamics).", "",
        metrics_table({"kinematic": mk, "physical": mp}), "",
        "Skate counts foot corners within the band in two successive 60 Hz frames; the 2 cm band also "
        "counts a swing foot skimming the floor, the 5 mm band only feet that touch. See "
        "`docs/physics.md` for the definitions, gains and thresholds.",
    ]
    if video:
        lines += ["", f"Video: [{Path(video).name}]({os.path.relpath(video, p.parent)})"]
    for f in figures or []:
        lines += ["", f"![{Path(f).stem}]({os.path.relpath(f, p.parent)})"]
    p.write_text("\n".join(lines) + "\n")
    return p
