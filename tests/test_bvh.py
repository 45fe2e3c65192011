"""BVH reading and writing against independent oracles: hand-computed chains, numpy matrices, the
PyPI ``bvh`` parser, and the CMU clips' own values."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from bvh import Bvh

from simglove.errors import BVHError, SimgloveError, ValidationError
from simglove.motion import bvh as sb
from simglove.motion.aliases import resolve_roles
from simglove.motion.rotations import Y_UP_TO_Z_UP as C
from simglove.motion.rotations import quat_to_mat

CHAIN = """HIERARCHY
ROOT root
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\tJOINT child
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 0 0 0 0 0 0
0 0 0 90 0 0 0 0 0
"""


def _line(text: str, n: int, new: str | None) -> str:
    """``text`` with 1-based line ``n`` replaced by ``new`` (deleted when ``None``)."""
    lines = text.split("\n")
    lines[n - 1 : n] = [] if new is None else [new]
    return "\n".join(lines)


def _rx(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _raw(text: str) -> Bvh:
    return Bvh(text)


def _tiled(path: Path, n: int) -> str:
    """The clip's text with its frames tiled to ``n`` frames."""
    text = path.read_text()
    head, rest = text.split("Frame Time:", 1)
    ft_line, body = rest.split("\n", 1)
    rows = [r for r in body.splitlines() if r.strip()]
    rows = (rows * (n // len(rows) + 1))[:n]
    head = head[: head.index("Frames:")] + f"Frames: {n}\n"
    return head + "Frame Time:" + ft_line + "\n" + "\n".join(rows) + "\n"


# --- hand-computed semantics -------------------------------------------------------------------


def test_chain_fk_by_hand_and_z_up() -> None:
    res = sb.parse_bvh_text(CHAIN, length_unit="cm")
    m = res.motion
    assert res.unit_name == "cm" and not res.unit_inferred
    assert m.fps == 1.0 / 0.04 and res.frame_time == 0.04
    # (x, y, z)_bvh -> (x, -z, y), cm -> m
    np.testing.assert_allclose(m.skeleton.offsets[1], [0, 0, 0.10], atol=1e-15)
    np.testing.assert_allclose(m.root_pos[0], [0.01, -0.03, 0.02], atol=1e-15)
    g = m.global_positions()
    np.testing.assert_allclose(g[0, 1], [0.01, -0.03, 0.12], atol=1e-12)
    # Frame 1: root Zrotation 90 in BVH turns BVH +y into -x; the child hangs 10 cm along -x.
    np.testing.assert_allclose(g[1, 1], [-0.10, 0.0, 0.0], atol=1e-12)
    gpos, gquat = m.skeleton.forward_kinematics(m.root_pos, m.rotations)
    end = m.skeleton.end_site_positions(gpos, gquat)
    np.testing.assert_allclose(end[1, 0], [-0.15, 0.0, 0.0], atol=1e-12)
    # About BVH z is about Z-up's -y: q = (cos 45, 0, -sin 45, 0).
    h = math.sqrt(0.5)
    np.testing.assert_allclose(m.rotations[1, 0], [h, 0, -h, 0], atol=1e-12)
    assert res.height_m == pytest.approx(0.15)


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "YXZ", "ZXY", "XZY", "YZX"])
def test_intrinsic_order_against_matrices(order: str) -> None:
    angles = {"X": 30.0, "Y": -50.0, "Z": 70.0}
    rot = {"X": _rx, "Y": _ry, "Z": _rz}
    chans = " ".join(f"{a}rotation" for a in order)
    text = CHAIN.replace("CHANNELS 3 Zrotation Yrotation Xrotation", f"CHANNELS 3 {chans}")
    values = " ".join(str(angles[a]) for a in order)
    text = _line(text, 20, f"0 0 0 0 0 0 {values}")
    m = sb.parse_bvh_text(text, length_unit="m").motion
    r_bvh = rot[order[0]](angles[order[0]]) @ rot[order[1]](angles[order[1]]) @ rot[order[2]](
        angles[order[2]])
    np.testing.assert_allclose(quat_to_mat(m.rotations[1, 1]), C @ r_bvh @ C.T, atol=1e-12)
    gpos, gquat = m.skeleton.forward_kinematics(m.root_pos, m.rotations)
    end = m.skeleton.end_site_positions(gpos, gquat)[1, 0]
    np.testing.assert_allclose(end, C @ (np.array([0, 10, 0]) + r_bvh @ [0, 5, 0]), atol=1e-12)


