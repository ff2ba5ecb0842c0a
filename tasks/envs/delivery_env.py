"""``ratsim/Delivery-v0``: the Delivery task as a gymnasium environment (a thin adapter).

``gymnasium.make("ratsim/Delivery-v0", floor="office_large", sensors=("panorama", "laser"))``;
every :class:`tasks.delivery.DeliveryConfig` field is a keyword. ``reset(options=...)``
takes ``goal``, ``start``, ``continue``, ``tour``, ``time_limit_s`` and the world fields
that keep the spaces (``floor``, ``floor_seed``, ``places``, ``doors``, ``people``,
``day_night_period_s``, ``door_schedules``).
"""

from __future__ import annotations

from typing import Any

from tasks.delivery import DeliveryConfig, DeliveryTask, config_with
from tasks.task import TaskEnv


class DeliveryEnv(TaskEnv):
    """Drive to the goal place; observation, action, reward: see :mod:`tasks.delivery`."""

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        super().__init__(DeliveryTask(config_with(DeliveryConfig(), config, where="kwargs")), render_mode)

    @property
    def place_names(self) -> tuple[str, ...]:
        """Place names in goal-index order (the one-hot ``goal`` observation)."""
        return self.task.place_names
