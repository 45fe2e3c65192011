"""Metrics of a played-back motion, with the same definitions for kinematic and physical playback.

Keys carry their SI unit. Foot figures are computed on the corners of the foot geometry (rearfoot and toe
boxes), resampled to :data:`METRIC_RATE_HZ` so clips at different frame rates compare:

* contact: a foot is in contact when its lowest point is within :data:`CONTACT_HEIGHT_M` of the floor;
  a corner is in contact under the same rule.
* ``foot_skate_mm_per_frame``: mean horizontal displacement, between adjacent 60 Hz frames, of the corners
  in contact in both frames, averaged over in-contact feet and frames. A heel or toe rocking in place does
  not count; a sliding foot does.
* ``skate_ratio``: share of the frames with a foot in contact in which one moves faster than
  :data:`SKATE_SPEED_M_S`.
* ``penetration_max_mm``: deepest point of any foot below the floor.
* ``float_mean_mm``: over frames in which a foot is in the contact band, the mean height of the lowest foot
  point above :data:`TOUCH_HEIGHT_M` (a support foot hovering instead of touching).
* flight: frames in which no foot point is within :data:`FLIGHT_HEIGHT_M` of the floor; contiguous runs
  are flight phases (``flight_time_*_ms`` per phase: one per hop or run step).
* ``foot_skate_touch_mm_per_frame`` / ``skate_ratio_touch``: the same skate figures for corners within
  :data:`TOUCH_HEIGHT_M` (touching, not merely near the floor): a swing foot skimming the 2 cm band at
  walking speed counts in the 2 cm figures but not here.

Beyond the feet (same definitions for kinematic and physical playback):

* lean (:func:`simglove.lean.lean_metrics`, in its own module): the whole body's lean in turns,
  against the lean a steady turn needs, ``tan θ = v·ω/g``.
* tracking (:func:`tracking_metrics`): joint RMS (deg), root-relative MPJPE (mm) against a reference.
* assist, falls, real-time factor (:func:`physical_metrics`), and the reference's inverse-dynamics root
  residual (:func:`reference_metrics`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import GRAVITY
from simglove.errors import ValidationError, check_fps, is_number

F = NDArray[np.float64]

CONTACT_HEIGHT_M = 0.02
TOUCH_HEIGHT_M = 0.005
FLIGHT_HEIGHT_M = 0.01
SKATE_SPEED_M_S = 0.25
METRIC_RATE_HZ = 60.0


def fmt(value: float | None, spec: str = ".2f") -> str:
    """``value`` formatted with ``spec``, or "–" for a figure that does not apply (``None``)."""
    return "–" if value is None else format(value, spec)


def check_positive(name: str, value: float, unit: str) -> None:
    """Raise :class:`ValidationError` unless ``value`` (the argument ``name``, in ``unit``) is a positive
    finite number (a Python or numpy real; ``bool`` is not a number here)."""
    if not is_number(value) or value <= 0:
        raise ValidationError(f"{name} must be a positive finite number ({unit}), got {value!r}")


def _first_bad_frame(a: F) -> int:
    """Index of the first frame (along axis 0) of ``a`` holding NaN/inf (only called once one does)."""
    return int(np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1))[0])


def check_finite(name: str, a: F) -> None:
    """Raise :class:`ValidationError` naming ``name`` and the first bad frame if ``a`` holds NaN/inf."""
    if not np.isfinite(a).all():
        raise ValidationError(f"{name} holds NaN/inf (first at frame {_first_bad_frame(a)}); "
                              f"{name} must be finite")


def check_feet(feet: F, name: str = "feet") -> None:
    """``feet`` must be a finite ``(T, n_feet, K, 3)`` array with a frame, a foot and a corner."""
    shape = np.shape(feet)
    if len(shape) != 4 or shape[-1] != 3:
        raise ValidationError(f"{name} must be (T, n_feet, K, 3), got shape {shape}")
    for n, what in zip(shape[:3], ("frames", "feet", "corners"), strict=True):
        if n == 0:
            raise ValidationError(f"{name} has no {what}: shape {shape}; (T, n_feet, K, 3) needs T, n_feet "
                                  "and K >= 1")
    check_finite(name, feet)


def resample(x: F, fps: float, rate: float = METRIC_RATE_HZ) -> F:
    """Linear resampling of ``(T, ...)`` samples at ``fps`` to ``rate`` Hz over the same time span.

    Raises:
        ValidationError: ``fps`` or ``rate`` is not a frame rate (:func:`simglove.errors.check_fps`), or
            ``x`` is a scalar.
    """
    fps = check_fps(fps)  # the library's frame-rate rule (FPS_RANGE): 0, NaN or inf has no frame times
    rate = check_fps(rate, "rate")
    if np.ndim(x) == 0:
        raise ValidationError(f"x must be an array of (T, ...) samples, got a scalar {x!r}")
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


def runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Half-open index runs ``[start, stop)`` where the 1-D ``mask`` is true."""
    if np.ndim(mask) != 1:
        raise ValidationError(f"mask must be 1-D, got shape {np.shape(mask)}")
    m = np.concatenate([[False], mask, [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _skate(f: F, band: float) -> tuple[float | None, float | None]:
    """Skate (mm per 60 Hz frame) and skate ratio (the share of frame pairs with a foot in contact in
    which one skates) of resampled feet ``f (T, n_feet, K, 3)`` for corners within ``band`` m of the
    floor in both frames of a pair; ``None`` for both where no foot is in contact (nothing to skate)."""
    if f.shape[0] < 2:
        return None, None
    per_foot = _skate_per_frame(f, band)
    in_contact = ~np.isnan(per_foot)
    if not in_contact.any():
        return None, None
    fast = in_contact & (np.nan_to_num(per_foot) * METRIC_RATE_HZ > SKATE_SPEED_M_S)
    touching = in_contact.any(axis=1)
    return float(np.nanmean(per_foot) * 1000.0), float(fast.any(axis=1)[touching].mean())


def _skate_per_frame(f: F, band: float) -> F:
    """``(T-1, n_feet)`` mean horizontal displacement (m) of each foot's corners within ``band`` in both
    frames of each adjacent pair; NaN where a foot has none."""
    pc = f[..., 2] < band
    both = pc[1:] & pc[:-1]
    disp = np.linalg.norm(f[1:, ..., :2] - f[:-1, ..., :2], axis=-1)
    n = both.sum(-1)
    return np.where(n > 0, (disp * both).sum(-1) / np.maximum(n, 1), np.nan)


def foot_series(feet: F, fps: float) -> dict[str, F]:
    """Per-foot time series for plots, at :data:`METRIC_RATE_HZ`: ``t (N,)`` s, ``height (N, n_feet)``
    lowest point (m), ``skate (N-1, n_feet)`` in-contact displacement (mm/frame, NaN out of contact).
    Raises :class:`ValidationError` as :func:`foot_metrics` does."""
    fps = check_fps(fps)
    check_feet(feet)
    f = resample(feet, fps)
    return {"t": np.arange(f.shape[0]) / METRIC_RATE_HZ, "height": f[..., 2].min(axis=-1),
            "skate": _skate_per_frame(f, CONTACT_HEIGHT_M) * 1000.0}


def foot_metrics(feet: F, fps: float) -> dict[str, Any]:
    """Foot contact figures from ``feet (T, n_feet, K, 3)`` points (m) sampled at ``fps`` Hz.

    Penetration, contact, float and flight are taken on the frames as sampled (resampling first would
    invent a flight where one foot lifts as the other lands between two frames, and miss a one-frame
    dip); skate is a displacement per 60 Hz frame, so it is resampled. Figures that do not apply are
    ``None``: skate without a foot in contact, float without a frame in the contact band, flight times
    without a flight.

    Raises:
        ValidationError: ``feet`` is not ``(T, n_feet, K, 3)``, has no frames, feet or corners, or holds
            NaN/inf; ``fps`` is not a frame rate (:func:`~simglove.errors.check_fps`).
    """
    fps = check_fps(fps)
    check_feet(feet)
    z = feet[..., 2]
    low = z.min(axis=-1)  # (T, n_feet), the frames as sampled
    contact = low < CONTACT_HEIGHT_M
    out: dict[str, Any] = {
        "penetration_max_mm": float(max(0.0, -z.min()) * 1000.0),
        "contact_share": [float(c) for c in contact.mean(axis=0)],
    }
    f = resample(feet, fps)
    for band, suffix in ((CONTACT_HEIGHT_M, ""), (TOUCH_HEIGHT_M, "_touch")):
        skate, ratio = _skate(f, band)
        out[f"foot_skate{suffix}_mm_per_frame"] = skate
        out[f"skate_ratio{suffix}"] = ratio
    lowest = low.min(axis=1)
    band = contact.any(axis=1)
    out["float_mean_mm"] = (
        float(np.mean(np.maximum(lowest[band] - TOUCH_HEIGHT_M, 0.0)) * 1000.0) if band.any() else None
    )
    flight = lowest > FLIGHT_HEIGHT_M
    phases = [(a, b) for a, b in runs(flight)]
    durs = np.array([(b - a) / fps for a, b in phases])
    out["flight_phases"] = len(phases)
    out["flight_time_mean_ms"] = float(durs.mean() * 1000.0) if len(durs) else None
    out["flight_time_max_ms"] = float(durs.max() * 1000.0) if len(durs) else None
    out["flight_time_min_ms"] = float(durs.min() * 1000.0) if len(durs) else None
    out["flight_share"] = float(flight.mean())
    return out


def jitter(qpos_hinges: F, fps: float) -> float | None:
    """Mean absolute joint acceleration (rad/s²) of ``(T, n)`` hinge angles, at 60 Hz (``None`` under
    three 60 Hz frames: a clip of 1 or 2 frames, or shorter than 1/30 s).

    Raises:
        ValidationError: ``qpos_hinges`` is not ``(T, n)`` with ``T, n >= 1`` or holds NaN/inf; ``fps``
            is not a frame rate (:func:`~simglove.errors.check_fps`).
    """
    fps = check_fps(fps)
    shape = np.shape(qpos_hinges)
    if len(shape) != 2:
        raise ValidationError(f"qpos_hinges must be (T, n) hinge angles, got shape {shape}")
    if shape[0] == 0:
        raise ValidationError(f"qpos_hinges has no frames: shape {shape}; jitter needs T >= 1")
    if shape[1] == 0:
        raise ValidationError(f"qpos_hinges has no hinges: shape {shape}; jitter needs n >= 1")
    check_finite("qpos_hinges", qpos_hinges)
    q = resample(qpos_hinges, fps)
    if q.shape[0] < 3:
        return None
    acc = (q[2:] - 2 * q[1:-1] + q[:-2]) * METRIC_RATE_HZ**2
    return float(np.mean(np.abs(acc)))


def playback_metrics(rec: Any, hinge_qpos: NDArray[np.int64]) -> dict[str, Any]:
    """All figures of a :class:`~simglove.sim.record.Recording`."""
    out = foot_metrics(rec.feet, rec.fps)
    out["jitter_rad_per_s2"] = jitter(rec.qpos[:, hinge_qpos], rec.fps)
    out["duration_s"] = float((rec.n_frames - 1) / rec.fps)
    out["mode"] = rec.mode
    return out


# --------------------------------------------------------------------------------------------------
# Tracking, assist, falls, reference residual (lean in turns: simglove.lean)
# --------------------------------------------------------------------------------------------------

def tracking_metrics(qpos: F, xpos: F, ref_qpos: F, ref_xpos: F, hinge_qpos: NDArray[np.int64],
                     ) -> dict[str, Any]:
    """How closely a playback followed a reference, frame by frame (both ``(T, ...)``, same rate).

    Returns ``tracking_rms_deg`` (joint angle error, all hinges and frames), ``tracking_worst_deg`` and
    its ``tracking_worst_joint`` (index into the hinges), ``mpjpe_mm`` (mean body-origin error after
    aligning the pelvis, the usual root-relative MPJPE), ``mpjpe_global_mm`` (without aligning) and
    ``root_drift_mm`` (mean horizontal pelvis error).

    ``qpos``/``ref_qpos`` are ``(T, nq)``, ``xpos``/``ref_xpos`` ``(T, nbody, 3)`` with body 0 the world,
    body 1 the pelvis and at least one body more; ``hinge_qpos`` holds one or more indices into ``nq``.

    Raises:
        ValidationError: a shape does not fit that, a pair (playback, reference) differs in shape past
            the frame axis, an array holds NaN/inf, ``hinge_qpos`` is empty or out of range, or there is
            no frame.
    """
    for name, a, nd in (("qpos", qpos, 2), ("ref_qpos", ref_qpos, 2), ("xpos", xpos, 3),
                        ("ref_xpos", ref_xpos, 3)):
        if np.ndim(a) != nd or (nd == 3 and np.shape(a)[-1] != 3):
            raise ValidationError(f"{name} must be {'(T, nq)' if nd == 2 else '(T, nbody, 3)'}, "
                                  f"got shape {np.shape(a)}")
    if ref_qpos.shape[1:] != qpos.shape[1:] or ref_xpos.shape[1:] != xpos.shape[1:]:
        raise ValidationError(f"playback and reference differ in shape: qpos {qpos.shape} vs ref_qpos "
                              f"{ref_qpos.shape}, xpos {xpos.shape} vs ref_xpos {ref_xpos.shape}")
    if xpos.shape[0] != qpos.shape[0] or ref_xpos.shape[0] != ref_qpos.shape[0]:
        raise ValidationError(f"xpos and qpos must have the same frames: xpos {xpos.shape[0]} vs qpos "
                              f"{qpos.shape[0]}, ref_xpos {ref_xpos.shape[0]} vs ref_qpos "
                              f"{ref_qpos.shape[0]}")
    if xpos.shape[1] < 3:
        raise ValidationError(f"xpos has nbody = {xpos.shape[1]}; tracking needs the world, the pelvis "
                              "(body 1) and at least one body more (nbody >= 3)")
    h = np.asarray(hinge_qpos)
    nq = qpos.shape[1]
    if h.ndim != 1 or h.dtype.kind not in "iu":
        raise ValidationError(f"hinge_qpos must be 1-D integer indices into qpos, got shape {h.shape} of "
                              f"dtype {h.dtype}")
    if h.size == 0:
        raise ValidationError("hinge_qpos is empty (no hinges); tracking needs at least one hinge index")
    if h.min() < 0 or h.max() >= nq:
        raise ValidationError(f"hinge_qpos indices must lie in [0, {nq}) (qpos has {nq} columns), got "
                              f"{int(h.min())}..{int(h.max())}")
    T = min(qpos.shape[0], ref_qpos.shape[0])
    if T == 0:
        raise ValidationError(f"tracking needs at least one frame, got no frames (qpos {qpos.shape[0]}, "
                              f"ref_qpos {ref_qpos.shape[0]})")
    for name, a in (("qpos", qpos), ("xpos", xpos), ("ref_qpos", ref_qpos), ("ref_xpos", ref_xpos)):
        check_finite(name, a[:T])
    dq = qpos[:T, h] - ref_qpos[:T, h]
    per_joint = np.sqrt(np.mean(dq**2, axis=0))
    rel = (xpos[:T, 1:] - xpos[:T, 1:2]) - (ref_xpos[:T, 1:] - ref_xpos[:T, 1:2])
    return {
        "tracking_rms_deg": float(np.degrees(np.sqrt(np.mean(dq**2)))),
        "tracking_worst_deg": float(np.degrees(per_joint.max())),
        "tracking_worst_joint": int(np.argmax(per_joint)),
        "mpjpe_mm": float(np.mean(np.linalg.norm(rel[:, 1:], axis=-1)) * 1000.0),
        "mpjpe_global_mm": float(np.mean(np.linalg.norm(xpos[:T, 1:] - ref_xpos[:T, 1:], axis=-1)) * 1000),
        "root_drift_mm": float(np.mean(np.linalg.norm(xpos[:T, 1, :2] - ref_xpos[:T, 1, :2], axis=-1))
                               * 1000.0),
    }


def assist_metrics(extras: dict[str, F], mass_kg: float, fps: float) -> dict[str, Any]:
    """Assist figures from a physical recording's ``extras`` (``assist_force``, ``assist_torque``,
    ``assist_weight``), body mass (kg) and frame rate (Hz).

    Force as a fraction of body weight m·g (``_mg``: RMS, peak, mean vertical support), torque in N·m (RMS,
    peak), the share of frames and seconds with the assist active (weight > 0), the impulse in body-
    weight-seconds. All zero without assist logs (kinematic playback).

    Raises:
        ValidationError: ``mass_kg`` is not a positive finite number, ``fps`` not a frame rate
            (:func:`~simglove.errors.check_fps`); the logs are not ``assist_force (T, 3)``,
            ``assist_torque (T, 3)``, ``assist_weight (T,)`` with ``T >= 1`` (one of them missing, no
            frames), or hold NaN/inf.
    """
    check_positive("mass_kg", mass_kg, "kg")
    fps = check_fps(fps)
    keys = ("assist_force_rms_mg", "assist_force_peak_mg", "assist_support_mean_mg",
            "assist_torque_rms_nm", "assist_torque_peak_nm", "assist_active_share", "assist_active_s",
            "assist_impulse_mg_s")
    if "assist_force" not in extras:
        return dict.fromkeys(keys, 0.0)
    logs = {}
    for name, tail, want in (("assist_force", (3,), "(T, 3)"), ("assist_torque", (3,), "(T, 3)"),
                             ("assist_weight", (), "(T,)")):
        if name not in extras:
            raise ValidationError(f"extras has 'assist_force' but no {name!r}; the assist logs are "
                                  "assist_force, assist_torque and assist_weight")
        a = np.asarray(extras[name])
        if a.ndim != len(tail) + 1 or a.shape[1:] != tail:
            raise ValidationError(f"extras[{name!r}] must be {want}, got shape {a.shape}")
        logs[name] = a
    T = logs["assist_force"].shape[0]
    if T == 0:
        raise ValidationError("the assist logs have no frames (assist_force is (0, 3)); need T >= 1")
    for name, a in logs.items():
        if a.shape[0] != T:
            raise ValidationError(f"extras[{name!r}] has {a.shape[0]} frames, assist_force {T}")
        check_finite(f"extras[{name!r}]", a)
    mg = mass_kg * GRAVITY
    f = logs["assist_force"]
    fn = np.linalg.norm(f, axis=1)
    tn = np.linalg.norm(logs["assist_torque"], axis=1)
    active = logs["assist_weight"] > 0
    return {
        "assist_force_rms_mg": float(np.sqrt(np.mean(fn**2)) / mg),
        "assist_force_peak_mg": float(fn.max() / mg),
        "assist_support_mean_mg": float(np.mean(f[:, 2]) / mg),
        "assist_torque_rms_nm": float(np.sqrt(np.mean(tn**2))),
        "assist_torque_peak_nm": float(tn.max()),
        "assist_active_share": float(active.mean()),
        "assist_active_s": float(active.sum() / fps),
        "assist_impulse_mg_s": float(fn.sum() / fps / mg),
    }


#: Fall causes in a recording's ``extras["fallen"]`` codes (0: standing).
FALL_CAUSES = {1: "pelvis height", 2: "trunk tilt", 3: "held up by the assist"}


def fall_metrics(extras: dict[str, F], fps: float) -> dict[str, Any]:
    """``fell`` (bool), ``fall_time_s`` (first fallen frame, or None) and ``fall_cause`` from a physical
    recording's ``extras["fallen"]`` (per-frame cause codes, :data:`FALL_CAUSES`); no log, or one
    without frames, is no fall.

    Raises:
        ValidationError: ``fps`` is not a frame rate (:func:`~simglove.errors.check_fps`), or
            ``extras["fallen"]`` is not a finite ``(T,)`` array.
    """
    fps = check_fps(fps)
    fallen = np.asarray(extras.get("fallen", np.zeros(1)))
    if fallen.ndim != 1:
        raise ValidationError(f"extras['fallen'] must be (T,) per-frame codes, got shape {fallen.shape}")
    check_finite("extras['fallen']", fallen)
    idx = np.flatnonzero(fallen > 0)
    if idx.size == 0:
        return {"fell": False, "fall_time_s": None, "fall_cause": None}
    code = int(fallen[idx[0]])
    return {"fell": True, "fall_time_s": float(idx[0] / fps), "fall_cause": FALL_CAUSES.get(code, "fall")}


def _body_positions(humanoid: Any, qpos: F) -> F:
    """``(T, nbody, 3)`` body origins of ``qpos`` by forward kinematics."""
    import mujoco

    m = humanoid.model
    d = mujoco.MjData(m)
    out = np.empty((qpos.shape[0], m.nbody, 3))
    for t in range(qpos.shape[0]):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        out[t] = d.xpos
    return out


def physical_metrics(rec: Any, reference: Any, humanoid: Any) -> dict[str, Any]:
    """Everything :func:`playback_metrics` gives, plus lean, tracking against ``reference`` (a
    :class:`~simglove.body.retarget.QposTrajectory`, floor drift removed as the physics did), assist,
    fall and real-time-factor figures of a physical :class:`~simglove.sim.record.Recording` played on
    ``humanoid``.

    Returns a JSON-ready dict; each key carries its unit (``_mm``, ``_deg``, ``_mg`` for multiples of
    the body's weight, ``_s``). Its definitions: the feet (:func:`foot_metrics`: skate, penetration,
    float, flights; ``contact_share`` the ``[left, right]`` share of frames each foot touches), the
    lean (:func:`simglove.lean.lean_metrics`: ``lean_ratio`` the lean over the ``v·ω/g`` a turn needs,
    ``turn_share`` the share of frames in a turn), :func:`tracking_metrics`, :func:`assist_metrics`,
    :func:`fall_metrics`, and this module's docstring for the whole list."""
    out = playback_metrics(rec, humanoid.hinge_qpos)
    from simglove.lean import lean_metrics  # built on this module's resampling

    out.update(lean_metrics(rec.com, rec.feet, rec.fps))
    T = rec.n_frames
    ref_q = np.array(reference.qpos[:T], dtype=np.float64)
    if "floor" in rec.extras:
        ref_q[:, 2] -= rec.extras["floor"][:T]
    out.update(tracking_metrics(rec.qpos, rec.xpos, ref_q, _body_positions(humanoid, ref_q),
                                humanoid.hinge_qpos))
    from simglove.canonical import JOINT_NAMES

    out["tracking_worst_joint"] = JOINT_NAMES[out["tracking_worst_joint"]]
    # Hip (flexion, adduction) and knee tracking RMS against the mapped targets (issue 7's criteria).
    for group, names in (("hip", ("hip_flex", "hip_add")), ("knee", ("knee",))):
        cols = [int(humanoid.hinge_qpos[JOINT_NAMES.index(f"{s}_{n}")])
                for s in ("left", "right") for n in names]
        err = rec.qpos[:, cols] - ref_q[:, cols]
        out[f"tracking_{group}_rms_deg"] = float(np.degrees(np.sqrt(np.mean(err**2)))) if T else 0.0
    out.update(assist_metrics(rec.extras, humanoid.total_mass, rec.fps))
    out.update(fall_metrics(rec.extras, rec.fps))
    wall = rec.extras.get("wall_s")
    if wall is not None and len(wall) and wall[-1] > 0:
        out["wall_s"] = float(wall[-1])
        out["real_time_factor"] = float(out["duration_s"] / wall[-1])
    return out


def _at_metric_rate(qpos: F, fps: float) -> tuple[F, float]:
    """``qpos (T, nq)`` (free joint first) resampled to :data:`METRIC_RATE_HZ`: positions and hinges
    linearly, the root quaternion on one hemisphere, interpolated and normalised. (The inverse
    dynamics' accelerations are differences over the frame time under a fixed smoothing, so the same
    motion at 30 and 120 Hz gave 0.45 and 0.70 m·g of residual.)"""
    if fps == METRIC_RATE_HZ or qpos.shape[0] < 2:
        return qpos, fps
    from simglove.motion.rotations import quat_continuous

    q = qpos.copy()
    q[:, 3:7] = quat_continuous(q[:, 3:7])
    out = resample(q, fps)
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out, METRIC_RATE_HZ


def reference_metrics(humanoid: Any, reference: Any) -> dict[str, Any]:
    """How unphysical a kinematic reference is: its inverse-dynamics root residual
    (:func:`simglove.sim.physical.inverse_dynamics` at :data:`METRIC_RATE_HZ`, floor at z = 0 as played
    kinematically), the force
    no feasible foot contact supplies, as a fraction of m·g (RMS, peak, share of frames over 10 %), and
    the residual torque (N·m, RMS)."""
    from simglove.sim.reference import inverse_dynamics

    q, fps = _at_metric_rate(np.asarray(reference.qpos, dtype=np.float64), float(reference.fps))
    idyn = inverse_dynamics(humanoid, q, fps)
    mg = humanoid.total_mass * GRAVITY
    fr = np.linalg.norm(idyn.residual[:, :3], axis=1) / mg
    tr = np.linalg.norm(idyn.residual[:, 3:], axis=1)
    return {
        "root_residual_rms_mg": float(np.sqrt(np.mean(fr**2))),
        "root_residual_peak_mg": float(fr.max()),
        "root_residual_over_10pct_share": float(np.mean(fr > 0.1)),
        "root_residual_torque_rms_nm": float(np.sqrt(np.mean(tr**2))),
    }


def motion_metrics(rec: Any, humanoid: Any) -> dict[str, Any]:
    """:func:`playback_metrics` plus :func:`~simglove.lean.lean_metrics`: the figures any playback has."""
    out = playback_metrics(rec, humanoid.hinge_qpos)
    from simglove.lean import lean_metrics  # built on this module's resampling

    out.update(lean_metrics(rec.com, rec.feet, rec.fps))
    return out
