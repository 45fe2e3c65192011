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

Frames: desk frame = MuJoCo world (``models/hand.xml``); palm frame as documented there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt

from simglove.errors import ValidationError
from simglove.hand.kinematics import distal_pitch, finger_fk, finger_ik
from simglove.hand.model import ACTUATORS, LEGS, FingerGeometry, HandModel
from simglove.hand.scenario import Scenario
from simglove.motion.rotations import axis_angle_quat, quat_conj, quat_mul, quat_rotate

FloatArray = NDArray[np.float64]

#: Nominal mid-stance joints of a walking finger (MCP flexion, PIP flexion), radians.
NOMINAL_MCP = np.radians(40.0)
NOMINAL_PIP = np.radians(30.0)
#: Held (curled) joints of the fingers that do not walk, radians.
CURLED: dict[str, float] = {
    "ring_mcp": np.radians(70.0), "ring_pip": np.radians(80.0),
    "little_mcp": np.radians(75.0), "little_pip": np.radians(80.0),
    "thumb_cmc_abd": np.radians(-10.0), "thumb_cmc": np.radians(0.0),
    "thumb_mcp": np.radians(50.0), "thumb_ip": np.radians(60.0),
}
#: Enslaving: (held joint, walking joint it follows, gain on that joint's deviation from its mean).
ENSLAVING: tuple[tuple[str, str, float], ...] = (
    ("ring_mcp", "middle_mcp", 0.35), ("ring_pip", "middle_pip", 0.35),
    ("little_mcp", "middle_mcp", 0.2), ("little_pip", "middle_pip", 0.2),
    ("thumb_cmc", "index_mcp", 0.15), ("thumb_mcp", "index_pip", 0.15),
)
#: Gait-locked wrist roll amplitude (walk/run weight shift), radians, and lateral sway, metres.
ROLL_AMP = np.radians(2.0)
SWAY_AMP = 0.0015
#: Abduction pull weights (metres per radian), see :func:`finger_ik`.
W_ABD_STANCE = 0.004
W_ABD_SWING = 0.02
W_ABD_FLIGHT = 0.06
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


@dataclass(frozen=True)
class Twitch:
    """One unintended finger motion: ``finger`` flexes by ``amplitude`` rad over ``duration`` s
    from ``time`` s (a raised-cosine bump, 40 % on the MCP, 60 % on the PIP)."""

    time: float
    finger: str
    duration: float
    amplitude: float

    def __post_init__(self) -> None:
        if self.finger not in LEGS:
            raise ValidationError(f"twitch finger must be one of {', '.join(LEGS)}")
        if not (np.isfinite(self.time) and self.duration > 0.0 and np.isfinite(self.amplitude)):
            raise ValidationError(f"bad twitch {self}")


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


def nominal_joints(hm: HandModel, pitch: float) -> dict[str, FloatArray]:
    """Mid-stance ``(abd, mcp, pip)`` per walking finger, radians.

    The index uses :data:`NOMINAL_MCP` / :data:`NOMINAL_PIP`; the longer middle finger bends its
    PIP further so that both tips reach the same depth below the palm (both fingers then sweep
    through alike-shaped cycles, and their bends stay half a cycle apart).
    """
    qp = axis_angle_quat([0.0, 1.0, 0.0], pitch)
    q_index = np.array([0.0, NOMINAL_MCP, NOMINAL_PIP])
    depth = quat_rotate(qp, finger_fk(hm.fingers["index"], q_index[None])[0])[2]
    pips = np.linspace(0.0, np.radians(100.0), 2001)
    qs = np.column_stack([np.zeros_like(pips), np.full_like(pips, NOMINAL_MCP), pips])
    z = quat_rotate(qp, finger_fk(hm.fingers["middle"], qs))[:, 2]
    q_middle = qs[int(np.argmin(np.abs(z - depth)))]
    return {"index": q_index, "middle": q_middle}


