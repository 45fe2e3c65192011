"""Fall detection and numerical-trouble checks for physical playback.

A fall is the pelvis height dropping under :data:`FALL_HEIGHT_FRAC` of the reference's at the same time, or
the trunk tilting more than :data:`FALL_TILT_DEG` from vertical (the torso's z axis against world z), or --
with the assist on -- the body hanging on it: the assist's vertical force, averaged over
:data:`HELD_WINDOW_S`, above :data:`HELD_FRAC_MG` of the body weight (a collapsed body the assist holds
up has not stood).
Numerical trouble -- NaN/inf in the state, a MuJoCo warning (MuJoCo resets the state silently on a bad
acceleration, so its warning counters are checked), or a joint speed above :data:`MAX_SPEED` -- is raised
as a :class:`~simglove.errors.SimulationError` naming the simulated time and the cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.errors import SimulationError

F = NDArray[np.float64]

#: Fall: pelvis height under this fraction of the reference pelvis height.
FALL_HEIGHT_FRAC = 0.5
#: Fall: trunk tilt from vertical beyond this, degrees.
FALL_TILT_DEG = 60.0
#: Fall: the assist carries more than this share of the body weight ...
HELD_FRAC_MG = 0.5
#: ... on average over this long (s).
HELD_WINDOW_S = 1.0
#: Codes of :attr:`FallDetector.code` (0 while standing); ``extras["fallen"]`` of a recording holds them.
FALL_CODES = {"height": 1, "tilt": 2, "held": 3}
#: Exploding velocities: any generalised velocity above this (m/s or rad/s).
MAX_SPEED = 200.0

_WARNINGS = (
    (mujoco.mjtWarning.mjWARN_BADQACC, "bad acceleration (NaN/inf/huge qacc; MuJoCo reset the state)"),
    (mujoco.mjtWarning.mjWARN_BADQVEL, "bad velocity (NaN/inf/huge qvel)"),
    (mujoco.mjtWarning.mjWARN_BADQPOS, "bad position (NaN/inf/huge qpos)"),
    (mujoco.mjtWarning.mjWARN_BADCTRL, "bad control (NaN/inf ctrl)"),
    (mujoco.mjtWarning.mjWARN_CONTACTFULL, "contact buffer full"),
    (mujoco.mjtWarning.mjWARN_CNSTRFULL, "constraint buffer full"),
    (mujoco.mjtWarning.mjWARN_INERTIA, "inertia matrix too close to singular"),
)


def tilt_from_xmat(xmat_row: F) -> float:
    """Tilt (rad) of a body from vertical, from its ``(9,)`` row-major world rotation."""
    return math.acos(min(1.0, max(-1.0, float(xmat_row[8]))))


def check_numerics(data: mujoco.MjData, t: float) -> None:
    """Raise :class:`SimulationError` (with time ``t`` s and the cause) on numerical trouble."""
    for w, what in _WARNINGS:
        if data.warning[w].number > 0:
            raise SimulationError(f"physics failed at t = {t:.3f} s: MuJoCo warning: {what}")
    q, v = data.qpos, data.qvel
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        raise SimulationError(f"physics failed at t = {t:.3f} s: NaN/inf in the state")
    vmax = float(np.abs(v).max())
    if vmax > MAX_SPEED:
        dof = int(np.argmax(np.abs(v)))
        raise SimulationError(
            f"physics failed at t = {t:.3f} s: exploding velocity {vmax:.0f} (m/s or rad/s) at dof {dof}"
        )


@dataclass
class FallDetector:
    """Watches pelvis height and trunk tilt; remembers the first fall.

    Attributes:
        height_frac: fall when pelvis height < ``height_frac`` × reference pelvis height.
        tilt_deg: fall when trunk tilt > ``tilt_deg``.
        fall_time: simulated time (s) of the first fall, ``None`` while standing.
        cause: ``"height"``, ``"tilt"`` or ``"held"`` once fallen.
    """

    height_frac: float = FALL_HEIGHT_FRAC
    tilt_deg: float = FALL_TILT_DEG
    fall_time: float | None = None
    cause: str | None = None
    _support: float = 0.0

    @property
    def code(self) -> int:
        """0 while standing, else :data:`FALL_CODES` of the cause."""
        return 0 if self.cause is None else FALL_CODES[self.cause]

    def held(self, t: float, support_frac: float, dt: float) -> bool:
        """Feed the assist's vertical force (fraction of m·g) over ``dt`` s; records a ``held`` fall at
        ``t`` when its running mean (:data:`HELD_WINDOW_S`) exceeds :data:`HELD_FRAC_MG`."""
        a = min(1.0, dt / HELD_WINDOW_S)
        self._support += a * (support_frac - self._support)
        if self.fall_time is None and self._support > HELD_FRAC_MG:
            self.fall_time, self.cause = t, "held"
        return self.fall_time is not None

    def update(self, t: float, height: float, ref_height: float, tilt: float) -> bool:
        """Record a fall at ``t`` if pelvis ``height`` (m) or trunk ``tilt`` (rad) crossed a threshold;
        returns whether the body has fallen (now or before)."""
        if self.fall_time is None:
            if height < self.height_frac * ref_height:
                self.fall_time, self.cause = t, "height"
            elif tilt > math.radians(self.tilt_deg):
                self.fall_time, self.cause = t, "tilt"
        return self.fall_time is not None

    @property
    def fell(self) -> bool:
        return self.fall_time is not None
