"""The task protocol (dm_control style) and the one gymnasium adapter every task env uses.

A :class:`Task` owns an episode over the simulator: its start state
(:meth:`Task.initialize_episode`), how an action is applied (:meth:`Task.before_step`),
what the agent sees (:meth:`Task.get_observation`), the reward, the termination, the
ground truth for ``info`` and the episode's metrics. :class:`TaskEnv` turns any task into
a ``gymnasium.Env`` without adding behaviour, so benchmarks, agents and tests all drive
the same code. Ground truth only ever leaves through ``info``.
"""

from __future__ import annotations

import abc
from typing import Any, Mapping

import gymnasium as gym
import numpy as np


class Task(abc.ABC):
    """One kind of episode over the simulator. Subclasses fill in the hooks."""

    observation_space: gym.spaces.Space
    action_space: gym.spaces.Space

    @abc.abstractmethod
    def initialize_episode(self, rng: np.random.Generator, options: Mapping[str, Any], seeded: bool) -> None:
        """Put the world in the episode's start state; ``seeded`` is True when the env was reseeded."""

    @abc.abstractmethod
    def before_step(self, action: Any) -> None:
        """Apply ``action`` (validated by the task) and advance the world by one control step."""

    def after_step(self) -> None:
        """Bookkeeping after the world moved (optional)."""

    @abc.abstractmethod
    def get_observation(self) -> dict[str, np.ndarray]:
        """What the agent's sensors give now (elements of ``observation_space``)."""

    @abc.abstractmethod
    def get_reward(self) -> float:
        """Reward of the last step."""

    @abc.abstractmethod
    def get_termination(self) -> tuple[bool, bool]:
        """(terminated: the task's goal state was reached, truncated: the time limit)."""

    @abc.abstractmethod
    def get_info(self) -> dict[str, Any]:
        """Ground truth of this instant (for scoring and debugging, never for the agent's policy)."""

    @abc.abstractmethod
    def get_metrics(self) -> dict[str, float]:
        """The episode's metrics so far (reported in ``info["metrics"]`` when it ends)."""

    def render(self) -> np.ndarray | None:
        """An RGB image of the episode (optional)."""
        return None

    def close(self) -> None:
        """Release resources (renderers)."""


class TaskEnv(gym.Env):
    """A thin gymnasium adapter over one :class:`Task`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: Task, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            from tasks.errors import TaskError

            raise TaskError(f"unsupported render mode; choose from {self.metadata['render_modes']}",
                            field="render_mode", value=render_mode)
        self.task = task
        self.render_mode = render_mode
        self.observation_space = task.observation_space
        self.action_space = task.action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.task.initialize_episode(self.np_random, dict(options or {}), seeded=seed is not None)
        return self.task.get_observation(), self.task.get_info()

    def step(self, action):
        self.task.before_step(action)
        self.task.after_step()
        obs = self.task.get_observation()
        reward = float(self.task.get_reward())
        terminated, truncated = self.task.get_termination()
        info = self.task.get_info()
        if terminated or truncated:
            info["metrics"] = self.task.get_metrics()
        return obs, reward, bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode == "rgb_array":
            return self.task.render()
        return None

    def close(self) -> None:
        self.task.close()
        super().close()
