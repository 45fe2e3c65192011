"""Impact sub-stepping: finer physics steps, and a stiffer contact, while a foot strikes the floor.

MuJoCo's contacts are soft: a foot arriving at speed ``v`` sinks about ``v·τ/e`` (``τ`` the contact time
constant, :data:`~simglove.sim.model.CONTACT_SOLREF`) plus up to ``v·dt`` before the contact is even
detected, and MuJoCo needs ``τ ≥ 2·dt``: at the 2 ms step a 5 m/s heel strike sinks ~1.5 cm. Making both
smaller everywhere would cut the real-time factor as much. Instead, at each segment start of the
playback loop (:func:`simglove.sim.loop.simulate`), :meth:`ImpactSteps.due` predicts from the foot
boxes' lower corners, their heights and speeds since the last segment (a heel resting on the floor
while the forefoot slaps down counts), whether a corner descending faster than
:data:`IMPACT_SPEED_M_S` will reach the floor within the segment, or is sinking into it; if so the
segment runs normal steps up to one step before the predicted strike and :data:`IMPACT_SUBSTEPS` times
finer steps from there to its end (more for a strike faster than :data:`IMPACT_FAST_M_S`), with the
contact time constant shortened as much (still two steps), and the model is restored after. A gentler
touch-down sinks under a millimetre at the normal step and is left alone. The same time passes either
way; the recording logs how many fine steps each frame took (``extras["fine_steps"]``) and how many
normal steps they replaced (``extras["fine_covered"]``): about a third more steps on the built-in walk.
Measured in ``docs/physics.md`` (*Smoother edited references and impact sub-steps*; *The impact
trigger speed*).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError

F = NDArray[np.float64]

#: How many times finer the physics steps during a predicted foot strike ...
IMPACT_SUBSTEPS = 3
#: ... up to this strike speed (m/s); a faster strike gets proportionally more (a leg slammed down at
#: 12 m/s sinks 6 mm even at 3x), up to :data:`IMPACT_MAX_SUBSTEPS`.
IMPACT_FAST_M_S = 4.0
IMPACT_MAX_SUBSTEPS = 8
#: A foot corner descending faster than this (m/s) toward the floor triggers the fine steps. 1 m/s let
#: the edited walk's forefoot, slapping down after its heel strike, sink 5-7 mm; 0.3 halves the probe
#: walks' penetration for about twice the fine steps (docs/physics.md).
IMPACT_SPEED_M_S = 0.3
#: ... when its predicted height at the segment's end is under this (m).
IMPACT_GATE_M = 0.003
#: The predicted travel is the corner's speed times this times the time to the segment's end: margin
#: for a foot that is still accelerating down.
IMPACT_LEAD = 1.5


def fine_solref(solref: F, dt: float, k: int) -> F:
    """``solref`` with its time constants shortened ``k`` times, but not under two steps of ``dt / k``
    (MuJoCo's stable minimum)."""
    out = np.array(solref, dtype=np.float64)
    out[:, 0] = np.maximum(out[:, 0] / k, 2.0 * dt / k)
    return out


class ImpactSteps:
    """Predicts foot strikes and runs their segments with fine steps (see the module docstring).

    Args:
        m: the physics model (its ``opt.timestep`` and ``geom_solref`` are changed during a fine segment
            and restored after, also on an exception).
        geoms: ``(G,)`` ids of the foot box geoms.
        sizes: ``(G, 3)`` their half sizes, m.
        substeps: how much finer, an int >= 1 (1 turns it off); strikes faster than
            :data:`IMPACT_FAST_M_S` get proportionally more, up to ``max(substeps,``
            :data:`IMPACT_MAX_SUBSTEPS` ``)``.
    """

    def __init__(self, m: mujoco.MjModel, geoms: NDArray[np.int64], sizes: F,
                 substeps: int = IMPACT_SUBSTEPS) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValidationError(f"impact_substeps must be an integer >= 1 (1: off), got {substeps!r}")
        self.m = m
        self.geoms = np.asarray(geoms, dtype=np.int64)
        # Per box, for the per-segment scan in plain floats (faster than numpy on four boxes): the flat
        # index of its centre's z and of its rotation's world-z row, and its half sizes.
        self._boxes = [(3 * int(g) + 2, 9 * int(g) + 6, *(float(x) for x in sz))
                       for g, sz in zip(self.geoms.tolist(), np.asarray(sizes), strict=True)]
        self.substeps = int(substeps)
        self.max_substeps = max(self.substeps, IMPACT_MAX_SUBSTEPS)
        self.dt = float(m.opt.timestep)
        self.solref = m.geom_solref.copy()
        self._fine = {self.substeps: fine_solref(self.solref, self.dt, self.substeps)}
        #: Normal steps' worth of time the fine steps covered, over the whole run.
        self.covered = 0
        self.reset()

    def reset(self) -> None:
        """Forget the last scan (a new start: the next :meth:`due` only records the corners)."""
        self._flat: tuple[mujoco.MjData, F, F] | None = None
        self._prev_z: list[tuple[float, float, float]] = []
        self._prev_t: float | None = None
        self._speed = 0.0  # the fastest predicted strike of the last due() (m/s)
        self._last_dt = self.dt  # the length of the last step taken: d's kinematics are that old

    def box_terms(self, d: mujoco.MjData) -> list[tuple[float, float, float]]:
        """Per foot box, ``(zc, a, b)`` at ``d``'s current kinematics: its lower z face's four corners
        are at heights ``zc ± a ± b`` (m). Each corner of the other z face lies ``2·|R_zz·s_z|`` above
        one of them, so these hold every box's lowest point and whatever strikes first."""
        if self._flat is None or self._flat[0] is not d:  # flat views of the data's arrays, taken once
            self._flat = (d, d.geom_xpos.reshape(-1), d.geom_xmat.reshape(-1))
        _, xp, xm = self._flat
        return [(xp[iz] - abs(xm[ir + 2] * sz), xm[ir] * sx, xm[ir + 1] * sy)
                for iz, ir, sx, sy, sz in self._boxes]

    def due(self, d: mujoco.MjData, t_kin: float, t_end: float) -> float | None:
        """When fine steps should start in the segment ending at ``t_end`` (s): the earliest predicted
        strike, or None for none. ``t_kin``: the time of the state whose kinematics ``d`` holds (after
        ``mj_step`` they are one step old). Speeds come from the previous call; the predicted travel is
        padded by :data:`IMPACT_LEAD` for a foot still accelerating down.

        Per box, conservatively: its fastest-descending lower corner's speed (``ż_c − |ȧ| − |ḃ|``) and
        its lowest corner's height (``z_c − |a| − |b|``) together; if any one corner would strike within
        the segment, so would that pair (and the strike time is no later)."""
        if self.substeps == 1:
            return None
        terms = self.box_terms(d)
        prev_t, prev, self._prev_t, self._prev_z = self._prev_t, self._prev_z, t_kin, terms
        self._speed = 0.0
        if prev_t is None or t_kin <= prev_t or not prev:
            return None
        inv = 1.0 / (t_kin - prev_t)
        reach = IMPACT_LEAD * (t_end - t_kin)
        fast, gate = -IMPACT_SPEED_M_S, IMPACT_GATE_M
        strike: float | None = None
        speed = 0.0
        for (zc, a, b), (zc0, a0, b0) in zip(terms, prev, strict=True):
            v = (zc - zc0 - abs(a - a0) - abs(b - b0)) * inv
            if v < fast:
                z = zc - abs(a) - abs(b)
                if z + v * reach < gate:
                    lead = (z - gate) / (-IMPACT_LEAD * v) if z > gate else 0.0
                    if strike is None or lead < strike:
                        strike = lead
                    if -v > speed:
                        speed = -v
        self._speed = speed
        return None if strike is None else t_kin + strike

    def advance(self, d: mujoco.MjData, t0: float, n: int, split: bool) -> int:
        """Run the segment of ``n`` normal steps starting at ``t0`` (s), finishing the ``mj_step2`` of a
        recorded frame first when ``split`` (its ``mj_step1`` ran): in normal steps up to one step before
        a strike :meth:`due` predicts, in fine steps from there to the segment's end. Returns the number
        of fine steps taken."""
        m = self.m
        t_kin = t0 if split else t0 - self._last_dt
        strike = self.due(d, t_kin, t0 + n * self.dt)
        coarse = n if strike is None else min(n, max(0, int((strike - t0) / self.dt) - 1))
        if coarse:
            self._last_dt = self.dt
            rest = coarse
            if split:
                mujoco.mj_step2(m, d)
                split, rest = False, rest - 1
            if rest:
                mujoco.mj_step(m, d, rest)
        k = self.substeps
        if self._speed > IMPACT_FAST_M_S:
            k = min(self.max_substeps, max(k, math.ceil(k * self._speed / IMPACT_FAST_M_S)))
        fine = (n - coarse) * k
        if not fine:
            return 0
        self.covered += n - coarse
        if k not in self._fine:
            self._fine[k] = fine_solref(self.solref, self.dt, k)
        m.opt.timestep = self._last_dt = self.dt / k
        m.geom_solref[:] = self._fine[k]
        try:
            if split:  # the recorded frame's mj_step1 built the contacts with the normal settings
                mujoco.mj_step1(m, d)
                mujoco.mj_step2(m, d)
            if fine > int(split):
                mujoco.mj_step(m, d, fine - int(split))
        finally:
            m.opt.timestep = self.dt
            m.geom_solref[:] = self.solref
        return fine
