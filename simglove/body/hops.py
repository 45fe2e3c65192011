"""Two-footed hops made physically consistent: a ballistic body over feet that stay put.

The glove's hop (both fingers together) reaches the legs through the walk's mapping curves, which read
the finger's curl on the desk as a swing: the mapped legs flex through each stance and extend in the
air. The foot lock derives the root from pinned feet, so it turns this into a root that brakes at 2-3 g
after each landing and backs up before each take-off (``docs/physics.md``). No body on a floor moves
like that; the simulated one kept its speed and slid its lightly loaded feet at 5-6 mm/frame.

:func:`consistent_hops` rebuilds such a motion around what a hopping body must do:

* **Flights** are where the input lifts the body (``lift`` above :data:`AIRBORNE_LIFT_M` for at least
  :data:`MIN_FLIGHT_S`, gaps under :data:`GAP_S` closed, at most :data:`MAX_FLIGHT_S`). The pelvis flies
  a free-fall arc as long as the flight (take-off speed ``g·T/2``); the legs are the mapped ones (the
  tuck, the spread), eased in from the take-off pose and out into the landing pose over :data:`BLEND_S`.
* **Stances** keep both feet flat and fixed, side by side under the pelvis's course at mid-stance. The
  pelvis dips on a half sine that turns the landing speed into the take-off speed (depth ``v·T/π``);
  a stance much longer than the usual one (the hand rests) absorbs, stands, then crouches for the next
  push (:func:`stance_height`). The legs are solved to the feet: hip flexion, adduction and knee by
  damped least squares on the joint axes of MuJoCo's kinematics, the ankle keeping the sole flat, the
  heel rising about the ball of the foot where the ankle runs out of dorsiflexion, the toes flat.
* **Travel** follows ``travel_xy`` (the paper's wrist course: the direction the hand hops in), at its
  smoothed speed but at most :data:`MAX_SPEED_M_S`: the walk's wrist scale reads the hand's hop as
  4 m/s, which no two-footed hop at this cadence reaches.

The root's orientation and every other joint (spine, arms, hip rotation) stay the input's.
:func:`two_footed` tells such a motion from a gait (legs in phase, real flights).
"""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from simglove.body.builder import Humanoid
from simglove.body.footlock import AIRBORNE_LIFT_M
from simglove.canonical import GRAVITY, JOINT_NAMES, SIDES
from simglove.errors import ValidationError
from simglove.metrics import runs

F = NDArray[np.float64]
#: Shortest flight (s): shorter lifts (a run's, a long stride's: at most 4 frames at 60 Hz) stay stance.
MIN_FLIGHT_S = 0.1
#: Longest flight (s, apex ``g·T²/8`` = 0.31 m): a longer lift (the hand held up) flies this long, then
#: stands.
MAX_FLIGHT_S = 0.5
#: Lift gaps shorter than this (s) do not split a flight (the wrist's tracker dips for a frame).
GAP_S = 0.04
#: Travel speed cap (m/s). Measured on six takes of the virtual hop (20 s, auto assist): 0.3 m/s keeps
#: the physical touching skate at 0.85-1.6 mm/frame, 0.6 m/s gives 1.3-2.1, 1.0 m/s 1.5-2.1.
MAX_SPEED_M_S = 0.3
#: The travel speed is the input course's, smoothed with a Gaussian of this sigma (s: about a hop).
SPEED_SMOOTH_S = 1.2
#: Leg length (hip to ankle) at touch-down and take-off, as a fraction of the straight leg.
LEG_REACH = 0.95
#: Time (s) over which the legs ease from a stance pose into the mapped flight pose and back.
BLEND_S = 0.07
#: A stance longer than this many times the median stance stands up between landing and take-off.
LONG_STANCE = 1.5
#: Correlation of the two hips' flexion above which the legs move together (:func:`two_footed`; the
#: virtual hop 0.92, the walks, zigzag, run and big strides -0.82 to -0.92).
IN_PHASE = 0.5
_LEG = ("hip_flex", "hip_add", "knee")
_FOOT = ("ankle_flex", "toe")
#: Start of each stance's leg solve: hip flexion, adduction, knee, ankle flexion, toe (rad).
_BENT = (0.4, 0.0, 0.8, 0.0, 0.0)
_IK_ITER = 20
_HEEL_ITER = 8
_IK_TOL_M = 1e-4


