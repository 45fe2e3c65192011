"""Lean in turns: the whole body's lean against the lean a steady turn needs, ``tan θ = v·ω/g``, with the
same definition for kinematic and physical playback (re-exported by :mod:`simglove.metrics`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import GRAVITY
from simglove.errors import ValidationError, check_fps
from simglove.metrics import METRIC_RATE_HZ, check_feet, check_finite, resample

F = NDArray[np.float64]

#: Smoothing window (s) of the lean: about one gait cycle, so the side-to-side sway of each step cancels.
LEAN_WINDOW_S = 1.0
#: A frame is *in a turn* when the heading turns faster than this (rad/s) ...
TURN_RATE_RAD_S = 0.15
#: ... while the body moves faster than this (m/s).
TURN_SPEED_M_S = 0.3


def lean_series(com: F, feet: F, fps: float) -> dict[str, F]:
    """Whole-body lean and the lean a steady turn needs, at :data:`METRIC_RATE_HZ`.

    The lean is the angle from vertical, in the plane across the heading, of the line from the feet's
    mean position to the whole-body centre of mass: its sideways and vertical parts, frame by frame,
    averaged over a triangular window of twice :data:`LEAN_WINDOW_S` (the first and last
    :data:`LEAN_WINDOW_S` are not counted as turns); positive is leaning left. The heading is the
    direction of the COM velocity averaged the same way, the speed ``v`` its averaged magnitude; the
    expected lean is ``atan(v·ω/g)`` with ``ω`` the heading's yaw rate (positive turning left), so
    leaning into a turn agrees in sign.

    Returns:
        ``t (N,)`` s, ``lean``, ``expected`` (rad, ``(N,)``), ``speed`` (m/s), ``yaw_rate`` (rad/s),
        ``turning (N,)`` bool.

    Raises:
        ValidationError: ``fps`` is not a frame rate (:func:`~simglove.errors.check_fps`); ``com`` is
            not ``(T, 3)``, ``feet`` not ``(T, n_feet, K, 3)`` (no frames, feet or corners), they differ
            in ``T``, or hold NaN/inf.
    """
    from scipy.ndimage import uniform_filter1d

    fps = check_fps(fps)
    if np.ndim(com) != 2 or np.shape(com)[1] != 3:
        raise ValidationError(f"com must be (T, 3), got shape {np.shape(com)}")
    check_feet(feet)
    if com.shape[0] != feet.shape[0]:
        raise ValidationError(f"com has {com.shape[0]} frames, feet {feet.shape[0]}; they must match")
    check_finite("com", com)

    c = resample(com, fps)
    f = resample(feet, fps)
    N = c.shape[0]
    n = max(1, round(LEAN_WINDOW_S * METRIC_RATE_HZ))

    def smooth(x: F) -> F:  # a triangular window (a box applied twice): the step sway cancels
        return uniform_filter1d(uniform_filter1d(x, n, axis=0, mode="nearest"), n, axis=0, mode="nearest")

    if N < 3:
        z = np.zeros(N)
        return {"t": np.arange(N) / METRIC_RATE_HZ, "lean": z, "expected": z, "speed": z,
                "yaw_rate": z, "turning": np.zeros(N, dtype=bool)}
    # Smooth what does not shrink on a curve: the velocity's direction (the heading), the speed, and
    # the per-frame offsets across that heading. (Smoothing the positions themselves pulled a curved
    # path toward its centre: a 0.8 m turn's 12.2° read 9.8°, the zigzag's 2.7° 1.8°.)
    v_raw = np.gradient(c[:, :2], 1.0 / METRIC_RATE_HZ, axis=0)
    v = smooth(v_raw)
    speed = smooth(np.linalg.norm(v_raw, axis=1))
    heading = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    yaw_rate = np.gradient(heading, 1.0 / METRIC_RATE_HZ)
    left = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    lateral = smooth(np.sum((c[:, :2] - f[..., :2].mean(axis=(1, 2))) * left, axis=1))
    height = smooth(c[:, 2] - f[..., 2].min(axis=(1, 2)))
    lean = np.arctan2(lateral, np.maximum(height, 1e-3))
    expected = np.arctan(speed * yaw_rate / GRAVITY)
    turning = (np.abs(yaw_rate) > TURN_RATE_RAD_S) & (speed > TURN_SPEED_M_S)
    edge = n  # the smoothing window's ends are not trusted
    turning[:edge] = False
    turning[max(N - edge, 0):] = False
    return {"t": np.arange(N) / METRIC_RATE_HZ, "lean": lean, "expected": expected, "speed": speed,
            "yaw_rate": yaw_rate, "turning": turning}


def lean_metrics(com: F, feet: F, fps: float) -> dict[str, Any]:
    """Lean figures of ``com (T, 3)`` and ``feet (T, n_feet, K, 3)`` (:func:`lean_series`).

    ``lean_in_turn_deg`` and ``lean_expected_deg`` are means over the frames in a turn, signed so that
    leaning into the turn is positive, ``lean_ratio`` their quotient; ``lean_error_rms_deg`` is the RMS
    of lean minus expected there; ``turn_share`` the share of frames in a turn. Without turns the
    figures are ``None`` (nothing to lean into; ``turn_share`` 0). Raises :class:`ValidationError` as
    :func:`lean_series` does.
    """
    s = lean_series(com, feet, fps)
    m = s["turning"]  # at least one frame: lean_series rejects an empty recording
    out: dict[str, Any] = {"turn_share": float(m.mean())}
    if not m.any():
        out.update(lean_in_turn_deg=None, lean_expected_deg=None, lean_ratio=None, lean_error_rms_deg=None)
        return out
    sign = np.sign(s["yaw_rate"][m])
    out["lean_in_turn_deg"] = float(np.degrees(np.mean(s["lean"][m] * sign)))
    out["lean_expected_deg"] = float(np.degrees(np.mean(s["expected"][m] * sign)))
    out["lean_ratio"] = (out["lean_in_turn_deg"] / out["lean_expected_deg"]
                         if abs(out["lean_expected_deg"]) > 1e-9 else None)
    out["lean_error_rms_deg"] = float(np.degrees(np.sqrt(np.mean((s["lean"][m] - s["expected"][m]) ** 2))))
    return out
