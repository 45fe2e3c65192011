"""The virtual hand's MuJoCo model (``models/hand.xml``) and the names and numbers code needs from it.

:func:`load_hand_model` compiles the MJCF and wraps it in a :class:`HandModel`: actuator order,
sensor slices and the index/middle finger geometry (read from the compiled model, so the planner's
kinematics in :mod:`simglove.hand.kinematics` always match the XML).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.errors import ModelError
from simglove.resources import model_path

#: The two "legs", in the order every per-leg array uses.
LEGS: tuple[str, ...] = ("index", "middle")

#: Actuator order of ``ctrl`` rows (must match hand.xml's <actuator> block).
ACTUATORS: tuple[str, ...] = (
    "index_abd", "index_mcp", "index_pip",
    "middle_abd", "middle_mcp", "middle_pip",
    "ring_mcp", "ring_pip", "little_mcp", "little_pip",
    "thumb_cmc_abd", "thumb_cmc", "thumb_mcp", "thumb_ip",
)

#: Joints whose flexion a glove bend sensor sums, per finger in take order (thumb..little).
BEND_JOINTS: dict[str, tuple[str, ...]] = {
    "thumb": ("thumb_cmc", "thumb_mcp", "thumb_ip"),
    "index": ("index_mcp", "index_pip", "index_dip"),
    "middle": ("middle_mcp", "middle_pip", "middle_dip"),
    "ring": ("ring_mcp", "ring_pip", "ring_dip"),
    "little": ("little_mcp", "little_pip", "little_dip"),
}


@dataclass(frozen=True)
class FingerGeometry:
    """Kinematics of one walking finger, in the palm frame (see hand.xml), metres and radians.

    Attributes:
        mcp: ``(3,)`` MCP joint centre in the palm frame.
        lengths: ``(3,)`` MCP->PIP, PIP->DIP, DIP->fingertip-sphere centre.
        tip_radius: fingertip sphere radius.
        abd_sign: +1 if positive abduction turns the finger toward +y (index), -1 otherwise.
        dip_ratio: DIP / PIP coupling coefficient of the joint equality.
        abd_range, mcp_range, pip_range: ``(lo, hi)`` joint limits.
    """

    mcp: NDArray[np.float64]
    lengths: NDArray[np.float64]
    tip_radius: float
    abd_sign: float
    dip_ratio: float
    abd_range: tuple[float, float]
    mcp_range: tuple[float, float]
    pip_range: tuple[float, float]


@dataclass(frozen=True, eq=False)
class HandModel:
    """A compiled hand model plus the indices code uses.

    Attributes:
        model: the ``mujoco.MjModel`` (callers may change ``vis`` settings, not the physics).
        path: the MJCF file.
        fingers: geometry of ``index`` and ``middle``.
        actuator_ids: actuator name -> index into ``ctrl``.
        sensor_slices: sensor name -> slice of ``sensordata``.
        joint_qpos: joint name -> index into ``qpos`` (hinges only).
        ctrl_range: ``(nu, 2)`` actuator control limits, radians.
    """

    model: mujoco.MjModel
    path: Path
    fingers: dict[str, FingerGeometry]
    actuator_ids: dict[str, int]
    sensor_slices: dict[str, slice]
    joint_qpos: dict[str, int]
    ctrl_range: NDArray[np.float64]

    @property
    def timestep(self) -> float:
        """Physics step, seconds."""
        return float(self.model.opt.timestep)

    def sensor(self, sensordata: NDArray[np.float64], name: str) -> NDArray[np.float64]:
        """Columns of sensor ``name`` from ``(..., nsensordata)`` data."""
        return sensordata[..., self.sensor_slices[name]]


def _finger_geometry(m: mujoco.MjModel, name: str) -> FingerGeometry:
    def body(n: str) -> int:
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)

    def joint(n: str) -> int:
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)

    prox, mid, dist = body(f"{name}_prox"), body(f"{name}_mid"), body(f"{name}_dist")
    tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{name}_tip")
    if min(prox, mid, dist, tip) < 0:
        raise ModelError(f"hand model lacks the {name} finger bodies/geoms it needs")
    for b in (prox, mid, dist):
        if not np.allclose(m.body_quat[b], (1.0, 0.0, 0.0, 0.0)):
            raise ModelError(f"finger body {m.body(b).name} must not be rotated in the palm frame")
    abd = joint(f"{name}_abd")
    mcp, pip, dip = joint(f"{name}_mcp"), joint(f"{name}_pip"), joint(f"{name}_dip")
    if not np.allclose(np.abs(m.jnt_axis[abd]), (0.0, 0.0, 1.0)):
        raise ModelError(f"{name}_abd must turn about the palm's z axis")
    ratio = None
    for e in range(m.neq):
        if (
            m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
            and m.eq_obj1id[e] == dip
            and m.eq_obj2id[e] == pip
        ):
            ratio = float(m.eq_data[e, 1])
    if ratio is None:
        raise ModelError(f"hand model lacks the {name} DIP-PIP joint coupling")
    return FingerGeometry(
        mcp=np.array(m.body_pos[prox], dtype=np.float64),
        lengths=np.array(
            [m.body_pos[mid][0], m.body_pos[dist][0], m.geom_pos[tip][0]], dtype=np.float64
        ),
        tip_radius=float(m.geom_size[tip][0]),
        abd_sign=float(np.sign(m.jnt_axis[abd][2])),
        dip_ratio=ratio,
        abd_range=(float(m.jnt_range[abd][0]), float(m.jnt_range[abd][1])),
        mcp_range=(float(m.jnt_range[mcp][0]), float(m.jnt_range[mcp][1])),
        pip_range=(float(m.jnt_range[pip][0]), float(m.jnt_range[pip][1])),
    )


def load_hand_model(path: str | os.PathLike[str] | None = None) -> HandModel:
    """Compile ``models/hand.xml`` (or ``path``) and index it.

    Raises:
        ModelError: the file is missing, does not compile, or lacks a body/actuator/sensor the
            performer needs.
    """
    p = Path(path) if path is not None else model_path("hand")
    if not p.is_file():
        raise ModelError(f"hand model {p} does not exist")
    try:
        m = mujoco.MjModel.from_xml_path(str(p))
    except ValueError as err:
        raise ModelError(f"{p}: {err}") from None
    names = [m.actuator(i).name for i in range(m.nu)]
    if tuple(names) != ACTUATORS:
        raise ModelError(f"{p}: actuators must be {', '.join(ACTUATORS)} in that order")
    slices = {}
    for i in range(m.nsensor):
        adr, dim = int(m.sensor_adr[i]), int(m.sensor_dim[i])
        slices[m.sensor(i).name] = slice(adr, adr + dim)
    per_leg = ("touch", "tip_pos", "tip_vel", "tip_angvel")
    needed = [f"{f}_{s}" for f in LEGS for s in per_leg] + [
        "wrist_pos", "wrist_quat", "index_abd", "middle_abd",
        *(j for js in BEND_JOINTS.values() for j in js),
    ]
    missing = [n for n in needed if n not in slices]
    if missing:
        raise ModelError(f"{p}: missing sensor(s) {', '.join(missing)}")
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wrist_target") < 0:
        raise ModelError(f"{p}: lacks the mocap body 'wrist_target'")
    joints = {
        m.joint(j).name: int(m.jnt_qposadr[j])
        for j in range(m.njnt)
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    }
    return HandModel(
        model=m,
        path=p,
        fingers={f: _finger_geometry(m, f) for f in LEGS},
        actuator_ids={n: i for i, n in enumerate(names)},
        sensor_slices=slices,
        joint_qpos=joints,
        ctrl_range=np.array(m.actuator_ctrlrange, dtype=np.float64),
    )
