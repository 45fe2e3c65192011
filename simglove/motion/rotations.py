"""Quaternion helpers. simglove stores quaternions ``wxyz`` (MuJoCo's order).

scipy's :class:`~scipy.spatial.transform.Rotation` uses ``xyzw``; the only place the two meet is
:func:`to_rotation` / :func:`from_rotation`, so no other module converts by hand.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]

#: Rotation taking BVH's Y-up frame to simglove's Z-up frame: (x, y, z)_bvh -> (x, -z, y).
#: A proper rotation (+90 degrees about X), so handedness is kept.
Y_UP_TO_Z_UP: FloatArray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def to_rotation(quat_wxyz: ArrayLike) -> Rotation:
    """scipy ``Rotation`` from ``(..., 4)`` wxyz quaternions."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]].reshape(-1, 4))


def from_rotation(rot: Rotation, shape: tuple[int, ...] | None = None) -> FloatArray:
    """``(..., 4)`` wxyz quaternions (w >= 0) from a scipy ``Rotation``."""
    q = rot.as_quat().reshape(-1, 4)[:, [3, 0, 1, 2]]
    q = np.where(q[:, :1] < 0.0, -q, q)
    return q.reshape((*shape, 4)) if shape is not None else q


def quat_mul(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a * b`` of wxyz quaternions, broadcasting over leading axes."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: ArrayLike) -> FloatArray:
    """Conjugate (inverse for unit quaternions) of wxyz quaternions."""
    q = np.array(q, dtype=np.float64)
    q[..., 1:] *= -1.0
    return q


def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors ``v (..., 3)`` by unit wxyz quaternions ``q (..., 4)``."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_mat(q: ArrayLike) -> FloatArray:
    """``(..., 3, 3)`` rotation matrices from unit wxyz quaternions."""
    q = np.asarray(q, dtype=np.float64)
    shape = q.shape[:-1]
    return to_rotation(q).as_matrix().reshape((*shape, 3, 3))


def mat_to_quat(m: ArrayLike) -> FloatArray:
    """wxyz quaternions (w >= 0) from ``(..., 3, 3)`` rotation matrices."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    return from_rotation(Rotation.from_matrix(m.reshape(-1, 3, 3)), shape)


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternions; raises ``ValueError`` on zero-norm input."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("zero-norm quaternion")
    return q / n


def quat_continuous(q: ArrayLike) -> FloatArray:
    """``(T, 4)`` quaternions (wxyz) with signs flipped so consecutive ones lie on one hemisphere
    (a non-negative dot product): the same rotations, safe to interpolate or smooth componentwise."""
    out = np.array(q, dtype=np.float64)
    if out.shape[0] > 1:
        out[1:] *= np.cumprod(np.where(np.sum(out[1:] * out[:-1], axis=1) < 0.0, -1.0, 1.0))[:, None]
    return out


def quat_sub(qa: ArrayLike, qb: ArrayLike) -> FloatArray:
    """``(..., 3)`` rotation vectors (axis · angle, rad) ``r`` with ``qb · exp(r) = qa``: the rotation
    from ``qb`` to ``qa`` in ``qb``'s frame, the shorter way (angle <= π). MuJoCo's ``mju_subQuat``
    (and so ``mj_differentiatePos`` for a free or ball joint), broadcasting over leading axes."""
    dq = quat_mul(quat_conj(qb), qa)
    v = dq[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, dq[..., 0])
    angle = np.where(angle > np.pi, angle - 2.0 * np.pi, angle)
    scale = np.where(s > 1e-14, angle / np.where(s > 1e-14, s, 1.0), 2.0)  # 2·v for a tiny rotation
    return v * scale[..., None]


def axis_angle_quat(axis: ArrayLike, angle: ArrayLike) -> FloatArray:
    """wxyz quaternions of rotations by ``angle`` (rad) about unit ``axis`` (broadcasting)."""
    axis = np.asarray(axis, dtype=np.float64)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_slerp(q0: ArrayLike, q1: ArrayLike, s: ArrayLike) -> FloatArray:
    """Spherical interpolation between wxyz quaternions, ``s`` in [0, 1] (broadcasting)."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-8
    w0 = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / np.where(small, 1.0, sin_t))
    w1 = np.where(small, s, np.sin(s * theta) / np.where(small, 1.0, sin_t))
    return quat_normalize(w0 * q0 + w1 * q1)
