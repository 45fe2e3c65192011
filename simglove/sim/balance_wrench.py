"""``BalanceConfig(mode="wrench")``'s tick of the balance layer (:class:`WrenchMode`, a mixin of
:class:`~simglove.sim.balance.BalanceController`): the desired centroidal wrench, distributed over the
simulated contact points (:mod:`simglove.sim.wrench`) as leg torques replacing the feed-forward, plus
the swing-hip placement shared with ``simbicon``.

The distribution and the leg torques run in :class:`~simglove.sim.wrench_tick.WrenchTick` (preallocated
buffers, MuJoCo's motion dofs and Cholesky solve: ~10× cheaper than the reference functions
:func:`~simglove.sim.wrench.distribute_wrench`, :meth:`~simglove.sim.wrench.WrenchDistributor.leg_torques`
and :meth:`~simglove.sim.wrench.WrenchDistributor.gravity_torques`, which it agrees with to rounding).
``fast=False`` (:meth:`_init_wrench`) plays with the reference functions instead (the tests compare the
two); a model whose world holds more than the humanoid's tree does so too (``cdof`` is about the
humanoid's COM, the wrench about the world's).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.sim.wrench import GRAVITY, SWING_LIFT_M, WrenchDistributor, distribute_wrench
from simglove.sim.wrench_tick import WrenchTick, index_runs

F = NDArray[np.float64]


class WrenchMode:
    """``BalanceConfig(mode="wrench")``'s part of :class:`~simglove.sim.balance.BalanceController` (a
    mixin: it uses the controller's state and its shared ``_sim_stance``, ``_trunk_torque`` and
    ``_swing_placement``)."""

    def _init_wrench(self, humanoid, m: mujoco.MjModel, tau_ff: F | None, fast: bool = True) -> None:
        from simglove.canonical import SIDES

        c = self.cfg
        self.mass = float(np.sum(m.body_mass))
        self.wleg_j = np.array([[m.joint(f"{sd}_{k}").id for k in
                                 ("hip_flex", "hip_add", "hip_rot", "knee", "ankle_flex", "ankle_inv", "toe")]
                                for sd in SIDES])  # (2, 7)
        self.wleg_a = np.vectorize(self.act_of_joint.get)(self.wleg_j).reshape(-1)
        # The leg actuators' runs of consecutive indices, as views of self.off (MuJoCo's vector addition
        # on views costs less than NumPy's fancy-indexed +=).
        self.wleg_runs = [(self.off[a], b) for a, b in index_runs(self.wleg_a)]
        self.wd = WrenchDistributor(m, humanoid.foot_geoms, SIDES, self.wleg_j)
        self.inv_kp_wleg = 1.0 / self.kp[self.wleg_a]
        # The playback's feed-forward (B, nh) in actuator order, N·m, which the contact torques replace
        # on the legs; None: there is none (feedforward="off").
        self.tau_ff = None if tau_ff is None else np.asarray(tau_ff)[:, self.wleg_a]
        self.ff_off = None if tau_ff is None else self.tau_ff * self.inv_kp_wleg  # as target offsets, rad
        self.vz = 0.0
        self.prev_z: float | None = None
        self.foot_z0_arr = np.asarray(self.foot_z0)
        self.hover_m = 0.005
        root = int(m.body_rootid[self.wd.jbody[0]])
        one_tree = float(m.body_subtreemass[0]) == float(m.body_subtreemass[root])
        self.tick = (WrenchTick(m, self.wd, c.mu, reg=c.w_reg, hover_m=self.hover_m,
                                torque_weight=c.torque_weight, force_xy_weight=c.w_fxy_weight,
                                yaw_weight=c.w_yaw_weight, scale=self.inv_kp_wleg)
                     if fast and one_tree else None)
        self._sel: NDArray[np.int64] | None = None
        self._ref_last: tuple[F, F, F] = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(6))
        self._wdes: tuple[float, ...] = (0.0,) * 6
        self._low = (0.0, 0.0)

    # Diagnostics of the last tick (tests): the contact points used, their forces, the wrench they
    # achieve and the one asked (force N, torque N·m about the COM).
    @property
    def last_points(self) -> F:
        if self.tick is None or self._sel is None:
            return self._ref_last[0]
        return self.tick.pts[self._sel].copy()

    @property
    def last_force(self) -> F:
        return self._ref_last[1] if self.tick is None or self._sel is None else self.tick.forces

    @property
    def last_wrench(self) -> F:
        return self._ref_last[2] if self.tick is None or self._sel is None else self.tick.wrench

    @property
    def last_wrench_des(self) -> F:
        return np.array(self._wdes)

    def _offsets_wrench(self, d: mujoco.MjData, s_ff: int, tick_s: float, s: int | None = None) -> F:
        """The desired centroidal wrench distributed over the simulated contact points, as leg torques
        replacing the feed-forward, plus the swing-hip placement of ``simbicon``. ``s_ff``: the
        segment (feed-forward row); ``s``: the reference row (the warped clock's, else ``s_ff``)."""
        if s is None:
            s = s_ff
        r, c, off = self.ref, self.cfg, self.off
        com = d.subtree_com[0]
        cx, cy, cz = com.tolist()
        rvx, rvy, rvz = self.com_vel_l[s]
        if self.prev_com is None:
            self.vx, self.vy, self.vz = rvx, rvy, rvz
        elif tick_s > 0:
            a = min(1.0, tick_s / 0.02)
            self.vx += a * ((cx - self.prev_com[0]) / tick_s - self.vx)
            self.vy += a * ((cy - self.prev_com[1]) / tick_s - self.vy)
            self.vz += a * ((cz - float(self.prev_z)) / tick_s - self.vz)
        self.prev_com = (cx, cy)
        self.prev_z = cz
        st0, st1 = self.stance[s]
        f0, f1, sw0, sw1 = self._sim_stance(d, st0, st1)
        mujoco.mju_copy(off, self.base[s])
        tw = self._trunk_torque(d, s, c.w_yaw_scale)
        rcx, rcy, rcz = self.com_l[s]
        dvx, dvy = self.vx - rvx, self.vy - rvy
        tot = sw0 + sw1
        if c.w_relative and tot > 0:
            rf = r.foot[s]
            w0, w1 = sw0 / tot, sw1 / tot
            dx = cx - (w0 * f0[0] + w1 * f1[0]) - (rcx - (w0 * rf[0, 0] + w1 * rf[1, 0]))
            dy = cy - (w0 * f0[1] + w1 * f1[1]) - (rcy - (w0 * rf[0, 1] + w1 * rf[1, 1]))
        else:
            dx, dy = cx - rcx, cy - rcy
        ax_, ay_ = -c.w_kp * dx - c.w_kd * dvx, -c.w_kp * dy - c.w_kd * dvy
        na = math.hypot(ax_, ay_)
        if na > c.w_amax:
            ax_, ay_ = ax_ * c.w_amax / na, ay_ * c.w_amax / na
        az_ = c.w_z_kp * (rcz - cz) + c.w_z_kd * (rvz - self.vz)
        az_ = min(max(az_, -0.8 * GRAVITY), 1.0 * GRAVITY)
        ms = self.mass
        fdes = (ms * ax_, ms * ay_, ms * (GRAVITY + az_))
        ts = c.w_torque_scale
        t0, t1, t2 = tw.tolist()
        tdes = (t0 * ts, t1 * ts, t2 * ts)
        self._wdes = fdes + tdes
        pw = None
        if c.w_pitch_weight is not None:
            nv = math.hypot(rvx, rvy)
            if nv > 0.2:
                pw = (rvx / nv, rvy / nv, c.w_pitch_weight)
        leg = self._contact_offsets(d, s, s_ff, com, fdes, tdes, pw)
        for dst, src in self.wleg_runs:  # off[wleg_a] += leg
            mujoco.mju_addTo(dst, leg[src])
        if c.trunk_hips > 0 and tot > 0:
            ax = d.xaxis[self.leg_flat]
            th = -(ax[self.hip_rows] @ tw) * c.trunk_hips
            wv = np.repeat([sw0 / tot, sw1 / tot], 3)
            off[self.leg_act[self.hip_rows]] += wv * th * self.inv_kp_leg[self.hip_rows]
        return self._feet_and_clamp(d, s, f0, f1, (sw0, sw1), (st0, st1), cx, cy, dvx, dvy)

    def _contact_offsets(self, d: mujoco.MjData, s: int, s_ff: int, com: F, fdes: tuple[float, float, float],
                         tdes: tuple[float, float, float], pw: tuple[float, float, float] | None) -> F:
        """``(14,)`` leg target offsets (rad): the leg torques -- gravity of each hinge's subtree plus the
        reaction of the wrench ``fdes``, ``tdes`` distributed over the foot corners within
        ``contact_band`` of the floor -- minus the feed-forward (row ``s_ff``), over ``kp``; sets the
        corner heights' minima per foot (``self._low``, for ``_foot_low``)."""
        c, tk = self.cfg, self.tick
        pts = self.wd.corners(d) if tk is None else tk.corners(d)
        self._pts = pts
        hl = pts[:, 2].tolist()
        sp = self.wd.side_idx[1][0] if tk is None else tk.split
        self._low = (min(hl[:sp]), min(hl[sp:]))
        band = c.contact_band
        sel_l = [i for i, h in enumerate(hl) if h < band]
        hs = [hl[i] for i in sel_l]
        if c.w_swing_reg > 0 and sel_l:
            # A foot the clip swings (its foot body clear of the floor) is not asked to push: a dragging
            # swing toe would otherwise carry the trunk torque (offsets 4-20 of the built-in walk).
            if c.support_fwd_v > 0 and s < len(self.touch):  # the clip foot's support weight
                t0, t1 = self.touch[s]
                u = np.array([1.0 - t0, 1.0 - t1])
            else:
                u = np.clip((self.ref.foot[s, :, 2] - self.foot_z0_arr - SWING_LIFT_M) / SWING_LIFT_M,
                            0.0, 1.0)
            hs = (np.array(hs) + self.hover_m * math.sqrt(c.w_swing_reg) * u[self.wd.side[sel_l]]).tolist()
        if tk is not None:
            off = tk.solve(d, sel_l, hs, com, fdes, tdes, pw)  # τ / kp
            self._sel = tk.sel
            if self.ff_off is not None:
                mujoco.mju_subFrom(off, self.ff_off[s_ff])
            return off
        sel = np.array(sel_l, dtype=np.int64)
        f, ach = distribute_wrench(pts[sel], com, np.array(fdes), np.array(tdes), c.mu, reg=c.w_reg,
                                   torque_weight=c.torque_weight, heights=np.array(hs),
                                   force_xy_weight=c.w_fxy_weight, yaw_weight=c.w_yaw_weight, pitch=pw)
        self._ref_last = (pts[sel], f, ach)
        tau = self.wd.gravity_torques(d) + self.wd.leg_torques(d, pts, sel, f)
        if self.tau_ff is not None:
            tau -= self.tau_ff[s_ff]
        return tau * self.inv_kp_wleg
