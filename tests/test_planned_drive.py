"""Planned drives (tasks.agents.planned_drive) in the object-search world: where a straight
drive stops at the kitchen's tables, the local planner's path goes round them to the point
behind (office_large's kitchen, judged from the world's true pose); velocity slices are
clipped to the base's rates and take their time."""

import math

import numpy as np
import pytest

from sim.floorplan import load_floorplan
from tasks.agents.planned_drive import PlannedDriveConfig, PlannedDriving
from tasks.errors import TaskError
from tasks.object_search import SearchWorld, SearchWorldConfig


@pytest.fixture(scope="module")
def world():
    w = SearchWorld(load_floorplan("office_large"), (38.5, 21.0, 0.0), SearchWorldConfig(ptz_width=160, ptz_height=120), seed=5)
    yield w
    w.close()


def test_a_velocity_slice_is_clipped_to_the_base_and_takes_one_slice(world):
    c = world.config
    t0, (x0, y0, _) = world.clock, world.true_pose
    m = world.velocity(5.0, 0.0)  # far above the base's speed
    assert world.clock - t0 == pytest.approx(c.slice_s)
    assert m.odometry[0].forward_m == pytest.approx(c.speed_m_s * c.slice_s)
    assert math.hypot(world.true_pose[0] - x0, world.true_pose[1] - y0) == pytest.approx(c.speed_m_s * c.slice_s, rel=0.05)
    m = world.velocity(0.0, -9.0)
    assert m.odometry[0].turn_rad == pytest.approx(-c.turn_rad_s * c.slice_s)
    with pytest.raises(TaskError, match="velocity"):
        world.velocity(math.nan, 0.0)


def test_the_planner_goes_round_the_tables_a_straight_drive_stops_at(world):
    x, y, th = world.true_pose
    world.turn(math.remainder(-th, 2 * math.pi))  # face east, along y = 21 through both tables
    target = np.array([46.0, 21.0])               # free floor east of the second table
    x, y, th = world.true_pose
    straight = world.forward(float(np.hypot(*(target - (x, y)))))
    assert straight.blocked and world.true_pose[0] < 39.6  # stopped at the first table (x 39.5-41.75)

    robot = PlannedDriving(world, PlannedDriveConfig(stall_s=20.0))
    x, y, th = world.true_pose  # the robot's own frame: it knows the target relative to where it stands
    dx, dy = target - (x, y)
    motion = robot.drive(dx * math.cos(th) + dy * math.sin(th), -dx * math.sin(th) + dy * math.cos(th))
    assert not motion.blocked and robot.blocked == 0 and robot.drives == 1
    end = np.array(world.true_pose[:2])
    assert np.hypot(*(end - target)) < 0.4, end   # odometry's error over about 9 m, and arrive_m
    assert len(motion.odometry) == len(motion.scans) > 0
    # the odometry the wrapper kept agrees with the slices it was given
    assert np.hypot(*(robot.odom[:2])) == pytest.approx(float(np.hypot(dx, dy)), abs=0.2)
