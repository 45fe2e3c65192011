"""Impact sub-stepping: a box striking the floor sinks less, time and the model are kept."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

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
        mujoco.mj_kinematics(m, d)
        deepest = min(deepest, float(imp.corner_heights(d).min()))
    return deepest, float(d.time), fine


def test_corner_heights_are_the_box_corners() -> None:
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    d.qpos[3:7] = [0.9, 0.2, 0.3, 0.1]
    d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
    mujoco.mj_kinematics(m, d)
    g = m.geom("box").id
    R = d.geom_xmat[g].reshape(3, 3)
    corners = [d.geom_xpos[g] + R @ (np.array([sx, sy, sz]) * SIZE)
               for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    got = ImpactSteps(m, np.array([g]), m.geom_size[[g]].copy()).corner_heights(d)
    assert np.allclose(np.sort(got.ravel()), np.sort([c[2] for c in corners]))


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
    # From 1 cm at 0.3 m/s the box lands at ~0.5 m/s, under the trigger speed.
    gentle, _, n = _drop(IMPACT_SUBSTEPS, 0.3, height=0.01, seconds=0.2)
    assert n == 0 and gentle > -0.002
    resting, _, n_rest = _drop(IMPACT_SUBSTEPS, 0.0, height=-0.0005, seconds=0.5)
    assert n_rest == 0 and resting > -0.002


def test_a_faster_strike_gets_finer_steps() -> None:
    from simglove.sim.impact import IMPACT_FAST_M_S, IMPACT_MAX_SUBSTEPS

    for v0, k_min in ((3.0, IMPACT_SUBSTEPS), (3.0 * IMPACT_FAST_M_S, IMPACT_SUBSTEPS + 1)):
        m = mujoco.MjModel.from_xml_string(XML)
        d = mujoco.MjData(m)
        d.qpos[2] = SIZE[2] + 0.10
        d.qvel[2] = -v0
        box = np.array([m.geom("box").id])
        imp = ImpactSteps(m, box, m.geom_size[box].copy())
        fine = sum(imp.advance(d, s * DT, 1, split=False) for s in range(150))
        assert imp.covered > 0
        ratio = fine / imp.covered
        assert k_min <= ratio <= IMPACT_MAX_SUBSTEPS
        if v0 <= IMPACT_FAST_M_S:
            assert ratio == IMPACT_SUBSTEPS
