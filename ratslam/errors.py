"""The one exception hierarchy of ratsim.

Its root lives here, in the dependency-free layer, so that ``sim``, ``tasks`` and
``benchmarks`` can all derive from it while ``ratslam`` imports none of them.
Every error names what was wrong: the file, the field and the offending value.
"""

from __future__ import annotations

from os import PathLike

_UNSET = object()


class RatsimError(Exception):
    """Base class of every error ratsim raises on purpose.

    ``file``, ``field`` and ``value`` are kept as attributes and folded into the
    message, e.g. ``floor.json: rooms[2].polygon=[[0, 0]]: needs at least 3 points``.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | PathLike | None = None,
        field: str | None = None,
        value: object = _UNSET,
    ) -> None:
        self.message = message
        self.file = None if file is None else str(file)
        self.field = field
        self.value = None if value is _UNSET else value
        self.has_value = value is not _UNSET
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.field is not None:
            where.append(f"{self.field}={self.value!r}" if self.has_value else self.field)
        elif self.has_value:
            where.append(f"value={self.value!r}")
        return ": ".join(where + [self.message])


class ConfigError(RatsimError):
    """A parameter is missing, of the wrong type or out of range."""


class RatSLAMError(RatsimError):
    """Base of errors raised by the mapping stack."""


class StateFileError(RatSLAMError):
    """A saved map/state file is corrupt, truncated or of an incompatible version."""


class InputError(RatSLAMError):
    """Sensor input (odometry, image) is malformed: NaN, wrong shape, wrong dtype."""
