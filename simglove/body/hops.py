"""Two-footed hops made physically consistent: a ballistic body over feet that stay put.

The glove's hop (both fingers together) reaches the legs through the walk's mapping curves, which read
the finger's curl on the desk as a swing: the mapped legs flex through each stance and extend in the
air. The foot lock derives the root from pinned feet, so it turns this into a root that brakes at 2-3 g
after each landing and backs up before each take-off (``docs/physics.md``). No body on a floor moves
like that; the simulated one kept its speed and slid its lightly loaded feet at 5-6 mm/frame.

:func:`consistent_hops` rebuilds such a motion around what a hopping body must do:

* **Flights** are where the input lifts the body (``lift`` above :data:`AIRBORNE_LIFT_M` for at least
  :data:`MIN_FLIGHT_S`, gaps of up to :data:`GAP_S` closed, at most :data:`MAX_FLIGHT_S`). The body's
  centre of mass flies a free-fall arc as long as the flight, at a constant horizontal speed (the
  pelvis goes where that puts it: :mod:`simglove.body.hop_com`); the legs are the mapped ones (the
  tuck, the spread), eased in from the take-off pose and out into the landing pose over :data:`BLEND_S`.
* **Stances** keep both feet flat and fixed, side by side under the COM (on average over the stance;
  a foot the legs cannot reach there stays under the pelvis's course at mid-stance). The
  pelvis dips on a curve whose end slopes are the landing and take-off speeds (depth about ``v·T/π``,
  at most what :data:`MIN_LEG` allows); a stance that cannot, or lasts much longer than the usual one
  (the hand rests), absorbs, stands, then crouches for the next push, and the body stops travelling
  while it stands (:func:`stance_height`); next to each flight the pelvis bends so that the COM leaves
  and meets the arc at its speed. The legs are solved to the feet: hip flexion, adduction and
  knee by damped Gauss-Newton on the joint axes of MuJoCo's kinematics, the ankle keeping the sole
  flat, the heel rising about the ball of the foot where the ankle runs out of dorsiflexion, the toes
  flat, the hip's rotation taking the body's turn (a planted foot does not turn with it), a rolled sole
  resting on its lower edge. A foot missed by more than :data:`IK_FAIL_M` raises :class:`HopFitError`.
* **Travel** follows ``travel_xy`` (the paper's wrist course: the direction the hand hops in), at its
  smoothed speed but at most :data:`MAX_SPEED_M_S`: the walk's wrist scale reads the hand's hop as
  4 m/s, which no two-footed hop at this cadence reaches.

The root's orientation and every other joint (spine, arms, ankle inversion) stay the input's.
:func:`two_footed` tells such a motion from a gait (legs in phase, real flights).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from simglove.body.builder import Humanoid
from simglove.body.footlock import AIRBORNE_LIFT_M
from simglove.body.hop_com import (
    COM_PASSES,
    com_and_support,
    com_arcs,
    match_take_off_and_landing,
)
from simglove.body.hop_legs import (  # BLEND_S, IK_FAIL_M: named in the docstring, imported from here
    BLEND_S,  # noqa: F401
    IK_FAIL_M,
    flight_legs,
    leg_columns,
    smoothstep,
    stance_frame,
    stance_legs,
)
from simglove.body.leg_ik import LegSolver
from simglove.body.stance_yaw import pelvis_yaw
from simglove.canonical import GRAVITY, JOINT_NAMES, SIDES
from simglove.errors import HopFitError, ValidationError
from simglove.metrics import runs

F = NDArray[np.float64]
#: Shortest flight (s): shorter lifts (a run's, a long stride's: at most 4 frames at 60 Hz) stay stance.
MIN_FLIGHT_S = 0.1
#: Longest flight (s, apex ``g·T²/8`` = 0.31 m): a longer lift (the hand held up) flies this long, then
#: stands.
MAX_FLIGHT_S = 0.5
#: Lift gaps of up to this (s, rounded to frames) do not split a flight (the tracker dips for a frame).
GAP_S = 0.04
#: Travel speed cap (m/s). Measured on six takes of the virtual hop (20 s, auto assist): 0.3 m/s keeps
#: the physical touching skate at 0.85-1.6 mm/frame, 0.6 m/s gives 1.3-2.1, 1.0 m/s 1.5-2.1.
MAX_SPEED_M_S = 0.3
#: The travel speed is the input course's, smoothed with a Gaussian of this sigma (s: about a hop).
SPEED_SMOOTH_S = 1.2
#: Leg length (hip to ankle) at touch-down and take-off, as a fraction of the straight leg.
LEG_REACH = 0.95
#: The shortest the legs fold to in a stance's dip (hip to ankle, fraction of the straight leg; the knee
#: near 120°): a dip deeper than ``(LEG_REACH - MIN_LEG)`` legs is capped (the virtual hop's are 0.28).
MIN_LEG = 0.55
#: A stance longer than this many times the median stance stands up between landing and take-off.
LONG_STANCE = 2.0
#: Shortest time (s) a resting body takes to stand up from a landing's crouch, or to crouch for a push.
STAND_UP_S = 0.3
#: Correlation of the two hips' flexion above which the legs move together (:func:`two_footed`; the
#: virtual hop 0.92, the walks, zigzag, run and big strides -0.82 to -0.92).
IN_PHASE = 0.5
#: A stance whose feet, moved under the COM, the legs miss by more than this (m) keeps its feet where
#: they last reached.
SHIFT_TOL_M = 5e-4
#: At most this many times a flight's legs are cleared of the floor again after its arc moved the body.
FLOOR_ROUNDS = 3
#: Fits after the feet's last move under the COM that only match the take-off and landing speeds (each
#: refit of the stance legs undoes part of the previous match: one round leaves 0.1 m/s, two 0.01).
MATCH_ROUNDS = 2


def hop_phases(lift: F, fps: float) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Half-open frame runs ``(flights, stances)`` of ``lift (T,)`` (m) at ``fps`` Hz: flights as the
    module docstring says (inside the take: a flight cut by its start or end stays stance), stances
    the frames between them, the take's first and last included."""
    T = lift.shape[0]
    air = lift > AIRBORNE_LIFT_M
    gap = round(GAP_S * fps)
    r = runs(air)
    for (_, b0), (a1, _) in itertools.pairwise(r):
        if a1 - b0 <= gap:
            air[b0:a1] = True
    longest = round(MAX_FLIGHT_S * fps)
    flights = [(a, min(b, a + longest)) for a, b in runs(air)
               if (b - a) / fps >= MIN_FLIGHT_S and a > 0 and b < T]
    if not flights:
        return [], [(0, T)]
    edges = [0, *[x for f in flights for x in f], T]
    return flights, [(edges[2 * i], edges[2 * i + 1]) for i in range(len(flights) + 1)]


