"""The oracle boundary as a wrapper: an agent gets its observations and the teacher's words only.

``env.step`` returns ground truth and the env's verdicts in ``info`` (pose, distances,
``success``, ``outcome``), as gymnasium envs do, for scorers. An agent must never act on
them. :class:`AgentInfo` wraps an env so that the ``info`` it returns holds only the keys
an agent may read (:data:`tasks.delivery.AGENT_INFO_KEYS`: the guide's command and words
on a tour); reading any other key raises :class:`OracleError`, so an agent that peeks fails
loudly instead of quietly getting ``None``. The full ``info`` of the last step stays on the
wrapper (:attr:`AgentInfo.truth`) for the scorer that drives the episode.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping

import gymnasium as gym

from tasks.errors import TaskError


class OracleError(TaskError):
    """An agent read a key of ``info`` that holds ground truth or the env's verdict."""


class AgentView(dict):
    """The part of ``info`` an agent may read; any other key raises :class:`OracleError`."""

    def __init__(self, info: dict, allowed: Iterable[str]) -> None:
        self.allowed = tuple(allowed)
        super().__init__({k: v for k, v in info.items() if k in self.allowed})

    def _check(self, key: Any) -> None:
        if key not in self.allowed:
            raise OracleError(f"an agent may read only {', '.join(self.allowed)} of info (ground truth is the "
                              "scorer's)", field="info", value=key)

    def __getitem__(self, key: Any) -> Any:
        self._check(key)
        return super().__getitem__(key)

    def get(self, key: Any, default: Any = None) -> Any:
        self._check(key)
        return super().get(key, default)

    def __contains__(self, key: object) -> bool:
        # an agent asking whether ground truth is there learns nothing: it never is
        return key in self.allowed and super().__contains__(key)


class AgentInfo(gym.Wrapper):
    """``info`` cut down to ``allowed`` keys (the teacher's words) for the agent; the whole of
    the last ``info`` is kept in :attr:`truth` for scoring."""

    def __init__(self, env: gym.Env, allowed: Iterable[str] | None = None) -> None:
        super().__init__(env)
        if allowed is None:
            from tasks.delivery import AGENT_INFO_KEYS

            allowed = AGENT_INFO_KEYS
        self.allowed = tuple(allowed)
        self.truth: dict[str, Any] = {}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.truth = info
        return obs, AgentView(info, self.allowed)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.truth = info
        return obs, reward, terminated, truncated, AgentView(info, self.allowed)


def scorer_info(env, info: Mapping[str, Any]) -> Mapping[str, Any]:
    """The whole ``info`` of the last step, for a scorer driving an episode: the wrapper's copy
    where ``env`` is an :class:`AgentInfo` (which hands the agent only its allowed keys)."""
    truth = getattr(env, "truth", None)
    return truth if isinstance(truth, Mapping) and truth else info
