"""Probe motions: constructed clips with known properties that the physical playback and the
kinematic-vs-physical comparison are checked on (and that stood in for the glove-edited motions while
the mapping was being built). All use the built-in walk's skeleton
(:func:`simglove.motion.gait.walk_skeleton`):

* ``walk``: the built-in walk.
* ``turn``: the built-in walk bent onto a circle (root path and heading rotated progressively), for the
  lean metric; ``zigzag``: the same with the turn direction alternating.
* ``hop``: two-legged hops in place: feet flat and fixed in stance while the pelvis dips (a half sine that
  meets the flight's take-off and landing speeds), a ballistic flight between.
* ``run``: a jog: alternating single-leg stances with the same dip, ballistic flights between, the swing
  foot carried forward on a smooth arc.

Hop and run are built dynamically consistent (ballistic flight, stance forces that average to the body
weight), so their inverse-dynamics residual is small, unlike the built-in walk's. :func:`load_any`
reads ``probe:NAME?key=value`` specs or any motion file.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import GRAVITY
from simglove.errors import ValidationError, unknown_choice
from simglove.motion.motion import Motion
from simglove.motion.rotations import axis_angle_quat, quat_mul

F = NDArray[np.float64]

PROBES = ("walk", "turn", "zigzag", "hop", "run")
#: Hop: how far the feet tuck up at mid-flight, as a fraction of body height.
TUCK = 0.05

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])




def bend_path(motion: Motion, curvature: F) -> Motion:
    """``motion`` (walking along +x) bent onto a path of per-frame ``curvature`` (1/m, + = left).

    The straight walk's forward coordinate becomes arc length; the heading turns by ``∫ κ ds``; the
    lateral offset stays lateral. Only the root position and rotation change (the root rotation is
    pre-multiplied by the heading's yaw).
    """
    k = np.asarray(curvature, dtype=np.float64)
    if k.shape != (motion.n_frames,):
        raise ValidationError(f"curvature must be ({motion.n_frames},), got {k.shape}")
    x, y = motion.root_pos[:, 0], motion.root_pos[:, 1]
    ds = np.diff(x, prepend=x[0])
    heading = np.cumsum(k * ds)
    path = np.zeros((motion.n_frames, 2))
    path[1:] = np.cumsum(np.stack([np.cos(heading[1:]), np.sin(heading[1:])], 1) * ds[1:, None], 0)
    normal = np.stack([-np.sin(heading), np.cos(heading)], 1)
    root = motion.root_pos.copy()
    root[:, :2] = path + y[:, None] * normal
    rot = motion.rotations.copy()
    rot[:, 0] = quat_mul(axis_angle_quat(_Z, heading), rot[:, 0])
    return Motion(motion.skeleton, motion.fps, root, rot, name=motion.name)


def _leg_ik(hip: F, ankle: F, l1: float, l2: float) -> tuple[F, F, F]:
    """Sagittal two-link IK: hip flexion, knee flexion and ankle dorsiflexion (rad) that put the ankle
    at ``ankle (T, 3)`` from ``hip (T, 3)`` with the foot flat (x forward, z up)."""
    dx = ankle[:, 0] - hip[:, 0]
    dz = hip[:, 2] - ankle[:, 2]
    D = np.clip(np.hypot(dx, dz), 1e-6, 0.999 * (l1 + l2))
    knee = np.pi - np.arccos(np.clip((l1**2 + l2**2 - D**2) / (2 * l1 * l2), -1.0, 1.0))
    hip_flex = np.arctan2(dx, dz) + np.arccos(np.clip((l1**2 + D**2 - l2**2) / (2 * l1 * D), -1, 1))
    return hip_flex, knee, knee - hip_flex


def _smoothstep(u: F) -> F:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


@dataclass(frozen=True)
class _Gait:
    """Stance/flight timing of a hop or run (s) and its forward speed (m/s)."""

    stance_s: float
    flight_s: float
    speed: float
    alternate: bool
    leg_at_touch: float

    @property
    def period(self) -> float:
        return self.stance_s + self.flight_s


def _bounce(t: F, g: _Gait, z_touch: float) -> tuple[F, F]:
    """Pelvis height (m) and stance phase in [0, 1) (NaN in flight) at times ``t``."""
    v0 = GRAVITY * g.flight_s / 2.0  # take-off / landing vertical speed
    dip = v0 * g.stance_s / np.pi
    tau = np.mod(t, g.period)
    stance = tau < g.stance_s
    ts = tau / g.stance_s
    tf = tau - g.stance_s
    z = np.where(stance, z_touch - dip * np.sin(np.pi * ts), z_touch + v0 * tf - 0.5 * GRAVITY * tf**2)
    return z, np.where(stance, ts, np.nan)


def _bouncing_motion(g: _Gait, duration: float, fps: float, height: float, name: str) -> Motion:
    from simglove.motion.gait import _P, walk_skeleton

    skel = walk_skeleton(height)
    P = {k: v * height for k, v in _P.items()}
    l1, l2 = P["thigh"], P["shank"]
    ankle_h = P["ankle"]
    T = int(np.floor(duration * fps)) + 1
    t = np.arange(T) / fps
    half_stride = 0.5 * g.speed * g.stance_s
    # Touch-down height: the leg at ``leg_at_touch`` of its length when the foot lands (ahead of the hip
    # in a run). The dip then stays within the ankle's 30° dorsiflexion.
    leg = g.leg_at_touch * (l1 + l2)
    z_touch = ankle_h + float(np.sqrt(max(leg**2 - half_stride**2, 0.25 * leg**2)))
    zp, phase = _bounce(t, g, z_touch)
    xp = g.speed * t
    step = np.floor(t / g.period).astype(np.int64)
    root = np.stack([xp, np.zeros(T), zp], axis=1)
    rot = np.zeros((T, skel.n_joints, 4))
    rot[..., 0] = 1.0
    for side, s, lead in (("left", 1.0, 0), ("right", -1.0, 1)):
        cap = side.capitalize()
        if g.alternate:
            own = np.mod(step, 2) == lead  # this leg's stance steps
            # Foot position: planted under the pelvis mid-stance of its own steps; swings in between.
            k_own = step - np.mod(step - lead, 2)  # the latest own step index
            plant = lambda k: g.speed * (k * g.period + 0.5 * g.stance_s)  # noqa: E731
            x_prev = plant(k_own)
            x_next = plant(k_own + 2)
            t_off = k_own * g.period + g.stance_s
            u = (t - t_off) / (2 * g.period - g.stance_s)
            in_stance = own & ~np.isnan(phase)
            swing_x = x_prev + (x_next - x_prev) * _smoothstep(u)
            lift = 0.12 * height * np.sin(np.pi * np.clip(u, 0, 1)) ** 1.5
            fx = np.where(in_stance, x_prev, swing_x)
            fz = np.where(in_stance, ankle_h, ankle_h + lift)
            ankle = np.stack([fx, np.zeros(T), fz], axis=1)
        else:
            # Both feet: planted in stance, held at their take-off offset from the pelvis in flight.
            x_plant = g.speed * (step * g.period + 0.5 * g.stance_s)
            in_stance = ~np.isnan(phase)
            tf = np.mod(t, g.period) - g.stance_s
            # In flight the feet tuck up (a half sine, TUCK of the body height at mid-flight): the legs
            # leave the floor by retracting, as jumpers do, instead of being jerked up rigidly.
            tuck = TUCK * height * np.sin(np.pi * np.clip(tf / g.flight_s, 0.0, 1.0))
            ankle_fl = np.stack([xp - half_stride + 2 * half_stride * _smoothstep(tf / g.flight_s),
                                 np.zeros(T), zp - (z_touch - ankle_h) + tuck], axis=1)
            ankle = np.where(in_stance[:, None], np.stack([x_plant, np.zeros(T), np.full(T, ankle_h)], 1),
                             ankle_fl)
        hip = root.copy()
        hf, kn, an = _leg_ik(hip, ankle, l1, l2)
        if g.alternate:
            # Heel rise: in late stance, past 28° of dorsiflexion, the foot rolls over its ball (the toe
            # joint, which stays planted).
            a, b = P["foot_fwd"], P["toe_drop"]
            late = in_stance & (phase > 0.5)
            pitch = np.zeros(T)
            for _ in range(4):
                pitch = np.where(late, np.maximum(an + pitch - np.radians(28.0), 0.0), 0.0)
                ank = np.stack([np.where(late, fx + a - a * np.cos(pitch) + b * np.sin(pitch), fx),
                                np.zeros(T),
                                np.where(late, fz - b + a * np.sin(pitch) + b * np.cos(pitch), fz)],
                               axis=1)
                hf, kn, an = _leg_ik(hip, ank, l1, l2)
                an = an - pitch
            # Swing: the ankle eases from its take-off angle to its next touch-down angle (before the
            # first touch-down it holds that touch-down angle).
            edges = np.flatnonzero(np.diff(in_stance.astype(np.int8)))
            if edges.size and not in_stance[0]:
                an[: edges[0] + 1] = an[edges[0] + 1]
            for e0, e1 in itertools.pairwise(edges):
                if in_stance[e0] and not in_stance[e0 + 1]:  # take-off at e0, touch-down at e1 + 1
                    u = _smoothstep(np.linspace(0.0, 1.0, e1 - e0 + 2))[1:-1]
                    an[e0 + 1:e1 + 1] = an[e0] + (an[e1 + 1] - an[e0]) * u
        rot[:, skel.index(f"{cap}UpLeg")] = axis_angle_quat(-_Y, hf)
        rot[:, skel.index(f"{cap}Leg")] = axis_angle_quat(_Y, kn)
        rot[:, skel.index(f"{cap}Foot")] = axis_angle_quat(-_Y, an)
        if g.alternate:
            rot[:, skel.index(f"{cap}ToeBase")] = axis_angle_quat(-_Y, pitch)  # toes stay flat
        # Arms: bent elbows, swinging against the leg on the same side.
        swing = 0.5 * np.sin(2 * np.pi * t / (2 * g.period) + (np.pi if lead else 0.0)) if g.alternate \
            else -0.3 * np.cos(2 * np.pi * t / g.period)
        rot[:, skel.index(f"{cap}Arm")] = quat_mul(axis_angle_quat(-_Y, swing),
                                                   axis_angle_quat(-s * _X, np.full(T, np.radians(-8))))
        rot[:, skel.index(f"{cap}ForeArm")] = axis_angle_quat(-_Y, np.full(T, np.radians(70 if g.alternate
                                                                                  else 40)))
    # A slight forward trunk lean for the run.
    if g.speed > 0:
        rot[:, skel.index("Spine")] = axis_angle_quat(_Y, np.full(T, np.radians(6.0)))
    return Motion(skeleton=skel, fps=fps, root_pos=root, rotations=rot, name=name)


def probe_motion(name: str, *, duration: float = 5.0, fps: float = 60.0, height: float = 1.75,
                 radius: float = 3.0, speed: float | None = None) -> Motion:
    """A probe motion (see the module docstring): ``walk``, ``turn``, ``zigzag``, ``hop`` or ``run``.

    Args:
        duration: seconds. fps: frame rate. height: standing height of the body, m.
        radius: turn radius (m) of ``turn`` and ``zigzag``.
        speed: forward speed (m/s): the walk's (default 1.3) or the run's (default 2.2).
    """
    from simglove.motion.gait import builtin_walk

    if name not in PROBES:
        raise ValidationError(unknown_choice("probe motion", name, PROBES))
    for key, v, lo, hi in (("duration", duration, 0.0, 3600.0), ("fps", fps, 1.0, 1000.0),
                           ("height", height, 0.5, 2.5)):
        if not (lo < v <= hi):  # NaN fails too
            raise ValidationError(f"probe {name}: {key} must be in ({lo:g}, {hi:g}], got {v}")
    if not (np.isfinite(radius) and radius != 0.0):
        raise ValidationError(f"probe {name}: radius must be a non-zero finite length (m), got {radius}")
    if speed is not None and not (0.0 < speed < 15.0):
        raise ValidationError(f"probe {name}: speed must be in (0, 15) m/s, got {speed}")
    if name in ("walk", "turn", "zigzag"):
        walk = builtin_walk(duration=duration, fps=fps, height=height, speed=1.3 if speed is None else speed)
        if name == "walk":
            return walk
        T = walk.n_frames
        if name == "turn":
            k = np.full(T, 1.0 / radius)
        else:
            # Alternate every 1.5 s of walking, easing in and out of each turn.
            t = np.arange(T) / fps
            k = np.sin(np.pi * t / 1.5) / radius
        out = bend_path(walk, k)
        return Motion(out.skeleton, out.fps, out.root_pos, out.rotations,
                      name=f"probe:{name}(radius={radius:g})")
    if name == "hop":
        g = _Gait(stance_s=0.25, flight_s=0.2, speed=0.0, alternate=False, leg_at_touch=0.97)
    else:
        g = _Gait(stance_s=0.22, flight_s=0.2, speed=2.2 if speed is None else speed, alternate=True,
                  leg_at_touch=0.98)
    return _bouncing_motion(g, duration, fps, height, name=f"probe:{name}")


def load_any(spec: str, *, length_unit: str | float | None = None, seconds: float | None = None,
             notes: list[str] | None = None) -> Motion:
    """A motion from ``probe:NAME`` (:func:`probe_motion`; ``probe:hop?duration=20``), or anything
    :func:`simglove.playback.load_motion` reads (``notes`` as there); trimmed to ``seconds``."""
    from simglove import playback

    if spec.startswith("probe:"):
        name, _, query = spec[len("probe:"):].partition("?")
        kwargs: dict[str, Any] = {}
        for item in filter(None, query.split("&")):
            k, _, v = item.partition("=")
            if k not in ("duration", "fps", "height", "radius", "speed"):
                raise ValidationError(unknown_choice(f"probe:{name} parameter", k,
                                                     ("duration", "fps", "height", "radius", "speed")))
            try:
                kwargs[k] = float(v)
            except ValueError:
                raise ValidationError(f"probe parameter {k}={v!r} is not a number") from None
        if seconds is not None and "duration" not in kwargs:
            kwargs["duration"] = max(float(seconds), 1.0)
        motion = probe_motion(name, **kwargs)
        if length_unit is not None and notes is not None:
            notes.append(f"note: {spec} is built in (metres): the length unit {length_unit} is for BVH files")
    else:
        motion = playback.load_motion(spec, length_unit=length_unit, notes=notes)
    return playback.trim(motion, seconds)
