"""Soak: hours of simulated delivery in one process, memory sampled; growth that is not the map's is a bug.

    python -m benchmarks.speed.soak --out DIR [--hours 1.0] [--world office_small] [--seed 0]
        [--tracemalloc] [--json FILE]

One working day of office-delivery-days (its parameters, ``day_hours`` = ``--hours``: random
deliveries with docking, doors, walkers, the lighting cycle; the robot's state saved after every
delivery, as the days run) runs in this one process. After each delivery the process's resident
memory (RSS), the map's size (experiences, templates) and, with ``--tracemalloc``, the Python
heap are read. The map's own memory is what it saves: the state folder's bytes at the end,
per experience. Printed per tenth of the deliveries: simulated hours, experiences, templates,
RSS; then the RSS growth per simulated hour, the map's share of it (experiences times the
saved state's bytes per experience: the robot's whole saved memory, map, templates and
laser track, over its experiences) and what is left (``other_mb_per_hour``: growth the map
does not explain, a bug to find where it is not near zero; the saved state is compressed, so
the map's in-memory share is if anything larger). Day 0 starts with the guided tour, so the
first record comes after it. With
``--tracemalloc`` the ten allocation sites that grew most between the first and the last
delivery are printed (file, line, MB). A benchmark, not a test: it prints its figures.
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import write_json_atomic


def folder_bytes(path: Path) -> int:
    """Bytes of the regular files under ``path``."""
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


def growth_figures(records: list[dict[str, Any]], map_kb_per_experience: float | None = None) -> dict[str, float]:
    """RSS growth per simulated hour and, given the map's memory per experience (the saved
    state's bytes over its experiences), the growth that is not the map's: the slope of
    ``RSS - experiences * map_kb_per_experience`` against simulated hours."""
    hours = np.asarray([r["world_t"] for r in records], float) / 3600.0
    rss = np.asarray([r["rss_mb"] for r in records], float)
    exps = np.asarray([r["experiences"] for r in records], float)
    out: dict[str, float] = {"deliveries": float(len(records)), "hours": float(hours[-1] - hours[0]) if len(hours) else 0.0}
    if len(records) < 4 or hours[-1] <= hours[0]:
        return out
    out["rss_first_mb"], out["rss_last_mb"] = float(rss[0]), float(rss[-1])
    out["rss_mb_per_hour"] = float(np.polyfit(hours, rss, 1)[0])
    out["experiences_per_hour"] = float(np.polyfit(hours, exps, 1)[0])
    if map_kb_per_experience is not None:
        out["map_mb_per_hour"] = float(np.polyfit(hours, exps * map_kb_per_experience / 1e3, 1)[0])
        out["other_mb_per_hour"] = float(np.polyfit(hours, rss - exps * map_kb_per_experience / 1e3, 1)[0])
    return out


def run(args: argparse.Namespace) -> int:
    from benchmarks.harness.scenario import load_scenario
    from benchmarks.kinds.delivery_days import DAYS_PARAMS, STATE_DIR, run_day

    if not args.hours > 0:
        raise UsageError(f"--hours must be positive, got {args.hours}")
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        raise UsageError(f"--out {out} is not empty (a soak starts from nothing)")
    scenario = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "office-delivery-days.json")
    params = {**DAYS_PARAMS, **scenario.params, "day_hours": float(args.hours)}
    if args.world == "office_small":
        params.update(load_scenario_quick_places(scenario))
    spec = {"seed": int(args.seed), "day": 0, "params": params, "world": args.world, "run_dir": str(out),
            "quick": False, "first_label": 0}
    heap: list = []   # the Python heap after the first delivery (the tour's map is made by then)

    def snapshot_first(record: dict) -> None:
        if not heap:
            heap.append(tracemalloc.take_snapshot())

    if args.tracemalloc:
        tracemalloc.start(10)
    t0 = time.perf_counter()
    day = run_day(spec, snapshot_first if args.tracemalloc else None)
    wall = time.perf_counter() - t0
    records = day["deliveries"]
    state_bytes = folder_bytes(out / STATE_DIR)
    kb_per_experience = state_bytes / 1e3 / max(1, records[-1]["experiences"]) if records else None
    figures = growth_figures(records, kb_per_experience)
    figures["wall_s"] = wall
    figures["state_mb"] = state_bytes / 1e6
    if kb_per_experience is not None:
        figures["state_kb_per_experience"] = kb_per_experience
    tenth = max(1, len(records) // 10)
    print(f"soak: {args.world}, seed {args.seed}, {figures['hours']:.2f} simulated h, {len(records)} deliveries, "
          f"{wall:.0f} s wall ({3600.0 * figures['hours'] / max(wall, 1e-9):.1f}x real time)")
    print(f"{'hours':>6} {'deliveries':>10} {'experiences':>11} {'templates':>9} {'RSS MB':>8}")
    for k in range(0, len(records), tenth):
        r = records[k]
        print(f"{r['world_t'] / 3600.0:6.2f} {k + 1:10d} {r['experiences']:11d} {r['templates']:9d} {r['rss_mb']:8.1f}")
    for key in ("rss_mb_per_hour", "experiences_per_hour", "map_mb_per_hour", "other_mb_per_hour", "state_mb",
                "state_kb_per_experience"):
        if key in figures:
            print(f"{key:>26}: {figures[key]:.3f}")
    if args.tracemalloc and heap:
        top = tracemalloc.take_snapshot().compare_to(heap[0], "lineno")[:10]
        print("Python heap growth, first to last delivery (top 10 sites):")
        for stat in top:
            frame = stat.traceback[0]
            print(f"  {stat.size_diff / 1e6:8.2f} MB  {frame.filename}:{frame.lineno}")
        figures["python_heap_growth_mb"] = sum(s.size_diff for s in top) / 1e6
    if args.json:
        write_json_atomic(Path(args.json), figures)
    return 0


def load_scenario_quick_places(scenario) -> dict[str, Any]:
    """The quick variant's places and charger (office_small's), where the soak runs on that floor."""
    quick = scenario.variant(True)
    return {k: quick.params[k] for k in ("places", "charger") if k in quick.params}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="an empty folder for the day's records and saved state")
    parser.add_argument("--hours", type=float, default=1.0, help="simulated hours of delivery")
    parser.add_argument("--world", default="office_small", help="a built-in floor")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tracemalloc", action="store_true", help="also trace the Python heap (slower)")
    parser.add_argument("--json", default=None, help="write the figures here")
    args = parser.parse_args(argv)
    try:
        return run(args)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
