"""The predictive-sampling controller's configuration (:class:`SamplingConfig`) and the sensors its cost
reads (:data:`SENSORS_XML`); the controller itself is :mod:`simglove.sim.sampling`."""

from __future__ import annotations

from dataclasses import dataclass, fields
from numbers import Integral

from simglove.errors import ValidationError, check_nonnegative, unknown_choice

#: Sensors the cost reads, appended to the physics model (``physics_model(..., sensors=True)``), in
#: this order: whole-body COM (3, m), its linear velocity (3, m/s), the torso's z axis (3), the pelvis's
#: x axis (3), the left and right foot bodies' positions (3 + 3, m) and velocities (3 + 3, m/s), the
#: left and right toe bodies' positions (3 + 3, m) and velocities (3 + 3, m/s), the left and right toe
#: tip sites' positions (3 + 3, m).
#: :data:`SENSOR_SLICES` names them.
SENSORS_XML = """<sensor>
  <subtreecom name="sp_com" body="pelvis"/>
  <subtreelinvel name="sp_com_vel" body="pelvis"/>
  <framezaxis name="sp_torso_up" objtype="xbody" objname="torso"/>
  <framexaxis name="sp_pelvis_fwd" objtype="xbody" objname="pelvis"/>
  <framepos name="sp_left_foot" objtype="xbody" objname="left_foot"/>
  <framepos name="sp_right_foot" objtype="xbody" objname="right_foot"/>
  <framelinvel name="sp_left_foot_vel" objtype="xbody" objname="left_foot"/>
  <framelinvel name="sp_right_foot_vel" objtype="xbody" objname="right_foot"/>
  <framepos name="sp_left_toes" objtype="xbody" objname="left_toes"/>
  <framepos name="sp_right_toes" objtype="xbody" objname="right_toes"/>
  <framelinvel name="sp_left_toes_vel" objtype="xbody" objname="left_toes"/>
  <framelinvel name="sp_right_toes_vel" objtype="xbody" objname="right_toes"/>
  <framepos name="sp_left_tip" objtype="site" objname="left_toe_tip"/>
  <framepos name="sp_right_tip" objtype="site" objname="right_toe_tip"/>
</sensor>"""
SENSOR_SLICES = {"com": slice(0, 3), "com_vel": slice(3, 6), "torso_up": slice(6, 9),
                 "pelvis_fwd": slice(9, 12), "feet": slice(12, 18), "feet_vel": slice(18, 24),
                 "toes": slice(24, 30), "toes_vel": slice(30, 36), "tips": slice(36, 42)}
N_SENSORS = 42
#: ``w_drag``'s band (m): a foot or toe body this close to its flat height counts fully.
DRAG_BAND_M = 0.01
#: Gaussian sigma (s) over which :attr:`SamplingConfig.feet_zmp` averages the course's acceleration:
#: about as wide as :func:`simglove.lean.lean_series`'s triangular window of a gait cycle each side,
#: so the sway of each step cancels and what is left is the turn's and the speed changes'.
ZMP_SMOOTH_S = 0.4
#: The largest values of :class:`SamplingConfig`'s size fields: far beyond any useful setting (the
#: defaults are 0.5 s, 32, 3, 2, all cores, 20 ms), short of a plan that exhausts memory.
UPPER_BOUNDS = {"horizon_s": 5.0, "samples": 1024, "knots": 64, "plan_step": 10, "threads": 256,
                "replan_s": 10.0}
#: Joint groups (:data:`simglove.sim.gains.GAINS`) whose targets the candidates may offset.
OFFSET_GROUPS = ("spine", "hip_flex", "hip_other", "knee", "ankle", "toe", "neck", "shoulder", "elbow")


