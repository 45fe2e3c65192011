"""simglove: edit captured human motion with a data glove; play it back with MuJoCo physics.

Conventions (see ``docs/glossary.md``): SI units inside (metres, radians, seconds), Z up, quaternions
``wxyz`` as in MuJoCo; frame ``i`` of a motion or take at ``t = i / fps``.

The pipeline's entry points are importable from here (``import simglove as sg; sg.edit(...)``); each
is loaded on first use, so ``import simglove`` stays cheap. :data:`API` says where each one lives.
"""

import importlib
import os
from typing import Any

# Headless by default: MuJoCo reads MUJOCO_GL when it is first imported, so set it before any module
# imports mujoco. A user with a display (viewer) or another backend keeps their own setting.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from simglove.errors import SimgloveError

#: The top-level names, in the data flow's order, and the module each comes from: functions, then the
#: types they return.
API: dict[str, str] = {
    # motion in
    "load_motion": "simglove.playback", "builtin_walk": "simglove.motion.gait",
    "read_bvh": "simglove.motion.bvh", "write_bvh": "simglove.motion.bvh", "Motion": "simglove.motion.motion",
    # glove in
    "GloveTake": "simglove.glove.take", "load_take": "simglove.glove.take",
    "save_take": "simglove.glove.take", "open_source": "simglove.glove.source",
    "synthesize_take": "simglove.hand.synth", "HandPerformance": "simglove.hand.synth",
    "render_performance": "simglove.hand.video",
    # mapping
    "prepare_base": "simglove.pipeline", "Base": "simglove.pipeline", "glove_take": "simglove.pipeline",
    "capture_stage": "simglove.pipeline", "Capture": "simglove.mapping.capture",
    "edit": "simglove.pipeline", "Edit": "simglove.pipeline", "Mapping": "simglove.mapping.model",
    "save_mapping": "simglove.mapping.model", "load_mapping": "simglove.mapping.model",
    # playback, metrics, video
    "play": "simglove.playback", "Playback": "simglove.playback", "play_kinematic": "simglove.sim.kinematic",
    "play_physical": "simglove.sim.physical", "Recording": "simglove.sim.record",
    "QposTrajectory": "simglove.body.retarget", "SamplingConfig": "simglove.sim.sampling_config",
    "physical_metrics": "simglove.metrics", "compare": "simglove.sim.compare",
    "Comparison": "simglove.sim.compare", "write_report": "simglove.sim.compare",
    "render_side_by_side": "simglove.sim.compare", "render_recording": "simglove.playback",
    "export_recording_bvh": "simglove.playback",
}

__all__ = ["API", "SimgloveError", "__version__", *API]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    module = API.get(name)
    if module is None:
        raise AttributeError(f"module 'simglove' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # loaded once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(API))
