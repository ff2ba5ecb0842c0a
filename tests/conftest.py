"""Shared test setup: headless rendering by default."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
