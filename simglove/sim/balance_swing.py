"""The swing leg's part of the balance layer, shared by both modes (:class:`SwingPlacement`, a mixin of
:class:`~simglove.sim.balance.BalanceController`): SIMBICON foot placement on the swing hip, the swing
clearance (knee and hip flexion, only as far as the swing foot is low: ``BalanceConfig.clear_m``), the
swing foot's toes-up turn (``swing_ankle_deg``; clearance and toes-up fade by the clip's stance
``land_lead_s`` ahead and are held off by ``swing_touch`` of the clip foot's floor contact) and the
heading through the stance hip rotation (``yaw_stance``); a clip-stance foot's sole is turned toward the
clip foot's world pitch (``stance_pitch``). Offsets in radians on the servo targets, added to the
controller's ``off``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

F = NDArray[np.float64]


class SwingPlacement:
    """Swing-leg offsets of :class:`~simglove.sim.balance.BalanceController` (uses its configuration,
    reference, joint ids and state)."""

    def _foot_low(self, d: mujoco.MjData, k: int) -> float:
        """Height (m) of simulated foot ``k``'s lowest bottom corner (``wrench``: this tick's corners;
        ``simbicon``: from the foot body's height over its flat height)."""
        if self._pts is not None:
            return self._low[k]
        return float(d.xpos[self.foot_bl[k], 2]) - self.foot_z0[k]

    def _swing_placement(self, d: mujoco.MjData, s: int, f0: list[float], f1: list[float],
                         sw: tuple[float, float], st: tuple[float, float], cx: float, cy: float, dvx: float,
                         dvy: float) -> None:
        """Swing-hip placement feedback for a foot the reference swings, relative to the stance foot
        (added to ``self.off``), and the swing clearance. Scalar Python on ``tolist()`` copies: NumPy's
        per-element access costs more than the arithmetic here."""
        c, off = self.cfg, self.off
        (sw0, sw1), (st0, st1) = sw, st
        if sw0 + sw1 <= 0.0 and st0 + st1 <= 0.0:
            # No foot stands, in the simulation or in the clip (a step change: push-off and heel strike
            # both off their flat height): no stance foot to place from, so no placement, as
            # ``simbicon`` does. The comparison below used to make the left foot the stance foot here
            # (12 % of the ticks of a walk), which broke the layer's left/right symmetry: a mirrored
            # clip played differently, and every left turn fell (docs/physics.md, *The stance tie*).
            return
        k_st = 0 if sw0 + 1e-3 * st0 >= sw1 + 1e-3 * st1 else 1
        k = 1 - k_st
        stk = st1 if k else st0
        if stk >= 1.0:
            return
        rc, rf = self.com_l[s], self.foot_l[s][k_st]
        fs = f1 if k_st else f0
        ex = c.cd * (cx - fs[0] - (rc[0] - rf[0])) + c.cv * dvx
        ey = c.cd * (cy - fs[1] - (rc[1] - rf[1])) + c.cv * dvy
        ew = self._ew.tolist()  # the swing thigh is held in the world (SIMBICON): add the pelvis's error
        rx, ry, rz = ey + c.swing_world * ew[0], -ex + c.swing_world * ew[1], c.swing_world * ew[2]
        nr = math.sqrt(rx * rx + ry * ry + rz * rz)
        if nr > self.max_hip:
            g = self.max_hip / nr
            rx, ry, rz = rx * g, ry * g, rz * g
        u = 1.0 - stk
        if c.land_lead_s > 0 and s < len(self.stance_lead):  # fade by the clip's landing ahead
            stl = self.stance_lead[s][k]
            ul = 1.0 - (stl if stl > stk else stk)
        else:
            ul = u
        ut = ul
        if c.swing_touch > 0 and s < len(self.touch):  # a clip foot touching the floor is not lifted
            tk = c.swing_touch * self.touch[s][k]
            if 1.0 - tk < ut:
                ut = 1.0 - tk
        uc = ut if c.swing_touch_clear else ul
        if c.swing_touch_toe:
            ul = ut
        if c.clear_m > 0:
            # Clearance only as far as the swing foot is low: full at the floor, none clear_m up.
            uc = uc * min(1.0, max(0.0, (c.clear_m - self._foot_low(d, k)) / c.clear_m))
        b = 6 * k
        ax = d.xaxis[self.leg_rows[k]].tolist()
        a0, a1 = ax[0], ax[1]
        la = self.leg_act_l
        off[la[b]] += u * (a0[0] * rx + a0[1] * ry + a0[2] * rz) + uc * self.swing_hip
        off[la[b + 1]] += u * (a1[0] * rx + a1[1] * ry + a1[2] * rz)
        # Clearance: a swing foot that skims the floor in the clip catches it in physics.
        off[la[b + 3]] += uc * self.swing_knee
        if c.yaw_stance > 0:
            # Heading through the stance hip rotation: a hip offset −θ turns the pelvis by +θ over the
            # standing thigh (the stance foot holds; the pelvis yaw error ew[2] is world).
            wst = sw1 if k_st else sw0
            ar = d.xaxis[self.leg_j[k_st, 2]].tolist()
            off[la[6 * k_st + 2]] -= c.yaw_stance * wst * (ar[0] * ew[0] + ar[1] * ew[1] + ar[2] * ew[2])
        if self.swing_ankle > 0:
            # Toes up: rotate the foot about (forward × up), forward = heel-to-toe, horizontal.
            fb = f1 if k else f0  # the swing foot body's position
            tb = d.xpos[self.toe_bl[k]].tolist()
            fx, fy = tb[0] - fb[0], tb[1] - fb[1]
            nf = math.hypot(fx, fy)
            if nf > 1e-6:
                ux, uy = fy / nf, -fx / nf  # (f × z) for f = (fx, fy, 0)
                aa = ax[4]
                off[la[b + 4]] += ul * self.swing_ankle * (aa[0] * ux + aa[1] * uy)

    def _feet_and_clamp(self, d: mujoco.MjData, s: int, f0: list[float], f1: list[float],
                        sw: tuple[float, float], st: tuple[float, float], cx: float, cy: float,
                        dvx: float, dvy: float) -> F:
        """What both modes finish a tick with: the swing placement and clearance
        (:meth:`_swing_placement`), the stance-foot pitch hold where it is on, and ``self.off``
        clamped to the servos' reach (returned)."""
        self._swing_placement(d, s, f0, f1, sw, st, cx, cy, dvx, dvy)
        if self.pitch_on:
            self._stance_pitch(d, s)
        off = self.off
        np.maximum(off, self.neg_max_off, out=off)  # np.clip without its Python wrapper
        np.minimum(off, self.max_off, out=off)
        return off

    def _stance_pitch(self, d: mujoco.MjData, s: int) -> None:
        """``BalanceConfig.stance_pitch``: ankle offsets (added to ``self.off``) that turn each foot the
        clip stands on toward the clip foot's world pitch (its sole's heel-to-toe elevation), by the
        clip's stance weight: the shank's lean differs from the clip's, so tracking the ankle angles
        alone can put the simulated foot on its toes where the clip's stands flat. The two ankle hinges'
        offsets ``Δq`` solve ``[x·a_j; y·a_j] Δq = [0; pitch turn]`` (``x``, ``y`` the sole's axes,
        ``a_j`` the hinge axes, world; linearised, as
        :func:`~simglove.sim.balance_sole.sole_level_offsets`): the turn is about the sole's lateral axis
        and leaves its roll."""
        c, off = self.cfg, self.off
        gm, xa = d.geom_xmat, d.xaxis
        pr = self.foot_pitch_l[s]
        st = self.stance[s]
        la = self.leg_act_l
        emax = self.stance_pitch_max
        for k in (0, 1):
            w = st[k]
            if w <= 0.0:
                continue
            R = gm[self.sole_g[k]].tolist()  # row-major: the sole's x axis (R[0], R[3], R[6]), y (R[1], ...)
            e = pr[k] - math.asin(min(1.0, max(-1.0, R[6])))  # toes-up turn to the clip's pitch
            if c.stance_pitch_up and e < 0.0:
                continue
            e = c.stance_pitch * w * min(emax, max(-emax, e))
            f0, f1 = xa[self.leg_j[k, 4]].tolist(), xa[self.leg_j[k, 5]].tolist()
            m00, m01 = R[0] * f0[0] + R[3] * f0[1] + R[6] * f0[2], R[0] * f1[0] + R[3] * f1[1] + R[6] * f1[2]
            m10, m11 = R[1] * f0[0] + R[4] * f0[1] + R[7] * f0[2], R[1] * f1[0] + R[4] * f1[1] + R[7] * f1[2]
            det = m00 * m11 - m01 * m10
            if abs(det) < 1e-3:
                continue
            # Toes up is a negative turn about the sole's y axis; none about x (roll kept).
            off[la[6 * k + 4]] += m01 * e / det
            off[la[6 * k + 5]] -= m00 * e / det
