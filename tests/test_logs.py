"""Logs: deterministic bytes, streaming read-back, atomic writes, clear errors on damage."""

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from benchmarks.cli import main as ratsim_main
from sim.config import SimConfig, sensors_from_names
from sim.errors import LogFormatError, SimError
from sim.floorplan import save_floorplan
from sim.logs import FORMAT, LogReader, LogWriter
from sim.recorder import record
from sim.world import box_room_plan

CONFIG = replace(SimConfig(), sensors=sensors_from_names(["forward", "panorama", "laser"]))


@pytest.fixture(scope="module")
def plan():
    return box_room_plan(width=7.0, depth=4.0, furniture=[{"id": "t", "type": "table", "pose": [3.5, 0.8, 0.0], "movable": True}])


@pytest.fixture(scope="module")
def log(plan, tmp_path_factory):
    return record(plan, tmp_path_factory.mktemp("logs"), 3.0, seed=5, config=CONFIG)


def _bytes(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def test_same_seed_gives_byte_identical_log(plan, log, tmp_path):
    again = record(plan, tmp_path, 3.0, seed=5, config=CONFIG)
    assert again.name == log.name
    assert _bytes(again) == _bytes(log)
    other = record(plan, tmp_path, 3.0, seed=6, config=CONFIG)
    assert _bytes(other)["odometry.csv"] != _bytes(log)["odometry.csv"]


def test_log_layout_and_text_formats(log):
    names = {p.name for p in log.iterdir()}
    assert {"meta.json", "groundtruth.tum", "odometry.csv", "frames.f64", "camera_forward.u8",
            "camera_panorama.u8", "laser.f32"} <= names
    meta = json.loads((log / "meta.json").read_text())
    assert meta["format"] == FORMAT and meta["seed"] == 5 and meta["floor"] == "box_room"
    assert meta["frame_count"] == 31 and meta["cameras"]["panorama"] == [32, 128]
    assert "mujoco" in meta["software"] and meta["config"]["odometry"]["distance_scale_error"] == 0.02
    gt = np.loadtxt(log / "groundtruth.tum")
    assert gt.shape == (31, 8)
    assert np.allclose(np.linalg.norm(gt[:, 4:], axis=1), 1.0, atol=1e-6)
    lines = (log / "odometry.csv").read_text().splitlines()
    assert lines[0] == "t,v,omega" and len(lines) == 31
    images = np.memmap(log / "camera_forward.u8", np.uint8, "r").reshape(-1, 48, 64)
    assert images.shape == (31, 48, 64)


def test_reader_streams_frames_in_order(plan, log):
    from sim.simulator import Simulator

    reader = LogReader(log)
    assert len(reader) == 31
    frames = list(reader)
    assert [round(f.t, 6) for f in frames] == [round(0.1 * i, 6) for i in range(31)]
    sim = Simulator(plan, CONFIG, seed=5)
    first = sim.reset()
    assert np.array_equal(frames[0].images["panorama"], first.images["panorama"])
    assert np.array_equal(frames[0].laser, first.laser)
    gt = reader.groundtruth()
    assert np.allclose(gt[:, 1], [f.x for f in frames], atol=1e-6)
    odo = reader.odometry()
    assert np.allclose(odo[:, 1], [f.v for f in frames[1:]], atol=1e-8)
    assert all(len(f.odometry) == 1 for f in frames[1:]) and len(frames[0].odometry) == 0
    assert frames[-1].x > frames[0].x + 0.3  # it drove the tour


@pytest.fixture
def damaged(log, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(log, copy)
    return copy


def test_truncated_stream_raises_naming_file(damaged):
    p = damaged / "camera_panorama.u8"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 100])
    with pytest.raises(LogFormatError, match="camera_panorama.u8"):
        LogReader(damaged)


def test_corrupt_bytes_fail_checksum(damaged):
    p = damaged / "laser.f32"
    data = bytearray(p.read_bytes())
    data[10] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match="laser.f32"):
        LogReader(damaged)
    LogReader(damaged, verify=False)  # sizes still match: readable without checksums


def test_missing_or_bad_meta(damaged):
    (damaged / "meta.json").write_text("{not json")
    with pytest.raises(LogFormatError, match="meta.json"):
        LogReader(damaged)
    (damaged / "meta.json").unlink()
    with pytest.raises(LogFormatError, match="meta.json"):
        LogReader(damaged)


def test_bad_odometry_line_raises_while_streaming(damaged):
    p = damaged / "odometry.csv"
    text = p.read_text().splitlines()
    t, v, w = text[3].split(",")
    text[3] = ",".join([t, "x" * len(v), w])  # same size: only parsing can notice
    p.write_text("\n".join(text) + "\n")
    with pytest.raises(LogFormatError, match="odometry.csv"):
        LogReader(damaged)  # the checksum does
    reader = LogReader(damaged, verify=False)
    with pytest.raises(LogFormatError, match="odometry.csv"):
        list(reader)


def test_unfinished_log_never_looks_finished(tmp_path):
    target = tmp_path / "log"
    with pytest.raises(RuntimeError):
        with LogWriter(target, {"floor": "x"}, {}, laser_beams=None):
            raise RuntimeError("killed")
    assert not target.exists() and list(tmp_path.iterdir()) == []
    writer = LogWriter(target, {"floor": "x"}, {})  # still running: only the partial name exists
    assert not target.exists() and any(".partial-" in p.name for p in tmp_path.iterdir())
    with pytest.raises(LogFormatError):
        LogReader(target)
    writer.close()
    assert len(LogReader(target)) == 0
    with pytest.raises(SimError):
        LogWriter(target, {}, {})


def test_cli_record_prints_log_path(plan, tmp_path, capsys):
    plan_file = save_floorplan(plan, tmp_path / "room.json")
    rc = ratsim_main(["record", str(plan_file), "--out", str(tmp_path / "out"), "--duration", "1", "--seed", "2",
                      "--sensors", "forward,laser", "--no-progress"])
    assert rc == 0
    printed = Path(capsys.readouterr().out.strip().splitlines()[-1])
    reader = LogReader(printed)
    assert len(reader) == 11 and set(reader.cameras) == {"forward"} and reader.seed == 2
    rc = ratsim_main(["record", str(plan_file), "--out", str(tmp_path / "out"), "--duration", "1", "--seed", "2",
                      "--sensors", "forward", "--no-progress"])
    assert rc == 1  # exists: a one-line error, not a traceback
