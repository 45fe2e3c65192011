"""Writing a :class:`~simglove.motion.motion.Motion` as BVH text (public API: :mod:`.bvh`).

Exports are Y up, in a chosen length unit, with the root's channels ``Xposition Yposition
Zposition Zrotation Yrotation Xrotation`` and ``Zrotation Yrotation Xrotation`` elsewhere, joints
renamed to CMU names by role. ``names="source", channels="source"`` with the
source's unit and no floor shift instead reproduces the file the motion was read from.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from simglove.errors import BVHError, ValidationError, unknown_choice
from simglove.motion.aliases import export_names
from simglove.motion.bvh_common import quat_to_euler, resolve_unit, zup_axes
from simglove.motion.motion import Motion
from simglove.motion.rotations import Y_UP_TO_Z_UP
from simglove.motion.skeleton import Skeleton

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
JOINT_CHANNELS = ("Zrotation", "Yrotation", "Xrotation")
_TOL_M = 1e-9  # metres: a "constant" root position / offset
_TOL_RAD = 1e-9  # radians: an "identity" rotation


def format_bvh(
    motion: Motion,
    *,
    names: Literal["cmu", "source"] = "cmu",
    unit: float | str = "cm",
    floor_at_zero: bool = True,
    channels: Literal["cmu", "source"] = "cmu",
    euler: Literal["continuous", "wrapped"] | None = None,
) -> str:
    """BVH text of ``motion``.

    Args:
        motion: the motion (metres, Z up).
        names: ``"cmu"`` renames joints by role (:func:`~simglove.motion.aliases.export_names`);
            ``"source"`` keeps the skeleton's names.
        unit: length unit of the file, a name (``m cm mm inch cmu``) or metres per unit.
        floor_at_zero: shift the root so the lowest joint or End Site over the clip is at y = 0.
        channels: ``"cmu"`` writes the layout above; ``"source"`` the skeleton's own channel names
            and orders (those it was read with).
        euler: ``"continuous"`` picks per frame the Euler solution closest to the previous frame
            (no 360-degree wraps, no flips to the alternate solution); ``"wrapped"`` the principal
            one (first and last angle in [-180, 180], middle in [-90, 90]), which is what CMU and
            most exporters write. ``None``: ``"wrapped"`` when ``channels="source"`` (reproduce the
            source), else ``"continuous"``.

    Joints are written depth first (children in index order); frame time is the shortest decimal
    that reads back as exactly ``motion.fps`` where one exists (always for an fps read from a BVH;
    :func:`frame_time_text`), else within an ulp.
    """
    if names not in ("cmu", "source"):
        raise ValidationError(unknown_choice("names", names, ("cmu", "source")))
    if channels not in ("cmu", "source"):
        raise ValidationError(unknown_choice("channels", channels, ("cmu", "source")))
    if euler is None:
        euler = "wrapped" if channels == "source" else "continuous"
    if euler not in ("continuous", "wrapped"):
        raise ValidationError(unknown_choice("euler", euler, ("continuous", "wrapped")))
    unit_m, _ = resolve_unit(unit)
    sk = motion.skeleton
    J, T = sk.n_joints, motion.n_frames
    out_names = export_names(sk) if names == "cmu" else _unique_tokens(sk.names)
    chans = [ROOT_CHANNELS if j == 0 else JOINT_CHANNELS for j in range(J)] \
        if channels == "cmu" else [tuple(c) for c in sk.channels]

    root = np.array(motion.root_pos, dtype=np.float64)
    if floor_at_zero:
        gpos, gquat = sk.forward_kinematics(motion.root_pos, motion.rotations)
        lowest = gpos[..., 2].min()
        if sk.end_site_parents.size:
            lowest = min(lowest, sk.end_site_positions(gpos, gquat)[..., 2].min())
        root[:, 2] -= lowest
    C = Y_UP_TO_Z_UP
    offsets = sk.offsets @ C / unit_m  # row form of C^T p: back to Y up, file units
    root_file = root @ C / unit_m
    end_file = sk.end_site_offsets @ C / unit_m
    if not any(c.endswith("position") for c in chans[0]):
        if np.ptp(root, axis=0).max() > _TOL_M:
            raise BVHError("the root moves but its source channels have no positions; write "
                           "with channels='cmu'")
        offsets = offsets.copy()
        offsets[0] = root_file[0]

    angles = _euler_degrees(motion, chans, euler)
    cols: list[NDArray[np.float64]] = []
    fmts: list[str] = []
    dec = _decimals(unit_m)
    order = _depth_first(sk.parents)
    for j in order:
        for c in chans[j]:
            axis = "XYZ".index(c[0])
            if c.endswith("position"):
                cols.append(root_file[:, axis] if j == 0 else np.full(T, offsets[j, axis]))
                fmts.append(f"%.{dec}f")
            else:
                cols.append(angles[j][c[0]])
                fmts.append("%.6f")
    if not cols:
        raise BVHError("no joint has channels: nothing to write; use channels='cmu'")
    data = np.stack(cols, axis=1) + 0.0
    row = " ".join(fmts)
    body = "\n".join(row % tuple(r) for r in data.tolist())

    out = ["HIERARCHY"]
    _hierarchy(out, sk, order, out_names, chans, offsets, end_file, dec)
    out += ["MOTION", f"Frames: {T}", f"Frame Time: {frame_time_text(motion.fps)}", body, ""]
    return "\n".join(out)


def write_bvh(
    motion: Motion,
    path: str | Path,
    *,
    names: Literal["cmu", "source"] = "cmu",
    unit: float | str = "cm",
    floor_at_zero: bool = True,
    channels: Literal["cmu", "source"] = "cmu",
    euler: Literal["continuous", "wrapped"] | None = None,
) -> None:
    """Write :func:`format_bvh` of ``motion`` (same options) to ``path``, UTF-8 with LF line ends.

    Raises:
        BVHError: the motion cannot be written with these options, or the file not created.
    """
    text = format_bvh(motion, names=names, unit=unit, floor_at_zero=floor_at_zero,
                      channels=channels, euler=euler)
    try:
        Path(path).write_text(text, encoding="utf-8", newline="\n")
    except OSError as e:
        raise BVHError(f"cannot write: {e.strerror or e}", path=str(path)) from e


def frame_time_text(fps: float) -> str:
    """Shortest decimal ``s`` with ``1 / float(s) == fps``: reading it back gives ``fps`` exactly.

    Always exists for an ``fps`` read from a file (``fps = 1 / frame_time``); for others (59.94)
    a float within two ulps of ``1 / fps`` may be needed, else ``repr(1 / fps)`` (off by an ulp).
    """
    fps = float(fps)
    ft = 1.0 / fps
    for digits in range(1, 18):
        s = f"{ft:.{digits}g}"
        if 1.0 / float(s) == fps:
            return s
    for k in (1, 2):
        for c in (ft + k * math.ulp(ft), ft - k * math.ulp(ft)):
            if 1.0 / c == fps:
                return repr(float(c))
    return repr(float(ft))


def _decimals(unit_m: float) -> int:
    """Decimals for lengths: at least 6, more for big units (1e-8 m resolution)."""
    return max(6, min(12, math.ceil(8.0 + math.log10(unit_m))))


def _unique_tokens(names: tuple[str, ...]) -> tuple[str, ...]:
    out: list[str] = []
    for n in names:
        base = "".join("_" if ch.isspace() or ch in "{}" else ch for ch in n) or "joint"
        name, k = base, 2
        while name in out:
            name, k = f"{base}_{k}", k + 1
        out.append(name)
    return tuple(out)


def _depth_first(parents: NDArray[np.int64]) -> list[int]:
    children: list[list[int]] = [[] for _ in parents]
    for j in range(1, len(parents)):
        children[int(parents[j])].append(j)
    order: list[int] = []
    stack = [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    return order


def _euler_degrees(motion: Motion, chans: list[tuple[str, ...]],
                   mode: str) -> list[dict[str, NDArray[np.float64]]]:
    """Per joint, BVH axis letter -> ``(T,)`` degrees for its rotation channels."""
    sk = motion.skeleton
    T = motion.n_frames
    out: list[dict[str, NDArray[np.float64]]] = [{} for _ in range(sk.n_joints)]
    groups: dict[str, list[int]] = {}
    for j, ch in enumerate(chans):
        seq = "".join(c[0] for c in ch if c.endswith("rotation"))
        if seq:
            groups.setdefault(seq, []).append(j)
        elif np.any(np.abs(motion.rotations[:, j, 0]) < math.cos(_TOL_RAD / 2)):
            raise BVHError(f"joint {sk.names[j]!r} rotates but its source channels have no "
                           "rotations; write with channels='cmu'")
    for seq, js in groups.items():
        axes, signs = zup_axes(seq)
        q = motion.rotations[:, js].reshape(-1, 4)
        ang = np.degrees(quat_to_euler(q, axes)).reshape(T, len(js), 3) * signs
        if mode == "continuous":
            ang = _continuous(ang)
        for i, j in enumerate(js):
            out[j] = {seq[k]: ang[:, i, k] for k in range(3)}
    return out


def _continuous(ang: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per frame, the Euler solution nearest the previous frame's: no flips, no 360 wraps.

    ``ang (T, J, 3)``: principal solutions, degrees. Each also equals its alternate
    ``(a + 180, 180 - b, c + 180)`` (any three distinct axes) and itself plus multiples of 360.
    Measured modulo 360, the alternate of frame ``t`` is as far from the alternate of ``t - 1``
    as the principal is from the principal, and crossing over costs the same either way, so
    whether frame ``t`` changes branch does not depend on the branch ``t - 1`` is on: the
    branches follow from a cumulative parity, and one unwrap removes the 360 jumps. Vectorised;
    the same choice as a frame-by-frame nearest-solution search.
    """
    alt = np.stack([ang[..., 0] + 180.0, 180.0 - ang[..., 1], ang[..., 2] + 180.0], axis=-1)

    def dist2(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.square((x - y + 180.0) % 360.0 - 180.0).sum(axis=-1)

    flip = dist2(alt[1:], ang[:-1]) < dist2(ang[1:], ang[:-1])  # (T - 1, J)
    branch = np.zeros(ang.shape[:2], dtype=bool)
    branch[1:] = np.cumsum(flip, axis=0) % 2 == 1
    chosen = np.where(branch[..., None], alt, ang)
    chosen[0] = ang[0]
    return np.unwrap(chosen, period=360.0, axis=0)


def _hierarchy(out: list[str], sk: Skeleton, order: list[int], names: tuple[str, ...],
               chans: list[tuple[str, ...]], offsets: NDArray[np.float64],
               end_file: NDArray[np.float64], dec: int) -> None:
    """Append the HIERARCHY lines, iteratively (deep skeletons cannot overflow the stack)."""
    depth = np.zeros(sk.n_joints, dtype=int)
    for j in range(1, sk.n_joints):
        depth[j] = depth[sk.parents[j]] + 1
    ends: list[list[int]] = [[] for _ in range(sk.n_joints)]
    for e, p in enumerate(sk.end_site_parents):
        ends[int(p)].append(e)
    fmt = f"%.{dec}f"

    def vec(v: NDArray[np.float64]) -> str:
        return " ".join(fmt % x for x in (v + 0.0))

    def close(j: int) -> None:
        tab = "\t" * int(depth[j])
        for e in ends[j]:
            out.extend([f"{tab}\tEnd Site", f"{tab}\t{{", f"{tab}\t\tOFFSET {vec(end_file[e])}",
                        f"{tab}\t}}"])
        out.append(f"{tab}}}")

    open_stack: list[int] = []
    for j in order:
        while open_stack and open_stack[-1] != sk.parents[j]:
            close(open_stack.pop())
        tab = "\t" * int(depth[j])
        out.append(f"{tab}{'ROOT' if j == 0 else 'JOINT'} {names[j]}")
        out.append(f"{tab}{{")
        out.append(f"{tab}\tOFFSET {vec(offsets[j])}")
        out.append(f"{tab}\tCHANNELS {len(chans[j])}" + "".join(f" {c}" for c in chans[j]))
        open_stack.append(j)
    while open_stack:
        close(open_stack.pop())
