"""``ratsim/Fetch-v0``: the Fetch task as a gymnasium environment (a thin adapter).

``gymnasium.make("ratsim/Fetch-v0", floor="office_small")``; every :class:`tasks.fetch.FetchConfig`
field and every Delivery world field (``floor``, ``floor_seed``, ``sensors``, ...) is a keyword.
``reset(options=...)`` takes ``object``, ``room``, ``start``, ``continue``, ``tour``,
``time_limit_s`` and ``change`` (see :mod:`tasks.fetch`).
"""

from __future__ import annotations

from typing import Any

from tasks.fetch import FetchConfig, FetchTask, fetch_config_with
from tasks.task import TaskEnv


class FetchEnv(TaskEnv):
    """Fetch an object from a named room, declaring where it is or that it is absent."""

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        super().__init__(FetchTask(fetch_config_with(FetchConfig(), config)), render_mode)

    @property
    def object_names(self) -> tuple[str, ...]:
        """Object names in ``instruction["object"]`` index order."""
        return self.task.object_names

    @property
    def room_names(self) -> tuple[str, ...]:
        """Room names in ``instruction["room"]`` index order."""
        return self.task.room_names