def test_channel_orders_positions_at_joints_and_layout_tolerance() -> None:
    text = (
        "HIERARCHY\r\nROOT Hips {\r\n  OFFSET 1 2 3\n\tchannels 6 Zrotation Xposition yrotation "
        "Yposition XROTATION Zposition\r\n\n  JOINT Spine {\r\n    OFFSET 0 10 0\r\n    CHANNELS 6 "
        "Xposition Yposition Zposition Xrotation Yrotation Zrotation\n    End Site {\n OFFSET 0 1 0"
        "\n }\n  }\n}\r\nMOTION\r\nFrames:  2\r\nFrame Time:\t0.5\r\n\r\n"
        "0 1 0 2 0 3  0 20 0 0 0 0\r\n\n0 4 0 5 0 6\t0 20 0 0 0 0\r\n"
    )
    res = sb.parse_bvh_text(text, length_unit=1.0)
    sk = res.motion.skeleton
    assert sk.channels[0] == ("Zrotation", "Xposition", "Yrotation", "Yposition", "Xrotation",
                              "Zposition")
    np.testing.assert_allclose(res.motion.root_pos, [[1, -3, 2], [4, -6, 5]])
    np.testing.assert_allclose(sk.offsets[1], [0, 0, 20])  # position channels replace OFFSET
    assert res.motion.fps == 2.0 and res.warnings == ()


def test_varying_joint_translation_warns() -> None:
    text = CHAIN.replace("CHANNELS 3 Zrotation", "CHANNELS 6 Xposition Yposition Zposition "
                         "Zrotation")
    text = _line(_line(text, 19, "1 2 3 0 0 0 0 10 0 0 0 0"), 20, "0 0 0 90 0 0 0 12 0 0 0 0")
    res = sb.parse_bvh_text(text, length_unit="cm")
    np.testing.assert_allclose(res.motion.skeleton.offsets[1], [0, 0, 0.11])
    assert "child" in res.warnings[0]


def _standing(height: float) -> str:
    """A hips-legs-head skeleton ``height`` file units tall."""
    leg, up = 0.55 * height, 0.45 * height
    return f"""HIERARCHY
ROOT Hips
{{
OFFSET 0 0 0
CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
JOINT LeftUpLeg
{{
OFFSET 1 0 0
CHANNELS 3 Zrotation Yrotation Xrotation
End Site
{{
OFFSET 0 {-leg} 0
}}
}}
JOINT Spine
{{
OFFSET 0 {up / 2} 0
CHANNELS 3 Zrotation Yrotation Xrotation
End Site
{{
OFFSET 0 {up / 2} 0
}}
}}
}}
MOTION
Frames: 1
Frame Time: 0.01
0 {leg} 0 0 0 0 0 0 0 0 0 0
"""


@pytest.mark.parametrize(("height", "unit"), [(1.75, "m"), (172.0, "cm"), (1650.0, "mm"),
                                              (67.0, "inch"), (30.0, "cmu")])
def test_unit_inferred_from_standing_height(height: float, unit: str) -> None:
    res = sb.parse_bvh_text(_standing(height))
    assert res.unit_name == unit and res.unit_inferred
    assert res.unit_m == sb.LENGTH_UNITS[unit]
    assert res.height_m == pytest.approx(height * sb.LENGTH_UNITS[unit])
    forced = sb.parse_bvh_text(_standing(height), length_unit="mm")
    assert forced.unit_name == "mm" and not forced.unit_inferred
    assert forced.motion.root_pos[0, 2] == pytest.approx(0.55 * height * 0.001)