def nominal_reach(hm: HandModel, pitch: float) -> dict[str, FloatArray]:
    """Each walking finger's mid-stance tip centre relative to the wrist, yaw-free frame, metres."""
    qp = axis_angle_quat([0.0, 1.0, 0.0], pitch)
    return {
        f: quat_rotate(qp, finger_fk(hm.fingers[f], q[None])[0])
        for f, q in nominal_joints(hm, pitch).items()
    }


def _min_jerk(s: FloatArray) -> FloatArray:
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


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
    q_nominal = nominal_joints(hm, pitch0)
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
    aid = hm.actuator_ids
    tip_target = np.zeros((n, 2, 3))
    ik_err = np.zeros((n, 2))
    stance_all = np.zeros((n, 2), dtype=bool)
    for j, f in enumerate(LEGS):
        geom = hm.fingers[f]
        ph_f = drive.phase[:, j]
        k0, k1 = int(np.floor(ph_f[0])), int(np.ceil(ph_f[-1]))
        cycles = np.arange(k0, k1 + 1)
        t_mid = np.interp(cycles + 0.5 * D, ph_f, drive.t)
        psi_mid = np.interp(t_mid, drive.t, drive.heading)
        c, s = np.cos(psi_mid), np.sin(psi_mid)
        rx, ry = reach[f][0] - center[0], reach[f][1] - center[1]
        planted = at(drive.xy, t_mid) + np.stack([c * rx - s * ry, s * rx + c * ry], axis=1)
        lift_k = np.interp(t_mid, drive.t, drive.lift_scale[:, j]) * g.lift_m
        p = phase[:, j]
        k = np.floor(p).astype(int)
        u = p - k
        idx = k - k0
        stance = u < D
        tau = np.clip((u - D) / (1.0 - D), 0.0, 1.0)
        a_from = planted[idx]
        a_to = planted[np.minimum(idx + 1, len(cycles) - 1)]
        mj = _min_jerk(tau)[:, None]
        horiz = np.where(stance[:, None], a_from, a_from + mj * (a_to - a_from))
        lift = (g.press_m + lift_k[idx]) * np.sin(np.pi * tau)
        if g.style == "hop":
            lift = lift + g.bounce_m * np.sin(np.pi * tau)
        zt = np.where(stance, z_plant, z_plant + lift)
        target = np.column_stack([horiz, zt])
        abd_pref = np.zeros(n)
        w = np.where(stance, W_ABD_STANCE, W_ABD_SWING)
        if g.spread_deg > 0.0 and g.style == "hop":
            abd_pref = np.where(stance, 0.0, np.radians(g.spread_deg) * np.sin(np.pi * tau))
            w = np.where(stance, W_ABD_STANCE, W_ABD_FLIGHT)
        q0 = q_nominal[f]
        q_palm = quat_conj(wrist_quat)
        local = quat_rotate(q_palm, target - wrist_pos)
        q, err = finger_ik(geom, local, abd_pref, w, q0)
        # Second pass: a tip that sticks rolls; move the stance target with the distal pitch.
        dp = _world_distal_pitch(geom, q, wrist_quat, heading)
        dp_mid = np.zeros(n)
        for cyc in np.unique(idx[stance]):
            sel = stance & (idx == cyc)
            dp_mid[sel] = np.median(dp[sel])
        roll_shift = np.where(stance, r_tip * (dp - dp_mid), 0.0)
        head = np.stack([np.cos(heading), np.sin(heading), np.zeros(n)], axis=1)
        target = target + roll_shift[:, None] * head
        local = quat_rotate(q_palm, target - wrist_pos)
        q, err = finger_ik(geom, local, abd_pref, w, q, iterations=6)
        tip_target[:, j] = target
        ik_err[:, j] = err
        stance_all[:, j] = stance
        ctrl[:, aid[f"{f}_abd"]] = q[:, 0]
        ctrl[:, aid[f"{f}_mcp"]] = q[:, 1]
        ctrl[:, aid[f"{f}_pip"]] = q[:, 2]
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
    n = t.shape[0]
    # -- tremor (8-12 Hz band), twitches, held fingers --------------------------------------------
    dt = float(t[1] - t[0])
    if g.tremor_deg > 0.0:
        sos = butter(2, [8.0, 12.0], btype="bandpass", fs=1.0 / dt, output="sos")
        noise = sosfiltfilt(sos, rng.normal(size=(n, 6)), axis=0)
        noise *= np.radians(g.tremor_deg) / max(float(noise.std()), 1e-12)
        cols = [aid[f"{f}_{jn}"] for f in LEGS for jn in ("abd", "mcp", "pip")]
        ctrl[:, cols] += noise
    twitches = _twitches(sc, rng, twitch_window or (float(t[0]), float(t[-1])), t, phase)
    for tw in twitches:
        s = (t - tw.time) / tw.duration
        bump = np.where((s >= 0) & (s <= 1), 0.5 - 0.5 * np.cos(2.0 * np.pi * s), 0.0)
        ctrl[:, aid[f"{tw.finger}_mcp"]] += 0.4 * tw.amplitude * bump
        ctrl[:, aid[f"{tw.finger}_pip"]] += 0.6 * tw.amplitude * bump
    for name, value in CURLED.items():
        ctrl[:, aid[name]] = value
    for held, leader, gain in ENSLAVING:
        lead = ctrl[:, aid[leader]]
        ctrl[:, aid[held]] += gain * (lead - lead.mean())
    ctrl = np.clip(ctrl, hm.ctrl_range[:, 0], hm.ctrl_range[:, 1])
    return MotionPlan(
        t=t, wrist_pos=wrist_pos, wrist_quat=wrist_quat, ctrl=ctrl, phase=phase,
        planned_stance=stance_all, tip_target=tip_target, ik_error=ik_err,
        twitches=tuple(twitches),
    )


