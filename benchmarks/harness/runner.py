"""Run a scenario's episodes, keep each one's result, aggregate, and write ``results.json``.

Layout of an output folder::

    DIR/results.json                       the scenario as run, versions, episodes, aggregate
    DIR/report.md, DIR/plots/*.png         written by :mod:`benchmarks.harness.report`
    DIR/episodes/seed-0003/episode.json    one finished episode (written last, atomically)
    DIR/episodes/seed-0003/...             its artifacts (trajectory, experience map, ...)
    DIR/.work/ratsim-<pid>-...             scratch folders of running episodes (local and process
                                           executors), removed when they end; a killed run's are
                                           swept by the next run into DIR

A DIR holds one scenario's run: a different scenario (or variant) there is refused unless
``overwrite=True``, which removes the old run's outputs first.

An episode counts as finished only when its ``episode.json`` exists and was produced by
the same scenario (same digest), so a run killed half-way and started again with the same
DIR runs only the missing episodes and writes the same ``results.json``.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import platform
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from benchmarks.harness.errors import UsageError
from benchmarks.harness.executors import EpisodeOutcome, EpisodeTask, LocalExecutor, sweep_scratch
from benchmarks.harness.fileio import episode_dir, write_bytes_atomic, write_json_atomic
from benchmarks.harness.scenario import Scenario, Threshold

RESULTS_FORMAT = "ratsim-results/1"
EPISODE_FORMAT = "ratsim-episode/1"
_PACKAGES = ("ratsim", "mujoco", "numpy", "scipy", "opencv-python-headless", "gymnasium", "trimesh", "matplotlib")


@dataclass
class RunOutcome:
    """Where a run's outputs went and whether every threshold passed."""

    results: dict[str, Any]
    results_path: Path
    report_path: Path | None
    plots: list[Path] = field(default_factory=list)
    ran: list[int] = field(default_factory=list)
    reused: list[int] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return bool(self.results["aggregate"]["passed"])

    @property
    def failures(self) -> list[dict[str, Any]]:
        return [t for t in self.results["aggregate"]["thresholds"] if not t["passed"]]


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    seeds: Iterable[int] | None = None,
    executor: Any = None,
    progress: bool = True,
    report: bool = True,
    overwrite: bool = False,
) -> RunOutcome:
    """Run every missing episode of ``scenario`` for ``seeds`` (default: the scenario's), then aggregate.

    ``overwrite`` lets a different scenario replace the run already in ``out_dir``.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError("is not a folder", field="--out", value=str(out_dir))
    seeds = list(scenario.seeds if seeds is None else seeds)
    if not seeds:
        raise UsageError("no seeds to run", field="--seeds", value=seeds)
    if len(set(seeds)) != len(seeds) or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
        raise UsageError("seeds must be distinct non-negative integers", field="--seed", value=seeds)
    _claim(out_dir, scenario, overwrite)
    out_dir.mkdir(parents=True, exist_ok=True)
    executor = executor or LocalExecutor()
    scratch = None if getattr(executor, "name", "") == "ray" else out_dir / WORK_DIR
    if scratch is not None:
        sweep_scratch(scratch)
    digest = scenario.digest()
    records = {seed: _finished_record(out_dir, seed, digest, scenario.metric_names) for seed in seeds}
    pending = [seed for seed in seeds if records[seed] is None]
    reused = [seed for seed in seeds if records[seed] is not None]

    bars = _Bars(len(seeds), len(reused), scenario.name, enabled=progress, unit=_progress_unit(scenario))
    try:
        tasks = [EpisodeTask(scenario, seed, None if scratch is None else str(scratch)) for seed in pending]
        for outcome in executor.run(tasks, bars.frames if progress else None):
            records[outcome.seed] = _store_episode(out_dir, outcome, scenario, digest)
            bars.episode_done(outcome.seed)
    except BaseException:
        executor.close()  # interrupted: stop the running episodes, so their scratch goes before ours
        raise
    finally:
        bars.close()
        if scratch is not None:
            try:
                scratch.rmdir()  # only when empty: nothing else is running there
            except OSError:
                pass

    results = build_results(scenario, [records[seed] for seed in seeds])
    results_path = write_json_atomic(out_dir / "results.json", results)
    report_path, plots = None, []
    if report:
        from benchmarks.harness.report import write_report

        report_path, plots = write_report(results, out_dir, scenario)
    return RunOutcome(results, results_path, report_path, plots, ran=pending, reused=reused)


WORK_DIR = ".work"
RUN_OUTPUTS = ("results.json", "report.md", "plots", "episodes", WORK_DIR)  # what overwrite removes


def _claim(out_dir: Path, scenario: Scenario, overwrite: bool) -> None:
    """Refuse to mix two scenarios' runs in one folder; with ``overwrite`` clear the old one."""
    path = out_dir / "results.json"
    try:
        held = json.loads(path.read_text(encoding="utf-8"))["scenario"]
        name, quick = held["name"], bool(held.get("quick_variant", False))
    except (OSError, ValueError, KeyError, TypeError):
        return  # no finished run here (or not a readable one): episodes are checked one by one
    if name == scenario.name and quick == scenario.is_quick:
        return
    if not overwrite:
        variant = lambda q: " (quick)" if q else ""  # noqa: E731
        raise UsageError(f"holds a run of {name}{variant(quick)}, not {scenario.name}{variant(scenario.is_quick)}: "
                         f"choose another --out, or pass --overwrite to replace it", field="--out", value=str(out_dir))
    for entry in RUN_OUTPUTS:
        target = out_dir / entry
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()


