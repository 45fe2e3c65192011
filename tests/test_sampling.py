"""Balance by predictive sampling (:mod:`simglove.sim.sampling`): the rollouts against MuJoCo's own
stepping of the playback's control, the cost and the offsets by hand, and what it achieves with the
assist off (docs/physics.md, *Balance by predictive sampling*)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simglove.body import retarget_motion
from simglove.canonical import GRAVITY
from simglove.errors import ValidationError
from simglove.metrics import fall_metrics
from simglove.motion.gait import builtin_walk
from simglove.sim.assist import AssistConfig
from simglove.sim.balance_ref import REF_SMOOTH_S, balance_reference
from simglove.sim.physical import physics_model, play_physical
from simglove.sim.sampling import (
    N_SENSORS,
    SENSOR_SLICES,
    ZMP_SMOOTH_S,
    SamplingConfig,
    SamplingController,
    support_shift,
)


@pytest.fixture(scope="module")
def walk():
    """The built-in walk, 3 s, on its humanoid."""
    return retarget_motion(builtin_walk(duration=3.0))


def _fall_time(rec) -> float | None:
    return fall_metrics(rec.extras, rec.fps)["fall_time_s"]


def _controller(h, ref, cfg=None, every=4, frames=False, plan_step=1):
    """A single-threaded controller on ``ref`` with bounds every ``every`` physics steps (and at the
    clip's frames too with ``frames``, as the playback cuts them) and the clip's hinges as U; rollouts
    on the played step unless ``plan_step`` says otherwise (the by-hand cases read one row per played
    step)."""
    m = physics_model(h, AssistConfig(mode="off"), balance=True, sensors=True, coulomb=True)  # as played
    dt = m.opt.timestep
    q = np.asarray(ref.qpos)
    n_steps = round((ref.n_frames - 1) / ref.fps / dt)
    bounds = np.arange(0, n_steps + 1, every)
    if frames:
        rec = np.rint(np.arange(ref.n_frames) / ref.fps / dt).astype(np.int64)
        bounds = np.unique(np.concatenate([bounds, rec, [n_steps]]))
    fi = bounds * dt * ref.fps
    from simglove.sim.reference import _lerp_rows

    U = np.empty((bounds.shape[0], len(h.hinge_qpos)))
    U[:, h.actuator_of_hinge] = _lerp_rows(q[:, h.hinge_qpos], fi)
    bref = balance_reference(h, q, ref.fps, fi, smooth_s=REF_SMOOTH_S)
    from dataclasses import replace

    cfg = replace(cfg or SamplingConfig(), threads=1, plan_step=plan_step)
    ctl = SamplingController(h, m, bref, U, bounds, cfg)
    return m, ctl, U, bounds


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValidationError, match="horizon_s"):
        SamplingConfig(horizon_s=0.0)
    with pytest.raises(ValidationError, match="sigma"):
        SamplingConfig(sigma=float("nan"))
    with pytest.raises(ValidationError, match="knots >= 2"):
        SamplingConfig(knots=1)
    for bad in (0, 33):
        with pytest.raises(ValidationError, match=r"elite must be in 1\.\.samples"):
            SamplingConfig(elite=bad)
    with pytest.raises(ValidationError, match="hip_flex"):  # the message lists the valid groups
        SamplingConfig(groups=("legs",))
    for bad in ({"w_com": -1}, {"sigma": -1}, {"replan_s": True}, {"seed": -3}, {"w_offset": "1"}):
        with pytest.raises(ValidationError, match=next(iter(bad))):
            SamplingConfig(**bad)
    # Counts are whole numbers (a float would fail later, inside numpy, as a TypeError).
    for bad in ({"knots": 2.5}, {"samples": 8.0}, {"elite": 2.0}, {"seed": 1.5}, {"threads": 1.0}):
        with pytest.raises(ValidationError, match=f"{next(iter(bad))} must be a whole number"):
            SamplingConfig(**bad)
    assert SamplingConfig(seed=np.int64(3)).seed == 3
    for bad in ({"plan_step": 0}, {"plan_noslip": -1}, {"plan_noslip": 1.5}):
        with pytest.raises(ValidationError, match=next(iter(bad))):
            SamplingConfig(**bad)
    with pytest.raises(ValidationError, match="plan_step must be a whole number"):
        SamplingConfig(plan_step=2.0)
    # No group would mask every offset to zero (a controller that quietly does nothing); a bare string
    # is not read letter by letter.
    for bad in ((), "knee", ["knee"]):
        with pytest.raises(ValidationError, match=r"non-empty tuple of joint groups.*hip_flex"):
            SamplingConfig(groups=bad)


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
    # The cost's named slices start where the model puts each (first) sensor of that name.
    first = {"com": "sp_com", "com_vel": "sp_com_vel", "torso_up": "sp_torso_up",
             "pelvis_fwd": "sp_pelvis_fwd", "feet": "sp_left_foot", "feet_vel": "sp_left_foot_vel",
             "toes": "sp_left_toes", "toes_vel": "sp_left_toes_vel", "tips": "sp_left_tip"}
    assert set(first) == set(SENSOR_SLICES)
    for key, name in first.items():
        assert int(b.sensor(name).adr[0]) == SENSOR_SLICES[key].start
    assert max(sl.stop for sl in SENSOR_SLICES.values()) == N_SENSORS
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
    np.testing.assert_allclose(db.sensordata[SENSOR_SLICES["tips"]][3:],
                               db.site_xpos[b.site("right_toe_tip").id], atol=1e-12)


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
    reset to U + offset at every bound (8 ms ticks mixed with the clip's 60 Hz frames, as the playback
    cuts them), ramped at U's rate between bounds, held after the clip's end."""
    h, ref = walk
    m, ctl, U, bounds = _controller(h, ref, every=4, frames=True)
    assert len(set(np.diff(bounds).tolist())) > 1  # irregular bounds
    rng = np.random.default_rng(3)
    knots = 0.05 * rng.standard_normal((2, ctl.cfg.knots, ctl.nh))
    dt = m.opt.timestep
    for s0, n in ((0, 60), (bounds.shape[0] - 12, 80)):  # the start, and a horizon past the end
        k0 = int(bounds[s0])
        d = mujoco.MjData(m)
        d.qpos[:] = np.asarray(ref.qpos)[min(round(k0 * dt * ref.fps), ref.n_frames - 1)]
        d.act[:ctl.nh] = U[s0]
        mujoco.mj_forward(m, d)
        state, sens = ctl.rollout(d, knots, k0, n)
        assert sens.shape == (2, n, N_SENSORS) and state.shape[:2] == (2, n)
        for r in range(2):
            e = mujoco.MjData(m)
            e.qpos[:], e.qvel[:] = d.qpos, d.qvel
            q_after = np.empty((n, m.nq))
            s_before = np.empty((n, N_SENSORS))
            s = s0
            for i in range(n):
                k = k0 + i
                if s < bounds.shape[0] and k == bounds[s]:  # a bound: the loop's target reset
                    e.act[:ctl.nh] = U[s] + ctl.offset_at(knots[r], np.array([(k - k0) * dt]))[0]
                    s += 1
                seg = s - 1
                e.ctrl[:ctl.nh] = ((U[seg + 1] - U[seg]) / ((bounds[seg + 1] - bounds[seg]) * dt)
                                   if seg + 1 < bounds.shape[0] else 0.0)
                mujoco.mj_forward(m, e)
                s_before[i] = e.sensordata
                mujoco.mj_step(m, e)
                q_after[i] = e.qpos
            np.testing.assert_allclose(state[r, :, 1:1 + m.nq], q_after, atol=1e-8)
            np.testing.assert_allclose(sens[r], s_before, atol=1e-8)
    ctl.close()


def _exact(ctl, k0: int, n: int, stride: int = 1) -> np.ndarray:
    """Sensor rows that are the reference itself at steps ``k0, k0 + stride, ...`` (``n`` rows)."""
    k = np.arange(k0, k0 + stride * n, stride)
    exact = np.zeros((1, n, N_SENSORS))
    exact[0, :, 0:3] = ctl.ref_com[k]
    exact[0, :, 3:5] = ctl.ref_com_vel[k]
    exact[0, :, 6:9] = ctl.ref_up[k]
    exact[0, :, 9:11] = ctl.ref_fwd[k]
    exact[0, :, 12:18] = ctl.ref_feet[k] + np.tile(ctl.ref_com[k], 2)
    exact[0, :, 26:30:3] = 1.0  # the toes high above the floor
    exact[0, :, 38:42:3] = 1.0  # and their tips
    return exact


def test_cost_by_hand(walk) -> None:
    h, ref = walk
    cfg = SamplingConfig(horizon_s=0.1, w_offset=2.0)
    _, ctl, _, _ = _controller(h, ref, cfg)
    n, k0 = 10, 20
    exact = _exact(ctl, k0, n)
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
    # Each of the other default terms alone, by hand (the feet moved with the COM where only the COM
    # is meant to move, so that the feet-under-COM terms read 0).
    k = np.arange(k0, k0 + n)

    def one(cols: list[int], delta: float | np.ndarray) -> float:
        e = exact.copy()
        e[0, :, cols] += delta
        return float(ctl.cost(e, zero, k0)[0])

    assert one([2, 14, 17], 0.1) == pytest.approx(cfg.w_com_z * 0.01)  # the COM 0.1 m higher
    assert one([3], 0.2) == pytest.approx(cfg.w_com_vel * 0.04)  # 0.2 m/s faster along x
    assert one([6], 0.1) == pytest.approx(cfg.w_upright * 0.01)  # the torso's up axis off by 0.1
    assert one([10], 0.1) == pytest.approx(cfg.w_heading * 0.01)  # the pelvis's forward axis off by 0.1
    # The left foot 0.1 m further ahead along x: its stride (left minus right) 0.5 * 0.01, and the
    # feet's midpoint 0.05 m off, 2 * 0.0025 split between the along- and the across-heading parts.
    sx = ctl.ref_side[k, 0]
    feet = 0.5 * 0.01 + 2.0 * 0.0025 * (1.0 - sx ** 2)
    across = cfg.w_feet_side * 2.0 * 0.0025 * sx ** 2
    assert one([12], 0.1) == pytest.approx(np.mean(cfg.w_feet * feet + across))
    ctl.close()


def test_a_longer_rollout_step_keeps_the_targets_and_the_body_on_course(walk) -> None:
    """``plan_step=2``: rollout steps of two played steps, the controls averaged over each, so the
    integrator servos' targets after each rollout step are the played rollout's to rounding, and the body
    stays within millimetres of it over 0.12 s; the played model is untouched."""
    h, ref = walk
    m, fine, U, bounds = _controller(h, ref, every=4, frames=True)
    _, coarse, _, _ = _controller(h, ref, SamplingConfig(plan_noslip=0), every=4, frames=True, plan_step=2)
    assert coarse.mp is not m and coarse.mp.opt.timestep == 2 * m.opt.timestep
    assert coarse.mp.opt.noslip_iterations == 0 and m.opt.noslip_iterations > 0
    assert fine.mp is m and coarse.H % 2 == 0 and coarse.H >= fine.H
    rng = np.random.default_rng(4)
    knots = 0.05 * rng.standard_normal((2, fine.cfg.knots, fine.nh))
    s0, n = 7, 60
    k0 = int(bounds[s0])
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(ref.qpos)[round(k0 * m.opt.timestep * ref.fps)]
    d.act[:fine.nh] = U[s0]
    mujoco.mj_forward(m, d)
    st_f, _ = fine.rollout(d, knots, k0, n)
    st_c, sens_c = coarse.rollout(d, knots, k0, n)
    assert st_c.shape[:2] == (2, n // 2) and sens_c.shape == (2, n // 2, N_SENSORS)
    with pytest.raises(ValidationError, match="plan_step"):
        coarse.rollout(d, knots, k0, n + 1)
    a = fine.act0
    np.testing.assert_allclose(st_c[:, :, a:a + fine.nh], st_f[:, 1::2, a:a + fine.nh], atol=1e-10)
    pelvis = slice(1, 4)  # after the time: the free joint's position
    assert np.max(np.abs(st_c[:, :, pelvis] - st_f[:, 1::2, pelvis])) < 5e-3
    fine.close()
    coarse.close()


def test_the_cost_reads_a_longer_rollout_step_at_its_played_steps(walk) -> None:
    """With ``plan_step=2`` row i of a rollout is played step ``k0 + 2i``: the reference at those steps
    costs nothing, the reference at every step (half as far along) does, and the offsets are read at the
    end of each rollout step."""
    h, ref = walk
    cfg = SamplingConfig(plan_step=2, horizon_s=0.1)
    _, ctl, _, _ = _controller(h, ref, cfg, plan_step=2)
    n, k0 = 10, 20
    zero = np.zeros((1, cfg.knots, ctl.nh))
    assert ctl.cost(_exact(ctl, k0, n, stride=2), zero, k0)[0] == pytest.approx(0.0, abs=1e-20)
    assert ctl.cost(_exact(ctl, k0, n), zero, k0)[0] > 1e-6
    ramp = np.zeros((1, cfg.knots, ctl.nh))
    ramp[0, 1:] = np.array([[1.0], [2.0]])  # knots at 0, 0.05, 0.1 s: the offset is tau / 0.05 s
    tau = (np.arange(n) + 1) * 2 * ctl.dt  # 4 ms to 40 ms
    expected = cfg.w_offset * ctl.nh * np.mean((tau / ctl.knot_s[1]) ** 2)
    assert ctl.cost(_exact(ctl, k0, n, stride=2), ramp, k0)[0] == pytest.approx(expected)
    ctl.close()


def test_optional_cost_terms_by_hand(walk) -> None:
    h, ref = walk
    n, k0 = 10, 20
    zero = np.zeros((1, 3, len(h.hinge_qpos)))
    # Both feet 0.1 m across the clip's heading (left of the pelvis): only w_feet_side counts, even with
    # w_feet 0 (2 * side**2 for the feet's midpoint).
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(w_feet=0.0, w_feet_side=5.0))
    e = _exact(ctl, k0, n)
    k = np.arange(k0, k0 + n)
    e[0, :, 12:14] += 0.1 * ctl.ref_side[k]
    e[0, :, 15:17] += 0.1 * ctl.ref_side[k]
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(5.0 * 2 * 0.01)
    # w_slip: a foot sliding at 1 m/s counts by the clip's stance weight of that foot (in a window of
    # one foot's stance and the other's swing, so that the two feet's weights tell them apart).
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(w_slip=2.0))
    ks = int(np.argmax(np.abs(ctl.ref_stance[:, 0] - ctl.ref_stance[:, 1]) > 0.9))
    ksl = np.arange(ks, ks + n)
    assert abs(ctl.ref_stance[ksl, 0].mean() - ctl.ref_stance[ksl, 1].mean()) > 0.5
    for foot, col in ((0, 18), (1, 21)):  # the left and the right foot's x velocity
        e = _exact(ctl, ks, n)
        e[0, :, col] = 1.0
        assert ctl.cost(e, zero, ks)[0] == pytest.approx(2.0 * ctl.ref_stance[ksl, foot].mean())
    # w_drag: the right toes at their flat height sliding at 0.5 m/s; raised 3 cm or more, nothing.
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(w_drag=4.0, w_feet=0.0, w_feet_side=0.0))
    e = _exact(ctl, k0, n)
    e[0, :, 14] = e[0, :, 17] = 1.0  # the feet bodies high too
    e[0, :, 29] = ctl.flat_z[3]
    e[0, :, 33] = 0.5
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(4.0 * 0.25)
    e[0, :, 29] = ctl.flat_z[3] + 0.03
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(0.0, abs=1e-12)
    # The foot bodies count as the toes do: the left foot at its flat height sliding at 0.5 m/s.
    e[0, :, 14] = ctl.flat_z[0]
    e[0, :, 18] = 0.5
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(4.0 * 0.25)
    # w_lift: the same sliding right toes count by the clip's swing weight of the right foot; raised, nothing.
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(w_lift=4.0, w_feet=0.0, w_feet_side=0.0))
    e = _exact(ctl, k0, n)
    e[0, :, 29] = ctl.flat_z[3]
    e[0, :, 33] = 0.5
    swing = 1.0 - ctl.ref_stance[k, 1]
    assert swing.max() > 0.5  # the window holds a right swing: something to count
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(4.0 * 0.25 * swing.mean())
    e[0, :, 29] = ctl.flat_z[3] + 0.03
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(0.0, abs=1e-12)
    # w_clear: the left toe tip 2 cm below the clip's counts by the clip's swing weight of the left foot
    # times the right foot's touch weight (the clip's right foot near the floor); as high as the clip's
    # or higher, nothing.
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(w_clear=50.0))
    e = _exact(ctl, k0, n)
    e[0, :, 38] = ctl.ref_tip_z[k, 0] - 0.02
    weight = (1.0 - ctl.ref_stance[k, 0]) * ctl.ref_touch[k, 1]
    assert weight.min() > 0.5  # a left step's swing, the right foot on the floor
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(50.0 * 0.02 ** 2 * weight.mean())
    e[0, :, 38] = ctl.ref_tip_z[k, 0]
    assert ctl.cost(e, zero, k0)[0] == pytest.approx(0.0, abs=1e-12)
    # A foot whose other foot is off the floor (its own stance, or a hop's flight) does not count.
    other_air = ctl.ref_touch[:, ::-1] < 1e-3
    assert other_air.any() and np.all(ctl.clear_weight[other_air] < 1e-3)
    # The clip's tip heights are its toe tip sites' (MuJoCo's kinematics of the smoothed clip), at step 0
    # and at frame 24 (0.4 s: step 200, a bound of the controller's every 4 steps; the clip is at 60 Hz).
    from simglove.sim.balance_ref import smooth_reference

    m = ctl.m
    qs = smooth_reference(np.asarray(ref.qpos), ref.fps, REF_SMOOTH_S)
    d = mujoco.MjData(m)
    for frame in (0, 24):
        d.qpos[:] = qs[frame]
        mujoco.mj_kinematics(m, d)
        tips = [d.site_xpos[m.site(f"{sd}_toe_tip").id, 2] for sd in ("left", "right")]
        np.testing.assert_allclose(ctl.ref_tip_z[round(frame / ref.fps / m.opt.timestep)], tips, atol=1e-9)
    assert ctl.ref_tip_z.max() - ctl.ref_tip_z.min() > 0.03  # the swings lift the tips
    # w_joint: the states' tracked hinges 0.1 rad off the clip's, a step after the sensors' row.
    _, ctl, _, _ = _controller(h, ref, SamplingConfig(w_joint=3.0))
    e = _exact(ctl, k0, n)
    state = np.zeros((1, n, ctl.act0 + ctl.nh))
    state[0][:, ctl.track_q] = ctl.ref_hinge[k + 1][:, ctl.track] + 0.1
    assert ctl.cost(e, zero, k0, state)[0] == pytest.approx(3.0 * ctl.track.shape[0] * 0.01)


