"""Render a :class:`~simglove.hand.synth.HandPerformance` to an H.264 MP4 (offscreen, ``MUJOCO_GL=egl``).

The camera follows the palm smoothly from the right-front; shadows and reflections are off (several
times faster on a CPU renderer). Needs the performance's ``qpos`` (``record_states=True``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from simglove.errors import RenderError

if TYPE_CHECKING:
    from simglove.hand.synth import HandPerformance

os.environ.setdefault("MUJOCO_GL", "egl")


def render_performance(
    perf: HandPerformance,
    path: str | os.PathLike[str],
    *,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    start_s: float = 0.0,
    duration_s: float | None = None,
    azimuth_deg: float = 140.0,
    elevation_deg: float = -20.0,
    distance_m: float = 0.36,
    captions: bool = True,
    progress: bool = False,
) -> Path:
    """Write ``perf`` (from ``start_s``, ``duration_s`` long; default all) as a video; returns the path.

    Raises:
        RenderError: no recorded states, an empty time window, or a GL/ffmpeg failure.
    """
    import mujoco

    from simglove.hand.model import load_hand_model
    from simglove.render import render_sequence

    if perf.qpos is None:
        raise RenderError("the performance has no recorded states; synthesise with record_states=True")
    if duration_s is not None and not (np.isfinite(duration_s) and duration_s > 0):
        raise RenderError(f"the video's duration must be positive, got {duration_s} s")
    t = perf.t
    end = float(t[-1]) if duration_s is None else min(float(t[-1]), start_s + duration_s)
    times = np.arange(start_s, end + 1e-9, 1.0 / fps)
    if times.size == 0:
        raise RenderError(f"nothing to render between {start_s} s and {end} s")
    hm = load_hand_model()
    m = hm.model
    rows = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    # Camera target: the palm, low-passed (~1 s) so the view glides instead of shaking.
    palm = perf.palm_pos[rows]
    alpha = min(1.0, 1.0 / (fps * 0.6))
    look = np.empty_like(palm)
    look[0] = palm[0]
    for i in range(1, len(palm)):
        look[i] = look[i - 1] + alpha * (palm[i] - look[i - 1])
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance = distance_m
    cam.azimuth = azimuth_deg
    cam.elevation = elevation_deg
    contacts = perf.contacts
    label = f"{perf.scenario.name} (seed {perf.seed})"

    def set_state(data: mujoco.MjData, i: int) -> list[str] | None:
        data.qpos[:] = perf.qpos[rows[i]]
        data.mocap_pos[0] = perf.qpos[rows[i], 0:3]
        data.mocap_quat[0] = perf.qpos[rows[i], 3:7]
        cam.lookat[:] = look[i] + np.array([0.0, 0.0, -0.04])
        if not captions:
            return None
        tm = float(times[i])
        down = [
            f for f in ("index", "middle")
            if np.any((contacts[f][:, 0] <= tm) & (tm < contacts[f][:, 1]))
        ]
        return [f"{label}  t = {tm:5.2f} s", "on desk: " + (", ".join(down) or "-")]

    out = Path(path)
    try:
        render_sequence(
            m, len(times), set_state, out, fps=fps, width=width, height=height,
            camera=cam,  # type: ignore[arg-type]  # update_scene takes an MjvCamera too
            progress=progress, desc="hand",
        )
    except RenderError:
        raise
    except Exception as err:  # ffmpeg / GL failures surface as plain exceptions
        raise RenderError(f"rendering {out} failed: {err}") from err
    return out
