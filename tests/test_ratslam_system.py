"""The event-driven system on a closed-form world: a circular track whose places each show one
view. With biased odometry the map must close the loop, beat dead reckoning, make no false
closures; fed real images it runs the local view cells; bad input is an InputError."""

import dataclasses
import math

import numpy as np
import pytest

from ratslam.config import PoseCellConfig, RatSLAMConfig, load_config
from ratslam.errors import InputError
from ratslam.evaluation import ate_rmse, dead_reckoning
from ratslam.system import RatSLAM

RADIUS, SPEED, DT, PLACES = 3.0, 0.4, 0.1, 75


def circle_run(system: RatSLAM, laps: float, rng: np.random.Generator, images: bool = False, start: int = 0,
               frames: int | None = None):
    """Drive the circle; odometry 2 % long and 10 deg/min heading bias. Returns (gt, odometry)."""
    omega = SPEED / RADIUS
    n = int(laps * 2 * math.pi * RADIUS / SPEED / DT)
    gt, odo = [], []
    textures = np.random.default_rng(99).integers(0, 255, size=(PLACES, 24, 32)).astype(np.uint8)
    for i in range(start, n if frames is None else start + frames):
        th = omega * i * DT
        gt.append((RADIUS * math.sin(th), RADIUS - RADIUS * math.cos(th)))
        v = SPEED * 1.02 + rng.normal(0, 0.01)
        w = omega + math.radians(10) / 60 + rng.normal(0, 0.01)
        odo.append((i * DT + DT, v, w))
        system.on_odometry(v, w, DT)
        place = int(th / (2 * math.pi) * PLACES) % PLACES
        if images:
            system.on_image(textures[place], t=i * DT)
        else:
            system.on_view(place, 0.0, 1.0, t=i * DT)
    return np.array(gt), np.array(odo)


def small_config() -> RatSLAMConfig:
    return dataclasses.replace(RatSLAMConfig(), pose_cells=PoseCellConfig(dim_x=40, dim_y=40))


def test_loop_closes_map_beats_dead_reckoning_and_no_false_closures():
    system = RatSLAM(small_config())
    gt, odo = circle_run(system, 3.0, np.random.default_rng(0))
    est = system.experience_map.poses[np.array(system.frame_experiences)][:, :2]
    dr = dead_reckoning(odo[:, 0], odo[:, 1], odo[:, 2])
    assert system.n_loop_closures >= 1
    assert ate_rmse(est, gt) < 0.5 * ate_rmse(dr[:, :2], gt)
    # every closure joins the place the robot is at with one it saw before (same view)
    em = system.experience_map
    frame_of = {t: i for i, t in enumerate(system.frame_times)}
    for lc in em.loop_closures:
        now = gt[min(int(round(lc.time / DT)), len(gt) - 1)]
        then = gt[min(int(round(em.experience_times[lc.target] / DT)), len(gt) - 1)]
        assert np.hypot(*(now - then)) < 2.0
    # on the second and third laps the robot is in experiences of the first lap
    first_lap = int(2 * math.pi * RADIUS / SPEED / DT)
    later = np.array(system.frame_experiences[first_lap + 20:])
    assert np.mean(later < PLACES + 5) > 0.9
    assert frame_of  # frames were recorded with their times


def test_state_is_exposed():
    system = RatSLAM(small_config())
    circle_run(system, 0.3, np.random.default_rng(1))
    c = system.counters()
    assert c["frames"] == system.frames == c["odometry_events"]
    assert c["experiences"] == system.n_experiences >= 10 and c["links"] == system.n_experiences - 1
    assert system.active_experience == system.n_experiences - 1
    assert np.allclose(system.map_pose, system.experience_map.poses[-1])
    assert len(system.packet) == 3
    assert set(system.stage_ms()) == {"local_view", "visual_odometry", "pose_cells", "experience_map"}
    assert system.frame_ms().shape == (system.frames,)
    route = system.plan_to(0)
    assert route.experiences[0] == system.active_experience and route.experiences[-1] == 0


def test_real_local_view_cells_on_images():
    cfg = dataclasses.replace(load_config("indoor"), pose_cells=PoseCellConfig(dim_x=40, dim_y=40))
    system = RatSLAM(cfg)
    circle_run(system, 1.4, np.random.default_rng(2), images=True)
    assert PLACES * 0.8 <= system.n_templates <= PLACES * 1.3
    assert system.n_loop_closures >= 1


def test_visual_odometry_mode_drives_path_integration():
    cfg = load_config("camera_only", overrides={"pose_cells": {"dim_x": 30, "dim_y": 30}})
    system = RatSLAM(cfg)
    rng = np.random.default_rng(5)
    scene = rng.integers(0, 255, size=(48, 400)).astype(np.uint8)
    for i in range(20):                                    # the camera pans right: content moves left
        system.on_image(scene[:, 2 * i: 2 * i + 64], t=0.1 * i)
    assert system.odometry_events == 19
    assert system.frames == 20


