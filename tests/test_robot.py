"""The differential-drive base: limits, clipping, bad commands, odometry vs ground truth."""

import math

import numpy as np
import pytest

from sim.config import OdometryNoise, SimConfig, SensorsConfig
from sim.errors import CommandError
from sim.odometry import integrate
from sim.simulator import Simulator
from sim.world import box_room_plan

BLIND = SensorsConfig(forward=None, laser=None)  # physics only: fast


@pytest.fixture(scope="module")
def hall():
    return box_room_plan(width=14.0, depth=10.0)


def make(plan, noise=None, sensors=BLIND, seed=0):
    cfg = SimConfig(odometry=noise or OdometryNoise.none(), sensors=sensors)
    return Simulator(plan, cfg, seed=seed)


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0), ("fast", 0.0)])
def test_non_finite_command_raises(hall, bad):
    sim = make(hall)
    with pytest.raises(CommandError):
        sim.step(*bad)


def test_speed_limit_clips_and_reports(hall):
    sim = make(hall)
    sim.reset(pose=(2.0, 5.0, 0.0))
    frame = sim.step(3.0, 0.0)
    assert frame.clipped and frame.v_cmd == pytest.approx(sim.config.robot.max_speed)
    for _ in range(40):
        frame = sim.step(3.0, 0.0)
    assert frame.v == pytest.approx(sim.config.robot.max_speed, rel=0.03)
    assert not sim.step(0.3, 0.1).clipped


def test_acceleration_is_limited(hall):
    sim = make(hall)
    sim.reset(pose=(2.0, 5.0, 0.0))
    frame = sim.step(1.0, 0.0)
    a = sim.config.robot.max_accel
    # mean speed over the first 0.1 s of a ramp at a is a*dt/2
    assert frame.v == pytest.approx(a * 0.1 / 2, abs=0.01)
    assert not frame.clipped


def test_straight_two_metres_matches_ground_truth(hall):
    sim = make(hall)
    frame = sim.reset(pose=(2.0, 5.0, 0.0))
    dist_odo = 0.0
    while frame.x < 3.9:  # braking at max_accel takes the last 0.1 m
        frame = sim.step(0.4, 0.0)
        dist_odo += frame.v * frame.dt
    for _ in range(10):  # stop
        frame = sim.step(0.0, 0.0)
        dist_odo += frame.v * frame.dt
    gt = math.hypot(frame.x - 2.0, frame.y - 5.0)
    assert gt == pytest.approx(2.0, abs=0.1)
    assert dist_odo == pytest.approx(gt, rel=0.01)
    assert abs(frame.y - 5.0) < 0.01 and abs(frame.theta) < math.radians(0.5)


def test_noise_free_odometry_reproduces_path(hall):
    sim = make(hall)
    frame = sim.reset(pose=(3.0, 3.0, 0.0))
    v, w, dt, gt = [], [], [], [frame.pose]
    schedule = [(0.4, 0.0)] * 30 + [(0.3, 0.5)] * 40 + [(0.0, -1.0)] * 15 + [(0.5, -0.2)] * 40 + [(0.0, 0.0)] * 5
    for cmd in schedule:
        frame = sim.step(*cmd)
        v.append(frame.v)
        w.append(frame.omega)
        dt.append(frame.dt)
        gt.append(frame.pose)
    gt = np.array(gt)
    est = integrate(np.array(v), np.array(w), np.array(dt), start=tuple(gt[0]))
    err = np.hypot(*(est[:, :2] - gt[:, :2]).T)
    path = np.sum(np.hypot(*np.diff(gt[:, :2], axis=0).T))
    assert path > 4.0
    assert err.max() < 0.01 * path
    dth = (est[:, 2] - gt[:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(dth).max() < math.radians(1.0)


def test_default_noise_drifts_like_a_pioneer(hall):
    """~2 % distance error and a few degrees per minute of heading drift."""
    sim = make(hall, noise=OdometryNoise(), seed=3)
    frame = sim.reset(pose=(1.0, 5.0, 0.0))
    dist_odo, heading_odo = 0.0, 0.0
    for _ in range(300):  # 30 s; 12 m of straight driving is too long for the hall: go slowly
        frame = sim.step(0.3, 0.0)
        dist_odo += frame.v * frame.dt
        heading_odo += frame.omega * frame.dt
    gt = math.hypot(frame.x - 1.0, frame.y - 5.0)
    rel = abs(dist_odo - gt) / gt
    assert 0.005 < rel < 0.04
    drift_deg_per_min = abs(math.degrees(heading_odo - frame.theta)) * 2
    assert 0.5 < drift_deg_per_min < 10.0


def test_different_seeds_different_odometry_errors(hall):
    a = make(hall, noise=OdometryNoise(), seed=1).odometry
    b = make(hall, noise=OdometryNoise(), seed=2).odometry
    assert (a.scale_left, a.heading_bias) != (b.scale_left, b.heading_bias)


def test_collision_with_wall_is_reported(hall):
    sim = make(hall)
    frame = sim.reset(pose=(12.5, 5.0, 0.0))
    hits = []
    for _ in range(40):
        frame = sim.step(0.4, 0.0)
        hits.append(frame.collision)
        assert not frame.person_contact  # a wall is no person
    assert not hits[0] and any(hits)
    assert frame.x < 14.0 - 0.05 - 0.2  # wall stopped it


def test_robot_stays_upright_turning_hard(hall):
    sim = make(hall)
    sim.reset(pose=(7.0, 5.0, 0.0))
    for _ in range(50):
        sim.step(1.2, 0.0)
    for _ in range(20):
        sim.step(0.0, 2.5)
    z = sim.data.qpos[2]
    assert abs(z - sim.config.robot.wheel_radius) < 0.01
    assert np.isfinite(sim.data.qpos).all()


def test_odometry_rate_independent_of_frame_rate(hall):
    cfg = SimConfig(odometry=OdometryNoise.none(), sensors=BLIND, odometry_dt=0.05)
    sim = Simulator(hall, cfg, seed=0)
    sim.reset(pose=(2.0, 5.0, 0.0))
    for _ in range(20):
        frame = sim.step(0.4, 0.0)
    assert frame.odometry.shape == (2, 3)
    assert np.allclose(np.diff(frame.odometry[:, 0]), 0.05) and frame.odometry[-1, 0] == pytest.approx(frame.t)
    assert frame.v == pytest.approx(frame.odometry[:, 1].mean())


def test_config_from_dict_overrides_and_rejects_unknown_fields():
    from sim.config import ConfigError, from_dict

    cfg = from_dict(SimConfig, {"frame_dt": 0.2, "robot": {"cruise_speed": 0.3}, "sensors": {"panorama": {"width": 64}, "forward": None}})
    assert cfg.frame_dt == 0.2 and cfg.substeps == 40 and cfg.robot.cruise_speed == 0.3
    assert cfg.sensors.panorama.width == 64 and cfg.sensors.forward is None and cfg.sensors.laser is not None
    with pytest.raises(ConfigError, match="robot.wheels"):
        from_dict(SimConfig, {"robot": {"wheels": 3}})


def test_reset_with_the_same_seed_repeats_the_episode_exactly(hall):
    sim = make(hall, noise=OdometryNoise(), seed=5)

    def episode(seed):
        sim.reset(seed=seed, pose=(2.0, 5.0, 0.0))
        frames = [sim.step(0.4, 0.2) for _ in range(20)]
        return np.array([(f.v, f.omega, f.x, f.y, f.theta) for f in frames])

    first = episode(5)
    other = episode(6)
    again = episode(5)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[:, :2], other[:, :2])
