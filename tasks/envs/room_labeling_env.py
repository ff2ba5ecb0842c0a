"""``ratsim/RoomLabeling-v0``: the RoomLabeling task as a gymnasium environment (a thin adapter).

``gymnasium.make("ratsim/RoomLabeling-v0", floor="office_small")``; every
:class:`tasks.room_labeling.RoomLabelingConfig` field is a keyword. The observation is a
Dict (``image`` (H, W, 1) uint8, ``odometry`` (v, omega, dt), ``label`` (teacher's room
index, ``n_concepts`` when none), ``phase`` (0..3)); the action is a room index or
``n_concepts`` for 'uncertain'. Room names, in index order, are :attr:`concepts` and
``info["concepts"]``.
"""

from __future__ import annotations

from typing import Any

from tasks.room_labeling import RoomLabelingConfig, RoomLabelingTask, config_with
from tasks.task import TaskEnv


class RoomLabelingEnv(TaskEnv):
    """Label the room the guided robot is in; see :mod:`tasks.room_labeling`."""

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        super().__init__(RoomLabelingTask(config_with(RoomLabelingConfig(), config)), render_mode)

    @property
    def concepts(self) -> tuple[str, ...]:
        """Room and corridor names in label-index order."""
        return self.task.concepts
