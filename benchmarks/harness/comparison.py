"""Compare two runs or two sweeps, metric by metric and seed by seed (what ``ratsim compare`` prints).

A side is a run (a ``results.json`` or the folder holding one) or a sweep (a folder of run
folders, one per scenario, as ``ratsim run --all-seeds`` writes, with or without its
``sweep.json``). Both are read as scenario name -> results; a run is a sweep of one.

Rules:

* Only the same scenario is compared: the same name, kind and variant (quick or full). Two
  runs of different scenarios are a :class:`UsageError`; sweeps compare the scenarios they
  share (a scenario in one sweep only is noted) and sharing none is an error.
* A metric regresses when it moves in its worse direction (the scenario's ``better``) by
  more than the relative tolerance, in the mean over seeds *or on any seed both sides ran*.
  A threshold that passed in A and fails in B, on any common seed or over the mean, is a
  regression too.
* Timing metrics (``"timing": true`` in the scenario, such as ``sim_ms_per_frame``, and the
  episodes' wall times) depend on the machine's load: they are reported, not judged, unless
  ``judge_timing`` (then with ``timing_tolerance``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import read_json_document
from benchmarks.harness.runner import RESULTS_FORMAT
from benchmarks.harness.sweep import read_sweep_index

WALL = "wall_s"  # each episode's compute wall time, reported as a timing row


def load_results(name: str | Path) -> dict[str, Any]:
    """A results.json document (a folder means its results.json); UsageError when missing or malformed."""
    path = Path(name)
    if path.is_dir():
        path = path / "results.json"
    data = read_json_document(path, RESULTS_FORMAT, "results file")
    try:
        data["aggregate"]["metrics"], data["aggregate"]["thresholds"], data["scenario"]["metrics"], data["scenario"]["name"]
        [(e["seed"], e["metrics"]) for e in data["episodes"]]
    except (KeyError, TypeError):
        raise UsageError("results file lacks its scenario, episodes or aggregate", file=path, field="aggregate") from None
    return data


def load_side(name: str | Path) -> tuple[str, dict[str, dict[str, Any]]]:
    """("run" | "sweep", scenario name -> results) for a results file, a run folder or a sweep folder."""
    path = Path(name)
    if not path.exists():
        raise UsageError("results file, run folder or sweep folder not found", file=path)
    if path.is_file() or (path / "results.json").is_file():
        results = load_results(path)
        return "run", {results["scenario"]["name"]: results}
    if (path / "sweep.json").is_file():
        folders = [path / entry["folder"] for entry in read_sweep_index(path)["scenarios"]]
        folders = [f for f in folders if (f / "results.json").is_file()]  # a sweep cut short: what finished
    else:
        folders = sorted(p for p in path.iterdir() if (p / "results.json").is_file())
    if not folders:
        raise UsageError("no results.json in it or in its sub-folders: not a run or sweep folder", file=path)
    runs: dict[str, dict[str, Any]] = {}
    for folder in folders:
        results = load_results(folder)
        scenario = results["scenario"]["name"]
        if scenario in runs:
            raise UsageError(f"two runs of scenario {scenario!r} in one sweep", file=folder)
        runs[scenario] = results
    return "sweep", runs


@dataclass
class Row:
    """One metric's means in A and B, its verdict and the seeds on which it regressed."""

    metric: str
    a: float | None
    b: float | None
    verdict: str
    timing: bool = False
    worse_seeds: list[tuple[int, float]] = field(default_factory=list)  # (seed, relative change)

    @property
    def diff(self) -> float | None:
        return None if self.a is None or self.b is None else self.b - self.a

    @property
    def rel(self) -> float | None:
        return None if self.diff is None else _rel(self.a, self.b)


@dataclass
class ScenarioComparison:
    """The rows, regressions and notes for one scenario present in both A and B."""

    name: str
    quick: bool
    seeds_a: list[int]
    seeds_b: list[int]
    rows: list[Row]
    regressions: list[str]
    notes: list[str]


@dataclass
class Comparison:
    """Every compared scenario, the scenarios present on one side only, and the total regressions."""

    scenarios: list[ScenarioComparison]
    only_in_a: list[str]
    only_in_b: list[str]

    @property
    def regressions(self) -> list[str]:
        return [f"{s.name}: {line}" for s in self.scenarios for line in s.regressions]


