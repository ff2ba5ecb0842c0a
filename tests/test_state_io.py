"""Saving and resuming: a resumed run gives exactly the outputs of an uninterrupted one; bad
files are StateFileErrors naming the file."""

import dataclasses
import json
import zipfile

import numpy as np
import pytest

from ratslam.config import PoseCellConfig, load_config
from ratslam.errors import StateFileError
from ratslam.state_io import load_state, read_header, save_state
from ratslam.system import RatSLAM

RADIUS, SPEED, DT, PLACES = 3.0, 0.4, 0.1, 75


def circle_run(system: RatSLAM, laps: float, rng: np.random.Generator, images: bool = False, start: int = 0,
               frames: int | None = None) -> None:
    """Drive a circle whose places each show one random texture, with biased odometry."""
    import math

    omega = SPEED / RADIUS
    n = int(laps * 2 * math.pi * RADIUS / SPEED / DT)
    textures = np.random.default_rng(99).integers(0, 255, size=(PLACES, 24, 32)).astype(np.uint8)
    for i in range(start, n if frames is None else start + frames):
        th = omega * i * DT
        system.on_odometry(SPEED * 1.02 + rng.normal(0, 0.01), omega + 0.003 + rng.normal(0, 0.01), DT)
        place = int(th / (2 * math.pi) * PLACES) % PLACES
        if images:
            system.on_image(textures[place], t=i * DT)
        else:
            system.on_view(place, 0.0, 1.0, t=i * DT)


def _config():
    return dataclasses.replace(load_config("indoor"), pose_cells=PoseCellConfig(dim_x=40, dim_y=40))


def _outputs(system: RatSLAM):
    return (system.frame_experiences, system.experience_map.poses.copy(), system.pose_cells.activity.copy(),
            system.counters(), system.experience_map.loop_closures)


def test_save_resume_equals_an_uninterrupted_run(tmp_path):
    import math

    total = int(1.3 * 2 * math.pi * RADIUS / SPEED / DT)
    half = total // 2
    full = RatSLAM(_config())
    circle_run(full, 1.3, np.random.default_rng(7), images=True)

    first = RatSLAM(_config())
    rng = np.random.default_rng(7)
    circle_run(first, 1.3, rng, images=True, frames=half)
    path = save_state(first, tmp_path / "map.npz")
    assert not list(tmp_path.glob("*.tmp"))
    resumed = load_state(path)
    circle_run(resumed, 1.3, rng, images=True, start=half, frames=total - half)

    a, b = _outputs(full), _outputs(resumed)
    assert a[0] == b[0]
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert a[3] == b[3] and a[4] == b[4]
    assert b[3]["loop_closures"] >= 1
    header = read_header(path)
    assert header["version"] == 1 and header["config"]["pose_cells"]["dim_x"] == 40


def test_corrupt_and_incompatible_files_are_state_file_errors(tmp_path):
    system = RatSLAM(_config())
    circle_run(system, 0.2, np.random.default_rng(0), images=True)
    good = save_state(system, tmp_path / "good.npz")

    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(StateFileError, match="truncated.npz"):
        load_state(truncated)

    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip at all")
    with pytest.raises(StateFileError, match="garbage.npz"):
        load_state(garbage)

    with pytest.raises(StateFileError, match="missing.npz"):
        load_state(tmp_path / "missing.npz")

    # a future version
    data = dict(np.load(good))
    header = json.loads(str(data["__header__"]))
    header["version"] = 99
    data["__header__"] = np.array(json.dumps(header))
    future = tmp_path / "future.npz"
    np.savez(future, **data)
    with pytest.raises(StateFileError) as info:
        load_state(future)
    assert info.value.field == "version" and info.value.value == 99

    # a config value out of range
    header["version"] = 1
    header["config"]["pose_cells"]["dim_x"] = -3
    data["__header__"] = np.array(json.dumps(header))
    badcfg = tmp_path / "badcfg.npz"
    np.savez(badcfg, **data)
    with pytest.raises(StateFileError, match="dim_x"):
        load_state(badcfg)

    # a missing array
    header["config"]["pose_cells"]["dim_x"] = 40
    data["__header__"] = np.array(json.dumps(header))
    del data["pose_cells/activity"]
    missing = tmp_path / "missing_entry.npz"
    np.savez(missing, **data)
    with pytest.raises(StateFileError, match="missing_entry.npz"):
        load_state(missing)
    assert zipfile.is_zipfile(good)


def test_without_frame_records_the_map_is_the_same_and_the_state_carries_none(tmp_path):
    """system.record_frames off (a robot that runs for days): the same map bit for bit, frames
    still counted, no per-frame record kept or saved; a saved state resumes exactly."""
    import math

    total = int(1.3 * 2 * math.pi * RADIUS / SPEED / DT)
    off = dataclasses.replace(_config(), system=dataclasses.replace(_config().system, record_frames=False))
    runs = []
    for config in (_config(), off):
        system = RatSLAM(config)
        circle_run(system, 1.3, np.random.default_rng(7), images=True)
        runs.append(system)
    kept, bare = runs
    assert np.array_equal(kept.experience_map.poses, bare.experience_map.poses)
    assert np.array_equal(kept.pose_cells.activity, bare.pose_cells.activity)
    assert kept.counters() == bare.counters() and bare.frames == total > 0
    assert len(kept.frame_times) == total and len(bare.frame_times) == 0 and bare.frame_map_poses().shape == (0, 3)
    assert bare.frame_ms().size == 0
    state = bare.state_dict()
    assert all(np.asarray(state[k]).size == 0 for k in ("system/frame_times", "system/frame_experiences",
                                                         "system/frame_offsets"))
    # resumed without records: exactly the run that went on
    first = RatSLAM(off)
    rng = np.random.default_rng(7)
    circle_run(first, 1.3, rng, images=True, frames=total // 2)
    resumed = load_state(save_state(first, tmp_path / "bare.npz"))
    circle_run(resumed, 1.3, rng, images=True, start=total // 2, frames=total - total // 2)
    assert np.array_equal(resumed.experience_map.poses, bare.experience_map.poses)
    assert resumed.counters() == bare.counters() and len(resumed.frame_times) == 0
    # a state with records loaded by a robot that keeps none drops them; the other way is an error
    dropped = RatSLAM(off)
    dropped.load_state_dict(kept.state_dict())
    assert len(dropped.frame_times) == 0 and dropped.frames == kept.frames
    with pytest.raises(ValueError, match="record_frames"):
        RatSLAM(_config()).load_state_dict(bare.state_dict())


def test_record_frames_is_checked():
    from ratslam.config import SystemConfig
    from ratslam.errors import ConfigError

    assert SystemConfig().record_frames is True
    with pytest.raises(ConfigError) as err:
        SystemConfig(record_frames="no")
    assert err.value.field == "record_frames"
