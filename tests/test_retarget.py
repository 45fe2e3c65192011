"""Retargeting against the clip's own forward kinematics, and the export back to a skeleton."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from simglove.body import humanoid_for
from simglove.body.export import qpos_to_motion
from simglove.body.retarget import fk_errors, retarget
from simglove.canonical import BODIES, JOINT_NAMES
from simglove.motion.bvh import read_bvh
from simglove.motion.gait import builtin_walk


def test_builtin_walk_is_reproduced_exactly() -> None:
    m = builtin_walk(duration=2.0)
    h, roles = humanoid_for(m)
    errs = fk_errors(m, h, roles, retarget(m, h, roles))
    assert max(e[1] for e in errs.values()) < 1e-6


def test_cmu_clips_within_tolerance(cmu_clip) -> None:
    m = read_bvh(cmu_clip).motion.slice(1)  # frame 0 is CMU's T-pose reference
    h, roles = humanoid_for(m)
    errs = fk_errors(m, h, roles, retarget(m, h, roles))
    means = np.array([e[0] for e in errs.values()])
    maxes = np.array([e[1] for e in errs.values()])
    # The bound: 1 cm mean, 3 cm max. Hips, knees and ankles are solved exactly.
    assert means.mean() < 0.010, errs
    assert maxes.max() < 0.030, errs
    for r in ("left_knee", "right_knee", "left_ankle", "right_ankle"):
        assert errs[r][1] < 0.002, (r, errs[r])


def test_cmu_humanoid_has_the_clips_proportions(cmu_clip) -> None:
    m = read_bvh(cmu_clip).motion
    h, roles = humanoid_for(m)
    rest = m.skeleton.rest_positions()
    thigh = np.linalg.norm(rest[roles["left_knee"]] - rest[roles["left_hip"]])
    assert h.model.body("left_shin").pos[2] == pytest.approx(-thigh, rel=1e-7)


def test_export_skeleton_reproduces_mujoco_bodies() -> None:
    m = builtin_walk(duration=1.0)
    h, roles = humanoid_for(m)
    tr = retarget(m, h, roles)
    out = qpos_to_motion(h, tr.qpos, tr.fps)
    g = out.global_positions()
    data = mujoco.MjData(h.model)
    for t in (0, 20, 45):
        data.qpos[:] = tr.qpos[t]
        mujoco.mj_kinematics(h.model, data)
        ids = [h.model.body(b).id for b, _ in BODIES]
        assert np.allclose(g[t, :len(BODIES)], data.xpos[ids], atol=1e-7)
        hands = [out.skeleton.index(f"{s}Hand") for s in ("Left", "Right")]
        sites = [h.model.site(f"{s}_wrist").id for s in ("left", "right")]
        assert np.allclose(g[t, hands], data.site_xpos[sites], atol=1e-7)


def test_exported_bvh_reads_back_onto_the_same_motion(tmp_path) -> None:
    """An exported BVH (edited or physical results) is a valid input again: its wrists are found, and
    retargeting it gives back the same joint angles and root."""
    from simglove.motion.bvh import write_bvh

    m = builtin_walk(duration=1.0)
    h, roles = humanoid_for(m)
    tr = retarget(m, h, roles)
    write_bvh(qpos_to_motion(h, tr.qpos, tr.fps, name="walk"), tmp_path / "out.bvh")
    back = read_bvh(tmp_path / "out.bvh").motion
    h2, roles2 = humanoid_for(back)
    tr2 = retarget(back, h2, roles2)
    legs = [h.hinge_qpos[JOINT_NAMES.index(f"{s}_{j}")] for s in ("left", "right")
            for j in ("hip_flex", "knee", "ankle_flex")]
    assert np.degrees(np.abs(tr2.qpos[:, legs] - tr.qpos[:, legs])).max() < 0.05
    assert np.abs(tr2.qpos[:, :3] - tr.qpos[:, :3]).max() < 1e-3


def test_retarget_respects_joint_limits() -> None:
    m = builtin_walk(duration=1.0)
    h, roles = humanoid_for(m)
    q = retarget(m, h, roles).qpos[:, h.hinge_qpos]
    lo, hi = h.model.jnt_range[[h.model.joint(n).id for n in JOINT_NAMES]].T
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
