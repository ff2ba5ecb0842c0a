"""The object-search world: simulated time in closed form, odometry against the true motion,
the bumper, and frames blurred until the PTZ head has settled (office_large's kitchen)."""

import math

import numpy as np
import pytest

from sim.floorplan import load_floorplan
from tasks.errors import TaskError
from tasks.object_search import SearchWorld, SearchWorldConfig


@pytest.fixture(scope="module")
def world():
    w = SearchWorld(load_floorplan("office_large"), (37.3, 19.2, 0.0), SearchWorldConfig(ptz_width=320, ptz_height=240), seed=3)
    yield w
    w.close()


def test_motions_take_their_time_and_odometry_tracks_the_true_motion(world):
    c = world.config
    t0, x0 = world.clock, world.true_pose
    m = world.forward(2.0)
    assert world.clock - t0 == pytest.approx(2.0 / c.speed_m_s)
    assert not m.blocked and len(m.scans) == len(m.odometry) == 50
    assert sum(o.forward_m for o in m.odometry) == pytest.approx(2.0)
    moved = math.hypot(world.true_pose[0] - x0[0], world.true_pose[1] - x0[1])
    assert abs(moved - 2.0) < 0.05  # 1 % per-slice scale error over 50 slices
    t1 = world.clock
    world.turn(math.pi / 2)
    assert world.clock - t1 == pytest.approx((math.pi / 2) / c.turn_rad_s, abs=c.slice_s)
    assert abs(math.remainder(world.true_pose[2] - (x0[2] + math.pi / 2), 2 * math.pi)) < 0.05


def test_the_bumper_stops_a_drive_into_the_wall(world):
    world.turn(math.remainder(-math.pi / 2 - world.true_pose[2], 2 * math.pi))  # face the wall at y = 18
    m = world.forward(3.0)
    assert m.blocked and world.true_pose[1] > 18.2
    assert world.grid.is_free(np.array([world.true_pose[0]]), np.array([world.true_pose[1]]))[0]


def test_a_frame_grabbed_before_the_head_settles_is_blurred(world):
    world.ptz(60.0, -8.0, 2.5)
    world.wait_stopped()
    image, fid = world.grab()
    assert world.frames[fid].blur_sigma_px > 0
    world.wait(world.sensors.ptz.time_to_settle())
    image, fid = world.grab()
    assert world.frames[fid].blur_sigma_px == 0.0 and world.sensors.ptz.settled
    assert image.shape == (240, 320, 3)


def test_bad_actions_are_refused_by_name(world):
    with pytest.raises(TaskError, match="forward"):
        world.forward(-1.0)
    with pytest.raises(TaskError, match="turn"):
        world.turn(math.nan)
    with pytest.raises(TaskError, match="wait"):
        world.wait(math.inf)
    from sim.errors import CommandError

    with pytest.raises(CommandError, match="pan"):
        world.ptz(math.nan)


def test_the_guide_keeps_the_robot_on_its_line_despite_heading_drift():
    # ten times the default heading drift: driven blind, a 9 m leg would end about half a metre off its line
    w = SearchWorld(load_floorplan("office_large"), (37.0, 19.0, 0.0),
                    SearchWorldConfig(ptz_width=160, ptz_height=120, odo_drift_rad_per_m=0.03), seed=4)
    try:
        route = [(46.0, 19.0), (46.0, 22.75), (37.0, 22.75)]
        m = w.tour(route)
        assert not m.blocked
        assert math.hypot(w.true_pose[0] - 37.0, w.true_pose[1] - 22.75) < 0.05
        assert w.path_m == pytest.approx(9.0 + 3.75 + 9.0, rel=0.02)  # no detours: re-aimed, not wandering
    finally:
        w.close()


def test_the_searchers_heading_held_to_the_walls_on_the_tour():
    """Ten times the default heading drift on the same route of office_large: the wheels' heading
    ends degrees off; held to the walls (``wall_heading``) it ends within 0.5 degree of the
    truth, the corrections taken from the robot's own scans."""
    from ratslam.navgraph import NavGraphConfig
    from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig

    errors = {}
    for walls in (False, True):
        w = SearchWorld(load_floorplan("office_large"), (37.0, 19.0, 0.0),
                        SearchWorldConfig(ptz_width=160, ptz_height=120, odo_drift_rad_per_m=0.03), seed=4)
        try:
            s = ObjectSearcher({}, (37.0, 19.0, 0.0), SearcherConfig(wall_heading=walls),
                               NavGraphConfig(laser_forward_m=w.laser_forward_m))
            s.follow_tour(w, [(46.0, 19.0), (46.0, 22.75), (37.0, 22.75)])
            errors[walls] = abs(math.degrees(math.remainder(s.estimate[2] - w.true_pose[2], 2 * math.pi)))
            if walls:
                assert s.walls.corrections > 50
        finally:
            w.close()
    assert errors[False] > 1.5 and errors[True] < 0.5, errors
