"""Physical playback: the humanoid's PD servos track the reference hinge angles under gravity and
contact; the root is free (not actuated) and only the measured root assist (:mod:`simglove.sim.assist`)
may push it.

Hinge targets are ``q_ref + (kv/kp)·q̇_ref + τ_ff/kp``: the reference angle, a velocity lead (so the
servo's damping acts on the velocity *error*) and a gravity feed-forward from :func:`inverse_dynamics`;
the servo's ``forcerange`` caps the torque. The physics model (:func:`physics_model`) integrates each
target from its rate, so MuJoCo interpolates the clip-rate targets to the 2 ms physics rate itself and
the loop steps whole segments per call: a segment runs from one frame record to the next, cut so that
control ticks (numerics, falls, assist) are at most :data:`CONTROL_DT` apart. Frames are recorded at the
reference's rate (the state at the nearest physics step, within ±1 ms). Before playing, the clip's floor
drift is removed (:func:`~simglove.sim.reference.floor_drift`); what the reference asks of the body
(velocities, inverse dynamics, the floor) is computed in :mod:`simglove.sim.reference`.

With ``balance=True`` the balance layer (:mod:`simglove.sim.balance`) adds target offsets at every
8 ms tick and the physics model takes the stiffer :data:`~simglove.sim.gains.BALANCE_GAINS`; under the
predictive-sampling controller (``balance=SamplingConfig(...)``) it takes
:data:`~simglove.sim.gains.SAMPLING_GAINS`, whose knees are stiffer still. A run, under either, takes
:data:`~simglove.sim.gains.RUN_BALANCE_GAINS`.

The physics model is built in :mod:`simglove.sim.model`, the stepping loop runs in
:mod:`simglove.sim.loop` (both re-exported here). See ``docs/physics.md`` for the gains table,
thresholds and measured figures.
"""

from __future__ import annotations

import time
from dataclasses import replace

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from simglove.body.builder import Humanoid
from simglove.body.retarget import QposTrajectory, foot_lowest_z
from simglove.body.runs import running
from simglove.errors import SimulationError, ValidationError, unknown_choice
from simglove.metrics import CONTACT_HEIGHT_M, physical_metrics  # noqa: F401 (re-exported)
from simglove.sim.assist import ASSIST_PARTS, AssistConfig
from simglove.sim.balance import BALANCE_DT, BalanceConfig, BalanceController, balance_reference
from simglove.sim.balance_ref import REF_SMOOTH_S, BalanceReference, smooth_start
from simglove.sim.condition import SwingClearance, SwingFeedback, swing_mask, swing_offsets
from simglove.sim.gains import RUN_BALANCE_GAINS, SAMPLING_GAINS, Gains
from simglove.sim.impact import IMPACT_SUBSTEPS
from simglove.sim.loop import AFTER_FALL_S, simulate  # noqa: F401 (re-exported)
from simglove.sim.model import CONTACT_SOLREF, physics_model  # noqa: F401 (re-exported)
from simglove.sim.record import Recording
from simglove.sim.reference import (
    FF_BAND_ABOVE_LOWEST_M,
    FF_BAND_M,
    _interp_rows,
    _lerp_rows,
    floor_drift,
    inverse_dynamics,
    reference_kinematics,
    reference_velocities,
)
from simglove.sim.sampling import SamplingConfig, SamplingController

F = NDArray[np.float64]

#: Control tick (s): numerics checks, fall detection and the assist update.
CONTROL_DT = 0.02
#: Rate (Hz) of the slow preparation (feet heights, trunk tilt, feed-forward inverse dynamics), then
#: interpolated: posture and support change over tenths of a second.
PREP_RATE_HZ = 20.0
FEEDFORWARD_MODES = ("off", "gravity", "relative", "id")


