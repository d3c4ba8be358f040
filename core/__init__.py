"""mobilize core: the contract every plugin is written against."""

import os as _os

# Headless offscreen rendering unless the user picked a backend; must precede `import mujoco`.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
