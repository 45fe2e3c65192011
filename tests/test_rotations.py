"""Quaternion helpers against MuJoCo's own functions, and the vectorised reference velocities."""

from __future__ import annotations

import mujoco
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.body import retarget_motion
from simglove.motion.gait import builtin_walk
from simglove.motion.rotations import axis_angle_quat, quat_sub
from simglove.sim.reference import reference_velocities

unit = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=200, deadline=None)
@given(qa=unit, qb=unit)
def test_quat_sub_is_mujocos_subquat(qa: list[float], qb: list[float]) -> None:
    a = np.array(qa) / np.linalg.norm(qa)
    b = np.array(qb) / np.linalg.norm(qb)
    want = np.zeros(3)
    mujoco.mju_subQuat(want, a, b)
    np.testing.assert_allclose(quat_sub(a, b), want, atol=1e-12)
    if np.linalg.norm(want) < np.pi - 1e-6:  # at exactly π either direction is the shorter way
        np.testing.assert_allclose(quat_sub(-a, b), want, atol=1e-12)  # q and -q: the same rotation


def test_quat_sub_hand_computed_cases() -> None:
    z = np.array([0.0, 0.0, 1.0])
    q0 = axis_angle_quat(z, 0.3)
    np.testing.assert_allclose(quat_sub(axis_angle_quat(z, 0.8), q0), [0.0, 0.0, 0.5], atol=1e-14)
    # 350° one way is 10° the other; identical quaternions (and a rotation under 1e-14 rad) give 0.
    np.testing.assert_allclose(quat_sub(axis_angle_quat(z, np.radians(350)), axis_angle_quat(z, 0.0)),
                               [0.0, 0.0, np.radians(-10)], atol=1e-12)
    np.testing.assert_allclose(quat_sub(q0, q0), np.zeros(3), atol=0.0)
    # Batched, broadcasting a single reference.
    qs = axis_angle_quat(z, np.array([0.3, 0.4, 0.6]))
    np.testing.assert_allclose(quat_sub(qs, q0)[:, 2], [0.0, 0.1, 0.3], atol=1e-14)


def test_reference_velocities_match_mj_differentiate_pos() -> None:
    h, ref = retarget_motion(builtin_walk(duration=1.0))
    m = h.model
    q = ref.qpos.copy()
    q[::3, 3:7] *= -1.0  # sign flips between neighbours: the same orientations
    T = q.shape[0]
    want = np.zeros((T, m.nv))
    for i in range(T):
        a, b = max(i - 1, 0), min(i + 1, T - 1)
        mujoco.mj_differentiatePos(m, want[i], (b - a) / ref.fps, q[a], q[b])
    got = reference_velocities(m, q, ref.fps, smooth_s=0.0)
    np.testing.assert_allclose(got, want, atol=1e-10)
    assert np.abs(want[:, 3:6]).max() > 0.1  # the root turns: the angular part is exercised
