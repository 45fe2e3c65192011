"""Shared BVH helpers: length units, standing-height unit inference, Euler <-> quaternion.

Euler angles follow BVH: a joint's rotation channels compose as intrinsic rotations in file order,
``R = R_c1 R_c2 R_c3``. Since ``C = Y_UP_TO_Z_UP`` is a signed axis permutation, the Z-up rotation
``C R C^T`` is the same sequence about the mapped axes ``C e_a = s e_b`` with angles times ``s``
(:func:`zup_axes`), which is how both directions stay exact and vectorised.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError, unknown_choice
from simglove.motion.rotations import Y_UP_TO_Z_UP, to_rotation

#: Metres per file unit of the length units a BVH file may use ("cmu": CMU's 1/0.45 inch).
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254,
                                  "cmu": 0.0254 / 0.45}
#: Height (m) a rest pose is assumed to have when the unit is inferred.
STANDING_HEIGHT_M = 1.7
#: Unit assumed when the rest pose has no height to infer from.
FALLBACK_UNIT = "cm"
#: Largest accepted magnitude of a file value (file units or degrees).
MAX_ABS_VALUE = 1e7
#: Accepted ``Frame Time`` range, seconds.
MIN_FRAME_TIME = 1e-6
MAX_FRAME_TIME = 1.0

_AXES = "XYZ"


def _signed_permutation(c: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    target = np.argmax(np.abs(c), axis=0)
    sign = c[target, np.arange(3)]
    if sorted(target.tolist()) != [0, 1, 2] or not np.allclose(np.abs(sign), 1.0):
        raise RuntimeError("Y_UP_TO_Z_UP must be a signed axis permutation")
    return target, sign


_TARGET, _SIGN = _signed_permutation(Y_UP_TO_Z_UP)


def zup_axes(seq: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Z-up axis indices ``(k,)`` and angle signs ``(k,)`` for BVH rotation axes ``seq`` ('ZYX')."""
    idx = [_AXES.index(a) for a in seq]
    return _TARGET[idx], _SIGN[idx]


def euler_to_quat(angles: NDArray[np.float64], axes: NDArray[np.int64]) -> NDArray[np.float64]:
    """wxyz ``(..., 4)`` of intrinsic rotations by ``angles (..., k)`` rad about ``axes (k,)``.

    ``q = q_1 q_2 ... q_k`` with ``q_i = (cos(a_i/2), sin(a_i/2) e_{axes[i]})``, multiplied out
    one elementary factor at a time on component arrays (no 4-vector temporaries).
    """
    half = 0.5 * np.asarray(angles, dtype=np.float64)
    c, s = np.cos(half), np.sin(half)
    zero = np.zeros(half.shape[:-1])
    w = c[..., 0]
    v = [zero, zero, zero]
    v[int(axes[0])] = s[..., 0]
    for i in range(1, half.shape[-1]):
        a = int(axes[i])
        b, d = (a + 1) % 3, (a + 2) % 3
        ci, si = c[..., i], s[..., i]
        nv = [zero, zero, zero]
        # (w, v)(ci, si e_a) = (w ci - si v_a, ci v + si w e_a + si v x e_a)
        nv[a] = ci * v[a] + si * w
        nv[b] = ci * v[b] + si * v[d]
        nv[d] = ci * v[d] - si * v[b]
        w = ci * w - si * v[a]
        v = nv
    return np.stack([w, *v], axis=-1)


def quat_to_euler(quat: NDArray[np.float64], axes: NDArray[np.int64]) -> NDArray[np.float64]:
    """Principal intrinsic angles ``(N, 3)`` rad about ``axes`` of wxyz ``quat (N, 4)``.

    First and last angle in [-pi, pi], middle in [-pi/2, pi/2] (scipy's convention).
    """
    seq = "".join(_AXES[a] for a in axes)
    with warnings.catch_warnings():  # gimbal lock: scipy still returns a valid solution
        warnings.simplefilter("ignore", UserWarning)
        return to_rotation(quat).as_euler(seq.upper())


def resolve_unit(unit: float | str) -> tuple[float, str]:
    """``(metres per unit, name)`` from a unit name or a positive number of metres per unit."""
    if isinstance(unit, str):
        key = unit.strip().lower()
        if key not in LENGTH_UNITS:
            try:  # a number given as text (the command line): metres per unit
                unit = float(key)
            except ValueError:
                raise ValidationError(unknown_choice("length unit", unit, LENGTH_UNITS)) from None
        else:
            return LENGTH_UNITS[key], key
    if isinstance(unit, bool) or not isinstance(unit, (int, float, np.floating, np.integer)):
        raise ValidationError(f"length unit must be a name or metres per unit, got {unit!r}")
    u = float(unit)
    if not math.isfinite(u) or u <= 0.0:
        raise ValidationError(f"length unit must be a positive number of metres, got {unit!r}")
    for name, v in LENGTH_UNITS.items():
        if math.isclose(u, v, rel_tol=1e-12):
            return v, name
    return u, "custom"


def rest_height(offsets: NDArray[np.float64], parents: NDArray[np.int64],
                end_parents: NDArray[np.int64], end_offsets: NDArray[np.float64],
                up: int = 1) -> float:
    """Rest-pose height along axis ``up``: highest minus lowest joint or End Site (input units)."""
    pos = np.zeros_like(offsets)
    for j in range(1, len(parents)):
        pos[j] = pos[parents[j]] + offsets[j]
    pts = np.concatenate([pos, pos[end_parents] + end_offsets]) if len(end_parents) else pos
    return float(np.ptp(pts[:, up]))


def infer_unit(offsets: NDArray[np.float64], parents: NDArray[np.int64],
               end_parents: NDArray[np.int64], end_offsets: NDArray[np.float64],
               given: tuple[float, str] | None) -> tuple[float, str, float]:
    """``(metres per unit, unit name, rest height in file units)`` for file-unit Y-up offsets.

    With ``given`` that unit is used; otherwise the candidate of :data:`LENGTH_UNITS` whose
    standing height is closest in log ratio to :data:`STANDING_HEIGHT_M`.
    """
    h = rest_height(offsets, parents, end_parents, end_offsets, up=1)
    if given is not None:
        return given[0], given[1], h
    if not (h > 0.0 and math.isfinite(h)):
        return LENGTH_UNITS[FALLBACK_UNIT], FALLBACK_UNIT, h
    name = min(LENGTH_UNITS, key=lambda n: abs(math.log(h * LENGTH_UNITS[n] / STANDING_HEIGHT_M)))
    return LENGTH_UNITS[name], name, h
