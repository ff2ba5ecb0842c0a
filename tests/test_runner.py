"""The runner on a real episode kind (sim_drive in MuJoCo): ground truth, aggregation, resume, executors."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks.harness import registry
from benchmarks.harness.executors import ProcessExecutor
from benchmarks.harness.fileio import episode_dir
from benchmarks.harness.runner import failing_lines, run_scenario
from benchmarks.harness.trajectory import read_tum


def loop_floor(folder: Path) -> Path:
    """A 6 x 6 m room with a square loop tour (built by the simulator's own plan builder)."""
    from sim.floorplan import floorplan_to_dict
    from sim.world import box_room_plan

    data = floorplan_to_dict(box_room_plan(6.0, 6.0, name="loop_room"))
    data["routes"] = [{"name": "tour", "waypoints": [[1.5, 1.5], [4.5, 1.5], [4.5, 4.5], [1.5, 4.5]], "loop": True}]
    path = folder / "loop_room.json"
    path.write_text(json.dumps(data))
    return path


def drive_scenario(folder: Path, name: str = "drive", **changes) -> Path:
    data = {
        "description": "drive a square loop",
        "kind": "sim_drive",
        "tags": ["smoke"],
        "world": str(loop_floor(folder)),
        "route": "tour",
        "duration_s": 8,
        "sensors": {"forward": None, "laser": {}},
        "sim": {"people": False},
        "seeds": [0, 1],
        "metrics": {
            "distance_m": {"better": "none", "unit": "m"},
            "final_drift_m": {"better": "lower", "unit": "m"},
            "drift_pct": {"better": "lower", "unit": "%"},
            "odom_ate_rmse_m": {"better": "lower", "unit": "m"},
            "collisions": "lower",
            "sim_ms_per_frame": {"better": "lower", "timing": True},
        },
        "thresholds": [
            {"metric": "collisions", "op": "==", "value": 0},
            {"metric": "drift_pct", "op": "<=", "value": 10},
        ],
    }
    data.update(changes)
    path = folder / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def deterministic(results: dict) -> dict:
    """results.json without wall-clock quantities (episode wall times, timing metrics)."""
    timing = {n for n, spec in results["scenario"]["metrics"].items() if spec["timing"]}
    out = json.loads(json.dumps(results))
    for episode in out["episodes"]:
        episode.pop("wall_s")
        for name in timing:
            episode["metrics"].pop(name)
    for name in timing:
        out["aggregate"]["metrics"].pop(name)
    return out


def test_noise_free_odometry_reproduces_the_ground_truth_path(tmp_path):
    scenario = registry.load(str(drive_scenario(tmp_path, odometry_noise="none", duration_s=12)))
    metrics = run_scenario(scenario, tmp_path / "out", seeds=[0], progress=False, report=False).results["episodes"][0]["metrics"]
    assert metrics["distance_m"] > 3.0  # it really drove (0.4 m/s cruise, corners included)
    assert metrics["final_drift_m"] < 0.02
    assert metrics["odom_ate_rmse_m"] < 0.01
    assert metrics["collisions"] == 0


def test_default_noise_drifts_like_a_pioneer(tmp_path):
    scenario = registry.load(str(drive_scenario(tmp_path, duration_s=12)))
    results = run_scenario(scenario, tmp_path / "out", seeds=[0, 1], progress=False, report=False).results
    for episode in results["episodes"]:
        # ~2 % distance calibration error plus a few deg/min heading drift
        assert 0.3 < episode["metrics"]["drift_pct"] < 6.0
    truth = read_tum(episode_dir(tmp_path / "out", 0) / "groundtruth.tum")
    assert len(truth.t) == 121 and truth.t[-1] == pytest.approx(12.0)


@pytest.fixture(scope="module")
def three_seed_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("agg")
    thresholds = [
        {"metric": "collisions", "op": "==", "value": 0},
        {"metric": "drift_pct", "op": "<=", "value": 0.001},  # fails: real odometry drifts
        {"metric": "odom_ate_rmse_m", "op": "<=", "ref": "distance_m", "factor": 0.5},
        {"metric": "distance_m", "op": ">", "value": 1.0, "over": "mean"},
    ]
    scenario = registry.load(str(drive_scenario(folder, thresholds=thresholds, duration_s=6)))
    return scenario, run_scenario(scenario, folder / "out", seeds=[0, 1, 2], progress=False), folder / "out"


def test_aggregate_is_mean_std_min_max_over_episodes(three_seed_run):
    scenario, outcome, _ = three_seed_run
    results = outcome.results
    assert results["seeds"] == [0, 1, 2] and [e["seed"] for e in results["episodes"]] == [0, 1, 2]
    for name in scenario.metric_names:
        values = np.array([e["metrics"][name] for e in results["episodes"]], float)
        stats = results["aggregate"]["metrics"][name]
        assert stats == pytest.approx({"mean": values.mean(), "std": values.std(), "min": values.min(), "max": values.max(), "n": 3})
    drifts = [e["metrics"]["drift_pct"] for e in results["episodes"]]
    assert len(set(drifts)) == 3  # each seed draws its own odometry errors


def test_threshold_verdicts_and_failure_lines(three_seed_run):
    _, outcome, _ = three_seed_run
    verdicts = {t["label"]: t for t in outcome.results["aggregate"]["thresholds"]}
    assert verdicts["collisions == 0"]["passed"]
    drift = verdicts["drift_pct <= 0.001"]
    assert not drift["passed"] and drift["failed_seeds"] == [0, 1, 2]
    worst = max(e["metrics"]["drift_pct"] for e in outcome.results["episodes"])
    assert drift["value"] == pytest.approx(worst)
    assert verdicts["odom_ate_rmse_m <= 0.5 x distance_m"]["passed"]
    mean = verdicts["mean distance_m > 1"]
    assert mean["passed"] and mean["value"] == pytest.approx(outcome.results["aggregate"]["metrics"]["distance_m"]["mean"])
    assert not outcome.passed
    lines = failing_lines(outcome.results)
    assert len(lines) == 1 and lines[0].startswith("FAIL drift_pct <= 0.001") and "seeds 0, 1, 2" in lines[0]


def test_report_and_plots_are_written(three_seed_run):
    _, outcome, out = three_seed_run
    text = outcome.report_path.read_text()
    assert text.startswith("# drive: FAIL")
    # the thresholds table says on what each must hold and its verdict; the per-seed table shows each seed's
    assert "| `drift_pct <= 0.001` | every seed | **FAIL** |" in text and "## Episodes" in text
    assert "Thresholds per seed" in text
    names = {p.name for p in outcome.plots}
    assert {"map_seed-0000.png", "trajectory_error.png", "odometry_drift.png"} <= names
    for plot in outcome.plots:
        assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({plot.relative_to(out).as_posix()})" in text
    assert not list(out.rglob("*.tmp"))  # atomic writes leave no temporaries


def test_finished_episodes_are_reused_and_foreign_ones_rerun(three_seed_run, tmp_path):
    scenario, outcome, out = three_seed_run
    again = run_scenario(scenario, out, seeds=[0, 1, 2], progress=False, report=False)
    assert again.ran == [] and again.reused == [0, 1, 2]
    assert again.results == outcome.results
    # a half-written record and a record of another scenario are not 'finished'
    (episode_dir(out, 1) / "episode.json").write_text('{"format": "ratsim-episode/1", "seed"')
    record = json.loads((episode_dir(out, 2) / "episode.json").read_text())
    record["digest"] = "0" * 16
    (episode_dir(out, 2) / "episode.json").write_text(json.dumps(record))
    repaired = run_scenario(scenario, out, seeds=[0, 1, 2], progress=False, report=False)
    assert repaired.ran == [1, 2] and repaired.reused == [0]
    assert deterministic(repaired.results) == deterministic(outcome.results)


def test_local_and_process_pool_give_identical_results(three_seed_run, tmp_path):
    scenario, outcome, out = three_seed_run
    executor = ProcessExecutor(2)
    try:
        pooled = run_scenario(scenario, tmp_path / "pool", seeds=[0, 1, 2], executor=executor, progress=True, report=False)
    finally:
        executor.close()
    assert deterministic(pooled.results) == deterministic(outcome.results)
    for seed in (0, 1, 2):
        for name in ("groundtruth.tum", "odometry.tum"):
            assert (episode_dir(tmp_path / "pool", seed) / name).read_bytes() == (episode_dir(out, seed) / name).read_bytes()


def test_new_thresholds_rescore_finished_episodes_without_rerunning(three_seed_run):
    import dataclasses

    from benchmarks.harness.scenario import Threshold

    scenario, outcome, out = three_seed_run
    stricter = dataclasses.replace(scenario, thresholds=(Threshold("collisions", "<", 0.0),))
    rescored = run_scenario(stricter, out, seeds=[0, 1, 2], progress=False, report=False)
    assert rescored.ran == [] and rescored.reused == [0, 1, 2]
    assert [t["label"] for t in rescored.results["aggregate"]["thresholds"]] == ["collisions < 0"]
    assert not rescored.passed and rescored.results["episodes"][0]["thresholds"][0]["passed"] is False
    same = deterministic(rescored.results)["episodes"], deterministic(outcome.results)["episodes"]
    assert [e["metrics"] for e in same[0]] == [e["metrics"] for e in same[1]]


def test_a_killed_run_restarted_with_the_same_dir_gives_the_same_results(tmp_path):
    spec = drive_scenario(tmp_path, duration_s=120)
    command = [sys.executable, "-m", "benchmarks", "run", str(spec), "--seeds", "3", "--no-progress"]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    killed_dir = tmp_path / "killed"
    proc = subprocess.Popen(command + ["--out", str(killed_dir)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = episode_dir(killed_dir, 0) / "episode.json"
    deadline = time.monotonic() + 120
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert first.exists(), "the first episode never finished"
    assert not (killed_dir / "results.json").exists(), "the run finished before it could be killed"

    resumed = subprocess.run(command + ["--out", str(killed_dir)], env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    reused = int(resumed.stdout.split("reused ")[1].split(",")[0])
    assert 1 <= reused <= 2

    scenario = registry.load(str(spec))
    straight = run_scenario(scenario, tmp_path / "straight", seeds=[0, 1, 2], progress=False, report=False)
    resumed_results = json.loads((killed_dir / "results.json").read_text())
    assert deterministic(resumed_results) == deterministic(straight.results)


def test_generated_worlds_differ_per_seed_and_are_driven(tmp_path):
    spec = drive_scenario(tmp_path, world={"generated": True}, duration_s=4)
    scenario = registry.load(str(spec))
    assert scenario.generated_world
    outcome = run_scenario(scenario, tmp_path / "gen", seeds=[0, 1], progress=False, report=False)
    plans = [json.loads((episode_dir(tmp_path / "gen", s) / "floorplan.json").read_text()) for s in (0, 1)]
    assert plans[0]["walls"] != plans[1]["walls"]
    for episode in outcome.results["episodes"]:
        assert episode["metrics"]["distance_m"] > 0.5 and episode["metrics"]["collisions"] == 0


def _write_artifacts(folder: Path, recognise: bool) -> None:
    """A there-and-back drive along y = 0 (0 -> 20 m in 100 s, back by 200 s) and its 'map'.

    Experiences every 2 m on the way out; on the way back the map either re-activates the
    outgoing experience of each place (recognised) or makes new ones (not recognised).
    """
    from benchmarks.harness.trajectory import tum_text

    t = np.arange(0.0, 200.01, 0.5)
    x = np.where(t <= 100, 0.2 * t, 0.2 * (200 - t))
    truth = np.column_stack([x, np.zeros_like(x)])
    (folder / "groundtruth.tum").write_text(tum_text(t, truth, np.zeros_like(t)))
    out_nodes = [{"id": i, "x": 2.0 * i, "y": 0.0, "time": 10.0 * i} for i in range(11)]
    back_nodes = [] if recognise else [{"id": 11 + i, "x": 2.0 * i, "y": 0.001, "time": 200 - 10.0 * i} for i in range(11)]
    nodes = out_nodes + back_nodes
    active = np.rint(x / 2.0).astype(int)
    if not recognise:
        active = np.where(t > 100, 11 + active, active)
    node_xy = np.array([[n["x"], n["y"]] for n in nodes])
    (folder / "trajectory.tum").write_text(tum_text(t, node_xy[active], np.zeros_like(t)))
    (folder / "experience_map.json").write_text(json.dumps({"nodes": nodes, "links": []}))


@pytest.mark.parametrize("recognise,expected", [(True, 1), (False, 0)])
def test_revisit_recognition_from_artifacts(tmp_path, recognise, expected):
    from benchmarks.kinds.episodes import revisit_recognition

    _write_artifacts(tmp_path, recognise)
    places = np.array([[4.0, 0.0], [19.0, 0.0]])  # the far end is never left for a minute: no revisit
    result = revisit_recognition(tmp_path, places)
    assert result == {"revisits": 1, "revisits_recognised": expected}


def test_camera_video_has_every_frame_of_the_log(tmp_path):
    import cv2

    from benchmarks.kinds.episodes import write_camera_videos
    from sim.config import SimConfig
    from sim.recorder import record

    log = record(str(loop_floor(tmp_path)), tmp_path / "logs", 2.0, 0, SimConfig(people=False))
    (tmp_path / "out").mkdir()
    (video,) = write_camera_videos(log, tmp_path / "out", tmp_path, fps=10.0, scale=2)
    capture = cv2.VideoCapture(str(video))
    try:
        assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 21  # t = 0 plus 20 frames
        assert int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)) == 128
    finally:
        capture.release()


def test_the_progress_bar_names_what_the_kind_counts(capsys):
    from benchmarks.harness.runner import _Bars

    assert registry.kinds()["sim_drive"].progress_unit == "frames"
    assert registry.kinds()["delivery"].progress_unit == "deliveries"
    assert registry.kinds()["delivery_days"].progress_unit == "days"
    bars = _Bars(1, 0, "office-delivery-days", enabled=True, unit="days")
    bars.frames(0, 2, 8)
    bars.close()
    err = capsys.readouterr().err
    assert "seed 0 days" in err and "/8 " in err and "frames" not in err   # tqdm may redraw 2/8 later
