"""The :class:`Skeleton`: a joint hierarchy with rest offsets, and its forward kinematics.

Frames follow BVH semantics: every joint's rest rotation is the identity, so a joint's local frame at rest
is parallel to the world frame, and ``offsets[j]`` is joint ``j``'s position in its parent's frame. All
lengths are metres in simglove's Z-up frame; BVH's Y-up and its length unit are converted at the boundary
(:mod:`simglove.motion.bvh`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError
from simglove.motion.rotations import quat_mul, quat_rotate

#: Channel names BVH allows, in simglove's spelling (BVH's own, case-normalised on read).
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
VALID_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


def _frozen(a: NDArray) -> NDArray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _indices(name: str, value: object) -> NDArray[np.int64]:
    """``value`` as int64 joint indices, refusing fractions (``0.5`` is no joint)."""
    a = np.asarray(value)
    if a.size and a.dtype.kind not in "iu" and not (a.dtype.kind == "f" and np.all(a == np.round(a))):
        raise ValidationError(f"{name} must be whole joint indices, got {value!r}")
    return a.astype(np.int64)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy in topological order (every parent before its children).

    Attributes:
        names: ``(J,)`` unique joint names, as in the source file.
        parents: ``(J,)`` int parent index per joint; ``-1`` for the root (joint 0 only).
        offsets: ``(J, 3)`` metres, joint position in the parent's frame at rest (Z up).
        channels: per joint, the BVH channel names in file order (3 rotations, optionally 3 positions).
        end_site_parents: ``(E,)`` int, the joint each End Site hangs from.
        end_site_offsets: ``(E, 3)`` metres, End Site position in that joint's frame.
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    offsets: NDArray[np.float64]
    channels: tuple[tuple[str, ...], ...]
    end_site_parents: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    end_site_offsets: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        try:
            strings = not isinstance(self.names, str) and all(isinstance(n, str) for n in self.names)
        except TypeError:  # not iterable
            strings = False
        if not strings:
            raise ValidationError(f"names must be a sequence of joint names (strings), got {self.names!r}")
        names = tuple(self.names)
        J = len(names)
        if J == 0:
            raise ValidationError("skeleton has no joints")
        if len(set(names)) != J:
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValidationError(f"duplicate joint names: {', '.join(dup)}")
        parents = _indices("parents", self.parents)
        if parents.shape != (J,):
            raise ValidationError(f"parents must have shape ({J},), got {parents.shape}")
        if parents[0] != -1 or np.any(parents[1:] < 0):
            raise ValidationError("joint 0 must be the only root (parent -1)")
        if np.any(parents[1:] >= np.arange(1, J)):
            raise ValidationError("joints must be in topological order (parent index < child index)")
        offsets = np.asarray(self.offsets, dtype=np.float64)
        if offsets.shape != (J, 3) or not np.all(np.isfinite(offsets)):
            raise ValidationError(f"offsets must be finite with shape ({J}, 3), got {offsets.shape}")
        if len(self.channels) != J:
            raise ValidationError(f"channels must list {J} joints, got {len(self.channels)}")
        channels = tuple(tuple(str(c) for c in ch) for ch in self.channels)
        for name, ch in zip(names, channels, strict=True):
            bad = [c for c in ch if c not in VALID_CHANNELS]
            if bad:
                raise ValidationError(
                    f"joint {name!r}: unknown channel {bad[0]!r}; valid: {', '.join(VALID_CHANNELS)}"
                )
            if len(set(ch)) != len(ch) or len(ch) not in (0, 3, 6):
                raise ValidationError(f"joint {name!r}: needs 0, 3 or 6 distinct channels, got {ch}")
        esp = _indices("end_site_parents", self.end_site_parents).reshape(-1)
        eso = np.asarray(self.end_site_offsets, dtype=np.float64)
        if eso.size == 0:
            eso = eso.reshape(0, 3)
        if eso.ndim != 2 or eso.shape[1] != 3:
            raise ValidationError(f"end_site_offsets must have shape (E, 3), got {eso.shape}")
        if esp.shape[0] != eso.shape[0] or np.any((esp < 0) | (esp >= J)):
            raise ValidationError("end sites: parents and offsets disagree or index a missing joint")
        if not np.all(np.isfinite(eso)):
            raise ValidationError("end site offsets must be finite")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "parents", _frozen(parents))
        object.__setattr__(self, "offsets", _frozen(offsets))
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "end_site_parents", _frozen(esp))
        object.__setattr__(self, "end_site_offsets", _frozen(eso))

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; :class:`ValidationError` listing the names if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValidationError(
                f"no joint {name!r}; joints: {', '.join(self.names)}"
            ) from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def rest_positions(self) -> NDArray[np.float64]:
        """``(J, 3)`` world positions (m) of the joints in the rest pose, root at the origin."""
        pos = np.zeros((self.n_joints, 3))
        for j in range(1, self.n_joints):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos

    def forward_kinematics(
        self, root_pos: NDArray[np.float64], rotations: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Global joint positions ``(T, J, 3)`` m and orientations ``(T, J, 4)`` wxyz.

        Args:
            root_pos: ``(T, 3)`` root joint positions, metres.
            rotations: ``(T, J, 4)`` local joint rotations, wxyz.
        """
        T = root_pos.shape[0]
        J = self.n_joints
        gpos = np.empty((T, J, 3))
        gquat = np.empty((T, J, 4))
        gpos[:, 0] = root_pos
        gquat[:, 0] = rotations[:, 0]
        for j in range(1, J):
            p = self.parents[j]
            gquat[:, j] = quat_mul(gquat[:, p], rotations[:, j])
            gpos[:, j] = gpos[:, p] + quat_rotate(gquat[:, p], self.offsets[j])
        return gpos, gquat

    def end_site_positions(
        self, gpos: NDArray[np.float64], gquat: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``(T, E, 3)`` End Site world positions from the output of :meth:`forward_kinematics`."""
        p = self.end_site_parents
        return gpos[:, p] + quat_rotate(gquat[:, p], self.end_site_offsets[None])
