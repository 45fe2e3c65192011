"""Balance by predictive sampling: a model-predictive controller over the servo targets (issue 7).

About every :attr:`SamplingConfig.replan_s` the controller rolls the physics model out from the body's
current state over a short horizon, once per candidate, and keeps the mean of the few candidates
whose rollouts stay closest to the reference (predictive sampling, Howell et al. 2022, *Predictive
Sampling: Real-time Behaviour Synthesis with MuJoCo*, MJPC, which keeps the closest alone; the mean of
an elite is the cross-entropy method's update, :attr:`SamplingConfig.elite`). A candidate is a
piecewise-linear offset on the hinge targets of the legs and the trunk, :attr:`~SamplingConfig.knots`
knots over the horizon: the last plan shifted in time, that plan with Gaussian noise added, and no
offset at all (the mapped targets alone). Nothing is learned and the mapped targets stay the servo's
reference: the offsets are what balance needs, logged as ``extras["balance_offset"]`` like the balance
layer's.

The rollouts run in C on all cores (:mod:`mujoco.rollout`) and reproduce the playback loop's control:
targets reset to the mapped target plus the offset at each 8 ms tick and ramped at the mapped target's
rate in between (:func:`simglove.sim.loop.simulate`). On the played step (``plan_step=1``) they
reproduce it exactly (tested against MuJoCo stepping that control law); by default they step twice as
long (:attr:`SamplingConfig.plan_step`, the controls averaged over each step, so the targets arrive
where the played ones do; tested), which halves the plan's cost. What they do not copy is the loop's
impact sub-steps (finer steps, stiffer contact while a foot strikes): there, on the played step, the
played segment departs from the kept rollout by up to ~1 cm in 24 ms; with
``play_physical(impact_substeps=1)`` the two agree to rounding. The physics model carries the sensors
the cost reads (:data:`SENSORS_XML`).

Cost per physics step of a rollout, averaged over the horizon (``w_*`` the weights; the reference the
smoothed clip of :func:`~simglove.sim.balance_ref.balance_reference`): the whole-body COM against the
clip's COM course (horizontal, height, horizontal velocity), the torso's up axis and the pelvis's
forward axis against the clip's (upright, heading), each foot's position relative to the COM against
the clip's (the stepping pattern: stride, width, lift; in a turn moved sideways to where an inverted
pendulum on the clip's course needs its support, :func:`support_shift`), a swing foot's toe tip no lower
than the clip's (clearance) and the squared offsets (stay on the mapped targets). The physics model
plays on Coulomb's friction cone (``physics_model(..., coulomb=True)``), as playback without balance
does.
"""

from __future__ import annotations

import copy
import os

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.canonical import GRAVITY
from simglove.errors import ValidationError
from simglove.sim.balance_ref import BalanceReference, smooth_reference
from simglove.sim.model import target_rates
from simglove.sim.sampling_config import (  # noqa: F401 (re-exported: the controller's configuration)
    DRAG_BAND_M,
    N_SENSORS,
    OFFSET_GROUPS,
    SENSOR_SLICES,
    SENSORS_XML,
    ZMP_SMOOTH_S,
    SamplingConfig,
)

F = NDArray[np.float64]


def _per_step(values: F, bound_t: F, step_t: F) -> F:
    """Rows of ``values (B, ...)`` at the bounds' times, linearly interpolated to ``step_t (S,)``."""
    flat = values.reshape(values.shape[0], -1)
    out = np.empty((step_t.shape[0], flat.shape[1]))
    for i in range(flat.shape[1]):
        out[:, i] = np.interp(step_t, bound_t, flat[:, i])
    return out.reshape(step_t.shape[0], *values.shape[1:])


def support_shift(com: F, com_vel: F, dt: float) -> F:
    """``(n, 2)`` horizontal shift (m) of the support relative to the COM that an inverted pendulum
    following the course ``com (n, 3)`` (m) with horizontal velocity ``com_vel (n, 2)`` (m/s), sampled
    every ``dt`` s, needs: ``-(h/g)·a``, with ``a`` the velocity's slope averaged over
    :data:`ZMP_SMOOTH_S` and ``h`` the COM's height over the floor (z = 0)."""
    from scipy.ndimage import gaussian_filter1d

    if com.shape[0] < 3:
        return np.zeros((com.shape[0], 2))
    acc = gaussian_filter1d(np.gradient(com_vel, dt, axis=0), ZMP_SMOOTH_S / dt, axis=0, mode="nearest")
    return -(com[:, 2:3] / GRAVITY) * acc


