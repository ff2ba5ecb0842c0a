"""Errors raised by the simulator layer."""

from ratslam.errors import ConfigError, RatsimError


class SimError(RatsimError):
    """Base of simulator errors."""


class FloorPlanError(SimError):
    """A floor-plan file is malformed or geometrically invalid."""


class CommandError(SimError):
    """A motion command is NaN, infinite or of the wrong shape."""


class LogFormatError(SimError):
    """A recorded log directory is missing, corrupt or truncated."""


class RenderError(SimError):
    """Offscreen rendering is unavailable or misconfigured."""


__all__ = ["SimError", "FloorPlanError", "CommandError", "LogFormatError", "RenderError", "ConfigError"]
