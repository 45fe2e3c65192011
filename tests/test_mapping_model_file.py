"""The mapping file's loader (:func:`simglove.mapping.model.load_mapping`) against hand-edited files: every
impossible value is a :class:`MappingError` naming the key, the value and what is valid (none loads and
silently changes the edit), while a freshly saved mapping, and sane edits of it, load and round-trip."""

from __future__ import annotations

import copy
import json
from dataclasses import replace

import numpy as np
import pytest

from simglove.errors import MappingError
from simglove.mapping.model import RootScale, load_mapping, save_mapping


@pytest.fixture(scope="module")
def saved(walk_capture, tmp_path_factory):
    """``(mapping, path, dict)``: the built-in walk's captured mapping, saved once for this module."""
    _, cap = walk_capture
    p = save_mapping(cap.mapping, tmp_path_factory.mktemp("mapping") / "walk.json")
    return cap.mapping, p, json.loads(p.read_text())


def _write(tmp_path, d, name: str = "edited.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def test_a_saved_mapping_loads_and_round_trips_exactly(saved, tmp_path) -> None:
    mapping, p, d = saved
    back = load_mapping(p)
    assert back.to_dict() == d
    assert save_mapping(back, tmp_path / "again.json").read_text() == p.read_text()
    assert back.root == mapping.root
    np.testing.assert_array_equal(back.calibration, mapping.calibration)
    assert back.calibration.dtype == np.int64 and back.finger_domains == mapping.finger_domains
    assert all(c[k].direction == k for c in back.curves.values() for k in ("rising", "falling"))


@pytest.mark.parametrize("label, edit", [
    ("faster wrist", lambda d: d["root"].update(wrist_speed_m_per_s=0.05)),
    ("faster base", lambda d: d["base_cycle"].update(speed_m_per_s=2.0)),
    ("whole float counts", lambda d: d.update(calibration=[[4.0, 57.0]] * 5)),
    ("inverted sensor", lambda d: d.update(calibration=[[60, 3]] * 5)),
    ("wider domain", lambda d: d["finger_domains"].update(index=[0, 1])),
    ("no deadband (old file)", lambda d: d["root"].pop("lift_deadband_m")),
    ("heading turned", lambda d: d["root"].update(heading_offset_rad=-3)),
])
def test_sane_edits_still_load(saved, tmp_path, label, edit) -> None:
    d = copy.deepcopy(saved[2])
    edit(d)
    m = load_mapping(_write(tmp_path, d))
    assert m.calibration.dtype == np.int64, label


CORRUPT = [
    # (id, edit of the saved file's dict, the error's message as a regex)
    ("wrist_speed<0", lambda d: d["root"].update(wrist_speed_m_per_s=-1),
     r"root\.wrist_speed_m_per_s in the file\) must be a finite number > 0, got -1\.0"),
    ("wrist_speed=0", lambda d: d["root"].update(wrist_speed_m_per_s=0),
     r"wrist_speed_m_per_s.*> 0, got 0\.0"),
    ("base speed<0", lambda d: d["base_cycle"].update(speed_m_per_s=-5),
     r"base_cycle\.speed_m_per_s in the file\) must be a finite number > 0, got -5\.0"),
    ("base period=0", lambda d: d["base_cycle"].update(period_s=0), r"base_cycle\.period_s.*> 0, got 0\.0"),
    ("tip_phase=1", lambda d: d["base_cycle"].update(tip_phase=1),
     r"base_cycle\.tip_phase.*in \(0, 1\), got 1\.0"),
    ("straight==fist", lambda d: d.update(calibration=[[5, 5]] * 5),
     r"calibration has straight == fist for thumb, index, middle, ring, little, got \[\[5, 5\]"),
    ("one finger straight==fist", lambda d: d["calibration"].__setitem__(3, [7, 7]),
     r"straight == fist for ring, got"),
    ("fractional counts", lambda d: d.update(calibration=[[0.5, 60.7]] * 5),
     r"calibration must hold whole numbers \(integers\), got \[\[0\.5, 60\.7\].*whole sensor counts"),
    ("calibration 4 rows", lambda d: d.update(calibration=[[0, 60]] * 4),
     r"calibration must be \(5, 2\) numbers, got \[\[0, 60\]"),
    ("calibration ragged", lambda d: d["calibration"].__setitem__(4, [1]),
     r"calibration must be \(5, 2\) numbers"),
    ("calibration text", lambda d: d.update(calibration=[["0", "60"]] * 5),
     r"calibration must be \(5, 2\) numbers"),
    ("calibration bools", lambda d: d.update(calibration=[[False, True]] * 5),
     r"calibration must be \(5, 2\) numbers"),
    ("calibration beyond int32", lambda d: d.update(calibration=[[0, 2**32 + 5]] * 5),
     r"calibration holds values beyond a 32-bit integer \(largest 4294967301, smallest 0\), got \[\[0, 4294"),
    ("rising curve says falling", lambda d: d["curves"][0]["rising"].update(direction="falling"),
     r"the 'rising' curve of index -> left_hip_flex has direction 'falling'; it must be 'rising'"),
    ("falling curve says rising", lambda d: d["curves"][2]["falling"].update(direction="rising"),
     r"the 'falling' curve of index -> right_shoulder_flex has direction 'rising'"),
    ("domain of one number", lambda d: d["finger_domains"].update(index=[0.2]),
     r"finger_domains\.index must be a pair \[x0, x1\] of numbers with 0 <= x0 < x1 <= 1, got \[0\.2\]"),
    ("domain of three", lambda d: d["finger_domains"].update(index=[0.2, 0.4, 0.6]),
     r"finger_domains\.index must be a pair \[x0, x1\].*got \[0\.2, 0\.4, 0\.6\]"),
    ("domain as text", lambda d: d["finger_domains"].update(middle=["0.2", "0.4"]),
     r"finger_domains\.middle must be a pair \[x0, x1\] of numbers"),
    ("domain lo>=hi", lambda d: d["finger_domains"].update(index=[0.6, 0.2]),
     r"finger_domains\.index .* must satisfy 0 <= x0 < x1 <= 1, got \(0\.6, 0\.2\)"),
    ("domain of a finger not mapped", lambda d: d["finger_domains"].update(ring=[0.2, 0.6]),
     r"unknown finger in finger_domains 'ring'; valid options: index, middle"),
    ("root scale=0", lambda d: d["root"].update(scale=0),
     r"root\.scale in the file\) must be .* > 0, got 0\.0"),
    ("root scale as text", lambda d: d["root"].update(scale="57"), r"root\.scale must be a number, got '57'"),
    ("root scale true", lambda d: d["root"].update(scale=True), r"root\.scale must be a number, got True"),
    ("root scale beyond a float", lambda d: d["root"].update(scale=10**400), r"root\.scale.*> 0, got inf"),
    ("lift_scale<0", lambda d: d["root"].update(lift_scale=-2),
     r"root\.lift_scale in the file\).*> 0, got -2\.0"),
    ("lift_deadband<0", lambda d: d["root"].update(lift_deadband_m=-0.1),
     r"root\.lift_deadband_m in the file\) must be a finite number >= 0, got -0\.1"),
    ("heading NaN", lambda d: d["root"].update(heading_offset_rad=float("nan")),
     r"root\.heading_offset_rad in the file\) must be a finite number, got nan"),
    ("wrist_height inf", lambda d: d["root"].update(wrist_height_m=float("inf")),
     r"root\.wrist_height_m.*got inf"),
    ("misspelt optional root key", lambda d: d["root"].update(lift_deadband=0.1),
     r"unknown key in root 'lift_deadband'; valid options: .*lift_deadband_m"),
    ("root key missing", lambda d: d["root"].pop("lift_scale"), r"root: missing key 'lift_scale'"),
    ("misspelt base_cycle key", lambda d: d["base_cycle"].update(speed=1.0),
     r"unknown key in base_cycle 'speed'; valid options: .*speed_m_per_s"),
    ("hinges ragged", lambda d: d["base_cycle"]["hinges"][0].pop(),
     r"base_cycle\.hinges must be a \(nested\) list of numbers"),
    ("hinges flat", lambda d: d["base_cycle"].update(hinges=[0.0] * 28),
     r"hinges must be \(N>=8, 28\), got \(28,\)"),
    ("misspelt optional top-level key", lambda d: d.update(data_residuals=d.pop("data_residual")),
     r"unknown key in mapping 'data_residuals'; valid options: .*data_residual"),
    ("top-level key missing", lambda d: d.pop("sync"), r"mapping: missing key 'sync'"),
    ("curves of a pair not mapped", lambda d: d["curves"].append(dict(d["curves"][0], joint="right_knee")),
     r"curves for index -> right_knee, a pair not in the topology"),
    ("curves twice", lambda d: d["curves"].append(d["curves"][0]),
     r"curves\[6\]: a second entry for index -> left_hip_flex"),
    ("curve knot beyond a float", lambda d: d["curves"][1]["falling"]["knots"].__setitem__(0, 10**400),
     r"curves\[1\] \(index -> left_knee\) falling: mapping curve: 'knots' must be a list of numbers"),
    ("curves as an object", lambda d: d.update(curves={}), r"'curves' must be a list of objects"),
]


@pytest.mark.parametrize("edit, match", [c[1:] for c in CORRUPT], ids=[c[0] for c in CORRUPT])
def test_a_corrupted_field_is_a_named_error(saved, tmp_path, edit, match) -> None:
    d = copy.deepcopy(saved[2])
    edit(d)
    p = _write(tmp_path, d)
    with pytest.raises(MappingError, match=match) as info:
        load_mapping(p)
    assert str(info.value).startswith(f"{p}: ") and "\n" not in str(info.value)


def test_the_dataclasses_validate_themselves(saved) -> None:
    """The checks live in ``__post_init__``: a mapping built in code is held to the file's rules."""
    mapping = saved[0]
    with pytest.raises(MappingError, match=r"wrist_speed .*> 0, got -1\.0"):
        replace(mapping.root, wrist_speed=-1.0)
    with pytest.raises(MappingError, match=r"speed .*> 0, got -5\.0"):
        replace(mapping.base, speed=-5.0)
    with pytest.raises(MappingError, match="straight == fist for thumb"):
        replace(mapping, calibration=np.array([[5, 5]] * 5))
    with pytest.raises(MappingError, match=r"calibration must hold whole numbers \(integers\)"):
        replace(mapping, calibration=np.array([[0.5, 60.7]] * 5))
    key = next(iter(mapping.curves))
    swapped = {**mapping.curves, key: {"rising": mapping.curves[key]["falling"],
                                       "falling": mapping.curves[key]["rising"]}}
    with pytest.raises(MappingError, match="has direction 'falling'; it must be 'rising'"):
        replace(mapping, curves=swapped)
    assert isinstance(RootScale(1.0, 0.0, 0.0, 0.02), RootScale)  # defaults for the lift are valid