def test_support_shift_of_a_circle_and_a_line_by_hand() -> None:
    # A COM 0.9 m high on a 3 m circle at 1.2 m/s: the support sits h·v²/(r·g) outside it, away from
    # the centre, less what the Gaussian's averaging of a vector turning at w takes off, exp(-(w·sigma)²/2).
    dt, r, v, h = 0.002, 3.0, 1.2, 0.9
    t = np.arange(round(12.0 / dt)) * dt
    a = v * t / r
    com = np.stack([r * np.cos(a), r * np.sin(a), np.full(t.shape, h)], axis=1)
    vel = np.stack([-v * np.sin(a), v * np.cos(a)], axis=1)
    s = support_shift(com, vel, dt)
    mid = slice(round(3.0 / dt), round(9.0 / dt))
    outward = com[mid, :2] / r
    gain = np.exp(-0.5 * (v / r * ZMP_SMOOTH_S) ** 2)
    np.testing.assert_allclose(np.sum(s[mid] * outward, axis=1), gain * h * v ** 2 / (r * GRAVITY), rtol=1e-4)
    np.testing.assert_allclose(np.sum(s[mid] * vel[mid] / v, axis=1), 0.0, atol=1e-6)
    # Along a line at constant speed: none; speeding up at 0.5 m/s²: the support behind the COM.
    line = np.stack([1.1 * t, 0 * t, np.full(t.shape, h)], axis=1)
    np.testing.assert_allclose(support_shift(line, np.stack([1.1 + 0 * t, 0 * t], 1), dt), 0.0, atol=1e-12)
    s = support_shift(line, np.stack([0.5 * t, 0 * t], 1), dt)
    np.testing.assert_allclose(s[mid], [[-h * 0.5 / GRAVITY, 0.0]] * (mid.stop - mid.start), atol=1e-9)
    assert support_shift(com[:2], vel[:2], dt).shape == (2, 2)


