"""Metrics of a played-back motion, with the same definitions for kinematic and physical playback.

Keys carry their SI unit. Foot figures are computed on the corners of the foot geometry (rearfoot and toe
boxes), resampled to :data:`METRIC_RATE_HZ` so clips at different frame rates compare:

* contact: a foot is in contact when its lowest point is within :data:`CONTACT_HEIGHT_M` of the floor;
  a corner is in contact under the same rule.
* ``foot_skate_mm_per_frame``: mean horizontal displacement, between adjacent 60 Hz frames, of the corners
  in contact in both frames, averaged over in-contact feet and frames. A heel or toe rocking in place does
  not count; a sliding foot does.
* ``skate_ratio``: share of frames in which a foot in contact moves faster than :data:`SKATE_SPEED_M_S`.
* ``penetration_max_mm``: deepest point of any foot below the floor.
* ``float_mean_mm``: over frames in which a foot is in the contact band, the mean height of the lowest foot
  point above :data:`TOUCH_HEIGHT_M` (a support foot hovering instead of touching).
* flight: frames in which no foot point is within :data:`FLIGHT_HEIGHT_M` of the floor; contiguous runs
  are flight phases.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError

F = NDArray[np.float64]

CONTACT_HEIGHT_M = 0.02
TOUCH_HEIGHT_M = 0.005
FLIGHT_HEIGHT_M = 0.01
SKATE_SPEED_M_S = 0.25
METRIC_RATE_HZ = 60.0


def resample(x: F, fps: float, rate: float = METRIC_RATE_HZ) -> F:
    """Linear resampling of ``(T, ...)`` samples at ``fps`` to ``rate`` Hz over the same time span."""
    T = x.shape[0]
    if T < 2:
        return x.copy()
    t_src = np.arange(T) / fps
    t_dst = np.arange(int(np.floor(t_src[-1] * rate + 1e-9)) + 1) / rate
    flat = x.reshape(T, -1)
    idx = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, T - 2)
    w = ((t_dst - t_src[idx]) * fps)[:, None]
    out = flat[idx] * (1.0 - w) + flat[idx + 1] * w
    return out.reshape((t_dst.shape[0], *x.shape[1:]))


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Half-open index runs ``[start, stop)`` where ``mask`` is true."""
    m = np.concatenate([[False], mask, [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def foot_metrics(feet: F, fps: float) -> dict[str, Any]:
    """Foot contact figures from ``feet (T, n_feet, K, 3)`` points (m) sampled at ``fps`` Hz."""
    if feet.ndim != 4 or feet.shape[-1] != 3 or feet.shape[0] == 0:
        raise ValidationError(f"feet must be (T, n_feet, K, 3), got {feet.shape}")
    if not np.all(np.isfinite(feet)):
        raise ValidationError("feet hold NaN/inf")
    f = resample(feet, fps)
    z = f[..., 2]
    low = z.min(axis=-1)  # (T, n_feet)
    contact = low < CONTACT_HEIGHT_M
    out: dict[str, Any] = {
        "penetration_max_mm": float(max(0.0, -z.min()) * 1000.0),
        "contact_share": [float(c) for c in contact.mean(axis=0)],
    }
    if f.shape[0] >= 2:
        pc = z < CONTACT_HEIGHT_M
        both = pc[1:] & pc[:-1]
        disp = np.linalg.norm(f[1:, ..., :2] - f[:-1, ..., :2], axis=-1)
        n = both.sum(-1)
        foot_disp = np.where(n > 0, (disp * both).sum(-1) / np.maximum(n, 1), np.nan)
        in_contact = n > 0
        out["foot_skate_mm_per_frame"] = (
            float(np.nanmean(foot_disp[in_contact]) * 1000.0) if in_contact.any() else 0.0
        )
        fast = in_contact & (np.nan_to_num(foot_disp) * METRIC_RATE_HZ > SKATE_SPEED_M_S)
        out["skate_ratio"] = float(fast.any(axis=1).mean())
    else:
        out["foot_skate_mm_per_frame"] = 0.0
        out["skate_ratio"] = 0.0
    lowest = low.min(axis=1)
    band = contact.any(axis=1)
    out["float_mean_mm"] = (
        float(np.mean(np.maximum(lowest[band] - TOUCH_HEIGHT_M, 0.0)) * 1000.0) if band.any() else 0.0
    )
    flight = lowest > FLIGHT_HEIGHT_M
    phases = [(a, b) for a, b in _runs(flight)]
    durs = np.array([(b - a) / METRIC_RATE_HZ for a, b in phases])
    out["flight_phases"] = len(phases)
    out["flight_time_mean_ms"] = float(durs.mean() * 1000.0) if len(durs) else 0.0
    out["flight_time_max_ms"] = float(durs.max() * 1000.0) if len(durs) else 0.0
    out["flight_share"] = float(flight.mean())
    return out


def jitter(qpos_hinges: F, fps: float) -> float:
    """Mean absolute joint acceleration (rad/s²) of ``(T, n)`` hinge angles, at 60 Hz."""
    q = resample(qpos_hinges, fps)
    if q.shape[0] < 3:
        return 0.0
    acc = (q[2:] - 2 * q[1:-1] + q[:-2]) * METRIC_RATE_HZ**2
    return float(np.mean(np.abs(acc)))


def playback_metrics(rec: Any, hinge_qpos: NDArray[np.int64]) -> dict[str, Any]:
    """All figures of a :class:`~simglove.sim.record.Recording`."""
    out = foot_metrics(rec.feet, rec.fps)
    out["jitter_rad_per_s2"] = jitter(rec.qpos[:, hinge_qpos], rec.fps)
    out["duration_s"] = float((rec.n_frames - 1) / rec.fps)
    out["mode"] = rec.mode
    return out
