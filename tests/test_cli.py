"""The ratsim list / run / compare commands: outputs, exit codes, one-line errors."""

import json

import pytest

from benchmarks.harness import registry
from benchmarks.cli import main
from test_runner import drive_scenario


def one_line_error(capsys, argv, *fragments):
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 1, captured
    assert len(lines) == 1, captured.err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def test_list_shows_every_scenario_with_kind_tags_and_description(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in registry.scenario_names():
        scenario = registry.load(name)
        row = next(line for line in out.splitlines() if line.startswith(name + " "))
        assert scenario.kind in row and scenario.description in row and ",".join(scenario.tags) in row
    assert main(["list", "--tag", "smoke"]) == 0
    smoke = capsys.readouterr().out
    assert "sim-drive-smoke" in smoke and "office-loop " not in smoke


def test_unknown_scenario_lists_the_available_names(capsys, tmp_path):
    line = one_line_error(capsys, ["run", "office-lop", "--out", str(tmp_path)], "unknown scenario", "office-lop")
    for name in registry.scenario_names():
        assert name in line


@pytest.mark.parametrize(
    "extra,fragments",
    [
        (["--seeds", "0"], ["--seeds=0", "at least 1"]),
        (["--seeds", "two"], ["--seeds='two'", "integer"]),
        (["--seed", "-3"], ["--seed=-3"]),
        (["--seed", "1", "--seed", "1"], ["distinct"]),
        (["--workers", "0", "--executor", "process"], ["--workers=0"]),
        (["--workers", "2"], ["--workers=2", "local executor"]),
        (["--executor", "gpu"], ["--executor='gpu'", "local, process, ray"]),
    ],
)
def test_bad_option_values_are_one_line_errors(capsys, tmp_path, extra, fragments):
    one_line_error(capsys, ["run", "sim-drive-smoke", "--out", str(tmp_path / "o"), *extra], *fragments)


def test_missing_scenario_file_and_missing_quick_variant(capsys, tmp_path):
    one_line_error(capsys, ["run", str(tmp_path / "gone.json"), "--out", str(tmp_path)], "gone.json", "not found")
    spec = drive_scenario(tmp_path)
    one_line_error(capsys, ["run", str(spec), "--quick", "--out", str(tmp_path / "q")], "no quick variant")


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """A clean-odometry run and a default-noise run of the same drive (real episodes)."""
    folder = tmp_path_factory.mktemp("cli")
    (folder / "clean").mkdir()
    (folder / "noisy").mkdir()
    # one scenario ("drive") in two versions: compare refuses two different scenarios
    clean = drive_scenario(folder / "clean", "drive", odometry_noise="none", duration_s=6)
    noisy = drive_scenario(folder / "noisy", "drive", duration_s=6,
                           thresholds=[{"metric": "drift_pct", "op": "<=", "value": 0.5}])
    return folder, clean, noisy


def test_run_prints_where_report_and_plots_went_and_exits_by_thresholds(capsys, two_runs):
    folder, clean, noisy = two_runs
    assert main(["run", str(clean), "--out", str(folder / "a"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert f"report:  {folder / 'a' / 'report.md'}" in out and "plots:" in out and "PASS collisions == 0" in out
    assert main(["run", str(noisy), "--out", str(folder / "b"), "--no-progress", "--seed", "0", "--seed", "1"]) == 1
    out = capsys.readouterr().out
    assert "FAIL drift_pct <= 0.5" in out and "(seeds 0, 1)" in out
    results = json.loads((folder / "b" / "results.json").read_text())
    assert results["seeds"] == [0, 1] and not results["aggregate"]["passed"]


def test_compare_flags_regressions_by_each_metrics_better_direction(capsys, two_runs):
    folder, _, _ = two_runs
    if not (folder / "b" / "results.json").exists():
        pytest.skip("needs the runs of the previous test")
    assert main(["compare", str(folder / "a" / "results.json"), str(folder / "a" / "results.json")]) == 0
    assert "no regressions" in capsys.readouterr().out
    assert main(["compare", str(folder / "a" / "results.json"), str(folder / "b" / "results.json")]) == 1
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("drift_pct "))
    assert "REGRESSION" in row
    assert "REGRESSION odom_ate_rmse_m" in out
    assert "REGRESSION distance_m" not in out and "REGRESSION collisions" not in out  # unchanged ones
    # the other way round the noisy run is the baseline: drift got better, nothing regressed
    code = main(["compare", str(folder / "b"), str(folder / "a")])
    out = capsys.readouterr().out
    assert "better" in next(line for line in out.splitlines() if line.startswith("drift_pct "))
    assert code == 0, out


def test_compare_errors_are_one_line(capsys, tmp_path):
    one_line_error(capsys, ["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")], "a.json", "not found")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    one_line_error(capsys, ["compare", str(bad), str(bad)], "bad.json", "not valid JSON")
    other = tmp_path / "other.json"
    other.write_text('{"format": "something-else"}')
    one_line_error(capsys, ["compare", str(other), str(other)], "not a ratsim results file")
    one_line_error(capsys, ["compare", str(other), str(other), "--tolerance", "-1"], "--tolerance")


def test_a_reader_that_closes_the_pipe_ends_the_command_quietly():
    """``ratsim list | head -0``: no traceback, the shell tools' exit code for a closed pipe."""
    import subprocess
    import sys

    code = "import sys; from benchmarks.cli import main; sys.exit(main(['list']))"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the command has written anything
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=120) == 141, err
    assert err == "", err


def test_version_prints_the_installed_version(capsys):
    import importlib.metadata

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"ratsim {importlib.metadata.version('ratsim')}"


def test_list_shows_each_scenarios_expected_run_time(capsys):
    from benchmarks.cli.list import RUN_TIMES, format_duration

    main(["list"])
    out = capsys.readouterr().out
    assert "TIME full/quick" in out.splitlines()[0]
    for name, per_episode in RUN_TIMES.items():
        if name not in registry.scenario_names():
            continue
        scenario = registry.load(name)
        full = format_duration(per_episode["full"] * len(scenario.seeds)) if "full" in per_episode else "-"
        quick = format_duration(per_episode["quick"] * len(scenario.variant(True).seeds)) if "quick" in per_episode else "-"
        row = next(line for line in out.splitlines() if line.startswith(name + " "))
        assert f" {full} / {quick} " in row, row
    assert format_duration(45) == "45 s" and format_duration(594) == "9.9 min" and format_duration(9000) == "2.5 h"


@pytest.mark.parametrize(
    "extra,fragments",
    [
        (["--duration", "nan"], ["--duration='nan'", "finite positive"]),
        (["--duration", "inf"], ["--duration='inf'", "finite positive"]),
        (["--duration", "-4"], ["--duration='-4'"]),
        (["--seed", "-1"], ["--seed=-1", "non-negative"]),
        (["--seed", "x"], ["--seed='x'"]),
        (["--sensors", ",,"], ["--sensors"]),
    ],
)
def test_record_option_errors_are_one_line(capsys, tmp_path, extra, fragments):
    one_line_error(capsys, ["record", "office_small", "--out", str(tmp_path / "o"), "--no-progress", *extra], *fragments)
    assert not (tmp_path / "o").exists()


def test_record_into_a_file_is_one_line(capsys, tmp_path):
    target = tmp_path / "taken"
    target.write_text("x")
    one_line_error(capsys, ["record", "office_small", "--out", str(target), "--no-progress"], "--out=", "is a file")


def test_run_into_another_scenarios_out_needs_overwrite(capsys, tmp_path):
    first, second = drive_scenario(tmp_path, "first", duration_s=2), drive_scenario(tmp_path, "second", duration_s=2)
    out = tmp_path / "out"
    assert main(["run", str(first), "--out", str(out), "--no-progress", "--seed", "0"]) == 0
    capsys.readouterr()
    one_line_error(capsys, ["run", str(second), "--out", str(out), "--no-progress", "--seed", "0"],
                   "holds a run of first, not second", "--overwrite")
    assert main(["run", str(second), "--out", str(out), "--no-progress", "--seed", "0", "--overwrite"]) == 0
    assert json.loads((out / "results.json").read_text())["scenario"]["name"] == "second"


@pytest.mark.parametrize("change, fragments", [
    ({"sensors": {"forward": None, "laser": {"beams": -3}}}, ["sensors.laser.beams=-3", "must be > 0"]),
    ({"sim": {"timestep": "fast"}}, ["sim.timestep='fast'", "finite number"]),
    ({"sim": {"tymestep": 0.002}}, ["sim.tymestep", "unknown field"]),
])
def test_bad_sensor_and_sim_settings_in_a_scenario_name_the_file(capsys, tmp_path, change, fragments):
    spec = drive_scenario(tmp_path, "broken", **change)
    one_line_error(capsys, ["run", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], "broken.json", *fragments)