def test_feet_zmp_moves_the_feet_target_sideways_by_the_support_shift(walk) -> None:
    h, ref = walk
    _, plain, _, _ = _controller(h, ref, SamplingConfig(feet_zmp=0.0))
    _, half, _, _ = _controller(h, ref, SamplingConfig(feet_zmp=0.5))
    across = np.sum(support_shift(plain.ref_com, plain.ref_com_vel, plain.dt) * plain.ref_side, axis=1)
    shift = 0.5 * across[:, None] * plain.ref_side
    assert np.abs(shift).max() > 1e-3  # the walk's sway is not all averaged away: something to move
    for cols in ([0, 1], [3, 4]):
        np.testing.assert_allclose(half.ref_feet[:, cols] - plain.ref_feet[:, cols], shift, atol=1e-12)
    np.testing.assert_array_equal(half.ref_feet[:, [2, 5]], plain.ref_feet[:, [2, 5]])


def test_select_keeps_the_cheapest_or_the_mean_of_the_elite(walk) -> None:
    h, ref = walk
    rng = np.random.default_rng(1)
    K = rng.standard_normal((6, 3, 28))
    cost = np.array([5.0, 1.0, 4.0, 0.5, 3.0, 1.0])
    _, one, _, _ = _controller(h, ref, SamplingConfig(samples=6, elite=1))
    np.testing.assert_array_equal(one.select(K, cost), K[3])
    _, three, _, _ = _controller(h, ref, SamplingConfig(samples=6, elite=3))
    # The three cheapest by hand: 0.5 (3), then the tie at 1.0 (1 and 5).
    np.testing.assert_allclose(three.select(K, cost), (K[3] + K[1] + K[5]) / 3.0, atol=1e-15)
    # Two: the tie goes to the earlier candidate (1, not 5).
    _, two, _, _ = _controller(h, ref, SamplingConfig(samples=6, elite=2))
    np.testing.assert_allclose(two.select(K, cost), (K[3] + K[1]) / 2.0, atol=1e-15)