def reference_axes(m: mujoco.MjModel, qpos: F) -> tuple[F, F, F, F]:
    """``(T, 3)`` torso up (z) axis, ``(T, 3)`` pelvis forward (x) axis, ``(T, 2)`` left / right toe
    body heights (m) and ``(T, 2)`` left / right toe tip site heights (m) of the poses ``qpos (T, nq)``."""
    d = mujoco.MjData(m)
    torso, pelvis = m.body("torso").id, m.body("pelvis").id
    toes = [m.body(f"{sd}_toes").id for sd in ("left", "right")]
    tips = [m.site(f"{sd}_toe_tip").id for sd in ("left", "right")]
    up = np.empty((qpos.shape[0], 3))
    fwd = np.empty((qpos.shape[0], 3))
    toes_z = np.empty((qpos.shape[0], 2))
    tips_z = np.empty((qpos.shape[0], 2))
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        up[t] = d.xmat[torso][[2, 5, 8]]
        fwd[t] = d.xmat[pelvis][[0, 3, 6]]
        toes_z[t] = d.xpos[toes, 2]
        tips_z[t] = d.site_xpos[tips, 2]
    return up, fwd, toes_z, tips_z


class SamplingController:
    """Plans and returns the hinge target offsets (actuator order, rad) at each playback tick
    (:meth:`offsets`, the loop's controller interface).

    Args:
        humanoid: the humanoid (joint groups).
        m: the physics model with :data:`SENSORS_XML` (``physics_model(..., sensors=True)``).
        ref: the reference at the playback's bounds (``fi``), with ``qtgt`` and ``fps``.
        U: ``(B, nh)`` mapped hinge targets at the bounds (actuator order, rad), as the loop plays them.
        bounds: ``(B,)`` physics step of each bound.
        cfg: the configuration.
    """

    def __init__(self, humanoid: Humanoid, m: mujoco.MjModel, ref: BalanceReference, U: F,
                 bounds: NDArray[np.int64], cfg: SamplingConfig | None = None) -> None:
        from simglove.canonical import joint

        self.cfg = c = cfg or SamplingConfig()
        if m.nsensordata != N_SENSORS:
            raise ValidationError(f"the sampling controller needs the physics model's {N_SENSORS} sensors "
                                  f"(physics_model(..., sensors=True)); this one has {m.nsensordata}")
        if ref.qtgt is None or ref.fi is None:
            raise ValidationError("the sampling controller needs a reference made with qtgt and fi")
        self.m = m
        self.dt = dt = float(m.opt.timestep)
        self.nh = nh = U.shape[1]
        self.bounds = np.asarray(bounds, dtype=np.int64)
        self.U = U
        self.n_steps = n = int(self.bounds[-1])
        rate = target_rates(U, self.bounds, dt)
        # The loop's per-step target rate: that of the segment each step is in.
        self.seg_of_step = np.searchsorted(self.bounds, np.arange(n), side="right") - 1
        self.step_rate = rate[self.seg_of_step]
        self.is_bound = np.zeros(n + 1, dtype=bool)
        self.is_bound[self.bounds] = True
        bt, st = self.bounds * dt, np.arange(n + 1) * dt
        # The clip as the course, feet and stance were taken from: smoothed by ref.smooth_s.
        qs = smooth_reference(ref.qtgt, ref.fps, ref.smooth_s) if ref.smooth_s > 0 else ref.qtgt
        up, fwd, toes_z, tips_z = reference_axes(m, qs)
        # Flat heights (m) of the left / right foot and toe bodies: the clip's 5th percentile.
        self.flat_z = np.concatenate([ref.foot_z0, np.percentile(toes_z, 5, axis=0)])
        from simglove.sim.reference import _lerp_rows

        self.ref_com = _per_step(ref.com, bt, st)
        self.ref_com_vel = _per_step(ref.com_vel[:, :2], bt, st)
        self.ref_up = _per_step(_lerp_rows(up, ref.fi), bt, st)
        self.ref_fwd = _per_step(_lerp_rows(fwd, ref.fi)[:, :2], bt, st)
        self.ref_feet = _per_step(ref.foot - ref.com[:, None, :], bt, st).reshape(n + 1, 6)
        self.ref_stance = _per_step(ref.stance, bt, st)
        # w_clear's weight of each foot: its swing weight times the other foot's touch weight (the clip's
        # other foot near the floor): a step's swing, not a hop's or a run's flight, where the body may
        # jump lower than the clip.
        self.ref_tip_z = _per_step(_lerp_rows(tips_z, ref.fi), bt, st)
        self.ref_touch = _per_step(ref.touch, bt, st)
        self.clear_weight = (1.0 - self.ref_stance) * self.ref_touch[:, ::-1]
        # The clip's across-the-heading horizontal unit vector (left of the pelvis's forward axis).
        f = self.ref_fwd / np.maximum(np.linalg.norm(self.ref_fwd, axis=1, keepdims=True), 1e-9)
        self.ref_side = np.stack([-f[:, 1], f[:, 0]], axis=1)
        if c.feet_zmp > 0:  # across the heading only: the turn's part (the clip's own speed changes stay)
            across = np.sum(support_shift(self.ref_com, self.ref_com_vel, dt) * self.ref_side, axis=1)
            shift = c.feet_zmp * across[:, None] * self.ref_side
            self.ref_feet[:, [0, 1]] += shift
            self.ref_feet[:, [3, 4]] += shift
        hq = np.asarray(humanoid.hinge_qpos)
        self.ref_hinge = _per_step(_lerp_rows(qs[:, hq], ref.fi), bt, st)  # hinge order
        self.mask = np.array([1.0 if joint(_joint_of(m, a)).group in c.groups else 0.0 for a in range(nh)])
        # The offset groups' hinges, in hinge order, and their place in the full physics state.
        act = np.asarray(humanoid.actuator_of_hinge)
        self.track = np.flatnonzero(self.mask[act] > 0)
        self.track_q = 1 + hq[self.track]
        # The horizon in played steps, a whole number of rollout steps (plan_step played steps each).
        self.f = f = c.plan_step
        self.H = f * int(np.ceil(max(2, int(np.ceil(c.horizon_s / dt))) / f))
        self.mp = m  # the rollouts' model: the played one, or a copy on a longer step / other no-slip
        if f > 1 or c.plan_noslip is not None:
            self.mp = copy.copy(m)
            self.mp.opt.timestep = f * dt
            if c.plan_noslip is not None:
                self.mp.opt.noslip_iterations = c.plan_noslip
        self.knot_s = np.linspace(0.0, self.H * dt, c.knots)
        self.knots = np.zeros((c.knots, nh))
        self.plan_t = 0.0
        self.next_plan = 0.0
        self.rng = np.random.default_rng(c.seed)
        threads = c.threads or os.cpu_count() or 1
        self.threads = threads
        self.datas = [mujoco.MjData(self.mp) for _ in range(threads)]
        self.pool = rollout.Rollout(nthread=threads) if threads > 1 else None
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state = np.empty(mujoco.mj_stateSize(m, self.spec))
        # The activations' place in the full physics state: after time, qpos and qvel.
        self.act0 = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS
                                        | mujoco.mjtState.mjSTATE_QVEL)
        self.n_plans = 0
        self.last_cost = np.nan

    def close(self) -> None:
        """Stop the rollout threads (``play_physical`` does when it returns or raises)."""
        if self.pool is not None:
            self.pool.close()
            self.pool = None

    # --- the candidates' controls ---------------------------------------------------------------------

    def offset_at(self, knots: F, tau: F) -> F:
        """``(..., n, nh)`` offsets of ``knots (..., K, nh)`` at times ``tau (n,)`` after the plan (s);
        held at the last knot beyond the horizon."""
        ks = self.knot_s
        tau = np.clip(tau, 0.0, ks[-1])
        i = np.clip(np.searchsorted(ks, tau, side="right") - 1, 0, ks.shape[0] - 2)
        a = ((tau - ks[i]) / (ks[i + 1] - ks[i]))[:, None]
        return knots[..., i, :] * (1.0 - a) + knots[..., i + 1, :] * a

    def controls(self, knots: F, k0: int, n: int) -> tuple[F, F]:
        """Rollout controls ``(R, n, nu)`` of candidates ``knots (R, K, nh)`` from physics step ``k0``
        (a bound) over ``n`` steps, and ``(R, nh)`` the targets they start at, as the loop plays them:
        the target reset to ``U + offset`` at each bound (the offset of the bound's time) and ramped at
        ``U``'s rate in between."""
        R = knots.shape[0]
        ks = np.arange(k0, k0 + n)
        inside = ks < self.n_steps
        rate = np.zeros((R, n, self.m.nu))
        rate[:, inside, :self.nh] = self.step_rate[ks[inside]]
        # A bound at step k + 1 changes the offset: the step before it carries the jump.
        nxt = ks + 1
        jump = np.flatnonzero((nxt <= self.n_steps) & self.is_bound[np.minimum(nxt, self.n_steps)])
        bound_steps = np.concatenate([[0], jump + 1])
        off = self.offset_at(knots, bound_steps * self.dt)  # (R, nb, nh)
        rate[:, jump, :self.nh] += (off[:, 1:] - off[:, :-1]) / self.dt
        s0 = int(np.searchsorted(self.bounds, k0))
        return rate, self.U[min(s0, self.U.shape[0] - 1)] + off[:, 0]

    def cost(self, sens: F, knots: F, k0: int, state: F | None = None) -> F:
        """``(R,)`` mean cost per rollout step of rollouts ``sens (R, n, N_SENSORS)`` from played step
        ``k0`` (row i at played step ``k0 + f·i``, ``f`` the :attr:`~SamplingConfig.plan_step`); ``state
        (R, n, nstate)``, the full physics states, for ``w_joint``."""
        c, f = self.cfg, self.f
        n = sens.shape[1]
        # Row i of the sensors is the state at played step k0 + f·i (mj_rollout records them before it
        # steps); row i of the states is the state after that rollout step (f played steps).
        k = np.minimum(np.arange(k0, k0 + f * n, f), self.n_steps)
        k1 = np.minimum(k + f, self.n_steps)
        S = SENSOR_SLICES
        com, vel = sens[..., S["com"]], sens[..., S["com_vel"]][..., :2]
        up, fwd, feet = sens[..., S["torso_up"]], sens[..., S["pelvis_fwd"]][..., :2], sens[..., S["feet"]]
        feet_vel, toes, toes_vel = sens[..., S["feet_vel"]], sens[..., S["toes"]], sens[..., S["toes_vel"]]
        e_xy = np.sum((com[..., :2] - self.ref_com[k, :2]) ** 2, axis=-1)
        e_z = (com[..., 2] - self.ref_com[k, 2]) ** 2
        e_v = np.sum((vel - self.ref_com_vel[k]) ** 2, axis=-1)
        e_up = np.sum((up - self.ref_up[k]) ** 2, axis=-1)
        e_fwd = np.sum((fwd - self.ref_fwd[k]) ** 2, axis=-1)
        # Feet relative to the COM, split: the feet's own pattern (left minus right: stride, width), the
        # feet's midpoint under the COM along the heading and in height (w_feet), and across the heading
        # (w_feet_side: where the COM leans over its feet in a turn).
        dl = feet[..., 0:3] - com - self.ref_feet[k, 0:3]
        dr = feet[..., 3:6] - com - self.ref_feet[k, 3:6]
        mid = 0.5 * (dl + dr)
        side = mid[..., 0] * self.ref_side[k, 0] + mid[..., 1] * self.ref_side[k, 1]
        e_feet = 0.5 * np.sum((dl - dr) ** 2, axis=-1) + 2.0 * (np.sum(mid ** 2, axis=-1) - side ** 2)
        per_step = (c.w_com * e_xy + c.w_com_z * e_z + c.w_com_vel * e_v + c.w_upright * e_up
                    + c.w_heading * e_fwd + c.w_feet * e_feet + c.w_feet_side * 2.0 * side ** 2)
        if c.w_slip > 0:
            fv = feet_vel.reshape(*sens.shape[:2], 2, 3)[..., :2]
            per_step = per_step + c.w_slip * np.sum(self.ref_stance[k] * np.sum(fv ** 2, axis=-1), axis=-1)
        if c.w_drag > 0:
            z = np.concatenate([feet[..., 2::3], toes[..., 2::3]], axis=-1)  # (R, n, 4)
            low = _near_floor(z, self.flat_z)
            v = np.concatenate([feet_vel, toes_vel], axis=-1).reshape(*z.shape, 3)
            per_step = per_step + c.w_drag * np.sum(low * np.sum(v[..., :2] ** 2, axis=-1), axis=-1)
        if c.w_lift > 0:
            z = toes[..., 2::3]  # (R, n, 2)
            low = _near_floor(z, self.flat_z[2:])
            v = toes_vel.reshape(*z.shape, 3)[..., :2]
            swing = 1.0 - self.ref_stance[k]
            per_step = per_step + c.w_lift * np.sum(swing * low * np.sum(v ** 2, axis=-1), axis=-1)
        if c.w_clear > 0:
            deficit = np.maximum(self.ref_tip_z[k] - sens[..., S["tips"]][..., 2::3], 0.0)  # (R, n, 2)
            per_step = per_step + c.w_clear * np.sum(self.clear_weight[k] * deficit ** 2, axis=-1)
        if c.w_joint > 0 and state is not None:
            e_q = state[..., self.track_q] - self.ref_hinge[k1][:, self.track]
            per_step = per_step + c.w_joint * np.sum(e_q ** 2, axis=-1)
        tau = (np.arange(n) + 1) * f * self.dt
        e_off = np.sum(self.offset_at(knots, tau) ** 2, axis=-1)
        return per_step.mean(axis=1) + c.w_offset * e_off.mean(axis=1)

    # --- planning -------------------------------------------------------------------------------------

    def rollout(self, d: mujoco.MjData, knots: F, k0: int, n: int) -> tuple[F, F]:
        """Full physics states ``(R, n / f, nstate)`` and sensor data ``(R, n / f, N_SENSORS)`` of the
        candidates ``knots (R, K, nh)`` rolled out from ``d`` (at physics step ``k0``, a bound) for ``n``
        played steps (a multiple of ``f``, :attr:`~SamplingConfig.plan_step`), in rollout steps of ``f``
        played steps, the controls averaged over each; the assist's controls held at the last tick's
        values (the loop sets this tick's after planning; it matters only with the assist on)."""
        if n % self.f:
            raise ValidationError(f"a rollout of {n} played steps is not a whole number of rollout steps "
                                  f"of {self.f} (SamplingConfig.plan_step)")
        mujoco.mj_getState(self.m, d, self.state, self.spec)
        rate, start = self.controls(knots, k0, n)
        rate[:, :, self.nh:] = d.ctrl[self.nh:]
        if self.f > 1:  # an integrator's target moves by rate · dt: the mean rate over f steps of dt
            rate = rate.reshape(rate.shape[0], n // self.f, self.f, rate.shape[2]).mean(axis=2)
        init = np.repeat(self.state[None], knots.shape[0], axis=0)
        init[:, self.act0:self.act0 + self.nh] = start
        nc = n // self.f
        if self.pool is not None:
            return self.pool.rollout(self.mp, self.datas, init, rate, nstep=nc)
        return rollout.rollout(self.mp, self.datas[0], init, rate, nstep=nc)

    def plan(self, d: mujoco.MjData, k0: int) -> int:
        """One plan from ``d`` at physics step ``k0`` (a bound); returns the cheapest candidate's index
        (0 the shifted plan, ``samples - 1`` no offset; the kept plan is :meth:`select`'s)."""
        c = self.cfg
        t = k0 * self.dt
        shifted = self.offset_at(self.knots, self.knot_s + (t - self.plan_t))
        K = np.repeat(shifted[None], c.samples, axis=0)
        K[1:-1] += c.sigma * self.rng.standard_normal(K[1:-1].shape) * self.mask
        K[-1] = 0.0
        state, sens = self.rollout(d, K, k0, self.H)
        cost = self.cost(sens, K, k0, state)
        best = int(np.argmin(cost))
        self.knots, self.plan_t, self.last_cost = self.select(K, cost), t, float(cost[best])
        self.n_plans += 1
        return best

    def select(self, K: F, cost: F) -> F:
        """The kept plan ``(knots, nh)`` from the candidates ``K (R, knots, nh)`` of costs ``cost (R,)``:
        the mean of the :attr:`~SamplingConfig.elite` cheapest (ties in candidate order; with 1 the
        cheapest itself, exactly)."""
        return K[np.argsort(cost, kind="stable")[:self.cfg.elite]].mean(axis=0)

    def offsets(self, d: mujoco.MjData, s: int, tick_s: float) -> F:
        """The offsets ``(nh,)`` at bound ``s`` (planning first when a plan is due)."""
        k0 = int(self.bounds[s])
        t = k0 * self.dt
        if t >= self.next_plan - 1e-9 and k0 < self.n_steps:
            self.plan(d, k0)
            self.next_plan = t + self.cfg.replan_s
        return self.offset_at(self.knots, np.array([t - self.plan_t]))[0]


def _near_floor(z: F, flat_z: F) -> F:
    """Weights in [0, 1] of body heights ``z (..., b)`` against their flat heights ``flat_z (b,)`` (m):
    1 within :data:`DRAG_BAND_M`, falling linearly to 0 at 2 cm above that (``w_drag``, ``w_lift``)."""
    return np.clip((flat_z + DRAG_BAND_M + 0.02 - z) / 0.02, 0.0, 1.0)


def _joint_of(m: mujoco.MjModel, actuator: int) -> str:
    """The name of the joint that actuator ``actuator`` drives."""
    return m.joint(int(m.actuator_trnid[actuator, 0])).name
