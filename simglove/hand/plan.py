"""The performer's intent: from gait phases and a wrist path to actuator targets, all samples at once.

A :class:`GaitDrive` says *when* each walking finger is in which part of its cycle (a continuous
phase in cycles: integer = touchdown, ``+ duty`` = lift-off) and *where* the wrist goes on the desk
(``xy``, ``heading``). :func:`plan_motion` turns it into what the arm and the finger muscles are
told to do, at the physics rate:

* the wrist target (mocap) pose: path position, a height that bobs (walk), bounces (run) or flies
  (hop), yaw = heading, a nose-down pitch and a small gait-locked roll;
* fingertip targets in the desk frame: during stance the tip stays on the point where it was
  planted (the wrist position at mid-stance plus the finger's nominal reach), aimed ``press_m``
  below the surface so the finger presses; during swing it lifts, moves forward on a minimum-jerk
  profile and comes down on the next planted point (so the wrist travels one stride per cycle and a
  planted tip has no reason to slip);
* finger joint targets by batched IK (:mod:`simglove.hand.kinematics`), with a second pass that lets
  the fingertip sphere *roll* on the desk as the distal phalanx pitches (a rolling ball's centre
  moves ``r * dpitch``), so the targets agree with a tip that sticks;
* tremor, unintended twitches, and the held fingers (thumb, ring, little) curled with the small
  sympathetic motion finger enslaving gives them (ring and little follow the middle finger, the
  thumb the index).

The walking fingers' part (footholds, IK, tremor, twitches) is in :mod:`simglove.hand.fingers`.

Frames: desk frame = MuJoCo world (``models/hand.xml``); palm frame as documented there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from simglove.errors import ValidationError
from simglove.hand.fingers import (  # noqa: F401 (CURLED, ENSLAVING, NOMINAL_*, Twitch re-exported)
    CURLED,
    ENSLAVING,
    NOMINAL_MCP,
    NOMINAL_PIP,
    Twitch,
    finger_targets,
    nominal_joints,
    nominal_reach,
    perturb,
)
from simglove.hand.model import ACTUATORS, HandModel
from simglove.hand.scenario import Scenario
from simglove.motion.rotations import axis_angle_quat, quat_mul

FloatArray = NDArray[np.float64]

#: Gait-locked wrist roll amplitude (walk/run weight shift), radians, and lateral sway, metres.
ROLL_AMP = np.radians(2.0)
SWAY_AMP = 0.0015
#: The planner works on every PLAN_DECIMATION-th physics step (125 Hz at 2 ms) and interpolates.
PLAN_DECIMATION = 4


@dataclass(frozen=True, eq=False)
class GaitDrive:
    """When the fingers step and where the wrist goes, on a time grid.

    Attributes:
        t: ``(M,)`` seconds, uniform, covering the simulation with a margin of a few cycles.
        phase: ``(M, 2)`` gait phase of index and middle, cycles, increasing.
        xy: ``(M, 2)`` the hand's path on the desk, metres: the point midway between the two
            fingertips' nominal footholds (the walker's "pelvis"); the wrist trails behind it.
        heading: ``(M,)`` walking direction (wrist yaw), radians.
        lift_scale: ``(M, 2)`` per-cycle lift multiplier (performer variability).
    """

    t: FloatArray
    phase: FloatArray
    xy: FloatArray
    heading: FloatArray
    lift_scale: FloatArray

    def __post_init__(self) -> None:
        m = self.t.shape[0]
        for name, shape in (
            ("phase", (m, 2)), ("xy", (m, 2)), ("heading", (m,)), ("lift_scale", (m, 2)),
        ):
            a = getattr(self, name)
            if a.shape != shape:
                raise ValidationError(f"GaitDrive.{name} must have shape {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValidationError(f"GaitDrive.{name} has NaN/inf")
        if np.any(np.diff(self.t) <= 0.0):
            raise ValidationError("GaitDrive.t must increase strictly")
        if np.any(np.diff(self.phase, axis=0) <= 0.0):
            raise ValidationError("GaitDrive.phase must increase strictly")


@dataclass(frozen=True, eq=False)
class MotionPlan:
    """Targets for every physics step (``t[0] < 0`` is the settle-in pre-roll).

    Attributes:
        t: ``(N,)`` step times, seconds.
        wrist_pos: ``(N, 3)`` mocap position, desk frame, metres.
        wrist_quat: ``(N, 4)`` mocap orientation, wxyz.
        ctrl: ``(N, nu)`` actuator targets, radians (order :data:`ACTUATORS`).
        phase: ``(N, 2)`` gait phase of index, middle (cycles).
        planned_stance: ``(N, 2)`` bool, the plan wants the tip planted.
        tip_target: ``(N, 2, 3)`` intended fingertip-sphere centres, desk frame.
        ik_error: ``(N, 2)`` distance the IK left between target and reachable tip, metres.
        twitches: the injected twitches.
    """

    t: FloatArray
    wrist_pos: FloatArray
    wrist_quat: FloatArray
    ctrl: FloatArray
    phase: FloatArray
    planned_stance: NDArray[np.bool_]
    tip_target: FloatArray
    ik_error: FloatArray
    twitches: tuple[Twitch, ...]


def smooth_noise(
    rng: np.random.Generator, t: FloatArray, knot_dt: float, sigma: float, n: int = 1
) -> FloatArray:
    """``(len(t), n)`` smooth random curves: N(0, sigma) knots every ``knot_dt`` s, cubic spline."""
    t0, t1 = float(t[0]), float(t[-1])
    k = int(np.ceil((t1 - t0) / knot_dt)) + 3
    knots = t0 - knot_dt + knot_dt * np.arange(k)
    vals = rng.normal(0.0, sigma, size=(k, n)) if sigma > 0 else np.zeros((k, n))
    return CubicSpline(knots, vals, axis=0)(t)


def _yaw(psi: FloatArray) -> FloatArray:
    return axis_angle_quat(np.array([0.0, 0.0, 1.0]), psi)


def wrist_height(sc: Scenario, phase_index: FloatArray, h0: float) -> FloatArray:
    """Wrist target height above the desk, metres, from the index finger's phase."""
    g = sc.gait
    D = g.duty
    if g.style == "walk":  # vaulting: highest at mid-stance, twice per cycle
        return h0 + 0.5 * g.bounce_m * np.cos(4.0 * np.pi * (phase_index - 0.5 * D))
    if g.style == "run":  # bouncing: lowest at mid-stance, highest in the flights
        return h0 - 0.5 * g.bounce_m * np.cos(4.0 * np.pi * (phase_index - 0.5 * D))
    u = phase_index - np.floor(phase_index)
    dip = min(0.3 * g.bounce_m, 0.006)
    stance = u < D
    tau = np.clip((u - D) / (1.0 - D), 0.0, 1.0)
    return np.where(stance, h0 - dip * np.sin(np.pi * u / D), h0 + g.bounce_m * np.sin(np.pi * tau))


