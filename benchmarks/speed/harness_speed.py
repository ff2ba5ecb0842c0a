"""Harness speed: the speed-up of 2 process workers over 1, and the harness's own overhead per episode.

Runs the same real episodes in-process, in a pool of 1 worker and in a pool of 2, and prints
wall times. The default episode is a realistic one: the office-loop quick variant (record a
tour of office_small with the forward camera and laser, then map it with RatSLAM), cut to
``--duration`` simulated seconds. ``--spawn`` also times the 2-worker pool with spawned workers
(the executor before it used a fork server), in the same run, so the two compare on one load.
Overhead per episode is the in-process run's wall time minus the episodes' own compute time,
divided by the number of episodes (result collection, atomic writes, aggregation); the report
is timed apart.

    python -m benchmarks.speed.harness_speed [--scenario office-loop] [--episodes 4] [--duration 120] [--spawn]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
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
    parser.add_argument("--scenario", default="office-loop", help="its quick variant is run (default: office-loop)")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds per episode")
    parser.add_argument("--spawn", action="store_true", help="also time 2 spawned workers (the executor before the fork server)")
    args = parser.parse_args(argv)
    scenario = registry.load(args.scenario, quick=True)
    scenario = dataclasses.replace(scenario, duration_s=args.duration)
    seeds = list(range(args.episodes))
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="ratsim-harness-speed-") as tmp:
        tmp = Path(tmp)
        local_wall, local_work = timed_run(scenario, tmp / "local", seeds, LocalExecutor())
        start = time.perf_counter()
        results = json.loads((tmp / "local" / "results.json").read_text())
        _, plots = write_report(results, tmp / "local", scenario)
        report_s = time.perf_counter() - start
        one_wall, _ = timed_run(scenario, tmp / "p1", seeds, ProcessExecutor(1))
        two_wall, _ = timed_run(scenario, tmp / "p2", seeds, ProcessExecutor(2))
        spawn_wall = timed_run(scenario, tmp / "s2", seeds, ProcessExecutor(2, "spawn"))[0] if args.spawn else None
    n = len(seeds)
    print(f"scenario {scenario.name} quick ({scenario.kind}), {n} episodes of {args.duration:g} simulated s; "
          f"{os.cpu_count()} cores, load {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    print(f"  in-process:       {local_wall:7.2f} s  (episodes' own compute {local_work:.2f} s)")
    print(f"  process pool x1:  {one_wall:7.2f} s")
    print(f"  process pool x2:  {two_wall:7.2f} s")
    if spawn_wall is not None:
        print(f"  spawned pool x2:  {spawn_wall:7.2f} s  (fork server x2 is {spawn_wall / two_wall:.2f}x faster)")
    print(f"  speed-up 2 workers over 1: {one_wall / two_wall:.2f}x  (over in-process: {local_wall / two_wall:.2f}x)")
    print(f"  harness overhead per episode (in-process): {1000 * (local_wall - local_work) / n:.1f} ms")
    print(f"  pool start-up + transfer per episode (x1 pool vs in-process): {1000 * (one_wall - local_wall) / n:.1f} ms")
    print(f"  report.md + {len(plots)} plots: {report_s:.2f} s")


if __name__ == "__main__":
    main()
