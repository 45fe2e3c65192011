"""simglove: edit captured human motion with a data glove; play it back with MuJoCo physics.

Conventions (see ``docs/glossary.md``): SI units inside (metres, radians, seconds), Z up, quaternions
``wxyz`` as in MuJoCo; frame ``i`` of a motion or take at ``t = i / fps``.
"""

import os

# Headless by default: MuJoCo reads MUJOCO_GL when it is first imported, so set it before any module
# imports mujoco. A user with a display (viewer) or another backend keeps their own setting.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from simglove.errors import SimgloveError

__all__ = ["SimgloveError", "__version__"]
__version__ = "0.1.0"
