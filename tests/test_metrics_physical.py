"""Playback metrics beyond the feet, on constructed cases with known answers: a sliding and a sinking
foot (touching band), a body standing still, a constant-speed turn (lean), tracking, assist and falls."""

from __future__ import annotations

import re

import numpy as np
import pytest

from simglove.errors import FPS_RANGE, ValidationError
from simglove.lean import lean_metrics
from simglove.metrics import (
    GRAVITY,
    assist_metrics,
    fall_metrics,
    foot_metrics,
    tracking_metrics,
)

FPS = 60.0
RATE_MESSAGE = "fps must be a frame rate from {:g} to {:g} Hz, got {!r}"  # errors.check_fps


def test_sliding_foot_counts_in_both_bands_a_skimming_foot_only_in_the_wide_one(box_feet) -> None:
    feet = box_feet(121)
    feet[:, 0, :, 0] += np.arange(121)[:, None] * (0.6 / FPS)  # left foot slides at 0.6 m/s, touching
    m = foot_metrics(feet, FPS)
    assert m["foot_skate_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)  # (10 + 0) / 2
    assert m["foot_skate_touch_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)
    skim = box_feet(121)
    skim[:, 0, :, 2] += 0.012  # 12 mm up: inside the 2 cm band, not touching
    skim[:, 0, :, 0] += np.arange(121)[:, None] * (0.6 / FPS)
    m = foot_metrics(skim, FPS)
    assert m["foot_skate_mm_per_frame"] == pytest.approx(5.0, rel=1e-6)
    assert m["foot_skate_touch_mm_per_frame"] == pytest.approx(0.0, abs=1e-12)
    assert m["skate_ratio_touch"] == 0.0


def test_sinking_foot_penetrates_and_still_does_not_skate(box_feet) -> None:
    feet = box_feet(60)
    feet[:, 0, :, 2] -= np.linspace(0.0, 0.004, 60)[:, None]
    m = foot_metrics(feet, FPS)
    assert m["penetration_max_mm"] == pytest.approx(4.0, rel=1e-6)
    assert m["foot_skate_touch_mm_per_frame"] == 0.0


def test_standing_still_is_clean_and_does_not_lean(box_feet) -> None:
    T = 180
    feet = box_feet(T)
    com = np.repeat([[0.0, 0.0, 0.95]], T, axis=0)
    m = lean_metrics(com, feet, FPS)
    assert m["turn_share"] == 0.0 and m["lean_in_turn_deg"] is None and m["lean_ratio"] is None
    q = np.zeros((T, 9))
    x = np.zeros((T, 3, 3))
    t = tracking_metrics(q, x, q, x, np.arange(7, 9))
    assert t["tracking_rms_deg"] == 0.0 and t["mpjpe_mm"] == 0.0 and t["root_drift_mm"] == 0.0


def _turn(theta_deg: float, *, speed: float = 1.3, radius: float = 3.0, T: int = 600):
    """COM on a circle leaning ``theta_deg`` into a left turn; the feet on the path circle."""
    t = np.arange(T) / FPS
    h = 0.95
    lean = np.radians(theta_deg)
    w = speed / radius
    ang = w * t
    # Feet: centred on the circle of ``radius`` (one each side), the COM displaced inward by h tan θ.
    centre = np.stack([radius * np.sin(ang), radius * (1 - np.cos(ang))], 1)
    inward = np.stack([-np.sin(ang), np.cos(ang)], 1)  # toward the centre (0, R): left of the heading
    feet = np.zeros((T, 2, 8, 3))
    c = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.04, 0.04) for z in (0.0, 0.06)])
    for k, side in enumerate((+1, -1)):
        foot_c = centre + side * 0.15 * inward
        heading = ang
        R = np.stack([np.stack([np.cos(heading), -np.sin(heading)], -1),
                      np.stack([np.sin(heading), np.cos(heading)], -1)], -2)  # (T, 2, 2)
        feet[:, k, :, :2] = foot_c[:, None, :] + np.einsum("tij,kj->tki", R, c[:, :2])
        feet[:, k, :, 2] = c[:, 2]
    com = np.zeros((T, 3))
    com[:, :2] = centre + h * np.tan(lean) * inward
    com[:, 2] = h
    return com, feet, np.degrees(np.arctan((speed * (radius - h * np.tan(lean)) / radius) * w / GRAVITY))


