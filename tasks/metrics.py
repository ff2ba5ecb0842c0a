"""Navigation metrics with the embodied-AI benchmarks' definitions (Habitat).

* success S_i: the episode ended with the robot stopped within the success radius of the goal.
* SPL = (1/N) sum_i S_i * l_i / max(p_i, l_i), with l_i the shortest-path (geodesic)
  length from start to goal and p_i the length of the path the robot travelled.
* SoftSPL = (1/N) sum_i max(0, 1 - d_T,i / l_i) * l_i / max(l_i, p_i), with d_T,i the
  geodesic distance left at the end: partial credit for getting closer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from tasks.errors import TaskError


@dataclass(frozen=True)
class EpisodeOutcome:
    """What scoring needs of one episode (all in metres)."""

    success: bool
    shortest_path_m: float   # l: geodesic length start -> goal
    path_length_m: float     # p: length actually driven
    final_distance_m: float  # d_T: geodesic distance left at the end

    def __post_init__(self) -> None:
        for name in ("shortest_path_m", "path_length_m", "final_distance_m"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise TaskError("must be a finite number >= 0", field=name, value=v)


def spl_terms(success, shortest, path) -> np.ndarray:
    """Per-episode S_i * l_i / max(p_i, l_i), vectorised; an episode with l_i = 0 counts S_i."""
    s = np.asarray(success, float)
    l = np.asarray(shortest, float)
    p = np.asarray(path, float)
    denom = np.maximum(p, l)
    ratio = np.divide(l, denom, out=np.ones_like(l), where=denom > 0)
    return s * ratio


def soft_spl_terms(shortest, path, final_distance) -> np.ndarray:
    """Per-episode max(0, 1 - d_T/l) * l / max(l, p), vectorised (l = 0 counts as 1 when d_T = 0)."""
    l = np.asarray(shortest, float)
    p = np.asarray(path, float)
    d = np.asarray(final_distance, float)
    progress = np.where(l > 0, np.clip(1.0 - np.divide(d, l, out=np.zeros_like(d), where=l > 0), 0.0, None),
                        (d <= 0).astype(float))
    denom = np.maximum(p, l)
    ratio = np.divide(l, denom, out=np.ones_like(l), where=denom > 0)
    return progress * ratio


def spl(outcomes: Iterable[EpisodeOutcome]) -> float:
    """Success weighted by (normalised inverse) path length, averaged over episodes."""
    o = list(outcomes)
    if not o:
        raise TaskError("no episodes to score", field="outcomes", value=0)
    return float(np.mean(spl_terms([e.success for e in o], [e.shortest_path_m for e in o], [e.path_length_m for e in o])))


def soft_spl(outcomes: Iterable[EpisodeOutcome]) -> float:
    o = list(outcomes)
    if not o:
        raise TaskError("no episodes to score", field="outcomes", value=0)
    return float(np.mean(soft_spl_terms([e.shortest_path_m for e in o], [e.path_length_m for e in o],
                                        [e.final_distance_m for e in o])))


def success_rate(outcomes: Iterable[EpisodeOutcome]) -> float:
    o = list(outcomes)
    if not o:
        raise TaskError("no episodes to score", field="outcomes", value=0)
    return float(np.mean([e.success for e in o]))


def episode_metrics(outcome: EpisodeOutcome) -> dict[str, float]:
    """One episode's success, SPL and SoftSPL terms (the means over episodes give the benchmark's)."""
    return {
        "success": float(outcome.success),
        "spl": float(spl_terms([outcome.success], [outcome.shortest_path_m], [outcome.path_length_m])[0]),
        "soft_spl": float(soft_spl_terms([outcome.shortest_path_m], [outcome.path_length_m],
                                         [outcome.final_distance_m])[0]),
        "shortest_path_m": outcome.shortest_path_m,
        "path_length_m": outcome.path_length_m,
        "final_distance_m": outcome.final_distance_m,
    }


def summarize(per_episode: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Means of success / spl / soft_spl over episodes given as :func:`episode_metrics` dicts."""
    rows = list(per_episode)
    if not rows:
        raise TaskError("no episodes to score", field="episodes", value=0)
    return {
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "spl": float(np.mean([r["spl"] for r in rows])),
        "soft_spl": float(np.mean([r["soft_spl"] for r in rows])),
        "episodes": len(rows),
    }
