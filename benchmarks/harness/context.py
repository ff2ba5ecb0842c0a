"""What the harness hands an episode kind: the scenario as run, its seed, folders, params, progress."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from benchmarks.harness.scenario import Scenario


@dataclass(frozen=True)
class EpisodeContext:
    """Everything one episode gets: the scenario as run, its seed, folders, params, progress."""

    scenario: Scenario
    seed: int
    out_dir: Path  # artifacts kept in the run's episode folder
    work_dir: Path  # scratch, deleted after the episode
    params: dict[str, Any]
    progress: Callable[[int, int], None] | None = None  # (frames done, frames total)
    #: kept across invocations until the episode completes (then deleted): a kind that saves its
    #: progress here (creating the folder when it first writes, so other kinds leave nothing
    #: behind) resumes an episode whose run was killed when the run is started again; None where
    #: there is no run folder to keep it in (ray workers)
    resume_dir: Path | None = None

    def report(self, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress(done, total)