def _smoothstep(u: F) -> F:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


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


def stance_height(n: int, fps: float, v_in: float, v_out: float, typical_s: float, z_touch: float) -> F:
    """``(n,)`` pelvis heights (m) over a stance of ``n`` frames between a landing at ``v_in`` and a
    take-off at ``v_out`` (m/s, downward and upward; 0 where the take starts or ends), frame ``i`` at
    ``(i + 0.5) / fps`` s after the touch-down. A stance of at most :data:`LONG_STANCE` times
    ``typical_s`` between two flights dips on one half sine, ``z_touch - dip·sin(π t / T)`` with
    ``dip = v̄·T/π`` (``v̄`` the mean of the two speeds: the half sine's end slopes). A longer one
    spends ``typical_s / 2`` sinking from the landing speed to rest (a quarter sine), as long standing
    up again, then stands, and ends with the mirror image into the take-off."""
    t = (np.arange(n) + 0.5) / fps
    dur = n / fps
    if dur <= LONG_STANCE * typical_s and v_in > 0.0 and v_out > 0.0:
        dip = 0.5 * (v_in + v_out) * dur / np.pi
        return z_touch - dip * np.sin(np.pi * t / dur)
    half = 0.5 * typical_s
    d_in, d_out = v_in * typical_s / np.pi, v_out * typical_s / np.pi
    z = np.full(n, z_touch)
    if v_in > 0.0:  # (not where the take starts)
        z = np.where(t < half, z_touch - d_in * np.sin(np.pi * t / typical_s), z)
        z = np.where((t >= half) & (t < 2 * half), z_touch - d_in * (1.0 - _smoothstep((t - half) / half)), z)
    if v_out > 0.0:  # (not where the take ends)
        w = dur - t  # time to the take-off
        crouch = z_touch - d_out * _smoothstep((2 * half - w) / half)
        z = np.where((w >= half) & (w < 2 * half), np.minimum(z, crouch), z)
        z = np.where(w < half, z_touch - d_out * np.sin(np.pi * w / typical_s), z)
    return z


