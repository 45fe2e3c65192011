"""simglove: edit captured human motion with a data glove; play it back with MuJoCo physics.

Conventions (see ``docs/glossary.md``): SI units inside (metres, radians, seconds), Z up, quaternions
``wxyz`` as in MuJoCo; frame ``i`` of a motion or take at ``t = i / fps``.
"""

from simglove.errors import SimgloveError

__all__ = ["SimgloveError", "__version__"]
__version__ = "0.1.0"