def test_bad_length_unit_is_a_validation_error() -> None:
    with pytest.raises(ValidationError, match="cmu"):
        sb.parse_bvh_text(CHAIN, length_unit="furlong")
    with pytest.raises(ValidationError):
        sb.parse_bvh_text(CHAIN, length_unit=-1.0)


# --- error cases -------------------------------------------------------------------------------

ERRORS = [
    ("truncated hierarchy", lambda t: t[: t.index("End Site")], sb.BVHTruncatedError, 10),
    ("truncated header", lambda t: t[: t.index("Frame Time")], sb.BVHTruncatedError, 17),
    ("truncated frame", lambda t: t.rstrip()[:-4], sb.BVHTruncatedError, 20),
    ("frame count", lambda t: t.replace("Frames: 2", "Frames: 3"), sb.BVHFrameCountError, 17),
    ("value count", lambda t: _line(t, 19, "1 2 3 0 0 0 0 0"), sb.BVHValueCountError, 19),
    ("non-numeric", lambda t: _line(t, 20, "0 0 0 abc 0 0 0 0 0"), sb.BVHValueError, 20),
    ("nan", lambda t: _line(t, 19, "1 nan 3 0 0 0 0 0 0"), sb.BVHValueError, 19),
    ("inf", lambda t: _line(t, 20, "0 0 0 -inf 0 0 0 0 0"), sb.BVHValueError, 20),
    ("huge", lambda t: _line(t, 20, "0 0 0 1e300 0 0 0 0 0"), sb.BVHValueError, 20),
    ("unknown channel", lambda t: _line(t, 9, "CHANNELS 3 Zrotation Wrotation Xrotation"),
     sb.BVHChannelError, 9),
    ("channel count", lambda t: _line(t, 9, "CHANNELS 4 Zrotation Yrotation Xrotation"),
     sb.BVHChannelError, 9),
    ("repeated channel", lambda t: _line(t, 9, "CHANNELS 3 Zrotation Zrotation Xrotation"),
     sb.BVHChannelError, 9),
    ("duplicate joint", lambda t: _line(t, 6, "\tJOINT root"), sb.BVHDuplicateJointError, 6),
    ("no ROOT", lambda t: _line(t, 2, "JOINT root"), sb.BVHStructureError, 2),
    ("no HIERARCHY", lambda t: _line(t, 1, None), sb.BVHStructureError, 1),
    ("two roots", lambda t: _line(t, 15, "}\nROOT other\n{\nOFFSET 0 0 0\n}"),
     sb.BVHStructureError, 16),
    ("zero frames", lambda t: t.replace("Frames: 2", "Frames: 0"), sb.BVHNoFramesError, 17),
    ("frame time 0", lambda t: t.replace("0.04", "0"), sb.BVHFrameTimeError, 18),
    ("frame time <0", lambda t: t.replace("0.04", "-0.04"), sb.BVHFrameTimeError, 18),
    ("frame time nan", lambda t: t.replace("0.04", "nan"), sb.BVHFrameTimeError, 18),
    ("frame time > 1 s", lambda t: t.replace("0.04", "2"), sb.BVHFrameTimeError, 18),
    ("frame time text", lambda t: t.replace("0.04", "fast"), sb.BVHFrameTimeError, 18),
    ("extra brace", lambda t: _line(t, 15, "}\n}"), sb.BVHBraceError, 16),
    ("missing brace", lambda t: _line(t, 14, None), sb.BVHBraceError, 15),
    ("missing open brace", lambda t: _line(t, 7, None), sb.BVHBraceError, 7),
    ("missing OFFSET", lambda t: _line(t, 8, None), sb.BVHMissingOffsetError, 6),
    ("missing End Site OFFSET", lambda t: _line(t, 12, None), sb.BVHMissingOffsetError, 10),
    ("short OFFSET", lambda t: _line(t, 8, "OFFSET 0 10"), sb.BVHValueCountError, 8),
    ("bad OFFSET", lambda t: _line(t, 8, "OFFSET 0 x 0"), sb.BVHValueError, 8),
    ("no MOTION", lambda t: t.replace("MOTION\n", ""), sb.BVHStructureError, 16),
    ("stray word", lambda t: _line(t, 9, "CHANNELS 3 Zrotation Yrotation Xrotation\nbogus"),
     sb.BVHStructureError, 10),
    ("no frame lines", lambda t: t[: t.index("1 2 3")], sb.BVHFrameCountError, 18),
]


