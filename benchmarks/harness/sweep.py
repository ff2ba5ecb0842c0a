"""A sweep: several scenarios, each over its own seeds, into one run folder per scenario.

Layout (what ``ratsim run --all-seeds --out DIR`` writes)::

    DIR/sweep.json              which scenarios, their folders, seeds and verdicts (rewritten after each)
    DIR/<scenario>/results.json an ordinary run folder (report.md, plots/, episodes/)

Every scenario is loaded and validated before the first episode runs. Each run folder
resumes like a single run, so a sweep killed half-way and started again with the same DIR
runs only the missing episodes. ``ratsim compare A B`` compares two sweeps scenario by
scenario (:mod:`benchmarks.harness.comparison`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import read_json_document, write_json_atomic

SWEEP_FORMAT = "ratsim-sweep/1"
INDEX = "sweep.json"


@dataclass
class SweepOutcome:
    """Each scenario's run outcome (:class:`benchmarks.harness.runner.RunOutcome`), in sweep order, and the index path."""

    runs: dict[str, Any]
    index_path: Path

    @property
    def passed(self) -> bool:
        return all(outcome.passed for outcome in self.runs.values())


def sweep_names(names: Iterable[str] | None = None, tag: str | None = None) -> list[str]:
    """The scenarios to sweep: ``names`` as given, else the built-in ones (those with ``tag``)."""
    from benchmarks.harness import registry

    if names:
        names = list(names)
        if tag is not None:
            raise UsageError("give scenarios or --tag, not both", field="--tag", value=tag)
        if len(set(names)) != len(names):
            raise UsageError("a scenario is named twice", field="SCENARIO", value=names)
        return names
    if tag is None:
        return registry.scenario_names()
    from benchmarks.harness.scenario import TAGS

    if tag not in TAGS:
        raise UsageError(f"unknown tag; choose from {', '.join(TAGS)}", field="--tag", value=tag)
    return registry.suite(tag)


def run_sweep(
    names: Iterable[str],
    out_dir: str | Path,
    *,
    quick: bool = False,
    executor: Any = None,
    progress: bool = True,
    overwrite: bool = False,
    on_done: Callable[[str, Any], None] | None = None,
) -> SweepOutcome:
    """Run each scenario (its quick variant with ``quick``) over its own seeds into ``out_dir/<name>/``.

    A sweep of the other variant already in ``out_dir`` is refused unless ``overwrite``
    (each run folder is then replaced, as :func:`benchmarks.harness.runner.run_scenario` does).
    """
    from benchmarks.harness import registry
    from benchmarks.harness.runner import run_scenario

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError("is not a folder", field="--out", value=str(out_dir))
    scenarios = [registry.load(name, quick=quick) for name in names]  # every file validated before any episode
    folders: dict[str, str] = {}
    for scenario in scenarios:
        if scenario.name in folders:
            raise UsageError("two scenarios of this name in one sweep", field="SCENARIO", value=scenario.name)
        folders[scenario.name] = scenario.name  # one folder per scenario, named after it
    if not scenarios:
        raise UsageError("no scenarios to sweep", field="--tag")
    if (out_dir / INDEX).is_file() and not overwrite:
        held = bool(read_sweep_index(out_dir).get("quick"))
        if held != quick:
            raise UsageError(f"holds a sweep of the {'quick' if held else 'full'} variants, not the {'quick' if quick else 'full'} ones: "
                             "choose another --out, or pass --overwrite to replace its runs", field="--out", value=str(out_dir))
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, Any] = {}
    index_path = write_json_atomic(out_dir / INDEX, _index(scenarios, folders, runs, quick))  # all pending
    for scenario in scenarios:
        outcome = run_scenario(scenario, out_dir / folders[scenario.name], executor=executor, progress=progress,
                               overwrite=overwrite)
        runs[scenario.name] = outcome
        write_json_atomic(index_path, _index(scenarios, folders, runs, quick))
        if on_done is not None:
            on_done(scenario.name, outcome)
    return SweepOutcome(runs, index_path)


def _index(scenarios: list, folders: dict[str, str], runs: dict[str, Any], quick: bool) -> dict[str, Any]:
    entries = []
    for scenario in scenarios:
        entry: dict[str, Any] = {"name": scenario.name, "folder": folders[scenario.name], "seeds": list(scenario.seeds)}
        outcome = runs.get(scenario.name)
        entry["status"] = "pending" if outcome is None else ("passed" if outcome.passed else "failed")
        if outcome is not None:
            entry["failed_seeds"] = sorted({s for t in outcome.failures for s in t.get("failed_seeds", [])})
        entries.append(entry)
    return {"format": SWEEP_FORMAT, "quick": quick, "scenarios": entries}


def read_sweep_index(folder: str | Path) -> dict[str, Any]:
    """``folder/sweep.json``, checked (UsageError naming the file otherwise)."""
    path = Path(folder) / INDEX
    data = read_json_document(path, SWEEP_FORMAT, "sweep index")
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, list) or not all(isinstance(e, dict) and isinstance(e.get("folder"), str) for e in scenarios):
        raise UsageError("needs a list of {name, folder, ...}", file=path, field="scenarios")
    for i, entry in enumerate(scenarios):
        if Path(entry["folder"]).name != entry["folder"] or entry["folder"] in ("", ".", ".."):
            raise UsageError("must be a folder name inside the sweep", file=path, field=f"scenarios[{i}].folder", value=entry["folder"])
    return data
