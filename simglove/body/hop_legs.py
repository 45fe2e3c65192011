"""The legs of a rebuilt hop (for :mod:`simglove.body.hops`): the stance legs solved to feet planted side
by side, turned with the stance's heading (the hips' rotation taking the body's turn), and the flight
legs eased between the stance poses and the mapped ones, kept above the floor. Angles in radians,
positions in metres, ``qpos`` order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from simglove.body.leg_ik import FOOT_JOINTS, LEG_JOINTS, LegSolver
from simglove.body.stance_yaw import hip_turn_sign
from simglove.canonical import SIDES

F = NDArray[np.float64]
#: A foot missed by more than this (m) after the solve fails the fit (:class:`~simglove.errors.HopFitError`).
IK_FAIL_M = 0.01
#: Time (s) over which the legs ease from a stance pose into the mapped flight pose and back.
BLEND_S = 0.07
#: Start of each stance's leg solve: hip flexion, adduction, knee, ankle flexion, toe (rad).
_BENT = (0.4, 0.0, 0.8, 0.0, 0.0)


def smoothstep(u: F) -> F:
    """``3u² − 2u³`` of ``u`` clipped to [0, 1]: 0 and 1 with zero slope at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def leg_columns(legs: LegSolver) -> list[int]:
    """``qpos`` columns of both legs' solved joints (hips, knee, ankle flexion, toe, hip rotation)."""
    return [legs.qadr[f"{s}_{n}"] for s in SIDES for n in (*LEG_JOINTS, *FOOT_JOINTS, "hip_rot")]


def ball_at(legs: LegSolver, s: str, k: int, center: F, yaw: float) -> F:
    """``(3,)`` where the ball of foot ``s`` (side index ``k``) is planted: flat on the floor, half a hip
    width left (``k = 0``) or right of ``center (2,)``, the foot pointing along ``yaw``."""
    c, sn = np.cos(yaw), np.sin(yaw)
    side = (1 - 2 * k) * legs.hip_half_width
    bx, by, bz = legs.ball[s]
    return np.array([center[0] + c * bx - sn * (by + side), center[1] + sn * bx + c * (by + side),
                     legs.ankle_h + bz])


def stance_frame(i: int, a: int, b: int, n: int) -> int:
    """The frame of stance ``i`` (of ``n``, frames ``a:b``) whose heading and place the feet take: the
    take's first stance faces its take-off, the last its landing (the body may turn on the spot before
    it hops off: the heading starts at rest), the others mid-stance."""
    return b - 1 if i == 0 else a if i == n - 1 else (a + b) // 2


def stance_legs(out: F, qpos: F, legs: LegSolver, stances: list[tuple[int, int]], centres: list[F],
                yaw: F, warm: bool = False, which: list[int] | None = None) -> list[tuple[float, int]]:
    """Solve the stances' legs of ``out (T, nq)`` (its root set) in place: flat feet side by side about
    ``centres[i] (2,)``, facing the stance's heading; ``warm``: from ``out``'s legs (a previous fit's);
    ``which``: only these stances (all by default). Returns each stance's largest miss (m) and its
    frame (``(0, 0)`` for those not solved)."""
    misses = [(0.0, 0)] * len(stances)
    for i, (a, b) in enumerate(stances):
        if which is not None and i not in which:
            continue
        worst = (0.0, 0)
        end = i in (0, len(stances) - 1)
        mid = stance_frame(i, a, b, len(stances))
        for k, s in enumerate(SIDES):
            own = [legs.qadr[f"{s}_{n}"] for n in (*LEG_JOINTS, *FOOT_JOINTS)]
            ball = ball_at(legs, s, k, centres[i], float(yaw[mid]))
            rot = legs.qadr[f"{s}_hip_rot"]
            lo, hi = legs.range[f"{s}_hip_rot"]
            turn = hip_turn_sign(legs.humanoid, s)
            for f in range(a, b):
                # Start from the previous frame's solution, the first frame from a bent leg (a straight
                # one is singular for the knee).
                if not warm:
                    out[f, own] = out[f - 1, own] if f > a else _BENT
                # A foot on the floor does not turn with the body above it: the hip's rotation takes
                # the pelvis's turn since mid-stance, back.
                out[f, rot] = np.clip(qpos[f, rot] + turn * (yaw[f] - yaw[mid]), lo, hi)
                err = legs.solve(out[f], s, ball, float(yaw[mid]))
                if err > IK_FAIL_M and end:
                    # The take's first or last stance, the body turning on the spot further than the
                    # hips' rotation reaches (the heading starts at rest): the feet turn with it.
                    out[f, rot] = qpos[f, rot]
                    err = legs.solve(out[f], s, ball_at(legs, s, k, centres[i], float(yaw[f])), float(yaw[f]))
                if err > worst[0]:
                    worst = (err, f)
        misses[i] = worst
    return misses


def flight_legs(out: F, qpos: F, legs: LegSolver, flights: list[tuple[int, int]], fps: float) -> None:
    """The flights' legs of ``out`` in place: the mapped ones (``qpos``'s), eased from the take-off pose
    and into the landing pose over :data:`BLEND_S`, kept above the floor."""
    leg_cols = leg_columns(legs)
    n_blend = max(1, round(BLEND_S * fps))
    for a, b in flights:
        f = np.arange(a, b)
        w_from = smoothstep((f - a + 1) / (n_blend + 1))
        w_to = smoothstep((b - f) / (n_blend + 1))
        lam = ((f - a + 1) / (b - a + 1))[:, None]  # from the take-off pose to the landing pose
        src = (1.0 - lam) * out[a - 1, leg_cols] + lam * out[b, leg_cols]
        w = np.minimum(w_from, w_to)
        for i, fr in enumerate(f):
            out[fr, leg_cols] = (1.0 - w[i]) * src[i] + w[i] * qpos[fr, leg_cols]
            if w[i] > 0.0 and legs.lowest(out[fr]) < 0.0:
                # The mapped legs reach under the floor here (extended while the body is still low):
                # keep more of the stance pose, whose feet the rising body lifts clear (bisection).
                lo, hi = 0.0, float(w[i])
                for _ in range(8):
                    mid_w = 0.5 * (lo + hi)
                    out[fr, leg_cols] = (1.0 - mid_w) * src[i] + mid_w * qpos[fr, leg_cols]
                    lo, hi = (mid_w, hi) if legs.lowest(out[fr]) >= 0.0 else (lo, mid_w)
                out[fr, leg_cols] = (1.0 - lo) * src[i] + lo * qpos[fr, leg_cols]
