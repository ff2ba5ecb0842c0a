"""Harness speed: the speed-up of 2 process workers over 1, and the harness's own overhead per episode.

Runs the same real episodes (``sim_drive`` in MuJoCo by default) in-process, in a pool of
1 spawned worker and in a pool of 2, and prints wall times. Overhead per episode is the
in-process run's wall time minus the episodes' own compute time, divided by the number of
episodes (result collection, atomic writes, aggregation); the report is timed apart.

    python -m benchmarks.speed.harness_speed [--scenario sim-drive-smoke] [--episodes 4] [--duration 60]
"""

from __future__ import annotations

import argparse
import json
import dataclasses
import tempfile
import time
from pathlib import Path

from benchmarks.harness import registry
from benchmarks.harness.executors import LocalExecutor, ProcessExecutor
from benchmarks.harness.report import write_report
from benchmarks.harness.runner import run_scenario


def timed_run(scenario, out: Path, seeds: list[int], executor) -> tuple[float, float]:
    """(wall time of the run, summed episode compute time)."""
    start = time.perf_counter()
    try:
        outcome = run_scenario(scenario, out, seeds=seeds, executor=executor, progress=False, report=False)
    finally:
        executor.close()
    wall = time.perf_counter() - start
    return wall, sum(e["wall_s"] for e in outcome.results["episodes"])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="sim-drive-smoke")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per episode")
    args = parser.parse_args(argv)
    scenario = dataclasses.replace(registry.load(args.scenario), duration_s=args.duration)
    seeds = list(range(args.episodes))
    with tempfile.TemporaryDirectory(prefix="ratsim-harness-speed-") as tmp:
        tmp = Path(tmp)
        local_wall, local_work = timed_run(scenario, tmp / "local", seeds, LocalExecutor())
        start = time.perf_counter()
        results = json.loads((tmp / "local" / "results.json").read_text())
        _, plots = write_report(results, tmp / "local", scenario)
        report_s = time.perf_counter() - start
        one_wall, _ = timed_run(scenario, tmp / "p1", seeds, ProcessExecutor(1))
        two_wall, _ = timed_run(scenario, tmp / "p2", seeds, ProcessExecutor(2))
    n = len(seeds)
    print(f"scenario {scenario.name} ({scenario.kind}), {n} episodes of {args.duration:g} simulated s")
    print(f"  in-process:       {local_wall:7.2f} s  (episodes' own compute {local_work:.2f} s)")
    print(f"  process pool x1:  {one_wall:7.2f} s")
    print(f"  process pool x2:  {two_wall:7.2f} s")
    print(f"  speed-up 2 workers over 1: {one_wall / two_wall:.2f}x  (over in-process: {local_wall / two_wall:.2f}x)")
    print(f"  harness overhead per episode (in-process): {1000 * (local_wall - local_work) / n:.1f} ms")
    print(f"  pool start-up + transfer per episode (x1 pool vs in-process): {1000 * (one_wall - local_wall) / n:.1f} ms")
    print(f"  report.md + {len(plots)} plots: {report_s:.2f} s")


if __name__ == "__main__":
    main()
