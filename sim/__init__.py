"""MuJoCo worlds, the differential-drive robot, its sensors, ground truth and logs.

Headless by default: when no ``DISPLAY`` is set, ``MUJOCO_GL`` defaults to ``egl``
(Mesa's software renderer works without a GPU). MuJoCo reads the variable when it is
first imported, so this must run before anything imports mujoco.
"""

import os as _os

if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")
