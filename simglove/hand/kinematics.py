"""Closed-form finger kinematics and a batched inverse for the planner.

A walking finger (hand.xml) is MCP abduction ``a`` about the palm's z, then MCP flexion ``phi``,
PIP flexion ``theta`` and DIP ``= k * theta`` about the (abducted) y axis. With the segment pitch
angles ``phi``, ``phi + theta``, ``phi + (1 + k) theta`` the fingertip-sphere centre in the palm
frame is ``mcp + Rz(s a) [X, 0, Z]`` with ``X = sum L_i cos``, ``Z = -sum L_i sin``.

:func:`finger_ik` solves all samples of a trajectory at once (Levenberg-Marquardt on ``(N, 3)``
joint vectors), with a per-sample pull of the abduction toward a preferred value: abduction barely
moves a bent finger's tip, so without it the problem is ill-conditioned.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from simglove.hand.model import FingerGeometry

FloatArray = NDArray[np.float64]


def finger_fk(geom: FingerGeometry, q: FloatArray) -> FloatArray:
    """Fingertip-sphere centres ``(N, 3)`` in the palm frame for joint rows ``q (N, 3)`` = (a, phi, theta)."""
    return _fk_and_jac(geom, q)[0]


def _fk_and_jac(geom: FingerGeometry, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    a, phi, th = q[:, 0], q[:, 1], q[:, 2]
    L1, L2, L3 = geom.lengths
    k1 = 1.0 + geom.dip_ratio
    a1, a2, a3 = phi, phi + th, phi + k1 * th
    c1, c2, c3 = np.cos(a1), np.cos(a2), np.cos(a3)
    s1, s2, s3 = np.sin(a1), np.sin(a2), np.sin(a3)
    X = L1 * c1 + L2 * c2 + L3 * c3
    Z = -(L1 * s1 + L2 * s2 + L3 * s3)
    dX_dth = -(L2 * s2 + k1 * L3 * s3)
    dZ_dth = -(L2 * c2 + k1 * L3 * c3)
    sg = geom.abd_sign
    ca, sa = np.cos(sg * a), np.sin(sg * a)
    p = np.stack([X * ca, X * sa, Z], axis=1) + geom.mcp
    J = np.empty((q.shape[0], 3, 3))
    J[:, 0, 0] = -X * sg * sa
    J[:, 1, 0] = X * sg * ca
    J[:, 2, 0] = 0.0
    J[:, 0, 1] = Z * ca  # dX/dphi = Z
    J[:, 1, 1] = Z * sa
    J[:, 2, 1] = -X  # dZ/dphi = -X
    J[:, 0, 2] = dX_dth * ca
    J[:, 1, 2] = dX_dth * sa
    J[:, 2, 2] = dZ_dth
    return p, J


def distal_pitch(geom: FingerGeometry, q: FloatArray) -> FloatArray:
    """Pitch of the distal phalanx relative to the palm, radians: ``phi + (1 + k) theta``."""
    return q[:, 1] + (1.0 + geom.dip_ratio) * q[:, 2]


def finger_ik(
    geom: FingerGeometry,
    target: FloatArray,
    abd_pref: FloatArray,
    abd_weight: FloatArray,
    q0: FloatArray,
    *,
    iterations: int = 20,
) -> tuple[FloatArray, FloatArray]:
    """Joint rows ``(N, 3)`` placing the fingertip centre at ``target (N, 3)`` (palm frame).

    Minimises ``|fk(q) - target|^2 + w^2 (a - abd_pref)^2`` inside the joint limits.

    Args:
        geom: the finger.
        target: ``(N, 3)`` desired fingertip-sphere centres, palm frame, metres.
        abd_pref: ``(N,)`` preferred abduction, radians.
        abd_weight: ``(N,)`` weight ``w``, metres per radian (0.003: nearly free, 0.05: held).
        q0: ``(3,)`` or ``(N, 3)`` starting joints.
        iterations: LM iterations (3x3 per sample; 20 from a rough start, a few from a close one).

    Returns:
        ``(q, err)``: joints ``(N, 3)`` and the remaining tip error ``(N,)``, metres.
    """
    n = target.shape[0]
    q = np.array(np.broadcast_to(q0, (n, 3)), dtype=np.float64)
    if np.ndim(q0) == 1:
        q[:, 0] = abd_pref
    lo = np.array([geom.abd_range[0], geom.mcp_range[0], geom.pip_range[0]])
    hi = np.array([geom.abd_range[1], geom.mcp_range[1], geom.pip_range[1]])
    w2 = np.asarray(abd_weight, dtype=np.float64) ** 2
    lam = 1e-7
    eye = np.eye(3)
    for _ in range(iterations):
        p, J = _fk_and_jac(geom, q)
        r = target - p
        Jt = np.transpose(J, (0, 2, 1))
        A = Jt @ J + lam * eye
        A[:, 0, 0] += w2
        g = (Jt @ r[:, :, None])[:, :, 0]
        g[:, 0] -= w2 * (q[:, 0] - abd_pref)
        dq = _solve3(A, g)
        # Limit each step to ~0.3 rad so far-off starts do not jump to the other elbow branch.
        scale = np.minimum(1.0, 0.3 / np.maximum(np.abs(dq).max(axis=1), 1e-12))
        q = np.clip(q + dq * scale[:, None], lo, hi)
    err = np.linalg.norm(target - _fk_and_jac(geom, q)[0], axis=1)
    return q, err


def _solve3(A: FloatArray, b: FloatArray) -> FloatArray:
    """Batched ``A x = b`` for ``(N, 3, 3)`` matrices by Cramer's rule (much faster than LAPACK
    calls for tiny systems; ``A`` is symmetric positive definite here, so well defined)."""
    a00, a01, a02 = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2]
    a10, a11, a12 = A[:, 1, 0], A[:, 1, 1], A[:, 1, 2]
    a20, a21, a22 = A[:, 2, 0], A[:, 2, 1], A[:, 2, 2]
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / det
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    x0 = (b0 * c00 + b1 * (a02 * a21 - a01 * a22) + b2 * (a01 * a12 - a02 * a11)) * inv
    x1 = (b0 * c01 + b1 * (a00 * a22 - a02 * a20) + b2 * (a02 * a10 - a00 * a12)) * inv
    x2 = (b0 * c02 + b1 * (a01 * a20 - a00 * a21) + b2 * (a00 * a11 - a01 * a10)) * inv
    return np.stack([x0, x1, x2], axis=1)