def two_footed(humanoid: Humanoid, qpos: F, fps: float, lift: F) -> bool:
    """Whether ``qpos (T, nq)`` with ``lift (T,)`` is a two-footed hop: at least two flights
    (:func:`hop_phases`) and the hips flexing together (correlation above :data:`IN_PHASE`)."""
    if len(hop_phases(np.asarray(lift, dtype=np.float64), fps)[0]) < 2:
        return False
    left, right = (qpos[:, humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_hip_flex")]] for s in SIDES)
    if np.std(left) < 1e-9 or np.std(right) < 1e-9:
        return False
    return bool(np.corrcoef(left, right)[0, 1] > IN_PHASE)


def _half_dip(v: float, typical_s: float, max_dip: float) -> tuple[float, float]:
    """(depth m, duration s) of a quarter sine absorbing (or giving) a vertical speed ``v``: the typical
    stance's half, its depth ``v·typical/π``, at most ``max_dip`` (then shorter, the same end slope)."""
    depth = min(v * typical_s / np.pi, max_dip)
    return depth, (0.5 * np.pi * depth / v if v > 0.0 else 0.0)


def _stands(n: int, fps: float, v_in: float, v_out: float, typical_s: float, max_dip: float) -> bool:
    """Whether a stance absorbs and pushes on two quarter sines instead of one dip (:func:`stance_height`):
    the take's first or last, one that would dip deeper than ``max_dip``, or one longer than
    :data:`LONG_STANCE` typical ones with time to stand up in between."""
    dur = n / fps
    if v_in <= 0.0 or v_out <= 0.0:
        return True
    h_in, h_out = _half_dip(v_in, typical_s, max_dip)[1], _half_dip(v_out, typical_s, max_dip)[1]
    if 0.5 * (v_in + v_out) * dur / np.pi > max_dip:  # one dip would fold the legs too far
        return dur >= h_in + h_out  # (else the capped dip: the best there is)
    return dur > LONG_STANCE * typical_s and dur >= h_in + h_out + 2.0 * max(h_in, h_out)


def stance_height(n: int, fps: float, v_in: float, v_out: float, typical_s: float, z_touch: float,
                  max_dip: float = np.inf) -> F:
    """``(n,)`` pelvis heights (m) over a stance of ``n`` frames between a landing at ``v_in`` and a
    take-off at ``v_out`` (m/s, downward and upward; 0 where the take starts or ends), frame ``i`` at
    ``(i + 0.5) / fps`` s after the touch-down.

    A stance between two flights dips on ``-A·sin(π t/T) + B·sin(2π t/T)`` below ``z_touch``, ``A =
    v̄·T/π`` (``v̄`` the two speeds' mean), ``B = T·(v_out - v_in)/(4π)``: its end slopes are the landing
    and take-off speeds. Otherwise (:func:`_stands`) a quarter sine absorbs the landing speed
    (``typical_s / 2`` long and ``v_in·typical_s/π`` deep, or shallower and shorter within ``max_dip``)
    and its mirror image gives the take-off speed; between them the body stands up (a smoothstep of half a
    typical stance), stands and crouches again where there is time for a rise as slow as the quarter
    sines, and else eases from the one crouch to the other (each rise or crouch at least
    :data:`STAND_UP_S`). The take's first stance (``v_in = 0``) only
    crouches and pushes, the last only lands; one shorter than its crouch starts part-way down it."""
    t = (np.arange(n) + 0.5) / fps
    dur = n / fps
    if not _stands(n, fps, v_in, v_out, typical_s, max_dip):
        A = min(0.5 * (v_in + v_out) * dur / np.pi, max_dip)
        B = dur * (v_out - v_in) / (4.0 * np.pi)
        return z_touch - A * np.sin(np.pi * t / dur) + B * np.sin(2.0 * np.pi * t / dur)
    d_in, h_in = _half_dip(v_in, typical_s, max_dip)
    d_out, h_out = _half_dip(v_out, typical_s, max_dip)
    w = dur - t  # time to the take-off
    between = dur - h_in - h_out
    up = max(0.5 * typical_s, STAND_UP_S)  # each rise or crouch
    if v_in > 0.0 and v_out > 0.0:
        up = min(up, 0.5 * between)
        if up + 1e-9 < max(h_in, h_out):  # no time to stand up: hold the crouch, easing between depths
            z = z_touch - d_in - (d_out - d_in) * smoothstep((t - h_in) / max(between, 1e-9))
            z = np.where(t < h_in, z_touch - d_in * np.sin(0.5 * np.pi * t / h_in), z)
            return np.where(w < h_out, z_touch - d_out * np.sin(0.5 * np.pi * w / h_out), z)
    z = np.full(n, z_touch)
    if v_in > 0.0:  # (not where the take starts)
        z = np.where(t < h_in, z_touch - d_in * np.sin(0.5 * np.pi * t / h_in), z)
        rise = (t >= h_in) & (t < h_in + up)
        z = np.where(rise, z_touch - d_in * (1.0 - smoothstep((t - h_in) / up)), z)
    if v_out > 0.0:  # (not where the take ends)
        crouch = (w >= h_out) & (w < h_out + up)
        z = np.where(crouch, z_touch - d_out * smoothstep((h_out + up - w) / up), z)
        z = np.where(w < h_out, z_touch - d_out * np.sin(0.5 * np.pi * w / h_out), z)
    return z


def _moving(stances: list[tuple[int, int]], speeds: list[tuple[float, float]], T: int, fps: float,
            typical: float, max_dip: float) -> F:
    """``(T,)`` in [0, 1]: how much of the course's speed the body travels at. A stance that stands up
    (:func:`_stands`) slows to a stop over its landing half-dip and speeds up again over its take-off
    crouch; ``speeds``: each stance's (landing, take-off) vertical speeds."""
    out = np.ones(T)
    for (a, b), (v_in, v_out) in zip(stances, speeds, strict=True):
        if not _stands(b - a, fps, v_in, v_out, typical, max_dip):
            continue
        t = (np.arange(a, b) - a + 0.5) / fps
        stop = np.zeros(b - a)
        if v_in > 0.0:  # a landing: slow down
            h = max(_half_dip(v_in, typical, max_dip)[1], 1.0 / fps)
            stop = np.maximum(stop, 1.0 - smoothstep(t / h))
        if v_out > 0.0:  # a take-off: speed up
            h = max(_half_dip(v_out, typical, max_dip)[1], 1.0 / fps)
            stop = np.maximum(stop, smoothstep((t - ((b - a) / fps - h)) / h))
        out[a:b] = stop
    return out


def consistent_hops(humanoid: Humanoid, qpos: F, fps: float, lift: F, travel_xy: F) -> F:
    """``(T, nq)``: the two-footed hop ``qpos`` rebuilt as the module docstring says.

    Args:
        qpos: the edited motion (foot-locked or not: its root position is replaced).
        fps: frame rate, Hz.
        lift: ``(T,)`` metres the input raises the body (the mapper's, per frame).
        travel_xy: ``(T, 2)`` the course the hop travels along (the wrist's root), m.

    With fewer than two flights there is nothing to fit: returns a copy of ``qpos``.

    Raises:
        ValidationError: shapes that do not match the frames, NaN or inf.
        HopFitError: the legs cannot reach their planted feet somewhere (by more than
            :data:`IK_FAIL_M`), naming the time.
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    T = qpos.shape[0]
    lift = np.asarray(lift, dtype=np.float64)
    travel_xy = np.asarray(travel_xy, dtype=np.float64)
    if lift.shape != (T,) or travel_xy.shape != (T, 2):
        raise ValidationError(f"hops: lift must be ({T},) and travel_xy ({T}, 2) like the frames, got "
                              f"{lift.shape} and {travel_xy.shape}")
    if not (np.all(np.isfinite(lift)) and np.all(np.isfinite(travel_xy)) and np.all(np.isfinite(qpos))):
        raise ValidationError("hops: qpos, lift and travel_xy must be finite (NaN/inf found)")
    flights, stances = hop_phases(lift, fps)
    out = qpos.copy()
    if len(flights) < 2:
        return out
    legs = LegSolver(humanoid)
    yaw = pelvis_yaw(qpos)
    typical = float(np.median([(b - a) / fps for a, b in stances[1:-1]]))
    takeoff = [GRAVITY * (b - a) / fps / 2.0 for a, b in flights]
    speeds = [(takeoff[i - 1] if i > 0 else 0.0, takeoff[i] if i < len(takeoff) else 0.0)
              for i in range(len(stances))]
    reach = LEG_REACH * legs.leg
    max_dip = (LEG_REACH - MIN_LEG) * legs.leg
    # -- the course: the input's direction, its smoothed speed capped; no travel while the body stands --
    v = gaussian_filter1d(np.gradient(travel_xy, axis=0) * fps, SPEED_SMOOTH_S * fps, axis=0, mode="nearest")
    speed = np.linalg.norm(v, axis=1)
    v *= (np.minimum(speed, MAX_SPEED_M_S) / np.maximum(speed, 1e-12))[:, None]
    v *= _moving(stances, speeds, T, fps, typical, max_dip)[:, None]
    xy = qpos[0, 0:2] + np.cumsum(v, axis=0) / fps
    # -- the height: free fall in flight, a dip in stance -------------------------------------------------
    half_stance_travel = 0.5 * typical * float(np.median(np.linalg.norm(v, axis=1)))
    z_touch = legs.ankle_h + legs.hip_drop + float(np.sqrt(max(reach**2 - half_stance_travel**2,
                                                              0.25 * reach**2)))
    z = np.empty(T)
    for (a, b), v0 in zip(flights, takeoff, strict=True):
        t = (np.arange(a, b) - (a - 0.5)) / fps  # the take-off lies between frames a - 1 and a
        z[a:b] = z_touch + v0 * t - 0.5 * GRAVITY * t**2
    for (a, b), (v_in, v_out) in zip(stances, speeds, strict=True):
        z[a:b] = stance_height(b - a, fps, v_in, v_out, typical, z_touch, max_dip)
    # -- the legs to the feet; then the COM (not the pelvis) flies the arcs, and stands over the feet ------
    centres = [xy[stance_frame(i, a, b, len(stances))].copy() for i, (a, b) in enumerate(stances)]
    out[:, 0:2] = xy
    out[:, 2] = z
    leg_cols = leg_columns(legs)
    misses = stance_legs(out, qpos, legs, stances, centres, yaw)
    good = [(e, c.copy()) for (e, _), c in zip(misses, centres, strict=True)]  # per stance: miss, centre
    kept: set[int] = set()  # stances whose feet stay where the legs last reached them
    for it in range(COM_PASSES + MATCH_ROUNDS):
        flight_legs(out, qpos, legs, flights, fps)
        com, support = com_and_support(humanoid, out, stances, yaw)
        root = com_arcs(com, out[:, 0:3], flights, fps)
        out[:, 0:3] = match_take_off_and_landing(com, root, flights, fps)
        if it < COM_PASSES:
            # The feet under the COM (moved with the pelvis by the match): its mean offset from the support.
            com = com + (out[:, 0:3] - root)
            for i, (a, b) in enumerate(stances):
                if i not in kept:
                    centres[i] = centres[i] + np.mean(com[a:b, :2] - support[i], axis=0)
        misses = stance_legs(out, qpos, legs, stances, centres, yaw, warm=True)
        # A stance whose feet the shift under the COM put out of the legs' reach (a deep crouch: the ankle
        # at its limit) goes back to the centre its legs reached best, if they reach it better now.
        for i in [i for i, (e, _) in enumerate(misses) if e > max(SHIFT_TOL_M, good[i][0])]:
            a, b = stances[i]
            shifted = (misses[i], centres[i], out[a:b, leg_cols].copy())
            centres[i] = good[i][1].copy()
            back = stance_legs(out, qpos, legs, stances, centres, yaw, warm=True, which=[i])[i]
            if back[0] < shifted[0][0]:
                misses[i] = back
                kept.add(i)
            else:  # the shifted fit stands
                misses[i], centres[i], out[a:b, leg_cols] = shifted
        good = [(e, c.copy()) if e <= max(SHIFT_TOL_M, g[0]) else g
                for (e, _), c, g in zip(misses, centres, good, strict=True)]
    # The last fit moved no feet and matched the speeds: the flights' legs and arcs on it.
    flight_legs(out, qpos, legs, flights, fps)
    com, _ = com_and_support(humanoid, out, [], yaw)
    out[:, 0:3] = com_arcs(com, out[:, 0:3], flights, fps)
    for _ in range(FLOOR_ROUNDS):
        # The COM's arc may lower the body's first or last frames in the air below where the flight legs
        # were kept clear of the floor: clear them again at the new height, and fly the arc again.
        air = [f for a, b in flights for f in range(a, b)]
        if not air or min(legs.lowest(out[f]) for f in air) > -1e-4:
            break
        flight_legs(out, qpos, legs, flights, fps)
        com, _ = com_and_support(humanoid, out, [], yaw)
        out[:, 0:3] = com_arcs(com, out[:, 0:3], flights, fps)
    for f in (f for a, b in flights for f in range(a, b)):
        # (a flight of a few frames whose legs, all stance pose, still reach under the floor: the body is
        # raised clear, off its arc by as much, a millimetre or two)
        out[f, 2] -= min(0.0, legs.lowest(out[f]))
    worst = max(misses)
    if worst[0] > IK_FAIL_M:
        raise HopFitError(f"hops: the legs cannot reach their planted feet at {worst[1] / fps:.2f} s "
                          f"({worst[0] * 1000:.0f} mm short): the hop is not rebuilt")
    return out
