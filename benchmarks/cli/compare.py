"""``ratsim compare A B``: metric differences from A to B, per seed, regressions flagged.

A and B are runs (a ``results.json`` or its folder) or sweeps (a folder of run folders, as
``ratsim run --all-seeds`` writes). Only the same scenario is compared (same name, kind and
variant); two runs of different scenarios are an error. A metric regresses when it moves in
its worse direction (as the scenario declares) by more than the tolerance, in the mean or
on any seed both ran; a threshold that passed in A and fails in B, on a seed or over the
mean, is a regression too. Timing metrics (``"timing": true``, episode wall times) depend
on the machine's load: they are printed, not judged, unless ``--judge-timing``. Exit code 1
when anything regressed, 0 otherwise.
"""

from __future__ import annotations

import argparse
import math

from benchmarks.harness.comparison import compare_paths, render
from benchmarks.harness.errors import UsageError


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "compare", help="compare two runs or two sweeps", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("a", metavar="A", help="the baseline: results.json, its run folder, or a sweep folder")
    parser.add_argument("b", metavar="B", help="the new run or sweep, of the same form")
    parser.add_argument("--tolerance", default="0.05", metavar="REL",
                        help="relative change allowed in the worse direction before it is a regression (default 0.05)")
    parser.add_argument("--judge-timing", action="store_true",
                        help="judge timing metrics too (they vary with the machine's load; default: printed only)")
    parser.add_argument("--timing-tolerance", default="0.5", metavar="REL",
                        help="with --judge-timing: the relative change allowed for timing metrics (default 0.5)")
    parser.set_defaults(run=run)
    return parser


def _tolerance(option: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError("must be a number", field=option, value=text) from None
    if not math.isfinite(value) or value < 0:
        raise UsageError("must be a non-negative number", field=option, value=text)
    return value


def run(args: argparse.Namespace) -> int:
    tolerance = _tolerance("--tolerance", args.tolerance)
    timing_tolerance = _tolerance("--timing-tolerance", args.timing_tolerance)
    comparison = compare_paths(args.a, args.b, tolerance, timing_tolerance, judge_timing=args.judge_timing)
    for line in render(comparison):
        print(line)
    return 1 if comparison.regressions else 0
