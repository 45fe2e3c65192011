"""The playback pipeline: motion in, recording out, then metrics, video and BVH.

This is the glue the CLI calls; each step is a library function that can be used on its own.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simglove.body import Humanoid, humanoid_for
from simglove.body.export import qpos_to_motion
from simglove.body.retarget import QposTrajectory, fk_errors, retarget
from simglove.errors import ValidationError, is_number, unknown_choice
from simglove.metrics import motion_metrics, reference_metrics
from simglove.motion.motion import Motion
from simglove.sim.kinematic import play_kinematic
from simglove.sim.record import Recording

BUILTIN_MOTIONS = ("builtin:walk",)
MODES = ("kinematic", "physical")


#: Standing heights (m) of a person; a BVH read outside them most likely has the wrong length unit.
PERSON_HEIGHT_M = (1.0, 2.3)


def load_motion(spec: str, *, length_unit: str | float | None = None,
                notes: list[str] | None = None) -> Motion:
    """``builtin:walk`` (optionally ``builtin:walk?speed=1.5&cadence=120``: m/s, steps/min, s, Hz, m) or
    a BVH path. ``notes``, if given, gets what reading a BVH inferred or tolerated, a line each: its
    unit and standing height, the parser's warnings, a dropped reference frame, and a warning when
    the height is outside :data:`PERSON_HEIGHT_M` (the wrong ``length_unit``)."""
    if spec.startswith("builtin:"):
        from simglove.motion.gait import builtin_walk

        if length_unit is not None and notes is not None:
            notes.append(f"note: {spec} is built in (metres): the length unit {length_unit} is for BVH files")

        name, _, query = spec.partition("?")
        if name not in BUILTIN_MOTIONS:
            raise ValidationError(unknown_choice("built-in motion", name, BUILTIN_MOTIONS))
        kwargs: dict[str, float] = {}
        for item in filter(None, query.split("&")):
            k, _, v = item.partition("=")
            if k not in ("speed", "cadence", "duration", "fps", "height"):
                raise ValidationError(unknown_choice("builtin:walk parameter", k,
                                                     ("speed", "cadence", "duration", "fps", "height")))
            try:
                kwargs[k] = float(v)
            except ValueError:
                raise ValidationError(f"builtin:walk parameter {k}={v!r} is not a number") from None
        return builtin_walk(**kwargs)
    from simglove.motion.bvh import read_bvh

    res = read_bvh(spec, length_unit=length_unit)
    motion = drop_reference_frame(res.motion)
    if notes is not None:
        how = "inferred from its height" if res.unit_inferred else "as given"
        notes.append(f"{spec}: unit {res.unit_name} ({how}), standing height {res.height_m:.2f} m, "
                     f"{res.motion.n_frames} frames at {res.motion.fps:g} Hz")
        notes.extend(f"{spec}: {w}" for w in res.warnings)
        if motion.n_frames < res.motion.n_frames:
            notes.append(f"{spec}: frame 0 is a reference pose (a T-pose), not part of the take: dropped")
        lo, hi = PERSON_HEIGHT_M
        if not lo <= res.height_m <= hi:
            notes.append(f"warning: {spec}: a standing height of {res.height_m:.2f} m is not a person's "
                         f"({lo:g}-{hi:g} m): check the length unit (--unit m, cm, mm, inch or cmu)")
    return motion


#: Largest joint rotation (rad) between the first two frames beyond which frame 0 is a reference pose.
REFERENCE_JUMP_RAD = np.radians(45.0)


def _max_jump(motion: Motion, i: int) -> float:
    q0, q1 = motion.rotations[i], motion.rotations[i + 1]
    return float(np.max(2.0 * np.arccos(np.clip(np.abs(np.sum(q0 * q1, axis=-1)), 0.0, 1.0))))


def drop_reference_frame(motion: Motion) -> Motion:
    """Drop a leading reference pose (CMU's BVH start with a T-pose frame that is not part of the take):
    frame 0 goes when some joint turns more than :data:`REFERENCE_JUMP_RAD` from frame 0 to 1 and at
    least five times more than it ever does between the next frames — a jump no body makes."""
    if motion.n_frames < 12:
        return motion
    first = _max_jump(motion, 0)
    later = max(_max_jump(motion, i) for i in range(1, 11))
    return motion.slice(1) if first > REFERENCE_JUMP_RAD and first > 5.0 * later else motion


def trim(motion: Motion, seconds: float | None) -> Motion:
    """The first ``seconds`` of ``motion`` (all of it when ``None``)."""
    if seconds is None:
        return motion
    if not is_number(seconds) or seconds <= 0:
        raise ValidationError(f"--seconds must be a positive number of seconds, got {seconds!r}")
    n = min(motion.n_frames, int(np.floor(seconds * motion.fps + 1e-9)) + 1)
    return motion.slice(0, max(n, 2))


@dataclass(frozen=True, eq=False)
class Playback:
    """A played motion: the humanoid, its reference trajectory, the recording and its metrics."""

    motion: Motion
    humanoid: Humanoid
    reference: QposTrajectory
    recording: Recording
    metrics: dict[str, Any]

    def render(self, path: str | os.PathLike[str], **kwargs: Any) -> int:
        """:func:`render_recording` of this playback (``kwargs``: ``fps``, ``width``, ``height``,
        ``progress``, ``label``); returns the frame count."""
        return render_recording(self, path, **kwargs)

    def export_bvh(self, path: str | os.PathLike[str]) -> None:
        """:func:`export_recording_bvh` of what was played, named after the motion."""
        export_recording_bvh(self.humanoid, self.recording, path, self.motion.name)


def play(motion: Motion, *, mode: str = "kinematic", mass_kg: float = 70.0, seconds: float | None = None,
         **physics: Any) -> Playback:
    """Retarget ``motion`` (its first ``seconds`` when given) onto a humanoid of its proportions and
    play it: ``mode`` ``kinematic`` (the clip as it is) or ``physical`` (``physics`` go to
    :func:`simglove.sim.physical.play_physical`: ``assist``, ``balance``, ``push``, ...). The
    :class:`Playback` holds the humanoid, the reference, the :class:`~simglove.sim.record.Recording`
    and ``metrics`` (:mod:`simglove.metrics` defines every key; units in the names)."""
    motion = trim(motion, seconds)
    if mode not in MODES:
        raise ValidationError(unknown_choice("mode", mode, MODES))
    if mode == "kinematic" and physics:
        raise ValidationError(f"physics options ({', '.join(sorted(physics))}) are for mode='physical'; "
                              f"kinematic playback takes none")
    h, roles = humanoid_for(motion, mass_kg=mass_kg)
    ref = retarget(motion, h, roles)
    if mode == "kinematic":
        rec = play_kinematic(h, ref)
    else:
        from simglove.sim.physical import play_physical

        rec = play_physical(h, ref, **physics)
    if mode == "physical":
        from simglove.metrics import physical_metrics

        metrics = physical_metrics(rec, ref, h)
    else:  # the figures any playback has, and how unphysical the clip is (compare's kinematic column)
        metrics = motion_metrics(rec, h)
        metrics.update(reference_metrics(h, ref))
    metrics["ground_offset_m"] = ref.ground_offset
    # How well the humanoid reproduces the clip's own joints (the retargeting's loss: 1-DoF knee,
    # elbow and toe, one lumbar joint), against the clip's BVH forward kinematics.
    errs = fk_errors(motion, h, roles, ref)
    metrics["retarget_error_mean_mm"] = 1000.0 * float(np.mean([e[0] for e in errs.values()]))
    metrics["retarget_error_max_mm"] = 1000.0 * float(np.max([e[1] for e in errs.values()]))
    return Playback(motion, h, ref, rec, metrics)


def render_recording(
    pb: Playback | Recording, path: str | os.PathLike[str], *, humanoid: Humanoid | None = None,
    fps: float = 30.0, width: int = 640, height: int = 480, progress: bool = True, label: str | None = None,
) -> int:
    """Render a playback's recording (``pb`` a :class:`Playback`, or a :class:`Recording` from
    ``play_physical`` / ``play_kinematic`` with the ``humanoid`` it was played on) to an MP4 of ``fps``
    frames per second, ``width`` x ``height`` pixels, with the tracking camera; returns the frame
    count."""
    from simglove.render import render_sequence

    if isinstance(pb, Playback):
        rec, h = pb.recording, pb.humanoid
    elif isinstance(pb, Recording) and humanoid is not None:
        rec, h = pb, humanoid
    else:
        raise ValidationError(f"render_recording takes a Playback (from play) or a Recording with the "
                              f"humanoid= it was played on (e.g. base.humanoid), got {type(pb).__name__}"
                              f"{' without humanoid=' if isinstance(pb, Recording) else ''}")
    n = int(np.floor(rec.times[-1] * fps + 1e-9)) + 1
    idx = np.minimum(np.rint(np.arange(n) / fps * rec.fps).astype(int), rec.n_frames - 1)

    from simglove.sim.compare import assist_caption

    def pose(data: Any, i: int) -> list[str] | None:
        data.qpos[:] = rec.qpos[idx[i]]
        lines = [label] if label else []
        lines += assist_caption(rec, int(idx[i]), h.total_mass)
        return [*lines, f"t = {idx[i] / rec.fps:5.2f} s"] if lines else None

    return render_sequence(h.model, n, pose, path, fps=fps, width=width, height=height,
                           camera="track", progress=progress, desc=f"render {Path(path).name}")


def export_recording_bvh(
    humanoid: Humanoid, rec: Recording, path: str | os.PathLike[str], name: str = ""
) -> None:
    """Write what was played as BVH (Y up, centimetres, CMU/Mixamo joint names)."""
    from simglove.motion.bvh import write_bvh

    write_bvh(qpos_to_motion(humanoid, rec.qpos, rec.fps, name=name), path)


def write_json(obj: Any, path: str | os.PathLike[str]) -> None:
    """Write ``obj`` as indented JSON (numpy scalars and arrays converted)."""

    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")

    from simglove.errors import OutputError

    p = Path(path)
    text = json.dumps(obj, indent=2, default=default) + "\n"
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    except OSError as err:
        raise OutputError(f"cannot write {p}: {err.strerror or err}") from None
