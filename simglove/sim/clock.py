"""The contact-driven reference clock of the balance layer (``BalanceConfig(clock_warp_s=...)``, off by
default): the layer plays the clip at ``t + phi``, holding the clip back while its swing foot has landed
and the simulated one has not, advancing it when the simulated foot lands first, relaxing back to 0;
each tick the clip's hinge angles and velocity leads at ``t + phi`` minus those at ``t`` are added to the
servo-target offsets (``docs/physics.md``, Balance, "Contact-driven reference clock")."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.sim.balance_ref import STANCE_BAND_M, balance_reference, smooth_reference, support_weights

F = NDArray[np.float64]


class ClockWarp:
    """The clock's part of :class:`~simglove.sim.balance.BalanceController` (a mixin using the
    controller's configuration, reference and state)."""

    def _init_warp(self, humanoid: Humanoid, m: mujoco.MjModel) -> None:
        """Per-frame reference for the warped clock, and a scratch segment row (index ``B``) that each
        tick fills with the reference at the warped time."""
        import dataclasses

        from simglove.sim.balance import BALANCE_DT  # here: balance.py imports this module

        self._warp_dt = BALANCE_DT

        from simglove.sim.reference import reference_velocities

        r = self.ref
        T = r.qtgt.shape[0]
        self.wf = balance_reference(humanoid, r.qtgt, r.fps, np.arange(T, dtype=np.float64),
                                    smooth_s=r.smooth_s)
        st_w, touch_w = support_weights(self.wf, self.cfg.support_fwd_v, self.cfg.support_stance)
        self.wf = dataclasses.replace(self.wf, stance=st_w, touch=touch_w)
        qs = smooth_reference(r.qtgt, r.fps, r.smooth_s) if r.smooth_s > 0 else r.qtgt
        vs = reference_velocities(m, qs, r.fps)
        nh, act = self.nh, humanoid.actuator_of_hinge
        kv = -m.actuator_biasprm[:nh, 2]
        self.wP = np.zeros((T, nh))  # smoothed hinge angle + velocity lead, actuator order
        self.wP[:, act] = qs[:, humanoid.hinge_qpos] + (kv[act] / self.kp[act]) * vs[:, humanoid.hinge_dof]
        self.wT = T
        B = r.stance.shape[0]
        self.wB = B

        def ext(a: F) -> F:
            return np.concatenate([a, a[-1:]], axis=0)

        self.ref = dataclasses.replace(r, stance=ext(r.stance), com=ext(r.com), com_vel=ext(r.com_vel),
                                       foot=ext(r.foot), quat=ext(r.quat))
        self.base = ext(self.base)
        self.stance.append(list(self.stance[-1]))
        if self.stance_lead is not self.stance:  # scratch rows of the landing lead and the touch weight
            self.stance_lead.append(list(self.stance_lead[-1]))
        if self.touch:
            self.touch.append(list(self.touch[-1]))
        self.phase = 0.0
        self.w_air = [False, False]
        self.w_early = [False, False]
        self.phase_log: list[float] = []

    def _warp_tick(self, d: mujoco.MjData, s: int, tick_s: float) -> int:
        """Advance the phase offset from the contacts; fill the scratch row with the reference at the
        warped time; return its index."""
        c, r = self.cfg, self.ref
        B = self.wB
        fps = r.fps
        xp = d.xpos
        dt = tick_s if tick_s > 0 else self._warp_dt
        hold = adv = False
        if self.wrench:  # the lowest sole corner, as the clip's stance (lowest corner within 1.5 bands)
            z = self.wd.corners(d)[:, 2]
            low = (float(z[self.wd.side == 0].min()), float(z[self.wd.side == 1].min()))
        else:
            low = tuple(float(xp[self.foot_b[k], 2]) - self.foot_z0[k] for k in range(2))
        for k in range(2):
            on = low[k] <= 1.5 * STANCE_BAND_M
            st = r.stance[B, k] if s > 0 else r.stance[0, k]
            ref_on = st >= 0.5
            if on and self.w_air[k] and not ref_on:
                self.w_early[k] = True
            if ref_on or not on:
                self.w_early[k] = False
            if ref_on and self.w_air[k] and not on:
                hold = True
            if self.w_early[k]:
                adv = True
            self.w_air[k] = not on
        if hold and not adv:
            self.phase -= c.clock_rate * dt
        elif adv and not hold:
            self.phase += c.clock_rate * dt
        else:
            self.phase -= self.phase * min(1.0, dt / max(c.clock_relax_s, 1e-6))
        self.phase = min(c.clock_warp_s, max(-c.clock_warp_s, self.phase))
        self.phase_log.append(self.phase)
        f0 = float(r.fi[s])
        f = min(self.wT - 1.0, max(0.0, f0 + self.phase * fps))
        i = min(int(f), self.wT - 2)
        a = f - i
        w = self.wf
        r.stance[B] = (1 - a) * w.stance[i] + a * w.stance[i + 1]
        self.stance[B] = r.stance[B].tolist()
        if self.stance_lead is not self.stance:
            fl = min(self.wT - 1.0, f + c.land_lead_s * fps)
            il = min(int(fl), self.wT - 2)
            al = fl - il
            self.stance_lead[B] = ((1 - al) * w.stance[il] + al * w.stance[il + 1]).tolist()
        if self.touch and w.touch is not None:
            self.touch[B] = ((1 - a) * w.touch[i] + a * w.touch[i + 1]).tolist()
        r.com[B] = (1 - a) * w.com[i] + a * w.com[i + 1]
        r.com_vel[B] = (1 - a) * w.com_vel[i] + a * w.com_vel[i + 1]
        r.foot[B] = (1 - a) * w.foot[i] + a * w.foot[i + 1]
        self.com_l[B], self.com_vel_l[B] = r.com[B].tolist(), r.com_vel[B].tolist()  # the tick's list copies
        self.foot_l[B] = r.foot[B].tolist()
        q = (1 - a) * w.quat[i] + a * w.quat[i + 1]
        r.quat[B] = q / np.linalg.norm(q)
        i0 = min(int(f0), self.wT - 2)
        a0 = f0 - i0
        P = self.wP
        self.base[B] = (self.base[s] + (1 - a) * P[i] + a * P[i + 1]
                        - (1 - a0) * P[i0] - a0 * P[i0 + 1])
        return B
