"""Visual odometry from scanline profiles: known shifts, identical frames, state, errors."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from scipy import ndimage

from ratslam.errors import ConfigError, InputError, StateFileError
from ratslam.visual_odometry import VisualOdometry, VisualOdometryConfig, best_shift


def world(seed: int, shape: tuple[int, int] = (120, 900)) -> np.ndarray:
    """A wide scene with mostly vertical structure (like building edges and poles)."""
    rng = np.random.default_rng(seed)
    img = ndimage.gaussian_filter(rng.random(shape), (8.0, 2.0))
    return (img - img.min()) / (img.max() - img.min())


def test_best_shift_recovers_integer_and_subpixel_shifts():
    rng = np.random.default_rng(0)
    base = ndimage.gaussian_filter1d(rng.random(400), 3.0)
    for d in (-17, -3, 0, 1, 9, 30):
        shift, err = best_shift(base[50:250], base[50 - d:250 - d], 40)
        assert shift == pytest.approx(d, abs=0.05) and err < 1e-9
    # half-pixel: linear interpolation of a smooth profile
    x = np.arange(400.0)
    moved = np.interp(x - 2.5, x, base)
    shift, _ = best_shift(base[50:250], moved[50:250], 10)
    assert shift == pytest.approx(2.5, abs=0.2)


def test_rotation_from_known_profile_shift():
    scene = world(1)
    cfg = VisualOdometryConfig(fov_deg=60.0, max_shift=40, profile_width=None)
    vo = VisualOdometry(cfg)
    width = 320
    dt = 0.1
    scene = (scene * 255).astype(np.uint8)
    assert vo.on_image(scene[:, 300:300 + width], dt) == (0.0, 0.0)  # first frame
    x = 300
    for move in (5, -12, 0, 30, -1):
        # turning counter-clockwise moves the scene right in the image
        x -= move
        v, omega = vo.on_image(scene[:, x:x + width], dt)
        expected = move * math.radians(60.0) / width / dt
        assert omega == pytest.approx(expected, abs=0.1 * math.radians(60.0) / width / dt)
        assert v < 0.05 * cfg.vtrans_max  # a pure turn is almost no translation


def pinhole_view(texture: np.ndarray, heading: float, fov: float, width: int) -> np.ndarray:
    """A pinhole camera image of a cylinder textured by ``texture`` (columns = equal azimuth steps).

    ``heading`` is counter-clockwise; texture column angles grow clockwise (to the right).
    """
    u = (np.arange(width) + 0.5) / width
    right_angle = np.arctan((2 * u - 1) * math.tan(fov / 2))
    alpha = (-heading + right_angle) % (2 * math.pi)
    cols = alpha / (2 * math.pi) * texture.shape[1]
    x = np.arange(texture.shape[1] + 1)
    wrapped = np.concatenate([texture, texture[:, :1]], axis=1)
    return np.stack([np.interp(cols, x, row) for row in wrapped])


def test_pinhole_resampling_recovers_large_turns_of_a_wide_camera():
    rng = np.random.default_rng(11)
    texture = ndimage.gaussian_filter(rng.random((40, 3600)), (6.0, 3.0), mode="wrap")
    fov = math.radians(90.0)
    exact = VisualOdometry(VisualOdometryConfig(fov_deg=90.0, profile_width=128, max_shift=30, pinhole=True))
    linear = VisualOdometry(VisualOdometryConfig(fov_deg=90.0, profile_width=128, max_shift=30))
    heading = 0.3
    for vo in (exact, linear):
        vo.on_image(pinhole_view(texture, heading, fov, 512), 0.1)
    turn = math.radians(12.0)
    frame = pinhole_view(texture, heading + turn, fov, 512)
    _, w_exact = exact.on_image(frame, 0.1)
    _, w_linear = linear.on_image(frame, 0.1)
    assert w_exact * 0.1 == pytest.approx(turn, rel=0.03)
    assert abs(w_linear * 0.1 - turn) > abs(w_exact * 0.1 - turn)  # the linear mapping is biased


def test_identical_frames_give_zero_motion():
    vo = VisualOdometry(VisualOdometryConfig())
    img = world(2)[:, :320]
    vo.on_image(img, 0.1)
    for _ in range(3):
        assert vo.on_image(img, 0.1) == (0.0, 0.0)


def test_translation_grows_with_residual_and_is_clipped():
    scene = world(3)
    cfg = VisualOdometryConfig(vtrans_scaling=10.0, vtrans_max=1.5)
    speeds = []
    for zoom in (1.0, 1.02, 1.06):
        vo = VisualOdometry(cfg)
        vo.on_image(scene[:, 100:420], 0.1)
        # moving forward expands the lower (near) part of the image about its centre
        zoomed = ndimage.zoom(scene[:, 100:420], (1.0, zoom), order=1)
        off = (zoomed.shape[1] - 320) // 2
        speeds.append(vo.on_image(zoomed[:, off:off + 320], 0.1)[0])
    assert speeds[0] == 0.0 and 0.0 < speeds[1] <= speeds[2] <= 1.5
    vo = VisualOdometry(VisualOdometryConfig(vtrans_scaling=1e6, vtrans_max=1.5))
    vo.on_image(scene[:, :320], 0.1)
    assert vo.on_image(world(4)[:, :320], 0.1)[0] == 1.5


def test_rgb_input_and_dt_scaling():
    scene = world(5)
    rgb = np.repeat((scene[..., None] * 255).astype(np.uint8), 3, axis=2)
    a, b = VisualOdometry(VisualOdometryConfig()), VisualOdometry(VisualOdometryConfig())
    a.on_image(rgb[:, 200:520], 0.1)
    b.on_image(rgb[:, 200:520], 0.2)
    _, wa = a.on_image(rgb[:, 196:516], 0.1)
    _, wb = b.on_image(rgb[:, 196:516], 0.2)
    assert wa > 0 and wa == pytest.approx(2 * wb)


def test_state_round_trip_gives_identical_outputs():
    scene = world(6)
    frames = [scene[:, x:x + 320] for x in (300, 296, 290, 291, 280, 284, 300, 310)]
    whole = VisualOdometry(VisualOdometryConfig())
    expected = [whole.on_image(f, 0.1) for f in frames]
    first = VisualOdometry(VisualOdometryConfig())
    for f in frames[:4]:
        first.on_image(f, 0.1)
    buffer = io.BytesIO()
    np.savez(buffer, **first.state_dict())
    buffer.seek(0)
    resumed = VisualOdometry(VisualOdometryConfig())
    resumed.load_state_dict(dict(np.load(buffer, allow_pickle=False)))
    assert [resumed.on_image(f, 0.1) for f in frames[4:]] == expected[4:]
    fresh = VisualOdometry(VisualOdometryConfig())
    fresh.load_state_dict(VisualOdometry(VisualOdometryConfig()).state_dict())
    assert fresh.on_image(frames[0], 0.1) == (0.0, 0.0)
    with pytest.raises(StateFileError):
        fresh.load_state_dict({**first.state_dict(), "version": np.int64(7)})
    with pytest.raises(StateFileError):
        fresh.load_state_dict({**first.state_dict(), "prev_rotation": np.zeros(5)})


@pytest.mark.parametrize("image, dt, field", [
    (np.full((60, 320), np.nan), 0.1, "image"),
    (np.zeros((60, 320, 5)), 0.1, "image.shape"),
    (np.zeros((60, 320), np.int32), 0.1, "image.dtype"),
    (np.zeros((60, 50)), 0.1, "image.shape"),  # too narrow for 40-column shifts
    (np.zeros((60, 320)), 0.0, "dt"),
    (np.zeros((60, 320)), float("nan"), "dt"),
])
def test_bad_input_raises_input_error(image, dt, field):
    with pytest.raises(InputError) as err:
        VisualOdometry(VisualOdometryConfig()).on_image(image, dt)
    assert err.value.field == field


def test_frame_size_change_is_an_input_error():
    vo = VisualOdometry(VisualOdometryConfig())
    vo.on_image(np.zeros((60, 320)), 0.1)
    with pytest.raises(InputError) as err:
        vo.on_image(np.zeros((60, 300)), 0.1)
    assert err.value.field == "image.shape"


@pytest.mark.parametrize("kwargs, field", [
    ({"fov_deg": 0}, "fov_deg"),
    ({"rotation_region": (0.0, 1.0, 0.6, 0.2)}, "rotation_region"),
    ({"profile_width": 50, "max_shift": 25}, "max_shift"),
    ({"max_shift": 0}, "max_shift"),
    ({"vtrans_scaling": -1.0}, "vtrans_scaling"),
    ({"vtrans_max": float("inf")}, "vtrans_max"),
])
def test_bad_config_raises_config_error(kwargs, field):
    with pytest.raises(ConfigError) as err:
        VisualOdometryConfig(**kwargs)
    assert err.value.field == field


def test_rotation_of_the_rendered_robot_turning_in_place():
    """Ground truth from the simulator: known turns of the forward camera in office_small."""
    pytest.importorskip("mujoco")
    from sim.config import CameraConfig, SensorsConfig, SimConfig
    from sim.simulator import Simulator
    from sim.world import start_pose

    cfg = SimConfig(sensors=SensorsConfig(forward=CameraConfig(), laser=None), people=False, door_schedule=False)
    sim = Simulator("office_small", cfg, seed=0)
    try:
        x, y, th = start_pose(sim.plan)
        hfov = 2 * math.degrees(math.atan(math.tan(math.radians(CameraConfig().fovy_deg / 2))
                                          * CameraConfig().width / CameraConfig().height))
        vo = VisualOdometry(VisualOdometryConfig(fov_deg=hfov))
        turns = np.random.default_rng(15).uniform(-math.radians(8), math.radians(8), 30)
        vo.on_image(sim.set_pose(x, y, th).images["forward"], 0.1)
        estimated = []
        for turn in turns:
            th += turn
            estimated.append(vo.on_image(sim.set_pose(x, y, th).images["forward"], 0.1)[1] * 0.1)
        err = np.degrees(np.abs(np.array(estimated) - turns))
        assert np.median(err) < 0.5 and err.max() < 2.0, err
        assert abs(np.degrees(np.sum(estimated) - np.sum(turns))) < 3.0  # little heading drift
        assert vo.on_image(sim.set_pose(x, y, th).images["forward"], 0.1) == (0.0, 0.0)
    finally:
        sim.close()


def _floor_image(position_m: float, f_px: float = 58.0, height_m: float = 0.45, rows: int = 48,
                 cols: int = 64, supersample: int = 16) -> np.ndarray:
    """A level pinhole camera over a floor striped across the direction of travel, the robot at
    ``position_m``: row u (px below the horizon) sees the floor point X = position + f h / u."""
    y = (np.arange(rows * supersample) + 0.5) / supersample          # sub-row centres
    u = y - rows / 2.0
    z = np.where(u > 0, f_px * height_m / np.maximum(u, 1e-9), np.inf) + position_m
    inv = np.where(np.isfinite(z), 1.0 / z, 0.0)
    stripes = 0.5 + 0.3 * np.sin(2.0 * np.pi * inv / 0.35)           # texture in 1/Z: smooth rows
    value = np.where(u > 0, stripes, 0.6).reshape(rows, supersample).mean(axis=1)
    return np.repeat(value[:, None], cols, axis=1).astype(np.float32)


def test_floor_flow_measures_the_distance_advanced():
    cfg = VisualOdometryConfig(translation="floor_flow", floor_scale=58.0 * 0.45, vtrans_max=5.0)
    for advance in (0.0, 0.02, 0.04, 0.06):
        vo = VisualOdometry(cfg)
        vo.on_image(_floor_image(1.0), 0.1)
        v, omega = vo.on_image(_floor_image(1.0 + advance), 0.1)
        assert v * 0.1 == pytest.approx(advance, abs=0.1 * advance + 0.002)
        assert omega == pytest.approx(0.0, abs=1e-9)
    # state round trip keeps the floor profile
    vo = VisualOdometry(cfg)
    vo.on_image(_floor_image(1.0), 0.1)
    other = VisualOdometry(cfg)
    other.load_state_dict(vo.state_dict())
    assert other.on_image(_floor_image(1.04), 0.1) == vo.on_image(_floor_image(1.04), 0.1)


def _road_image(position_m: float, f_px: float = 51.5, height_m: float = 1.5, rows: int = 48, cols: int = 64,
                supersample: int = 32) -> np.ndarray:
    """A level roof camera over a road whose shade varies along it (seeded random knots 0.6 m
    apart, no period a shift could alias with), the car at ``position_m``."""
    y = (np.arange(rows * supersample) + 0.5) / supersample
    u = y - rows / 2.0
    x = np.where(u > 0, f_px * height_m / np.maximum(u, 1e-9), 1e6) + position_m
    knots = np.random.default_rng(3).uniform(0.3, 0.6, 700)
    bands = np.interp(x, np.arange(700) * 0.6, knots)
    value = np.where(u > 0, bands, 0.8).reshape(rows, supersample).mean(axis=1)
    return np.repeat(value[:, None], cols, axis=1).astype(np.float32)


def test_the_exact_floor_warp_reads_a_cars_speed_where_the_quadratic_one_falls_short():
    """At traffic speed the car covers 1-2 m a frame: u -> u / (1 + k u) is the pinhole's own
    map and recovers the advance; the first-order u -> u - k u^2 reads it short."""
    common = dict(translation="floor_flow", floor_scale=51.5 * 1.5, vtrans_max=30.0, floor_top=0.6,
                  floor_k_min=-0.004, floor_k_max=0.04, floor_k_steps=89)
    exact = VisualOdometryConfig(floor_warp="exact", **common)
    quadratic = VisualOdometryConfig(**common)
    for advance in (0.5, 1.0, 1.5):
        read = {}
        for name, cfg in (("exact", exact), ("quadratic", quadratic)):
            vo = VisualOdometry(cfg)
            vo.on_image(_road_image(5.0), 0.1)
            read[name] = vo.on_image(_road_image(5.0 + advance), 0.1)[0] * 0.1
        assert read["exact"] == pytest.approx(advance, rel=0.06), read
        if advance >= 1.0:
            assert read["quadratic"] < 0.9 * advance, read
    # floor_columns keeps the middle of the image: a verge that changes at the sides is not read
    cfg = VisualOdometryConfig(floor_warp="exact", floor_columns=(0.25, 0.75), **common)
    vo = VisualOdometry(cfg)
    first = _road_image(5.0)
    first[:, :10] = 0.0
    vo.on_image(first, 0.1)
    second = _road_image(6.0)
    second[:, :10] = 1.0
    assert vo.on_image(second, 0.1)[0] * 0.1 == pytest.approx(1.0, rel=0.06)


@pytest.mark.parametrize("kwargs, field", [
    ({"floor_warp": "cubic"}, "floor_warp"),
    ({"floor_columns": (0.8, 0.2)}, "floor_columns"),
    ({"floor_columns": (0.0, 1.5)}, "floor_columns"),
])
def test_bad_floor_settings_are_config_errors(kwargs, field):
    with pytest.raises(ConfigError) as err:
        VisualOdometryConfig(**kwargs)
    assert err.value.field == field
