"""Reports: one Markdown page and one JSON file that say what was done and what came out."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

#: Metrics shown in the comparison table, with their labels; others stay in the JSON.
TABLE_ROWS: tuple[tuple[str, str], ...] = (
    ("foot_skate_touch_mm_per_frame", "foot skate, touching (mm/frame, 5 mm band)"),
    ("foot_skate_mm_per_frame", "foot skate, near the floor (mm/frame, 2 cm band)"),
    ("skate_ratio_touch", "skate ratio, touching"),
    ("penetration_max_mm", "penetration max (mm)"),
    ("float_mean_mm", "float mean (mm)"),
    ("flight_phases", "flight phases"),
    ("flight_time_mean_ms", "flight time mean (ms)"),
    ("flight_time_max_ms", "flight time max (ms)"),
    ("jitter_rad_per_s2", "jitter (rad/s²)"),
    ("tracking_rms_deg", "joint tracking RMS (deg)"),
    ("mpjpe_mm", "MPJPE (mm)"),
    ("lean_ratio", "lean / expected (v·ω/g)"),
    ("fell", "fell"),
    ("assist_force_rms_mg", "assist force RMS (m·g)"),
    ("assist_force_peak_mg", "assist force peak (m·g)"),
    ("assist_active_share", "assist active share"),
    ("root_residual_rms_mg", "inverse-dynamics root residual RMS (m·g)"),
    ("real_time_factor", "real-time factor"),
)


def _fmt(v: Any) -> str:
    if v is None:  # a figure that does not apply (no turns to lean in, no fall)
        return "–"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if abs(v) < 1e-6:
            return "0"
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:,.0f}"
    return str(v)


def metrics_table(columns: dict[str, dict[str, Any]]) -> str:
    """A Markdown table: one row per known metric present in any column, one column per playback."""
    names = list(columns)
    lines = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key, label in TABLE_ROWS:
        if any(key in c for c in columns.values()):
            lines.append(f"| {label} | " + " | ".join(_fmt(columns[n].get(key, "–")) for n in names) + " |")
    return "\n".join(lines)


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_report(
    folder: str | os.PathLike[str], *, title: str, steps: list[str],
    tables: dict[str, str], figures: list[Path], data: dict[str, Any],
) -> tuple[Path, Path]:
    """Write ``report.md`` (steps, tables, figures as relative links) and ``report.json`` (``data``)."""
    out = Path(folder)
    md = [f"# {title}", "", "## What was done", ""]
    md += [f"{i}. {s}" for i, s in enumerate(steps, 1)]
    for heading, table in tables.items():
        md += ["", f"## {heading}", "", table]
    if figures:
        md += ["", "## Figures", ""]
        md += [f"![{p.stem}]({os.path.relpath(p, out)})" for p in figures]
    from simglove.errors import OutputError

    blob = json.dumps(data, indent=2, default=_jsonable) + "\n"
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.md").write_text("\n".join(md) + "\n")
        (out / "report.json").write_text(blob)
    except OSError as err:
        raise OutputError(f"cannot write the report in {out}: {err.strerror or err}") from None
    return out / "report.md", out / "report.json"
