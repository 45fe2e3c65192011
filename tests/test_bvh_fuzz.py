"""Fuzzing the BVH reader with mutated real CMU files: only SimgloveError subclasses may escape."""

from __future__ import annotations

import contextlib
import re
from functools import cache
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from simglove.errors import SimgloveError
from simglove.motion.bvh import decode_bvh_bytes, format_bvh, parse_bvh_text

_TOKEN = re.compile(rb"\S+")
_REPLACEMENTS = [b"nan", b"inf", b"-inf", b"1e308", b"1e400", b"-1e-400", b"abc", b"--1",
                 b"0x1F", "\u0661".encode(), b"1_0", b"{", b"}", b"ROOT", b"JOINT", b"End",
                 b"OFFSET", b"CHANNELS", b"MOTION", b"Frames:", b"9" * 30, b"-0", b""]


CLIPS = ("07_01.bvh", "08_10.bvh")


@cache
def _clip(path: Path) -> bytes:
    return path.read_bytes()


def _mutate(data: bytes, draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["truncate", "delete", "swap", "garbage", "replace", "dup"]))
    n = len(data)
    if n == 0:
        return data
    if kind == "truncate":
        return data[: draw(st.integers(0, n))]
    if kind in ("delete", "dup"):
        lines = data.split(b"\n")
        i = draw(st.integers(0, len(lines) - 1))
        k = draw(st.integers(1, 3))
        lines[i : i + k] = [] if kind == "delete" else lines[i : i + k] * 2
        return b"\n".join(lines)
    if kind == "garbage":
        at = draw(st.integers(0, n))
        return data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    spans = [m.span() for m in _TOKEN.finditer(data)]
    if not spans:
        return data
    a = spans[draw(st.integers(0, len(spans) - 1))]
    if kind == "replace":
        return data[: a[0]] + draw(st.sampled_from(_REPLACEMENTS)) + data[a[1]:]
    b = spans[draw(st.integers(0, len(spans) - 1))]
    (a, b) = sorted((a, b))
    if a == b:
        return data
    return data[: a[0]] + data[b[0]:b[1]] + data[a[1]:b[0]] + data[a[0]:a[1]] + data[b[1]:]


def _only_simglove_errors(data: bytes) -> None:
    try:
        res = parse_bvh_text(decode_bvh_bytes(data))
    except SimgloveError:
        return
    with contextlib.suppress(SimgloveError):
        format_bvh(res.motion.slice(0, min(res.motion.n_frames, 20)))


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.data())
def test_mutated_cmu_files_raise_only_simglove_errors(mocap_dir: Path, data: st.DataObject) -> None:
    raw = _clip(mocap_dir / data.draw(st.sampled_from(CLIPS)))
    for _ in range(data.draw(st.integers(1, 3))):
        raw = _mutate(raw, data.draw)
    _only_simglove_errors(raw)


def _nested(depth: int) -> bytes:
    head = "HIERARCHY\n" + "".join(
        f"{'ROOT' if i == 0 else 'JOINT'} j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Yrotation "
        "Xrotation\n" for i in range(depth))
    return (head + "}\n" * depth + f"MOTION\nFrames: 1\nFrame Time: 0.01\n{'0 ' * 3 * depth}\n"
            ).encode()


@pytest.mark.parametrize("data", [
    b"", b"\x00\xff\xfe", b"HIERARCHY", b"HIERARCHY\nROOT", b"\xef\xbb\xbfHIERARCHY\nROOT a\n{",
    b"MOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n", b"}" * 1000, b"{" * 1000,
    _nested(3000), _nested(2).replace(b"Frames: 1", b"Frames: 99999999999999999999"),
    _nested(2).replace(b"Frame Time: 0.01", b"Frame Time: 1e-320"),
    _nested(2).replace(b"OFFSET 0 1 0", b"OFFSET 1e7 1e7 1e7"),
], ids=lambda d: repr(d[:24]))
def test_hostile_inputs(data: bytes) -> None:
    _only_simglove_errors(data)