def assist_target(qref: F, qvel: F, fps: float, smooth_s: float) -> tuple[F, F]:
    """The assist's target: ``(T, 7)`` root position and orientation and ``(T, 6)`` velocity.

    The root's horizontal position is Gaussian-smoothed over ``smooth_s`` (s, sigma): the assist holds
    the body to the reference's course, while the pelvis's swing within a step is left to the legs (a
    kinematic clip's intra-step root motion can be far from what its stance leg could produce: the
    built-in walk's forward speed swings between 0.5 and 2.7 m/s each step). The height and the
    orientation are the reference's.
    """
    root = qref[:, :7].copy()
    vel = qvel[:, :6].copy()
    if smooth_s > 0 and qref.shape[0] > 1:
        root[:, :2] = gaussian_filter1d(root[:, :2], smooth_s * fps, axis=0, mode="nearest")
        vel[:, :2] = np.gradient(root[:, :2], 1.0 / fps, axis=0)
    return root, vel


def _check_push(push: object) -> None:
    """:class:`ValidationError` unless ``push`` is ``(start s >= 0, duration s > 0, (fx, fy, fz) N)``."""
    try:
        t0, dur, force = push  # type: ignore[misc]
        ok = (np.isfinite(t0) and t0 >= 0 and np.isfinite(dur) and dur > 0
              and np.shape(force) == (3,) and bool(np.all(np.isfinite(force))))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValidationError(f"push must be (start s >= 0, duration s > 0, (fx, fy, fz) N), got {push!r}")


def default_assist(assist: str | None, balance: object) -> str:
    """``assist``, or where it is ``None`` the default: ``off`` with a balance controller (``balance``
    not ``False``: balance without help), else ``auto``."""
    if assist is not None:
        return assist
    return "off" if balance is not False else "auto"