class _Legs:
    """Leg inverse kinematics on one humanoid: joint indices, ranges and the foot's geometry."""

    def __init__(self, humanoid: Humanoid) -> None:
        m = humanoid.model
        self.m, self.d = m, mujoco.MjData(m)
        names = [f"{s}_{n}" for s in SIDES for n in (*_LEG, *_FOOT)]
        self.qadr = {n: int(humanoid.hinge_qpos[JOINT_NAMES.index(n)]) for n in names}
        self.jid = {n: int(np.flatnonzero(m.jnt_qposadr == a)[0]) for n, a in self.qadr.items()}
        self.range = {n: m.jnt_range[j].copy() for n, j in self.jid.items()}
        self.foot = {s: m.body(f"{s}_foot").id for s in SIDES}
        self.ball = {s: m.body(f"{s}_toes").pos.copy() for s in SIDES}  # in the foot's frame
        q = np.zeros(m.nq)
        q[3] = 1.0
        self._fk(q)
        from simglove.sim.record import foot_corners

        corners = foot_corners(m, self.d, humanoid)
        #: height (m) of each foot's origin (the ankle) above its flat sole
        self.ankle_h = float(np.mean([self.d.xpos[self.foot[s]][2] - corners[k, :, 2].min()
                                      for k, s in enumerate(SIDES)]))
        self.hip_half_width = float(abs(m.body("left_thigh").pos[1]))
        self.leg = float(np.linalg.norm(m.body("left_shin").pos) + np.linalg.norm(m.body("left_foot").pos))
        self.hip_drop = float(-m.body("left_thigh").pos[2])

    def _fk(self, q: F) -> None:
        self.d.qpos[:] = q
        mujoco.mj_kinematics(self.m, self.d)

    def _clip(self, q: F, name: str, value: float) -> None:
        lo, hi = self.range[name]
        q[self.qadr[name]] = lo if value < lo else hi if value > hi else value

    def _pitch(self, s: str) -> float:
        """The foot's pitch (rad, toes up positive) at the current kinematics."""
        return float(np.arcsin(np.clip(self.d.xmat[self.foot[s]].reshape(3, 3)[2, 0], -1.0, 1.0)))

    def _level(self, q: F, s: str, heel: float) -> None:
        """Ankle flexion (in ``q``) pitching the sole ``heel`` rad toes-down: the pitch is linear in the
        angle, so two steps make it exact (within the joint's range). The sole's roll stays the input's
        hip rotation's (up to ~1.4°): levelling it with the ankle's skew inversion axis measured worse,
        1.6-2.7 against 0.85-1.6 mm/frame of physical skate on six takes."""
        a = f"{s}_ankle_flex"
        for _ in range(2):
            self._fk(q)
            self._clip(q, a, q[self.qadr[a]] - (self._pitch(s) + heel))
        self._fk(q)

    def solve(self, q: F, s: str, ball: F, yaw: float) -> float:
        """Set leg ``s``'s hips, knee, ankle and toe in ``q`` (in place) so that the ball of the foot is
        at ``ball (3,)``, the sole level across and flat, or its heel raised about the ball just enough
        for the ankle's dorsiflexion, the toes flat; returns the ball's remaining error (m). ``yaw``:
        the heading the first guess points the foot along."""
        c, sn = np.cos(yaw), np.sin(yaw)
        bx, by, bz = self.ball[s]
        target = ball - np.array([c * bx - sn * by, sn * bx + c * by, bz])  # the ankle of a flat foot
        heel = 0.0
        # A fixed point: the ankle's place depends on the foot's pitch and yaw, which the leg's solve
        # and the ankle's limit set.
        for _ in range(_HEEL_ITER):
            self._reach(q, s, target)
            self._level(q, s, heel)
            heel_now = max(0.0, -self._pitch(s))  # toes-down where the ankle hit its limit
            R = self.d.xmat[self.foot[s]].reshape(3, 3)
            moved = ball - R @ self.ball[s]  # the foot's own yaw, set by the hip's rotation
            done = abs(heel_now - heel) < 2e-4 and float(np.linalg.norm(moved - target)) < _IK_TOL_M
            heel, target = heel_now, moved
            if done:
                break
        self._clip(q, f"{s}_toe", heel)
        R = self.d.xmat[self.foot[s]].reshape(3, 3)
        return float(np.linalg.norm(self.d.xpos[self.foot[s]] + R @ self.ball[s] - ball))

    def _reach(self, q: F, s: str, target: F) -> float:
        """Hip flexion, adduction and knee of leg ``s`` (in ``q``) moving its ankle to ``target``: damped
        Gauss-Newton on the joints' axes (each column ``axis × (ankle - anchor)``); the error (m)."""
        names = [f"{s}_{n}" for n in _LEG]
        jids = [self.jid[n] for n in names]
        err = np.inf
        for _ in range(_IK_ITER):
            self._fk(q)
            p = self.d.xpos[self.foot[s]]
            e = target - p
            err = float(np.linalg.norm(e))
            if err < _IK_TOL_M:
                break
            J = np.cross(self.d.xaxis[jids], p - self.d.xanchor[jids]).T
            dq = np.linalg.solve(J.T @ J + 1e-4 * np.eye(3), J.T @ e)
            for n, v in zip(names, dq, strict=True):
                self._clip(q, n, q[self.qadr[n]] + v)
        return err


