"""Sweeps (``ratsim run --all-seeds``) and ``ratsim compare`` of runs and sweeps, on synthetic results.

No simulation: the sweep runs a cheap stand-in episode kind, and the compared results
folders are written from made-up episode records through the runner's own aggregation.
"""

import copy
import json

import pytest

from benchmarks.harness import registry
from benchmarks.cli import main
from benchmarks.harness.comparison import compare_paths
from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import write_json_atomic
from benchmarks.harness.registry import EpisodeKind
from benchmarks.harness.runner import build_results
from benchmarks.harness.scenario import parse_scenario
from benchmarks.harness.sweep import SWEEP_FORMAT, read_sweep_index, run_sweep, sweep_names

SPEC = {
    "description": "a stand-in episode",
    "kind": "fake",
    "tags": ["smoke"],
    "seeds": [0, 1],
    "metrics": {
        "score": "higher",
        "error_m": {"better": "lower", "unit": "m"},
        "sim_ms_per_frame": {"better": "lower", "unit": "ms", "timing": True},
    },
    "thresholds": [{"metric": "score", "op": ">=", "value": 0.5}, {"metric": "error_m", "op": "<=", "value": 1.0, "over": "mean"}],
}


def fake_episode(ctx):
    """score 1 - 0.3 * seed (seed 2 fails score >= 0.5), error 0.1 m, a 'timing' of 5 ms."""
    (ctx.out_dir / "note.txt").write_text(f"seed {ctx.seed}")
    return {"score": 1.0 - 0.3 * ctx.seed + ctx.params["offset"], "error_m": 0.1, "sim_ms_per_frame": 5.0}


@pytest.fixture
def fake_kind(monkeypatch):
    monkeypatch.setitem(registry.kinds(), "fake", EpisodeKind("fake", fake_episode, "a stand-in", params={"offset": 0.0}))


def spec_file(folder, name, **changes):
    data = {**copy.deepcopy(SPEC), **changes}
    path = folder / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def fake_run(folder, per_seed, name="demo", **changes):
    """A results folder for ``per_seed`` (seed -> metrics), aggregated by the runner's code."""
    scenario = parse_scenario({**copy.deepcopy(SPEC), **changes}, name=name, file=f"{name}.json")
    records = [{"seed": s, "metrics": m, "wall_s": m.get("wall", 2.0), "files": []} for s, m in per_seed.items()]
    write_json_atomic(folder / "results.json", build_results(scenario, records))
    return folder


def metrics(score=1.0, error=0.1, ms=5.0):
    return {"score": score, "error_m": error, "sim_ms_per_frame": ms}


# -- the sweep ----------------------------------------------------------------------

def test_a_sweep_runs_each_scenario_over_its_own_seeds_into_its_own_folder(tmp_path, fake_kind):
    one = spec_file(tmp_path, "one")
    two = spec_file(tmp_path, "two", seeds=[3])
    out = tmp_path / "sweep"
    seen = []  # the index as each scenario finishes: those not run yet are pending
    outcome = run_sweep([str(one), str(two)], out, progress=False,
                        on_done=lambda name, _: seen.append([e["status"] for e in read_sweep_index(out)["scenarios"]]))
    assert seen == [["passed", "pending"], ["passed", "failed"]]
    assert list(outcome.runs) == ["one", "two"]
    assert json.loads((out / "one" / "results.json").read_text())["seeds"] == [0, 1]
    assert json.loads((out / "two" / "results.json").read_text())["seeds"] == [3]
    assert (out / "one" / "episodes" / "seed-0001" / "note.txt").read_text() == "seed 1"
    index = read_sweep_index(out)
    assert index["format"] == SWEEP_FORMAT and index["quick"] is False
    assert [(e["name"], e["folder"], e["seeds"], e["status"]) for e in index["scenarios"]] == [
        ("one", "one", [0, 1], "passed"), ("two", "two", [3], "failed"),  # seed 3: score 0.1 < 0.5
    ]
    assert index["scenarios"][1]["failed_seeds"] == [3] and not outcome.passed
    again = run_sweep([str(one), str(two)], out, progress=False)  # resumed: nothing runs again
    assert [o.ran for o in again.runs.values()] == [[], []]


def test_a_sweep_of_the_other_variant_is_refused_unless_overwritten(tmp_path, fake_kind):
    spec = spec_file(tmp_path, "one", quick={"seeds": [4, 5]})
    out = tmp_path / "sweep"
    run_sweep([str(spec)], out, progress=False)
    with pytest.raises(UsageError, match="holds a sweep of the full variants, not the quick ones") as info:
        run_sweep([str(spec)], out, quick=True, progress=False)
    assert info.value.field == "--out"
    outcome = run_sweep([str(spec)], out, quick=True, progress=False, overwrite=True)
    assert outcome.runs["one"].ran == [4, 5] and read_sweep_index(out)["quick"] is True
    assert not (out / "one" / "episodes" / "seed-0000").exists()  # the full run's episodes went


