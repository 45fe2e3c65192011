"""Leg inverse kinematics to planted feet (for :mod:`simglove.body.hops`).

:class:`LegSolver` places a foot's ball (the toe joint) at a point on the floor: hip flexion, adduction
and knee by damped Gauss-Newton on the joint axes of MuJoCo's kinematics (each Jacobian column
``axis × (ankle - anchor)``), the ankle pitching the sole flat, the heel rising about the ball where
the ankle runs out of dorsiflexion (a fixed point: the ankle's place depends on the foot's pitch and
yaw, which the solve sets), the toes flat, and a sole the hip's rotation rolls resting on its lower edge.
Angles are radians, positions metres, in ``qpos`` order.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import JOINT_NAMES, SIDES
from simglove.sim.record import foot_corners

F = NDArray[np.float64]
#: The joints the position solve moves, per leg (``left_`` / ``right_`` prefixed).
LEG_JOINTS = ("hip_flex", "hip_add", "knee")
#: The joints that set the sole: ankle flexion (pitch) and the toe (kept flat).
FOOT_JOINTS = ("ankle_flex", "toe")
_IK_ITER = 20
#: Rounds of the heel's fixed point (each a leg solve): it converges linearly, by about a third a
#: round where the ankle is at its limit, so a take-off's 8° heel took ~16 and 16 left its ball 0.6 mm
#: above the floor (a run's stance foot); where it converges sooner, the rounds stop there.
_HEEL_ITER = 40
_IK_TOL_M = 1e-4


class LegSolver:
    """Leg inverse kinematics on one humanoid: joint indices, ranges and the foot's geometry."""

    def __init__(self, humanoid: Humanoid) -> None:
        m = humanoid.model
        self.m, self.d = m, mujoco.MjData(m)
        names = [f"{s}_{n}" for s in SIDES for n in (*LEG_JOINTS, *FOOT_JOINTS, "hip_rot")]
        self.qadr = {n: int(humanoid.hinge_qpos[JOINT_NAMES.index(n)]) for n in names}
        self.jid = {n: int(np.flatnonzero(m.jnt_qposadr == a)[0]) for n, a in self.qadr.items()}
        self.range = {n: m.jnt_range[j].copy() for n, j in self.jid.items()}
        self.foot = {s: m.body(f"{s}_foot").id for s in SIDES}
        self.ball = {s: m.body(f"{s}_toes").pos.copy() for s in SIDES}  # in the foot's frame
        self.humanoid = humanoid
        q = np.zeros(m.nq)
        q[3] = 1.0
        self._fk(q)
        corners = foot_corners(m, self.d, humanoid)
        #: height (m) of each foot's origin (the ankle) above its flat sole
        self.ankle_h = float(np.mean([self.d.xpos[self.foot[s]][2] - corners[k, :, 2].min()
                                      for k, s in enumerate(SIDES)]))
        self.hip_half_width = float(abs(m.body("left_thigh").pos[1]))
        self.leg = float(np.linalg.norm(m.body("left_shin").pos) + np.linalg.norm(m.body("left_foot").pos))
        self.hip_drop = float(-m.body("left_thigh").pos[2])

    def lowest(self, q: F) -> float:
        """Height (m) of the lowest foot corner of pose ``q``."""
        self._fk(q)
        return float(foot_corners(self.m, self.d, self.humanoid)[..., 2].min())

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
        at ``ball (3,)`` with the sole flat, or its heel raised about the ball just enough for the
        ankle's dorsiflexion, the toes flat, and no corner under the floor (a sole the hip's rotation
        rolls rests on its lower edge: the ball is raised by as much); returns the ball's remaining
        horizontal error (m). ``yaw``: the heading the first guess points the foot along."""
        c, sn = np.cos(yaw), np.sin(yaw)
        bx, by, bz = self.ball[s]
        k = SIDES.index(s)
        aim = ball.copy()
        target = aim - np.array([c * bx - sn * by, sn * bx + c * by, bz])  # the ankle of a flat foot
        heel = 0.0
        for _ in range(2):
            # A fixed point: the ankle's place depends on the foot's pitch and yaw, which the leg's
            # solve and the ankle's limit set.
            for _ in range(_HEEL_ITER):
                self._reach(q, s, target)
                self._level(q, s, heel)
                heel_now = max(0.0, -self._pitch(s))  # toes-down where the ankle hit its limit
                R = self.d.xmat[self.foot[s]].reshape(3, 3)
                moved = aim - R @ self.ball[s]  # the foot's own yaw, set by the hip's rotation
                done = abs(heel_now - heel) < 2e-4 and float(np.linalg.norm(moved - target)) < _IK_TOL_M
                heel, target = heel_now, moved
                if done:
                    break
            self._clip(q, f"{s}_toe", heel)
            low = self.foot_lowest(q, k)
            if low > -1e-4:
                break
            aim = aim + np.array([0.0, 0.0, -low])
            target = target + np.array([0.0, 0.0, -low])
        self._fk(q)
        R = self.d.xmat[self.foot[s]].reshape(3, 3)
        return float(np.linalg.norm((self.d.xpos[self.foot[s]] + R @ self.ball[s] - ball)[:2]))

    def foot_lowest(self, q: F, k: int) -> float:
        """Height (m) of the lowest corner of foot ``k`` (0 left, 1 right) of pose ``q``."""
        self._fk(q)
        return float(foot_corners(self.m, self.d, self.humanoid)[k, :, 2].min())

    def _reach(self, q: F, s: str, target: F) -> float:
        """Hip flexion, adduction and knee of leg ``s`` (in ``q``) moving its ankle to ``target``: damped
        Gauss-Newton on the joints' axes (each column ``axis × (ankle - anchor)``); the error (m)."""
        names = [f"{s}_{n}" for n in LEG_JOINTS]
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
