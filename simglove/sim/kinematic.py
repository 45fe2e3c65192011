"""Kinematic playback: set qpos frame by frame (no dynamics) and record what the body does."""

from __future__ import annotations

import mujoco

from simglove.body.builder import Humanoid
from simglove.body.retarget import QposTrajectory
from simglove.sim.record import Recorder, Recording


def play_kinematic(humanoid: Humanoid, traj: QposTrajectory) -> Recording:
    """Pose the humanoid at every frame of ``traj``; positions via ``mj_kinematics`` + ``mj_comPos``."""
    m = humanoid.model
    data = mujoco.MjData(m)
    rec = Recorder(humanoid, m, traj.n_frames)
    for q in traj.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        rec.add(data)
    return rec.finish(traj.fps, "kinematic")