@dataclass(frozen=True)
class SamplingConfig:
    """The predictive-sampling controller (``play_physical(balance=SamplingConfig(...))``; ``--balance
    sampling``). Defaults measured on the five-motion grid (``docs/physics.md``, *Balance by predictive
    sampling*).

    Attributes:
        horizon_s: rollout length (s); 0.3 s fell where 0.5 s stood.
        knots: knots of the piecewise-linear offset over the horizon (>= 2).
        samples: candidates per plan (>= 2): the shifted plan, ``samples - 2`` noisy ones, no offset
            (16 let two of the grid's five motions fall where 32 stood all five).
        elite: candidates averaged into the kept plan (1 to ``samples``): 1 keeps the cheapest alone
            (predictive sampling); k the mean of the k cheapest (the cross-entropy method's mean update,
            without its variance update). The mean averages away the noise in the directions the cost
            does not see, so the offsets stay smaller: closer tracking, less skate (4: the grid's 20
            runs stand, as with 1; 8: 18 of 20; 16: none of the five from the first frame).
        sigma: standard deviation of the knot noise (rad).
        replan_s: a plan at the first playback tick at least this long after the last plan (s; with
            20 ms and the 8 ms ticks mixed with 60 Hz frame records: every 24 or 26 ms, 25 on average).
        groups: joint groups whose targets are offset (:data:`OFFSET_GROUPS`).
        threads: rollout threads (0: all cores).
        plan_step: the rollouts' physics step, in played steps (1: the played 2 ms; 2: 4 ms, half the
            rollout steps per plan, the plan's cost halved). The controls are averaged over each rollout
            step, so the integrator servos' targets arrive where the played ones do. 2 against 1: the
            motions measured stand and meet the same figures, at 1.8x the speed; 3 stood too, with the
            zigzag's skate and knee tracking at their bounds (``docs/physics.md``, *Rollouts on a 4 ms
            step*).
        plan_noslip: the rollouts' no-slip iterations (``None``: the played model's; 0 is 2 % faster at
            4 ms, 15 % on the played step, with the edited turn's lean ratio 0.73 against 0.83).
        seed: of the noise; a playback is deterministic for a given seed and thread count.
        w_com, w_com_z, w_com_vel: COM against the course: horizontal (1/m²), height (1/m²), horizontal
            velocity (s²/m²).
        w_upright, w_heading: torso up axis and pelvis forward axis against the clip's (squared norm of
            the axis difference; ``w_upright`` 3 against 10: skate, hip and knee tracking lower on the
            grid, which stands as before).
        w_feet: feet relative to the COM against the clip's (1/m²): the left foot relative to the right,
            and their midpoint relative to the COM along the heading and in height.
        w_feet_side: the feet's midpoint relative to the COM across the heading (1/m²): a body that
            turns leans its COM over its feet; the clip's (kinematic) lean is not the physical one.
        feet_zmp: how much of the inverted pendulum's support shift across the heading the feet's
            target carries (0: the clip's feet relative to its COM; 1: those moved sideways by the
            part across the heading of ``-(h/g)·a``, :func:`~simglove.sim.sampling.support_shift`:
            ``a`` the COM course's horizontal acceleration averaged over about a gait cycle, ``h`` the
            COM's height). To
            follow a curved course the ground must push the COM toward the curve's centre, which it
            can only do from a support outside the COM; the clip, whose feet were placed
            kinematically, has them under it.
        w_offset: squared offsets (1/rad²).
        w_joint: squared error of the offset groups' hinge angles against the clip's (1/rad², summed).
        w_slip: squared horizontal speed of each foot body, times the clip's stance weight of that
            foot (s²/m²): a planted foot stays where it is.
        w_drag: squared horizontal speed of each simulated foot and toe body near the floor (s²/m²;
            full within :data:`DRAG_BAND_M` of its flat height, none 2 cm above that): whatever the
            clip does, what touches the floor does not slide.
        w_lift: squared horizontal speed of each simulated toe body near the floor (s²/m²; the band of
            ``w_drag``) times the clip's swing weight of that foot (1 minus its stance weight): a foot the
            clip has lifted does not drag its toes forward along the floor (where the grid's skate
            came from: the front toe corners in the frames after the clip's toe-off).
        w_clear: squared height (1/m²) by which each simulated toe tip is below the clip's toe tip, times
            the clip's swing weight of that foot and the clip's touch weight of the other (a step's
            swing; not a hop's or a run's flight, where the body jumps lower than the clip): a foot the
            clip has lifted clears the floor as the clip's does. A swing that lags the clip by some 50
            ms grazes the floor with its toe at swing speed; the zigzag's and CMU 08_10's skate was
            mostly that (1000: both within 2 mm/frame from two starts each; 500: the zigzag 2.26 from
            frame 0; 3000, not gated: a fall).
    """

    horizon_s: float = 0.5
    knots: int = 3
    samples: int = 32
    elite: int = 4
    sigma: float = 0.1
    replan_s: float = 0.02
    groups: tuple[str, ...] = ("spine", "hip_flex", "hip_other", "knee", "ankle")
    threads: int = 0
    plan_step: int = 2
    plan_noslip: int | None = None
    seed: int = 0
    w_com: float = 10.0
    w_com_z: float = 30.0
    w_com_vel: float = 1.0
    w_upright: float = 3.0
    w_heading: float = 2.0
    w_feet: float = 5.0
    w_feet_side: float = 5.0
    feet_zmp: float = 1.0
    w_offset: float = 0.3
    w_joint: float = 0.0
    w_slip: float = 0.0
    w_drag: float = 0.0
    w_lift: float = 0.0
    w_clear: float = 1000.0

    def __post_init__(self) -> None:
        # An optional count ("int | None") is checked as a count unless it is None.
        ints = [f.name for f in fields(self)
                if f.type == "int" or (f.type == "int | None" and getattr(self, f.name) is not None)]
        check_nonnegative("SamplingConfig", self, [f.name for f in fields(self) if f.type == "float"] + ints)
        for name in ints:
            v = getattr(self, name)
            if not isinstance(v, Integral):  # numpy's integers too
                raise ValidationError(f"SamplingConfig {name} must be a whole number, got {v!r}")
        if not isinstance(self.groups, tuple) or not self.groups:
            raise ValidationError(f"SamplingConfig groups must be a non-empty tuple of joint groups "
                                  f"(valid: {', '.join(OFFSET_GROUPS)}), got {self.groups!r}")
        if self.horizon_s <= 0 or self.replan_s <= 0:
            raise ValidationError(f"SamplingConfig horizon_s and replan_s must be > 0, got "
                                  f"{self.horizon_s} and {self.replan_s}")
        if self.plan_step < 1:
            raise ValidationError(f"SamplingConfig plan_step must be >= 1, got {self.plan_step}")
        if self.knots < 2 or self.samples < 2 or self.threads < 0:
            raise ValidationError(f"SamplingConfig needs knots >= 2, samples >= 2 and threads >= 0, got "
                                  f"{self.knots}, {self.samples}, {self.threads}")
        if not 1 <= self.elite <= self.samples:
            raise ValidationError(f"SamplingConfig elite must be in 1..samples ({self.samples}), got "
                                  f"{self.elite}")
        for name, most in UPPER_BOUNDS.items():
            if getattr(self, name) > most:
                raise ValidationError(f"SamplingConfig {name} must be at most {most:g} (a plan's memory and "
                                      f"time grow with it), got {getattr(self, name)!r}")
        for g in self.groups:
            if g not in OFFSET_GROUPS:
                raise ValidationError(unknown_choice("SamplingConfig group", g, OFFSET_GROUPS))
