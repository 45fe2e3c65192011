"""The reproduction stage (paper Sec. 5): a streaming mapper, one glove frame in, one full-body pose out.

Per frame, O(1) work and no look-ahead:

1. each finger's :class:`~simglove.mapping.online.DelayedPhase` smooths its bend (centred 7-frame
   average) and says whether it was rising or falling ``DELAY_FRAMES`` frames ago (at 60 Hz; the same
   times at other rates, :func:`~simglove.mapping.online.tracker_frames`), dating tips and pits
   exactly; the pose is the pose of that moment. This fixed delay (133 ms at 60 Hz) is the only latency
   the mapper adds, and it is what lets it switch curves at the right frame;
2. each driven joint takes the curve of that direction, rescaled by Eq. (1) when the finger's last cycles
   left the captured domain (the rescaled curve is rebuilt only when that range grows by a count), plus
   the curve's phase residual at the tracker's time into the half-cycle (what the curve missed there in
   the capture, as the same tracker saw it; ``MappingCurve.phase_residual``);
3. the undriven joints and the pelvis tilt come from the base cycle at the performance's own phase (the
   index finger's progress through its half-cycles), so a faster hand advances the whole body faster;
4. the root moves with the wrist of the same moment as the joints (``DELAY_FRAMES`` back, so that a
   hop's lift comes with the legs' push-off and not 133 ms before it), scaled and turned as the
   capture measured; it heads where the wrist travels, and lifts when the wrist rises above the desk
   level by more than the hand's own bob while it walked in the capture (``RootScale.lift_deadband``):
   a hop lifts the body, a walk's bob does not;
5. last, the capture's data residual (``Mapping.data_residual``, :mod:`~simglove.mapping.residual_lookup`):
   the corrections of the captured frames whose finger course over the last 0.4 s was nearest this
   frame's, faded out where none is near (a hop, a run), so that the mapping reproduces its capture.

Blocks of frames go through :meth:`StreamingMapper.step_block` (:mod:`~simglove.mapping.block`): the
same poses and state as frame by frame, several times faster per frame; whole takes through
:func:`~simglove.mapping.performance.perform_take`. How a curve switch or a phase jump is blended
instead of popping: :mod:`~simglove.mapping.blend`.

Pose layout (``POSE_SIZE``): root position (3, m), root orientation (4, wxyz), then the 28 hinges in
:data:`~simglove.canonical.JOINT_NAMES` order (rad).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from operator import itemgetter
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.canonical import JOINT_NAMES, joint
from simglove.errors import MappingError
from simglove.glove.source import FINGERS
from simglove.mapping.blend import SWITCH_BLEND_S, blend_phases, switch_inv
from simglove.mapping.curves import MappingCurve, RescaledCurve, rescale_curve
from simglove.mapping.model import Mapping
from simglove.mapping.online import (  # noqa: F401 (DELAY_FRAMES, SMOOTH_FRAMES: re-exported)
    DELAY_FRAMES,
    SMOOTH_FRAMES,
    DelayedPhase,
    tracker_frames,
)
from simglove.mapping.residual import residual_at, residual_table
from simglove.mapping.residual_lookup import ResidualLookup

if TYPE_CHECKING:
    from simglove.mapping.block import Block

F = NDArray[np.float64]
POSE_SIZE = 7 + len(JOINT_NAMES)
_COUNT = 1.0 / 63.0
#: How far (flex) the finger's typical range may leave the captured one before Eq. (1) rescales: 2.5
#: counts, above the cycle-to-cycle wobble of a careful mimic (1.5 counts rescaled the identity take).
_TOL = 2.5 / 63.0
#: Smallest wrist rise (m, take frame) above the desk level ignored before it lifts the body; a capture
#: raises it to the hand's own bob (``RootScale.lift_deadband``), which the mapper uses.
LIFT_DEADBAND_M = 0.006
#: Time constant (s) of the wrist travel direction that sets the heading.
HEADING_TAU_S = 0.6
#: Fastest the root's heading turns (rad/s): the heading filter alone turns up to ~5 rad/s in the
#: zigzag; this only spreads what would be a jump (the body at rest facing one way, the wrist setting
#: off another: 60-75° in one frame at a take's start).
MAX_HEADING_RATE = 6.0
_TWO_PI = 2.0 * math.pi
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
    res: dict[str, tuple[list[float], list[float], float] | None]  # each direction's residual_table
    dir: str | None = None  # direction of the last frame
    y: float = 0.0  # output of the last frame, rad
    delta: float = 0.0  # switch offset still decaying, rad
    t_sw: float = 0.0  # delayed-moment time of the last switch, s
    inv: float = 1.0 / SWITCH_BLEND_S  # 1 / the decay time of that offset, 1/s
    c: object = None  # the curve of the last frame (a new one in the same direction is a switch too)


class StreamingMapper:
    """Maps glove frames to humanoid poses in real time.

    Args:
        mapping: the capture stage's result.
        rate_hz: the glove's frame rate (for the phase trackers' time base when frames lack time).
    """

    # Slots: more attributes than the 30 for which CPython keeps instance-dict look-ups fast.
    __slots__ = (
        "_blk",
        "_col",
        "_cos_off",
        "_deadband",
        "_desk",
        "_dql",
        "_dres",
        "_dtab",
        "_frames",
        "_get",
        "_heading",
        "_hinges",
        "_hvel",
        "_lead",
        "_lost_since",
        "_n",
        "_pairs",
        "_ph",
        "_ql",
        "_range",
        "_sin_off",
        "_t_last",
        "_tab",
        "_trk",
        "_vel",
        "_wdelay",
        "_wq",
        "_wrist",
        "_xy",
        "_zl",
        "delay_s",
        "fingers",
        "lift",
        "m",
        "phase",
        "pose",
        "t_pose",
    )

    def __init__(self, mapping: Mapping, *, rate_hz: float = 60.0) -> None:
        self.m = mapping
        self.fingers = list(mapping.topology.fingers)
        self._col = [FINGERS.index(f) for f in self.fingers]
        self._get = itemgetter(*self._col) if len(self._col) > 1 else lambda f: (f[self._col[0]],)
        window, delay = tracker_frames(rate_hz)
        self._trk = [DelayedPhase(window=window, delay=delay, fs=rate_hz) for _ in self.fingers]
        self.delay_s = delay / rate_hz
        # The root reads the wrist of the same moment as the joints (``delay`` frames back): a FIFO of
        # the last ``delay`` frames' (t, x, y, z, tracked), kept across :meth:`reset` like the trackers.
        self._wdelay = delay
        self._wq: deque[tuple[float, float, float, float, bool]] = deque()
        self._pairs: list[_Pair] = []
        for (f, j), c in mapping.curves.items():
            self._pairs.append(_Pair(self.fingers.index(f), JOINT_NAMES.index(j), c, joint(j).range, dict(c),
                                     {d: residual_table(cd) for d, cd in c.items()}))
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
        self._blk: object | None = None  # step_block's tables, built on first use
        off = mapping.root.heading_offset
        self._cos_off, self._sin_off = math.cos(off), math.sin(off)
        self.pose = np.zeros(POSE_SIZE)
        self._hinges = self.pose[7:]
        self.lift = 0.0  # m the last pose's root was raised by the wrist
        #: The moment (s, the take's clock) the last pose is of: the trackers' delayed frame's time
        #: (``delay`` frames back, whatever the frames' spacing); before they have seen ``delay``
        #: frames, the frame's time minus :attr:`delay_s`.
        self.t_pose = 0.0
        self._frames = 0  # frames seen (the trackers keep their state across reset)
        # blend_phases' state (kept across reset)
        self._ph = [math.nan, 0.0, 0.0, 0.0, 0.0, 1.0 / SWITCH_BLEND_S]
        self._deadband = mapping.root.lift_deadband  # m, step and step_block both read it here
        dr = mapping.data_residual
        self._dres = None if dr is None else ResidualLookup(
            dr, self.fingers, mapping.finger_domains, rate_hz, delay - (window - 1) // 2)
        self.reset()

    def reset(self, start_xy: tuple[float, float] = (0.0, 0.0), heading: float = 0.0,
              travelling: bool = False) -> None:
        """Start a new performance at ``start_xy`` (m) facing ``heading`` (rad). ``travelling``: the
        heading's travel filter starts as if the wrist were already moving that way at the capture's
        wrist speed, so the heading holds rather than swinging with the first step's sway (a whole
        take whose first travel is known, :func:`~simglove.mapping.performance.perform_take`)."""
        self._xy = [float(start_xy[0]), float(start_xy[1])]
        self._heading = float(heading)
        self._wrist: list[float] | None = None
        self._vel = [0.0, 0.0, 0.0]
        self._hvel = [0.0, 0.0]
        if travelling:  # the wrist's direction: the heading less the offset the heading adds to it
            w = self.m.root.wrist_speed
            a = self._heading - self.m.root.heading_offset
            self._hvel = [w * math.cos(a), w * math.sin(a)]
        self._desk: float | None = None
        self._t_last: float | None = None
        self._lost_since: float | None = None
        self.phase = 0.0

    def _phase(self) -> float:
        trk = self._trk[self._lead]
        tp = self.m.base.tip_phase
        p = trk.progress
        return p * tp if trk.direction == "rising" else tp + p * (1.0 - tp)

    def _in_range(self, finger: int, rng: tuple[float, float] | None) -> bool:
        """Whether typical range ``rng`` (None: not known yet) keeps ``finger`` in its captured range."""
        x0, x1 = self._range[finger]
        return rng is None or (rng[0] >= x0 - _TOL and rng[1] <= x1 + _TOL)

    def _curve(self, pr: _Pair, direction: str,
               rng: tuple[float, float] | None) -> MappingCurve | RescaledCurve:
        """The curve to use: the captured one while the finger's typical range ``rng`` stays in its
        captured range, else the Eq. (1) rescaling for that range (rebuilt when it moves by a count)."""
        base = pr.curves[direction]
        x0, x1 = self._range[pr.finger]
        if rng is None or (rng[0] >= x0 - _TOL and rng[1] <= x1 + _TOL):  # as _in_range, inlined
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
            # Toward the travel's heading by the shorter way, at most MAX_HEADING_RATE (a start from
            # rest, or from a stop, would otherwise snap the body round in one frame); continuous, so
            # the pose's quaternion never flips sign between frames.
            turn = (math.atan2(hv[1], hv[0]) + r.heading_offset - self._heading + math.pi) % _TWO_PI - math.pi
            lim = MAX_HEADING_RATE * dt
            self._heading += turn if -lim <= turn <= lim else math.copysign(lim, turn)
        # The desk level follows the wrist down at once and up only slowly (a hop's flight is not a
        # new desk); the body lifts by the wrist's rise above it.
        wz = self._wrist[2]
        if self._desk is None or wz < self._desk:
            self._desk = wz
        else:
            self._desk += min(1.0, dt / DESK_TAU_S) * (wz - self._desk)
        return r.lift_scale * max(0.0, wz - self._desk - self._deadband)

    def _bad_frame(self, t: float, flex: ArrayLike, frame: int, wrist_pos: ArrayLike = (0.0, 0.0, 0.0)
                   ) -> str:
        fa = np.asarray(flex)
        vals = ", ".join(f"{f} {float(fa[c])!r}" for f, c in zip(self.fingers, self._col, strict=True))
        wrist = ", ".join(repr(float(w)) for w in np.asarray(wrist_pos, dtype=np.float64))
        return (f"mapper: frame {frame} (t = {t!r} s) is not finite (flex {vals}; wrist {wrist}): times, "
                "the mapped fingers' flex and the wrist position must be finite numbers")

    def step(self, t: float, flex: F, wrist_pos: F, tracked: bool = True) -> F:
        """One frame: time ``t`` (s), ``flex (5,)`` [0, 1], wrist position (3,) m.

        Returns the pose of the moment :attr:`delay_s` earlier (the array is reused: copy it to keep).
        A non-finite time, mapped flex or wrist position raises :class:`MappingError` naming the frame,
        changing nothing.
        """
        xs = self._get(flex)
        try:
            s = t + math.fsum(xs) + math.fsum(wrist_pos)
        except (ValueError, OverflowError):  # inf and -inf among them; a sum of finite values overflowed
            s = math.nan
        if s - s and not (math.isfinite(t) and all(math.isfinite(x) for x in xs)
                          and all(math.isfinite(float(w)) for w in wrist_pos)):  # s - s: 0 or nan
            raise MappingError(self._bad_frame(t, flex, self._frames, wrist_pos))
        self._frames += 1
        for trk, x in zip(self._trk, xs, strict=True):
            trk.push(float(x), t)
        lead = self._trk[self._lead]
        self.t_pose = lead.t if self._frames > self._wdelay else t - self.delay_s
        phi = blend_phases(self._ph, [self._phase()], [lead.t])[0]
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
            c = self._curve(pr, trk.direction, trk.typical_range())
            y = c(trk.x_held)
            rt = pr.res[trk.direction]
            if rt is not None:  # the curve's mean miss this far into the half-cycle (shrunk with it
                # when Eq. 1 narrows the range; not enlarged when it widens it)
                r = residual_at(rt, trk.elapsed)
                if isinstance(c, RescaledCurve) and c.scale < 1.0:
                    r *= c.scale
                y += r
                lo, hi = pr.hard
                y = lo if y < lo else hi if y > hi else y
            if trk.direction != pr.dir or c is not pr.c:  # a switch, or Eq. 1 began, moved or ended
                if pr.dir is not None:
                    d = pr.delta = pr.y - y
                    pr.inv = switch_inv(d)
                pr.dir, pr.t_sw = trk.direction, trk.t
            pr.c = c
            if pr.delta:
                om = 1.0 - (trk.t - pr.t_sw) * pr.inv
                if om > 0.0:
                    y += pr.delta * om * om
                    lo, hi = pr.hard
                    y = lo if y < lo else hi if y > hi else y
                else:
                    pr.delta = 0.0
            pr.y = y
            hinges[pr.hinge] = y
        if self._dres is not None:
            self._dres.apply([[trk.x_new] for trk in self._trk], hinges[None, :])
        wq = self._wq
        wq.append((t, float(wrist_pos[0]), float(wrist_pos[1]), float(wrist_pos[2]), bool(tracked)))
        lift = self._root(*wq.popleft()) if len(wq) > self._wdelay else 0.0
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

    def step_block(self, t: ArrayLike, flex: ArrayLike, wrist_pos: ArrayLike, tracked: ArrayLike) -> Block:
        """Many frames at once: times ``t (N,)`` s, ``flex (N, 5)``, ``wrist_pos (N, 3)`` m, ``tracked (N,)``.

        The same poses (to rounding), :attr:`phase` and :attr:`lift` as ``N`` calls of :meth:`step`,
        and the same state afterwards, so the two mix in any order; several times faster per frame
        (see :mod:`simglove.mapping.block`). Returns a :class:`~simglove.mapping.block.Block` of
        ``poses (N, POSE_SIZE)``, ``phase (N,)``, ``lift (N,)`` (new arrays).
        """
        from simglove.mapping.block import map_block

        return map_block(self, t, flex, wrist_pos, tracked)