def compare_paths(a: str | Path, b: str | Path, tolerance: float = 0.05, timing_tolerance: float = 0.5,
                  judge_timing: bool = False) -> Comparison:
    """Load A and B (runs or sweeps) and compare every scenario they share."""
    kind_a, runs_a = load_side(a)
    kind_b, runs_b = load_side(b)
    common = [name for name in runs_a if name in runs_b]
    if not common:
        if kind_a == kind_b == "run":
            raise UsageError(f"different scenarios: A is {next(iter(runs_a))!r}, B is {next(iter(runs_b))!r}; "
                             "compare runs of one scenario", field="B", value=str(b))
        raise UsageError(f"no scenario in common: A has {', '.join(sorted(runs_a))}; B has {', '.join(sorted(runs_b))}",
                         field="B", value=str(b))
    out = [compare_runs(runs_a[name], runs_b[name], tolerance, timing_tolerance, judge_timing) for name in common]
    return Comparison(out, [n for n in runs_a if n not in runs_b], [n for n in runs_b if n not in runs_a])


def compare_runs(a: dict[str, Any], b: dict[str, Any], tolerance: float = 0.05, timing_tolerance: float = 0.5,
                 judge_timing: bool = False) -> ScenarioComparison:
    """One scenario's runs: mean and per-seed verdicts per metric, threshold changes, notes."""
    sa, sb = a["scenario"], b["scenario"]
    name = sa["name"]
    if sb["name"] != name or sa.get("kind") != sb.get("kind"):
        raise UsageError(f"different scenarios: A is {name!r} ({sa.get('kind')}), B is {sb['name']!r} ({sb.get('kind')})",
                         field="B", value=sb["name"])
    quick = bool(sa.get("quick_variant"))
    if quick != bool(sb.get("quick_variant")):
        which = ("quick", "full") if quick else ("full", "quick")
        raise UsageError(f"different variants of {name!r}: A is the {which[0]} one, B the {which[1]} one", field="B",
                         value=sb["name"])
    notes = []
    setup = sorted(k for k in set(sa) | set(sb)
                   if k not in ("seeds", "thresholds", "metrics", "description", "tags", "paper", "name")
                   and sa.get(k) != sb.get(k))
    if setup:
        notes.append(f"the runs differ in {', '.join(setup)}")
    seeds_a, seeds_b = [e["seed"] for e in a["episodes"]], [e["seed"] for e in b["episodes"]]
    common = [s for s in seeds_a if s in seeds_b]
    if seeds_a != seeds_b:
        notes.append(f"different seeds: {seeds_a} vs {seeds_b}; per-seed verdicts on {common or 'none'}")
    per_a = {e["seed"]: e for e in a["episodes"]}
    per_b = {e["seed"]: e for e in b["episodes"]}
    specs = {**sa["metrics"], **sb["metrics"]}
    rows, regressions = [], []
    names = list(dict.fromkeys([*a["aggregate"]["metrics"], *b["aggregate"]["metrics"]]))
    for metric in names:
        in_a, in_b = a["aggregate"]["metrics"].get(metric), b["aggregate"]["metrics"].get(metric)
        spec = specs.get(metric, {})
        timing = bool(spec.get("timing"))
        if in_a is None or in_b is None:
            rows.append(Row(metric, in_a and in_a["mean"], in_b and in_b["mean"], "only in A" if in_b is None else "only in B", timing))
            continue
        better = spec.get("better", "none")
        judged = not timing or judge_timing
        allowed = timing_tolerance if timing else tolerance
        row = Row(metric, float(in_a["mean"]), float(in_b["mean"]), "", timing)
        mean_regressed = judged and _regressed(better, row.a, row.b, allowed)
        if judged:
            for seed in common:
                va, vb = per_a[seed]["metrics"].get(metric), per_b[seed]["metrics"].get(metric)
                if va is not None and vb is not None and _regressed(better, float(va), float(vb), allowed):
                    row.worse_seeds.append((seed, _rel(float(va), float(vb))))
                    regressions.append(f"{metric} on seed {seed}: {float(va):.4g} -> {float(vb):.4g} "
                                       f"({pct(_rel(float(va), float(vb)))}, {better} is better)")
        if mean_regressed:
            regressions.append(f"{metric} mean: {row.a:.4g} -> {row.b:.4g} ({pct(row.rel)}, {better} is better)")
        row.verdict = _verdict(better, row, mean_regressed, judged, allowed)
        rows.append(row)
    if common:
        wall_a = [float(per_a[s].get(WALL, math.nan)) for s in common]
        wall_b = [float(per_b[s].get(WALL, math.nan)) for s in common]
        if all(math.isfinite(x) for x in wall_a + wall_b):
            rows.append(Row(f"episode {WALL}", sum(wall_a) / len(wall_a), sum(wall_b) / len(wall_b),
                            "timing (not judged)", timing=True))
    regressions += _threshold_regressions(a, b, per_a, per_b, common)
    return ScenarioComparison(name, quick, seeds_a, seeds_b, rows, regressions, notes)


