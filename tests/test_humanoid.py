"""The canonical humanoid: compiles, stands on its feet, has de Leva masses and human joint ranges."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from simglove.body import humanoid_for
from simglove.body.anthropometry import BODY_MASS_FRACTION
from simglove.canonical import BODIES, JOINT_NAMES, JOINTS, NQ
from simglove.motion.gait import builtin_walk

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def humanoid():
    return humanoid_for(builtin_walk(duration=2.0))[0]


def test_structure_matches_canonical_table(humanoid) -> None:
    m = humanoid.model
    assert m.nq == NQ and m.nu == len(JOINTS)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep <= 0.002
    for name, parent in BODIES:
        b = m.body(name)
        assert (m.body(int(b.parentid[0])).name == parent) if parent else b.parentid[0] == 0
    # Index arrays: forward (name -> address) and inverse (address -> name) agree.
    for i, name in enumerate(JOINT_NAMES):
        assert m.joint(int(np.flatnonzero(m.jnt_qposadr == humanoid.hinge_qpos[i])[0])).name == name
        assert m.actuator(int(humanoid.actuator_of_hinge[i])).name == name
        assert m.dof_armature[m.joint(name).dofadr[0]] > 0


def test_masses_follow_de_leva(humanoid) -> None:
    m = humanoid.model
    assert humanoid.total_mass == pytest.approx(70.0, rel=1e-6)
    for body, frac in BODY_MASS_FRACTION.items():
        assert m.body_mass[m.body(body).id] == pytest.approx(frac * 70.0, rel=1e-6)
    # Inertia is positive definite for every moving body.
    assert np.all(m.body_inertia[1:] > 0)


def test_joint_ranges_in_radians(humanoid) -> None:
    m = humanoid.model
    knee = m.joint("left_knee")
    assert np.allclose(knee.range, np.radians([-5.0, 150.0]))
    assert m.jnt_limited[knee.id]


def test_zero_pose_stands_on_floor_and_steps(humanoid) -> None:
    m = humanoid.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for s in ("left", "right"):
        g = m.geom(f"{s}_foot").id
        z = d.geom_xpos[g, 2] - np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_size[g]
        assert abs(z) < 0.02, f"{s} sole at {z:.3f} m"
    head = d.site_xpos[m.site("head_top").id, 2]
    assert head == pytest.approx(humanoid.dims.height, abs=0.05)
    d.ctrl[:] = 0.0
    for _ in range(250):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos))
    assert d.ncon > 0  # feet touch the floor


def test_saved_model_is_current_and_standalone(humanoid) -> None:
    path = REPO / "models" / "humanoid.xml"
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nq == NQ
    fresh = humanoid_for(builtin_walk())[0]
    assert path.read_text().split("\n", 1)[1].strip() == fresh.xml.strip(), (
        "models/humanoid.xml is stale: regenerate it with Humanoid.save"
    )
