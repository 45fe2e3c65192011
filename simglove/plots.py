"""Figures of playbacks (PNG, matplotlib Agg): foot heights and skate, lean against the expected lean,
and the root assist over time. Each function takes any number of labelled recordings, so kinematic and
physical playback (or two physical runs) share one set of axes.

Mapping figures live in :mod:`simglove.mapping.plots`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from simglove.canonical import GRAVITY, SIDES
from simglove.lean import lean_series
from simglove.metrics import foot_series

_STYLE = {"kinematic": "-", "physical": "-"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    _pyplot().close(fig)
    return p


def plot_feet(recs: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Lowest point of each foot (mm) and in-contact skate (mm per 60 Hz frame) over time, one line per
    recording and foot."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for name, rec in recs.items():
        s = foot_series(rec.feet, rec.fps)
        for k, side in enumerate(SIDES):
            axes[k].plot(s["t"], s["height"][:, k] * 1000.0, _STYLE.get(name, "-"), lw=1,
                         label=f"{name}")
            axes[2].plot(s["t"][1:], s["skate"][:, k], ".", ms=2, label=f"{name} {side}")
    for k, side in enumerate(SIDES):
        axes[k].axhline(20.0, color="0.6", lw=0.7, ls="--")
        axes[k].axhline(0.0, color="0.3", lw=0.7)
        axes[k].set_ylabel(f"{side} foot lowest (mm)")
        axes[k].legend(loc="upper right", fontsize=8)
    axes[2].axhline(2.0, color="0.6", lw=0.7, ls="--")
    axes[2].set_ylim(0.0, 20.0)  # swing feet skimming the band go off the top
    axes[2].set_ylabel("skate (mm/frame, ≤ 20 shown)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(loc="upper right", fontsize=7, ncol=2)
    axes[0].set_title("Foot heights (2 cm contact band dashed) and in-contact skate")
    return _save(fig, path)


def plot_lean(recs: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Whole-body lean against the expected ``atan(v·ω/g)`` over time (deg), turns shaded."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    shaded = False
    for name, rec in recs.items():
        s = lean_series(rec.com, rec.feet, rec.fps)
        ax.plot(s["t"], np.degrees(s["lean"]), lw=1.2, label=f"{name}: lean")
        if not shaded:
            ax.plot(s["t"], np.degrees(s["expected"]), "k--", lw=1, label="expected atan(v·ω/g)")
            turning = s["turning"]
            if turning.any():
                ax.fill_between(s["t"], 0, 1, where=turning, color="0.9", transform=ax.get_xaxis_transform(),
                                label="in a turn")
            shaded = True
    ax.set_xlabel("time (s)")
    ax.set_ylabel("lean, + left (deg)")
    ax.set_title("Lean in turns vs the lean a steady turn needs")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_assist(recs: Mapping[str, Any], path: str | os.PathLike[str], mass_kg: float) -> Path:
    """Assist force (share of m·g), torque (N·m) and weight over time, for recordings that log it."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    mg = mass_kg * GRAVITY
    for name, rec in recs.items():
        if "assist_force" not in rec.extras:
            continue
        t = rec.times
        axes[0].plot(t, np.linalg.norm(rec.extras["assist_force"], axis=1) / mg, lw=1, label=f"{name} |F|")
        axes[0].plot(t, rec.extras["assist_force"][:, 2] / mg, lw=0.8, alpha=0.7, label=f"{name} Fz")
        axes[1].plot(t, np.linalg.norm(rec.extras["assist_torque"], axis=1), lw=1, label=name)
        axes[2].plot(t, rec.extras["assist_weight"], lw=1, label=name)
        fallen = np.flatnonzero(rec.extras.get("fallen", np.zeros(1)) > 0)
        if fallen.size:
            for ax in axes:
                ax.axvline(t[fallen[0]], color="r", lw=1, ls=":")
    axes[0].set_ylabel("force (m·g)")
    axes[1].set_ylabel("torque (N·m)")
    axes[2].set_ylabel("weight")
    axes[2].set_ylim(-0.05, 1.05)
    axes[2].set_xlabel("time (s)")
    axes[0].set_title("Root assist (every newton it applied); a red line marks a fall")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def comparison_figures(cmp: Any, folder: str | os.PathLike[str], stem: str = "compare") -> list[Path]:
    """The three figures of a :class:`simglove.sim.compare.Comparison` into ``folder``."""
    out = Path(folder)
    recs = {"kinematic": cmp.kinematic, "physical": cmp.physical}
    return [
        plot_feet(recs, out / f"{stem}-feet.png"),
        plot_lean(recs, out / f"{stem}-lean.png"),
        plot_assist({"physical": cmp.physical}, out / f"{stem}-assist.png", cmp.humanoid.total_mass),
    ]
