"""Balance by predictive sampling (:mod:`simglove.sim.sampling`): the rollouts against MuJoCo's own
stepping of the playback's control, the cost and the offsets by hand, and what it achieves with the
assist off (docs/physics.md, *Balance by predictive sampling*)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simglove.body import retarget_motion
from simglove.errors import ValidationError
from simglove.metrics import fall_metrics
from simglove.motion.gait import builtin_walk
from simglove.sim.assist import AssistConfig
from simglove.sim.balance_ref import REF_SMOOTH_S, balance_reference
from simglove.sim.physical import physics_model, play_physical
from simglove.sim.sampling import N_SENSORS, SamplingConfig, SamplingController


@pytest.fixture(scope="module")
def walk():
    """The built-in walk, 3 s, on its humanoid."""
    return retarget_motion(builtin_walk(duration=3.0))


def _fall_time(rec) -> float | None:
    return fall_metrics(rec.extras, rec.fps)["fall_time_s"]


def _controller(h, ref, cfg=None, every=4):
    """A controller on ``ref`` with bounds every ``every`` physics steps and the clip's hinges as U."""
    m = physics_model(h, AssistConfig(mode="off"), balance=True, sensors=True)
    dt = m.opt.timestep
    q = np.asarray(ref.qpos)
    n_steps = round((ref.n_frames - 1) / ref.fps / dt)
    bounds = np.arange(0, n_steps + 1, every)
    fi = bounds * dt * ref.fps
    from simglove.sim.reference import _lerp_rows

    U = np.empty((bounds.shape[0], len(h.hinge_qpos)))
    U[:, h.actuator_of_hinge] = _lerp_rows(q[:, h.hinge_qpos], fi)
    bref = balance_reference(h, q, ref.fps, fi, smooth_s=REF_SMOOTH_S)
    return m, SamplingController(h, m, bref, U, bounds, cfg), U, bounds


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValidationError, match="horizon_s"):
        SamplingConfig(horizon_s=0.0)
    with pytest.raises(ValidationError, match="sigma"):
        SamplingConfig(sigma=float("nan"))
    with pytest.raises(ValidationError, match="knots >= 2"):
        SamplingConfig(knots=1)
    with pytest.raises(ValidationError, match="hip_flex"):  # the message lists the valid groups
        SamplingConfig(groups=("legs",))


def test_model_without_sensors_is_refused(walk) -> None:
    h, ref = walk
    m = physics_model(h, AssistConfig(mode="off"), balance=True)
    bref = balance_reference(h, np.asarray(ref.qpos), ref.fps, np.arange(3, dtype=np.float64))
    with pytest.raises(ValidationError, match="sensors=True"):
        SamplingController(h, m, bref, np.zeros((3, len(h.hinge_qpos))), np.array([0, 4, 8]))


def test_sensors_change_nothing_of_the_physics(walk) -> None:
    h, ref = walk
    a = physics_model(h, AssistConfig(mode="off"), balance=True)
    b = physics_model(h, AssistConfig(mode="off"), balance=True, sensors=True)
    assert a.nsensordata == 0 and b.nsensordata == N_SENSORS
    da, db = mujoco.MjData(a), mujoco.MjData(b)
    for m, d in ((a, da), (b, db)):
        d.qpos[:] = np.asarray(ref.qpos)[0]
        d.qpos[2] += 0.05
        for _ in range(200):  # dropped onto the floor: contacts
            mujoco.mj_step(m, d)
    np.testing.assert_array_equal(da.qpos, db.qpos)
    # The sensors read what MuJoCo's own functions give.
    mujoco.mj_forward(b, db)
    np.testing.assert_allclose(db.sensordata[0:3], db.subtree_com[b.body("pelvis").id], atol=1e-12)
    np.testing.assert_allclose(db.sensordata[12:15], db.xpos[b.body("left_foot").id], atol=1e-12)


def test_offsets_are_piecewise_linear_in_time(walk) -> None:
    h, ref = walk
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(horizon_s=0.4, knots=3))
    nh = ctl.nh
    knots = np.stack([np.zeros(nh), np.ones(nh), -np.ones(nh)])
    # Knots at 0, 0.2 and 0.4 s: values by hand, held after the last.
    got = ctl.offset_at(knots, np.array([0.0, 0.1, 0.2, 0.3, 0.4, 1.0]))[:, 0]
    np.testing.assert_allclose(got, [0.0, 0.5, 1.0, 0.0, -1.0, -1.0], atol=1e-12)