def test_constant_speed_turn_lean_and_expected_lean() -> None:
    com, feet, expected = _turn(4.0)
    m = lean_metrics(com, feet, FPS)
    assert m["turn_share"] > 0.75  # all but the first and last second
    assert m["lean_in_turn_deg"] == pytest.approx(4.0, rel=0.005)
    assert m["lean_expected_deg"] == pytest.approx(expected, rel=0.005)
    assert m["lean_ratio"] == pytest.approx(4.0 / expected, rel=0.01)
    assert expected == pytest.approx(np.degrees(np.arctan(1.3**2 / (9.81 * 3.0))), abs=0.2)
    upright = lean_metrics(*_turn(0.0)[:2], FPS)
    assert upright["lean_in_turn_deg"] == pytest.approx(0.0, abs=0.05)
    assert upright["lean_ratio"] == pytest.approx(0.0, abs=0.02)


def test_tracking_offsets_have_their_size() -> None:
    T = 50
    q = np.zeros((T, 9))
    ref = q.copy()
    q[:, 7] = np.radians(3.0)  # one hinge 3 degrees off, the other exact
    x = np.zeros((T, 4, 3))
    x[:, 1] = [0.0, 0.0, 0.9]  # pelvis
    x[:, 2] = [0.0, 0.1, 0.9]
    x[:, 3] = [0.0, -0.1, 0.5]
    xr = x.copy()
    x[:, 1:, 0] += 0.05  # the whole body 5 cm ahead: global error, no root-relative error
    x[:, 3, 2] += 0.01  # and one body 1 cm higher
    t = tracking_metrics(q, x, ref, xr, np.array([7, 8]))
    assert t["tracking_rms_deg"] == pytest.approx(np.sqrt(9.0 / 2), rel=1e-9)
    assert t["tracking_worst_deg"] == pytest.approx(3.0, rel=1e-9) and t["tracking_worst_joint"] == 0
    assert t["mpjpe_mm"] == pytest.approx(5.0, rel=1e-6)  # (0 + 10) / 2 bodies below the pelvis
    assert t["root_drift_mm"] == pytest.approx(50.0, rel=1e-6)


def test_assist_figures_are_every_newton_logged() -> None:
    T, mass = 100, 70.0
    mg = mass * GRAVITY
    force = np.zeros((T, 3))
    torque = np.zeros((T, 3))
    weight = np.zeros(T)
    force[20:40, 2] = 0.5 * mg  # half the body weight, upward, for 20 of 100 frames
    torque[20:40, 0] = 30.0
    weight[20:40] = 1.0
    a = assist_metrics({"assist_force": force, "assist_torque": torque, "assist_weight": weight}, mass, FPS)
    assert a["assist_active_share"] == pytest.approx(0.2)
    assert a["assist_active_s"] == pytest.approx(20 / FPS)
    assert a["assist_force_peak_mg"] == pytest.approx(0.5)
    assert a["assist_force_rms_mg"] == pytest.approx(0.5 * np.sqrt(0.2))
    assert a["assist_support_mean_mg"] == pytest.approx(0.1)
    assert a["assist_torque_rms_nm"] == pytest.approx(30.0 * np.sqrt(0.2))
    assert a["assist_impulse_mg_s"] == pytest.approx(0.5 * 20 / FPS)
    none = assist_metrics({}, mass, FPS)
    assert none["assist_active_share"] == 0.0 and none["assist_force_rms_mg"] == 0.0


def test_fall_figures_from_the_fallen_codes() -> None:
    fallen = np.zeros(120)
    fallen[90:] = 2
    f = fall_metrics({"fallen": fallen}, FPS)
    assert f == {"fell": True, "fall_time_s": pytest.approx(1.5), "fall_cause": "trunk tilt"}
    assert fall_metrics({"fallen": np.zeros(5)}, FPS)["fell"] is False


def test_flight_time_per_phase(box_feet) -> None:
    feet = box_feet(240)
    for a in (30, 110, 190):  # three hops of 12 frames (200 ms) each
        feet[a:a + 12, :, :, 2] += 0.05
    m = foot_metrics(feet, FPS)
    assert m["flight_phases"] == 3
    assert m["flight_time_min_ms"] == pytest.approx(200.0) and m["flight_time_max_ms"] == pytest.approx(200.0)


