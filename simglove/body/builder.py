"""Build the canonical MuJoCo humanoid for a clip: its proportions, de Leva masses, a PD actuator per hinge.

The model is generated as MJCF text (kept so it can be saved and read on its own), then compiled.
Body frames at the zero configuration are parallel to the world (x forward, y left, z up); limbs hang
straight down; the canonical joints and their sign conventions are the table in
:mod:`simglove.canonical`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.body.anthropometry import BODY_MASS_FRACTION, DEFAULT_BODY_MASS_KG, HEIGHT_FRACTION
from simglove.body.dims import BodyDims
from simglove.canonical import JOINT_NAMES, JOINTS, SIDES
from simglove.errors import ModelError, ValidationError
from simglove.sim.gains import gains_for, scaled

#: Physics timestep (s). 2 ms keeps PD-driven contact stable with implicitfast.
TIMESTEP = 0.002


def _fmt(v: object) -> str:
    a = np.atleast_1d(np.asarray(v, dtype=np.float64))
    return " ".join(f"{x:.9g}" for x in a)


def _sub(parent: ET.Element, tag: str, **attrs: object) -> ET.Element:
    return ET.SubElement(parent, tag, {k: (v if isinstance(v, str) else _fmt(v)) for k, v in attrs.items()})


def _look_xyaxes(direction: NDArray[np.float64]) -> str:
    """Camera ``xyaxes`` for a camera looking along ``direction`` with world z up in the image."""
    d = direction / np.linalg.norm(direction)
    x = np.cross(d, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, d)
    return _fmt(np.concatenate([x, y]))


def _yaw_quat(v: NDArray[np.float64]) -> NDArray[np.float64]:
    yaw = np.arctan2(v[1], v[0])
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class _Writer:
    def __init__(self, dims: BodyDims, mass: float) -> None:
        self.d = dims
        self.mass = mass

    def _joints(self, body: ET.Element, body_name: str) -> None:
        for js in JOINTS:
            if js.body != body_name:
                continue
            g = scaled(gains_for(js.group), self.mass)
            _sub(body, "joint", name=js.name, type="hinge", axis=js.axis, range=js.range,
                 armature=g.armature, damping=g.damping)

    def _geom(self, body: ET.Element, name: str, frac: float, **attrs: object) -> None:
        _sub(body, "geom", name=name, mass=frac * self.mass, **attrs)

    def leg(self, pelvis: ET.Element, s: str) -> None:
        d = self.d
        H = d.height
        thigh = _sub(pelvis, "body", name=f"{s}_thigh", pos=d.hip[s])
        self._joints(thigh, f"{s}_thigh")
        self._geom(thigh, f"{s}_thigh", BODY_MASS_FRACTION[f"{s}_thigh"], type="capsule",
                   fromto=[0, 0, -0.06 * d.thigh[s], 0, 0, -0.94 * d.thigh[s]], size=d.radius("thigh_radius"))
        shin = _sub(thigh, "body", name=f"{s}_shin", pos=[0, 0, -d.thigh[s]])
        self._joints(shin, f"{s}_shin")
        self._geom(shin, f"{s}_shin", BODY_MASS_FRACTION[f"{s}_shin"], type="capsule",
                   fromto=[0, 0, -0.05 * d.shin[s], 0, 0, -0.92 * d.shin[s]], size=d.radius("shin_radius"))
        foot = _sub(shin, "body", name=f"{s}_foot", pos=[0, 0, -d.shin[s]])
        self._joints(foot, f"{s}_foot")
        toe = d.toe[s]
        heel = HEIGHT_FRACTION["heel_behind_ankle"] * H
        length = float(np.hypot(toe[0], toe[1])) + heel
        half_w = 0.5 * HEIGHT_FRACTION["foot_width"] * H
        half_h = 0.5 * d.ankle_height
        axis = np.array([toe[0], toe[1], 0.0]) / np.hypot(toe[0], toe[1])
        centre = axis * (0.5 * length - heel) + [0, 0, -half_h * 1.0]
        self._geom(foot, f"{s}_foot", BODY_MASS_FRACTION[f"{s}_foot"], type="box", pos=centre,
                   quat=_yaw_quat(axis), size=[0.5 * length, half_w, half_h], rgba=".35 .35 .45 1",
                   friction="1.0 0.02 0.001")
        toes = _sub(foot, "body", name=f"{s}_toes", pos=toe)
        self._joints(toes, f"{s}_toes")
        tip = d.toe_tip[s]
        _sub(toes, "site", name=f"{s}_toe_tip", pos=tip, size=0.01)
        tlen = max(float(np.hypot(tip[0], tip[1])), 0.02)
        toe_h = 0.5 * (d.ankle_height + toe[2])  # half the toe joint's height above the sole
        self._geom(toes, f"{s}_toes", BODY_MASS_FRACTION[f"{s}_toes"], type="box",
                   pos=axis * 0.5 * tlen + [0, 0, -toe_h], quat=_yaw_quat(axis),
                   size=[0.5 * tlen, half_w * 0.9, toe_h], rgba=".35 .35 .45 1",
                   friction="1.0 0.02 0.001")

    def arm(self, torso: ET.Element, s: str) -> None:
        d = self.d
        ua = _sub(torso, "body", name=f"{s}_upper_arm", pos=d.shoulder[s])
        self._joints(ua, f"{s}_upper_arm")
        self._geom(ua, f"{s}_upper_arm", BODY_MASS_FRACTION[f"{s}_upper_arm"], type="capsule",
                   fromto=[0, 0, -0.05 * d.upper_arm[s], 0, 0, -0.92 * d.upper_arm[s]],
                   size=d.radius("upper_arm_radius"))
        fa = _sub(ua, "body", name=f"{s}_forearm", pos=[0, 0, -d.upper_arm[s]])
        self._joints(fa, f"{s}_forearm")
        frac = BODY_MASS_FRACTION[f"{s}_forearm"]
        self._geom(fa, f"{s}_forearm", frac * 0.73, type="capsule",
                   fromto=[0, 0, -0.05 * d.forearm[s], 0, 0, -0.95 * d.forearm[s]],
                   size=d.radius("forearm_radius"))
        _sub(fa, "site", name=f"{s}_wrist", pos=[0, 0, -d.forearm[s]], size=0.01)
        self._geom(fa, f"{s}_hand", frac * 0.27, type="capsule",
                   fromto=[0, 0, -d.forearm[s] - 0.15 * d.hand[s], 0, 0, -d.forearm[s] - 0.8 * d.hand[s]],
                   size=d.radius("forearm_radius") * 1.1)

    def trunk(self, pelvis: ET.Element) -> ET.Element:
        d = self.d
        hl, hr = d.hip["left"], d.hip["right"]
        self._geom(pelvis, "pelvis", BODY_MASS_FRACTION["pelvis"], type="capsule",
                   fromto=np.concatenate([hl * [1, 0.8, 1], hr * [1, 0.8, 1]]),
                   size=d.radius("pelvis_radius"))
        torso = _sub(pelvis, "body", name="torso", pos=d.lumbar)
        self._joints(torso, "torso")
        r = d.radius("torso_radius")
        sl, sr = d.shoulder["left"], d.shoulder["right"]
        top = 0.5 * (sl + sr) - [0, 0, r]
        self._geom(torso, "torso", BODY_MASS_FRACTION["torso"] * 0.75, type="capsule",
                   fromto=np.concatenate([[0, 0, r * 0.8], top]), size=r * 1.15)
        self._geom(torso, "chest", BODY_MASS_FRACTION["torso"] * 0.25, type="capsule",
                   fromto=np.concatenate([sl * [1, 0.75, 1] - [0, 0, r * 0.6],
                                          sr * [1, 0.75, 1] - [0, 0, r * 0.6]]), size=r * 0.9)
        head = _sub(torso, "body", name="head", pos=d.neck)
        self._joints(head, "head")
        _sub(head, "site", name="head_top", pos=d.head_top, size=0.01)
        top_h = d.head_top
        hr_ = 0.5 * float(np.linalg.norm(top_h)) * 0.75
        self._geom(head, "head", BODY_MASS_FRACTION["head"], type="sphere",
                   pos=top_h - top_h / np.linalg.norm(top_h) * hr_, size=hr_, rgba=".85 .7 .6 1")
        return torso

    def actuators(self, root: ET.Element) -> None:
        act = _sub(root, "actuator")
        for js in JOINTS:
            g = scaled(gains_for(js.group), self.mass)
            _sub(act, "position", name=js.name, joint=js.name, kp=g.kp, dampratio=g.dampratio,
                 ctrlrange=js.range, forcerange=[-g.torque_limit, g.torque_limit])


def humanoid_xml(dims: BodyDims, *, mass_kg: float = DEFAULT_BODY_MASS_KG, name: str = "humanoid") -> str:
    """MJCF text of the canonical humanoid sized by ``dims`` with total mass ``mass_kg``."""
    if not np.isfinite(mass_kg) or mass_kg <= 1.0:
        raise ValidationError(f"body mass must be > 1 kg, got {mass_kg}")
    w = _Writer(dims, mass_kg)
    root = ET.Element("mujoco", model=name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=str(TIMESTEP), integrator="implicitfast")
    vis = ET.SubElement(root, "visual")
    # Offscreen buffer sized for the default 640x480 video (make_renderer grows it on demand) and no
    # multisampling: on a CPU renderer (llvmpipe) 4x MSAA and a larger buffer cost 3-5x the frame time;
    # 16 x 8 capsule facets instead of 28 x 16 save another 15 % and look the same at 640 x 480.
    ET.SubElement(vis, "global", offwidth="640", offheight="480", azimuth="90", elevation="-15")
    ET.SubElement(vis, "quality", shadowsize="2048", offsamples="0", numslices="16", numstacks="8")
    ET.SubElement(vis, "headlight", ambient=".35 .35 .35", diffuse=".5 .5 .5", specular=".1 .1 .1")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="1", conaffinity="0", condim="3", rgba=".75 .6 .5 1")
    ET.SubElement(default, "joint", limited="true")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="sky", type="skybox", builtin="gradient",
                  rgb1=".55 .7 .85", rgb2=".15 .2 .3", width="64", height="64")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", rgb1=".42 .48 .55",
                  rgb2=".32 .37 .43", width="256", height="256", mark="edge", markrgb=".55 .6 .65")
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="1 1", texuniform="true")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", name="sun", pos="0 0 5", dir="0.3 0.3 -1", directional="true",
                  diffuse=".6 .6 .6")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 0.05", material="grid",
                  contype="0", conaffinity="1", friction="1.0 0.02 0.001")
    pelvis_h = dims.ankle_height + dims.shin["left"] + dims.thigh["left"] - dims.hip["left"][2]
    pelvis = _sub(world, "body", name="pelvis", pos=[0, 0, pelvis_h])
    ET.SubElement(pelvis, "freejoint", name="root")
    view = np.array([-0.35, 1.0, -0.22])
    _sub(pelvis, "camera", name="track", mode="trackcom", pos=-view / np.linalg.norm(view) * 3.6,
         xyaxes=_look_xyaxes(view))
    _sub(pelvis, "camera", name="side", mode="trackcom", pos=[0.0, -3.8, 0.2],
         xyaxes=_look_xyaxes(np.array([0.0, 1.0, -0.05])))
    torso = w.trunk(pelvis)
    for s in SIDES:
        w.arm(torso, s)
    for s in SIDES:
        w.leg(pelvis, s)
    w.actuators(root)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True, eq=False)
class Humanoid:
    """A built humanoid: its MJCF, dimensions, and index arrays into qpos/qvel.

    Attributes:
        xml: MJCF text (loadable on its own).
        dims: the :class:`BodyDims` it was built from.
        mass_kg: total body mass.
    """

    xml: str
    dims: BodyDims
    mass_kg: float

    @cached_property
    def model(self) -> mujoco.MjModel:
        """A compiled model (shared; use :meth:`new_model` for one you may modify)."""
        return self.new_model()

    def new_model(self) -> mujoco.MjModel:
        try:
            return mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:
            raise ModelError(f"humanoid MJCF did not compile: {exc}") from exc

    @cached_property
    def hinge_qpos(self) -> NDArray[np.int64]:
        """``(28,)`` qpos address of each canonical hinge, in :data:`JOINT_NAMES` order."""
        m = self.model
        return np.array([m.joint(n).qposadr[0] for n in JOINT_NAMES], dtype=np.int64)

    @cached_property
    def hinge_dof(self) -> NDArray[np.int64]:
        """``(28,)`` qvel address of each canonical hinge, in :data:`JOINT_NAMES` order."""
        m = self.model
        return np.array([m.joint(n).dofadr[0] for n in JOINT_NAMES], dtype=np.int64)

    @cached_property
    def actuator_of_hinge(self) -> NDArray[np.int64]:
        """``(28,)`` actuator id driving each canonical hinge."""
        m = self.model
        return np.array([m.actuator(n).id for n in JOINT_NAMES], dtype=np.int64)

    @cached_property
    def foot_geoms(self) -> dict[str, NDArray[np.int64]]:
        """Per side, the geom ids of the foot and toes (the contact geometry)."""
        m = self.model
        return {s: np.array([m.geom(f"{s}_foot").id, m.geom(f"{s}_toes").id]) for s in SIDES}

    @property
    def total_mass(self) -> float:
        return float(np.sum(self.model.body_mass))

    def save(self, path: str) -> None:
        from pathlib import Path

        Path(path).write_text(
            "<!-- Generated by simglove.body.builder from the built-in walk; canonical humanoid. -->\n"
            + self.xml + "\n"
        )


def build_humanoid(
    dims: BodyDims, *, mass_kg: float = DEFAULT_BODY_MASS_KG, name: str = "humanoid"
) -> Humanoid:
    """Build (and compile, to fail early) the humanoid for ``dims``."""
    h = Humanoid(humanoid_xml(dims, mass_kg=mass_kg, name=name), dims, float(mass_kg))
    _ = h.model
    return h
