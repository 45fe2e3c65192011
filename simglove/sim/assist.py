"""The root assist: a saturated spring-damper wrench at the pelvis toward the reference root.

It is the measured help of physical playback (``docs/physics.md``): every newton it applies is logged and
reported, never hidden. Modes:

* ``off``: never applied.
* ``full``: applied at every control tick with weight 1.
* ``auto``: applied only while a fall is predicted (:meth:`RootAssist.risk`), ramping in over
  :attr:`AssistConfig.ramp_in_s`; after the risk has cleared for :attr:`AssistConfig.hold_s` it fades out
  linearly over :attr:`AssistConfig.fade_s`.

Parts (each switchable): ``position`` pulls the pelvis origin toward the reference root position
(horizontal and vertical gains apart); ``orientation`` turns the pelvis toward the reference root
orientation. The wrench acts on the free root through six actuators the physics model adds
(:func:`add_assist_actuators`): force in the world frame at the pelvis origin, torque in the pelvis frame;
the logs convert it to the world frame. Gains are per kilogram of body mass so that the assist scales with
the body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.canonical import GRAVITY
from simglove.errors import ValidationError, check_nonnegative, unknown_choice

F = NDArray[np.float64]

ASSIST_MODES = ("off", "auto", "full")
ASSIST_PARTS = ("position", "orientation")


@dataclass(frozen=True)
class AssistConfig:
    """Gains, limits and the ``auto`` schedule of the root assist.

    Attributes:
        mode: ``off``, ``auto`` or ``full``.
        parts: which parts act: a subset of ``("position", "orientation")``.
        pos_hz_xy, pos_hz_z: natural frequency (Hz) of the body mass on the horizontal / vertical
            position spring: stiffness ``m (2π f)²`` N/m.
        pos_damping_ratio: position damping as a fraction of critical (``2 ζ m ω``).
        rot_stiffness_per_kg: orientation stiffness per kg, N·m/rad/kg (10 ≈ the toppling stiffness
            m·g·h of a standing body, h ≈ 1 m).
        rot_damping_per_kg: orientation damping per kg, N·m·s/rad/kg.
        max_force_frac: saturation of the force, as a fraction of body weight m·g.
        max_down_frac: saturation of the force's downward part (world −z), fraction of m·g (default
            1: as upward, no cap); below 1 the assist steers the body toward a descending reference
            without loading it with much more than its weight (``docs/physics.md``, *The assist's
            downward limit*: it trades the run's landing slip against the hop's skate).
        max_torque_per_kg: saturation of the torque, N·m/kg.
        engage_tilt_deg: ``auto`` engages when the predicted trunk tilt exceeds the reference's by this.
        engage_height_frac: ``auto`` engages when the predicted pelvis height falls under this fraction
            of the reference's.
        horizon_s: prediction horizon (s): value + rate · horizon.
        ramp_in_s, hold_s, fade_s: ``auto`` schedule (s).
        smooth_s: Gaussian smoothing (s, sigma) of the reference root position the position part pulls
            toward (:func:`simglove.sim.physical.assist_target`).
    """

    mode: str = "auto"
    parts: tuple[str, ...] = ASSIST_PARTS
    pos_hz_xy: float = 1.5
    pos_hz_z: float = 1.5
    pos_damping_ratio: float = 1.0
    rot_stiffness_per_kg: float = 20.0
    rot_damping_per_kg: float = 3.0
    max_force_frac: float = 1.0
    max_down_frac: float = 1.0
    max_torque_per_kg: float = 10.0
    engage_tilt_deg: float = 8.0
    engage_height_frac: float = 0.92
    horizon_s: float = 0.25
    ramp_in_s: float = 0.1
    hold_s: float = 0.3
    fade_s: float = 0.5
    smooth_s: float = 0.1

    def __post_init__(self) -> None:
        if self.mode not in ASSIST_MODES:
            raise ValidationError(unknown_choice("assist mode", self.mode, ASSIST_MODES))
        parts = tuple(self.parts)
        for p in parts:
            if p not in ASSIST_PARTS:
                raise ValidationError(unknown_choice("assist part", p, ASSIST_PARTS))
        object.__setattr__(self, "parts", parts)
        check_nonnegative("assist", self, ("pos_hz_xy", "pos_hz_z", "pos_damping_ratio",
                                           "rot_stiffness_per_kg", "rot_damping_per_kg", "max_force_frac",
                                           "max_down_frac", "max_torque_per_kg", "horizon_s", "ramp_in_s",
                                           "hold_s", "fade_s", "smooth_s", "engage_tilt_deg",
                                           "engage_height_frac"))


#: Names of the six assist actuators the physics model adds on the free root (world force x, y, z at the
#: pelvis origin; torque about the pelvis's local x, y, z).
ASSIST_ACTUATORS = ("assist_fx", "assist_fy", "assist_fz", "assist_tx", "assist_ty", "assist_tz")


def add_assist_actuators(xml: str, force_limit: float, torque_limit: float,
                         down_limit: float | None = None) -> str:
    """MJCF ``xml`` with the six root assist actuators appended (inert until given a control).

    They are ``general`` actuators on the free joint with unit gear per axis and an affine velocity bias,
    so the assist's damping acts through MuJoCo's implicit integration (an explicit damper on the light
    pelvis would be unstable at the 2 ms step). ``forcerange`` is the per-axis saturation (N, N·m);
    ``down_limit`` (N, default ``force_limit``) that of the vertical force downward.
    """
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    act = root.find("actuator")
    if act is None:
        act = ET.SubElement(root, "actuator")
    for i, name in enumerate(ASSIST_ACTUATORS):
        gear = ["0"] * 6
        gear[i] = "1"
        lim = force_limit if i < 3 else torque_limit
        low = down_limit if i == 2 and down_limit is not None else lim
        ET.SubElement(act, "general", name=name, joint="root", gear=" ".join(gear), gainprm="1",
                      biastype="affine", biasprm="0 0 0", forcerange=f"{-low:.9g} {lim:.9g}")
    return ET.tostring(root, encoding="unicode")


@dataclass
class RootAssist:
    """The assist controller of one playback: call :meth:`apply` once per control tick.

    Stiffness acts through the control (explicit, updated every tick); damping through the actuators'
    velocity bias (implicit). Both scale with :attr:`weight`.

    Attributes:
        cfg: gains and schedule.
        mass: body mass, kg.
        first: id of the first of the six assist actuators (:data:`ASSIST_ACTUATORS`, in order).
        weight: current weight in [0, 1] (``full``: 1; ``off``: 0).
    """

    cfg: AssistConfig
    mass: float
    first: int
    weight: float = 0.0
    _clear_s: float = field(default=1e9, repr=False)
    _err: F = field(default_factory=lambda: np.zeros(3), repr=False)
    _bias_w: float = field(default=-1.0, repr=False)
    _views: tuple | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        c = self.cfg
        m = self.mass
        w_xy, w_z = 2 * np.pi * c.pos_hz_xy, 2 * np.pi * c.pos_hz_z
        self.kp = np.array([m * w_xy**2, m * w_xy**2, m * w_z**2])
        self.kd = 2.0 * c.pos_damping_ratio * m * np.array([w_xy, w_xy, w_z])
        self.kr = c.rot_stiffness_per_kg * m
        self.kw = c.rot_damping_per_kg * m
        self.fmax = c.max_force_frac * m * GRAVITY
        self.tmax = c.max_torque_per_kg * m
        self.use_pos = "position" in c.parts
        self.use_rot = "orientation" in c.parts
        self.weight = 1.0 if c.mode == "full" else 0.0
        self.ids = np.arange(self.first, self.first + 6)
        self._u = [0.0] * 6
        self._kp = tuple(float(x) for x in self.kp)
        self._kd = tuple(float(x) for x in self.kd)
        self._damp = np.concatenate([self.kd * self.use_pos, np.full(3, self.kw * self.use_rot)])

    @property
    def enabled(self) -> bool:
        """Whether the assist can ever act (mode not ``off`` and some part on)."""
        return self.cfg.mode != "off" and (self.use_pos or self.use_rot)

    def risk(self, tilt: float, tilt_rate: float, ref_tilt: float, height: float, height_rate: float,
             ref_height: float) -> bool:
        """Whether a fall is predicted: tilt (rad) or pelvis height (m) extrapolated ``horizon_s``."""
        c = self.cfg
        tilt_pred = tilt + max(tilt_rate, 0.0) * c.horizon_s
        h_pred = height + min(height_rate, 0.0) * c.horizon_s
        return bool(tilt_pred - ref_tilt > math.radians(c.engage_tilt_deg)
                    or h_pred < c.engage_height_frac * ref_height)

    def schedule(self, at_risk: bool, dt: float) -> float:
        """Advance the ``auto`` weight by ``dt`` seconds given the risk; returns the weight."""
        c = self.cfg
        if c.mode != "auto":
            return self.weight
        if at_risk:
            self._clear_s = 0.0
            self.weight = min(1.0, self.weight + (dt / c.ramp_in_s if c.ramp_in_s > 0 else 1.0))
        else:
            self._clear_s += dt
            if self._clear_s > c.hold_s and self.weight > 0.0:
                self.weight = max(0.0, self.weight - (dt / c.fade_s if c.fade_s > 0 else 1.0))
        return self.weight

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, ref_q: F, ref_v: F) -> None:
        """Set the assist actuators for this tick toward ``ref_q (7,)`` (root position, wxyz) moving at
        ``ref_v (6,)`` (linear in world, angular in the root frame, as MuJoCo's free joint).

        Written in scalar arithmetic: it runs at every control tick, and six small NumPy operations
        would cost more than the physics step they steer.
        """
        w = self.weight
        if w != self._bias_w:
            model.actuator_biasprm[self.ids, 2] = -w * self._damp
            self._bias_w = w
        if self._views is None or self._views[0] is not data:  # views of the data's arrays, taken once
            self._views = (data, data.qpos, data.qpos[3:7], data.ctrl[self.first:self.first + 6])
        _, q, q_rot, ctrl = self._views
        u = self._u
        if w <= 0.0:
            u[:] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            if self.use_pos:
                kx, ky, kz = self._kp
                fx = kx * (float(ref_q[0]) - float(q[0]))
                fy = ky * (float(ref_q[1]) - float(q[1]))
                fz = kz * (float(ref_q[2]) - float(q[2]))
                n = math.sqrt(fx * fx + fy * fy + fz * fz)
                if n > self.fmax:
                    c = self.fmax / n
                    fx, fy, fz = fx * c, fy * c, fz * c
                dx, dy, dz = self._kd
                u[0] = w * (fx + dx * float(ref_v[0]))
                u[1] = w * (fy + dy * float(ref_v[1]))
                u[2] = w * (fz + dz * float(ref_v[2]))
            if self.use_rot:
                err = self._err
                mujoco.mju_subQuat(err, ref_q[3:7], q_rot)  # root-frame rotation to the reference
                kr = self.kr
                tx, ty, tz = kr * float(err[0]), kr * float(err[1]), kr * float(err[2])
                n = math.sqrt(tx * tx + ty * ty + tz * tz)
                if n > self.tmax:
                    c = self.tmax / n
                    tx, ty, tz = tx * c, ty * c, tz * c
                kw = self.kw
                u[3] = w * (tx + kw * float(ref_v[3]))
                u[4] = w * (ty + kw * float(ref_v[4]))
                u[5] = w * (tz + kw * float(ref_v[5]))
        ctrl[0], ctrl[1], ctrl[2], ctrl[3], ctrl[4], ctrl[5] = u
