"""Joint-name conventions: detection, role resolution, export names and their inverse."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simglove.canonical import REQUIRED_ROLES, ROLES
from simglove.errors import SkeletonError
from simglove.motion import aliases as al
from simglove.motion.bvh import format_bvh, parse_bvh_text, read_bvh
from simglove.motion.motion import Motion
from simglove.motion.skeleton import Skeleton


def _skeleton(pairs: list[tuple[str, str | None]]) -> Skeleton:
    """A skeleton from ``(name, parent name)`` pairs in topological order."""
    names = [n for n, _ in pairs]
    parents = [-1 if p is None else names.index(p) for _, p in pairs]
    rng = np.random.default_rng(len(names))
    return Skeleton(names=tuple(names), parents=np.array(parents),
                    offsets=rng.uniform(-0.1, 0.1, (len(names), 3)),
                    channels=tuple(("Zrotation", "Yrotation", "Xrotation") for _ in names))


def _limbs(collar: str, upper: str, fore: str, hand: str, thigh: str, shin: str, foot: str,
           toe: str | None, chest: str, pelvis: str, sides: tuple[str, str]) -> list:
    out: list[tuple[str, str]] = []
    for s in sides:
        out += [(collar.format(s=s), chest), (upper.format(s=s), collar.format(s=s)),
                (fore.format(s=s), upper.format(s=s)), (hand.format(s=s), fore.format(s=s)),
                (thigh.format(s=s), pelvis), (shin.format(s=s), thigh.format(s=s)),
                (foot.format(s=s), shin.format(s=s))]
        if toe:
            out.append((toe.format(s=s), foot.format(s=s)))
    return out


LR = ("Left", "Right")
SAMPLES: dict[str, list[tuple[str, str | None]]] = {
    "cmu": [("Hips", None), ("LHipJoint", "Hips"), ("LeftUpLeg", "LHipJoint"),
            ("LeftLeg", "LeftUpLeg"), ("LeftFoot", "LeftLeg"), ("LeftToeBase", "LeftFoot"),
            ("RHipJoint", "Hips"), ("RightUpLeg", "RHipJoint"), ("RightLeg", "RightUpLeg"),
            ("RightFoot", "RightLeg"), ("RightToeBase", "RightFoot"), ("LowerBack", "Hips"),
            ("Spine", "LowerBack"), ("Spine1", "Spine"), ("Neck", "Spine1"), ("Neck1", "Neck"),
            ("Head", "Neck1"),
            *[p for s in LR for p in [(f"{s}Shoulder", "Spine1"), (f"{s}Arm", f"{s}Shoulder"),
                                      (f"{s}ForeArm", f"{s}Arm"), (f"{s}Hand", f"{s}ForeArm"),
                                      (f"{s}FingerBase", f"{s}Hand"),
                                      (f"{s}HandIndex1", f"{s}FingerBase"),
                                      (f"{s[0]}Thumb", f"{s}Hand")]]],
    "mixamo": [("mixamorig:Hips", None), ("mixamorig:Spine", "mixamorig:Hips"),
               ("mixamorig:Spine1", "mixamorig:Spine"), ("mixamorig:Spine2", "mixamorig:Spine1"),
               ("mixamorig:Neck", "mixamorig:Spine2"), ("mixamorig:Head", "mixamorig:Neck"),
               ("mixamorig:HeadTop_End", "mixamorig:Head"),
               *_limbs("mixamorig:{s}Shoulder", "mixamorig:{s}Arm", "mixamorig:{s}ForeArm",
                       "mixamorig:{s}Hand", "mixamorig:{s}UpLeg", "mixamorig:{s}Leg",
                       "mixamorig:{s}Foot", "mixamorig:{s}ToeBase", "mixamorig:Spine2",
                       "mixamorig:Hips", LR)],
    "lafan1": [("Hips", None), ("Spine", "Hips"), ("Spine1", "Spine"), ("Spine2", "Spine1"),
               ("Neck", "Spine2"), ("Head", "Neck"),
               *_limbs("{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", "{s}UpLeg", "{s}Leg",
                       "{s}Foot", "{s}Toe", "Spine2", "Hips", LR)],
    "sfu": [("Hips", None), ("Spine", "Hips"), ("Spine1", "Spine"), ("Neck", "Spine1"),
            ("Head", "Neck"),
            *_limbs("{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", "{s}UpLeg", "{s}Leg",
                    "{s}Foot", "{s}ToeBase", "Spine1", "Hips", LR),
            ("LeftHandThumb", "LeftHand"), ("L_Wrist_End", "LeftHand"),
            ("RightHandThumb", "RightHand"), ("R_Wrist_End", "RightHand")],
    "poser": [("Hip", None), ("Abdomen", "Hip"), ("Chest", "Abdomen"), ("Neck", "Chest"),
              ("Head", "Neck"),
              *_limbs("{s}Collar", "{s}Shoulder", "{s}Elbow", "{s}Wrist", "{s}Hip", "{s}Knee",
                      "{s}Ankle", None, "Chest", "Hip", LR)],
    "daz": [("hip", None), ("abdomen", "hip"), ("chest", "abdomen"), ("neck", "chest"),
            ("head", "neck"), ("pelvis", "hip"),
            *_limbs("{s}Collar", "{s}Shldr", "{s}ForeArm", "{s}Hand", "{s}Thigh", "{s}Shin",
                    "{s}Foot", "{s}Toe", "chest", "pelvis", ("l", "r"))],
}
# Poser's all-lowercase "DAZ-friendly" variant: lshoulder is the upper arm, lhip the thigh.
SAMPLES["poser-lower"] = [
    ("hip", None), ("abdomen", "hip"), ("chest", "abdomen"), ("neck", "chest"), ("head", "neck"),
    *[p for s in "lr" for p in [(f"{s}buttock", "hip")]],
    *_limbs("{s}collar", "{s}shoulder", "{s}elbow", "{s}hand", "{s}hip", "{s}knee", "{s}foot",
            None, "chest", "hip", ("l", "r")),
]
EXPECTED = {"cmu": "cmu", "mixamo": "mixamo", "lafan1": "lafan1", "sfu": "sfu", "poser": "poser",
            "daz": "daz", "poser-lower": "poser"}
CHEST = {"cmu": "Spine1", "mixamo": "mixamorig:Spine2", "lafan1": "Spine2", "sfu": "Spine1",
         "poser": "Chest", "daz": "chest", "poser-lower": "chest"}
UPPER_ARM = {"cmu": "LeftArm", "mixamo": "mixamorig:LeftArm", "lafan1": "LeftArm",
             "sfu": "LeftArm", "poser": "LeftShoulder", "daz": "lShldr",
             "poser-lower": "lshoulder"}


@pytest.mark.parametrize("sample", list(SAMPLES))
def test_detect_and_resolve(sample: str) -> None:
    sk = _skeleton(SAMPLES[sample])
    assert al.detect_convention(sk.names) == EXPECTED[sample]
    roles = al.resolve_roles(sk)
    assert set(REQUIRED_ROLES) <= set(roles)
    assert len(set(roles.values())) == len(roles)  # one role per joint
    assert sk.names[roles["chest"]] == CHEST[sample]
    assert sk.names[roles["left_shoulder"]] == UPPER_ARM[sample]
    assert sk.parents[roles["left_knee"]] == roles["left_hip"]
    assert sk.parents[roles["left_elbow"]] == roles["left_shoulder"]


@pytest.mark.parametrize("sample", list(SAMPLES))
def test_export_names_resolve_back_to_the_same_joints(sample: str) -> None:
    sk = _skeleton(SAMPLES[sample])
    renamed = _skeleton(list(zip(al.export_names(sk),
                                 [None, *(al.export_names(sk)[p] for p in sk.parents[1:])],
                                 strict=True)))
    assert al.find_roles(renamed) == al.find_roles(sk)  # the same joints play the same roles
    assert len(set(renamed.names)) == len(renamed.names)


def test_export_names_examples() -> None:
    mixamo = al.export_names(_skeleton(SAMPLES["mixamo"]))
    assert mixamo[:7] == ("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Head", "HeadTop_End")
    assert "LeftArm" in mixamo and "LeftToeBase" in mixamo
    poser = al.export_names(_skeleton(SAMPLES["poser"]))
    assert poser[:5] == ("Hips", "Spine", "Spine1", "Neck", "Head")
    assert poser[5:9] == ("LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand")  # collar first
    for keep in ("cmu", "sfu"):  # CMU's 3-joint and SFU's 2-joint spine keep their names
        sk = _skeleton(SAMPLES[keep])
        assert al.export_names(sk) == sk.names
    lafan = al.export_names(_skeleton(SAMPLES["lafan1"]))
    assert lafan[:6] == ("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Head")
    assert "LeftToeBase" in lafan and "LeftToe" not in lafan


def test_role_export_role_inverse() -> None:
    for role in ROLES:
        assert al.role_of(al.export_name(role), al.EXPORT_CONVENTION) == role
    for conv, spec in al.CONVENTIONS.items():
        # Within a convention no name plays two roles, and each listed name maps back to its role.
        seen: dict[str, str] = {}
        for role in ROLES:
            part = role.split("_", 1)[1] if role.startswith(("left_", "right_")) else role
            side = role.split("_", 1)[0] if part != role else "left"
            for template in spec["roles"][part]:  # type: ignore[index]
                name = al._expand(template, side)
                assert al.role_of(name, conv) == role, (conv, name)
                assert seen.setdefault(name.lower(), role) == role


def test_shoulder_clash_depends_on_convention() -> None:
    assert al.role_of("LeftShoulder", "cmu") == "left_collar"
    assert al.role_of("LeftShoulder", "mixamo") == "left_collar"
    assert al.role_of("LeftShoulder", "poser") == "left_shoulder"
    assert al.role_of("mixamorig:LeftShoulder", "mixamo") == "left_collar"


def test_errors_name_missing_roles_and_conventions() -> None:
    with pytest.raises(SkeletonError, match="cmu, sfu, mixamo, lafan1, poser, daz"):
        al.detect_convention(["root", "child", "grandchild"])
    pairs = [p for p in SAMPLES["lafan1"] if not p[0].startswith("Right")]
    with pytest.raises(SkeletonError, match=r"lafan1.*right_knee: none of rightleg;.*right_wrist"):
        al.resolve_roles(_skeleton([*pairs, ("RightUpLeg", "Hips")]))
    with pytest.raises(SkeletonError, match="valid options"):
        al.export_name("tail")
    with pytest.raises(SkeletonError, match="valid options"):
        al.find_roles(_skeleton(SAMPLES["cmu"]), "vicon")


def test_cmu_clip_resolves(cmu_clip: Path) -> None:
    sk = read_bvh(cmu_clip).motion.skeleton
    assert al.detect_convention(sk.names) == "cmu"
    roles = al.resolve_roles(sk)
    assert set(roles) == set(ROLES)
    assert sk.names[roles["left_collar"]] == "LeftShoulder"
    assert sk.names[roles["left_shoulder"]] == "LeftArm"
    assert sk.names[roles["spine_base"]] == "LowerBack"


def test_bvh_export_renames_a_poser_clip() -> None:
    sk = _skeleton(SAMPLES["poser"])
    T = 3
    rng = np.random.default_rng(0)
    q = rng.normal(size=(T, sk.n_joints, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    m = Motion(sk, 30.0, rng.normal(size=(T, 3)), q)
    back = parse_bvh_text(format_bvh(m)).motion  # joints come back depth first
    exported = al.export_names(sk)
    assert sorted(back.skeleton.names) == sorted(exported)
    idx = [back.skeleton.index(n) for n in exported]
    roles_back = {r: back.skeleton.names[j] for r, j in al.find_roles(back.skeleton).items()}
    assert roles_back == {r: exported[j] for r, j in al.find_roles(sk).items()}
    np.testing.assert_allclose(np.abs(np.sum(back.rotations[:, idx] * m.rotations, axis=-1)),
                               1.0, atol=1e-9)
