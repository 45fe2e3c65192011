"""The stepping loop of physical playback (:func:`simulate`, called by
:func:`simglove.sim.physical.play_physical` once the targets are prepared): segments of physics steps
between control ticks, the assist, falls, numerics, the balance layer or the swing feedback, and the
recording."""

from __future__ import annotations

import time

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.errors import SimulationError
from simglove.motion.rotations import quat_rotate
from simglove.sim.assist import ASSIST_ACTUATORS, GRAVITY, AssistConfig, RootAssist
from simglove.sim.balance import BalanceController
from simglove.sim.condition import SwingFeedback
from simglove.sim.falls import MAX_SPEED, FallDetector, check_numerics, tilt_from_xmat
from simglove.sim.impact import IMPACT_SUBSTEPS, ImpactSteps
from simglove.sim.model import target_rates
from simglove.sim.record import Recording
from simglove.sim.reference import CONTACT_TOUCH_M, feet_from, foot_geometry
from simglove.sim.sampling import SamplingController

F = NDArray[np.float64]

#: After a fall, keep simulating this long (s) so the video shows it, then stop.
AFTER_FALL_S = 0.5


def simulate(
    humanoid: Humanoid, m: mujoco.MjModel, d: mujoco.MjData, cfg: AssistConfig, bounds: NDArray[np.int64],
    U: F, root_q: F, root_v: F, tilt_ref: F, rec_step: NDArray[np.int64], fps: float,
    stop_on_fall: bool, progress: bool, floor: F, t_start: float,
    ctl: BalanceController | SamplingController | SwingFeedback | None = None,
    push: tuple[float, float, tuple[float, float, float]] | None = None,
    impact_substeps: int = IMPACT_SUBSTEPS,
) -> Recording:
    """The stepping loop of :func:`play_physical`.

    ``bounds`` cut the steps into segments (frame records, and ticks at most :data:`CONTROL_DT`
    apart); ``U``, ``root_q``, ``root_v`` and ``tilt_ref`` hold the hinge targets, the assist's target
    and the reference trunk tilt at each bound. Per segment: the targets are reset to ``U`` at its start
    and ramped to ``U`` at its end (the integrator actuators, :func:`physics_model`); numerics, falls and
    the assist are updated; at a record the frame is stored; MuJoCo runs the segment's steps in one call
    (``impact_substeps`` times finer while a foot strikes the floor, :mod:`simglove.sim.impact`).
    """
    dt = float(m.opt.timestep)
    T = rec_step.shape[0]
    nh = U.shape[1]
    pelvis = m.body("pelvis").id
    torso = m.body("torso").id
    first = m.actuator(ASSIST_ACTUATORS[0]).id
    helper = RootAssist(cfg, float(np.sum(m.body_mass)), first)
    use_assist = helper.enabled
    auto = cfg.mode == "auto"
    falls = FallDetector()
    geoms, sizes = foot_geometry(humanoid, m)
    impacts = ImpactSteps(m, geoms, sizes, impact_substeps)
    ex_fine = np.zeros(T)
    ex_cov = np.zeros(T)
    n_steps = int(bounds[-1])
    seg_len = np.diff(bounds, append=bounds[-1])
    rate = target_rates(U, bounds, dt)

    out_q = np.empty((T, m.nq))
    out_v = np.empty((T, m.nv))
    out_x = np.empty((T, m.nbody, 3))
    out_gp = np.empty((T, m.ngeom, 3))
    out_gm = np.empty((T, m.ngeom, 9))
    out_com = np.empty((T, 3))
    ex_force = np.zeros((T, 3))
    ex_torque = np.zeros((T, 3))
    ex_weight = np.zeros(T)
    ex_af = np.zeros((T, nh))
    ex_tilt = np.zeros(T)
    ex_fallen = np.zeros(T)
    ex_wall = np.zeros(T)
    ctrl = d.ctrl[:nh]
    target = d.act[:nh]
    qpos, qvel = d.qpos, d.qvel
    xpos, gxpos, gxmat, scom = d.xpos, d.geom_xpos, d.geom_xmat, d.subtree_com
    hinge_force = d.actuator_force[:nh]
    xmat_torso = d.xmat[torso]
    warn = d.warning.number
    no_warning = bytes(warn.nbytes)
    af = d.actuator_force[first:first + 6]
    w = helper.weight
    tilt = prev_tilt = tilt_from_xmat(xmat_torso)
    stop_at = n_steps
    after_fall = int(np.rint(AFTER_FALL_S / dt))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=T, desc="physics", unit="frame", leave=False)
    j = 0
    next_rec = int(rec_step[0])
    rec_list = [*rec_step.tolist(), -1]
    is_rec = np.isin(bounds, rec_step)
    mg = float(np.sum(m.body_mass)) * GRAVITY
    frame_s = 1.0 / fps
    root_z = root_q[:, 2].tolist()
    tilt_ref_l = tilt_ref.tolist()
    step1 = mujoco.mj_step1
    fwd_act = mujoco.mj_fwdActuation
    norm = mujoco.mju_norm
    prev_k = 0
    ex_bal = np.zeros((T, nh)) if ctl is not None else None
    off = zero_off = np.zeros(nh)
    for s, (k, n) in enumerate(zip(bounds.tolist(), seg_len.tolist(), strict=True)):
        split = k == next_rec
        if split:
            step1(m, d)  # kinematics and contacts of the state about to be recorded
        # Control tick (every segment start).
        tick_s = max(k - prev_k, 1) * dt
        prev_k = k
        if ctl is not None and (o := ctl.offsets(d, s, tick_s)) is not None:
            off = o
            target[:] = U[s] + off
        else:
            off = zero_off
            target[:] = U[s]
        ctrl[:] = rate[s]
        if push is not None:
            on = push[0] <= k * dt < push[0] + push[1]
            d.xfrc_applied[pelvis, :3] = push[2] if on else 0.0
        if warn.tobytes() != no_warning:
            check_numerics(d, k * dt)
        tilt = tilt_from_xmat(xmat_torso)
        if falls.update(k * dt, qpos[2], root_z[s], tilt) and stop_on_fall:
            stop_at = min(stop_at, k + after_fall)
        if use_assist:
            if auto:
                risk = helper.risk(tilt, (tilt - prev_tilt) / tick_s, tilt_ref_l[s], qpos[2], qvel[2],
                                   root_z[s])
                w = helper.schedule(risk, tick_s)
            helper.apply(m, d, root_q[s], root_v[s])
        prev_tilt = tilt
        if split:
            # The forces of this tick's targets and assist (mj_step2 computes them again, the same):
            # without it the record would log the previous step's.
            fwd_act(m, d)
            if not norm(qvel) < MAX_SPEED:  # NaN fails too
                check_numerics(d, k * dt)
            out_q[j] = qpos
            out_v[j] = qvel
            out_x[j] = xpos
            out_gp[j] = gxpos
            out_gm[j] = gxmat
            out_com[j] = scom[pelvis]
            ex_force[j] = af[:3]
            ex_torque[j] = af[3:]  # pelvis frame; turned to the world frame after the loop
            ex_weight[j] = w
            ex_tilt[j] = tilt
            if use_assist and falls.held(k * dt, af[2] / mg, frame_s) and stop_on_fall:
                stop_at = min(stop_at, k + after_fall)
            ex_fallen[j] = falls.code
            ex_af[j] = hinge_force
            if ex_bal is not None and off is not zero_off:  # ex_bal starts at zero
                ex_bal[j] = off
            ex_wall[j] = time.perf_counter() - t_start
            j += 1
            next_rec = rec_list[j]
            if bar is not None:
                bar.update(1)
            if j == T or k >= stop_at:
                break
        if n > 0:  # this segment is in frame j - 1
            c0 = impacts.covered
            nf = impacts.advance(d, k * dt, n, split)
            if nf:
                ex_fine[max(j - 1, 0)] += nf
                ex_cov[max(j - 1, 0)] += impacts.covered - c0
    if bar is not None:
        bar.close()
    if warn.tobytes() != no_warning:
        check_numerics(d, n_steps * dt)
    n = j
    if not np.all(np.isfinite(out_q[:n])):
        raise SimulationError("physics produced NaN/inf in the recorded state")
    feet = feet_from(out_gp[:n, geoms], out_gm[:n, geoms], sizes)
    ex_torque[:n] = quat_rotate(out_q[:n, 3:7], ex_torque[:n])  # the assist torque in the world frame
    extras = {
        "assist_force": ex_force[:n], "assist_torque": ex_torque[:n], "assist_weight": ex_weight[:n],
        "assist_active": (ex_weight[:n] > 0).astype(np.float64),
        "target": U[is_rec][:n].copy(), "actuator_force": ex_af[:n],
        # A foot touches when a corner reaches the floor (MuJoCo's box-plane contacts start at z = 0).
        "contact": (feet[..., 2].min(axis=2) <= CONTACT_TOUCH_M).astype(np.float64),
        "trunk_tilt": ex_tilt[:n], "fallen": ex_fallen[:n], "floor": floor[:n].copy(),
        "qvel": out_v[:n], "wall_s": ex_wall[:n], "fine_steps": ex_fine[:n],
        "fine_covered": ex_cov[:n],
    }
    if ex_bal is not None:
        extras["clearance_offset" if isinstance(ctl, SwingFeedback) else "balance_offset"] = ex_bal[:n]
    return Recording(out_q[:n], fps, out_x[:n], feet, out_com[:n], "physical", extras)
