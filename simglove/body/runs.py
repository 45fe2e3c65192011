"""Runs made physically consistent: alternating single-leg stances with ballistic flights between.

The glove's run (fingers fast, strides long, each tip on the desk about a third of its cycle) reaches
the legs through the walk's mapping curves, and the foot lock then keeps a foot on the floor at every
frame: the edited run has no flight even when played kinematically, and its pelvis lurches by 15-20 cm
as the lock hands the body from one long-reaching leg to the other (``docs/physics.md``). The simulated
body fell from it within 3 s.

:func:`consistent_runs` rebuilds such a motion around what a running body does:

* **Steps** come from the mapped legs: each backward sweep of a hip (its flexion falling from a maximum
  to the next minimum, smoothed) is one stance of that leg, centred on the sweep's middle and
  :data:`RUN_DUTY` of the leg's cycle long (the run scenario's own duty is 0.35; runners at four steps
  a second stand 0.12-0.15 s); the centres are evened out against their neighbours and the pattern is
  extended past both ends of the take, which starts on a foot (:func:`run_steps`, :func:`stances`).
  Between one leg's stance and the other's, nothing touches: a flight.
* **Course**: the foot-locked root's, smoothed over about a step (:data:`COURSE_SMOOTH_S`): the heading
  the wrist steers, at the speed the mapped strides give, at most :data:`MAX_SPEED_M_S`.
* **Height**: free fall in each flight, take-off and landing at ``g·T/2``; each stance dips on the hop's
  curve (:func:`~simglove.body.hops.stance_height`) whose end slopes are those speeds, so the floor's
  push averages the body's weight over a step.
* **Legs**: the stance leg is solved to a foot planted flat :data:`STEP_HALF_WIDTH_M` to its side of
  the course, under the centre of mass at mid-stance along the heading (the heel rising about the ball
  where the ankle runs out, the hip's rotation taking the body's turn); the swing leg is the mapped one,
  eased from the take-off pose and into the touch-down pose over
  :data:`~simglove.body.hop_legs.BLEND_S`, its foot kept :data:`SWING_CLEAR_M` above the floor by the
  knee.
* **Centre of mass**: in each flight the pelvis moves so that the whole body's COM flies the free-fall
  arc (:mod:`simglove.body.hop_com`), and the stance next to it bends to meet the arc's speed.

The root's orientation and every joint but the legs' (spine, arms) stay the input's. :func:`running`
tells such a motion from a walk: legs in anti-phase at a stride frequency of at least
:data:`RUN_STRIDE_HZ`. Angles in radians, positions in metres, ``qpos`` order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks

from simglove.body.builder import Humanoid
from simglove.body.hop_com import com_and_support, com_arcs, match_take_off_and_landing
from simglove.body.hop_legs import BLEND_S, IK_FAIL_M, ball_at, smoothstep
from simglove.body.hops import FLOOR_ROUNDS, LEG_REACH, MIN_LEG, SHIFT_TOL_M, stance_height
from simglove.body.leg_ik import FOOT_JOINTS, LEG_JOINTS, LegSolver
from simglove.body.stance_yaw import hip_turn_sign, pelvis_yaw
from simglove.canonical import GRAVITY, JOINT_NAMES, SIDES
from simglove.errors import RunFitError, ValidationError
from simglove.metrics import runs

F = NDArray[np.float64]
#: Stride frequency (Hz, one leg's cycles per second) from which anti-phase legs run: the walks and their
#: ±30 % variants stride at 0.7-1.3 Hz, big strides at 0.7, the virtual run at 2.0.
RUN_STRIDE_HZ = 1.6
#: Correlation of the two hips' flexion below which the legs alternate (the walks and the run -0.82 to
#: -0.92, the virtual hop +0.92).
ANTI_PHASE = -0.5
#: A stance lasts this fraction of its leg's cycle (each step has a flight of ``(0.5 - RUN_DUTY)`` of it).
RUN_DUTY = 0.3
#: Smoothing (s, Gaussian sigma) of the hip flexion before its sweeps are found, and of the course.
HIP_SMOOTH_S = 0.03
COURSE_SMOOTH_S = 0.25
#: A hip sweep smaller than this (rad, maximum to minimum) is not a step.
MIN_SWEEP = np.radians(10.0)
#: Travel speed cap (m/s): the walk's wrist scale reads the hand's run as 3.9 m/s, a stance travel of
#: 0.58 m in 0.15 s that leaves the planted foot at the edge of the legs' reach.
MAX_SPEED_M_S = 3.0
#: A swing foot is kept this high (m) above the floor, less over the blend next to its take-off and
#: touch-down.
SWING_CLEAR_M = 0.03
#: ... reached over this long (s) after a take-off and before a touch-down.
CLEAR_RAMP_S = 0.07
#: Each foot lands this far (m) to its side of the course (the feet's centres 10 cm apart: runners put
#: their feet nearly on one line, walkers at hip width).
STEP_HALF_WIDTH_M = 0.05
#: COM corrections of the planted feet after the first fit (each refits the stance legs).
COM_PASSES = 2
#: Start of a stance leg's solve: hip flexion, adduction, knee, ankle flexion, toe (rad).
_BENT = (0.4, 0.0, 0.8, 0.0, 0.0)


def _hip(humanoid: Humanoid, qpos: F, s: str) -> F:
    return qpos[:, humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_hip_flex")]]


def stride_hz(humanoid: Humanoid, qpos: F, fps: float) -> float:
    """The legs' stride frequency (Hz): one over the median time between one hip's flexion maxima (both
    hips pooled); 0 where fewer than two sweeps are found."""
    periods = []
    for s in SIDES:
        peaks = _sweep_peaks(_hip(humanoid, qpos, s), fps)[0]
        periods.extend(np.diff(peaks) / fps)
    return 1.0 / float(np.median(periods)) if periods else 0.0


def _sweep_peaks(hip: F, fps: float) -> tuple[F, F]:
    """Frames of the smoothed ``hip`` flexion's maxima and minima that bound sweeps of at least
    :data:`MIN_SWEEP`."""
    h = gaussian_filter1d(hip, HIP_SMOOTH_S * fps, mode="nearest")
    dist = max(1, round(0.15 * fps))
    return (find_peaks(h, prominence=MIN_SWEEP, distance=dist)[0],
            find_peaks(-h, prominence=MIN_SWEEP, distance=dist)[0])


def running(humanoid: Humanoid, qpos: F, fps: float) -> bool:
    """Whether ``qpos (T, nq)`` is a run: the hips' flexion anti-correlated (below :data:`ANTI_PHASE`)
    at a stride frequency of at least :data:`RUN_STRIDE_HZ`, each hip with at least three sweeps."""
    left, right = (_hip(humanoid, qpos, s) for s in SIDES)
    if np.std(left) < 1e-9 or np.std(right) < 1e-9:
        return False
    if np.corrcoef(left, right)[0, 1] > ANTI_PHASE:
        return False
    if min(len(_sweep_peaks(_hip(humanoid, qpos, s), fps)[0]) for s in SIDES) < 3:
        return False
    return stride_hz(humanoid, qpos, fps) >= RUN_STRIDE_HZ


def run_steps(humanoid: Humanoid, qpos: F, fps: float) -> list[tuple[str, float]]:
    """The run's stances as ``(leg, centre frame)`` in time order, as the module docstring says: per
    backward hip sweep its middle, evened out against its neighbours (each centre moved half way to the
    midpoint of the other leg's before and after it: the mapped sweeps alternate unevenly, and a flight
    of 2 frames next to one of 8 is no run), then extended by alternating steps half a stride apart until
    a stance reaches past each end of the take (centres may lie outside it)."""
    T = qpos.shape[0]
    period = fps / max(stride_hz(humanoid, qpos, fps), 1e-9)
    found = []
    for s in SIDES:
        hi, lo = _sweep_peaks(_hip(humanoid, qpos, s), fps)
        for a in hi:
            after = lo[lo > a]
            if after.size and (after[0] - a) <= period:
                found.append((0.5 * float(a + after[0]), s))
    found.sort()
    c = np.array([x for x, _ in found])
    sides = [s for _, s in found]
    even = c.copy()
    for i in range(1, len(c) - 1):
        if sides[i - 1] == sides[i + 1] != sides[i]:
            even[i] = 0.5 * c[i] + 0.25 * (c[i - 1] + c[i + 1])
    steps = list(zip(sides, even.tolist(), strict=True))
    other = {SIDES[0]: SIDES[1], SIDES[1]: SIDES[0]}
    while steps and steps[0][1] > 0.0:
        steps.insert(0, (other[steps[0][0]], steps[0][1] - 0.5 * period))
    while steps and steps[-1][1] < T - 1:
        steps.append((other[steps[-1][0]], steps[-1][1] + 0.5 * period))
    return steps


def _leg_cols(legs: LegSolver, s: str) -> list[int]:
    return [legs.qadr[f"{s}_{n}"] for n in (*LEG_JOINTS, *FOOT_JOINTS, "hip_rot")]


def _stance_leg(out: F, qpos: F, legs: LegSolver, s: str, a: int, b: int, centre: F, yaw: F,
                warm: bool) -> tuple[float, int]:
    """Solve leg ``s`` of ``out`` over its stance ``a:b`` to a flat foot about ``centre (2,)`` facing the
    mid-stance heading (in place); returns the largest miss (m) and its frame."""
    k = SIDES.index(s)
    mid = (a + b) // 2
    own = [legs.qadr[f"{s}_{n}"] for n in (*LEG_JOINTS, *FOOT_JOINTS)]
    rot = legs.qadr[f"{s}_hip_rot"]
    lo, hi = legs.range[f"{s}_hip_rot"]
    turn = hip_turn_sign(legs.humanoid, s)
    # (ball_at puts the foot half a hip width to its side of the centre: the caller's centre allows for it)
    ball = ball_at(legs, s, k, centre, float(yaw[mid]))
    worst = (0.0, a)
    for f in range(a, b):
        if not warm:
            out[f, own] = out[f - 1, own] if f > a else _BENT
        out[f, rot] = np.clip(qpos[f, rot] + turn * (yaw[f] - yaw[mid]), lo, hi)
        err = legs.solve(out[f], s, ball, float(yaw[mid]))
        if err > IK_FAIL_M and warm:  # the previous fit's leg led the solve astray: from a bent one
            out[f, own] = out[f - 1, own] if f > a else _BENT
            err = legs.solve(out[f], s, ball, float(yaw[mid]))
        if err > worst[0]:
            worst = (err, f)
    return worst


def _swing_legs(out: F, qpos: F, legs: LegSolver, on_floor: dict[str, NDArray[np.bool_]], fps: float) -> None:
    """Each leg's frames off the floor in ``out`` (in place; ``on_floor[leg] (T,)`` its stance frames): the
    mapped leg, eased from the take-off pose and into the touch-down pose over :data:`BLEND_S`, kept
    above the floor (bisection on the blend)."""
    T = out.shape[0]
    n_blend = max(1, round(BLEND_S * fps))
    for k, s in enumerate(SIDES):
        cols = _leg_cols(legs, s)
        for a, b in runs(~on_floor[s]):
            f = np.arange(a, b)
            w = np.ones(b - a)
            ends = []
            if a > 0:
                w = np.minimum(w, smoothstep((f - a + 1) / (n_blend + 1)))
                ends.append(out[a - 1, cols])
            if b < T:
                w = np.minimum(w, smoothstep((b - f) / (n_blend + 1)))
                ends.append(out[b, cols])
            if len(ends) == 2:
                lam = ((f - a + 1) / (b - a + 1))[:, None]
                src = (1.0 - lam) * ends[0] + lam * ends[1]
            else:
                src = np.broadcast_to(ends[0] if ends else qpos[a, cols], (b - a, len(cols)))
            # The clearance wanted: SWING_CLEAR_M, ramped from 0 over CLEAR_RAMP_S at a take-off and a
            # touch-down (a foot leaves and meets the floor at a finite speed).
            n_ramp = max(1, round(CLEAR_RAMP_S * fps))
            ramp = np.ones(b - a)
            if a > 0:
                ramp = np.minimum(ramp, (f - a + 1) / (n_ramp + 1))
            if b < T:
                ramp = np.minimum(ramp, (b - f) / (n_ramp + 1))
            for i, fr in enumerate(f):
                out[fr, cols] = (1.0 - w[i]) * src[i] + w[i] * qpos[fr, cols]
                _clear_floor(out[fr], legs, s, k, SWING_CLEAR_M * float(ramp[i]))


def _clear_floor(q: F, legs: LegSolver, s: str, k: int, clear: float) -> None:
    """Leg ``s`` of pose ``q`` (in place) ``clear`` m above the floor: where a corner of its foot is
    lower (the mapped legs were made for the foot-locked pelvis, higher than a runner's), the knee flexes
    further, just enough (bisection), as a swing leg clears the ground."""
    if legs.foot_lowest(q, k) >= clear:
        return
    knee = legs.qadr[f"{s}_knee"]
    base, top = q[knee], legs.range[f"{s}_knee"][1]
    lo, hi = 0.0, max(0.0, top - base)
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        q[knee] = base + mid
        lo, hi = (lo, mid) if legs.foot_lowest(q, k) >= clear else (mid, hi)
    q[knee] = base + hi


def stances(humanoid: Humanoid, qpos: F, fps: float) -> list[tuple[str, int, int]]:
    """``(leg, a, b)``: the stances of :func:`run_steps` as half-open frame runs, :data:`RUN_DUTY` of the
    stride about each centre, in time order; the first and last reach past the take (``a < 0``,
    ``b > T``). A stance running into the one before starts where that one ends (a double support
    would have no flight). Frame 0 is always in a stance."""
    period = fps / max(stride_hz(humanoid, qpos, fps), 1e-9)
    half = 0.5 * RUN_DUTY * period
    out: list[tuple[str, int, int]] = []
    for s, c in run_steps(humanoid, qpos, fps):
        a, b = round(c - half), round(c + half)
        if out:
            a = max(a, out[-1][2])
        if b - a >= 2:
            out.append((s, a, b))
    if len(out) >= 2 and out[0][2] <= 0 < out[1][1]:
        # The take would start in a flight, whose legs come from the mapping alone; the physical playback
        # sets its start on the floor. The step before the glove's first (extrapolated) moves later, so
        # that the take starts on its foot a few frames before the take-off; or, where the glove's
        # first stance starts within 3 frames, that one starts with the take.
        (s0, a0, b0), (s1, a1, b1) = out[0], out[1]
        if a1 >= 4:
            end = min(3, a1 - 3)
            out[0] = (s0, a0 + end - b0, end)
        else:
            out[:2] = [(s1, 0, b1)]
    return out


def _height(st: list[tuple[str, int, int]], fps: float, z_touch: float, max_dip: float
            ) -> tuple[F, int, list[tuple[int, int]]]:
    """Pelvis heights (m) from the first stance's start to the last's end (frame ``lo`` first), and the
    flights (frame runs, in take frames): free fall between stances, the hop's dip in each support."""
    lo, hi = st[0][1], max(b for _, _, b in st)
    on = np.zeros(hi - lo, dtype=bool)
    for _, a, b in st:
        on[a - lo:b - lo] = True
    flights = [(a + lo, b + lo) for a, b in runs(~on)]
    supports = [(a + lo, b + lo) for a, b in runs(on)]
    v = {a: GRAVITY * (b - a) / fps / 2.0 for a, b in flights}  # take-off (= landing) speed, by start
    v_typ = float(np.median(list(v.values()))) if v else 0.0
    v_land = {b: v[a] for a, b in flights}
    typical = float(np.median([(b - a) / fps for a, b in supports]))
    z = np.empty(hi - lo)
    for a, b in flights:
        t = (np.arange(a, b) - (a - 0.5)) / fps
        z[a - lo:b - lo] = z_touch + v[a] * t - 0.5 * GRAVITY * t**2
    for a, b in supports:
        z[a - lo:b - lo] = stance_height(b - a, fps, v_land.get(a, v_typ), v.get(b, v_typ), typical,
                                         z_touch, max_dip)
    return z, lo, flights


def consistent_runs(humanoid: Humanoid, qpos: F, fps: float) -> F:
    """``(T, nq)``: the run ``qpos`` (foot-locked) rebuilt as the module docstring says.

    With fewer than two flights there is nothing to fit: returns a copy of ``qpos``.

    Raises:
        ValidationError: NaN or inf in ``qpos``, or not ``(T, nq)``.
        RunFitError: a stance leg cannot reach its planted foot (by more than
            :data:`~simglove.body.hop_legs.IK_FAIL_M`), naming the leg and the time.
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != humanoid.model.nq or not np.all(np.isfinite(qpos)):
        raise ValidationError(f"runs: qpos must be a finite (T, {humanoid.model.nq}) array, got shape "
                              f"{qpos.shape}{' with NaN/inf' if qpos.ndim == 2 else ''}")
    T = qpos.shape[0]
    out = qpos.copy()
    st = stances(humanoid, qpos, fps)
    legs = LegSolver(humanoid)
    reach = LEG_REACH * legs.leg
    max_dip = (LEG_REACH - MIN_LEG) * legs.leg
    # -- the course and the height ---------------------------------------------------------------------
    xy = gaussian_filter1d(qpos[:, 0:2], COURSE_SMOOTH_S * fps, axis=0, mode="nearest")
    vel = np.gradient(xy, axis=0)  # m per frame
    norm = np.linalg.norm(vel, axis=1)
    vel *= (np.minimum(norm, MAX_SPEED_M_S / fps) / np.maximum(norm, 1e-12))[:, None]
    xy = xy[0] + np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (vel[1:] + vel[:-1]), axis=0)])
    speed = float(np.median(np.linalg.norm(vel, axis=1))) * fps
    if len(st) < 3:
        return out
    typical = float(np.median([(b - a) / fps for _, a, b in st]))
    half_travel = 0.5 * typical * speed
    z_touch = legs.ankle_h + legs.hip_drop + float(np.sqrt(max(reach**2 - half_travel**2, 0.25 * reach**2)))
    z, lo, flights = _height(st, fps, z_touch, max_dip)
    inside = [(a, b) for a, b in flights if a >= 1 and b < T]
    if len(inside) < 2:
        return out
    out[:, 0:2] = xy
    out[:, 2] = z[-lo:-lo + T]
    yaw = pelvis_yaw(qpos)
    # -- the legs; then the COM over the feet and on its arcs --------------------------------------------
    own = [(s, max(a, 0), min(b, T), a, b) for s, a, b in st if min(b, T) > max(a, 0)]
    on_floor = {s: np.zeros(T, dtype=bool) for s in SIDES}
    for s, a, b, _, _ in own:
        on_floor[s][a:b] = True
    centres = {}
    for s, a, _, a0, b0 in own:
        # Under the pelvis mid-stance (the course extended past the take's ends), STEP_HALF_WIDTH to the
        # foot's side of it (ball_at adds the hip's half width: take the rest back).
        mid = 0.5 * (a0 + b0)
        f = int(np.clip(round(mid), 0, T - 1))
        side = (1 - 2 * SIDES.index(s)) * (legs.hip_half_width - STEP_HALF_WIDTH_M)
        ang = float(yaw[f])
        centres[(s, a)] = xy[f] + vel[f] * (mid - f) - side * np.array([-np.sin(ang), np.cos(ang)])
    misses: dict[tuple[str, int], tuple[float, int]] = {}
    best: dict[tuple[str, int], tuple[float, F]] = {}  # per stance: its smallest miss and that centre
    for it in range(COM_PASSES + 1):
        for s, a, b, _, _ in own:
            key = (s, a)
            misses[key] = _stance_leg(out, qpos, legs, s, a, b, centres[key], yaw, warm=it > 0)
            if misses[key][0] > SHIFT_TOL_M and key in best and best[key][0] < misses[key][0]:
                # The shift under the COM put the foot out of the leg's reach: back where it reached best.
                centres[key] = best[key][1].copy()
                misses[key] = _stance_leg(out, qpos, legs, s, a, b, centres[key], yaw, warm=False)
            if key not in best or misses[key][0] < best[key][0]:
                best[key] = (misses[key][0], centres[key].copy())
        if it == COM_PASSES:
            break
        _swing_legs(out, qpos, legs, on_floor, fps)
        com, support = com_and_support(humanoid, out, [(a, b) for _, a, b, _, _ in own], yaw)
        root = com_arcs(com, out[:, 0:3], inside, fps)
        out[:, 0:3] = match_take_off_and_landing(com, root, inside, fps)
        com = com + (out[:, 0:3] - root)
        for (s, a, b, _, _), sup in zip(own, support, strict=True):
            # Fore and aft only: the support's middle under the COM over the stance (across, the feet
            # keep their step width and the COM sways between them).
            ang = float(yaw[(a + b) // 2])
            fwd = np.array([np.cos(ang), np.sin(ang)])
            centres[(s, a)] = centres[(s, a)] + fwd * float(np.mean(com[a:b, :2] - sup, axis=0) @ fwd)
    for _ in range(FLOOR_ROUNDS):
        # The swing legs' clearance depends on the pelvis's height, which the COM's arcs set: both again
        # until the arcs stop moving (1-2 rounds).
        _swing_legs(out, qpos, legs, on_floor, fps)
        com, _ = com_and_support(humanoid, out, [], yaw)
        arcs = com_arcs(com, out[:, 0:3], inside, fps)
        moved = float(np.abs(arcs - out[:, 0:3]).max())
        out[:, 0:3] = arcs
        if moved < 1e-4:
            break
    for f in (f for a, b in flights for f in range(max(a, 0), min(b, T))):
        out[f, 2] -= min(0.0, legs.lowest(out[f]))
    (worst, frame), (s, _) = max((v, k) for k, v in misses.items())
    if worst > IK_FAIL_M:
        raise RunFitError(f"runs: the {s} leg cannot reach its planted foot at {frame / fps:.2f} s "
                          f"({worst * 1000:.0f} mm short): the run is not rebuilt")
    return out