def test_kinematic_playback_reports_lean_and_the_root_residual() -> None:
    """A kinematic playback's figures are those ``compare`` gives its kinematic column: the lean (none to
    report on a straight walk: None) and the clip's inverse-dynamics root residual (a procedural walk
    is not exactly physical: above 0, and far under the 1 m·g of a body held up by nothing)."""
    from simglove import playback
    from simglove.motion.gait import builtin_walk
    from simglove.sim.compare import compare

    walk = builtin_walk(duration=2.0)
    m = playback.play(walk, mode="kinematic").metrics
    assert m["turn_share"] == 0.0 and m["lean_in_turn_deg"] is None
    assert 0.0 < m["root_residual_rms_mg"] < 1.0
    col = compare(walk, assist="auto").metrics["kinematic"]
    assert col["turn_share"] == m["turn_share"] and col["lean_in_turn_deg"] is None
    assert col["root_residual_rms_mg"] == pytest.approx(m["root_residual_rms_mg"], rel=1e-9)


def test_tight_turn_lean_is_not_shrunk_by_the_smoothing() -> None:
    """A 0.8 m turn at 1.3 m/s, the body leaning the 12.2° it needs: both the lean and the expected lean
    come out at their true values (smoothing the positions had pulled the arc toward its centre: 9.8°),
    turning left or right (mirrored: the same positive lean into the turn)."""
    theta = float(np.degrees(np.arctan(1.3**2 / (GRAVITY * 0.8))))
    com, feet, expected = _turn(theta, radius=0.8)
    m = lean_metrics(com, feet, FPS)
    assert m["lean_in_turn_deg"] == pytest.approx(theta, rel=0.01)
    assert m["lean_expected_deg"] == pytest.approx(expected, rel=0.01)
    mirror = lean_metrics(com * [1, -1, 1], feet * [1, -1, 1], FPS)
    assert mirror["lean_in_turn_deg"] == pytest.approx(m["lean_in_turn_deg"], rel=1e-6)


def test_root_residual_does_not_depend_on_the_clip_rate() -> None:
    """The same analytic walk sampled at 60 and 120 Hz has the same inverse-dynamics root residual
    (evaluated at 60 Hz: at the clip's own rate the accelerations' differences under a fixed
    smoothing gave 0.63 and 0.70 m·g)."""
    from simglove.body import humanoid_for
    from simglove.body.retarget import retarget
    from simglove.metrics import reference_metrics
    from simglove.motion.probes import probe_motion

    rms = []
    for fps in (60.0, 120.0):
        mo = probe_motion("walk", duration=3.0, fps=fps)
        h, roles = humanoid_for(mo)
        rms.append(reference_metrics(h, retarget(mo, h, roles))["root_residual_rms_mg"])
    assert rms[1] == pytest.approx(rms[0], rel=0.05) and rms[0] > 0.1


def test_quat_continuous_keeps_the_rotations_on_one_hemisphere() -> None:
    """Flipped signs (q and -q, the same rotation) are undone, so interpolating componentwise never
    passes through zero; every rotation is unchanged."""
    from simglove.motion.rotations import axis_angle_quat, quat_continuous

    q = axis_angle_quat(np.array([0.0, 0.0, 1.0]), np.linspace(0.0, 3.0, 20))  # (20, 4)
    flipped = q * np.where(np.arange(20) % 3 == 1, -1.0, 1.0)[:, None]
    out = quat_continuous(flipped)
    assert np.all(np.sum(out[1:] * out[:-1], axis=1) > 0.0)
    assert np.allclose(np.abs(np.sum(out * flipped, axis=1)), 1.0) and np.allclose(out, q)


def _logs(T: int = 5) -> dict[str, np.ndarray]:
    return {"assist_force": np.zeros((T, 3)), "assist_torque": np.zeros((T, 3)), "assist_weight": np.zeros(T)}


def _nan_at(a: np.ndarray, t: int) -> np.ndarray:
    a = a.copy()
    a.reshape(a.shape[0], -1)[t, -1] = np.nan
    return a


_Q, _X, _H = np.zeros((10, 9)), np.zeros((10, 3, 3)), np.array([7, 8])


