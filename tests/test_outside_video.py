"""``ratsim slam VIDEO`` on a 320x240 video of a ratsim drive, scored against the drive's ground
truth: the default (camera_only, frames scaled to the presets' 48 rows) gets the map's scale
right, and ``--vo-scale`` calibrates visual odometry's distance from a known one."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from benchmarks.cli import main
from sim.config import CameraConfig, LaserConfig, SensorsConfig, SimConfig
from sim.logs import LogReader
from sim.recorder import record

DURATION_S = 60.0


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A 60 s drive of office_small's tour filmed at 320x240, its ground truth and its wheel odometry."""
    folder = tmp_path_factory.mktemp("video")
    sensors = SensorsConfig(forward=CameraConfig(width=320, height=240), panorama=None, ptz=None,
                            laser=LaserConfig(), sonar=None)
    log = record("office_small", folder, DURATION_S, 0, replace(SimConfig(), sensors=sensors), name="log")
    reader = LogReader(log)
    video = folder / "drive.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (320, 240), False)
    if not writer.isOpened():
        pytest.skip("no mp4 encoder in this OpenCV build")
    for image in reader.images("forward"):
        writer.write(np.ascontiguousarray(image))
    writer.release()
    gt = folder / "gt.tum"
    gt.write_text("".join(" ".join(f"{x:.6f}" for x in row) + "\n" for row in reader.groundtruth()))
    return folder, video, gt, log / "odometry.csv"


def _slam(capsys, *argv):
    capsys.readouterr()
    assert main(["slam", *map(str, argv), "--no-progress"]) == 0
    return json.loads(capsys.readouterr().out)


def test_video_without_odometry_maps_at_the_true_scale(drive, capsys):
    folder, video, gt, _ = drive
    m = _slam(capsys, video, "--out", folder / "vo", "--groundtruth", gt)
    assert m["frames"] == int(DURATION_S * 10) + 1
    assert 0.75 < m["map_scale"] < 1.33                 # the default preset drew it 12x too large
    assert 0.75 < m["vo_distance_m"] / m["gt_distance_m"] < 1.33
    assert m["false_loop_closures"] == 0
    assert m["ate_rmse_m"] < 0.1 * m["gt_distance_m"]


def test_vo_scale_calibrates_the_distance_from_a_known_one(drive, capsys):
    folder, video, gt, _ = drive
    first = _slam(capsys, video, "--out", folder / "a", "--groundtruth", gt)
    factor = first["gt_distance_m"] / first["vo_distance_m"]
    calibrated = _slam(capsys, video, "--out", folder / "b", "--groundtruth", gt, "--vo-scale", factor)
    assert calibrated["vo_distance_m"] == pytest.approx(first["gt_distance_m"], rel=0.05)


def test_video_with_its_wheel_odometry(drive, capsys):
    folder, video, gt, odometry = drive
    m = _slam(capsys, video, "--out", folder / "wheel", "--groundtruth", gt, "--odometry", odometry)
    assert "vo_distance_m" not in m
    assert 0.9 < m["map_scale"] < 1.1 and m["ate_rmse_m"] < 0.5


def test_odometry_of_another_span_or_a_wrong_fps_is_refused(drive, capsys):
    folder, video, _, odometry = drive
    capsys.readouterr()
    assert main(["slam", str(video), "--out", str(folder / "x"), "--odometry", str(odometry), "--fps", "20"]) == 1
    err = capsys.readouterr().err
    assert "odometry.csv" in err and "span 0 .. 30.00 s" in err and "about 10" in err
    assert not (folder / "x").exists()