def plan_motion(
    hm: HandModel,
    sc: Scenario,
    drive: GaitDrive,
    t: FloatArray,
    rng: np.random.Generator,
    *,
    twitch_window: tuple[float, float] | None = None,
) -> MotionPlan:
    """Targets at the physics times ``t (N,)`` (inside ``drive.t``) for scenario ``sc``.

    Randomness (tremor, twitches) comes from ``rng`` in a fixed order, so a seed fixes the plan.
    """
    g = sc.gait
    D = g.duty
    t_fine = t
    # Plan on a coarse grid (targets are smooth), then interpolate to the physics steps.
    t = t_fine[::PLAN_DECIMATION]
    if t[-1] < t_fine[-1]:
        t = np.append(t, t_fine[-1])
    n = t.shape[0]
    pitch0 = np.radians(g.pitch_deg)
    reach = nominal_reach(hm, pitch0)
    r_tip = hm.fingers["index"].tip_radius
    z_plant = r_tip - g.press_m
    h0 = z_plant - float(reach["index"][2])

    def at(x: FloatArray, when: FloatArray) -> FloatArray:
        if x.ndim == 1:
            return np.interp(when, drive.t, x)
        return np.stack([np.interp(when, drive.t, x[:, j]) for j in range(x.shape[1])], axis=1)

    phase = at(drive.phase, t)
    heading = at(drive.heading, t)
    xy = at(drive.xy, t)
    ph_i = phase[:, 0]
    # -- wrist pose ---------------------------------------------------------------------------
    z = wrist_height(sc, ph_i, h0)
    gait_ang = 2.0 * np.pi * (ph_i - 0.5 * D)
    alternating = g.style != "hop"
    roll = ROLL_AMP * np.sin(gait_ang) if alternating else np.zeros(n)
    sway = SWAY_AMP * np.sin(gait_ang) if alternating else np.zeros(n)
    pitch = pitch0 + np.radians(1.0) * np.sin(2.0 * gait_ang if alternating else gait_ang)
    lateral = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    # The path is the walker's "pelvis" (between the footholds); the wrist trails behind it, so a
    # heading change pivots the hand about its fingertips, not about the wrist.
    center = 0.5 * (reach["index"][:2] + reach["middle"][:2])
    ch, sh = np.cos(heading), np.sin(heading)
    behind = np.stack([ch * center[0] - sh * center[1], sh * center[0] + ch * center[1]], axis=1)
    wrist_xy = xy - behind + sway[:, None] * lateral
    wrist_pos = np.column_stack([wrist_xy, z])
    q_yaw = _yaw(heading)
    wrist_quat = quat_mul(
        q_yaw,
        quat_mul(
            axis_angle_quat(np.array([0.0, 1.0, 0.0]), pitch),
            axis_angle_quat(np.array([1.0, 0.0, 0.0]), roll),
        ),
    )
    # -- fingertip targets --------------------------------------------------------------------
    ctrl = np.zeros((n, len(ACTUATORS)))
    tip_target, ik_err = finger_targets(hm, sc, drive, t, phase, heading, wrist_pos,
                                    wrist_quat, reach, center, ctrl)
    # -- to the physics rate --------------------------------------------------------------------
    def up(x: FloatArray) -> FloatArray:
        flat = x.reshape(n, -1)
        cols = [np.interp(t_fine, t, flat[:, j]) for j in range(flat.shape[1])]
        return np.stack(cols, axis=1).reshape((t_fine.shape[0], *x.shape[1:]))

    wrist_pos, ctrl, tip_target, ik_err = up(wrist_pos), up(ctrl), up(tip_target), up(ik_err)
    wrist_quat = up(wrist_quat)
    wrist_quat /= np.linalg.norm(wrist_quat, axis=1, keepdims=True)
    phase = np.column_stack([np.interp(t_fine, drive.t, drive.phase[:, j]) for j in range(2)])
    stance_all = phase - np.floor(phase) < D
    t = t_fine
    ctrl, twitches = perturb(sc, hm, rng, t, phase, ctrl, twitch_window)
    return MotionPlan(
        t=t, wrist_pos=wrist_pos, wrist_quat=wrist_quat, ctrl=ctrl, phase=phase,
        planned_stance=stance_all, tip_target=tip_target, ik_error=ik_err,
        twitches=tuple(twitches),
    )


