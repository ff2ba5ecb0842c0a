"""``ratsim list``: the built-in scenarios with their kind, tags, expected run time and description.

The expected time (full run / quick variant, ``-`` where not measured yet) is the measured
wall time per episode on this project's machine class (``RUN_TIMES``: 2 cores, no GPU)
times the scenario's seeds, on the local executor.
"""

from __future__ import annotations

import argparse

from benchmarks.harness import registry
from benchmarks.harness.errors import ScenarioError
from benchmarks.harness.scenario import TAGS


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("list", help="list the benchmark scenarios", description=__doc__)
    parser.add_argument("--tag", help=f"only scenarios of this suite ({', '.join(TAGS)})")
    parser.set_defaults(run=run)
    return parser


#: Measured wall seconds per episode on the project's machine class (2 CPU cores, no GPU,
#: software EGL; one run alone, local executor), from ``results.json``'s ``episodes[].wall_s``
#: of ``ratsim run SCENARIO [--quick]``. A run takes this times its seeds. Add a scenario's
#: figures here when it has been measured; ``-`` is printed until then.
RUN_TIMES: dict[str, dict[str, float]] = {
    "sim-drive-smoke": {"full": 2.7, "quick": 1.5},   # 2026-12-23: 5.5 s for 2 episodes; quick 0.7-2.0 s
    "office-loop": {"full": 198.0, "quick": 50.0},    # full seed 0: 198 s (README); quick: 44.8, 54.9 s
    "object-recognition": {"quick": 114.0},           # quick: 113.9 s (seed 1)
    # 2026-12-23, from runs on a shared machine scaled to one run alone (so rounded up):
    # office-rooms 40-80 s full and 15-35 s quick per seed; office-delivery's quick seed about
    # 2 min alone (the CI test's figure), a 200-delivery seed about 30 min alone (60 min each
    # with four runs sharing the 2 cores); the generated floors' tours are shorter
    "office-rooms": {"full": 80.0, "quick": 35.0},
    # (2026-12-24: the door tour, about a third longer than the nearest-first one: quick seeds
    # 451 s and 413 s with three other jobs on the 2 cores, so about 200 s alone)
    "office-delivery": {"full": 1800.0, "quick": 200.0},
    "office-delivery-paper": {"full": 1800.0, "quick": 150.0},
    "office-delivery-random": {"full": 900.0, "quick": 120.0},
    # office-loop-random's quick variant now drives 1000 s (one tour): about 100 s alone
    "office-loop-random": {"quick": 100.0},
    # suburb-loop: 90 s full, 42 s quick per seed; suburb-random quick about 67 s (shared machine)
    "suburb-loop": {"full": 90.0, "quick": 42.0},
    "suburb-random": {"quick": 67.0},
    "suburb-full": {"full": 1400.0},                  # 2026-12-23: 1,361 s with four other jobs on the 2 cores (59 km)
    # office-delivery-days quick: 511 s for seed 0 at load 14 (two days on office_small), about 150 s alone
    "office-delivery-days": {"quick": 150.0},
    # office-object-search: about 31 min per full seed (six configurations) and 4-9 min quick at load ~20
    "office-object-search": {"full": 1200.0, "quick": 240.0},
    # 2026-12-25, three to six jobs on the 2 cores: office-multiroom-search 220-410 s a full seed
    # (29-30 nodes, the planner's drives and the laser track, sixteenth session), 147 s a quick one
    # (12 nodes, before them); office-fetch quick 84-284 s a seed at 353a6b7, 71-338 s at b05254b
    "office-multiroom-search": {"full": 300.0, "quick": 90.0},
    "office-fetch": {"quick": 150.0},
}


def format_duration(seconds: float | None) -> str:
    """``45 s``, ``3.3 min``, ``2.1 h``; ``-`` for unknown."""
    if seconds is None:
        return "-"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def expected_time(scenario, per_episode: dict[str, float], quick: bool) -> float | None:
    """Wall seconds of a whole run (every seed, one after another), or None if not measured."""
    variant = "quick" if quick else "full"
    if variant not in per_episode:
        return None
    seeds = scenario.variant(True).seeds if quick else scenario.seeds
    return per_episode[variant] * len(seeds)


def run(args: argparse.Namespace) -> int:
    if args.tag is not None and args.tag not in TAGS:
        raise ScenarioError(f"unknown tag; choose from {', '.join(TAGS)}", field="--tag", value=args.tag)
    times = RUN_TIMES
    rows, broken = [], []
    for name in registry.scenario_names():
        try:
            scenario = registry.load(name)
        except ScenarioError as exc:
            broken.append(f"{name}: invalid: {exc}")
            continue
        if args.tag is None or args.tag in scenario.tags:
            quick = " (+quick)" if scenario.has_quick else ""
            measured = times.get(name, {})
            full_s = expected_time(scenario, measured, quick=False)
            quick_s = expected_time(scenario, measured, quick=True) if scenario.has_quick else None
            rows.append((name, scenario.kind, ",".join(scenario.tags) + quick,
                         f"{format_duration(full_s)} / {format_duration(quick_s)}", scenario.description))
    header = ("SCENARIO", "KIND", "TAGS", "TIME full/quick", "DESCRIPTION")
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(4)]
    for row in [header] + rows:
        print("  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row[:4])) + "  " + row[4])
    print("TIME: expected wall time of the whole run on 2 cores without a GPU, seeds one after another "
          "(- : not measured yet)")
    for line in broken:
        print(line)
    return 1 if broken else 0