def test_a_bad_scenario_stops_the_sweep_before_any_episode(tmp_path, fake_kind):
    good = spec_file(tmp_path, "good")
    bad = spec_file(tmp_path, "bad", seeds=[])
    from benchmarks.harness.errors import ScenarioError

    with pytest.raises(ScenarioError) as info:
        run_sweep([str(good), str(bad)], tmp_path / "out", progress=False)
    assert info.value.file == str(bad) and info.value.field == "seeds"
    assert not (tmp_path / "out").exists()


def test_sweep_names_are_the_builtin_scenarios_or_a_tag_of_them():
    assert sweep_names() == registry.scenario_names()
    assert "sim-drive-smoke" in sweep_names(tag="smoke") and "office-loop" not in sweep_names(tag="smoke")
    assert sweep_names(["office-loop"]) == ["office-loop"]


def test_run_all_seeds_prints_every_seeds_verdict_and_exits_by_thresholds(tmp_path, fake_kind, capsys):
    spec = spec_file(tmp_path, "three", seeds=[0, 1, 2])
    code = main(["run", str(spec), "--all-seeds", "--out", str(tmp_path / "s"), "--no-progress"])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "three: 3 episode(s), ran 3, reused 0: FAIL" in out
    assert "  FAIL score >= 0.5: seed 0 PASS 1, seed 1 PASS 0.7, seed 2 FAIL 0.4" in out
    assert "  PASS mean error_m <= 1 (mean of seeds 0, 1, 2): 0.1 vs 1" in out
    assert "FAILED: three" in out and f"index:   {tmp_path / 's' / 'sweep.json'}" in out
    assert (tmp_path / "s" / "three" / "report.md").is_file()


@pytest.mark.parametrize("argv,fragment", [
    (["--all-seeds", "--seed", "1"], "not allowed with"),  # argparse: the seeds options exclude each other
])
def test_all_seeds_excludes_seed_options(tmp_path, capsys, argv, fragment):
    with pytest.raises(SystemExit):
        main(["run", "sim-drive-smoke", "--out", str(tmp_path), *argv])
    assert fragment in capsys.readouterr().err


