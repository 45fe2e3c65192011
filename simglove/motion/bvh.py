"""BVH files: :func:`read_bvh`, :func:`parse_bvh_text`, :func:`write_bvh`, :func:`format_bvh`.

Reading accepts any channel order per joint, 0, 3 or 6 channels at any joint (position channels
replace a joint's offset, as BVH says), End Sites, mixed CRLF/LF, tabs or spaces and blank lines.
Y-up BVH becomes simglove's Z-up world at the boundary, lengths become metres, and the length unit
is inferred from the standing height unless given (:class:`BVHResult` reports it). Every problem
raises a :class:`~simglove.errors.BVHError` subclass naming the line (:mod:`.bvh_errors`).

A lossless round trip::

    res = read_bvh(path)
    write_bvh(res.motion, out, names="source", unit=res.unit_m, floor_at_zero=False,
              channels="source")
"""

from __future__ import annotations

from pathlib import Path

from simglove.errors import BVHError
from simglove.motion.bvh_common import LENGTH_UNITS, STANDING_HEIGHT_M, resolve_unit
from simglove.motion.bvh_errors import (
    BVHBraceError,
    BVHChannelError,
    BVHDuplicateJointError,
    BVHEncodingError,
    BVHFrameCountError,
    BVHFrameTimeError,
    BVHMissingOffsetError,
    BVHNoFramesError,
    BVHStructureError,
    BVHTruncatedError,
    BVHValueCountError,
    BVHValueError,
)
from simglove.motion.bvh_parse import BVHResult, decode_bvh_bytes, parse_bvh_text
from simglove.motion.bvh_write import (
    JOINT_CHANNELS,
    ROOT_CHANNELS,
    format_bvh,
    frame_time_text,
    write_bvh,
)
from simglove.motion.motion import Motion


def read_bvh(path: str | Path, *, length_unit: float | str | None = None) -> BVHResult:
    """Read a BVH file into a :class:`BVHResult` (``.motion``, ``.unit_name``, ``.height_m``...).

    Args:
        path: the file.
        length_unit: metres per file unit or a name in :data:`LENGTH_UNITS`; ``None`` infers it
            from the rest pose's height (closest in log ratio to :data:`STANDING_HEIGHT_M`).

    Raises:
        BVHError: unreadable file, or a subclass naming the line and the problem.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise BVHError(f"cannot read: {e.strerror or e}", path=str(p)) from e
    text = decode_bvh_bytes(data, str(p))
    return parse_bvh_text(text, length_unit=length_unit, name=p.stem, path=str(p))


def load_bvh(path: str | Path, *, length_unit: float | str | None = None) -> Motion:
    """Just the :class:`Motion` of :func:`read_bvh`."""
    return read_bvh(path, length_unit=length_unit).motion


__all__ = [
    "JOINT_CHANNELS",
    "LENGTH_UNITS",
    "ROOT_CHANNELS",
    "STANDING_HEIGHT_M",
    "BVHBraceError",
    "BVHChannelError",
    "BVHDuplicateJointError",
    "BVHEncodingError",
    "BVHError",
    "BVHFrameCountError",
    "BVHFrameTimeError",
    "BVHMissingOffsetError",
    "BVHNoFramesError",
    "BVHResult",
    "BVHStructureError",
    "BVHTruncatedError",
    "BVHValueCountError",
    "BVHValueError",
    "format_bvh",
    "frame_time_text",
    "load_bvh",
    "parse_bvh_text",
    "read_bvh",
    "resolve_unit",
    "write_bvh",
]
