"""PD gains, torque limits and armature per joint group: the one table the humanoid's actuators use.

Starting points are dm_control's CMU humanoid (kp 300 / 200 / 160 / 120 N·m/rad for hip flexion /
other hip / knee / ankle, torque limit equal to kp); spine, neck, arms and toes are scaled from the same
family by segment mass. Damping is near critical through MuJoCo's ``dampratio`` on position actuators.
Gains are for a 70 kg body and scale linearly with body mass (:func:`scaled`).
"""

from __future__ import annotations

from dataclasses import dataclass

from simglove.canonical import JOINTS
from simglove.errors import SkeletonError, unknown_choice


@dataclass(frozen=True)
class Gains:
    """Actuation of one joint group.

    Attributes:
        kp: position gain, N·m/rad.
        torque_limit: actuator force range ±, N·m.
        dampratio: damping as a fraction of critical (MuJoCo position actuator ``dampratio``).
        armature: rotor inertia added to the joint, kg·m².
        damping: passive joint damping, N·m·s/rad.
    """

    kp: float
    torque_limit: float
    dampratio: float = 1.0
    armature: float = 0.02
    damping: float = 1.0


REFERENCE_MASS_KG = 70.0

GAINS: dict[str, Gains] = {
    "hip_flex": Gains(kp=300.0, torque_limit=300.0),
    "hip_other": Gains(kp=200.0, torque_limit=200.0),
    "knee": Gains(kp=160.0, torque_limit=160.0),
    "ankle": Gains(kp=120.0, torque_limit=120.0),
    "toe": Gains(kp=30.0, torque_limit=30.0, armature=0.005),
    "spine": Gains(kp=300.0, torque_limit=300.0),
    "neck": Gains(kp=60.0, torque_limit=60.0, armature=0.01),
    "shoulder": Gains(kp=60.0, torque_limit=60.0, armature=0.01),
    "elbow": Gains(kp=40.0, torque_limit=40.0, armature=0.01),
}


#: Gains of the physics model when the balance layer runs (``play_physical(balance=...)``;
#: :mod:`simglove.sim.balance`): stiffer legs and trunk, in the direction of SIMBICON's (hip kp ≈ 1000,
#: others ≈ 300). Measured on the built-in walk, edited walk / zigzag, a CMU walk and the zigzag probe:
#: with the table above the balanced walk fell after 2-8 s; with these the built-in walk and the zigzag
#: probe stand through 8 s. Groups not listed keep the table above; damping keeps its ratio.
BALANCE_GAINS: dict[str, Gains] = {
    "hip_flex": Gains(kp=600.0, torque_limit=600.0),
    "hip_other": Gains(kp=600.0, torque_limit=600.0),
    "knee": Gains(kp=300.0, torque_limit=300.0),
    "ankle": Gains(kp=300.0, torque_limit=300.0),
    "spine": Gains(kp=600.0, torque_limit=600.0),
}

#: Gains of the physics model under the predictive-sampling controller
#: (``play_physical(balance=SamplingConfig(...))``, not a run): :data:`BALANCE_GAINS` with knees twice
#: as stiff (kp 600, torque limit 450 N·m). The knee's servo lag was most of its tracking error against
#: the mapped targets: on CMU 08_10 from frame 10 the left knee tracked at 8.6° RMS, and at 7.7° with
#: the controller's offsets subtracted; with these knees both track at 6.9° (``docs/physics.md``,
#: *Stiffer knees under the sampling controller*).
SAMPLING_GAINS: dict[str, Gains] = {
    **BALANCE_GAINS,
    "knee": Gains(kp=600.0, torque_limit=450.0),
}

#: Gains of the physics model when the balance layer or the sampling controller plays a run
#: (:func:`~simglove.body.runs.running` finds one in the reference; ``play_physical``'s default then):
#: :data:`BALANCE_GAINS` with knees and ankles four times stiffer, their torque limits unchanged (the
#: knee's 300 N·m, not :data:`SAMPLING_GAINS`' 450). A runner's leg bounces like a spring, its
#: stance half a period, ``π√(m/k)``: the rebuilt edited run's 0.15 s stances need k ≈ 30 kN/m, and a
#: knee of kp 300 makes a leg of ~3 kN/m (a half period of ~0.45 s), so the body ran with a foot almost
#: always down. Measured on the 10 s run (``docs/physics.md``, *Runs rebuilt physically*): knee and ankle
#: kp 300 → 7 flights of 21 ms (skate 5.0 mm/frame), 600 → 16 of 63 ms (7.0), 800 → 24 of 75 (8.0),
#: 1200 → 28 of 90 (8.7; the reference: 40 of 68 ms by the same metric).
RUN_BALANCE_GAINS: dict[str, Gains] = {
    **BALANCE_GAINS,
    "knee": Gains(kp=1200.0, torque_limit=BALANCE_GAINS["knee"].torque_limit),
    "ankle": Gains(kp=1200.0, torque_limit=BALANCE_GAINS["ankle"].torque_limit),
}


#: Gains of the physics model in physical playback without the balance layer (``play_physical``'s
#: default ``gains``; :func:`simglove.sim.physical.physics_model`): the table above with stiffer knees,
#: hip flexion and ankles, for the push-offs of hops and jumps. Torque limits stay within the range of an
#: adult's joint strength (70 kg): knee 300 N·m (4.3 N·m/kg: the top of knee-extensor strength, which
#: landings and jumps reach), hip flexion 300 N·m (unchanged), ankle 200 N·m (plantarflexors 150-250).
#: Measured (``docs/physics.md``, "Edited motions and the swing clearance"): with the table above the
#: glove-edited hop fell at 9.2-10.1 s in six start offsets; with these it stands 20 s in all six, and
#: every motion that stood still stands. The knee's limit is what matters: at 250 N·m the hop still fell.
PLAYBACK_GAINS: dict[str, Gains] = {
    "hip_flex": Gains(kp=400.0, torque_limit=300.0),
    "knee": Gains(kp=300.0, torque_limit=300.0),
    "ankle": Gains(kp=250.0, torque_limit=200.0),
}


def gains_for(group: str) -> Gains:
    """The :class:`Gains` of ``group``; the error lists the groups."""
    try:
        return GAINS[group]
    except KeyError:
        raise SkeletonError(unknown_choice("gain group", group, GAINS)) from None


def scaled(g: Gains, body_mass_kg: float) -> Gains:
    """Gains for a body of ``body_mass_kg`` (torques scale with mass; ratios kept)."""
    s = body_mass_kg / REFERENCE_MASS_KG
    return Gains(g.kp * s, g.torque_limit * s, g.dampratio, g.armature * s, g.damping * s)


def _check_table() -> None:
    missing = {js.group for js in JOINTS} - set(GAINS)
    if missing:
        raise SkeletonError(f"gain table lacks groups: {sorted(missing)}")


_check_table()