def test_plan_keeps_the_mean_of_its_elite_candidates(walk) -> None:
    h, ref = walk
    m, ctl, _, bounds = _controller(h, ref, SamplingConfig(samples=8, elite=3))
    seen = {}
    cost = ctl.cost

    def spy(sens, knots, k0, state=None):
        seen["K"], seen["c"] = knots.copy(), cost(sens, knots, k0, state)
        return seen["c"]

    ctl.cost = spy
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(ref.qpos)[0]
    mujoco.mj_forward(m, d)
    best = ctl.plan(d, int(bounds[0]))
    order = np.argsort(seen["c"], kind="stable")
    assert best == order[0]
    np.testing.assert_allclose(ctl.knots, seen["K"][order[:3]].mean(axis=0), atol=1e-15)
    # The noise is not what the cheapest candidate alone carries.
    assert np.abs(ctl.knots - seen["K"][best]).max() > 1e-6
    # The candidates: 0 the last plan shifted to now (none yet: zero), the last no offset at all, and
    # the noise between only on the joints of the configured groups.
    K = seen["K"]
    np.testing.assert_array_equal(K[0], 0.0)
    np.testing.assert_array_equal(K[-1], 0.0)
    free = ctl.mask == 0.0
    assert free.any() and (~free).any()
    np.testing.assert_array_equal(K[1:-1][..., free], 0.0)
    assert np.all(np.abs(K[1:-1][..., ~free]) > 0.0)
    # A second plan 24 ms later: candidate 0 is the kept plan read 24 ms on, by its own interpolation.
    kept, t0 = ctl.knots.copy(), ctl.plan_t
    k1 = int(bounds[0]) + 12
    ctl.plan(d, k1)
    later = ctl.offset_at(kept, ctl.knot_s + (k1 * ctl.dt - t0))
    np.testing.assert_allclose(seen["K"][0], later, atol=1e-15)
    assert np.abs(later - kept).max() > 1e-6  # the shift moved something
    np.testing.assert_array_equal(seen["K"][-1], 0.0)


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
    c = play_physical(h, ref, assist="off", balance=SamplingConfig(seed=5), seconds=0.4)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert np.abs(a.qpos - c.qpos).max() > 1e-6


