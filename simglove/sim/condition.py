"""Reference conditioning for physical playback: swing clearance added to the servo targets.

A kinematic reference may swing its feet a centimetre or two above the floor (the glove-edited motions
do; so does the built-in walk). Kinematically that is fine; physically the servos lag, the pelvis sits a
few centimetres lower than the clip's, and a foot that skims the floor in the reference catches it in
the simulation: it plants with the knee still bent, the body crouches onto it, the next swing foot
catches too, and within 1.5-5 s the root assist is holding the body up (``docs/physics.md``, "Edited
motions"). This pre-pass lifts every swing of the *targets* -- never the reference the figures are
measured against -- by extra knee and hip flexion, a half-sine over the swing (zero at lift-off and at
the strike, so the landing posture is the clip's).

A second, *feedback* part (:class:`SwingFeedback`) acts at the control ticks on the simulated state: a
simulated swing foot within 2 cm of the floor while the clip swings it (single support) gets more knee
and hip flexion, so a foot the physics drags along the floor is lifted.

A foot swings while its lowest point is more than :attr:`SwingClearance.height_m` above the clip's floor
(:func:`~simglove.sim.reference.floor_drift`) for at least :attr:`SwingClearance.min_swing_s`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.body.retarget import foot_lowest_z
from simglove.canonical import JOINT_NAMES, SIDES
from simglove.errors import ValidationError, check_nonnegative
from simglove.metrics import runs

F = NDArray[np.float64]


@dataclass(frozen=True)
class SwingClearance:
    """Extra flexion of the swing leg's targets (peak of a half-sine over each swing).

    Attributes:
        knee_deg, hip_deg: peak extra knee / hip flexion, degrees.
        height_m: a reference foot whose lowest point is higher than this above the clip floor swings.
        min_swing_s: shorter swings (a heel-toe flicker) are left alone.
        feedback_deg: peak extra knee / hip flexion of the feedback part (:class:`SwingFeedback`; 0 off).
        feedback_band_m: the feedback acts while the simulated swing foot is this close to the floor.
        feedback_end: the feedback leaves the last share of each swing (the landing) alone.
    """

    knee_deg: float = 20.0
    hip_deg: float = 20.0
    height_m: float = 0.002
    min_swing_s: float = 0.1
    feedback_deg: float = 20.0
    feedback_band_m: float = 0.02
    feedback_end: float = 0.25

    def __post_init__(self) -> None:
        check_nonnegative("swing clearance", self, ("knee_deg", "hip_deg", "height_m", "min_swing_s",
                                                     "feedback_deg", "feedback_band_m"))
        if not 0 <= self.feedback_end < 1:
            raise ValidationError(f"swing clearance feedback_end must be in [0, 1), got {self.feedback_end}")
        if self.feedback_deg > 0 and self.feedback_band_m <= 0:
            raise ValidationError("swing clearance feedback_band_m must be > 0 with the feedback on")


def swing_offsets(humanoid: Humanoid, qpos: F, fps: float, floor: F,
                  cfg: SwingClearance | None = None, lowest: F | None = None) -> F:
    """``(T, 28)`` hinge target offsets (rad, canonical order) lifting each swing of ``qpos``.

    ``floor``: ``(T,)`` the clip's floor height (m), as :func:`~simglove.sim.reference.floor_drift`;
    ``lowest``: ``(T, 2)`` the feet's lowest points (m, :func:`~simglove.body.retarget.foot_lowest_z`),
    computed when not given.
    """
    cfg = cfg or SwingClearance()
    T = qpos.shape[0]
    out = np.zeros((T, len(JOINT_NAMES)))
    if cfg.knee_deg == 0 and cfg.hip_deg == 0:
        return out
    z = (foot_lowest_z(humanoid, qpos) if lowest is None else lowest) - floor[:, None]
    for k, s in enumerate(SIDES):
        for a, b in _swings(z[:, k], fps, cfg):
            n = b - a
            bump = np.sin(np.pi * (np.arange(n) + 0.5) / n)
            out[a:b, JOINT_NAMES.index(f"{s}_knee")] += np.radians(cfg.knee_deg) * bump
            out[a:b, JOINT_NAMES.index(f"{s}_hip_flex")] += np.radians(cfg.hip_deg) * bump
    return out


class SwingFeedback:
    """Swing clearance from the *simulated* swing foot, at every control tick.

    While the reference swings one foot and stands on the other (outside the last
    :attr:`SwingClearance.feedback_end` of the swing, so the landing is left to the clip) and the simulated
    swing foot's lowest corner is within :attr:`SwingClearance.feedback_band_m` of the floor, that leg's
    knee and hip flexion targets get ``feedback_deg · (1 - z / band)`` extra (``z`` clipped at 0).

    Args:
        humanoid: the humanoid (foot geoms, actuator order).
        m: the physics model.
        swing: ``(B, 2)`` bool per control bound: the reference swings the foot (feedback window).
        full: ``(B, 2)`` bool: the reference swings the foot (whole swing): no feedback while the other
            foot swings too (a hop's flight, where the legs push off the floor).
        cfg: the clearance configuration.
    """

    def __init__(self, humanoid: Humanoid, m: mujoco.MjModel, swing: NDArray[np.bool_],
                 full: NDArray[np.bool_], cfg: SwingClearance) -> None:
        act = humanoid.actuator_of_hinge
        self.active = (swing & ~full[:, ::-1]).tolist()
        # Per foot box: flat indices of its centre's z and its rotation's world-z row, and half-sizes.
        self.boxes = [[(3 * int(g) + 2, 9 * int(g) + 6, *(float(x) for x in m.geom_size[g]))
                       for g in humanoid.foot_geoms[s]] for s in SIDES]
        self._d: mujoco.MjData | None = None
        self._xpos: F = np.zeros(0)
        self._xmat: F = np.zeros(0)
        self.idx = [(int(act[JOINT_NAMES.index(f"{s}_knee")]), int(act[JOINT_NAMES.index(f"{s}_hip_flex")]))
                    for s in SIDES]
        self.gain = float(np.radians(cfg.feedback_deg))
        self.band = float(cfg.feedback_band_m)
        self.out = np.zeros(act.shape[0])

    def lowest(self, d: mujoco.MjData, k: int) -> float:
        """Lowest corner height (m) of foot ``k``'s boxes in ``d`` (its current kinematics)."""
        if d is not self._d:  # flat views of the data's arrays, taken once
            self._d, self._xpos, self._xmat = d, d.geom_xpos.reshape(-1), d.geom_xmat.reshape(-1)
        xp, xm = self._xpos, self._xmat
        z = math.inf
        for iz, ir, sx, sy, sz in self.boxes[k]:
            c = xp[iz] - abs(xm[ir]) * sx - abs(xm[ir + 1]) * sy - abs(xm[ir + 2]) * sz
            if c < z:
                z = c
        return float(z)

    def offsets(self, d: mujoco.MjData, s: int, tick_s: float) -> F | None:
        """``(n_hinges,)`` target offsets (rad, actuator order) for the tick at bound ``s``, or ``None``
        when there are none (most ticks: the loop then skips the addition)."""
        act = self.active[s]
        if not (act[0] or act[1]):
            return None
        out = None
        for k in (0, 1):
            if act[k]:
                z = self.lowest(d, k)
                if z < self.band:
                    if out is None:
                        out = self.out
                        out[:] = 0.0
                    g = self.gain * (1.0 - max(z, 0.0) / self.band)
                    kn, hp = self.idx[k]
                    out[kn] = g
                    out[hp] = g
        return out


def swing_mask(lowest: F, fps: float, cfg: SwingClearance, end: float | None = None) -> NDArray[np.bool_]:
    """``(T, 2)`` bool: the reference swings each foot (``lowest``: ``(T, 2)`` lowest foot points above
    the floor, m; the swings of :func:`swing_offsets`), the last ``end`` share of each swing excluded
    (default :attr:`SwingClearance.feedback_end`)."""
    e = cfg.feedback_end if end is None else end
    out = np.zeros(lowest.shape, dtype=bool)
    for k in range(lowest.shape[1]):
        for a, b in _swings(lowest[:, k], fps, cfg):
            out[a:a + int(np.ceil((b - a) * (1 - e))), k] = True
    return out


def _swings(z: F, fps: float, cfg: SwingClearance) -> list[tuple[int, int]]:
    """Half-open frame runs in which a foot's lowest point ``z (T,)`` (m above the clip floor) is over
    :attr:`SwingClearance.height_m`, at least :attr:`SwingClearance.min_swing_s` long."""
    n_min = max(1, int(np.ceil(cfg.min_swing_s * fps)))
    return [(a, b) for a, b in runs(z > cfg.height_m) if b - a >= n_min]
