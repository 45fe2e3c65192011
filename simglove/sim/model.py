"""The physics model of physical playback: the humanoid with its servos on integrated targets, the root
assist's actuators and stiffened contacts (:func:`physics_model`; ``docs/physics.md``, "Model and
actuation")."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.builder import Humanoid
from simglove.errors import SimulationError, ValidationError, unknown_choice
from simglove.sim.assist import GRAVITY, AssistConfig, add_assist_actuators
from simglove.sim.gains import GAINS, Gains
from simglove.sim.reference import _cached

#: Contact ``solref`` (time constant s, damping ratio) of every geom in the physics model: stiff enough
#: that a heel strike sinks millimetres, not centimetres; 2 timesteps, MuJoCo's recommended floor.
CONTACT_SOLREF = (0.004, 1.0)
#: Friction cone of the physics model: MuJoCo's elliptic cone is Coulomb's circular cone; its default
#: pyramid (four edges at ±μ along the contact's tangent axes) holds less between the axes, and a
#: landing foot, pushed obliquely, slid on it (``docs/physics.md``, *Friction*).
CONTACT_CONE = mujoco.mjtCone.mjCONE_ELLIPTIC
#: Iterations of MuJoCo's no-slip post-pass, which removes the creep that soft contacts otherwise
#: allow under a loaded, tangentially pushed foot.
NOSLIP_ITERATIONS = 3


def physics_model(humanoid: Humanoid, cfg: AssistConfig, balance: bool = False,
                  gains: dict[str, Gains] | None = None, sensors: bool = False,
                  coulomb: bool | None = None) -> mujoco.MjModel:
    """A fresh model of ``humanoid`` for physical playback (compiled once per humanoid and assist
    limits, then copied).

    * Each hinge's position actuator becomes the same PD servo on an *integrated* target: a ``general``
      actuator with ``dyntype="integrator"`` whose activation is the target angle and whose control is
      the target's rate, so MuJoCo itself ramps the target linearly between control updates. kp and
      ``forcerange`` are the humanoid's table (:mod:`simglove.sim.gains`) with the groups of ``gains``
      replaced (default: :data:`~simglove.sim.gains.PLAYBACK_GAINS`, or
      :data:`~simglove.sim.gains.BALANCE_GAINS` with ``balance``; ``{}``: the table itself); kv keeps
      the table's damping ratio. The playback loop then steps several physics steps per Python call.
    * The six root assist actuators are appended (saturating at ``cfg``'s limits, the downward force at
      :attr:`~simglove.sim.assist.AssistConfig.max_down_frac`).
    * Contacts are stiffened to :data:`CONTACT_SOLREF` (the default 20 ms time constant lets a heel
      strike sink a centimetre or more).
    * With ``coulomb`` (default: without ``balance``), friction acts in an elliptic (Coulomb) cone,
      :data:`CONTACT_CONE`, with :data:`NOSLIP_ITERATIONS` of the no-slip pass; otherwise in MuJoCo's
      pyramid, which the per-tick balance layer keeps (its grid fell sooner on the cone:
      ``docs/physics.md``, *Friction*).
    * ``sensors``: the sampling controller's sensors are appended
      (:data:`simglove.sim.sampling_config.SENSORS_XML`); they change nothing of the physics.
    """
    mass = humanoid.total_mass
    limits = (cfg.max_force_frac * mass * GRAVITY, cfg.max_torque_per_kg * mass,
              min(cfg.max_down_frac, cfg.max_force_frac) * mass * GRAVITY)
    if gains is None:
        from simglove.sim.gains import BALANCE_GAINS, PLAYBACK_GAINS

        gains = BALANCE_GAINS if balance else PLAYBACK_GAINS
    else:
        for g in gains:
            if g not in GAINS:  # an unknown group would otherwise play the table without a word
                raise ValidationError(unknown_choice("gains group", g, GAINS))
    key = (*limits, *(x for g in sorted(gains) for x in (g, gains[g].kp, gains[g].torque_limit))) \
        if gains else limits
    coulomb = not balance if coulomb is None else coulomb
    key = (*key, balance, sensors, coulomb)
    return _cached(humanoid, key, lambda: _build_physics_model(humanoid, *limits, gains=gains,
                                                                coulomb=coulomb, sensors=sensors))


def _build_physics_model(humanoid: Humanoid, force_limit: float, torque_limit: float, down_limit: float,
                         gains: dict[str, Gains] | None = None, coulomb: bool = True,
                         sensors: bool = False) -> mujoco.MjModel:
    import xml.etree.ElementTree as ET

    from simglove.canonical import joint
    from simglove.sim.gains import GAINS

    base = humanoid.model
    root = ET.fromstring(humanoid.xml)
    acts = root.find("actuator")
    if acts is None:
        raise SimulationError("the humanoid has no actuators")
    for el in list(acts):
        a = base.actuator(el.get("name"))
        kp, kv = float(a.gainprm[0]), float(-a.biasprm[2])
        lo, hi = (float(x) for x in a.forcerange)
        group = joint(el.get("joint")).group
        if gains and group in gains:  # e.g. the balance layer's stiffer legs and trunk
            old, new = GAINS[group], gains[group]
            kv *= np.sqrt(new.kp / old.kp)  # same damping ratio
            kp *= new.kp / old.kp
            lo, hi = lo * new.torque_limit / old.torque_limit, hi * new.torque_limit / old.torque_limit
        acts.remove(el)
        ET.SubElement(acts, "general", name=el.get("name"), joint=el.get("joint"), dyntype="integrator",
                      gaintype="fixed", gainprm=f"{kp:.9g}", biastype="affine",
                      biasprm=f"0 {-kp:.9g} {-kv:.9g}", forcerange=f"{lo:.9g} {hi:.9g}")
    xml = add_assist_actuators(ET.tostring(root, encoding="unicode"), force_limit, torque_limit, down_limit)
    if sensors:
        from simglove.sim.sampling_config import SENSORS_XML

        end = xml.rfind("</mujoco>")
        xml = xml[:end] + SENSORS_XML + xml[end:]
    try:
        m = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:  # pragma: no cover - the humanoid compiled before
        raise SimulationError(f"physics model did not compile: {exc}") from exc
    m.geom_solref[:] = CONTACT_SOLREF
    if coulomb:
        coulomb_friction(m)
    return m


def target_rates(U: NDArray[np.float64], bounds: NDArray[np.int64], dt: float) -> NDArray[np.float64]:
    """The integrator servos' controls: ``(S, nh)`` the rate (rad/s) that ramps each segment's target
    ``U[s]`` to the next bound's ``U[s + 1]`` over its ``bounds[s + 1] - bounds[s]`` physics steps of
    ``dt`` s; 0 for the last (the target held)."""
    rate = np.zeros_like(U)
    rate[:-1] = (U[1:] - U[:-1]) / (np.maximum(np.diff(bounds), 1)[:, None] * dt)
    return rate


def coulomb_friction(m: mujoco.MjModel) -> mujoco.MjModel:
    """Set ``m``'s friction to :data:`CONTACT_CONE` with :data:`NOSLIP_ITERATIONS` (in place); returns
    ``m``. On the pyramid a push between its axes slides a foot at 1/√2 of μ·N; on the elliptic cone it
    holds up to μ·N in every direction."""
    m.opt.cone = CONTACT_CONE
    m.opt.noslip_iterations = NOSLIP_ITERATIONS
    return m