def _threshold_regressions(a, b, per_a, per_b, common) -> list[str]:
    out = []
    passed_a = {t["label"]: t for t in a["aggregate"]["thresholds"]}
    for verdict in b["aggregate"]["thresholds"]:
        before = passed_a.get(verdict["label"])
        if before is None or verdict.get("over") != "mean":
            continue
        if before["passed"] and not verdict["passed"]:
            out.append(f"threshold {verdict['label']}: passed in A, fails in B")
    for seed in common:
        in_a = {t["label"]: t["passed"] for t in per_a[seed].get("thresholds", [])}
        for t in per_b[seed].get("thresholds", []):
            if in_a.get(t["label"]) and not t["passed"]:
                out.append(f"threshold {t['label']} on seed {seed}: passed in A, fails in B ({t['value']:.4g} vs {t['bound']:.4g})")
    if not common:  # nothing per seed to compare: fall back on the aggregate verdicts
        for verdict in b["aggregate"]["thresholds"]:
            before = passed_a.get(verdict["label"])
            if before is not None and verdict.get("over") != "mean" and before["passed"] and not verdict["passed"]:
                out.append(f"threshold {verdict['label']}: passed in A, fails in B")
    return out


def _rel(a: float, b: float) -> float:
    diff = b - a
    if a != 0:
        return diff / abs(a)
    return 0.0 if diff == 0 else math.copysign(math.inf, diff)


def _regressed(better: str, a: float, b: float, allowed: float) -> bool:
    worse = (better == "lower" and b > a) or (better == "higher" and b < a)
    return worse and abs(_rel(a, b)) > allowed


def _verdict(better: str, row: Row, mean_regressed: bool, judged: bool, allowed: float) -> str:
    diff = row.diff
    if not judged:
        return "timing (not judged)"
    if row.worse_seeds and not mean_regressed:
        seeds = ", ".join(f"{s} ({pct(r)})" for s, r in row.worse_seeds)
        return f"REGRESSION on seed {seeds}" if len(row.worse_seeds) == 1 else f"REGRESSION on seeds {seeds}"
    if mean_regressed:
        return "REGRESSION" + (f" (seeds {', '.join(str(s) for s, _ in row.worse_seeds)})" if row.worse_seeds else "")
    if diff == 0:
        return "same"
    worse = (better == "lower" and diff > 0) or (better == "higher" and diff < 0)
    if worse:
        return "worse (within tolerance)"
    if better != "none":
        return "better"
    return "changed"


def pct(rel: float | None) -> str:
    if rel is None:
        return ""
    return f"{rel * 100:+.1f}%" if math.isfinite(rel) else ("+inf%" if rel > 0 else "-inf%")


def render(comparison: Comparison) -> list[str]:
    """The printed comparison: per scenario a table of means and verdicts, then every regression."""
    lines: list[str] = []
    many = len(comparison.scenarios) > 1 or comparison.only_in_a or comparison.only_in_b
    for s in comparison.scenarios:
        if many:
            lines.append(f"== {s.name}{' (quick)' if s.quick else ''}")
        lines += [f"note: {n}" for n in s.notes]
        header = ("METRIC", "A", "B", "DIFF", "REL", "VERDICT")
        table = [header] + [(r.metric, _cell(r.a), _cell(r.b), _cell(r.diff), pct(r.rel), r.verdict) for r in s.rows]
        widths = [max(len(row[i]) for row in table) for i in range(len(header))]
        lines += ["  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row)).rstrip() for row in table]
        lines += [f"REGRESSION {line}" for line in s.regressions]
        if many:
            lines.append("")
    for side, names in (("A", comparison.only_in_a), ("B", comparison.only_in_b)):
        if names:
            lines.append(f"note: only in {side} (not compared): {', '.join(names)}")
    n = len(comparison.regressions)
    where = f" in {sum(1 for s in comparison.scenarios if s.regressions)} scenario(s)" if many and n else ""
    lines.append(f"{n} regression(s){where}" if n else "no regressions")
    return lines


def _cell(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"
