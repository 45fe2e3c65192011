"""The wrench mode's per-tick solver (:class:`simglove.sim.wrench_tick.WrenchTick`) against the reference
functions of :mod:`simglove.sim.wrench` it replaces in the playback (same problem, different summation
order): random poses, contact sets, heights, wrenches and weightings; and a playback with either."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simglove.body import retarget_motion
from simglove.canonical import SIDES
from simglove.motion.gait import builtin_walk
from simglove.sim.assist import AssistConfig
from simglove.sim.balance import BalanceController
from simglove.sim.physical import physics_model, play_physical
from simglove.sim.wrench import WrenchDistributor, distribute_wrench
from simglove.sim.wrench_tick import WrenchTick, index_span


@pytest.fixture(scope="module")
def walk():
    return retarget_motion(builtin_walk(duration=2.0))


def _setup(h):
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    d = mujoco.MjData(m)
    leg = np.array([[m.joint(f"{sd}_{k}").id for k in ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex",
                                                       "ankle_inv", "toe")] for sd in SIDES])
    return m, d, WrenchDistributor(m, h.foot_geoms, SIDES, leg)


def test_tick_matches_the_reference_distribution_and_leg_torques(walk):
    h, ref = walk
    m, d, wd = _setup(h)
    rng = np.random.default_rng(7)
    q = np.asarray(ref.qpos)
    for trial in range(40):
        mu = rng.uniform(0.4, 1.0)
        yaw = (None, 0.0, 3.0)[trial % 3]
        fxy = (1.0, 10.0)[trial % 2]
        scale = rng.uniform(0.5, 2.0, size=wd.flat.shape[0]) if trial % 4 == 0 else None
        tk = WrenchTick(m, wd, mu, reg=0.05, hover_m=0.005, torque_weight=10.0, force_xy_weight=fxy,
                        yaw_weight=yaw, scale=scale)
        d.qpos[:] = q[rng.integers(q.shape[0])]
        d.qpos[3:7] += rng.normal(scale=0.05, size=4)
        d.qpos[7:] += rng.normal(scale=0.1, size=m.nq - 7)
        d.qvel[:] = rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        pts = wd.corners(d)
        assert np.allclose(tk.corners(d), pts, rtol=0, atol=1e-12)
        sel = np.sort(rng.choice(pts.shape[0], size=rng.integers(0, pts.shape[0] + 1), replace=False))
        hs = rng.uniform(-0.003, 0.01, size=sel.shape[0])
        com = d.subtree_com[0]
        force = np.array([rng.normal(scale=100.0), rng.normal(scale=100.0), rng.uniform(-100.0, 1400.0)])
        torque = rng.normal(scale=40.0, size=3)
        pitch = None if trial % 5 == 0 else (*(lambda a: (np.cos(a), np.sin(a)))(rng.uniform(0, 6.3)), 5.0)
        f, ach = distribute_wrench(pts[sel], com, force, torque, mu, reg=0.05, torque_weight=10.0, heights=hs,
                                   force_xy_weight=fxy, yaw_weight=yaw, pitch=pitch)
        want = wd.gravity_torques(d) + wd.leg_torques(d, pts, sel, f)
        if scale is not None:
            want = want * scale
        got = tk.solve(d, sel.tolist(), hs.tolist(), com, tuple(force), tuple(torque), pitch).copy()
        assert np.array_equal(tk.sel, sel)
        assert np.allclose(tk.forces, f, rtol=0, atol=1e-9 * (1 + np.abs(f).max(initial=0)))
        assert np.allclose(tk.wrench, ach, rtol=0, atol=1e-9 * (1 + np.abs(ach).max()))
        assert np.allclose(got, want, rtol=0, atol=1e-9 * (1 + np.abs(want).max()))


def test_span_is_a_slice_only_for_consecutive_indices():
    assert index_span(np.array([3, 4, 5])) == slice(3, 6)
    assert isinstance(index_span(np.array([3, 5])), np.ndarray)
    assert isinstance(index_span(np.array([], dtype=np.int64)), np.ndarray)


def test_playback_with_the_tick_solver_equals_the_reference_functions(walk, monkeypatch):
    """The playback's output does not depend on which implementation distributes the wrench (beyond
    rounding: the built-in walk's 2 s stay within 1e-9 rad)."""
    h, ref = walk
    fast = play_physical(h, ref, assist="off", balance=True, stop_on_fall=False)
    monkeypatch.setattr(BalanceController, "fast_tick", False)
    slow = play_physical(h, ref, assist="off", balance=True, stop_on_fall=False)
    assert fast.qpos.shape == slow.qpos.shape
    assert np.abs(fast.qpos - slow.qpos).max() < 1e-9
    assert np.abs(fast.extras["balance_offset"] - slow.extras["balance_offset"]).max() < 1e-9