@pytest.mark.parametrize(("case", "mutate", "cls", "line"), ERRORS, ids=[e[0] for e in ERRORS])
def test_errors_name_class_and_line(case: str, mutate, cls: type[BVHError], line: int) -> None:
    with pytest.raises(cls) as info:
        sb.parse_bvh_text(mutate(CHAIN), length_unit="cm", path="clip.bvh")
    assert info.value.line == line, str(info.value)
    assert str(info.value).startswith(f"clip.bvh:{line}: ")


def test_unknown_channel_message_lists_valid_ones() -> None:
    with pytest.raises(sb.BVHChannelError, match="Xposition, Yposition, Zposition, Xrotation"):
        sb.parse_bvh_text(_line(CHAIN, 9, "CHANNELS 3 Zrotation Wrotation Xrotation"))


def test_file_level_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.bvh"
    bad.write_bytes(CHAIN.replace("child", "ch\xffild").encode("latin-1"))
    with pytest.raises(sb.BVHEncodingError) as info:
        sb.read_bvh(bad)
    assert info.value.line == 6 and str(bad) in str(info.value)
    with pytest.raises(BVHError, match="cannot read"):
        sb.read_bvh(tmp_path / "missing.bvh")
    with pytest.raises(sb.BVHStructureError):
        sb.parse_bvh_text("")


# --- the CMU clips -----------------------------------------------------------------------------


def test_cmu_clip_reads(cmu_clip: Path) -> None:
    res = sb.read_bvh(cmu_clip)
    m = res.motion
    raw = _raw(cmu_clip.read_text())
    assert res.unit_name == "cmu" and res.unit_m == pytest.approx(0.0254 / 0.45)
    assert m.n_frames == raw.nframes and m.skeleton.n_joints == 31
    assert m.fps == 1.0 / 0.0083333 and m.name == cmu_clip.stem
    assert 1.2 < res.height_m < 1.9
    resolve_roles(m.skeleton)
    g = m.global_positions()[1:]
    assert g[..., 2].min() > -0.05 and g[..., 2].max() < 2.0  # Z up, feet near the floor
    frames = np.array(raw.frames, dtype=float)
    np.testing.assert_allclose(m.root_pos, frames[:, :3] @ C.T * res.unit_m, rtol=1e-12)


def _compare_raw(src: Bvh, out: Bvh) -> None:
    """Joint names, channels, OFFSETs, End Sites, frame time and every channel value agree.

    A non-root joint with position channels is written with OFFSET = its position (the channels
    override the OFFSET in BVH, and a Skeleton keeps one offset), so its OFFSET is not compared.
    """
    assert out.get_joints_names() == src.get_joints_names()
    assert out.frame_time == src.frame_time and out.nframes == src.nframes
    for i, name in enumerate(src.get_joints_names()):
        assert out.joint_channels(name) == src.joint_channels(name)
        if i == 0 or "Xposition" not in src.joint_channels(name):
            np.testing.assert_allclose(out.joint_offset(name), src.joint_offset(name), atol=1e-6)
    ends_src = [tuple(map(float, n["OFFSET"])) for n in src.search("End", "Site")]
    ends_out = [tuple(map(float, n["OFFSET"])) for n in out.search("End", "Site")]
    np.testing.assert_allclose(ends_out, ends_src, atol=1e-6)
    a, b = np.array(src.frames, dtype=float), np.array(out.frames, dtype=float)
    is_rot = np.array([c.endswith("rotation") for n in src.get_joints_names()
                       for c in src.joint_channels(n)])
    np.testing.assert_allclose(b[:, is_rot], a[:, is_rot], rtol=0, atol=1e-4)
    np.testing.assert_allclose(b[:, ~is_rot], a[:, ~is_rot], rtol=1e-6, atol=1e-9)


