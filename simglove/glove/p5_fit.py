"""Least-squares rigid pose fit of measured LED points to the glove's reference LEDs.

``P_i ~ p + R(q) Q_i`` is solved with Horn's quaternion form of the Kabsch fit: the wrist quaternion
is the top eigenvector of a symmetric 4x4 matrix built from the cross-covariance of the centred
points. :func:`fit_pose` is batched numpy (``eigh``); :func:`fit_pose_one` is the same fit for one
frame in plain Python (Newton on the characteristic quartic, Theobald's QCP), about 5x faster for a
single frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from simglove.motion.rotations import quat_rotate


def _horn_matrix(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """Horn's symmetric ``(..., 4, 4)`` matrix from the ``(..., 3, 3)`` cross-covariance
    ``S[a, b] = sum_i Qc_i[a] Pc_i[b]``; its top eigenvector is the wxyz rotation Q -> P."""
    xx, xy, xz = S[..., 0, 0], S[..., 0, 1], S[..., 0, 2]
    yx, yy, yz = S[..., 1, 0], S[..., 1, 1], S[..., 1, 2]
    zx, zy, zz = S[..., 2, 0], S[..., 2, 1], S[..., 2, 2]
    rows = [
        [xx + yy + zz, yz - zy, zx - xz, xy - yx],
        [yz - zy, xx - yy - zz, xy + yx, zx + xz],
        [zx - xz, xy + yx, -xx + yy - zz, yz + zy],
        [xy - yx, zx + xz, yz + zy, -xx - yy + zz],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def fit_pose(
    P: NDArray[np.float64], Q: NDArray[np.float64], w: NDArray[np.float64] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least-squares rigid fit ``P_i ~ p + R(q) Q_i``, batched.

    Args:
        P: ``(..., K, 3)`` measured points, metres.
        Q: ``(..., K, 3)`` reference points, metres.
        w: ``(..., K)`` weights (1 = use, 0 = ignore); at least 3 non-zero per fit.

    Returns:
        ``p (..., 3)`` metres and ``q (..., 4)`` unit wxyz with ``w >= 0``.
    """
    if w is None:
        w = np.ones(P.shape[:-1])
    ws = w.sum(axis=-1, keepdims=True)
    Pm = (w[..., None] * P).sum(axis=-2) / ws
    Qm = (w[..., None] * Q).sum(axis=-2) / ws
    Pc = (P - Pm[..., None, :]) * w[..., None]
    Qc = Q - Qm[..., None, :]
    S = np.einsum("...ka,...kb->...ab", Qc, Pc)
    _, vecs = np.linalg.eigh(_horn_matrix(S))
    q = vecs[..., :, -1]
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    p = Pm - quat_rotate(q, Qm)
    return p, q


def quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 3, 3)`` rotation matrices of unit wxyz ``q (..., 4)`` (plain numpy, no scipy)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    m = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def _det3(a: float, b: float, c: float, d: float, e: float, f: float, g: float, h: float,
          i: float) -> float:
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def fit_pose_one(
    P: Sequence[Sequence[float]], Q: Sequence[Sequence[float]]
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]] | None:
    """Scalar :func:`fit_pose` for one frame (pure Python, no numpy overhead).

    The top eigenvalue of Horn's matrix comes from Newton's method on its characteristic quartic
    (Theobald's QCP), the eigenvector from the adjugate of ``N - lambda I``. Returns ``None`` when
    the fit is degenerate (collinear points), so the caller can fall back to :func:`fit_pose`.
    """
    n = len(P)
    px = py = pz = qx = qy = qz = 0.0
    for p, q in zip(P, Q, strict=True):
        px += p[0]
        py += p[1]
        pz += p[2]
        qx += q[0]
        qy += q[1]
        qz += q[2]
    px, py, pz, qx, qy, qz = px / n, py / n, pz / n, qx / n, qy / n, qz / n
    xx = xy = xz = yx = yy = yz = zx = zy = zz = e0 = 0.0
    for p, q in zip(P, Q, strict=True):
        a, b, c = p[0] - px, p[1] - py, p[2] - pz
        u, v, w = q[0] - qx, q[1] - qy, q[2] - qz
        e0 += a * a + b * b + c * c + u * u + v * v + w * w
        xx += u * a
        xy += u * b
        xz += u * c
        yx += v * a
        yy += v * b
        yz += v * c
        zx += w * a
        zy += w * b
        zz += w * c
    pm, qm = (px, py, pz), (qx, qy, qz)
    n00, n01, n02, n03 = xx + yy + zz, yz - zy, zx - xz, xy - yx
    n11, n12, n13 = xx - yy - zz, xy + yx, zx + xz
    n22, n23, n33 = -xx + yy - zz, yz + zy, -xx - yy + zz
    c2 = -2.0 * (
        xx * xx + xy * xy + xz * xz + yx * yx + yy * yy + yz * yz + zx * zx + zy * zy + zz * zz
    )
    c1 = -8.0 * _det3(xx, xy, xz, yx, yy, yz, zx, zy, zz)
    c0 = _det4_sym(n00, n01, n02, n03, n11, n12, n13, n22, n23, n33)
    lam = 0.5 * e0
    for _ in range(50):
        lam2 = lam * lam
        dp = 4.0 * lam2 * lam + 2.0 * c2 * lam + c1
        if dp == 0.0:
            break
        step = ((lam2 + c2) * lam2 + c1 * lam + c0) / dp
        lam -= step
        if abs(step) <= 1e-13 * abs(lam):
            break
    m00, m01, m02, m03 = n00 - lam, n01, n02, n03
    m11, m12, m13 = n11 - lam, n12, n13
    m22, m23, m33 = n22 - lam, n23, n33 - lam
    # adj(M) = k v v^T for the rank-3 symmetric M = N - lam I: pick the largest diagonal cofactor,
    # then its row is the eigenvector.
    d0 = _det3(m11, m12, m13, m12, m22, m23, m13, m23, m33)
    d1 = _det3(m00, m02, m03, m02, m22, m23, m03, m23, m33)
    d2 = _det3(m00, m01, m03, m01, m11, m13, m03, m13, m33)
    d3 = _det3(m00, m01, m02, m01, m11, m12, m02, m12, m22)
    ad = (abs(d0), abs(d1), abs(d2), abs(d3))
    best = max(ad)
    if not best > 1e-30:
        return None
    r = ad.index(best)
    if r == 0:
        vec = (d0, -_det3(m01, m12, m13, m02, m22, m23, m03, m23, m33),
               _det3(m01, m11, m13, m02, m12, m23, m03, m13, m33),
               -_det3(m01, m11, m12, m02, m12, m22, m03, m13, m23))
    elif r == 1:
        vec = (-_det3(m01, m02, m03, m12, m22, m23, m13, m23, m33), d1,
               -_det3(m00, m01, m03, m02, m12, m23, m03, m13, m33),
               _det3(m00, m01, m02, m02, m12, m22, m03, m13, m23))
    elif r == 2:
        vec = (_det3(m01, m02, m03, m11, m12, m13, m13, m23, m33),
               -_det3(m00, m02, m03, m01, m12, m13, m03, m23, m33), d2,
               -_det3(m00, m01, m02, m01, m11, m12, m03, m13, m23))
    else:
        vec = (-_det3(m01, m02, m03, m11, m12, m13, m12, m22, m23),
               _det3(m00, m02, m03, m01, m12, m13, m02, m22, m23),
               -_det3(m00, m01, m03, m01, m11, m13, m02, m12, m23), d3)
    norm = math.sqrt(sum(v * v for v in vec))
    w, x, y, z = (v / norm for v in vec)
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    # p = pm - R(q) qm
    tx, ty, tz = 2.0 * (y * qm[2] - z * qm[1]), 2.0 * (z * qm[0] - x * qm[2]), 2.0 * (
        x * qm[1] - y * qm[0]
    )
    rq = (
        qm[0] + w * tx + y * tz - z * ty,
        qm[1] + w * ty + z * tx - x * tz,
        qm[2] + w * tz + x * ty - y * tx,
    )
    return (pm[0] - rq[0], pm[1] - rq[1], pm[2] - rq[2]), (w, x, y, z)


def _det4_sym(
    a: float, b: float, c: float, d: float, e: float, f: float, g: float, h: float, i: float,
    j: float,
) -> float:
    """Determinant of the symmetric 4x4 [[a b c d] [b e f g] [c f h i] [d g i j]] (2x2 minors)."""
    s0, s1, s2 = a * e - b * b, a * f - b * c, a * g - b * d
    s3, s4, s5 = b * f - e * c, b * g - e * d, c * g - f * d
    c5, c4, c3 = h * j - i * i, f * j - i * g, f * i - h * g
    c2, c1, c0 = c * j - i * d, c * i - h * d, c * g - f * d
    return s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