@pytest.mark.parametrize("argv,fragments", [
    (["--out", "o"], ["SCENARIO", "--all-seeds"]),
    (["sim-drive-smoke", "--out", "o", "--tag", "smoke"], ["--tag='smoke'", "add --all-seeds"]),
    (["--all-seeds", "--out", "o", "--tag", "nightly"], ["--tag='nightly'", "unknown tag"]),
    (["sim-drive-smoke", "--all-seeds", "--out", "o", "--tag", "smoke"], ["--tag='smoke'", "not both"]),
])
def test_sweep_option_errors_are_one_line(tmp_path, capsys, monkeypatch, argv, fragments):
    monkeypatch.chdir(tmp_path)
    assert main(["run", *argv]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(f in err[0] for f in fragments), err


# -- compare: per seed, timings, same scenario only ------------------------------------

def test_a_regression_on_one_seed_is_flagged_though_the_mean_improved(tmp_path, capsys):
    a = fake_run(tmp_path / "a", {0: metrics(score=0.9), 1: metrics(score=0.9)})
    b = fake_run(tmp_path / "b", {0: metrics(score=1.0), 1: metrics(score=0.85)})  # mean 0.925 > 0.9
    code = main(["compare", str(a), str(b)])
    out = capsys.readouterr().out
    assert code == 1, out
    row = next(line for line in out.splitlines() if line.startswith("score "))
    assert "REGRESSION on seed 1 (-5.6%)" in row
    assert "REGRESSION score on seed 1: 0.9 -> 0.85 (-5.6%, higher is better)" in out
    assert "score mean" not in out and "1 regression(s)" in out
    assert main(["compare", str(a), str(b), "--tolerance", "0.1"]) == 0  # 5.6 % is within 10 %
    capsys.readouterr()


def test_a_threshold_failing_on_one_seed_in_b_only_is_a_regression(tmp_path):
    a = fake_run(tmp_path / "a", {0: metrics(score=0.6), 1: metrics(score=0.6)})
    b = fake_run(tmp_path / "b", {0: metrics(score=0.62), 1: metrics(score=0.49)})
    regressions = compare_paths(a, b, tolerance=0.5).regressions
    assert regressions == ["demo: threshold score >= 0.5 on seed 1: passed in A, fails in B (0.49 vs 0.5)"]


def test_timings_are_reported_not_judged_unless_asked(tmp_path, capsys):
    a = fake_run(tmp_path / "a", {0: {**metrics(ms=5.0), "wall": 2.0}, 1: metrics(ms=5.0)})
    b = fake_run(tmp_path / "b", {0: {**metrics(ms=11.0), "wall": 9.0}, 1: metrics(ms=5.5)})  # a busier machine
    assert main(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "timing (not judged)" in next(line for line in out.splitlines() if line.startswith("sim_ms_per_frame "))
    assert "timing (not judged)" in next(line for line in out.splitlines() if line.startswith("episode wall_s "))
    assert "no regressions" in out
    assert main(["compare", str(a), str(b), "--judge-timing"]) == 1
    out = capsys.readouterr().out
    assert "REGRESSION sim_ms_per_frame on seed 0: 5 -> 11 (+120.0%, lower is better)" in out
    assert "seed 1" not in out.split("REGRESSION sim_ms_per_frame on seed 0")[1]  # +10 % is within 0.5
    assert main(["compare", str(a), str(b), "--judge-timing", "--timing-tolerance", "2"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("b_name,b_changes,fragment", [
    ("other", {}, "different scenarios: A is 'demo', B is 'other'"),
    ("demo", {"kind": "sim_drive"}, "different scenarios: A is 'demo' (fake), B is 'demo' (sim_drive)"),
])
def test_two_runs_of_different_scenarios_are_an_error(tmp_path, capsys, b_name, b_changes, fragment):
    a = fake_run(tmp_path / "a", {0: metrics()})
    b = fake_run(tmp_path / "b", {0: metrics()}, name=b_name, **b_changes)
    assert main(["compare", str(a), str(b)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_the_quick_and_the_full_variant_are_not_compared(tmp_path, capsys):
    a = fake_run(tmp_path / "a", {0: metrics()})
    b = fake_run(tmp_path / "b", {0: metrics()})
    data = json.loads((b / "results.json").read_text())
    data["scenario"]["quick_variant"] = True
    write_json_atomic(b / "results.json", data)
    assert main(["compare", str(a), str(b)]) == 1
    assert "A is the full one, B the quick one" in capsys.readouterr().err


def test_sweeps_compare_the_scenarios_they_share(tmp_path, capsys):
    for side, score in (("a", 0.9), ("b", 0.7)):
        fake_run(tmp_path / side / "demo", {0: metrics(score=score), 1: metrics()})
    fake_run(tmp_path / "a" / "gone", {0: metrics()}, name="gone")
    fake_run(tmp_path / "b" / "new", {0: metrics()}, name="new")
    code = main(["compare", str(tmp_path / "a"), str(tmp_path / "b")])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "== demo" in out and "REGRESSION score on seed 0: 0.9 -> 0.7" in out
    assert "note: only in A (not compared): gone" in out and "note: only in B (not compared): new" in out
    assert "regression(s) in 1 scenario(s)" in out
    # a run against the sweep holding its scenario
    assert main(["compare", str(tmp_path / "a" / "demo"), str(tmp_path / "b")]) == 1
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "a" / "gone"), str(tmp_path / "b" / "new")]) == 1
    assert "different scenarios" in capsys.readouterr().err


def test_a_sweep_index_lists_its_folders_and_a_bad_one_is_named(tmp_path, capsys):
    fake_run(tmp_path / "a" / "demo", {0: metrics()})
    fake_run(tmp_path / "a" / "stray", {0: metrics()}, name="stray")  # not in the index: not compared
    write_json_atomic(tmp_path / "a" / "sweep.json", {"format": SWEEP_FORMAT, "quick": False,
                                                     "scenarios": [{"name": "demo", "folder": "demo"}]})
    comparison = compare_paths(tmp_path / "a", tmp_path / "a")
    assert [s.name for s in comparison.scenarios] == ["demo"] and not comparison.regressions
    write_json_atomic(tmp_path / "a" / "sweep.json", {"format": SWEEP_FORMAT, "scenarios": [{"folder": "../x"}]})
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "a")]) == 1
    err = capsys.readouterr().err
    assert "sweep.json" in err and "scenarios[0].folder='../x'" in err
    (tmp_path / "empty").mkdir()
    assert main(["compare", str(tmp_path / "empty"), str(tmp_path / "a")]) == 1
    assert "not a run or sweep folder" in capsys.readouterr().err
