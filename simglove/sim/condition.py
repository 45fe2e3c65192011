"""Reference conditioning for physical playback: swing clearance added to the servo targets.

A kinematic reference may swing its feet a centimetre or two above the floor (the glove-edited motions
do; so does the built-in walk). Kinematically that is fine; physically the servos lag, the pelvis sits a
few centimetres lower than the clip's, and a foot that skims the floor in the reference catches it in
the simulation: it plants with the knee still bent, the body crouches onto it, the next swing foot
catches too, and within 1.5-5 s the root assist is holding the body up (``docs/physics.md``, "Edited
motions"). This pre-pass lifts every swing of the *targets* -- never the reference the figures are
measured against -- by extra knee and hip flexion, a half-sine over the swing (zero at lift-off and at
the strike, so the landing posture is the clip's).

A foot swings while its lowest point is more than :attr:`SwingClearance.height_m` above the clip's floor
(:func:`~simglove.sim.reference.floor_drift`) for at least :attr:`SwingClearance.min_swing_s`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.body.retarget import foot_lowest_z
from simglove.canonical import JOINT_NAMES, SIDES
from simglove.errors import ValidationError

F = NDArray[np.float64]


@dataclass(frozen=True)
class SwingClearance:
    """Extra flexion of the swing leg's targets (peak of a half-sine over each swing).

    Attributes:
        knee_deg, hip_deg: peak extra knee / hip flexion, degrees.
        height_m: a reference foot whose lowest point is higher than this above the clip floor swings.
        min_swing_s: shorter swings (a heel-toe flicker) are left alone.
    """

    knee_deg: float = 20.0
    hip_deg: float = 20.0
    height_m: float = 0.002
    min_swing_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("knee_deg", "hip_deg", "height_m", "min_swing_s"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValidationError(f"swing clearance {name} must be finite and >= 0, got {v}")


def swing_offsets(humanoid: Humanoid, qpos: F, fps: float, floor: F,
                  cfg: SwingClearance | None = None) -> F:
    """``(T, 28)`` hinge target offsets (rad, canonical order) lifting each swing of ``qpos``.

    ``floor``: ``(T,)`` the clip's floor height (m), as :func:`~simglove.sim.reference.floor_drift`.
    """
    cfg = cfg or SwingClearance()
    T = qpos.shape[0]
    out = np.zeros((T, len(JOINT_NAMES)))
    if cfg.knee_deg == 0 and cfg.hip_deg == 0:
        return out
    z = foot_lowest_z(humanoid, qpos) - floor[:, None]
    n_min = max(1, int(np.ceil(cfg.min_swing_s * fps)))
    for k, s in enumerate(SIDES):
        sw = np.concatenate([[False], z[:, k] > cfg.height_m, [False]])
        edges = np.flatnonzero(np.diff(sw.astype(np.int8)))
        for a, b in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
            n = b - a
            if n < n_min:
                continue
            bump = np.sin(np.pi * (np.arange(n) + 0.5) / n)
            out[a:b, JOINT_NAMES.index(f"{s}_knee")] += np.radians(cfg.knee_deg) * bump
            out[a:b, JOINT_NAMES.index(f"{s}_hip_flex")] += np.radians(cfg.hip_deg) * bump
    return out