def test_rollouts_reproduce_the_playback_control(walk) -> None:
    """The controls of a candidate, rolled out, equal MuJoCo stepping the loop's control law: the target
    reset to U + offset at every bound, ramped at U's rate between bounds."""
    h, ref = walk
    m, ctl, U, _ = _controller(h, ref, SamplingConfig(threads=1), every=4)
    rng = np.random.default_rng(3)
    knots = 0.05 * rng.standard_normal((2, ctl.cfg.knots, ctl.nh))
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(ref.qpos)[0]
    d.act[:ctl.nh] = U[0]
    mujoco.mj_forward(m, d)
    n = 60
    _, sens = ctl.rollout(d, knots, 0, n)
    assert sens.shape == (2, n, N_SENSORS)
    dt = m.opt.timestep
    for r in range(2):
        e = mujoco.MjData(m)
        e.qpos[:], e.qvel[:] = d.qpos, d.qvel
        out = np.empty((n, N_SENSORS))
        for k in range(n):
            s = k // 4
            if k % 4 == 0:  # a bound: the loop's target reset
                e.act[:ctl.nh] = U[s] + ctl.offset_at(knots[r], np.array([k * dt]))[0]
            e.ctrl[:ctl.nh] = (U[s + 1] - U[s]) / (4 * dt)
            mujoco.mj_step(m, e)
            out[k] = e.sensordata
        np.testing.assert_allclose(sens[r], out, atol=1e-8)


def test_cost_by_hand(walk) -> None:
    h, ref = walk
    cfg = SamplingConfig(horizon_s=0.1, w_offset=2.0)
    _, ctl, _, _ = _controller(h, ref, cfg)
    n, k0 = 10, 20
    k = np.arange(k0 + 1, k0 + 1 + n)
    exact = np.zeros((1, n, N_SENSORS))
    exact[0, :, 0:3] = ctl.ref_com[k]
    exact[0, :, 3:5] = ctl.ref_com_vel[k]
    exact[0, :, 6:9] = ctl.ref_up[k]
    exact[0, :, 9:11] = ctl.ref_fwd[k]
    exact[0, :, 12:18] = ctl.ref_feet[k] + np.tile(ctl.ref_com[k], 2)
    zero = np.zeros((1, cfg.knots, ctl.nh))
    assert ctl.cost(exact, zero, k0)[0] == pytest.approx(0.0, abs=1e-20)
    # A COM 0.1 m to the side throughout, feet with it: w_com * 0.01 (and the feet unchanged).
    side = exact.copy()
    side[0, :, 1] += 0.1
    side[0, :, [13, 16]] += 0.1
    assert ctl.cost(side, zero, k0)[0] == pytest.approx(cfg.w_com * 0.01)
    # A constant offset of 0.1 rad on every hinge: w_offset * nh * 0.01.
    const = np.full((1, cfg.knots, ctl.nh), 0.1)
    assert ctl.cost(exact, const, k0)[0] == pytest.approx(cfg.w_offset * ctl.nh * 0.01)


def test_sampling_keeps_the_walk_up_where_plain_servos_fall(walk) -> None:
    h, ref = walk
    plain = _fall_time(play_physical(h, ref, assist="off", swing_clearance=False))
    rec = play_physical(h, ref, assist="off", balance=SamplingConfig())
    assert plain is not None and plain < 1.0
    assert _fall_time(rec) is None
    off = rec.extras["balance_offset"]
    assert off.shape == (rec.n_frames, len(h.hinge_qpos)) and np.abs(off).max() > 0
    # Only the legs and the trunk are offset (the default groups): the arms and neck keep their targets.
    from simglove.canonical import joint

    m = h.model
    arms = [a for a in range(len(h.hinge_qpos))
            if joint(m.joint(int(m.actuator_trnid[a, 0])).name).group in ("shoulder", "elbow", "neck")]
    assert arms and np.all(off[:, arms] == 0.0)


def test_sampling_is_deterministic_for_a_seed(walk) -> None:
    h, ref = walk
    a = play_physical(h, ref, assist="off", balance=SamplingConfig(seed=4), seconds=0.4)
    b = play_physical(h, ref, assist="off", balance=SamplingConfig(seed=4), seconds=0.4)
    np.testing.assert_array_equal(a.qpos, b.qpos)


@pytest.mark.parametrize("force", [(200.0, 0.0, 0.0), (-200.0, 0.0, 0.0), (0.0, 200.0, 0.0)])
def test_sampling_survives_a_200_N_push_mid_walk(force) -> None:
    h, ref = retarget_motion(builtin_walk(duration=5.0))
    rec = play_physical(h, ref, assist="off", balance=SamplingConfig(), push=(2.0, 0.2, force))
    assert _fall_time(rec) is None
