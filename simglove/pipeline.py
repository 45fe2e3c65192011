"""The editing pipeline end to end: base motion → mimic take → capture → performance → edited motion.

Glue between the rooms (motion, body, hand, glove, mapping, sim); every step is a library call the CLI,
the demo and the regression command share.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.body import Humanoid, humanoid_for
from simglove.body.export import qpos_to_motion
from simglove.body.retarget import QposTrajectory, retarget
from simglove.canonical import JOINT_NAMES
from simglove.glove.take import GloveTake, load_take
from simglove.mapping.capture import BaseSignals, Capture, capture
from simglove.mapping.model import Mapping
from simglove.mapping.performance import PERFORM_BLOCK, Performance, perform_take
from simglove.motion.motion import Motion
from simglove.motion.rotations import quat_rotate

F = NDArray[np.float64]

#: Length (s) of the base motion the virtual hand mimics in the capture stage: about eighteen gait
#: cycles. Fewer (12 s) fits measurably worse curves; the price of 20 s is that the mimic's wrist path
#: is squeezed to fit the desk, so the wrist → root scale (and the edited motions' speed) comes out
#: about 1.4 times the body-stride / finger-stride ratio.
CAPTURE_SECONDS = 20.0


@dataclass(frozen=True, eq=False)
class Base:
    """A base motion prepared for editing: its humanoid, trajectory and capture signals."""

    motion: Motion
    humanoid: Humanoid
    trajectory: QposTrajectory
    signals: BaseSignals


#: The longest loop (s) :func:`loop_trajectory` builds: an hour of motion.
MAX_LOOP_S = 3600.0


def loop_trajectory(h: Humanoid, traj: QposTrajectory, min_seconds: float) -> QposTrajectory:
    """Play a short clip in a loop, as an animator watching it would see it: whole gait cycles from
    the first to the last pit of the left hip's flexion, repeated (the root carried on by one loop's
    travel each time) until at least ``min_seconds`` long. Longer trajectories are returned as is."""
    from scipy.signal import find_peaks

    from simglove.errors import MappingError, ValidationError, is_number

    if not is_number(min_seconds) or not 0 < min_seconds <= MAX_LOOP_S:
        raise ValidationError(f"loop_seconds must be a number of seconds in (0, {MAX_LOOP_S:g}], got "
                              f"{min_seconds!r}")
    if traj.n_frames / traj.fps >= min_seconds:
        return traj
    hip = traj.qpos[:, h.hinge_qpos[JOINT_NAMES.index("left_hip_flex")]]
    pits, _ = find_peaks(-hip, distance=max(1, int(0.5 * traj.fps)), prominence=np.radians(10.0))
    if pits.size < 2:
        raise MappingError("base motion: fewer than two gait cycles' worth of hip flexion to loop; "
                           "a capture needs a periodic motion")
    a, b = int(pits[0]), int(pits[-1])
    seg = traj.qpos[a:b]
    step = traj.qpos[b, 0:2] - traj.qpos[a, 0:2]
    n = int(np.ceil(min_seconds * traj.fps / (b - a)))
    reps = [seg.copy() for _ in range(n)]
    for k, r in enumerate(reps):
        r[:, 0:2] += k * step
    return QposTrajectory(qpos=np.concatenate(reps), fps=traj.fps, ground_offset=traj.ground_offset)


def prepare_base(motion: Motion, *, mass_kg: float = 70.0, loop_seconds: float | None = None) -> Base:
    """Retarget ``motion`` onto its humanoid and extract the capture-stage signals.

    ``loop_seconds``: play a shorter clip in a loop to at least this long (:func:`loop_trajectory`).
    """
    h, roles = humanoid_for(motion, mass_kg=mass_kg)
    traj = retarget(motion, h, roles)
    if loop_seconds is not None:
        traj = loop_trajectory(h, traj, loop_seconds)
    sig = BaseSignals(t=np.arange(traj.n_frames) / traj.fps, hinges=traj.qpos[:, h.hinge_qpos],
                      root_pos=traj.qpos[:, 0:3], root_quat=traj.qpos[:, 3:7], name=motion.name)
    return Base(motion, h, traj, sig)


def mimic_reference(base: Base):
    """What the animator sees of the base motion: hip flexion per leg, the root path and heading."""
    from simglove.hand import MimicReference

    s = base.signals
    fwd = quat_rotate(s.root_quat, np.array([1.0, 0.0, 0.0]))
    return MimicReference(t=s.t, left_hip_flex=s.angle("left_hip_flex"),
                          right_hip_flex=s.angle("right_hip_flex"), root_pos=s.root_pos,
                          root_yaw=np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0])), name=base.motion.name)


def glove_take(spec: str, *, base: Base | None = None, seed: int | None = None,
               duration_s: float | None = None) -> GloveTake:
    """A take from ``PATH.npz``, ``PATH.csv`` or ``virtual:SCENARIO`` (a mimic scenario mimics ``base``);
    ``duration_s``: the virtual hand performs that long, a file's take is cut to its first
    ``duration_s`` seconds."""
    if spec.startswith("virtual:"):
        from simglove.hand import load_scenario, synthesize_take

        sc = load_scenario(spec.split(":", 1)[1])
        ref = mimic_reference(base) if (base is not None and sc.mode == "mimic") else None
        return synthesize_take(sc, reference=ref, seed=seed, duration_s=duration_s).take
    take = load_take(spec.removeprefix("file:"))
    return take if duration_s is None else take.first_seconds(duration_s)


def _checked(base: Base, take: object, what: str) -> GloveTake:
    """``take`` as a :class:`GloveTake` (a virtual hand's :class:`~simglove.hand.HandPerformance` gives
    its ``take``), or :class:`ValidationError` naming what ``what`` needs."""
    from simglove.errors import ValidationError

    if not isinstance(base, Base):
        raise ValidationError(f"{what} needs a Base (prepare_base(motion)) first, got {type(base).__name__}")
    take = getattr(take, "take", take)  # a HandPerformance (synthesize_take) holds its take
    if not isinstance(take, GloveTake):
        raise ValidationError(f"{what} needs a GloveTake (glove_take, load_take, synthesize_take(...).take), "
                              f"got {type(take).__name__}")
    return take


def capture_stage(base: Base, take: GloveTake, **kwargs: object) -> Capture:
    """The capture stage (:func:`simglove.mapping.capture.capture`) on a prepared base motion and a take
    that mimics it; returns a :class:`~simglove.mapping.capture.Capture`, whose ``mapping`` the edit
    plays through. ``kwargs``: ``topology`` (finger → joints), ``settings`` (smoothing),
    ``expected_lag`` (s the hand trails the motion it mimics), ``provenance`` (dict stored in the
    mapping), ``data_residual`` (learn the residual lookup, default True)."""
    return capture(base.signals, _checked(base, take, "capture_stage"), **kwargs)  # type: ignore[arg-type]


def poses_to_qpos(h: Humanoid, poses: F) -> F:
    """``(T, nq)`` humanoid coordinates from mapper poses (root 7 + hinges in JOINT_NAMES order)."""
    q = np.zeros((poses.shape[0], h.model.nq))
    q[:, 0:7] = poses[:, 0:7]
    q[:, h.hinge_qpos] = poses[:, 7:]
    return q


ROOT_MODES = ("feet", "wrist")
#: Cut-off (Hz) of the zero-phase low-pass on the edited joint angles: Winter's 6 Hz for gait kinematics
#: (*Biomechanics and Motor Control of Human Movement*, 4th ed., ch. 3). It removes what the mapping
#: adds above a gait's harmonics: the glove's 6-bit steps, held curve ends, the corners of switches.
SMOOTH_HZ = 6.0


@dataclass(frozen=True, eq=False)
class Edit:
    """An edited motion.

    Attributes:
        performance: the mapper's output frame by frame.
        trajectory: the humanoid trajectory (root per ``root``: foot-locked or the paper's wrist root).
        motion: the exportable :class:`Motion` of ``trajectory``.
        wrist_trajectory: the same with the paper's wrist-driven root (for the kinematic comparison).
    """

    performance: Performance
    trajectory: QposTrajectory
    motion: Motion
    wrist_trajectory: QposTrajectory


def edit(
    base: Base, mapping: Mapping, take: GloveTake, *, seconds: float | None = None, root: str = "feet",
    block: int | None = PERFORM_BLOCK, smooth_hz: float | None = SMOOTH_HZ, ballistic: bool = False,
    hops: bool | None = None, runs: bool | None = False,
) -> Edit:
    """The reproduction stage: ``take`` through ``mapping`` onto ``base``'s humanoid.

    ``root``: ``feet`` (default) solves the root from the supporting foot (:func:`foot_lock`: no foot
    sliding, the wrist steers and lifts); ``wrist`` is the paper's root, the scaled wrist path.
    ``block``: as :func:`~simglove.mapping.performance.perform_take` (``None`` maps frame by frame, as live
    input would, and times each frame: use it where the per-frame latency is reported).
    ``smooth_hz``: the joint angles (not the root) are low-passed at this cut-off, zero-phase
    (:func:`lowpass`, offline: the edit sees the whole take), before the root is solved; ``None`` keeps
    the mapper's output as it is. ``performance`` always holds the unfiltered mapper output.
    ``ballistic``: the foot-locked root flies free-fall arcs where the wrist lifts the body
    (:func:`~simglove.body.footlock.ballistic_flights`; off by default, ``docs/physics.md``).
    ``hops``: with ``root="feet"``, rebuild a two-footed hop around a ballistic body over fixed feet
    (:func:`~simglove.body.hops.consistent_hops`): ``None`` (default) where
    :func:`~simglove.body.hops.two_footed` finds one (legs in phase, real flights; a hop the legs
    cannot be solved for keeps the foot-locked edit, with a warning), ``True`` always (raising
    :class:`~simglove.errors.HopFitError` there), ``False`` never.
    ``runs``: rebuild a run around alternating single-leg stances and ballistic flights
    (:func:`~simglove.body.runs.consistent_runs`): ``None`` where :func:`~simglove.body.runs.running`
    finds one (legs in anti-phase at a run's stride frequency; a hop is never a run), ``True`` always,
    ``False`` (the default) never. The rebuilt run is what assist-free playback needs (the foot-locked
    one falls within 3 s); with the root assist on (``auto``) the foot-locked run measures better,
    because the assist carries it through flights of 91-94 ms against the rebuilt one's 44-50
    (``docs/physics.md``, *Runs rebuilt physically*).
    """
    from simglove.body.footlock import foot_lock
    from simglove.body.hops import consistent_hops, two_footed
    from simglove.body.runs import consistent_runs, running
    from simglove.errors import HopFitError, RunFitError, ValidationError, unknown_choice

    take = _checked(base, take, "edit")
    if not isinstance(mapping, Mapping):
        raise ValidationError(f"edit needs a Mapping (capture_stage(...).mapping or load_mapping), got "
                              f"{type(mapping).__name__}")
    if root not in ROOT_MODES:
        raise ValidationError(unknown_choice("root mode", root, ROOT_MODES))
    perf = perform_take(mapping, take, seconds=seconds, block=block)
    fps = perf.rate_hz
    if perf.t.shape[0] < 2 or perf.t[-1] < 1.0 / fps:
        from simglove.errors import MappingError
        from simglove.mapping.online import tracker_frames

        delay = tracker_frames(fps)[1]
        raise MappingError(f"the performance is too short to edit: the mapper answers {delay} frames "
                           f"late ({delay / fps:.3f} s), so a take needs more than {delay + 1} "
                           f"frames (got {take.n_frames}{'' if seconds is None else f', seconds={seconds}'})")
    # Resample onto a uniform clock: glove frames carry measured times, BVH needs a fixed frame time.
    t_u = np.arange(int(np.floor(perf.t[-1] * fps + 1e-9)) + 1) / fps
    poses = np.stack([np.interp(t_u, perf.t, perf.poses[:, i]) for i in range(perf.poses.shape[1])], 1)
    poses[:, 3:7] /= np.linalg.norm(poses[:, 3:7], axis=1, keepdims=True)
    if smooth_hz is not None:
        poses[:, 7:] = lowpass(poses[:, 7:], fps, smooth_hz)
    wrist = QposTrajectory(qpos=poses_to_qpos(base.humanoid, poses), fps=fps)
    traj = wrist
    if root == "feet":
        lift = np.interp(t_u, perf.t, perf.lift)
        locked = foot_lock(base.humanoid, wrist.qpos, fps, lift, ballistic=ballistic)
        hopping = bool(hops or (hops is None and two_footed(base.humanoid, locked, fps, lift)))
        if hopping:
            try:
                locked = consistent_hops(base.humanoid, locked, fps, lift, wrist.qpos[:, 0:2])
            except HopFitError as err:
                if hops:
                    raise
                warnings.warn(f"{err}; the foot-locked edit is kept", stacklevel=2)
        elif runs or (runs is None and running(base.humanoid, locked, fps)):
            try:
                locked = consistent_runs(base.humanoid, locked, fps)
            except RunFitError as err:
                if runs:
                    raise
                warnings.warn(f"{err}; the foot-locked edit is kept", stacklevel=2)
        traj = QposTrajectory(qpos=locked, fps=fps)
    motion = qpos_to_motion(base.humanoid, traj.qpos, fps, name=f"edited({base.motion.name})")
    return Edit(perf, traj, motion, wrist)


#: Winter's correction of a 2nd-order Butterworth's cut-off for a forward-and-backward pass: designed at
#: ``f / 0.802``, the two passes together are 3 dB down at ``f`` (``(√2 − 1)^(1/4) = 0.802``).
DUAL_PASS_CORRECTION = 0.802


def lowpass_filters(fps: float, cutoff_hz: float) -> bool:
    """Whether :func:`lowpass` at ``cutoff_hz`` filters a series sampled at ``fps`` Hz at all: its
    design cut-off stays under Nyquist."""
    return cutoff_hz / DUAL_PASS_CORRECTION < 0.5 * fps


def lowpass(x: F, fps: float, cutoff_hz: float) -> F:
    """Zero-phase low-pass of ``x (T, ...)`` sampled at ``fps`` Hz along axis 0: a 2nd-order Butterworth
    run forwards and backwards (``scipy.signal.sosfiltfilt``; no lag), designed at ``cutoff_hz /``
    :data:`DUAL_PASS_CORRECTION` so that the whole is 3 dB down at ``cutoff_hz``, as Winter prescribes.
    A cut-off that would reach Nyquist, or a series too short to pad, comes back unchanged."""
    from scipy.signal import butter, sosfiltfilt

    from simglove.errors import ValidationError, check_fps, is_number

    if not is_number(cutoff_hz) or cutoff_hz <= 0:
        raise ValidationError(f"low-pass cut-off must be a finite number > 0 Hz, got {cutoff_hz}")
    fps = check_fps(fps, "low-pass sampling rate")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 0:
        raise ValidationError("low-pass needs a series (T, ...), got a single number")
    if not np.all(np.isfinite(x)):
        frame = int(np.argwhere(~np.isfinite(x))[0, 0])
        raise ValidationError(f"low-pass: the series holds NaN/inf (first at frame {frame}); the filter "
                              f"would spread it over the whole series")
    if not lowpass_filters(fps, cutoff_hz):
        return np.array(x, dtype=np.float64)
    design = cutoff_hz / DUAL_PASS_CORRECTION
    sos = butter(2, design, fs=fps, output="sos")
    if x.shape[0] <= 3 * (2 * sos.shape[0] + 1):  # sosfiltfilt's default pad length
        return np.array(x, dtype=np.float64)
    return sosfiltfilt(sos, x, axis=0)


def hinge(traj_or_poses: F, name: str, h: Humanoid | None = None) -> F:
    """One canonical hinge's angle series from mapper poses (or humanoid qpos when ``h`` is given)."""
    i = JOINT_NAMES.index(name)
    return traj_or_poses[:, h.hinge_qpos[i]] if h is not None else traj_or_poses[:, 7 + i]


def identity_rms(base: Base, cap: Capture, perf: Performance, take: GloveTake) -> dict[str, float]:
    """RMS error (degrees) per mapped joint between a performance of the capture take itself and the
    base motion, aligned by the capture's time warp (the mapper's fixed delay already removed).
    Only the span the sync matched counts."""
    out = {}
    tp = perf.t + float(take.t[0])
    for f, sync in cap.sync.items():
        m = (tp > sync.t_finger[0]) & (tp < sync.t_finger[-1])
        for j in cap.mapping.topology.joints_of(f):
            ref = np.interp(sync.warp(tp[m]), base.signals.t, base.signals.angle(j))
            out[j] = float(np.degrees(np.sqrt(np.mean((perf.poses[m, 7 + JOINT_NAMES.index(j)] - ref) ** 2))))
    return out
