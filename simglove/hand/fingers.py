"""The walking fingers' part of the performer's plan: nominal reach, footholds, joint targets by IK
with rolling tips, and what the performer does not mean to do (tremor, twitches, the held fingers'
enslaved motion). :func:`simglove.hand.plan.plan_motion` calls these on its coarse planning grid."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, sosfiltfilt

from simglove.errors import ValidationError
from simglove.hand.kinematics import distal_pitch, finger_fk, finger_ik
from simglove.hand.model import LEGS, FingerGeometry, HandModel
from simglove.hand.scenario import Scenario
from simglove.motion.rotations import axis_angle_quat, quat_conj, quat_rotate

if TYPE_CHECKING:
    from simglove.hand.plan import GaitDrive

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
#: Abduction pull weights (metres per radian), see :func:`finger_ik`.
W_ABD_STANCE = 0.004
W_ABD_SWING = 0.02
W_ABD_FLIGHT = 0.06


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


def finger_targets(hm: HandModel, sc: Scenario, drive: GaitDrive, t: FloatArray, phase: FloatArray,
                   heading: FloatArray, wrist_pos: FloatArray, wrist_quat: FloatArray,
                   reach: dict[str, FloatArray], center: FloatArray, ctrl: FloatArray,
                   ) -> tuple[FloatArray, FloatArray]:
    """Fingertip targets and joint targets of the walking fingers on the planning grid ``t (n,)``.

    During stance a tip stays where it was planted (the path at mid-stance plus the finger's reach,
    ``press_m`` into the desk); in swing it lifts and moves on a minimum-jerk profile to the next
    foothold. Joint targets by batched IK, twice: the second pass moves each stance target with the
    distal phalanx's pitch, as a tip that sticks rolls. Writes the joints into ``ctrl (n, nu)`` (in
    place); returns ``tip_target (n, 2, 3)`` and ``ik_error (n, 2)``.
    """
    g = sc.gait
    D = g.duty
    n = t.shape[0]
    pitch0 = np.radians(g.pitch_deg)
    q_nominal = nominal_joints(hm, pitch0)
    r_tip = hm.fingers["index"].tip_radius
    z_plant = r_tip - g.press_m
    aid = hm.actuator_ids
    tip_target = np.zeros((n, 2, 3))
    ik_err = np.zeros((n, 2))

    def at(x: FloatArray, when: FloatArray) -> FloatArray:
        if x.ndim == 1:
            return np.interp(when, drive.t, x)
        return np.stack([np.interp(when, drive.t, x[:, j]) for j in range(x.shape[1])], axis=1)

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
        ctrl[:, aid[f"{f}_abd"]] = q[:, 0]
        ctrl[:, aid[f"{f}_mcp"]] = q[:, 1]
        ctrl[:, aid[f"{f}_pip"]] = q[:, 2]
    return tip_target, ik_err


def perturb(sc: Scenario, hm: HandModel, rng: np.random.Generator, t: FloatArray, phase: FloatArray,
            ctrl: FloatArray, twitch_window: tuple[float, float] | None) -> tuple[FloatArray, list[Twitch]]:
    """``ctrl (N, nu)`` at the physics times ``t`` with tremor (8-12 Hz), twitches and the held
    fingers' curl and enslaved motion added (``ctrl`` is changed in place), clipped to the actuator
    ranges (a new array); and the twitches. Draws from ``rng`` in a fixed order: tremor, then twitches."""
    g = sc.gait
    aid = hm.actuator_ids
    n = t.shape[0]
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
    return ctrl, twitches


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
