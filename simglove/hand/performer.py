"""The finger-walking performer: plan, simulate with MuJoCo, measure what really happened.

:func:`perform` runs a :class:`~simglove.hand.scenario.Scenario` (perform mode: the scenario's own
cadence and path; mimic mode: following a :class:`~simglove.hand.mimic.MimicReference`) through
:func:`~simglove.hand.plan.plan_motion` and MuJoCo physics, and returns a :class:`Performance`:
the simulated sensor streams at the physics rate plus the ground truth (fingertip contact intervals
from the touch sensors, the palm trajectory, stance slip, twitch times). :mod:`simglove.hand.sensors`
turns it into a glove take.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import NDArray

from simglove.errors import ScenarioError, SimulationError
from simglove.hand.model import LEGS, HandModel
from simglove.hand.plan import GaitDrive, MotionPlan, Twitch, plan_motion, smooth_noise
from simglove.hand.scenario import Scenario

FloatArray = NDArray[np.float64]

#: Seconds simulated before t = 0 so the hand settles onto the desk.
PREROLL_S = 0.5
#: Touch-sensor force (N) above which a fingertip counts as on the desk.
CONTACT_FORCE_N = 1e-3
#: Contact gaps and blips shorter than this (s) are merged / dropped (one or two physics steps).
CONTACT_DEBOUNCE_S = 0.006

_CTRL_SPEC = (
    mujoco.mjtState.mjSTATE_CTRL
    | mujoco.mjtState.mjSTATE_MOCAP_POS
    | mujoco.mjtState.mjSTATE_MOCAP_QUAT
)
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True, eq=False)
class Performance:
    """What the simulated hand did. Times are seconds from take start; desk frame, metres.

    Attributes:
        scenario: the scenario performed (with the seed and duration actually used).
        t: ``(N,)`` physics step times from 0 to the end (the pre-roll is dropped).
        sensordata: ``(N, nsensordata)`` MuJoCo sensors (hand.xml ``<sensor>``) at ``t``.
        qpos: ``(N, nq)`` joint positions at ``t`` (for rendering), or ``None``.
        contacts: fingertip -> ``(K, 2)`` ground-truth contact intervals ``[start, end)`` s.
        slip_m: fingertip -> ``(K,)`` distance the tip *slid* over the desk during each contact
            (the contact material point's horizontal speed, integrated; rolling excluded), metres.
        palm_pos: ``(N, 3)``, palm_quat: ``(N, 4)`` simulated palm (wrist) pose, desk frame.
        plan: the targets the performer followed (same rows as ``t`` after the pre-roll).
        twitches: the injected unintended twitches.
        lag_s: ``(N,)`` the mimic performer's reaction lag, or ``None`` in perform mode.
    """

    scenario: Scenario
    t: FloatArray
    sensordata: FloatArray
    qpos: FloatArray | None
    contacts: dict[str, FloatArray]
    slip_m: dict[str, FloatArray]
    palm_pos: FloatArray
    palm_quat: FloatArray
    plan: MotionPlan
    twitches: tuple[Twitch, ...]
    lag_s: FloatArray | None = None


def zigzag_heading(t: FloatArray, sc: Scenario) -> FloatArray:
    """Heading of a zigzag: +-``zigzag_deg`` legs of ``zigzag_steps`` steps, smooth two-step turns."""
    p = sc.path
    leg = p.zigzag_steps / (2.0 * sc.gait.cadence_hz)  # seconds per leg
    u = np.mod(t / leg, 2.0)
    sign = np.where(u < 1.0, 1.0, -1.0)
    dist = np.minimum(np.mod(u, 1.0), 1.0 - np.mod(u, 1.0))  # legs to the nearest turn
    half = min(0.5, 1.0 / p.zigzag_steps)  # turn over two steps (one each side), in legs
    ramp = np.sin(0.5 * np.pi * np.clip(dist / half, 0.0, 1.0))
    return np.radians(p.heading_deg) + np.radians(p.zigzag_deg) * sign * ramp


def perform_drive(sc: Scenario, t: FloatArray, rng: np.random.Generator) -> GaitDrive:
    """Gait phases and wrist path of perform mode on the grid ``t``.

    The wrist moves at ``stride_m * cadence_hz`` along the scenario's path; the path is centred on
    the desk (the performer starts where the walk fits). Draws from ``rng`` in a fixed order.
    """
    g = sc.gait
    period = 1.0 / g.cadence_hz
    base = g.cadence_hz * t
    jit = smooth_noise(rng, t, period, g.phase_jitter, 2)
    if g.style == "hop":
        phase = np.column_stack([base + jit[:, 0], base + jit[:, 0] + 0.15 * jit[:, 1]])
    else:
        phase = np.column_stack([base + jit[:, 0], base + 0.5 + jit[:, 1]])
    kind = sc.path.kind
    if kind == "straight":
        heading = np.full_like(t, np.radians(sc.path.heading_deg))
    elif kind == "turn":
        heading = np.radians(sc.path.heading_deg) + np.radians(sc.path.turn_deg_s) * t
    else:
        heading = zigzag_heading(t, sc)
    v = g.speed_m_s
    dt = np.diff(t, prepend=t[0])
    vel = v * np.column_stack([np.cos(heading), np.sin(heading)])
    xy = np.cumsum(vel * dt[:, None], axis=0)
    inside = (t >= 0.0) & (t <= sc.duration_s)
    box = xy[inside]
    xy = xy - 0.5 * (box.min(axis=0) + box.max(axis=0))
    lift = 1.0 + smooth_noise(rng, t, period, g.amplitude_jitter, 2)
    return GaitDrive(t=t, phase=phase, xy=xy, heading=heading, lift_scale=np.clip(lift, 0.5, 1.5))


def planning_grid(sc: Scenario, duration: float, dt: float) -> tuple[FloatArray, FloatArray]:
    """(physics step times from ``-PREROLL_S`` to ``duration``, a wider grid for the drive)."""
    n_pre = round(PREROLL_S / dt)
    n = n_pre + int(np.ceil(duration / dt)) + 2
    t_sim = (np.arange(n) - n_pre) * dt
    margin = 3.0 / sc.gait.cadence_hz + 1.0
    t_drive = np.arange(t_sim[0] - margin, t_sim[-1] + margin, 0.01)
    return t_sim, t_drive


def contact_intervals(t: FloatArray, on: NDArray[np.bool_], end: float) -> FloatArray:
    """``(K, 2)`` ``[start, end)`` runs of ``on`` (debounced by :data:`CONTACT_DEBOUNCE_S`)."""
    if not np.any(on):
        return np.zeros((0, 2))
    x = np.concatenate([[False], on, [False]]).astype(np.int8)
    d = np.diff(x)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    dt = float(t[1] - t[0]) if t.shape[0] > 1 else 0.0
    ts = t[starts]
    te = np.where(ends < t.shape[0], t[np.minimum(ends, t.shape[0] - 1)], t[-1] + dt)
    merged: list[list[float]] = []
    for a, b in zip(ts, te, strict=True):
        if merged and a - merged[-1][1] < CONTACT_DEBOUNCE_S:
            merged[-1][1] = float(b)
        else:
            merged.append([float(a), float(b)])
    out = np.array([iv for iv in merged if iv[1] - iv[0] >= CONTACT_DEBOUNCE_S]).reshape(-1, 2)
    return np.clip(out, 0.0, end)


def simulate(
    hm: HandModel, plan: MotionPlan, *, record_qpos: bool = False
) -> tuple[FloatArray, FloatArray | None]:
    """Roll the plan out in MuJoCo (C rollout, one thread; deterministic).

    Returns ``(sensordata (N, ns), qpos (N, nq) or None)`` with row ``i`` at ``plan.t[i]``.

    Raises:
        SimulationError: NaN/inf in the result (unstable physics).
    """
    m = hm.model
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[0:3] = plan.wrist_pos[0]
    d.qpos[3:7] = plan.wrist_quat[0]
    d.mocap_pos[0] = plan.wrist_pos[0]
    d.mocap_quat[0] = plan.wrist_quat[0]
    for name, i in hm.actuator_ids.items():
        d.qpos[hm.joint_qpos[name]] = plan.ctrl[0, i]
    for f in ("index", "middle", "ring", "little"):
        ratio = hm.fingers["index"].dip_ratio
        d.qpos[hm.joint_qpos[f"{f}_dip"]] = ratio * d.qpos[hm.joint_qpos[f"{f}_pip"]]
    d.ctrl[:] = plan.ctrl[0]
    d.time = float(plan.t[0])
    mujoco.mj_forward(m, d)
    state0 = np.zeros(mujoco.mj_stateSize(m, _STATE_SPEC))
    mujoco.mj_getState(m, d, state0, _STATE_SPEC)
    control = np.ascontiguousarray(
        np.concatenate([plan.ctrl, plan.wrist_pos, plan.wrist_quat], axis=1)[None]
    )
    state, sensordata = rollout.rollout(m, d, state0, control, control_spec=_CTRL_SPEC)
    sd = np.asarray(sensordata[0])
    if not np.all(np.isfinite(sd)):
        i = int(np.argwhere(~np.isfinite(sd))[0, 0])
        raise SimulationError(f"hand simulation went unstable at t = {plan.t[i]:.3f} s")
    qpos = None
    if record_qpos:
        st = np.asarray(state[0])
        # state row i is after step i (time t[i+1]); shift so row i is at t[i].
        q = st[:, 1 : 1 + m.nq]
        qpos = np.concatenate([state0[None, 1 : 1 + m.nq], q[:-1]], axis=0)
    return sd, qpos


DriveBuilder = Callable[[Scenario, FloatArray, np.random.Generator], GaitDrive]


def perform(
    hm: HandModel,
    sc: Scenario,
    rng: np.random.Generator,
    *,
    drive_builder: DriveBuilder | None = None,
    duration_s: float | None = None,
    record_qpos: bool = False,
    lag_of: Callable[[FloatArray], FloatArray] | None = None,
) -> Performance:
    """Plan and simulate ``sc`` for ``duration_s`` (default ``sc.duration_s``) seconds.

    Args:
        hm: the hand model.
        sc: the scenario.
        rng: the performance's one random generator (advanced here, in a fixed order).
        drive_builder: makes the :class:`GaitDrive` (default :func:`perform_drive`; mimic mode
            passes one that follows the reference).
        duration_s: take length override, seconds.
        record_qpos: keep ``qpos`` for rendering.
        lag_of: mimic mode's reaction lag as a function of time (stored for tests and reports).
    """
    duration = float(sc.duration_s if duration_s is None else duration_s)
    if not np.isfinite(duration) or duration < 1.0:
        raise ScenarioError(f"duration must be at least 1 s, got {duration}")
    dt = hm.timestep
    t_sim, t_drive = planning_grid(sc, duration, dt)
    drive = (drive_builder or perform_drive)(sc, t_drive, rng)
    plan = plan_motion(hm, sc, drive, t_sim, rng, twitch_window=(0.3, duration - 0.3))
    sd, qpos = simulate(hm, plan, record_qpos=record_qpos)
    keep = t_sim >= -1e-9
    t = t_sim[keep]
    sd = sd[keep]
    if qpos is not None:
        qpos = qpos[keep]
    plan_kept = MotionPlan(
        t=t, wrist_pos=plan.wrist_pos[keep], wrist_quat=plan.wrist_quat[keep],
        ctrl=plan.ctrl[keep], phase=plan.phase[keep], planned_stance=plan.planned_stance[keep],
        tip_target=plan.tip_target[keep], ik_error=plan.ik_error[keep], twitches=plan.twitches,
    )
    contacts: dict[str, FloatArray] = {}
    slip: dict[str, FloatArray] = {}
    for f in LEGS:
        force = hm.sensor(sd, f"{f}_touch")[:, 0]
        iv = contact_intervals(t, force > CONTACT_FORCE_N, duration)
        contacts[f] = iv
        # Sliding velocity of the tip's material point at the contact (below the sphere centre):
        # v + w x (0, 0, -r); rolling moves the contact but does not slide.
        r = hm.fingers[f].tip_radius
        vel = hm.sensor(sd, f"{f}_tip_vel")
        w = hm.sensor(sd, f"{f}_tip_angvel")
        slide = vel + np.cross(w, np.array([0.0, 0.0, -r]))
        speed = np.linalg.norm(slide[:, :2], axis=1)
        s = np.zeros(len(iv))
        for i, (a, b) in enumerate(iv):
            ia, ib = int(np.searchsorted(t, a)), int(np.searchsorted(t, b))
            s[i] = float(speed[ia:ib].sum() * dt)
        slip[f] = s
    return Performance(
        scenario=sc.with_overrides(duration_s=duration),
        t=t,
        sensordata=sd,
        qpos=qpos,
        contacts=contacts,
        slip_m=slip,
        palm_pos=np.array(hm.sensor(sd, "wrist_pos")),
        palm_quat=np.array(hm.sensor(sd, "wrist_quat")),
        plan=plan_kept,
        twitches=plan.twitches,
        lag_s=None if lag_of is None else lag_of(t),
    )
