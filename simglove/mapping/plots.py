"""Figures of the capture and reproduction stages, after the paper's Figs. 5, 6, 7 and 9 (matplotlib PNG)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES
from simglove.glove.source import FINGERS
from simglove.glove.take import GloveTake
from simglove.mapping.capture import BaseSignals, Capture
from simglove.mapping.curves import rescale_curve


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path) -> Path:
    """Lay out, write as PNG and close ``fig``; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _name(f: str, j: str) -> str:
    return f"{f}-{j}".replace("_", "-")


def fig5(cap: Capture, take: GloveTake, base: BaseSignals, folder: str | os.PathLike[str]) -> list[Path]:
    """Per pair: (a) the finger's trajectory, (b) the joint's, (c) rising and (d) falling mapping curves."""
    return [fig5_pair(cap, take, base, pair, folder) for pair in cap.pairs]


def fig5_pair(cap: Capture, take: GloveTake, base: BaseSignals, pair: tuple[str, str],
              folder: str | os.PathLike[str]) -> Path:
    """:func:`fig5` of one ``(finger, joint)`` pair of ``cap``; returns the PNG's path."""
    plt = _plt()
    f, j = pair
    pf = cap.pairs[pair]
    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    fs = cap.finger_smooth[f]
    ax[0, 0].plot(take.t, np.asarray(take.flex)[:, FINGERS.index(f)], lw=0.6, color="0.6", label="raw")
    ax[0, 0].plot(fs.t, fs.x_smooth, lw=1.5, label=f"smoothed ({fs.method}, {fs.n_harmonics} harmonics)")
    ax[0, 0].set(title=f"(a) {f} finger", xlabel="t (s)", ylabel="flex")
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].plot(base.t, np.degrees(base.angle(j)), lw=0.6, color="0.6", label="base")
    ax[0, 1].plot(pf.joint_smooth.t, np.degrees(pf.joint_smooth.x_smooth), lw=1.5, label="smoothed")
    ax[0, 1].set(title=f"(b) {j}", xlabel="t (s)", ylabel="deg")
    ax[0, 1].legend(fontsize=7)
    for a, d, lab in ((ax[1, 0], "rising", "(c) incremental"), (ax[1, 1], "falling", "(d) decremental")):
        xs, ys = pf.samples[d]
        a.plot(xs, np.degrees(ys), ".", ms=2, color="0.7", label="samples")
        c = pf.curves[d]
        xx = np.linspace(*c.domain, 200)
        a.plot(xx, np.degrees(c(xx)), lw=2, label="B-spline")
        a.set(title=f"{lab} ({d})", xlabel=f"{f} flex", ylabel=f"{j} (deg)")
        a.legend(fontsize=7)
    return _save(plt, fig, Path(folder) / f"fig5-{_name(f, j)}.png")


def fig6(cap: Capture, folder: str | os.PathLike[str], widen: float = 1.4) -> list[Path]:
    """Per pair: the original mapping (solid) and the Eq. (1) rescaling for a finger range ``widen``
    times wider (dashed), both directions."""
    return [fig6_pair(cap, pair, folder, widen) for pair in cap.pairs]


def fig6_pair(cap: Capture, pair: tuple[str, str], folder: str | os.PathLike[str],
              widen: float = 1.4) -> Path:
    """:func:`fig6` of one ``(finger, joint)`` pair of ``cap``; returns the PNG's path."""
    plt = _plt()
    f, j = pair
    pf = cap.pairs[pair]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for a, d in zip(ax, ("rising", "falling"), strict=True):
        c = pf.curves[d]
        x0, x1 = c.domain
        mid, half = 0.5 * (x0 + x1), 0.5 * (x1 - x0) * widen
        r = rescale_curve(c, mid - half, mid + half, hard_limits=c.limits)
        xx = np.linspace(x0, x1, 200)
        XX = np.linspace(mid - half, mid + half, 200)
        a.plot(xx, np.degrees(c(xx)), lw=2, label="original")
        a.plot(XX, np.degrees(r(XX)), "--", lw=2, label=f"rescaled (range x{widen:g})")
        a.set(title=f"{f} → {j}, {d}", xlabel="flex", ylabel="deg")
        a.legend(fontsize=7)
    return _save(plt, fig, Path(folder) / f"fig6-{_name(f, j)}.png")


def fig_trajectories(
    base: BaseSignals, t_edit: NDArray[np.float64], poses: NDArray[np.float64],
    path: str | os.PathLike[str], joints: tuple[str, ...] = (
        "left_hip_flex", "right_hip_flex", "left_knee", "right_knee", "left_shoulder_flex",
        "right_shoulder_flex"),
    title: str = "edited",
) -> Path:
    """Figs. 7/9: joint trajectories of the base motion and the edited one."""
    plt = _plt()
    fig, ax = plt.subplots(len(joints), 1, figsize=(10, 1.8 * len(joints)), sharex=True)
    for a, j in zip(ax, joints, strict=True):
        a.plot(base.t, np.degrees(base.angle(j)), lw=1, label="base")
        a.plot(t_edit, np.degrees(poses[:, 7 + JOINT_NAMES.index(j)]), lw=1, label=title)
        a.set_ylabel(f"{j}\n(deg)", fontsize=7)
    ax[0].legend(fontsize=7, loc="upper right")
    ax[-1].set_xlabel("t (s)")
    return _save(plt, fig, Path(path))


def capture_figures(
    cap: Capture, take: GloveTake, base: BaseSignals, folder: str | os.PathLike[str],
    progress: bool = False,
) -> list[Path]:
    """Figs. 5 and 6 for every mapped pair into ``folder`` (all Fig. 5s, then all Fig. 6s); ``progress``:
    a bar on stderr, a step per figure."""
    from tqdm import tqdm

    Path(folder).mkdir(parents=True, exist_ok=True)
    pairs = list(cap.pairs)
    with tqdm(total=2 * len(pairs), desc="capture figures", unit="figure", disable=not progress,
              leave=False) as bar:
        out = []
        for draw in (lambda p: fig5_pair(cap, take, base, p, folder), lambda p: fig6_pair(cap, p, folder)):
            for p in pairs:
                out.append(draw(p))
                bar.update()
    return out
