"""Reading BVH text into a :class:`~simglove.motion.motion.Motion` (public API: :mod:`.bvh`).

The HIERARCHY is parsed token by token with line numbers (:mod:`.bvh_hierarchy`); the MOTION block
in one vectorised call (numpy's C text reader), with a line-by-line diagnosis only when that fails.
At the boundary, BVH's Y-up frame becomes simglove's Z-up one with ``C = Y_UP_TO_Z_UP``: offsets and
positions ``p' = C p``, local rotations ``R' = C R C^T``; lengths are scaled to metres with a unit
inferred from the rest pose's standing height unless given.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simglove.errors import BVHError, SimgloveError
from simglove.motion.bvh_common import (
    MAX_ABS_VALUE,
    MAX_FRAME_TIME,
    MIN_FRAME_TIME,
    euler_to_quat,
    infer_unit,
    resolve_unit,
    zup_axes,
)
from simglove.motion.bvh_errors import (
    BVHChannelError,
    BVHEncodingError,
    BVHFrameCountError,
    BVHFrameTimeError,
    BVHNoFramesError,
    BVHStructureError,
    BVHTruncatedError,
    BVHValueCountError,
    BVHValueError,
)
from simglove.motion.bvh_hierarchy import HierarchyParser
from simglove.motion.motion import Motion
from simglove.motion.rotations import Y_UP_TO_Z_UP
from simglove.motion.skeleton import Skeleton

_AXIS = {"X": 0, "Y": 1, "Z": 2}
_FRAMES_RE = re.compile(r"^\s*frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"^\s*frame\s+time\s*:\s*(\S*)\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class BVHResult:
    """A parsed BVH file and what was inferred while reading it.

    Attributes:
        motion: the motion (metres, Z up, wxyz local rotations).
        unit_m: metres per file length unit.
        unit_name: ``"m"``, ``"cm"``, ``"mm"``, ``"inch"``, ``"cmu"`` or ``"custom"``.
        unit_inferred: whether the unit came from the standing height (not from ``length_unit``).
        height_m: rest-pose standing height (highest minus lowest joint or End Site), metres.
        frame_time: seconds per frame as written in the file (``motion.fps == 1 / frame_time``).
        warnings: notes about tolerated oddities (joined names, varying joint translations).
    """

    motion: Motion
    unit_m: float
    unit_name: str
    unit_inferred: bool
    height_m: float
    frame_time: float
    warnings: tuple[str, ...] = field(default=())


def _motion_header(lines: list[str], start: int, path: str | None) -> tuple[int, float, int, int]:
    """Parse ``Frames:`` and ``Frame Time:`` after MOTION at ``lines[start]``.

    Returns ``(n_frames, frame_time_s, frames_line, first_data_index)``.
    """
    found: list[tuple[str, int]] = []
    i = start + 1
    while len(found) < 2:
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines):
            what = "'Frames: N'" if not found else "'Frame Time: dt'"
            raise BVHTruncatedError(f"file ends while expecting {what}", path=path, line=len(lines))
        regex, what = (_FRAMES_RE, "'Frames: N'") if not found else (_FRAME_TIME_RE,
                                                                     "'Frame Time: dt'")
        m = regex.match(lines[i])
        if m is None:
            raise BVHStructureError(f"expected {what}, found {lines[i].strip()[:40]!r}",
                                    path=path, line=i + 1)
        found.append((m.group(1), i + 1))
        i += 1
    (n_tok, n_line), (ft_tok, ft_line) = found
    if not re.fullmatch(r"\+?\d+", n_tok):
        raise BVHFrameCountError(f"frame count must be a whole number, got {n_tok!r}", path=path,
                                 line=n_line)
    n = int(n_tok)
    if n == 0:
        raise BVHNoFramesError("the file has zero frames", path=path, line=n_line)
    try:
        ft = float(ft_tok)
    except ValueError:
        ft = math.nan
    if not (MIN_FRAME_TIME <= ft <= MAX_FRAME_TIME):
        raise BVHFrameTimeError(f"absurd frame time {ft_tok!r} (need {MIN_FRAME_TIME:g} s to "
                                f"{MAX_FRAME_TIME:g} s)", path=path, line=ft_line)
    return n, ft, n_line, i


def _frames(lines: list[str], start: int, n_channels: int, n_frames: int, frames_line: int,
            path: str | None) -> NDArray[np.float64]:
    """``(T, C)`` channel values from ``lines[start:]``, one frame per non-blank line.

    Fast path: numpy's C text reader over the whole block in one call. Anything it refuses goes
    to :func:`_slow_frames`, which names the bad line or, if every line is fine after all (the two
    disagree on exotic spellings), returns the same array.
    """
    data = lines[start:]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            a = np.loadtxt(data, dtype=np.float64, comments=None, ndmin=2)
    except (ValueError, TypeError, OverflowError):
        a = None
    if a is None or a.shape[1] != n_channels or a.shape[0] == 0:
        a = _slow_frames(data, start, n_channels, path)
    bad = ~np.isfinite(a) | (np.abs(a) > MAX_ABS_VALUE)
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad)[0])
        k = [i for i, ln in enumerate(data) if ln.strip()][r]
        raise BVHValueError(f"value {data[k].split()[c]!r} in column {c + 1} is NaN, infinite "
                            f"or absurd (|v| > {MAX_ABS_VALUE:g})", path=path, line=start + k + 1)
    if a.shape[0] != n_frames:
        hint = " (file truncated?)" if a.shape[0] < n_frames else ""
        raise BVHFrameCountError(f"header says {n_frames} frames but {a.shape[0]} frame lines "
                                 f"follow{hint}", path=path, line=frames_line)
    return a


def _numeric(row: list[str]) -> bool:
    try:
        [float(x) for x in row]
    except ValueError:
        return False
    return True


def _slow_frames(data: list[str], start: int, n_channels: int,
                 path: str | None) -> NDArray[np.float64]:
    """Line-by-line reading: raise the specific error for the first bad frame line."""
    rows = [(i, ln.split()) for i, ln in enumerate(data)]
    rows = [(i, r) for i, r in rows if r]
    if not rows:
        raise BVHFrameCountError("no frame lines after 'Frame Time'", path=path, line=start)
    out = np.empty((len(rows), n_channels))
    for r_i, (i, row) in enumerate(rows):
        line = start + i + 1
        if len(row) != n_channels:
            if r_i == len(rows) - 1 and len(row) < n_channels and _numeric(row):
                raise BVHTruncatedError(f"last frame has {len(row)} of {n_channels} values "
                                        "(file truncated)", path=path, line=line)
            raise BVHValueCountError(f"expected {n_channels} channel values, found {len(row)}",
                                     path=path, line=line)
        for c, tok in enumerate(row):
            try:
                out[r_i, c] = float(tok)
            except ValueError:
                raise BVHValueError(f"non-numeric value {tok!r} in column {c + 1}", path=path,
                                    line=line) from None
    return out


def parse_bvh_text(text: str, *, length_unit: float | str | None = None, name: str = "",
                   path: str | None = None) -> BVHResult:
    """Parse BVH ``text`` (any line ends, tabs or spaces) into a :class:`BVHResult`.

    Args:
        text: the whole file.
        length_unit: metres per file unit, or a unit name (``m cm mm inch cmu``); ``None`` infers
            it from the rest pose's standing height (closest, in log ratio, to 1.7 m).
        name: the motion's label.
        path: the file name used in error messages.

    Raises:
        BVHError: a subclass naming the line and the problem.
        ValidationError: ``length_unit`` is not a known name or a positive number.
    """
    unit = resolve_unit(length_unit) if length_unit is not None else None
    lines = text.removeprefix("\ufeff").splitlines()  # a UTF-8 BOM; CRLF, LF and CR alike
    motion_idx = next((i for i, ln in enumerate(lines) if ln.lstrip()[:6].upper() == "MOTION"
                       and ln.split()[0].upper() == "MOTION"), len(lines))
    hp = HierarchyParser(lines, motion_idx, path)
    hp.parse()
    n_frames, frame_time, frames_line, data_idx = _motion_header(lines, motion_idx, path)
    chans = [j.channels or () for j in hp.joints]
    n_channels = sum(len(c) for c in chans)
    if n_channels == 0:
        raise BVHChannelError("no joint has channels: nothing to animate", path=path, line=1)
    values = _frames(lines, data_idx, n_channels, n_frames, frames_line, path)
    try:
        return _build(hp, chans, values, frame_time, unit, name)
    except SimgloveError as e:
        if isinstance(e, BVHError):
            raise
        raise BVHError(str(e), path=path) from e


def _build(hp: HierarchyParser, chans: list[tuple[str, ...]], values: NDArray[np.float64],
           frame_time: float, unit: tuple[float, str] | None, name: str) -> BVHResult:
    """Channel values (file units, degrees, Y up) -> Motion (metres, wxyz, Z up)."""
    T, J = values.shape[0], len(hp.joints)
    offsets = np.array([j.offset for j in hp.joints], dtype=np.float64)
    parents = np.array([j.parent for j in hp.joints], dtype=np.int64)
    col = np.concatenate([[0], np.cumsum([len(c) for c in chans])])
    root_file = np.repeat(offsets[:1], T, axis=0)
    quats = np.zeros((T, J, 4))
    quats[..., 0] = 1.0
    groups: dict[str, list[tuple[int, list[int]]]] = {}
    notes = list(hp.warnings)
    for j, ch in enumerate(chans):
        pos = sorted((_AXIS[c[0]], col[j] + k) for k, c in enumerate(ch) if c.endswith("position"))
        rot = [(c[0], col[j] + k) for k, c in enumerate(ch) if c.endswith("rotation")]
        if pos:
            p = values[:, [k for _, k in pos]]
            if j == 0:
                root_file = p
            else:  # BVH: a joint's position channels replace its offset; Motion keeps one offset
                spread = float(np.ptp(p, axis=0).max())
                offsets[j] = p[0] if spread == 0.0 else p.mean(axis=0)
                if spread > 0.0:
                    notes.append(f"joint {hp.joints[j].name!r}: position channels vary by "
                                    f"{spread:g} file units; using their mean as its offset")
        if rot:
            groups.setdefault("".join(a for a, _ in rot), []).append((j, [k for _, k in rot]))
    for seq, members in groups.items():
        axes, signs = zup_axes(seq)
        js = [j for j, _ in members]
        ang = values[:, [k for _, ks in members for k in ks]].reshape(T, len(js), 3)
        ang *= signs * (np.pi / 180.0)
        quats[:, js] = euler_to_quat(ang, axes)
    end_par = np.array([e.parent for e in hp.ends], dtype=np.int64)
    end_off = np.array([e.offset for e in hp.ends], dtype=np.float64).reshape(-1, 3)
    unit_m, unit_name, height_file = infer_unit(offsets, parents, end_par, end_off, unit)
    if unit is None and not (height_file > 0.0 and math.isfinite(height_file)):
        notes.append("rest pose has no height: cannot infer the length unit, assumed 'cm'")
    C = Y_UP_TO_Z_UP
    skeleton = Skeleton(
        names=tuple(j.name for j in hp.joints),
        parents=parents,
        offsets=offsets @ C.T * unit_m,
        channels=tuple(chans),
        end_site_parents=end_par,
        end_site_offsets=end_off @ C.T * unit_m,
    )
    motion = Motion(skeleton, 1.0 / frame_time, root_file @ C.T * unit_m, quats, name=name)
    return BVHResult(motion, unit_m, unit_name, unit is None, height_file * unit_m, frame_time,
                     tuple(notes))


def decode_bvh_bytes(data: bytes, path: str | None = None) -> str:
    """UTF-8 text of a BVH file (a BOM is dropped); undecodable bytes raise a BVH error."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise BVHEncodingError(f"not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})",
                               path=path, line=line) from None

