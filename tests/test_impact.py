"""Impact sub-stepping: a box striking the floor sinks less, time and the model are kept."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simglove.errors import ValidationError
from simglove.sim.impact import IMPACT_SUBSTEPS, ImpactSteps
from simglove.sim.model import CONTACT_SOLREF

DT = 0.002
SIZE = (0.1, 0.05, 0.03)
XML = f"""
<mujoco>
  <option timestep="{DT}" integrator="implicitfast"/>
  <default><geom solref="{CONTACT_SOLREF[0]} {CONTACT_SOLREF[1]}"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 .1"/>
    <body name="foot" pos="0 0 0.5">
      <freejoint/>
      <geom name="box" type="box" size="{SIZE[0]} {SIZE[1]} {SIZE[2]}" mass="2"/>
    </body>
  </worldbody>
</mujoco>
"""


def _drop(substeps: int, v0: float, height: float = 0.10, seconds: float = 0.3) -> tuple[float, float, int]:
    """Drop the box from ``height`` m at ``v0`` m/s down, one step per segment: deepest corner (m) over
    all steps, final time (s), fine steps taken."""
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    d.qpos[2] = SIZE[2] + height
    d.qvel[2] = -v0
    box = np.array([m.geom("box").id])
    imp = ImpactSteps(m, box, m.geom_size[box].copy(), substeps)
    deepest, fine = 0.0, 0
    for s in range(round(seconds / DT)):
        fine += imp.advance(d, s * DT, 1, split=False)
        assert m.opt.timestep == DT and np.allclose(m.geom_solref[:, 0], CONTACT_SOLREF[0])  # restored
        deepest = min(deepest, _lowest(m, d))
    return deepest, float(d.time), fine


def _corners(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """``(8, 3)`` world corners of the box, from its pose (the independent oracle)."""
    g = m.geom("box").id
    R = d.geom_xmat[g].reshape(3, 3)
    return np.array([d.geom_xpos[g] + R @ (np.array([sx, sy, sz]) * SIZE)
                     for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def _lowest(m: mujoco.MjModel, d: mujoco.MjData) -> float:
    """Lowest box corner (m) at ``d``'s current positions, measured on a copy: ``d``'s own kinematics
    stay one step old, as the playback loop leaves them."""
    probe = mujoco.MjData(m)
    probe.qpos[:] = d.qpos
    mujoco.mj_kinematics(m, probe)
    return float(_corners(m, probe)[:, 2].min())


def test_the_scanned_corners_hold_the_lowest_point_in_any_orientation() -> None:
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    box = np.array([m.geom("box").id])
    imp = ImpactSteps(m, box, m.geom_size[box].copy())
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        d.qpos[3:7] = q / np.linalg.norm(q)  # upside down included
        mujoco.mj_kinematics(m, d)
        z = np.sort(_corners(m, d)[:, 2])
        (zc, a, b), = imp.box_terms(d)
        got = np.sort([zc + sa * a + sb * b for sa in (-1, 1) for sb in (-1, 1)])
        assert got[0] == pytest.approx(z[0], abs=1e-12)
        assert all(np.isclose(z, v, atol=1e-12).any() for v in got)  # four real corners


def test_substeps_are_validated() -> None:
    m = mujoco.MjModel.from_xml_string(XML)
    box = np.array([m.geom("box").id])
    for bad in (0, -3, 2.7, True):
        with pytest.raises(ValidationError, match="impact_substeps"):
            ImpactSteps(m, box, m.geom_size[box].copy(), bad)


def test_a_hard_strike_sinks_less_in_the_same_time() -> None:
    # How deep a 5 m/s strike sinks at the 2 ms step depends on where the last step before it ends:
    # drop from ten heights a millimetre apart (the step travels 1 cm).
    heights = 0.10 + 0.001 * np.arange(10)
    coarse = -np.array([_drop(1, 5.0, height=h)[0] for h in heights])  # depths, m
    fine = []
    for h in heights:
        z, t, n = _drop(IMPACT_SUBSTEPS, 5.0, height=h)
        assert n > 0 and t == pytest.approx(_drop(1, 5.0, height=h)[1], abs=1e-9)  # the same time passes
        fine.append(-z)
    assert coarse.max() > 0.008  # up to ~1 cm at the normal step (measured 0.2-9.6 mm)
    assert max(fine) < 0.003  # measured 0.1-2.1 mm
    assert np.mean(fine) < 0.4 * np.mean(coarse)


def test_a_gentle_touch_down_and_a_resting_box_take_normal_steps() -> None:
    # From 2 mm at 0.1 m/s the box lands at ~0.22 m/s, under the trigger speed (IMPACT_SPEED_M_S).
    gentle, _, n = _drop(IMPACT_SUBSTEPS, 0.1, height=0.002, seconds=0.2)
    assert n == 0 and gentle > -0.001
    # From 1 cm at 0.3 m/s it lands at ~0.5 m/s: over it, so fine steps, and it sinks under 1 mm.
    faster, _, n = _drop(IMPACT_SUBSTEPS, 0.3, height=0.01, seconds=0.2)
    assert n > 0 and faster > -0.001
    resting, _, n_rest = _drop(IMPACT_SUBSTEPS, 0.0, height=-0.0005, seconds=0.5)
    assert n_rest == 0 and resting > -0.002


def test_a_faster_strike_gets_finer_steps_and_sinks_less() -> None:
    from simglove.sim import impact
    from simglove.sim.impact import IMPACT_FAST_M_S, IMPACT_MAX_SUBSTEPS

    def strike(v0: float, substeps: int) -> tuple[float, float]:
        m = mujoco.MjModel.from_xml_string(XML)
        d = mujoco.MjData(m)
        d.qpos[2] = SIZE[2] + 0.10
        d.qvel[2] = -v0
        box = np.array([m.geom("box").id])
        imp = ImpactSteps(m, box, m.geom_size[box].copy(), substeps)
        fine, deepest = 0, 0.0
        for s in range(150):
            fine += imp.advance(d, s * DT, 1, split=False)
            deepest = min(deepest, _lowest(m, d))
        assert imp.covered > 0
        return fine / imp.covered, -deepest

    k_slow, _ = strike(3.0, IMPACT_SUBSTEPS)
    assert k_slow == IMPACT_SUBSTEPS
    fast = 3.0 * IMPACT_FAST_M_S
    k_fast, deep = strike(fast, IMPACT_SUBSTEPS)
    assert IMPACT_SUBSTEPS < k_fast <= IMPACT_MAX_SUBSTEPS
    saved = impact.IMPACT_FAST_M_S
    try:
        impact.IMPACT_FAST_M_S = 1e9  # no speed scaling: always 3x
        k_fixed, deep_fixed = strike(fast, IMPACT_SUBSTEPS)
    finally:
        impact.IMPACT_FAST_M_S = saved
    assert k_fixed == IMPACT_SUBSTEPS and deep < deep_fixed
    k_many, _ = strike(fast, 2 * IMPACT_MAX_SUBSTEPS)  # a finer setting is never coarsened
    assert k_many >= 2 * IMPACT_MAX_SUBSTEPS