def test_cmu_lossless_round_trip(cmu_clip: Path, tmp_path: Path) -> None:
    res = sb.read_bvh(cmu_clip)
    out = tmp_path / "out.bvh"
    sb.write_bvh(res.motion, out, names="source", unit=res.unit_name, floor_at_zero=False,
                channels="source")
    _compare_raw(_raw(cmu_clip.read_text()), _raw(out.read_text()))
    again = sb.read_bvh(out)
    assert again.frame_time == res.frame_time and again.motion.fps == res.motion.fps
    dots = np.abs(np.sum(again.motion.rotations * res.motion.rotations, axis=-1))
    assert dots.min() > 1 - 1e-12


OTHER_LAYOUT = """HIERARCHY
ROOT pelvis
{
  OFFSET 0.1 0.2 0.3
  CHANNELS 6 Yrotation Xposition Yposition Xrotation Zposition Zrotation
  JOINT a
  {
    OFFSET 0 0.4 0
    CHANNELS 6 Xposition Yrotation Yposition Zposition Zrotation Xrotation
    JOINT b
    {
      OFFSET 0.25 0 0
      CHANNELS 3 Xrotation Zrotation Yrotation
      End Site
      {
        OFFSET 0.1 0 0.05
      }
    }
    End Site
    {
      OFFSET 0 0.2 0
    }
  }
  JOINT c
  {
    OFFSET 0 -0.4 0
    CHANNELS 0
    End Site
    {
      OFFSET 0 -0.5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0166667
10 0.5 1.0 -20 0.25 30 0 45 0.5 0 -60 15 5 -17 120
-175 0.6 1.1 -85 0.3 179 0 -45 0.5 0 60 -15 80 10 -120
0 0.7 1.2 0 0.35 0 0 0 0.5 0 0 0 0 0 0
"""


def test_round_trip_other_layout() -> None:
    res = sb.parse_bvh_text(OTHER_LAYOUT, length_unit="m")
    assert res.motion.skeleton.channels[3] == ()
    out = sb.format_bvh(res.motion, names="source", unit="m", floor_at_zero=False,
                       channels="source")
    _compare_raw(_raw(OTHER_LAYOUT), _raw(out))


def test_tiled_10000_frames(mocap_dir: Path) -> None:
    src = sb.read_bvh(mocap_dir / "07_01.bvh").motion
    m = sb.parse_bvh_text(_tiled(mocap_dir / "07_01.bvh", 10_000)).motion
    assert m.n_frames == 10_000
    idx = np.arange(10_000) % src.n_frames
    np.testing.assert_array_equal(m.rotations, src.rotations[idx])
    np.testing.assert_array_equal(m.root_pos, src.root_pos[idx])


# --- export ------------------------------------------------------------------------------------


