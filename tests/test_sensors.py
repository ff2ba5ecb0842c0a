"""Cameras, laser, sonar and lighting checked against the geometry of a known room."""

import math

import numpy as np
import pytest

from sim.config import (CameraConfig, LaserConfig, LightingConfig, OdometryNoise, PanoramaConfig, PTZConfig,
                        SensorsConfig, SimConfig, SonarConfig)
from sim.errors import ConfigError, RenderError
from sim.rendering import MultiViewRenderer
from sim.simulator import Simulator
from sim.world import box_room_plan

WALL_T = 0.1
PLAIN = {"materials": {"wall": {"pattern": "plain", "color": [225, 225, 225], "color2": [215, 215, 215]},
                       "dark": {"pattern": "plain", "color": [20, 20, 20], "color2": [25, 25, 25]}}}


@pytest.fixture(scope="module")
def room():
    """8 x 4 m room; a dark bin against the far wall and a shelf near the left wall for asymmetry."""
    return box_room_plan(width=8.0, depth=4.0, thickness=WALL_T, extra=PLAIN, furniture=[
        {"id": "bin", "type": "bin", "pose": [4.0, 2.0, 0.0], "material": "dark"},
        {"id": "shelf", "type": "shelf", "pose": [2.5, 3.6, 0.0], "material": "dark"},
        {"id": "desk", "type": "desk", "pose": [6.0, 0.6, 0.4]},
    ])


def sim_with(plan, **sensors):
    base = dict(forward=None, panorama=None, ptz=None, laser=None, sonar=None)
    base.update(sensors)
    cfg = SimConfig(odometry=OdometryNoise.none(), sensors=SensorsConfig(**base), people=False)
    return Simulator(plan, cfg, seed=0)


def test_laser_range_to_known_wall(room):
    sim = sim_with(room, laser=LaserConfig(noise_sigma=0.0))
    frame = sim.reset(pose=(1.0, 1.2, 0.0))
    assert frame.laser.shape == (181,) and frame.laser.dtype == np.float32
    angles = np.radians(np.linspace(-90, 90, 181))
    lx = 1.0 + sim.config.sensors.laser.forward_m
    # beams -90 deg (right wall, y = 0) and +90 deg (left wall, y = 4)
    assert frame.laser[0] == pytest.approx(1.2 - WALL_T / 2, abs=0.02)
    assert frame.laser[-1] == pytest.approx(4.0 - WALL_T / 2 - 1.2, abs=0.02)
    # beams toward the far wall x = 8 that miss the bin and the desk
    far = 8.0 - WALL_T / 2 - lx
    sel = (angles < math.radians(10)) & (angles > math.radians(2))  # between the desk and the bin
    expect = far / np.cos(angles[sel])
    assert np.abs(frame.laser[sel] - expect).max() < 0.02
    # the bin (0.35 m wide at x = 4, y = 2) seen at its bearing
    b = np.argmin(np.abs(angles - math.atan2(2.0 - 1.2, 4.0 - lx)))
    assert frame.laser[b] == pytest.approx(math.hypot(4.0 - 0.175 - lx, 0.8), abs=0.1)


def test_laser_noise_is_zero_mean_and_bounded(room):
    sim = sim_with(room, laser=LaserConfig(noise_sigma=0.01))
    frame = sim.reset(pose=(1.0, 2.0, math.pi))  # facing the near wall x = 0
    angles = np.radians(np.linspace(-90, 90, 181))
    sel = np.abs(angles) < math.radians(30)
    d = 1.0 - sim.config.sensors.laser.forward_m - WALL_T / 2
    resid = frame.laser[sel] - d / np.cos(angles[sel])
    assert abs(np.median(resid)) < 0.01 and 0.004 < resid.std() < 0.02


def test_sonar_ring_reads_side_walls(room):
    sim = sim_with(room, sonar=SonarConfig(noise_sigma=0.0))
    frame = sim.reset(pose=(1.5, 1.0, 0.0))
    assert frame.sonar.shape == (8,)
    assert frame.sonar[0] == pytest.approx(1.0 - WALL_T / 2, abs=0.03)  # -90 deg: the wall y = 0
    assert frame.sonar[-1] == pytest.approx(4.0 - 1.0 - WALL_T / 2, abs=0.15)  # +90 deg: cone may hit the shelf


def test_forward_camera_gray_and_rgb(room):
    sim = sim_with(room, forward=CameraConfig())
    frame = sim.reset(pose=(1.0, 2.0, 0.0))
    img = frame.images["forward"]
    assert img.shape == (48, 64) and img.dtype == np.uint8 and img.std() > 5
    sim = sim_with(room, forward=CameraConfig(width=24, height=18, grayscale=False))
    img = sim.reset(pose=(1.0, 2.0, 0.0)).images["forward"]
    assert img.shape == (18, 24, 3) and img.dtype == np.uint8


def _dark_width(row: np.ndarray) -> int:
    """Length of the dark run through the centre column (the bin straight ahead)."""
    dark = row < 90
    c = len(row) // 2
    assert dark[c]
    left = c - np.argmin(dark[c::-1]) if not dark[: c + 1].all() else -1
    right = c + np.argmin(dark[c:]) if not dark[c:].all() else len(row)
    return int(right - left - 1)


def test_ptz_2x_zoom_doubles_apparent_size(room):
    sim = sim_with(room, ptz=PTZConfig(width=160, height=120, grayscale=True, height_m=0.4))
    frame = sim.reset(pose=(1.5, 2.0, 0.0))
    img1 = frame.images["ptz"]
    w1 = _dark_width(img1[60])
    sim.ptz_command(zoom=2.0)
    for _ in range(10):
        frame = sim.step(0.0, 0.0)
    assert frame.ptz[2] == pytest.approx(2.0) and frame.ptz[3] == 0.0
    w2 = _dark_width(frame.images["ptz"][60])
    assert w1 > 10
    assert w2 / w1 == pytest.approx(2.0, rel=0.1)


