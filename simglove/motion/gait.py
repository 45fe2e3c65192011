"""The built-in walk: a procedural gait from published normative kinematics, grounded on its stance foot.

Joint-angle curves over the gait cycle (hip, knee, ankle and toe flexion; hip adduction; pelvis tilt,
obliquity and rotation; arm swing) are keypoint tables read off the normative adult walking data in
Winter (2009), *Biomechanics and Motor Control of Human Movement*, ch. 4, and Perry & Burnfield (2010),
*Gait Analysis*, interpolated by periodic cubic splines. Heel strike of the left foot is phase 0; the
right leg lags half a cycle. The hip and knee amplitudes are scaled so the stride matches the requested
speed; the root then moves so that the stance foot stays put (near-zero kinematic foot skate) and the
lowest stance-foot point stays on the floor.

Known limit: at the default cadence, speeds under about 1.1 m/s shorten the stride so much that the
terminal-swing foot passes within the metrics' 2 cm contact band, which reads as foot skate; lower the
cadence with the speed (as people do) to avoid it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from simglove.errors import ValidationError
from simglove.motion.motion import Motion
from simglove.motion.rotations import axis_angle_quat, quat_mul, quat_rotate
from simglove.motion.skeleton import Skeleton

# (percent of gait cycle, degrees). Positive: flexion / dorsiflexion / extension of the toes.
HIP_FLEX = [(0, 30), (10, 27), (20, 20), (30, 10), (40, 1), (50, -8), (55, -10), (60, -6), (65, 4),
            (70, 14), (75, 22), (80, 28), (87, 31), (93, 31), (100, 30)]
KNEE_FLEX = [(0, 5), (6, 13), (13, 18), (20, 15), (30, 8), (40, 5), (46, 7), (52, 13), (57, 26),
             (62, 44), (67, 59), (72, 66), (77, 65), (83, 55), (89, 36), (95, 15), (100, 5)]
ANKLE_DORSI = [(0, 0), (5, -5), (10, -3), (20, 3), (30, 7), (40, 10), (47, 10), (54, 3), (59, -10),
               (63, -15), (67, -6), (71, 3), (76, 8), (85, 7), (93, 2), (100, 0)]
TOE_EXT = [(0, 0), (40, 0), (48, 8), (55, 22), (61, 30), (66, 28), (72, 12), (80, 0), (100, 0)]
HIP_ADD = [(0, 2), (12, 7), (30, 5), (50, 1), (62, -4), (75, -5), (90, 0), (100, 2)]
# Pelvis about the left stance: obliquity (right side drops in left stance), rotation (left side forward
# at left heel strike), anterior tilt (two bumps a cycle).
PELVIS_OBLIQ = [(0, 0), (12, 4), (30, 2), (50, 0), (62, -4), (80, -2), (100, 0)]
PELVIS_ROT = [(0, 4), (25, 0), (50, -4), (75, 0), (100, 4)]
PELVIS_TILT = [(0, 5), (12, 6), (30, 4), (50, 5), (62, 6), (80, 4), (100, 5)]

# Winter (2009) Fig. 4.1 proportions of standing height H.
_P = {
    "hip_height": 0.530, "hip_half_width": 0.050, "thigh": 0.245, "shank": 0.246, "ankle": 0.039,
    "foot_fwd": 0.080, "toe_drop": 0.024, "toe_len": 0.042, "heel_back": 0.030,
    "spine": 0.100, "spine1": 0.100, "neck": 0.110, "head": 0.050, "head_top": 0.110,
    "collar_up": 0.070, "collar_side": 0.020, "shoulder_side": 0.109, "shoulder_up": 0.018,
    "upper_arm": 0.186, "forearm": 0.146, "hand": 0.108,
}


def _curve(table: list[tuple[float, float]]) -> CubicSpline:
    x = np.array([p for p, _ in table], dtype=np.float64) / 100.0
    y = np.radians([v for _, v in table])
    y[-1] = y[0]
    return CubicSpline(x, y, bc_type="periodic")


def walk_skeleton(height: float = 1.75) -> Skeleton:
    """A CMU-named skeleton in the canonical rest pose (facing +x, arms down), ``height`` metres tall."""
    H = height
    P = {k: v * H for k, v in _P.items()}
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    ends: list[tuple[int, list[float]]] = []

    def add(name: str, parent: int, off: list[float]) -> int:
        names.append(name)
        parents.append(parent)
        offsets.append(off)
        return len(names) - 1

    hips = add("Hips", -1, [0.0, 0.0, P["hip_height"]])
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        up = add(f"{side}UpLeg", hips, [0.0, s * P["hip_half_width"], 0.0])
        leg = add(f"{side}Leg", up, [0.0, 0.0, -P["thigh"]])
        foot = add(f"{side}Foot", leg, [0.0, 0.0, -P["shank"]])
        toe = add(f"{side}ToeBase", foot, [P["foot_fwd"], 0.0, -P["toe_drop"]])
        ends.append((toe, [P["toe_len"], 0.0, 0.0]))
    spine = add("Spine", hips, [0.0, 0.0, P["spine"]])
    spine1 = add("Spine1", spine, [0.0, 0.0, P["spine1"]])
    neck = add("Neck", spine1, [0.0, 0.0, P["neck"]])
    head = add("Head", neck, [0.0, 0.0, P["head"]])
    ends.append((head, [0.0, 0.0, P["head_top"]]))
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        collar = add(f"{side}Shoulder", spine1, [0.0, s * P["collar_side"], P["collar_up"]])
        arm = add(f"{side}Arm", collar, [0.0, s * P["shoulder_side"], P["shoulder_up"]])
        fore = add(f"{side}ForeArm", arm, [0.0, 0.0, -P["upper_arm"]])
        hand = add(f"{side}Hand", fore, [0.0, 0.0, -P["forearm"]])
        ends.append((hand, [0.0, 0.0, -P["hand"]]))
    rot = ("Zrotation", "Yrotation", "Xrotation")
    channels = [("Xposition", "Yposition", "Zposition", *rot)] + [rot] * (len(names) - 1)
    return Skeleton(
        names=tuple(names), parents=np.array(parents), offsets=np.array(offsets),
        channels=tuple(channels), end_site_parents=np.array([e[0] for e in ends]),
        end_site_offsets=np.array([e[1] for e in ends]),
    )


_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


def _rot(axis: NDArray[np.float64], angle: NDArray[np.float64]) -> NDArray[np.float64]:
    return axis_angle_quat(axis, angle)


def _chain(*qs: NDArray[np.float64]) -> NDArray[np.float64]:
    out = qs[0]
    for q in qs[1:]:
        out = quat_mul(out, q)
    return out


def _angles(phase: NDArray[np.float64], amp: float) -> dict[str, NDArray[np.float64]]:
    """Canonical joint angles (rad) for both legs and arms at gait ``phase`` (cycles)."""
    out: dict[str, NDArray[np.float64]] = {}
    hip, knee, ankle, toe, add = map(_curve, (HIP_FLEX, KNEE_FLEX, ANKLE_DORSI, TOE_EXT, HIP_ADD))
    hip_mean = np.radians(10.0)
    for side, off in (("left", 0.0), ("right", 0.5)):
        ph = np.mod(phase + off, 1.0)
        out[f"{side}_hip_flex"] = hip_mean + amp * (hip(ph) - hip_mean)
        # Knee flexion keeps at least its normative swing (toe clearance) when strides shrink.
        out[f"{side}_knee"] = np.radians(5.0) + max(amp, 1.0) * (knee(ph) - np.radians(5.0))
        out[f"{side}_ankle_flex"] = ankle(ph)
        out[f"{side}_toe"] = toe(ph)
        out[f"{side}_hip_add"] = add(ph)
        # Arms swing opposite to the leg on the same side: in phase with the other hip.
        other = np.mod(phase + 0.5 - off, 1.0)
        swing = hip(other) - hip_mean
        out[f"{side}_shoulder_flex"] = np.radians(3.0) + 0.6 * amp * swing
        out[f"{side}_elbow"] = np.radians(22.0) + 0.45 * amp * np.maximum(swing, -0.2)
    return out


def _foot_points(
    skel: Skeleton, gpos: NDArray[np.float64], gquat: NDArray[np.float64], height: float, side: str
) -> NDArray[np.float64]:
    """``(T, 3, 3)`` heel, ball (under the toe joint) and toe-tip points of one foot."""
    P = {k: v * height for k, v in _P.items()}
    a = skel.index(f"{side}Foot")
    t = skel.index(f"{side}ToeBase")
    toe_h = P["ankle"] - P["toe_drop"]
    heel = gpos[:, a] + quat_rotate(gquat[:, a], [-P["heel_back"], 0.0, -P["ankle"]])
    ball = gpos[:, t] + quat_rotate(gquat[:, t], [0.0, 0.0, -toe_h])
    tip = gpos[:, t] + quat_rotate(gquat[:, t], [P["toe_len"], 0.0, -toe_h])
    return np.stack([heel, ball, tip], axis=1)


def _pose(skel: Skeleton, phase: NDArray[np.float64], amp: float) -> NDArray[np.float64]:
    """``(T, J, 4)`` local rotations of the walk at ``phase``."""
    T = phase.shape[0]
    rot = np.zeros((T, skel.n_joints, 4))
    rot[..., 0] = 1.0
    ang = _angles(phase, amp)
    tilt, obliq, prot = map(_curve, (PELVIS_TILT, PELVIS_OBLIQ, PELVIS_ROT))
    ph = np.mod(phase, 1.0)
    rot[:, 0] = _chain(_rot(_Z, prot(ph)), _rot(_Y, tilt(ph)), _rot(_X, obliq(ph)))
    for side, s in (("left", 1.0), ("right", -1.0)):
        cap = side.capitalize()
        rot[:, skel.index(f"{cap}UpLeg")] = _chain(
            _rot(-_Y, ang[f"{side}_hip_flex"]), _rot(-s * _X, ang[f"{side}_hip_add"])
        )
        rot[:, skel.index(f"{cap}Leg")] = _rot(_Y, ang[f"{side}_knee"])
        rot[:, skel.index(f"{cap}Foot")] = _rot(-_Y, ang[f"{side}_ankle_flex"])
        rot[:, skel.index(f"{cap}ToeBase")] = _rot(-_Y, ang[f"{side}_toe"])
        rot[:, skel.index(f"{cap}Arm")] = _chain(
            _rot(-_Y, ang[f"{side}_shoulder_flex"]), _rot(-s * _X, np.full(T, np.radians(-6.0)))
        )
        rot[:, skel.index(f"{cap}ForeArm")] = _rot(-_Y, ang[f"{side}_elbow"])
    # The trunk counters the pelvis so the chest faces forward and stays upright.
    rot[:, skel.index("Spine")] = _chain(
        _rot(_Z, -0.6 * prot(ph)), _rot(_Y, -tilt(ph) + np.radians(3.0)), _rot(_X, -obliq(ph))
    )
    return rot


def _ground(
    skel: Skeleton, rot: NDArray[np.float64], phase: NDArray[np.float64], height: float
) -> NDArray[np.float64]:
    """Root path ``(T, 3)`` that keeps the stance foot fixed and on the floor."""
    T = rot.shape[0]
    gpos, gquat = skel.forward_kinematics(np.zeros((T, 3)), rot)
    pts = {s: _foot_points(skel, gpos, gquat, height, s.capitalize()) for s in ("left", "right")}
    # Stance weight: 1 from heel strike to 62 % of the own cycle, ramping over 4 % at both ends.
    def stance(ph: NDArray[np.float64]) -> NDArray[np.float64]:
        ph = np.mod(ph, 1.0)
        return np.where(ph < 0.8, np.clip((0.66 - ph) / 0.04, 0, 1), np.clip((ph - 0.96) / 0.04, 0, 1))

    w = np.stack([stance(phase), stance(phase + 0.5)], axis=1)  # (T, 2)
    low = np.stack([pts[s][:, :, 2].min(axis=1) for s in ("left", "right")], axis=1)
    # A stance foot supports in proportion to how close it is to being the lowest (5 mm scale).
    support = w * np.exp(-(low - low.min(axis=1, keepdims=True)) / 0.005)
    root = np.zeros((T, 3))
    for t in range(1, T):
        step = np.zeros(2)
        for k, s in enumerate(("left", "right")):
            i = int(np.argmin(pts[s][t - 1, :, 2]))  # the foot's lowest point is its pivot
            step += support[t, k] * (pts[s][t, i, :2] - pts[s][t - 1, i, :2])
        den = support[t].sum()
        root[t, :2] = root[t - 1, :2] - (step / den if den > 1e-9 else 0.0)
    # The lowest stance foot touches the floor; a foot leaving stance no longer holds the body up.
    root[:, 2] = -np.min(np.where(w > 0, low + (1.0 - w) * 0.05, np.inf), axis=1)
    return root


def builtin_walk(
    *,
    speed: float = 1.3,
    cadence: float = 110.0,
    duration: float = 8.0,
    fps: float = 60.0,
    height: float = 1.75,
) -> Motion:
    """The built-in walk as a :class:`Motion`.

    Args:
        speed: walking speed, m/s.
        cadence: steps per minute (two steps per stride).
        duration: seconds (the default gives ≥ 8 steps).
        fps: frame rate, Hz.
        height: standing height of the walker, m.
    """
    for name, v, lo, hi in (("speed", speed, 0.3, 2.5), ("cadence", cadence, 50, 160),
                            ("duration", duration, 1.0, 600.0), ("fps", fps, 10, 1000),
                            ("height", height, 1.0, 2.3)):
        if not np.isfinite(v) or not lo <= v <= hi:
            raise ValidationError(f"{name} must be within [{lo}, {hi}], got {v}")
    skel = walk_skeleton(height)
    T = int(np.floor(duration * fps)) + 1
    phase = np.arange(T) / fps * cadence / 120.0
    stride_target = speed / (cadence / 120.0)
    amp = 1.0
    for _ in range(4):  # scale hip/knee amplitude so the stride matches the speed
        probe = np.arange(int(fps / (cadence / 120.0)) + 1) / fps * cadence / 120.0
        r = _ground(skel, _pose(skel, probe, amp), probe, height)
        stride = np.hypot(*(r[-1, :2] - r[0, :2])) / (probe[-1] - probe[0])
        amp = float(np.clip(amp * stride_target / stride, 0.3, 2.0))
    rot = _pose(skel, phase, amp)
    root = _ground(skel, rot, phase, height)
    return Motion(skeleton=skel, fps=fps, root_pos=root, rotations=rot,
                  name=f"builtin:walk(speed={speed:g},cadence={cadence:g})")