def test_export_matches_bvh_package(cmu_clip: Path) -> None:
    from scipy.spatial.transform import Rotation

    m = sb.read_bvh(cmu_clip).motion
    text = sb.format_bvh(m)  # CMU names, cm, floor at 0, ZYX, continuous Euler
    raw = _raw(text)
    ours = sb.parse_bvh_text(text)
    assert ours.unit_name == "cm"
    sk = ours.motion.skeleton
    assert raw.get_joints_names() == list(sk.names) == list(m.skeleton.names)
    frames = np.array(raw.frames, dtype=float)
    for j, name in enumerate(sk.names):
        np.testing.assert_allclose(np.array(raw.joint_offset(name)) * 0.01 @ C.T,
                                   m.skeleton.offsets[j], atol=1e-8)
        assert tuple(raw.joint_channels(name)) == (sb.ROOT_CHANNELS if j == 0 else
                                                   sb.JOINT_CHANNELS)
        assert tuple(raw.joint_channels(name)) == sk.channels[j]
        k = raw.get_joint_channels_index(name) + (3 if j == 0 else 0)
        r_bvh = Rotation.from_euler("ZYX", frames[:, k:k + 3], degrees=True).as_matrix()
        np.testing.assert_allclose(C @ r_bvh @ C.T, quat_to_mat(m.rotations[:, j]), atol=1e-7)
    shift = m.root_pos - frames[:, :3] * 0.01 @ C.T
    np.testing.assert_allclose(shift - shift[0], 0.0, atol=1e-8)
    assert np.all(np.abs(np.diff(frames[1:, 3:], axis=0)) < 180.0)  # continuous, no wraps


def test_floor_at_zero(cmu_clip: Path) -> None:
    m = sb.parse_bvh_text(sb.format_bvh(sb.read_bvh(cmu_clip).motion, unit="m")).motion
    gpos, gquat = m.skeleton.forward_kinematics(m.root_pos, m.rotations)
    lowest = min(gpos[..., 2].min(), m.skeleton.end_site_positions(gpos, gquat)[..., 2].min())
    assert lowest == pytest.approx(0.0, abs=1e-7)


def test_cmu_export_continuous_vs_wrapped(mocap_dir: Path) -> None:
    path = mocap_dir / "08_10.bvh"  # RightFingerBase's Zrotation wraps at +-180 in the source
    m = sb.read_bvh(path).motion
    src = np.array(_raw(path.read_text()).frames, dtype=float)[:, 3:]
    kw = {"unit": "cmu", "floor_at_zero": False}
    cont = np.array(_raw(sb.format_bvh(m, **kw)).frames, dtype=float)[:, 3:]
    wrap = np.array(_raw(sb.format_bvh(m, euler="wrapped", **kw)).frames, dtype=float)[:, 3:]
    np.testing.assert_allclose(wrap, src, atol=1e-4)
    np.testing.assert_allclose((cont - src + 180.0) % 360.0 - 180.0, 0.0, atol=1e-4)
    assert np.abs(np.diff(src[1:], axis=0)).max() > 300.0
    assert np.abs(np.diff(cont[1:], axis=0)).max() < 90.0


def _one_joint(values: list[str], order: str = "Zrotation Yrotation Xrotation") -> str:
    text = CHAIN.replace("CHANNELS 3 Zrotation Yrotation Xrotation", f"CHANNELS 3 {order}")
    text = text.replace("Frames: 2", f"Frames: {len(values)}")
    return text[: text.index("1 2 3")] + "".join(f"0 0 0 0 0 0 {v}\n" for v in values)


def test_continuous_euler_through_wraps_and_gimbal() -> None:
    spin = [f"{z} 10 -5" for z in np.arange(0, 721, 15)]  # Z sweeps two full turns
    m = sb.parse_bvh_text(_one_joint(spin), length_unit="cm").motion
    vals = np.array(_raw(sb.format_bvh(m, floor_at_zero=False)).frames, dtype=float)[:, 6:]
    np.testing.assert_allclose(vals, [[z, 10, -5] for z in np.arange(0, 721, 15)], atol=1e-6)
    wrapped = np.array(_raw(sb.format_bvh(m, euler="wrapped")).frames, dtype=float)[:, 6:]
    assert np.abs(wrapped).max() <= 180.0 + 1e-9
    # The middle angle passes 90 degrees: the principal solution flips, the continuous one not.
    bend = [f"20 {y} 30" for y in np.arange(61, 120, 4)]  # 90 itself is gimbal lock
    m = sb.parse_bvh_text(_one_joint(bend), length_unit="cm").motion
    vals = np.array(_raw(sb.format_bvh(m, floor_at_zero=False)).frames, dtype=float)[:, 6:]
    np.testing.assert_allclose(vals, [[20, y, 30] for y in np.arange(61, 120, 4)], atol=1e-5)


