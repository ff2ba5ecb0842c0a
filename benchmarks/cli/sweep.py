"""``ratsim run --all-seeds --out DIR [SCENARIO] [--tag TAG] [--quick]``: a sweep (see :mod:`benchmarks.harness.sweep`).

Every built-in scenario (or SCENARIO, or those tagged TAG) over its own seeds, each into
``DIR/<scenario>/``, with ``DIR/sweep.json`` indexing them. It prints each threshold's
verdict on every seed and exits 1 when any threshold fails on any scenario.
"""

from __future__ import annotations

import argparse
import time

from benchmarks.harness.executors import make_executor
from benchmarks.harness.report import threshold_lines
from benchmarks.harness.sweep import run_sweep, sweep_names


def run(args: argparse.Namespace, workers: int | None) -> int:
    """The ``--all-seeds`` branch of ``ratsim run`` (its options checked there; argparse keeps --seed(s) out)."""
    names = sweep_names([args.scenario] if args.scenario else None, args.tag)
    executor = make_executor(args.executor, workers)
    started = time.perf_counter()

    def done(name, outcome) -> None:
        variant = " (quick)" if args.quick else ""
        print(f"{name}{variant}: {len(outcome.results['episodes'])} episode(s), ran {len(outcome.ran)}, "
              f"reused {len(outcome.reused)}: {'PASS' if outcome.passed else 'FAIL'}", flush=True)
        for line in threshold_lines(outcome.results):
            print(f"  {line}")
        print(f"  results: {outcome.results_path}", flush=True)

    try:
        outcome = run_sweep(names, args.out, quick=args.quick, executor=executor, progress=not args.no_progress,
                            overwrite=getattr(args, "overwrite", False), on_done=done)
    finally:
        executor.close()
    failed = [name for name, run_outcome in outcome.runs.items() if not run_outcome.passed]
    print(f"sweep: {len(outcome.runs)} scenario(s) in {time.perf_counter() - started:.1f} s on {executor.name} "
          f"x{executor.workers}; {'all passed' if not failed else 'FAILED: ' + ', '.join(failed)}")
    print(f"index:   {outcome.index_path}")
    return 0 if not failed else 1