def _finished_record(out_dir: Path, seed: int, digest: str, metrics: tuple[str, ...] = ()) -> dict[str, Any] | None:
    """The stored record of a finished episode of this scenario (reporting ``metrics``), or None."""
    path = episode_dir(out_dir, seed) / "episode.json"
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(record, dict) or record.get("format") != EPISODE_FORMAT or record.get("digest") != digest:
        return None
    if record.get("seed") != seed or not isinstance(record.get("metrics"), dict):
        return None
    if any(name not in record["metrics"] for name in metrics):
        return None
    return record


def _store_episode(out_dir: Path, outcome: EpisodeOutcome, scenario: Scenario, digest: str) -> dict[str, Any]:
    """Write an episode's artifacts, then its record (last, atomically: the 'finished' mark)."""
    folder = episode_dir(out_dir, outcome.seed)
    if folder.exists():
        shutil.rmtree(folder)  # a stale or half-written episode of an earlier run
    for relative, data in outcome.files.items():
        write_bytes_atomic(folder / relative, data)
    record = {
        "format": EPISODE_FORMAT,
        "seed": outcome.seed,
        "digest": digest,
        "metrics": outcome.metrics,
        "wall_s": round(outcome.wall_s, 4),
        "files": sorted(outcome.files),
    }
    write_json_atomic(folder / "episode.json", record)
    return record


def _episode_threshold(threshold: Threshold, metrics: dict[str, float]) -> dict[str, Any]:
    return {
        "label": threshold.label,
        "value": metrics[threshold.metric],
        "bound": threshold.bound(metrics),
        "passed": threshold.holds(metrics),
    }


