"""``ratsim video`` (an episode as an mp4: camera beside the top-down map) and ``ratsim floor show``."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks.harness import registry
from benchmarks.cli import main
from benchmarks.cli.video import PANEL_HEIGHT
from benchmarks.harness.runner import run_scenario
from sim.floorplan import resolve_floorplan_path
from sim.recorder import record

SCENARIOS = Path(__file__).resolve().parents[1] / "benchmarks" / "scenarios"


def _frames(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        out.append(frame)
    cap.release()
    return out


@pytest.fixture(scope="module")
def mapping_run(tmp_path_factory):
    """A 6 s office-loop episode on office_small that keeps its camera video."""
    folder = tmp_path_factory.mktemp("run")
    data = json.loads((SCENARIOS / "office-loop.json").read_text())
    data.pop("quick", None)
    data.update(world="office_small", duration_s=6, seeds=[0], params={"video": True})
    spec = folder / "short-loop.json"
    spec.write_text(json.dumps(data))
    run_scenario(registry.load(str(spec)), folder / "out", progress=False, report=False)
    return folder / "out"


def test_video_of_a_run_shows_camera_and_map(mapping_run, tmp_path, capsys):
    out = tmp_path / "episode.mp4"
    assert main(["video", str(mapping_run), "--out", str(out)]) == 0
    assert "(61 frames)" in capsys.readouterr().out
    frames = _frames(out)
    assert len(frames) == 61
    first, last = frames[0], frames[-1]
    assert first.shape[0] == PANEL_HEIGHT and first.shape[1] > 2 * PANEL_HEIGHT
    camera = PANEL_HEIGHT * 64 // 48
    # the map panel changes as the robot drives and the map grows; the camera panel shows the view
    assert np.abs(first[:, camera:].astype(int) - last[:, camera:].astype(int)).mean() > 0.1
    assert first[40:, :camera].std() > 5


def test_video_of_a_log_with_its_slam_map_and_every(tmp_path, capsys):
    log = record("office_small", tmp_path, 4.0, 0)
    assert main(["slam", str(log), "--out", str(tmp_path / "slam"), "--no-progress"]) == 0
    out = tmp_path / "log.mp4"
    assert main(["video", str(log), "--slam", str(tmp_path / "slam"), "--out", str(out), "--every", "2"]) == 0
    assert len(_frames(out)) == 21
    assert not list(tmp_path.glob(".*.tmp.mp4"))


def test_video_errors_are_one_line(mapping_run, tmp_path, capsys):
    cases = [
        (["video", str(mapping_run), "--out", str(tmp_path / "v.avi")], "must name an .mp4 file"),
        (["video", str(mapping_run), "--out", str(tmp_path / "v.mp4"), "--seed", "7"], "--seed='7': no finished episode"),
        (["video", str(mapping_run), "--out", str(tmp_path / "v.mp4"), "--every", "0"], "--every=0"),
        (["video", str(mapping_run), "--out", str(tmp_path / "v.mp4"), "--camera", "ptz"], "have forward"),
        (["video", str(tmp_path), "--out", str(tmp_path / "v.mp4")], "not a run folder"),
    ]
    for argv, fragment in cases:
        capsys.readouterr()
        assert main(argv) == 1
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and fragment in err, err


def test_floor_show_draws_a_plan_and_names_a_broken_one(tmp_path, capsys):
    out = tmp_path / "plan.png"
    assert main(["floor", "show", "office_small", "--out", str(out)]) == 0
    image = cv2.imread(str(out))
    assert image is not None and image.shape[1] > 800 and image.std() > 20
    broken = tmp_path / "edited.json"
    data = json.loads(resolve_floorplan_path("office_small").read_text())
    data["rooms"][0]["polygon"] = [[0, 0], [1, 0]]
    broken.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["floor", "show", str(broken), "--out", str(tmp_path / "b.png")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "edited.json" in err and "rooms[0]" in err, err
    assert not (tmp_path / "b.png").exists()
