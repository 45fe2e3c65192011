"""The reproduction stage's edited motion: the zero-phase low-pass and what it buys the exported motion."""

from __future__ import annotations

import numpy as np
import pytest

from simglove.canonical import JOINT_NAMES
from simglove.errors import ValidationError
from simglove.metrics import foot_metrics
from simglove.pipeline import edit, glove_take, lowpass
from simglove.sim.kinematic import play_kinematic


def _gain_and_lag(f_hz: float, fps: float = 60.0) -> tuple[float, float]:
    t = np.arange(int(20 * fps)) / fps
    x = np.sin(2 * np.pi * f_hz * t)
    y = lowpass(x, fps, 6.0)
    mid = slice(len(t) // 4, 3 * len(t) // 4)  # away from the padded ends
    gain = float(np.std(y[mid]) / np.std(x[mid]))
    # Phase of y against x at f (least squares on sin/cos): zero for a zero-phase filter.
    basis = np.stack([np.sin(2 * np.pi * f_hz * t[mid]), np.cos(2 * np.pi * f_hz * t[mid])], 1)
    a, b = np.linalg.lstsq(basis, y[mid], rcond=None)[0]
    return gain, float(np.arctan2(b, a))


def test_lowpass_keeps_gait_harmonics_removes_steps_and_adds_no_lag() -> None:
    g1, ph1 = _gain_and_lag(1.0)
    g2, _ = _gain_and_lag(2.0)
    g6, _ = _gain_and_lag(6.0)
    g20, _ = _gain_and_lag(20.0)
    # Run forwards and backwards, the gain is |H(f)|^2 of the 2nd-order digital Butterworth designed at
    # 6 / 0.802 Hz (scipy's own frequency response as the oracle) ...
    from scipy.signal import butter, sosfreqz

    _, h = sosfreqz(butter(2, 6.0 / 0.802, fs=60.0, output="sos"), worN=[1.0, 2.0, 6.0], fs=60.0)
    assert [g1, g2, g6] == pytest.approx(np.abs(h) ** 2, rel=1e-3)
    assert g6 == pytest.approx(1 / np.sqrt(2), rel=0.03)  # ... about 3 dB down at 6 Hz (Winter; -2.8 dB)
    assert g20 < 0.01
    assert abs(ph1) < 1e-3


def test_lowpass_edge_cases() -> None:
    x = np.random.default_rng(0).normal(size=(8, 3))
    assert np.array_equal(lowpass(x, 60.0, 6.0), x)  # too short to pad: unchanged
    long = np.random.default_rng(1).normal(size=(100, 2))
    assert np.array_equal(lowpass(long, 10.0, 6.0), long)  # cut-off above Nyquist: nothing to remove
    with pytest.raises(ValidationError, match="cut-off"):
        lowpass(long, 60.0, 0.0)


def _figures(base, ed) -> dict[str, float]:
    h, q, fps = base.humanoid, ed.trajectory.qpos, ed.trajectory.fps
    knees = [h.hinge_qpos[JOINT_NAMES.index(f"{s}_knee")] for s in ("left", "right")]
    acc = np.diff(q[:, :2], 2, axis=0) * fps**2
    feet = foot_metrics(play_kinematic(h, ed.trajectory).feet, fps)
    return {"knee_step_deg": float(np.degrees(np.abs(np.diff(q[:, knees], axis=0))).max()),
            "root_acc": float(np.sqrt((acc**2).sum(1).mean())),
            "skate": feet["foot_skate_touch_mm_per_frame"], "pen": feet["penetration_max_mm"]}


def test_the_edited_walk_is_smooth_and_keeps_its_feet(walk_capture) -> None:
    base, cap = walk_capture
    take = glove_take("virtual:walk", duration_s=8.0)
    raw = _figures(base, edit(base, cap.mapping, take, smooth_hz=None))
    smooth = _figures(base, edit(base, cap.mapping, take))
    # Measured: knee steps 17 -> 9 deg/frame, root acceleration halved, touching skate ~2 mm/frame.
    assert smooth["knee_step_deg"] < 10.0 < raw["knee_step_deg"]
    assert smooth["root_acc"] < 0.6 * raw["root_acc"]
    assert smooth["skate"] < 2.3 and smooth["pen"] < 0.5


@pytest.mark.parametrize("scenario", ["big-strides", "hop"])
def test_smoothing_keeps_the_edit(walk_capture, scenario: str) -> None:
    base, cap = walk_capture
    # hops=False: the low-pass is under test (the hop fit re-solves the stance legs: tests/test_hops.py)
    ed = edit(base, cap.mapping, glove_take(f"virtual:{scenario}", duration_s=8.0), hops=False)
    h = base.humanoid

    def rom(y: np.ndarray) -> float:
        return float(np.percentile(y, 98) - np.percentile(y, 2))

    raw = edit(base, cap.mapping, glove_take(f"virtual:{scenario}", duration_s=8.0), smooth_hz=None,
               hops=False)
    for j in ("left_hip_flex", "left_knee", "right_shoulder_flex"):
        col = h.hinge_qpos[JOINT_NAMES.index(j)]
        exported = ed.trajectory.qpos[:, col]
        assert rom(exported) > 1.2 * rom(base.signals.angle(j)), j  # measured 1.4-2.1x
        assert rom(exported) > 0.9 * rom(raw.trajectory.qpos[:, col]), j  # the low-pass keeps the range


def test_a_take_shorter_than_the_mapper_delay_is_refused(walk_capture) -> None:
    from simglove.errors import MappingError

    base, cap = walk_capture
    with pytest.raises(MappingError, match="too short to edit"):
        edit(base, cap.mapping, glove_take("virtual:walk", duration_s=2.0), seconds=0.1)
