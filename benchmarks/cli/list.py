"""``ratsim list``: the built-in scenarios with their kind, tags and one-line descriptions."""

from __future__ import annotations

import argparse

from benchmarks import registry
from benchmarks.errors import ScenarioError
from benchmarks.scenario import TAGS


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("list", help="list the benchmark scenarios", description=__doc__)
    parser.add_argument("--tag", help=f"only scenarios of this suite ({', '.join(TAGS)})")
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    if args.tag is not None and args.tag not in TAGS:
        raise ScenarioError(f"unknown tag; choose from {', '.join(TAGS)}", field="--tag", value=args.tag)
    rows, broken = [], []
    for name in registry.scenario_names():
        try:
            scenario = registry.load(name)
        except ScenarioError as exc:
            broken.append(f"{name}: invalid: {exc}")
            continue
        if args.tag is None or args.tag in scenario.tags:
            quick = " (+quick)" if scenario.has_quick else ""
            rows.append((name, scenario.kind, ",".join(scenario.tags) + quick, scenario.description))
    header = ("SCENARIO", "KIND", "TAGS", "DESCRIPTION")
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(3)]
    for row in [header] + rows:
        print("  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row[:3])) + "  " + row[3])
    for line in broken:
        print(line)
    return 1 if broken else 0
