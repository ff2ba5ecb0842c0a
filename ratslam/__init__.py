"""RatSLAM, RatChat and object recognition: the robot's mind.

Pure numpy / scipy / opencv. This package never imports mujoco, gymnasium, ``sim``,
``tasks`` or ``benchmarks``, so it runs on recorded logs and real robot data alike.
"""

from ratslam.errors import ConfigError, InputError, RatSLAMError, RatsimError, StateFileError

__all__ = ["RatsimError", "ConfigError", "RatSLAMError", "StateFileError", "InputError"]
