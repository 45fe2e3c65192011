"""Motion data: skeletons, motions, BVH I/O, joint-name conventions, the built-in walk."""

from simglove.motion.motion import Motion
from simglove.motion.skeleton import Skeleton

__all__ = ["Motion", "Skeleton"]
