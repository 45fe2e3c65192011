"""Published anthropometry the humanoid is built from.

Segment mass fractions: de Leva (1996), "Adjustments to Zatsiorsky–Seluyanov's segment inertia
parameters", J. Biomech. 29(9), male values. Segment proportions of standing height H for what a BVH clip
does not give (ankle height, foot width, limb radii): Winter (2009), *Biomechanics and Motor Control of
Human Movement*, Fig. 4.1, and Drillis & Contini (1966). All values are fractions (dimensionless).
"""

from __future__ import annotations

from types import MappingProxyType

#: de Leva (1996) male segment masses, fraction of body mass.
DE_LEVA_MASS = MappingProxyType(
    {
        "head_neck": 0.0694,
        "upper_trunk": 0.1596,
        "middle_trunk": 0.1633,
        "lower_trunk": 0.1117,
        "upper_arm": 0.0271,
        "forearm": 0.0162,
        "hand": 0.0061,
        "thigh": 0.1416,
        "shank": 0.0433,
        "foot": 0.0137,
    }
)

#: Mass fraction of each canonical body (sums to 1 over the 15 bodies). The foot's mass is split
#: 80/20 between the rearfoot and the toes; the hand rides on the forearm body.
BODY_MASS_FRACTION = MappingProxyType(
    {
        "pelvis": DE_LEVA_MASS["lower_trunk"],
        "torso": DE_LEVA_MASS["upper_trunk"] + DE_LEVA_MASS["middle_trunk"],
        "head": DE_LEVA_MASS["head_neck"],
        **{
            f"{side}_{seg}": frac
            for side in ("left", "right")
            for seg, frac in (
                ("thigh", DE_LEVA_MASS["thigh"]),
                ("shin", DE_LEVA_MASS["shank"]),
                ("foot", 0.8 * DE_LEVA_MASS["foot"]),
                ("toes", 0.2 * DE_LEVA_MASS["foot"]),
                ("upper_arm", DE_LEVA_MASS["upper_arm"]),
                ("forearm", DE_LEVA_MASS["forearm"] + DE_LEVA_MASS["hand"]),
            )
        },
    }
)

#: Proportions of standing height H (Winter 2009, Fig. 4.1; Drillis & Contini 1966).
HEIGHT_FRACTION = MappingProxyType(
    {
        "ankle_height": 0.039,   # lateral malleolus above the floor
        "foot_length": 0.152,
        "foot_width": 0.055,
        "heel_behind_ankle": 0.030,  # heel's back edge behind the ankle centre
        "thigh_radius": 0.034,
        "shin_radius": 0.026,
        "upper_arm_radius": 0.022,
        "forearm_radius": 0.018,
        "torso_radius": 0.065,
        "pelvis_radius": 0.055,
        "head_radius": 0.060,
    }
)

#: Mass (kg) used when none is given.
DEFAULT_BODY_MASS_KG = 70.0
#: Height (m) of the reference adult the fractions describe.
REFERENCE_HEIGHT_M = 1.75
