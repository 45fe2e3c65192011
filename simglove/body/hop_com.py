"""The whole body's centre of mass in a rebuilt hop (for :mod:`simglove.body.hops`).

A hop's flight is ballistic for the body's centre of mass, not for its pelvis: the legs tuck and
extend in the air, and the COM moves against the pelvis by 2-5 cm while they do. A pelvis flown on a
free-fall arc therefore gives a COM that speeds up and slows down in the air (horizontally by up to
±1 m/s on the virtual hop), which a simulated body cannot do. And in a stance the feet must be under
the COM: planted under the pelvis, the touching balls and toes of a crouched hop lay 7-17 cm ahead of
it, a pose that tips over backwards.

:func:`com_and_support` measures, on a fitted pose, the COM and the centre of each stance's support
(the foot corners on the floor), from which the fit moves the planted feet under the COM;
:func:`com_arcs` moves the pelvis in each flight so that the COM flies the free-fall arc
between its take-off and landing places, at a constant horizontal speed. The stances keep the
pelvis's designed dips: there the floor pushes, and :func:`match_take_off_and_landing` bends them next
to each flight so that the COM meets its arc at its speed. The fit moves the feet :data:`COM_PASSES`
times, then only matches the speeds (``hops.MATCH_ROUNDS``). Positions in metres, world frame.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import GRAVITY
from simglove.sim.record import foot_corners

F = NDArray[np.float64]
#: Corrections of the pelvis (under the COM's course) and of the planted feet (under the COM) after the
#: first fit: each pass refits the legs. On the virtual hop the COM's miss of its course is 2-5 cm after
#: the first fit, under 3 mm after two passes.
COM_PASSES = 2
#: Foot corners within this height (m) of a stance frame's lowest one make its support.
SUPPORT_BAND_M = 0.005


def com_and_support(humanoid: Humanoid, qpos: F, stances: list[tuple[int, int]], yaw: F
                    ) -> tuple[F, list[F]]:
    """``(T, 3)`` whole-body COM of each frame of ``qpos (T, nq)``, and for each stance ``(a, b)`` the
    ``(2,)`` centre of its support: per frame the middle of the touching foot corners' extent along and
    across the heading ``yaw (T,)`` (rad), averaged over the stance."""
    m = humanoid.model
    d = mujoco.MjData(m)
    T = qpos.shape[0]
    com = np.empty((T, 3))
    in_stance = np.zeros(T, dtype=bool)
    for a, b in stances:
        in_stance[a:b] = True
    centre = np.full((T, 2), np.nan)
    for f in range(T):
        d.qpos[:] = qpos[f]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com[f] = d.subtree_com[0]
        if not in_stance[f]:
            continue
        pts = foot_corners(m, d, humanoid).reshape(-1, 3)
        on = pts[pts[:, 2] < pts[:, 2].min() + SUPPORT_BAND_M, :2]
        c, s = np.cos(yaw[f]), np.sin(yaw[f])
        rot = np.array([[c, -s], [s, c]])  # heading frame -> world
        local = on @ rot  # world -> heading frame (rows)
        centre[f] = rot @ (0.5 * (local.min(axis=0) + local.max(axis=0)))
    return com, [centre[a:b].mean(axis=0) for a, b in stances]


def com_arcs(com: F, root: F, flights: list[tuple[int, int]], fps: float) -> F:
    """``(T, 3)`` root positions: ``root``'s, moved in each flight ``(a, b)`` so that the COM ``com
    (T, 3)`` (of the same poses: moving the root moves it as much) flies from its place at the take-off
    (frame ``a - 1``) to its place at the landing (frame ``b``) on the free-fall arc through both, at a
    constant horizontal speed (no horizontal force acts in the air)."""
    out = root.copy()
    T = root.shape[0]
    for a, b in flights:
        if a < 1 or b >= T:
            continue
        dur = (b - a + 1) / fps
        t = (np.arange(a, b) - (a - 1)) / fps
        p0, p1 = com[a - 1], com[b]
        lam = (t / dur)[:, None]
        target = (1.0 - lam) * p0 + lam * p1
        target[:, 2] += 0.5 * GRAVITY * t * (dur - t)  # the arc above the chord
        out[a:b] += target - com[a:b]
    return out


def match_take_off_and_landing(com: F, root: F, flights: list[tuple[int, int]], fps: float) -> F:
    """``(T, 3)`` root positions: ``root``'s, bent in the stance frames next to each flight so that the
    COM ``com (T, 3)`` leaves the stance at the speed its flight's arc starts with (and lands into the
    next at the speed the arc ends with): a correction ``δ`` over the :data:`MATCH_S` before the
    take-off (after the landing), zero at the flight's frame and at the window's far end, whose first
    step is the speed mismatch. Without it the COM's speed jumps by up to 0.7 m/s between the stance's
    last frame and the flight's first (the legs extend at the push, the COM sinks against the pelvis)."""
    out = root.copy()
    T = root.shape[0]
    K = max(2, round(MATCH_S * fps))
    edges = [0, *[x for f in flights for x in f], T]  # stance i: frames edges[2i] .. edges[2i + 1]
    for i, (a, b) in enumerate(flights):
        if a < 1 or b >= T:
            continue
        before = (a - edges[2 * i]) // 2  # at most half of each neighbouring stance
        after = (edges[2 * i + 3] - b) // 2
        arc = com_arcs(com, root, [(a, b)], fps) - root + com  # the arc's COM in the flight
        for edge, step, inner in ((a - 1, -1, arc[a]), (b, +1, arc[b - 1])):
            # the arc's speed through the edge frame vs the stance's (per frame, toward the flight)
            v_arc = (inner - com[edge]) * -step
            n = min(K - 1, before if step < 0 else after)
            if n < MIN_MATCH_FRAMES:
                continue  # (too short to bend smoothly: a jump inside the stance would be worse)
            Kn = n + 1  # the window's far end (zero there)
            v_st = com[edge] - com[edge + step]
            v_st = v_st * -step
            mismatch = v_arc - v_st  # per frame
            k = np.arange(1, n + 1)
            g = ((Kn - k) / (Kn - 1.0)) ** 2
            out[edge + step * k] += (step * k * g)[:, None] * mismatch
    return out


#: The stance time (s) next to a flight over which :func:`match_take_off_and_landing` bends the body.
MATCH_S = 0.12
#: The fewest stance frames (each side of a stance at most half of it) a speed match bends.
MIN_MATCH_FRAMES = 3

