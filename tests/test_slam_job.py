"""``ratsim slam`` on data from outside the simulator: an image folder with an odometry CSV and
a ground-truth TUM file, a video without odometry (visual odometry), and bad input."""

import json
import math

import cv2
import numpy as np
import pytest

from benchmarks.cli import main
from benchmarks.harness.errors import UsageError
from benchmarks.kinds.slam_job import read_odometry_csv, run_slam
from ratslam.tum import write_tum

PLACES, RADIUS, SPEED, DT = 40, 2.0, 0.4, 0.1


def _circle_data(folder, laps=3.0):
    textures = np.random.default_rng(5).integers(0, 255, size=(PLACES, 24, 32)).astype(np.uint8)
    omega = SPEED / RADIUS
    n = int(laps * 2 * math.pi * RADIUS / SPEED / DT)
    (folder / "images").mkdir()
    rows, gt = ["t,v,omega"], []
    for i in range(n):
        th = omega * i * DT
        place = int(th / (2 * math.pi) * PLACES) % PLACES
        cv2.imwrite(str(folder / "images" / f"{i:05d}.png"), textures[place])
        rows.append(f"{i * DT:.3f},{SPEED * 1.05:.5f},{omega + 0.006:.5f}")
        gt.append((RADIUS * math.sin(th), RADIUS - RADIUS * math.cos(th), th))
    (folder / "odometry.csv").write_text("\n".join(rows) + "\n")
    write_tum(folder / "gt.tum", np.arange(n) * DT, np.array(gt))
    return n


def test_image_folder_with_odometry_and_groundtruth(tmp_path):
    n = _circle_data(tmp_path)
    out = tmp_path / "out"
    overrides = {"pose_cells": {"dim_x": 40, "dim_y": 40}}
    m = run_slam(tmp_path / "images", out, preset="indoor", config_overrides=overrides,
                 odometry_csv=tmp_path / "odometry.csv", groundtruth=tmp_path / "gt.tum", fps=10.0)
    assert m["frames"] == n and m["loop_closures"] >= 1 and m["false_loop_closures"] == 0
    assert m["ate_rmse_m"] < m["odom_ate_rmse_m"]
    for name in ("metrics.json", "trajectory.tum", "experience_map.json", "map.png"):
        assert (out / name).is_file()
    emap = json.loads((out / "experience_map.json").read_text())
    assert len(emap["nodes"]) == m["experiences"] and len(emap["links"]) == m["links"]
    assert {"x", "y", "theta", "template"} <= set(emap["nodes"][0])
    assert {"d", "heading", "facing", "dt"} <= set(emap["links"][0])
    assert len((out / "trajectory.tum").read_text().splitlines()) == n + 1     # header + one per frame


def test_video_without_odometry_uses_visual_odometry(tmp_path):
    rng = np.random.default_rng(0)
    scene = cv2.GaussianBlur(rng.integers(0, 255, size=(48, 600)).astype(np.uint8), (5, 5), 0)
    path = tmp_path / "pan.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48), False)
    if not writer.isOpened():
        pytest.skip("no video encoder in this OpenCV build")
    for i in range(40):
        writer.write(np.ascontiguousarray(scene[:, 3 * i: 3 * i + 64]))
    writer.release()
    out = tmp_path / "out"
    code = main(["slam", str(path), "--out", str(out), "--preset", "camera_only", "--no-progress",
                 "--config", str(_small_config(tmp_path))])
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["frames"] == 40 and m["experiences"] >= 1
    assert "ate_rmse_m" not in m                       # no ground truth given


def _small_config(tmp_path):
    p = tmp_path / "small.json"
    p.write_text(json.dumps({"pose_cells": {"dim_x": 30, "dim_y": 30}}))
    return p


def test_bad_sources_and_files(tmp_path, capsys):
    with pytest.raises(UsageError):
        run_slam(tmp_path, tmp_path / "out")                       # an empty folder
    bad = tmp_path / "odo.csv"
    bad.write_text("t,v,omega\n0,1\n")
    with pytest.raises(UsageError, match="line 2"):
        read_odometry_csv(bad)
    cfg = tmp_path / "bad.json"
    cfg.write_text(json.dumps({"pose_cells": {"dim_x": 3}}))
    assert main(["slam", str(tmp_path), "--out", str(tmp_path / "o"), "--config", str(cfg)]) == 1
    err = capsys.readouterr().err
    assert "bad.json" in err and "pose_cells.dim_x" in err


def test_revisits_count_each_return_to_a_repeated_waypoint_once():
    from benchmarks.kinds.slam_job import distinct_places, place_revisits

    # out along x to (10, 0) and back, twice; the route lists (5, 0) twice (out and back)
    t = np.arange(0.0, 400.0, 0.5)
    x = 10.0 * np.abs(((t / 100.0) % 2.0) - 1.0)
    xy = np.column_stack([10.0 - x, np.zeros_like(x)])
    places = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [5.0, 0.0], [5.3, 0.0]])
    assert distinct_places(places, 1.0).tolist() == [0, 1, 2]
    events = place_revisits(t, xy, places, 1.0, 60.0)
    # (0,0) at t=0, 200, 390-400: two returns; (10,0) at 100, 300: one;
    # (5,0) at 50, 150, 250, 350: returns 150 (100 s after 50), 250, 350
    per_place = {k: sum(1 for e in events if e[0] == k) for k in (0, 1, 2)}
    assert per_place == {0: 2, 1: 3, 2: 1}
    assert all(t[b] - t[a] <= 20.0 for _, a, b in events)   # 2 m of path at 0.1 m/s