def aggregate_metrics(scenario: Scenario, records: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Mean, std (population), min and max of each declared metric over the episodes."""
    out = {}
    for name in scenario.metric_names:
        values = np.array([float(r["metrics"][name]) for r in records], dtype=float)
        out[name] = {
            "mean": float(values.mean()),
            "std": float(values.std()),
            "min": float(values.min()),
            "max": float(values.max()),
            "n": int(values.size),
        }
    return out


def evaluate_thresholds(scenario: Scenario, records: list[dict[str, Any]], means: dict[str, float]) -> list[dict[str, Any]]:
    """Each threshold's verdict: ``every`` episode must pass it, or the ``mean``s must."""
    verdicts = []
    for threshold in scenario.thresholds:
        entry: dict[str, Any] = {"label": threshold.label, **threshold.to_dict()}
        if threshold.over == "mean":
            entry.update(value=means[threshold.metric], bound=threshold.bound(means), passed=threshold.holds(means), failed_seeds=[])
        else:
            per = [(r["seed"], float(r["metrics"][threshold.metric]), threshold.bound(r["metrics"]), threshold.holds(r["metrics"])) for r in records]
            failed = [p for p in per if not p[3]]
            worst = min(per, key=lambda p: _margin(threshold.op, p[1], p[2]))
            entry.update(
                value=worst[1], bound=worst[2], worst_seed=worst[0], passed=not failed,
                failed_seeds=[p[0] for p in failed],
            )
        verdicts.append(entry)
    return verdicts


def _margin(op: str, value: float, bound: float) -> float:
    """How comfortably ``value op bound`` holds (negative: violated)."""
    if op in ("<=", "<"):
        return bound - value
    if op in (">=", ">"):
        return value - bound
    return -abs(value - bound)


def build_results(scenario: Scenario, records: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``results.json`` document for these episode records (deterministic: no clocks)."""
    stats = aggregate_metrics(scenario, records)
    means = {name: s["mean"] for name, s in stats.items()}
    thresholds = evaluate_thresholds(scenario, records, means)
    every = [t for t in scenario.thresholds if t.over == "every"]
    return {
        "format": RESULTS_FORMAT,
        "scenario": scenario.to_dict(),
        "seeds": [r["seed"] for r in records],
        "versions": software_versions(),
        "episodes": [
            {**{key: r[key] for key in ("seed", "metrics", "wall_s", "files")},
             "thresholds": [_episode_threshold(t, r["metrics"]) for t in every]}
            for r in records
        ],
        "aggregate": {
            "metrics": stats,
            "thresholds": thresholds,
            "passed": all(t["passed"] for t in thresholds),
        },
    }


def software_versions() -> dict[str, str]:
    """Versions of Python and of the packages that determine the results."""
    versions = {"python": platform.python_version()}
    for package in _PACKAGES:
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def _progress_unit(scenario: Scenario) -> str:
    """What the scenario's kind counts in its progress (frames, deliveries, days)."""
    from benchmarks.harness import registry

    known = registry.kinds().get(scenario.kind)
    return "frames" if known is None else known.progress_unit


class _Bars:
    """tqdm progress: one bar over episodes, one bar per running episode over what its kind
    counts (``unit``: frames, deliveries, days)."""

    def __init__(self, total: int, initial: int, name: str, enabled: bool, unit: str = "frames") -> None:
        self.enabled = enabled
        self.unit = unit
        self.frame_bars: dict[int, Any] = {}
        self.episodes = None
        if enabled:
            from tqdm import tqdm

            self._tqdm = tqdm
            self.episodes = tqdm(total=total, initial=initial, desc=f"{name} episodes", unit="ep", position=0, file=sys.stderr, dynamic_ncols=True)

    def frames(self, seed: int, done: int, total: int) -> None:
        if not self.enabled:
            return
        bar = self.frame_bars.get(seed)
        if bar is None:
            bar = self._tqdm(total=total, desc=f"  seed {seed} {self.unit}", unit=self.unit[:3], position=1 + len(self.frame_bars), leave=False, file=sys.stderr, dynamic_ncols=True)
            self.frame_bars[seed] = bar
        if total and bar.total != total:
            bar.total = total
        bar.update(max(0, (min(done, total) if total else done) - bar.n))  # tqdm throttles redraws

    def episode_done(self, seed: int) -> None:
        if not self.enabled:
            return
        bar = self.frame_bars.pop(seed, None)
        if bar is not None:
            bar.close()
        self.episodes.update(1)

    def close(self) -> None:
        if not self.enabled:
            return
        for bar in self.frame_bars.values():
            bar.close()
        self.episodes.close()


def failing_lines(results: dict[str, Any]) -> list[str]:
    """One line per failed threshold, e.g. ``ate_rmse_m <= 0.3 x odom_ate_rmse_m: 1.2 vs 0.9 (seeds 0, 2)``."""
    lines = []
    for t in results["aggregate"]["thresholds"]:
        if t["passed"]:
            continue
        seeds = t.get("failed_seeds") or []
        where = f" (seeds {', '.join(map(str, seeds))})" if seeds else ""
        lines.append(f"FAIL {t['label']}: {_num(t['value'])} vs {_num(t['bound'])}{where}")
    return lines


def _num(x: float) -> str:
    return f"{x:.4g}" if isinstance(x, float) and math.isfinite(x) else str(x)


__all__ = ["RunOutcome", "run_scenario", "build_results", "failing_lines"]