def test_bad_input_is_an_input_error():
    system = RatSLAM(small_config())
    for args in ((float("nan"), 0.0, 0.1), (0.1, float("inf"), 0.1), (0.1, 0.0, -1.0), (0.1, 0.0, 5.0)):
        with pytest.raises(InputError):
            system.on_odometry(*args)
    with pytest.raises(InputError):
        system.on_view(-1)
    with pytest.raises(InputError):
        system.on_image(np.zeros(5), t=0.0)
    with pytest.raises(InputError):
        system.on_image(np.zeros((10, 10)), t=float("nan"))


def test_presets_load_and_bad_config_names_file_field_value(tmp_path):
    import json

    from ratslam.config import config_from_dict, preset_names
    from ratslam.errors import ConfigError

    assert {"indoor", "panoramic", "camera_only"} <= set(preset_names())
    assert load_config("indoor").local_view.matcher == "sad"
    assert load_config("panoramic").local_view.matcher == "fft"
    cam = load_config("camera_only")
    assert cam.local_view.matcher == "scanline" and cam.system.odometry == "visual"
    # defaults live once: a preset only overrides
    assert load_config("indoor").pose_cells.exc_size == PoseCellConfig().exc_size
    cfg = load_config("indoor")
    assert config_from_dict(cfg.to_dict()) == cfg
    # an optional field (``int | None``) takes null from a file; a field that is not optional does not
    assert config_from_dict({"visual_odometry": {"profile_width": None}}).visual_odometry.profile_width is None
    with pytest.raises(ConfigError) as info:
        config_from_dict({"visual_odometry": {"max_shift": None}})
    assert info.value.field == "visual_odometry.max_shift"
    cases = [
        ({"pose_cells": {"dim_xy": 30}}, "pose_cells.dim_xy", 30),
        ({"pose_cells": {"dim_x": 2}}, "pose_cells.dim_x", 2),
        ({"experience_map": {"correction": 1.5}}, "experience_map.correction", 1.5),
        ({"local_view": {"matcher": "orb"}}, "local_view.matcher", "orb"),
        ({"posecells": {}}, "posecells", {}),
        ({"pose_cells": {"dim_x": "big"}}, "pose_cells.dim_x", "big"),
    ]
    for data, field, value in cases:
        path = tmp_path / "c.json"
        path.write_text(json.dumps(data))
        with pytest.raises(ConfigError) as info:
            load_config("indoor", path)
        assert info.value.file == str(path) and info.value.field == field and info.value.value == value
    with pytest.raises(ConfigError, match="unknown preset"):
        load_config("nowhere")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ConfigError, match="broken.json"):
        load_config(str(tmp_path / "broken.json"))


def test_relocalise_moves_the_map_and_the_pose_cells_to_the_named_experience():
    """Half a lap, then another sensor says the robot is beside the first experience: the map
    pose is that experience's composed with the offset, the pose-cell peak sits at its cells
    (shifted by the offset), no link is made, and the next view at that place re-enters it."""
    system = RatSLAM(small_config())
    circle_run(system, 0.5, np.random.default_rng(0))
    em = system.experience_map
    links = em.n_links
    offset = np.array([0.1, 0.0, 0.0])
    system.relocalise(0, offset)
    assert system.active_experience == 0 and em.n_links == links
    x, y, th = em.poses[0]
    assert np.allclose(system.robot_map_pose[:2], [x + 0.1 * math.cos(th), y + 0.1 * math.sin(th)])
    want = np.array(em.cell_near(0, offset))
    n = np.array(system.pose_cells.shape, float)
    assert np.all(np.abs((np.array(system.packet) - want + n / 2) % n - n / 2) <= 0.5)
    system.on_view(int(em.templates[0]), 0.0, 1.0, t=100.0)
    assert system.active_experience == 0


def test_view_anchored_loop_closures_give_a_better_map_than_the_drifted_packets_offset():
    """Three laps of the biased circle: the first closure comes after a whole lap of path
    integration, so the pose-cell packet's offset from the first experience is drift. With
    closure_anchor_distance_m the closure places the robot on the recognised experience and
    moves the packet there: the map's error is lower than with the packet's offset, at every
    seed, and the packet sits on the experience's cells right after the closure."""
    from ratslam.config import ExperienceMapConfig

    anchored = dataclasses.replace(small_config(), experience_map=ExperienceMapConfig(closure_anchor_distance_m=1.0))
    first_lap = int(2 * math.pi * RADIUS / SPEED / DT)
    for seed in (0, 1, 2):
        errors = []
        for config in (small_config(), anchored):
            system = RatSLAM(config)
            gt, _ = circle_run(system, 3.0, np.random.default_rng(seed))
            est = system.experience_map.poses[np.array(system.frame_experiences)][:, :2]
            errors.append(ate_rmse(est, gt))
        assert system.experience_map.anchored_closures >= 1
        assert errors[1] < errors[0], (seed, errors)
    # stop at the first closure: the packet was moved onto the recognised experience's cells
    system = RatSLAM(anchored)
    rng = np.random.default_rng(0)
    em = system.experience_map
    i = 0
    while not em.loop_closures:
        circle_run(system, 3.0, rng, start=i, frames=1)
        i += 1
    assert i > first_lap * 0.9 and em.anchored_closures == 1
    target = em.loop_closures[0].target
    n = np.array(system.pose_cells.shape, float)
    delta = (np.array(system.packet) - em.cells[target] + n / 2) % n - n / 2
    assert np.all(np.abs(delta[:2]) < 0.5)
