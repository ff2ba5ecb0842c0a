"""Errors raised by the task layer."""

from ratslam.errors import RatsimError


class TaskError(RatsimError):
    """A task was configured or driven incorrectly (bad option, bad action)."""
