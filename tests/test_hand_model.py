"""The hand model (models/hand.xml) and the planner's kinematics agree, and the fingers are human."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from simglove.errors import ModelError
from simglove.hand.kinematics import finger_fk, finger_ik
from simglove.hand.model import ACTUATORS, LEGS, HandModel, load_hand_model


@pytest.fixture(scope="module")
def hm() -> HandModel:
    return load_hand_model()


def test_compiles_with_human_dimensions_and_ranges(hm: HandModel) -> None:
    m = hm.model
    assert m.nu == len(ACTUATORS)
    idx, mid = hm.fingers["index"], hm.fingers["middle"]
    assert idx.lengths[0] == pytest.approx(0.040) and idx.lengths[1] == pytest.approx(0.025)
    assert idx.lengths.sum() + idx.tip_radius == pytest.approx(0.085)  # 40 + 25 + 20 mm
    assert mid.lengths.sum() > idx.lengths.sum()  # the middle finger is the longest
    deg = np.degrees
    for f in LEGS:
        g = hm.fingers[f]
        assert deg(g.mcp_range) == pytest.approx((-20.0, 90.0))
        assert deg(g.abd_range) == pytest.approx((-20.0, 20.0))
        assert deg(g.pip_range) == pytest.approx((0.0, 110.0))
        assert g.dip_ratio == pytest.approx(2.0 / 3.0, abs=0.01)
    assert m.opt.timestep == pytest.approx(0.002)
    desk = m.geom("desk")
    assert desk.friction[0] >= 0.8


def test_closed_form_fk_matches_mujoco(hm: HandModel) -> None:
    m, d = hm.model, mujoco.MjData(hm.model)
    rng = np.random.default_rng(0)
    palm = m.body("palm").id
    for f in LEGS:
        g = hm.fingers[f]
        for _ in range(5):
            q = np.array([[rng.uniform(-0.3, 0.3), rng.uniform(0, 1.5), rng.uniform(0, 1.8)]])
            d.qpos[:] = 0.0
            d.qpos[3] = 1.0
            d.qpos[hm.joint_qpos[f"{f}_abd"]] = q[0, 0]
            d.qpos[hm.joint_qpos[f"{f}_mcp"]] = q[0, 1]
            d.qpos[hm.joint_qpos[f"{f}_pip"]] = q[0, 2]
            d.qpos[hm.joint_qpos[f"{f}_dip"]] = g.dip_ratio * q[0, 2]
            mujoco.mj_kinematics(m, d)
            tip = d.geom_xpos[m.geom(f"{f}_tip").id]
            rel = d.xmat[palm].reshape(3, 3).T @ (tip - d.xpos[palm])
            np.testing.assert_allclose(finger_fk(g, q)[0], rel, atol=1e-9)


def test_ik_recovers_reachable_targets(hm: HandModel) -> None:
    g = hm.fingers["index"]
    rng = np.random.default_rng(1)
    q_true = np.column_stack(
        [rng.uniform(-0.2, 0.2, 200), rng.uniform(0.3, 1.3, 200), rng.uniform(0.2, 1.4, 200)]
    )
    target = finger_fk(g, q_true)
    q, err = finger_ik(g, target, q_true[:, 0], np.full(200, 1e-4), np.array([0.0, 0.7, 0.5]))
    assert np.max(err) < 1e-4
    np.testing.assert_allclose(finger_fk(g, q), target, atol=1e-4)


def test_dip_follows_pip_in_simulation(hm: HandModel) -> None:
    m, d = hm.model, mujoco.MjData(hm.model)
    mujoco.mj_resetData(m, d)
    d.mocap_pos[0] = d.qpos[:3] = (0.0, 0.0, 0.25)  # well above the desk
    d.ctrl[hm.actuator_ids["index_pip"]] = np.radians(60.0)
    for _ in range(500):
        mujoco.mj_step(m, d)
    pip = d.qpos[hm.joint_qpos["index_pip"]]
    dip = d.qpos[hm.joint_qpos["index_dip"]]
    assert np.degrees(pip) == pytest.approx(60.0, abs=3.0)
    assert dip == pytest.approx(2.0 / 3.0 * pip, abs=np.radians(2.0))


def test_missing_model_is_a_model_error(tmp_path: Path) -> None:
    with pytest.raises(ModelError):
        load_hand_model(tmp_path / "none.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body/></worldbody></mujoco>")
    with pytest.raises(ModelError):
        load_hand_model(bad)
