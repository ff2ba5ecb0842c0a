"""``ratsim slam`` on logs: what a folder holds decides what is run, damage is found (checksums by
default), and every bad option is one line naming the flag, file and field, before any work."""

import json
import shutil
import time
from dataclasses import replace

import numpy as np
import pytest

from benchmarks.cli import main
from sim.config import SimConfig, sensors_from_names
from sim.errors import LogFormatError
from sim.logs import FRAME_COLUMNS, LogReader
from sim.recorder import record
from sim.world import box_room_plan

CONFIG = replace(SimConfig(), sensors=sensors_from_names(["forward", "laser"]))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The folder ``ratsim record --out`` writes into, and the one log in it."""
    folder = tmp_path_factory.mktemp("rec")
    log = record(box_room_plan(width=6.0, depth=4.0), folder, 3.0, seed=1, config=CONFIG)
    return folder, log


@pytest.fixture
def copy(recorded, tmp_path):
    target = tmp_path / "log"
    shutil.copytree(recorded[1], target)
    return target


def _error(capsys, *argv) -> str:
    capsys.readouterr()
    assert main(["slam", *map(str, argv), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_the_folder_record_wrote_into_means_its_one_log(recorded, tmp_path, capsys):
    folder, log = recorded
    capsys.readouterr()
    assert main(["slam", str(folder), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    assert f"using the log {log}" in capsys.readouterr().err
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["frames"] == 31


def test_a_folder_of_several_logs_or_a_log_without_meta_says_what_it_found(recorded, tmp_path, capsys):
    _, log = recorded
    for name in ("a", "b"):
        shutil.copytree(log, tmp_path / "many" / name)
    err = _error(capsys, tmp_path / "many", "--out", tmp_path / "o")
    assert "holds 2 logs (a, b): name one of them" in err
    shutil.copytree(log, tmp_path / "nometa")
    (tmp_path / "nometa" / "meta.json").unlink()
    err = _error(capsys, tmp_path / "nometa", "--out", tmp_path / "o")
    assert "meta.json is missing" in err and "frames.f64" in err and "expected a ratsim log directory" in err
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    err = _error(capsys, tmp_path / "other", "--out", tmp_path / "o")
    assert "found notes.txt" in err and ".png" in err and "video" in err


def test_out_that_is_a_file_is_refused_before_the_work(recorded, tmp_path, capsys):
    _, log = recorded
    target = tmp_path / "taken"
    target.write_text("x")
    started = time.perf_counter()
    err = _error(capsys, log, "--out", target)
    assert "--out=" in err and "is a file" in err
    assert time.perf_counter() - started < 2.0  # no SLAM run first


def test_media_options_with_a_log_name_the_flag(recorded, tmp_path, capsys):
    _, log = recorded
    for flag, value in (("--odometry", "odo.csv"), ("--groundtruth", "gt.tum"), ("--fps", "5")):
        err = _error(capsys, log, "--out", tmp_path / "o", flag, value)
        assert err.startswith(f"ratsim slam: error: {flag}=") and "only for videos and image folders" in err
        assert "odometry_csv" not in err


def test_fps_must_be_positive(recorded, tmp_path, capsys):
    for fps in ("0", "-2", "nan", "inf"):
        err = _error(capsys, recorded[1], "--out", tmp_path / "o", "--fps", fps)
        assert "--fps=" in err and "finite positive" in err


def test_a_flipped_byte_is_found_by_default_and_skipped_with_no_verify(copy, tmp_path, capsys):
    camera = copy / "camera_forward.u8"
    data = bytearray(camera.read_bytes())
    data[len(data) // 2] ^= 0xFF
    camera.write_bytes(bytes(data))
    err = _error(capsys, copy, "--out", tmp_path / "o")
    assert "camera_forward.u8" in err and "checksum mismatch" in err
    assert not (tmp_path / "o").exists()
    capsys.readouterr()
    assert main(["slam", str(copy), "--out", str(tmp_path / "o"), "--no-verify", "--no-progress"]) == 0


def test_nan_in_frames_names_the_file_column_and_frame(copy):
    frames = np.fromfile(copy / "frames.f64", "<f8").reshape(-1, len(FRAME_COLUMNS))
    frames[7, FRAME_COLUMNS.index("v")] = np.nan
    frames.tofile(copy / "frames.f64")
    with pytest.raises(LogFormatError, match=r"frames\.f64: v=nan: not a finite number at frame 7"):
        LogReader(copy, verify=False)


def test_an_edited_frame_count_blames_meta_json(copy):
    meta = json.loads((copy / "meta.json").read_text())
    meta["frame_count"] += 5
    (copy / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(LogFormatError, match=r"meta\.json: frame_count=36: every stream holds 31 frames"):
        LogReader(copy, verify=False)
