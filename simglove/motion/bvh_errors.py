"""The BVH error family: one :class:`~simglove.errors.BVHError` subclass per kind of problem.

Every reader error carries the 1-based ``line`` it refers to (``err.line``), and the message starts
with ``path:line:`` (or ``line N:``), so a user can jump to it.
"""

from __future__ import annotations

from simglove.errors import BVHError


class BVHEncodingError(BVHError):
    """The file's bytes are not UTF-8 text."""


class BVHStructureError(BVHError):
    """A keyword is missing or misplaced: no HIERARCHY/ROOT/MOTION, a second ROOT, stray words."""


class BVHBraceError(BVHStructureError):
    """Braces do not balance: a missing ``{``, an unmatched ``}``, a block open at MOTION."""


class BVHMissingOffsetError(BVHStructureError):
    """A joint or End Site block has no OFFSET."""


class BVHTruncatedError(BVHError):
    """The file ends early: inside the hierarchy, before the frame header, or mid-frame."""


class BVHChannelError(BVHError):
    """A CHANNELS line is wrong: unknown name (the message lists the valid ones), count, repeats."""


class BVHDuplicateJointError(BVHError):
    """Two joints share a name."""


class BVHFrameCountError(BVHError):
    """``Frames: N`` disagrees with the number of frame lines, or is not a whole number."""


class BVHNoFramesError(BVHFrameCountError):
    """``Frames: 0``: there is nothing to play."""


class BVHValueCountError(BVHError):
    """A line holds the wrong number of values (a frame line, or an OFFSET)."""


class BVHValueError(BVHError):
    """A value is non-numeric, NaN, infinite, or absurdly large."""


class BVHFrameTimeError(BVHError):
    """``Frame Time`` is not a number, not positive, not finite, or longer than a second."""


__all__ = [
    "BVHBraceError",
    "BVHChannelError",
    "BVHDuplicateJointError",
    "BVHEncodingError",
    "BVHError",
    "BVHFrameCountError",
    "BVHFrameTimeError",
    "BVHMissingOffsetError",
    "BVHNoFramesError",
    "BVHStructureError",
    "BVHTruncatedError",
    "BVHValueCountError",
    "BVHValueError",
]
