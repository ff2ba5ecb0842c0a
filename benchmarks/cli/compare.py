"""``ratsim compare A/results.json B/results.json``: metric differences from A to B, regressions flagged.

A metric regresses when it moves in its worse direction (as declared by the scenario)
by more than the tolerance; a threshold that passed in A and fails in B is a regression
too. Exit code 1 when anything regressed, 0 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from benchmarks.errors import UsageError
from benchmarks.runner import RESULTS_FORMAT


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "compare", help="compare two results.json files", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("a", metavar="A", help="the baseline results.json (or its folder)")
    parser.add_argument("b", metavar="B", help="the new results.json (or its folder)")
    parser.add_argument("--tolerance", default="0.05", metavar="REL",
                        help="relative change allowed in the worse direction before it is a regression (default 0.05)")
    parser.add_argument("--timing-tolerance", default="0.5", metavar="REL",
                        help="the same for timing metrics such as ms_per_frame, which vary between runs (default 0.5)")
    parser.set_defaults(run=run)
    return parser


def load_results(name: str) -> dict[str, Any]:
    """A results.json document (a folder means its results.json); UsageError when missing or malformed."""
    path = Path(name)
    if path.is_dir():
        path = path / "results.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError("results file not found", file=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f"not valid JSON: {exc}", file=path) from None
    if not isinstance(data, dict) or data.get("format") != RESULTS_FORMAT:
        raise UsageError(f"not a ratsim results file (expected format {RESULTS_FORMAT!r})", file=path, field="format",
                         value=data.get("format") if isinstance(data, dict) else None)
    try:
        data["aggregate"]["metrics"], data["aggregate"]["thresholds"], data["scenario"]["metrics"]
    except (KeyError, TypeError):
        raise UsageError("results file lacks aggregate metrics or thresholds", file=path, field="aggregate") from None
    return data


def compare(a: dict[str, Any], b: dict[str, Any], tolerance: float, timing_tolerance: float | None = None
            ) -> tuple[list[dict[str, Any]], list[str]]:
    """Per-metric rows (a, b, diff, rel, verdict) and the list of regression messages.

    Timing metrics (wall-clock, noisy) use ``timing_tolerance`` (default: ``tolerance``).
    """
    rows, regressions = [], []
    specs = {**a["scenario"]["metrics"], **b["scenario"]["metrics"]}
    names = list(dict.fromkeys([*a["aggregate"]["metrics"], *b["aggregate"]["metrics"]]))
    for name in names:
        in_a, in_b = a["aggregate"]["metrics"].get(name), b["aggregate"]["metrics"].get(name)
        if in_a is None or in_b is None:
            rows.append({"metric": name, "a": in_a and in_a["mean"], "b": in_b and in_b["mean"], "diff": None, "rel": None,
                         "verdict": "only in A" if in_b is None else "only in B"})
            continue
        mean_a, mean_b = float(in_a["mean"]), float(in_b["mean"])
        diff = mean_b - mean_a
        rel = diff / abs(mean_a) if mean_a != 0 else (0.0 if diff == 0 else math.copysign(math.inf, diff))
        better = specs.get(name, {}).get("better", "none")
        allowed = tolerance if timing_tolerance is None or not specs.get(name, {}).get("timing") else timing_tolerance
        worse = (better == "lower" and diff > 0) or (better == "higher" and diff < 0)
        improved = (better == "lower" and diff < 0) or (better == "higher" and diff > 0)
        if diff == 0:
            verdict = "same"
        elif worse and abs(rel) > allowed:
            verdict = "REGRESSION"
            regressions.append(f"{name}: {mean_a:.4g} -> {mean_b:.4g} ({_pct(rel)}, {better} is better)")
        elif worse:
            verdict = "worse (within tolerance)"
        elif improved:
            verdict = "better"
        else:
            verdict = "changed"
        rows.append({"metric": name, "a": mean_a, "b": mean_b, "diff": diff, "rel": rel, "verdict": verdict})
    passed_a = {t["label"]: t["passed"] for t in a["aggregate"]["thresholds"]}
    for verdict in b["aggregate"]["thresholds"]:
        if passed_a.get(verdict["label"]) and not verdict["passed"]:
            regressions.append(f"threshold {verdict['label']}: passed in A, fails in B")
    return rows, regressions


def _pct(rel: float | None) -> str:
    if rel is None:
        return ""
    return f"{rel * 100:+.1f}%" if math.isfinite(rel) else ("+inf%" if rel > 0 else "-inf%")


def _cell(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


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
    a, b = load_results(args.a), load_results(args.b)
    if a["scenario"].get("name") != b["scenario"].get("name"):
        print(f"note: comparing different scenarios: {a['scenario'].get('name')} vs {b['scenario'].get('name')}")
    setup = sorted(k for k in set(a["scenario"]) | set(b["scenario"])
                   if k not in ("seeds", "thresholds", "metrics", "description", "tags", "paper", "name")
                   and a["scenario"].get(k) != b["scenario"].get(k))
    if setup:
        print(f"note: the runs differ in {', '.join(setup)}")
    if a.get("seeds") != b.get("seeds"):
        print(f"note: different seeds: {a.get('seeds')} vs {b.get('seeds')}")
    rows, regressions = compare(a, b, tolerance, timing_tolerance)
    header = ("METRIC", "A", "B", "DIFF", "REL", "VERDICT")
    table = [header] + [(r["metric"], _cell(r["a"]), _cell(r["b"]), _cell(r["diff"]), _pct(r["rel"]), r["verdict"]) for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for row in table:
        print("  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row)).rstrip())
    for line in regressions:
        print(f"REGRESSION {line}")
    print(f"{len(regressions)} regression(s)" if regressions else "no regressions")
    return 1 if regressions else 0