def _world_distal_pitch(
    geom: FingerGeometry, q: FloatArray, wrist_quat: FloatArray, heading: FloatArray
) -> FloatArray:
    """Pitch (nose-down positive) of the distal phalanx in the heading's vertical plane, radians."""
    ang = distal_pitch(geom, q)
    sa = geom.abd_sign * q[:, 0]
    d_palm = np.stack(
        [np.cos(ang) * np.cos(sa), np.cos(ang) * np.sin(sa), -np.sin(ang)], axis=1
    )
    d = quat_rotate(wrist_quat, d_palm)
    fwd = d[:, 0] * np.cos(heading) + d[:, 1] * np.sin(heading)
    return np.arctan2(-d[:, 2], fwd)


def _twitches(
    sc: Scenario,
    rng: np.random.Generator,
    window: tuple[float, float],
    t: FloatArray,
    phase: FloatArray,
) -> list[Twitch]:
    """Poisson twitches in ``window``; each flicks a finger while it is in the air.

    A twitch drawn while its finger is planted moves to early in that finger's next swing: a
    planted fingertip is held by friction and the flexion would not show. Random draws happen in
    a fixed order whatever the rate, so other streams do not shift.
    """
    nz = sc.noise
    D = sc.gait.duty
    span = max(window[1] - window[0], 0.0)
    count = int(rng.poisson(nz.twitch_rate_hz * span)) if nz.twitch_rate_hz > 0 else 0
    times = np.sort(rng.uniform(window[0], window[1], size=count))
    out = []
    for tm in times:
        j = int(rng.integers(0, 2))
        dur = float(rng.uniform(0.1, 0.18))
        amp = float(np.radians(nz.twitch_deg) * rng.uniform(0.75, 1.25))
        ph = float(np.interp(tm, t, phase[:, j]))
        if ph - np.floor(ph) < D:
            target = np.floor(ph) + D + 0.1 * (1.0 - D)
            tm = float(np.interp(target, phase[:, j], t))
        if tm + dur > window[1]:
            continue
        out.append(Twitch(float(tm), LEGS[j], dur, amp))
    return out
