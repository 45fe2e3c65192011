"""Foot-locked root motion and swing-foot clearance: the kinematic constraints the paper could not keep.

The paper drives the body's root from the wrist (scaled), so the feet slide whenever the legs' stride
and the wrist's travel disagree, and a mapped knee that bends a little less lets the swing foot scuff the
floor — its Sec. 7 names foot contact as the main flaw. Here, frame by frame:

* **Swing clearance.** A foot moving forward relative to the pelvis (faster than :data:`SWING_SPEED_M_S`,
  for at least :data:`MIN_SWING_S`) is swinging; if its lowest point is under the supporting foot's
  by less than :data:`CLEARANCE_M`, its knee (and, by half as much, its hip) must flex until it clears.
  Those per-frame needs are wrapped in a smooth envelope (:func:`smooth_envelope`,
  :data:`CLEARANCE_SMOOTH_S`) that is never below them, so the knee bends into and out of the swing
  instead of flicking by tens of degrees in a frame.
* **Foot lock.** The supporting foot — the lowest of the feet that are not swinging — pivots on its
  lowest corner, and the root moves by minus that corner's displacement, so the legs set the speed.
  Heading and orientation stay the input's (the wrist still steers), but a foot that is not swinging
  keeps its heading, the hip's rotation taking the body's turn (:mod:`simglove.body.stance_yaw`); the
  height puts the lowest foot
  on the floor (a swing foot the clearance fix could not lift raises the body rather than sink in),
  plus any lift the input asks for. While the input lifts the body (a hop's flight), the
  root carries on at its last velocity.
* **Ballistic flights** (``ballistic=True``, off by default). The floor only pushes, so a body cannot
  fall faster than gravity: where the legs retract faster than free fall from the root's current
  vertical speed, the feet leave the floor. Such free-fall arcs (:func:`free_fall_arcs`) are kept where
  the input asks for a flight (at least :data:`BALLISTIC_MIN_LIFT_S` of lift above
  :data:`AIRBORNE_LIFT_M` within the arc), and the root coasts over them (:func:`ballistic_flights`).
  A hop's mapped legs extend at up to 3.5 m/s and then tuck on the floor; with this the body takes off
  at that speed and tucks in the air (feet up to 0.6-0.8 m high: ``docs/physics.md``).

Look-ahead: frame ``t`` uses frames up to ``t +`` :func:`lookahead_frames` (the envelope's reach), so a
change at frame ``t`` leaves frames before ``t -`` that many untouched (with ``ballistic=True`` an arc's
frames also depend on its whole length, up to the landing: an offline option).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.body.stance_yaw import hold_stance_yaw
from simglove.canonical import GRAVITY, JOINT_NAMES, SIDES, joint
from simglove.errors import ValidationError
from simglove.metrics import runs
from simglove.sim.record import foot_corners

F = NDArray[np.float64]
#: Lift (m) above which the body is taken to be airborne (no pivot foot).
AIRBORNE_LIFT_M = 0.01
#: A foot moving forward relative to the pelvis faster than this (m/s) is swinging.
SWING_SPEED_M_S = 0.3
#: Height (m) the swinging foot's lowest point keeps above the supporting foot's.
CLEARANCE_M = 0.015
#: A "swinging" foot (moving forward relative to the pelvis) more than this (m) below the other is not
#: scuffing but carrying the body while the other is lifted (a long stride's or a hop's landing): the
#: clearance fix leaves it alone. A stiff-kneed swing foot sits up to ~9 cm below the stance foot; the
#: edited big strides had "swing" feet 12-62 cm below, and folding them by up to 120° knelt the body.
MAX_SCUFF_M = 0.12
#: Shortest swing (s): a foot that moves forward relative to the pelvis for less is not swinging (a
#: human swing lasts 0.3-0.5 s; the mapped legs' stance foot can flick forward for a few frames).
MIN_SWING_S = 0.1
#: Wrist-lifted time (s) a free-fall arc must contain to be kept as a flight (:func:`ballistic_flights`):
#: a run's or a long stride's arcs hold at most 4 lifted frames at 60 Hz, the hop's 5-17.
BALLISTIC_MIN_LIFT_S = 0.1
#: Radius (s) of the clearance envelope's running means (:func:`smooth_envelope`): the knee reaches a
#: needed flexion over about four times this (~0.2 s).
CLEARANCE_SMOOTH_S = 0.05


def _radius(fps: float) -> int:
    return max(1, round(CLEARANCE_SMOOTH_S * fps))


def lookahead_frames(fps: float) -> int:
    """How many frames ahead :func:`foot_lock` looks at ``fps`` Hz: the envelope's reach (4 radii) on
    top of the swing ramp's (a swing's end within one radius) and the swing labels' (whether a swing
    lasts :data:`MIN_SWING_S`, after the one-frame gap closing)."""
    r = _radius(fps)
    return 4 * r + r + _min_swing_frames(fps)


def _min_swing_frames(fps: float) -> int:
    return max(1, round(MIN_SWING_S * fps))


def smooth_envelope(x: F, radius: int) -> F:
    """A smooth curve never below ``x (T, ...)`` (along axis 0): a running maximum over ``±2·radius``
    frames, then two running means over ``±radius``. Each output is a weighted mean of maxima over
    windows that contain the input frame, hence ``>= x``; the result is piecewise quadratic, with ramps
    rising over ``4·radius + 1`` frames, at most ``1 / (2·radius + 1)`` of a spike per frame."""
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    if radius < 1 or x.shape[0] == 0:
        return x.copy()
    y = maximum_filter1d(x, size=4 * radius + 1, axis=0, mode="nearest")
    for _ in range(2):
        y = uniform_filter1d(y, size=2 * radius + 1, axis=0, mode="nearest")
    return np.maximum(y, x)  # rounding only


def _corners(m: mujoco.MjModel, d: mujoco.MjData, h: Humanoid, q: F) -> F:
    d.qpos[:] = q
    d.qpos[0:3] = 0.0
    mujoco.mj_kinematics(m, d)
    return foot_corners(m, d, h)


def _lasting(swing: NDArray[np.bool_], n: int) -> NDArray[np.bool_]:
    """``swing (T, 2)`` with one-frame gaps closed, then runs shorter than ``n`` frames dropped (but for
    those the clip's start or end cuts: they may be longer)."""
    T = swing.shape[0]
    out = np.zeros(swing.shape, dtype=bool)
    for k in range(swing.shape[1]):
        s = swing[:, k].copy()
        s[1:-1] |= s[:-2] & s[2:]
        for a, b in runs(s):
            out[a:b, k] = b - a >= n or a <= 1 or b == T
    return out


def _swing_ramp(swing: NDArray[np.bool_], n: int) -> F:
    """``(T, 2)`` in [0, 1]: 0 outside swing, rising linearly over the first ``n`` frames of each swing
    run and falling over its last ``n`` (``swing`` as :func:`_lasting` leaves it), so the clearance asked
    of a swing foot grows from its toe-off and shrinks into its touch-down."""
    out = np.zeros(swing.shape)
    for k in range(swing.shape[1]):
        for a, b in runs(swing[:, k]):
            i = np.arange(b - a)
            out[a:b, k] = np.minimum(1.0, np.minimum(i + 1, b - a - i) / n)
    return out


def free_fall_arcs(z: F, fps: float, g: float = GRAVITY) -> tuple[F, NDArray[np.bool_]]:
    """The root height ``z (T,)`` (m) where it would not fall faster than ``g`` (m/s²): a forward pass
    that, from a frame on the floor, takes off when the next frame's ``z`` is under the free-fall
    continuation of the current vertical speed (frame differences), and lands where ``z`` meets the
    arc again. Returns the height ``(T,)``, never below ``z``, and the ``(T,)`` mask of arc frames."""
    T = z.shape[0]
    dt = 1.0 / fps
    out = z.copy()
    air = np.zeros(T, dtype=bool)
    v = 0.0
    for t in range(1, T):
        pred = out[t - 1] + v * dt - 0.5 * g * dt * dt
        if z[t] < pred and (air[t - 1] or v > 0.0):
            out[t] = pred
            air[t] = True
            v -= g * dt
        else:
            out[t] = z[t]
            v = (out[t] - out[t - 1]) / dt
    return out, air


def ballistic_flights(root: F, lift: F, fps: float, *, min_lift_s: float = BALLISTIC_MIN_LIFT_S) -> F:
    """``(T, 3)`` root positions like ``root`` (m; the foot-locked root) with ballistic flights.

    The free-fall arcs of the height (:func:`free_fall_arcs`) that contain at least ``min_lift_s`` of
    ``lift (T,)`` above :data:`AIRBORNE_LIFT_M` (the input's flights) replace the height there; over
    their frames outside the input's flight the horizontal velocity is constant, the one at take-off (a
    running mean of the steps before, as the foot lock carries it through the input's flights, which
    keep the foot lock's own coasting); elsewhere the root moves by ``root``'s steps. (One velocity
    over the whole arc, the lifted frames included, was tried: the edited hop fell.)
    Look-ahead: an arc's frames depend on the arc up to its landing.
    """
    T = root.shape[0]
    out = root.copy()
    if T < 3:
        return out
    z, air = free_fall_arcs(root[:, 2], fps)
    lifted = lift > AIRBORNE_LIFT_M
    need = max(1, round(min_lift_s * fps))
    keep = np.zeros(T, dtype=bool)
    for a, b in runs(air):
        if lifted[a:min(b + 1, T)].sum() >= need:
            keep[a:b] = True
    out[:, 2] = np.where(keep, z, root[:, 2])
    dt = 1.0 / fps
    vel = np.zeros(2)
    for t in range(1, T):
        if keep[t] and not lifted[t]:  # the input's flight itself coasts already (the foot lock)
            out[t, 0:2] = out[t - 1, 0:2] + vel * dt
        else:
            out[t, 0:2] = out[t - 1, 0:2] + (root[t, 0:2] - root[t - 1, 0:2])
            vel = 0.8 * vel + 0.2 * (out[t, 0:2] - out[t - 1, 0:2]) / dt
    return out


def foot_lock(humanoid: Humanoid, qpos: F, fps: float, lift: F | None = None, *,
              clearance: float = CLEARANCE_M, ballistic: bool = False, hold_yaw: bool = True) -> F:
    """``(T, nq)`` coordinates like ``qpos`` with swing clearance and the root's x, y, z from the feet.

    Args:
        qpos: input coordinates; their root x, y, z are ignored, orientation and hinges kept (but for
            the clearance fix and the stance feet's heading).
        fps: frame rate, Hz.
        lift: ``(T,)`` metres the input raises the body off the floor (default none).
        clearance: swing-foot clearance, m (0 turns the fix off).
        ballistic: free-fall flights where the input lifts the body (:func:`ballistic_flights`).
        hold_yaw: a foot that is not swinging keeps its heading: the hip's rotation takes the body's
            turn (:func:`~simglove.body.stance_yaw.hold_stance_yaw`).
    """
    T = qpos.shape[0]
    m = humanoid.model
    d = mujoco.MjData(m)
    out = qpos.copy()
    lift = np.zeros(T) if lift is None else np.asarray(lift, dtype=np.float64)
    if lift.shape != (T,):
        raise ValidationError(f"foot lock: lift must be ({T},) like the frames, got {lift.shape}")
    if not (np.isfinite(clearance) and clearance >= 0):
        raise ValidationError(f"foot lock: clearance must be >= 0 m (0: off), got {clearance}")
    knee = {s: int(humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_knee")]) for s in SIDES}
    hip = {s: int(humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_hip_flex")]) for s in SIDES}
    knee_hi = {s: joint(f"{s}_knee").range[1] for s in SIDES}
    hip_range = {s: joint(f"{s}_hip_flex").range for s in SIDES}
    rel = np.empty((T, 2, 16, 3))
    fwd = np.empty((T, 3))  # the pelvis's heading
    pelvis = m.body("pelvis").id
    for t in range(T):
        rel[t] = _corners(m, d, humanoid, out[t])
        fwd[t] = d.xmat[pelvis].reshape(3, 3)[:, 0]
    moving = np.zeros((T, 2), dtype=bool)
    if T > 1:
        # Forward speed of each foot relative to the pelvis, along the pelvis's heading.
        v = np.einsum("tkj,tj->tk", np.diff(rel.mean(axis=2), axis=0) * fps, fwd[1:])
        moving[1:] = v > SWING_SPEED_M_S
        moving = _lasting(moving, _min_swing_frames(fps))
    if hold_yaw and T > 1:
        out = hold_stance_yaw(humanoid, out, moving, fps)
        for t in range(T):
            rel[t] = _corners(m, d, humanoid, out[t])
    swing = moving if clearance > 0 else np.zeros((T, 2), dtype=bool)
    if clearance > 0 and T > 1:
        ramp = _swing_ramp(swing, _radius(fps))
        need = np.zeros((T, 2))  # knee flexion (rad) each frame needs for its swinging foot to clear
        for t in np.flatnonzero(swing.sum(axis=1) == 1):
            k = int(np.argmax(swing[t]))
            r = rel[t]
            if r[k, :, 2].min() < r[1 - k, :, 2].min() - MAX_SCUFF_M:
                continue  # far below the other: it carries the body (the other is lifted), not a scuff
            s = SIDES[k]
            want = clearance * ramp[t, k]
            q = out[t].copy()
            gain = 0.25  # m of foot rise per knee radian, re-measured after each step (secant)
            for _ in range(6):  # flex the knee (and hip) until the swing foot clears
                z0 = r[k, :, 2].min()
                deficit = r[1 - k, :, 2].min() + want - z0
                if deficit <= 0 or q[knee[s]] >= knee_hi[s]:
                    break
                step = float(np.clip(deficit / gain, 0.01, 0.35))
                step = min(step, knee_hi[s] - q[knee[s]])
                q[knee[s]] += step
                q[hip[s]] += 0.5 * step
                need[t, k] += step
                r = _corners(m, d, humanoid, q)
                gain = max((r[k, :, 2].min() - z0) / max(step, 1e-6), 0.03)
        bump = smooth_envelope(need, _radius(fps))
        for k, s in enumerate(SIDES):
            new_knee = np.minimum(out[:, knee[s]] + bump[:, k], knee_hi[s])
            out[:, hip[s]] = np.clip(out[:, hip[s]] + 0.5 * (new_knee - out[:, knee[s]]), *hip_range[s])
            out[:, knee[s]] = new_knee
        for t in np.flatnonzero(bump.max(axis=1) > 0):
            rel[t] = _corners(m, d, humanoid, out[t])
    low = rel[..., 2].min(axis=2)  # (T, 2) lowest point per foot, relative to the root
    support = np.where(swing, np.inf, low)
    support = np.where(np.isinf(support).all(axis=1, keepdims=True), low, support)
    # A swinging foot on the floor while the other is clearly off it carries the body all the same.
    grounded = low <= low[:, ::-1] - clearance
    support = np.where(grounded, low, support)
    out[:, 2] = -low.min(axis=1) + lift  # no foot below the floor, a swinging one included
    xy = np.empty((T, 2))
    xy[0] = qpos[0, 0:2]
    vel = np.zeros(2)
    dt = 1.0 / fps
    for t in range(1, T):
        if lift[t] > AIRBORNE_LIFT_M:
            xy[t] = xy[t - 1] + vel * dt
            continue
        k = int(np.argmin(support[t - 1]))  # the supporting foot
        i = int(np.argmin(rel[t - 1, k, :, 2]))  # its lowest corner is the pivot
        step = rel[t, k, i, :2] - rel[t - 1, k, i, :2]
        xy[t] = xy[t - 1] - step
        vel = 0.8 * vel + 0.2 * (-step / dt)
    out[:, 0:2] = xy
    if ballistic:
        out[:, 0:3] = ballistic_flights(out[:, 0:3], lift, fps)
    return out