@pytest.mark.parametrize("force", [(200.0, 0.0, 0.0), (-200.0, 0.0, 0.0), (0.0, 200.0, 0.0)])
def test_sampling_survives_a_200_N_push_mid_walk(force) -> None:
    h, ref = retarget_motion(builtin_walk(duration=5.0))
    rec = play_physical(h, ref, assist="off", balance=SamplingConfig(), push=(2.0, 0.2, force))
    assert _fall_time(rec) is None


def test_a_circle_leans_into_the_turn_by_the_pendulum_and_not_without_it() -> None:
    # A 3 m circle, 5 s, assist off: the whole-body lean (lean_metrics: feet to COM, across the heading)
    # against atan(v·w/g). With the feet's target at the pendulum's support (feet_zmp 1, the default)
    # the body leans by it within 30 %; with the clip's feet under the COM (0), by less than 70 %.
    from simglove.lean import lean_metrics
    from simglove.motion.probes import load_any

    h, ref = retarget_motion(load_any("probe:turn?duration=5"))
    ratio = {}
    for z in (1.0, 0.0):
        rec = play_physical(h, ref, assist="off", balance=SamplingConfig(feet_zmp=z))
        assert _fall_time(rec) is None
        lm = lean_metrics(rec.com, rec.feet, rec.fps)
        assert lm["turn_share"] > 0.5 and lm["lean_expected_deg"] > 2.0
        ratio[z] = lm["lean_ratio"]
    assert 0.7 <= ratio[1.0] <= 1.3
    assert 0.0 < ratio[0.0] < 0.7
