"""``ratsim run SCENARIO --out DIR``: run a benchmark scenario and score it against ground truth.

Exit code 0 when every threshold passes, 1 otherwise (the failing ones are printed).
``--all-seeds`` runs a sweep instead: every built-in scenario (or SCENARIO, or those with
``--tag``) over its own seeds, each into ``DIR/<scenario>/``, indexed by ``DIR/sweep.json``.
"""

from __future__ import annotations

import argparse
import time

from benchmarks.harness import registry
from benchmarks.harness.errors import UsageError
from benchmarks.harness.executors import EXECUTORS, make_executor
from benchmarks.harness.runner import failing_lines, run_scenario


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "run", help="run a benchmark scenario", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("scenario", metavar="SCENARIO", nargs="?",
                        help="a name from `ratsim list`, or a path to a scenario .json (optional with --all-seeds)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (an existing run there is resumed)")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", metavar="N", help="run seeds 0..N-1 instead of the scenario's seeds")
    seeds.add_argument("--seed", metavar="S", action="append", help="run this seed (repeatable)")
    seeds.add_argument("--all-seeds", action="store_true",
                       help="a sweep: every built-in scenario (or SCENARIO, or --tag's) over its own seeds into DIR/<scenario>/")
    parser.add_argument("--tag", metavar="TAG", help="with --all-seeds: only the scenarios carrying this tag")
    parser.add_argument("--quick", action="store_true", help="the scenario's quick variant (what CI runs)")
    parser.add_argument("--executor", default="local", metavar="|".join(EXECUTORS), help="where episodes run (default: local)")
    parser.add_argument("--workers", metavar="K", help="episodes in parallel (process and ray; default: CPU count)")
    parser.add_argument("--overwrite", action="store_true", help="replace a run of another scenario already in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(run=run)
    return parser


def _int(option: str, text: str, minimum: int) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise UsageError("must be an integer", field=option, value=text) from None
    if value < minimum:
        raise UsageError(f"must be at least {minimum}", field=option, value=value)
    return value


def parse_seeds(args: argparse.Namespace) -> list[int] | None:
    """The seeds asked for on the command line, or None for the scenario's own."""
    if args.seeds is not None:
        return list(range(_int("--seeds", args.seeds, 1)))
    if args.seed:
        seeds = [_int("--seed", s, 0) for s in args.seed]
        if len(set(seeds)) != len(seeds):
            raise UsageError("seeds must be distinct", field="--seed", value=seeds)
        return seeds
    return None


def run(args: argparse.Namespace) -> int:
    if args.executor not in EXECUTORS:
        raise UsageError(f"choose from {', '.join(EXECUTORS)}", field="--executor", value=args.executor)
    workers = None if args.workers is None else _int("--workers", args.workers, 1)
    if args.executor == "local" and workers not in (None, 1):
        raise UsageError("the local executor runs one episode at a time; use --executor process or ray", field="--workers", value=workers)
    if args.all_seeds:
        from benchmarks.cli import sweep

        return sweep.run(args, workers)
    if args.tag is not None:
        raise UsageError("--tag selects a sweep's scenarios: add --all-seeds", field="--tag", value=args.tag)
    if args.scenario is None:
        raise UsageError("give a SCENARIO, or --all-seeds for a sweep of every scenario", field="SCENARIO")
    seeds = parse_seeds(args)
    scenario = registry.load(args.scenario, quick=args.quick)
    executor = make_executor(args.executor, workers)
    started = time.perf_counter()
    try:
        outcome = run_scenario(scenario, args.out, seeds=seeds, executor=executor, progress=not args.no_progress,
                               overwrite=args.overwrite)
    finally:
        executor.close()
    elapsed = time.perf_counter() - started

    results = outcome.results
    variant = " (quick)" if scenario.is_quick else ""
    print(f"{scenario.name}{variant}: {len(results['episodes'])} episode(s), ran {len(outcome.ran)}, "
          f"reused {len(outcome.reused)}, {elapsed:.1f} s on {executor.name} x{executor.workers}")
    for name, stats in results["aggregate"]["metrics"].items():
        unit = scenario.metric(name).unit
        spread = f" +- {stats['std']:.4g}" if stats["n"] > 1 else ""
        print(f"  {name:<24} {stats['mean']:.4g}{spread} {unit}".rstrip())
    for verdict in results["aggregate"]["thresholds"]:
        if verdict["passed"]:
            print(f"PASS {verdict['label']}")
    failures = failing_lines(results)
    for line in failures:
        print(line)
    print(f"results: {outcome.results_path}")
    if outcome.report_path is not None:
        print(f"report:  {outcome.report_path}")
    if outcome.plots:
        print(f"plots:   {', '.join(str(p) for p in outcome.plots)}")
    return 0 if not failures else 1