def _yaw(quat: F) -> F:
    """``(T,)`` heading (rad, unwrapped) of wxyz root quaternions: their x axis on the floor."""
    w, x, y, z = quat.T
    return np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def consistent_hops(humanoid: Humanoid, qpos: F, fps: float, lift: F, travel_xy: F) -> F:
    """``(T, nq)``: the two-footed hop ``qpos`` rebuilt as the module docstring says.

    Args:
        qpos: the edited motion (foot-locked or not: its root position is replaced).
        fps: frame rate, Hz.
        lift: ``(T,)`` metres the input raises the body (the mapper's, per frame).
        travel_xy: ``(T, 2)`` the course the hop travels along (the wrist's root), m.

    With fewer than two flights there is nothing to fit: returns a copy of ``qpos``.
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
    legs = _Legs(humanoid)
    yaw = _yaw(qpos[:, 3:7])
    # -- the course: the input's direction, its smoothed speed capped ----------------------------------
    v = gaussian_filter1d(np.gradient(travel_xy, axis=0) * fps, SPEED_SMOOTH_S * fps, axis=0, mode="nearest")
    speed = np.linalg.norm(v, axis=1)
    v *= (np.minimum(speed, MAX_SPEED_M_S) / np.maximum(speed, 1e-12))[:, None]
    xy = qpos[0, 0:2] + np.cumsum(v, axis=0) / fps
    # -- the height: free fall in flight, a dip in stance -------------------------------------------------
    typical = float(np.median([(b - a) / fps for a, b in stances[1:-1]]))
    half_stance_travel = 0.5 * typical * float(np.median(np.linalg.norm(v, axis=1)))
    reach = LEG_REACH * legs.leg
    z_touch = legs.ankle_h + legs.hip_drop + float(np.sqrt(max(reach**2 - half_stance_travel**2,
                                                              0.25 * reach**2)))
    takeoff = [GRAVITY * (b - a) / fps / 2.0 for a, b in flights]
    z = np.empty(T)
    for (a, b), v0 in zip(flights, takeoff, strict=True):
        t = (np.arange(a, b) - (a - 0.5)) / fps  # the take-off lies between frames a - 1 and a
        z[a:b] = z_touch + v0 * t - 0.5 * GRAVITY * t**2
    for i, (a, b) in enumerate(stances):
        v_in = takeoff[i - 1] if i > 0 else 0.0
        v_out = takeoff[i] if i < len(takeoff) else 0.0
        z[a:b] = stance_height(b - a, fps, v_in, v_out, typical, z_touch)
    out[:, 0:2] = xy
    out[:, 2] = z
    # -- stance legs: to flat feet side by side under the course's mid-stance point ----------------------
    leg_cols = [legs.qadr[f"{s}_{n}"] for s in SIDES for n in (*_LEG, *_FOOT)]
    for a, b in stances:
        mid = (a + b) // 2
        c, sn = np.cos(yaw[mid]), np.sin(yaw[mid])
        for k, s in enumerate(SIDES):
            own = [legs.qadr[f"{s}_{n}"] for n in (*_LEG, *_FOOT)]
            side = (1 - 2 * k) * legs.hip_half_width  # left of the course, then right
            bx, by, bz = legs.ball[s]
            ball = np.array([xy[mid, 0] + c * bx - sn * (by + side), xy[mid, 1] + sn * bx + c * (by + side),
                             legs.ankle_h + bz])
            for f in range(a, b):
                # Start from the previous frame's solution, the first frame from a bent leg (a straight
                # one is singular for the knee).
                out[f, own] = out[f - 1, own] if f > a else _BENT
                legs.solve(out[f], s, ball, float(yaw[mid]))
    # -- flight legs: the mapped ones, eased from the take-off pose and into the landing pose ------------
    n_blend = max(1, round(BLEND_S * fps))
    for a, b in flights:
        f = np.arange(a, b)
        w_from = _smoothstep((f - a + 1) / (n_blend + 1))
        w_to = _smoothstep((b - f) / (n_blend + 1))
        near_takeoff = (f - a) < (b - f)
        src = np.where(near_takeoff[:, None], out[a - 1, leg_cols], out[b, leg_cols])
        w = np.minimum(w_from, w_to)[:, None]
        out[a:b, leg_cols] = (1.0 - w) * src + w * qpos[a:b, leg_cols]
    return out
