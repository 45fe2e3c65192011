"""The reproduction stage (paper Sec. 5): a streaming mapper, one glove frame in, one full-body pose out.

Per frame, O(1) work and no look-ahead:

1. each finger's :class:`~simglove.mapping.online.DelayedPhase` smooths its bend (centred 7-frame
   average) and says whether it was rising or falling ``DELAY_FRAMES`` frames ago, dating tips and pits
   exactly; the pose is the pose of that moment. This fixed delay (133 ms at 60 Hz) is the only latency
   the mapper adds, and it is what lets it switch curves at the right frame;
2. each driven joint takes the curve of that direction, rescaled by Eq. (1) when the finger's last cycle
   left the captured domain (the rescaled curve is rebuilt only when that range grows by a count);
3. the undriven joints and the pelvis tilt come from the base cycle at the performance's own phase (the
   index finger's progress through its half-cycles), so a faster hand advances the whole body faster;
4. the root moves with the wrist, scaled and turned as the capture measured; it heads where the wrist
   travels, and lifts when the wrist rises above its captured height (a hop).

Pose layout (``POSE_SIZE``): root position (3, m), root orientation (4, wxyz), then the 28 hinges in
:data:`~simglove.canonical.JOINT_NAMES` order (rad).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES, joint
from simglove.errors import MappingError
from simglove.glove.source import FINGERS
from simglove.glove.take import GloveTake
from simglove.mapping.curves import MappingCurve, RescaledCurve, rescale_curve
from simglove.mapping.model import Mapping
from simglove.mapping.online import DelayedPhase

F = NDArray[np.float64]
POSE_SIZE = 7 + len(JOINT_NAMES)
_COUNT = 1.0 / 63.0
#: How far (flex) the finger's typical range may leave the captured one before Eq. (1) rescales: 2.5
#: counts, above the cycle-to-cycle wobble of a careful mimic (1.5 counts rescaled the identity take).
_TOL = 2.5 / 63.0
#: Frames between a glove frame and the pose it yields (see DelayedPhase).
DELAY_FRAMES = 8
SMOOTH_FRAMES = 7
#: Wrist rise (m, take frame) above the desk level ignored before it lifts the body: the hand's bob.
LIFT_DEADBAND_M = 0.006
#: Time constant (s) of the wrist travel direction that sets the heading.
HEADING_TAU_S = 0.6
#: Time constant (s) with which the desk level follows a wrist that stays up.
DESK_TAU_S = 3.0
#: How long (s) a lost wrist keeps its last velocity before the root stops.
DROPOUT_COAST_S = 0.5


@dataclass
class _Pair:
    finger: int  # index into the mapper's finger list
    hinge: int  # index into JOINT_NAMES
    curves: dict[str, MappingCurve]
    hard: tuple[float, float]
    live: dict[str, MappingCurve | RescaledCurve]


class StreamingMapper:
    """Maps glove frames to humanoid poses in real time.

    Args:
        mapping: the capture stage's result.
        rate_hz: the glove's frame rate (for the phase trackers' time base when frames lack time).
    """

    def __init__(self, mapping: Mapping, *, rate_hz: float = 60.0) -> None:
        self.m = mapping
        self.fingers = list(mapping.topology.fingers)
        self._col = [FINGERS.index(f) for f in self.fingers]
        self._trk = [DelayedPhase(window=SMOOTH_FRAMES, delay=DELAY_FRAMES, fs=rate_hz) for _ in self.fingers]
        self.delay_s = DELAY_FRAMES / rate_hz
        self._pairs: list[_Pair] = []
        for (f, j), c in mapping.curves.items():
            self._pairs.append(_Pair(self.fingers.index(f), JOINT_NAMES.index(j), c, joint(j).range, dict(c)))
        self._range = {i: mapping.finger_domains[f] for i, f in enumerate(self.fingers)}
        lead = mapping.topology.finger_of("left_hip_flex") if "left_hip_flex" in [
            j for _, j in mapping.topology] else self.fingers[0]
        self._lead = self.fingers.index(lead)
        b = mapping.base
        self._n = b.n
        tab = np.concatenate([b.hinges, b.hinges[:1]])  # closed for interpolation
        self._tab, self._dtab = tab[:-1].copy(), np.diff(tab, axis=0)
        self._zl = np.concatenate([b.root_height, b.root_height[:1]]).tolist()
        q = np.concatenate([b.root_tilt, b.root_tilt[:1]])
        self._ql, self._dql = q[:-1].tolist(), np.diff(q, axis=0).tolist()
        off = mapping.root.heading_offset
        self._cos_off, self._sin_off = math.cos(off), math.sin(off)
        self.pose = np.zeros(POSE_SIZE)
        self._hinges = self.pose[7:]
        self.lift = 0.0  # m the last pose's root was raised by the wrist
        self.reset()

    def reset(self, start_xy: tuple[float, float] = (0.0, 0.0), heading: float = 0.0) -> None:
        """Start a new performance at ``start_xy`` (m) facing ``heading`` (rad)."""
        self._xy = [float(start_xy[0]), float(start_xy[1])]
        self._heading = float(heading)
        self._wrist: list[float] | None = None
        self._vel = [0.0, 0.0, 0.0]
        self._hvel = [0.0, 0.0]
        self._desk: float | None = None
        self._t_last: float | None = None
        self._lost_since: float | None = None
        self.phase = 0.0

    def _phase(self) -> float:
        trk = self._trk[self._lead]
        tp = self.m.base.tip_phase
        p = trk.progress
        return p * tp if trk.direction == "rising" else tp + p * (1.0 - tp)

    def _curve(self, pr: _Pair, direction: str) -> MappingCurve | RescaledCurve:
        """The curve to use: the captured one while the finger stays in its captured range, else the
        Eq. (1) rescaling for the range of its last few cycles (rebuilt when that moves by a count)."""
        rng = self._trk[pr.finger].typical_range()
        x0, x1 = self.m.finger_domains[self.fingers[pr.finger]]
        base = pr.curves[direction]
        if rng is None or (rng[0] >= x0 - _TOL and rng[1] <= x1 + _TOL):
            pr.live[direction] = base
            return base
        # The captured typical range [x0, x1] becomes [X0, X1]; the curve's own domain goes with it.
        s = (rng[1] - rng[0]) / max(x1 - x0, 1e-6)
        d0, d1 = base.domain
        lo, hi = rng[0] + (d0 - x0) * s, rng[0] + (d1 - x0) * s
        cur = pr.live[direction]
        if cur is base or abs(cur.domain[0] - lo) > _COUNT or abs(cur.domain[1] - hi) > _COUNT:
            pr.live[direction] = rescale_curve(base, lo, hi, hard_limits=pr.hard)
        return pr.live[direction]

    def _root(self, t: float, wx: float, wy: float, wz: float, tracked: bool) -> float:
        """Advance the root from the wrist (floats, m); returns the lift (m)."""
        r = self.m.root
        dt = 0.0 if self._t_last is None else max(t - self._t_last, 0.0)
        self._t_last = t
        v = self._vel
        if tracked:
            self._lost_since = None
            wr = self._wrist
            if wr is not None and dt > 0:
                a = min(1.0, dt / 0.15)  # ~0.15 s low-pass of the wrist velocity
                v[0] += a * ((wx - wr[0]) / dt - v[0])
                v[1] += a * ((wy - wr[1]) / dt - v[1])
                v[2] += a * ((wz - wr[2]) / dt - v[2])
            self._wrist = [wx, wy, wz]
        elif self._wrist is not None:
            self._lost_since = t if self._lost_since is None else self._lost_since
            if t - self._lost_since > DROPOUT_COAST_S:
                v[0] = v[1] = v[2] = 0.0
            wr = self._wrist
            self._wrist = [wr[0] + v[0] * dt, wr[1] + v[1] * dt, wr[2] + v[2] * dt]  # coast
        if self._wrist is None:
            return 0.0
        c, s = self._cos_off, self._sin_off
        k = r.scale * dt
        self._xy[0] += k * (c * v[0] - s * v[1])
        self._xy[1] += k * (s * v[0] + c * v[1])
        # Heading follows the wrist's travel over about a gait cycle (the hand's within-step sway is
        # not a turn); it holds while the wrist is nearly still.
        hv = self._hvel
        a = min(1.0, dt / HEADING_TAU_S)
        hv[0] += a * (v[0] - hv[0])
        hv[1] += a * (v[1] - hv[1])
        if math.hypot(hv[0], hv[1]) > 0.3 * r.wrist_speed:
            self._heading = math.atan2(hv[1], hv[0]) + r.heading_offset
        # The desk level follows the wrist down at once and up only slowly (a hop's flight is not a
        # new desk); the body lifts by the wrist's rise above it.
        wz = self._wrist[2]
        if self._desk is None or wz < self._desk:
            self._desk = wz
        else:
            self._desk += min(1.0, dt / DESK_TAU_S) * (wz - self._desk)
        return r.lift_scale * max(0.0, wz - self._desk - LIFT_DEADBAND_M)

    def step(self, t: float, flex: F, wrist_pos: F, tracked: bool = True) -> F:
        """One frame: time ``t`` (s), ``flex (5,)`` [0, 1], wrist position (3,) m.

        Returns the pose of the moment :attr:`delay_s` earlier (the array is reused: copy it to keep).
        """
        for trk, col in zip(self._trk, self._col, strict=True):
            trk.push(float(flex[col]), t)
        phi = self._phase()
        self.phase = phi
        u = phi * self._n
        i = int(u) % self._n
        w = u - math.floor(u)
        pose = self.pose
        hinges = self._hinges
        np.multiply(self._dtab[i], w, out=hinges)
        hinges += self._tab[i]
        for pr in self._pairs:
            trk = self._trk[pr.finger]
            hinges[pr.hinge] = self._curve(pr, trk.direction)(trk.x)
        lift = self._root(t, float(wrist_pos[0]), float(wrist_pos[1]), float(wrist_pos[2]), bool(tracked))
        self.lift = lift
        q0, q1, q2, q3 = (a + w * d for a, d in zip(self._ql[i], self._dql[i], strict=True))
        n = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q0, q1, q2, q3 = q0 * n, q1 * n, q2 * n, q3 * n
        h = 0.5 * self._heading
        cw, sw = math.cos(h), math.sin(h)  # yaw(heading) * tilt
        pose[0] = self._xy[0]
        pose[1] = self._xy[1]
        pose[2] = self._zl[i] + w * (self._zl[i + 1] - self._zl[i]) + lift
        pose[3] = cw * q0 - sw * q3
        pose[4] = cw * q1 - sw * q2
        pose[5] = cw * q2 + sw * q1
        pose[6] = cw * q3 + sw * q0
        return pose


@dataclass(frozen=True, eq=False)
class Performance:
    """A take mapped to poses.

    Attributes:
        t: ``(T,)`` times the poses are for, s from the take's start (each frame's time minus the
            mapper's delay).
        poses: ``(T, POSE_SIZE)`` (layout in the module doc).
        phase: ``(T,)`` base-cycle phase used, in [0, 1).
        latency_s: ``(T,)`` compute time of each frame, s (glove frame in → pose out).
        lift: ``(T,)`` how far the wrist raised the root, m (a hop's flight).
    """

    t: F
    poses: F
    phase: F
    latency_s: F
    lift: F


def perform_take(mapping: Mapping, take: GloveTake, *, seconds: float | None = None) -> Performance:
    """Run a whole take through a :class:`StreamingMapper`, frame by frame, as live input would."""
    n = take.n_frames
    if seconds is not None:
        n = int(np.searchsorted(take.t, take.t[0] + seconds, side="right"))
    if n < 2:
        raise MappingError("perform: the take has fewer than 2 frames")
    sm = StreamingMapper(mapping, rate_hz=take.rate_hz)
    poses = np.empty((n, POSE_SIZE))
    phase = np.empty(n)
    lat = np.empty(n)
    lift = np.empty(n)
    t, flex, wp, tr = (np.asarray(a) for a in (take.t, take.flex, take.wrist_pos, take.tracked))
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        poses[k] = sm.step(float(t[k]), flex[k], wp[k], bool(tr[k]))
        lat[k] = clock() - t0
        phase[k] = sm.phase
        lift[k] = sm.lift
    return Performance(t[:n] - t[0] - sm.delay_s, poses, phase, lat, lift)