@pytest.mark.parametrize("call, message", [
    # tracking
    (lambda: tracking_metrics(_nan_at(_Q, 4), _X, _Q, _X, _H), "qpos holds NaN/inf (first at frame 4)"),
    (lambda: tracking_metrics(_Q, _X, _Q, _nan_at(_X, 2), _H), "ref_xpos holds NaN/inf (first at frame 2)"),
    (lambda: tracking_metrics(_Q, _X[:, :1], _Q, _X[:, :1], _H), "xpos has nbody = 1; tracking needs"),
    (lambda: tracking_metrics(_Q, _X, _Q, _X, _H[:0]), "hinge_qpos is empty (no hinges)"),
    (lambda: tracking_metrics(_Q, _X, _Q, _X, np.array([7, 9])), "hinge_qpos indices must lie in [0, 9)"),
    (lambda: tracking_metrics(_Q, _X, _Q, _X, np.array([7.0])), "hinge_qpos must be 1-D integer indices"),
    (lambda: tracking_metrics(_Q[:0], _X[:0], _Q, _X, _H), "at least one frame, got no frames"),
    (lambda: tracking_metrics(_Q, _X, _Q[:, :8], _X, _H), "playback and reference differ in shape"),
    (lambda: tracking_metrics(_Q, _X[:5], _Q, _X, _H), "xpos and qpos must have the same frames"),
    (lambda: tracking_metrics(_Q, _X[..., :2], _Q, _X, _H), "xpos must be (T, nbody, 3), got shape"),
    # assist
    (lambda: assist_metrics(_logs(0), 70.0, FPS), "the assist logs have no frames"),
    (lambda: assist_metrics(_logs(), 0, FPS), "mass_kg must be a positive finite number (kg), got 0"),
    (lambda: assist_metrics(_logs(), float("nan"), FPS),
     "mass_kg must be a positive finite number (kg), got nan"),
    (lambda: assist_metrics(_logs(), 70.0, 0.0), RATE_MESSAGE.format(*FPS_RANGE, 0.0)),
    (lambda: assist_metrics({}, -1.0, FPS), "mass_kg must be a positive finite number (kg), got -1.0"),
    (lambda: assist_metrics({"assist_force": np.zeros((5, 3))}, 70.0, FPS), "but no 'assist_torque'"),
    (lambda: assist_metrics({**_logs(), "assist_weight": np.zeros((5, 1))}, 70.0, FPS),
     "extras['assist_weight'] must be (T,), got shape (5, 1)"),
    (lambda: assist_metrics({**_logs(), "assist_torque": np.zeros((4, 3))}, 70.0, FPS),
     "extras['assist_torque'] has 4 frames, assist_force 5"),
    (lambda: assist_metrics({**_logs(), "assist_force": _nan_at(np.zeros((5, 3)), 1)}, 70.0, FPS),
     "extras['assist_force'] holds NaN/inf (first at frame 1)"),
    # falls
    (lambda: fall_metrics({"fallen": np.r_[0.0, 2.0]}, 0),
     RATE_MESSAGE.format(*FPS_RANGE, 0)),
    (lambda: fall_metrics({}, float("inf")), RATE_MESSAGE.format(*FPS_RANGE, float("inf"))),
    (lambda: fall_metrics({"fallen": np.zeros((5, 2))}, FPS), "extras['fallen'] must be (T,)"),
    (lambda: fall_metrics({"fallen": np.r_[0.0, np.nan]}, FPS),
     "extras['fallen'] holds NaN/inf (first at frame 1)"),
])
def test_bad_tracking_assist_and_fall_input_is_named(call, message) -> None:
    """NaN, too few bodies, no hinges, empty assist logs, a zero mass or frame rate: an error naming the
    argument and what is valid, not an IndexError, numpy's "zero-size array" or a silent NaN/inf."""
    with pytest.raises(ValidationError, match=re.escape(message)):
        call()


@pytest.mark.parametrize("com, T_feet, fps, message", [
    (np.zeros((10, 3)), 10, 0, RATE_MESSAGE.format(*FPS_RANGE, 0)),
    (np.zeros((10, 3)), 10, float("nan"), RATE_MESSAGE.format(*FPS_RANGE, float("nan"))),
    (np.zeros((5, 3)), 10, FPS, "com has 5 frames, feet 10"),
    (np.zeros((10, 2)), 10, FPS, "com must be (T, 3), got shape (10, 2)"),
    (_nan_at(np.zeros((10, 3)), 6), 10, FPS, "com holds NaN/inf (first at frame 6)"),
    (np.zeros((0, 3)), 0, FPS, "feet has no frames: shape (0, 2, 8, 3)"),
])
def test_bad_lean_input_is_named(box_feet, com, T_feet, fps, message) -> None:
    """lean_metrics at fps 0 or NaN (an OverflowError or ValueError before), mismatched, NaN or empty
    input: an error naming the argument."""
    with pytest.raises(ValidationError, match=re.escape(message)):
        lean_metrics(com, box_feet(T_feet), fps)


def test_empty_fall_log_is_no_fall_and_valid_input_still_passes() -> None:
    """A fall log without frames has no fallen frame (as no log has); a numpy mass is a mass."""
    assert fall_metrics({"fallen": np.zeros(0)}, FPS)["fell"] is False
    assert assist_metrics(_logs(), np.float64(70.0), 60)["assist_force_peak_mg"] == 0.0