def test_export_keeps_names_without_convention() -> None:
    m = sb.parse_bvh_text(CHAIN, length_unit="cm").motion
    assert _raw(sb.format_bvh(m)).get_joints_names() == ["root", "child"]


def test_frame_time_text_reproduces_fps() -> None:
    assert sb.frame_time_text(1.0 / 0.0083333) == "0.0083333"
    for ft in (0.033333, 0.0166667, 1 / 30, 0.01, 0.008333333333333333, 0.1 + 0.2):
        fps = 1.0 / ft
        assert 1.0 / float(sb.frame_time_text(fps)) == fps
    assert sb.frame_time_text(1.0 / 0.01) == "0.01"
    for fps in (59.94, 29.97, 120.0, 23.976):
        assert abs(1.0 / float(sb.frame_time_text(fps)) - fps) <= 2 * math.ulp(fps)


def test_writer_refusals() -> None:
    text = CHAIN.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
                         "CHANNELS 3 Zrotation Yrotation Xrotation")
    text = _line(_line(text, 19, "0 0 0 0 0 0"), 20, "90 0 0 0 0 0")
    m = sb.parse_bvh_text(text, length_unit="cm").motion
    np.testing.assert_allclose(m.root_pos, 0.0)
    assert "CHANNELS 3 Zrotation" in sb.format_bvh(m, channels="source")
    moved = dataclasses.replace(m, root_pos=m.root_pos + np.array([[0, 0, 0], [0.1, 0, 0]]))
    with pytest.raises(BVHError, match="root moves"):
        sb.format_bvh(moved, channels="source")
    for bad in ({"names": "x"}, {"channels": "x"}, {"euler": "x"}, {"unit": "parsec"}):
        with pytest.raises(SimgloveError):
            sb.format_bvh(m, **bad)


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "YXZ", "ZXY", "XZY", "YZX"])
def test_euler_to_quat_matches_scipy(order: str) -> None:
    from scipy.spatial.transform import Rotation

    from simglove.motion.bvh_common import euler_to_quat

    ang = np.random.default_rng(3).uniform(-np.pi, np.pi, (200, 3))
    q = euler_to_quat(ang, np.array(["XYZ".index(a) for a in order]))
    ref = Rotation.from_euler(order, ang).as_quat()[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)


def test_bench_clips_parse() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "bench_bvh", Path(__file__).resolve().parents[1] / "bench" / "bench_bvh.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    res = sb.parse_bvh_text(bench.synthetic_clip_text(40))
    assert res.motion.n_frames == 40 and res.motion.skeleton.n_joints == 31


def test_load_bvh_is_the_motion(mocap_dir: Path) -> None:
    m = sb.load_bvh(mocap_dir / "07_01.bvh", length_unit="cmu")
    assert m.n_frames == 317 and m.skeleton.names[0] == "Hips"


def test_bom_and_a_stray_word_after_the_frames() -> None:
    """``parse_bvh_text`` strips a UTF-8 BOM as ``read_bvh`` does; a non-numeric line after the frames
    is a value-count error on that line, not a "truncated file"."""
    from simglove.motion.bvh import parse_bvh_text
    from simglove.motion.bvh_errors import BVHTruncatedError, BVHValueCountError

    text = CHAIN
    assert parse_bvh_text("\ufeff" + text).motion.n_frames == parse_bvh_text(text).motion.n_frames
    with pytest.raises(BVHValueCountError) as err:
        parse_bvh_text(text.rstrip() + "\nhello\n")
    assert not isinstance(err.value, BVHTruncatedError)