def play_physical(
    humanoid: Humanoid,
    reference: QposTrajectory,
    *,
    assist: str | None = None,
    assist_parts: tuple[str, ...] = ASSIST_PARTS,
    seconds: float | None = None,
    progress: bool = False,
    targets: F | None = None,
    feedforward: str = "gravity",
    assist_config: AssistConfig | None = None,
    stop_on_fall: bool = True,
    reground: bool = True,
    balance: bool | BalanceConfig | SamplingConfig = False,
    push: tuple[float, float, tuple[float, float, float]] | None = None,
    swing_clearance: bool | SwingClearance = True,
    gains: dict[str, Gains] | None = None,
    impact_substeps: int = IMPACT_SUBSTEPS,
) -> Recording:
    """Play ``reference`` on the simulated humanoid; returns a ``"physical"`` :class:`Recording`.

    Args:
        humanoid: the built humanoid (the physics runs on a copy, :func:`physics_model`).
        reference: the kinematic reference ``(T, nq)`` at ``fps``; its first frame is the start pose
            (lowered so the lowest foot point touches the floor), its smoothed finite-difference
            velocity the start velocity, its root the assist's target.
        assist: ``off``, ``auto`` or ``full`` (see :mod:`simglove.sim.assist`); ``None`` (the default):
            ``off`` with a ``balance`` controller (balance without help, as ``--balance`` alone), else
            ``auto``.
        assist_parts: which assist parts act (``position``, ``orientation``).
        seconds: simulate at most this long (s).
        progress: show a progress bar.
        targets: ``(T, 28)`` hinge targets (rad, canonical order) replacing the reference's hinges, e.g.
            from a streaming mapper at the clip rate.
        feedforward: joint-torque feed-forward from :func:`inverse_dynamics` of the targets, evaluated
            at :data:`PREP_RATE_HZ`: ``gravity`` (default: static, with the clip's contacts),
            ``relative``, ``id`` (the full motion), or ``off`` (pure PD).
        assist_config: gains and schedule; ``assist`` and ``assist_parts`` override its mode and parts.
        stop_on_fall: stop :data:`AFTER_FALL_S` after a detected fall (the recording is then shorter).
        balance: run the balance layer (:mod:`simglove.sim.balance`; ``True`` or a
            :class:`~simglove.sim.balance.BalanceConfig`): target offsets at every
            :data:`~simglove.sim.balance.BALANCE_DT` tick; ``extras["balance_offset"]`` logs them. A
            :class:`~simglove.sim.sampling.SamplingConfig` runs the predictive-sampling controller
            instead (:mod:`simglove.sim.sampling`), at the same ticks, logged the same way.
        push: ``(start s, duration s, (fx, fy, fz) N)``: an external force on the pelvis (world
            frame), switched at control ticks; a robustness test.
        swing_clearance: lift each swing of the servo targets by extra knee and hip flexion
            (:mod:`simglove.sim.condition`; ``True``: :class:`~simglove.sim.condition.SwingClearance`'s
            defaults, or a config; ``False`` off). Not applied with ``balance``, which has its own.
            The reference (tracking figures, assist target) is untouched. Its feedback part
            (:class:`~simglove.sim.condition.SwingFeedback`, ``feedback_deg > 0``) lifts a simulated
            swing foot that is near the floor at each control tick; ``extras["clearance_offset"]``
            ``(T, 28)`` rad (actuator order) logs it.
        gains: per joint group, kp and torque limit replacing the humanoid's table in the physics model
            (:func:`physics_model`; default :data:`~simglove.sim.gains.PLAYBACK_GAINS`, or
            :data:`~simglove.sim.gains.BALANCE_GAINS` with ``balance``,
            :data:`~simglove.sim.gains.SAMPLING_GAINS` with a :class:`SamplingConfig`, and
            :data:`~simglove.sim.gains.RUN_BALANCE_GAINS` with either where the reference is a run,
            :func:`~simglove.body.runs.running`, judged on the whole clip, so that its first second
            played alone gets a runner's legs too; ``{}`` plays the table). An unknown group raises
            :class:`ValidationError`.
        impact_substeps: physics steps this many times finer (and a contact as much stiffer) while a
            foot strikes the floor, more for a strike faster than 4 m/s (up to 8×;
            :mod:`simglove.sim.impact`); an int >= 1 (1: never).
        reground: follow the reference's floor drift (:func:`floor_drift`): the root height of the
            physics reference (start pose, assist target, fall threshold) is taken above the clip's own
            floor, which the simulation makes level.

    Returns:
        The recording, frame ``i`` at ``t = i / fps``, with ``extras``: ``assist_force (T, 3)`` N and
        ``assist_torque (T, 3)`` N·m (world frame, as applied at the pelvis origin), ``assist_weight
        (T,)``, ``assist_active (T,)`` 0/1, ``target (T, 28)`` rad (the servo targets before any
        balance or clearance offset), ``actuator_force (T, 28)`` N·m (both in actuator order),
        ``contact (T, 2)`` left/right foot touching the floor 0/1, ``trunk_tilt (T,)`` rad, ``fallen
        (T,)`` 0 standing, else the cause (:data:`simglove.sim.falls.FALL_CODES`: 1 pelvis height, 2
        trunk tilt, 3 held up by the assist), ``floor (T,)`` m (the floor drift removed), ``qvel (T,
        nv)``, ``wall_s (T,)`` cumulative wall-clock seconds since the call (preparation included),
        ``fine_steps (T,)`` and ``fine_covered (T,)`` the impact sub-steps each frame took and the
        normal steps they replaced; with the balance layer ``balance_offset (T, 28)`` rad, with the
        swing feedback ``clearance_offset (T, 28)`` rad (actuator order).

    Raises:
        ValidationError: a malformed reference or argument.
        SimulationError: NaN, a MuJoCo warning or exploding velocities, with the time and the cause.
    """
    t_start = time.perf_counter()
    if feedforward not in FEEDFORWARD_MODES:
        raise ValidationError(unknown_choice("feedforward", feedforward, FEEDFORWARD_MODES))
    base = assist_config or AssistConfig()
    assist = default_assist(assist, balance)
    cfg = replace(base, mode=assist, parts=tuple(assist_parts))
    if not isinstance(balance, (bool, BalanceConfig, SamplingConfig)):
        raise ValidationError(f"balance must be True, False, a BalanceConfig (the per-tick layer) or a "
                              f"SamplingConfig (predictive sampling), got {balance!r}")
    sampling = isinstance(balance, SamplingConfig)
    fps = float(reference.fps)
    qref = np.array(reference.qpos, dtype=np.float64)
    nq = humanoid.model.nq
    if qref.ndim != 2 or qref.shape[1] != nq:
        raise ValidationError(f"reference must be (T >= 2, {nq}), got {qref.shape}")
    if qref.shape[0] < 2:
        raise ValidationError(f"physical playback needs a motion of at least 2 frames; this one has "
                              f"{qref.shape[0]}")
    if not np.all(np.isfinite(qref)):
        raise ValidationError("reference holds NaN/inf")
    qn = np.linalg.norm(qref[:, 3:7], axis=1)
    if np.any(qn < 1e-6):
        raise ValidationError(f"reference frame {int(np.argmax(qn < 1e-6))} has a zero root quaternion "
                              f"(qpos[3:7], wxyz): not an orientation")
    hq, hd, act = humanoid.hinge_qpos, humanoid.hinge_dof, humanoid.actuator_of_hinge
    nh = act.shape[0]
    if sorted(act.tolist()) != list(range(nh)):
        raise SimulationError("hinge actuators must come first in the model")
    T = qref.shape[0]
    is_run = bool(balance) and gains is None and running(humanoid, qref, fps)  # the whole clip decides
    if seconds is not None:
        if not np.isfinite(seconds) or seconds <= 0:
            raise ValidationError(f"seconds must be positive, got {seconds}")
        T = min(T, int(np.floor(seconds * fps + 1e-9)) + 1)
    qref = qref[:T]
    qtgt = qref.copy()
    if targets is not None:
        targets = np.asarray(targets, dtype=np.float64)
        if targets.ndim != 2 or targets.shape[1] != nh or targets.shape[0] < T:
            raise ValidationError(f"targets must be (>= {T}, {nh}): a row per played frame, got "
                                  f"{targets.shape}")
        if not np.all(np.isfinite(targets[:T])):
            raise ValidationError("targets hold NaN/inf")
        qtgt[:, hq] = targets[:T]
    if is_run:
        gains = RUN_BALANCE_GAINS  # a runner's stiffer legs (gains.py)
    elif gains is None and sampling:
        gains = SAMPLING_GAINS  # stiffer knees (gains.py)
    # The sampling controller plays on Coulomb's cone, as playback without balance does (physics.md).
    m = physics_model(humanoid, cfg, balance=bool(balance), gains=gains, sensors=sampling,
                      coulomb=True if sampling else None)
    d = mujoco.MjData(m)
    dt = float(m.opt.timestep)
    if not 0 < fps <= 1.0 / dt + 1e-9:
        raise ValidationError(f"reference rate {fps:g} Hz is above the physics rate {1 / dt:g} Hz; "
                              "resample the motion first")
    # Slow quantities (feet heights for the floor, the trunk tilt, the feed-forward) are evaluated on a
    # PREP_RATE_HZ grid of frames and interpolated.
    n_grid = max(2, int(np.ceil((T - 1) / fps * PREP_RATE_HZ)) + 1)
    idx = np.unique(np.rint(np.linspace(0, T - 1, n_grid)).astype(np.int64))
    t_frames = np.arange(T) / fps
    low_g, tilt_g = reference_kinematics(humanoid, qtgt[idx])
    low = np.interp(t_frames, idx / fps, low_g)
    ref_tilt = np.interp(t_frames, idx / fps, tilt_g)
    floor = floor_drift(humanoid, qtgt, fps, lowest=low) if reground else np.zeros(T)
    qref[:, 2] -= floor
    qtgt[:, 2] -= floor
    sc = None
    if not isinstance(swing_clearance, (bool, SwingClearance)):
        raise ValidationError(f"swing_clearance must be True, False or a SwingClearance, got "
                              f"{swing_clearance!r}")
    if push is not None:
        _check_push(push)
    if swing_clearance is not False and not balance:
        sc = swing_clearance if isinstance(swing_clearance, SwingClearance) else SwingClearance()
        feet_z = foot_lowest_z(humanoid, qtgt)  # the clip floor is z = 0 from here
        qtgt[:, hq] += swing_offsets(humanoid, qtgt, fps, np.zeros(T), sc, lowest=feet_z)
    qvel = reference_velocities(m, qtgt, fps)
    n_steps = int(np.rint((T - 1) / fps / dt))
    # Segments: from each frame record to the next, cut further so that no control tick is more than
    # CONTROL_DT apart. Every segment start is a tick (checks, falls, assist) and gets a target.
    rec_step = np.rint(np.arange(T) / fps / dt).astype(np.int64)
    every = max(1, int(np.rint((BALANCE_DT if balance else CONTROL_DT) / dt)))
    cuts = [rec_step]
    for a, b in zip(rec_step[:-1].tolist(), rec_step[1:].tolist(), strict=True):
        if b - a > every:
            cuts.append(np.arange(a + every, b, every))
    bounds = np.unique(np.concatenate([*cuts, [n_steps]]))
    t_b = bounds * dt
    fi = t_b * fps
    if feedforward != "off":
        idyn = inverse_dynamics(humanoid, qtgt, fps, motion=feedforward, band=FF_BAND_M,
                                band_above_lowest=FF_BAND_ABOVE_LOWEST_M, exact=False, qvel=qvel,
                                frames=idx)
        tau_ff = _interp_rows(idx / fps, idyn.hinge_torque[:, hd], t_b)
    else:
        tau_ff = np.zeros((bounds.shape[0], nh))
    # Hinge targets at the segment bounds (actuator order): angle, velocity lead, feed-forward.
    kp = m.actuator_gainprm[act, 0]
    kv = -m.actuator_biasprm[act, 2]
    U = np.empty((bounds.shape[0], nh))
    U[:, act] = (_lerp_rows(qtgt[:, hq], fi) + (kv / kp) * _lerp_rows(qvel[:, hd], fi) + tau_ff / kp)
    root_ref, root_vel = assist_target(qref, qvel, fps, cfg.smooth_s)
    root_q = _lerp_rows(root_ref, fi)
    root_q[:, 3:7] /= np.linalg.norm(root_q[:, 3:7], axis=1, keepdims=True)
    root_v = _lerp_rows(root_vel, fi)
    tilt_ref = _lerp_rows(ref_tilt, fi)

    # Start: first pose, feet on the floor, matching velocities.
    d.qpos[:] = qref[0]
    d.qpos[2] -= low[0] - floor[0]
    d.qvel[:] = qvel[0]
    d.act[:nh] = U[0]
    mujoco.mj_forward(m, d)
    ctl = None
    if sampling:
        bref = balance_reference(humanoid, qtgt, fps, fi, smooth_s=REF_SMOOTH_S)
        _start_at_course(m, d, bref)
        smooth_start(m, bref, d)
        ctl = SamplingController(humanoid, m, bref, U, bounds, balance)
    elif balance:
        bcfg = balance if isinstance(balance, BalanceConfig) else None
        bref = balance_reference(humanoid, qtgt, fps, fi)
        ff_act = np.zeros_like(tau_ff)
        ff_act[:, act] = tau_ff  # actuator order, N·m (the wrench mode replaces it on the legs)
        ctl = BalanceController(humanoid, m, bref, bcfg, tau_ff=ff_act)
        _start_at_course(m, d, bref)
        if ctl.cfg.smooth_start:
            ctl.start_state(d)  # joint and turning velocities of the smoothed clip (balance.py)
    elif sc is not None and sc.feedback_deg > 0:
        at = np.clip(np.rint(fi).astype(np.int64), 0, T - 1)  # the frame of each control bound
        ctl = SwingFeedback(humanoid, m, swing_mask(feet_z, fps, sc)[at],
                            swing_mask(feet_z, fps, sc, end=0.0)[at], sc)
    try:
        return simulate(humanoid, m, d, cfg, bounds, U, root_q, root_v, tilt_ref, rec_step, fps,
                        stop_on_fall, progress, floor, t_start, ctl, push, impact_substeps)
    finally:
        if isinstance(ctl, SamplingController):
            ctl.close()


def _start_at_course(m: mujoco.MjModel, d: mujoco.MjData, ref: BalanceReference) -> None:
    """Start at the COM course's horizontal speed, not the clip's intra-step root velocity (in place)."""
    mujoco.mj_subtreeVel(m, d)
    d.qvel[:2] += ref.com_vel[0, :2] - d.subtree_linvel[0, :2]
    mujoco.mj_forward(m, d)