def test_ptz_slews_at_finite_rates_and_clips(room):
    sim = sim_with(room, ptz=PTZConfig())
    sim.reset(pose=(1.5, 2.0, 0.0))
    assert sim.ptz_command(pan=90.0, tilt=120.0, zoom=16.0)  # tilt clipped to +90
    frame = sim.step(0.0, 0.0)
    pan, tilt, zoom, moving = frame.ptz
    assert pan == pytest.approx(9.0) and tilt == pytest.approx(7.0) and moving == 1.0
    assert zoom == pytest.approx(16.0 ** (0.1 / 2.0))
    for _ in range(20):
        frame = sim.step(0.0, 0.0)
    assert tuple(frame.ptz[:3]) == pytest.approx((90.0, 90.0, 16.0))
    assert frame.ptz[3] == 0.0
    assert not sim.ptz_command(pan=-170.0)
    assert sim.ptz_command(pan=-200.0)


def _best_shift(a: np.ndarray, b: np.ndarray) -> int:
    """Circular column shift s minimising |roll(a, s) - b|."""
    errs = [np.abs(np.roll(a, s, axis=1).astype(float) - b).mean() for s in range(a.shape[1])]
    return int(np.argmin(errs))


def test_panorama_90_degree_turn_shifts_quarter_width(room):
    cfg = PanoramaConfig(width=128, height=32)
    sim = sim_with(room, panorama=cfg)
    p0 = sim.set_pose(3.0, 2.5, 0.3).images["panorama"].astype(float)
    p1 = sim.set_pose(3.0, 2.5, 0.3 + math.pi / 2).images["panorama"].astype(float)
    assert p0.shape == (32, 128) and p0.std() > 5
    assert _best_shift(p0, p1) == 32
    assert np.abs(np.roll(p0, 32, axis=1) - p1).mean() < 1.0  # the same pixels, moved
    assert np.abs(p0 - p1).mean() > 10  # and not a featureless strip


def test_panorama_driven_turn_shifts_by_turned_angle(room):
    sim = sim_with(room, panorama=PanoramaConfig(width=128, height=32))
    f0 = sim.reset(pose=(3.0, 2.0, 0.0))
    frame = f0
    while frame.theta < math.radians(80):
        frame = sim.step(0.0, 0.8)
    for _ in range(5):
        frame = sim.step(0.0, 0.0)
    turned = frame.theta - f0.theta
    expect = round(turned / (2 * math.pi) * 128)
    moved = math.hypot(frame.x - f0.x, frame.y - f0.y)
    assert moved < 0.02
    assert abs(_best_shift(f0.images["panorama"], frame.images["panorama"]) - expect) <= 1


def test_panorama_width_must_divide(room):
    with pytest.raises(ConfigError):
        sim_with(room, panorama=PanoramaConfig(width=100))


def test_day_to_night_darkens(room):
    plan = room
    cfg = SimConfig(odometry=OdometryNoise.none(), sensors=SensorsConfig(forward=CameraConfig(), laser=None),
                    lighting=LightingConfig(day_night_period_s=2.0))
    sim = Simulator(plan, cfg, seed=0)
    day = sim.reset(pose=(1.0, 2.0, 0.0)).images["forward"].mean()
    for _ in range(25):
        frame = sim.step(0.0, 0.0)
    night = frame.images["forward"].mean()
    assert night < 0.6 * day


def test_day_night_cycle_returns_to_day(room):
    cfg = SimConfig(odometry=OdometryNoise.none(), sensors=SensorsConfig(forward=CameraConfig(), laser=None),
                    lighting=LightingConfig(day_night_period_s=2.0, day_night_cycle=True))
    sim = Simulator(room, cfg, seed=0)
    means = [sim.reset(pose=(1.0, 2.0, 0.0)).images["forward"].mean()]
    for _ in range(20):  # 0.1 s frames: night at 1 s, day again at 2 s
        means.append(sim.step(0.0, 0.0).images["forward"].mean())
    day, night, day_again = means[0], means[10], means[20]
    assert night < 0.6 * day
    assert day_again == pytest.approx(day, rel=0.02)


def test_buffer_larger_than_model_raises_render_error(room):
    sim = sim_with(room, forward=CameraConfig())
    with pytest.raises(RenderError):
        MultiViewRenderer(sim.model, 10_000, 10_000)


def test_missing_opengl_names_the_system_packages():
    """Without a usable GL backend the error says what to install (checked in a fresh process)."""
    import os
    import subprocess
    import sys

    code = ("from sim.world import box_room_plan\nfrom sim.simulator import Simulator\nfrom sim.errors import RenderError\n"
            "try:\n    Simulator(box_room_plan(), seed=0)\nexcept RenderError as e:\n    print('RENDER-ERROR', e)\n")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["MUJOCO_GL"] = "glfw"  # no display: glfw cannot make a context
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert "RENDER-ERROR" in out.stdout and "libegl1" in out.stdout and "MUJOCO_GL" in out.stdout


def test_closing_one_renderer_leaves_another_intact(room):
    """Freeing a renderer while another's GL context is current must not delete the other's buffers."""
    keep, other, current = (sim_with(room, forward=CameraConfig()) for _ in range(3))
    for s in (keep, other, current):
        s.reset(pose=(1.0, 1.0, 0.0))  # ``current`` rendered last: its context is current
    other.close()
    img = current.set_pose(2.0, 2.0, 1.0).images["forward"]
    expect = keep.set_pose(2.0, 2.0, 1.0).images["forward"]
    assert np.array_equal(img, expect) and img.std() > 5
