"""Errors raised by the benchmark harness."""

from ratslam.errors import RatsimError


class ScenarioError(RatsimError):
    """A scenario is unknown or its file is malformed."""


class UsageError(RatsimError):
    """A command-line option has a bad value or a named file is missing."""
