"""The :class:`Motion`: a skeleton animated over time, as arrays (never lists of frames)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError, check_fps
from simglove.motion.skeleton import Skeleton

_NORM_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class Motion:
    """A skeleton's motion. Frame ``i`` is at ``t = i / fps``.

    Attributes:
        skeleton: the joint hierarchy.
        fps: frames per second, a float (never rounded: 120 Hz BVH stores 0.0083333 s).
        root_pos: ``(T, 3)`` root joint position, metres, Z up.
        rotations: ``(T, J, 4)`` local joint rotations, unit quaternions wxyz.
        name: free-form label (file stem, generator), for reports.
    """

    skeleton: Skeleton
    fps: float
    root_pos: NDArray[np.float64]
    rotations: NDArray[np.float64]
    name: str = ""

    def __post_init__(self) -> None:
        fps = check_fps(self.fps)
        root = np.array(self.root_pos, dtype=np.float64)
        rot = np.array(self.rotations, dtype=np.float64)
        J = self.skeleton.n_joints
        if root.ndim != 2 or root.shape[1] != 3 or root.shape[0] == 0:
            raise ValidationError(f"root_pos must have shape (T>0, 3), got {root.shape}")
        T = root.shape[0]
        if rot.shape != (T, J, 4):
            raise ValidationError(f"rotations must have shape ({T}, {J}, 4), got {rot.shape}")
        if not np.all(np.isfinite(root)):
            frame = int(np.argwhere(~np.isfinite(root))[0, 0])
            raise ValidationError(f"root_pos has NaN/inf at frame {frame}")
        if not np.all(np.isfinite(rot)):
            frame = int(np.argwhere(~np.isfinite(rot))[0, 0])
            raise ValidationError(f"rotations have NaN/inf at frame {frame}")
        norms = np.linalg.norm(rot, axis=-1)
        if np.any(np.abs(norms - 1.0) > _NORM_TOL):
            frame, joint = np.argwhere(np.abs(norms - 1.0) > _NORM_TOL)[0]
            raise ValidationError(
                f"rotation at frame {frame}, joint {self.skeleton.names[joint]!r} is not a unit "
                f"quaternion (norm {norms[frame, joint]:.4f})"
            )
        rot /= norms[..., None]
        root.setflags(write=False)
        rot.setflags(write=False)
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "root_pos", root)
        object.__setattr__(self, "rotations", rot)

    @property
    def n_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def dt(self) -> float:
        """Frame time, seconds."""
        return 1.0 / self.fps

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.n_frames - 1) / self.fps

    @property
    def times(self) -> NDArray[np.float64]:
        """``(T,)`` frame times, seconds."""
        return np.arange(self.n_frames) / self.fps

    def global_positions(self) -> NDArray[np.float64]:
        """``(T, J, 3)`` joint world positions, metres."""
        return self.skeleton.forward_kinematics(self.root_pos, self.rotations)[0]

    def slice(self, start: int = 0, stop: int | None = None) -> Motion:
        """A new motion with frames ``start:stop``."""
        if stop is not None and stop <= start:
            raise ValidationError(f"empty slice {start}:{stop}")
        return replace(self, root_pos=self.root_pos[start:stop], rotations=self.rotations[start:stop])
