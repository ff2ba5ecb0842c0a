"""The tour's laser map (tasks.agents.tour_scans) in the object searcher: two laps of
office_large's kitchen with wheels that drift ten times the default; the estimate with the
laser (laser odometry, loop closures on the second lap) against the one from the wheels alone,
both judged from the search world's true pose."""

import math

import pytest

from ratslam.navgraph import NavGraphConfig
from sim.floorplan import load_floorplan
from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig
from tasks.agents.tour_scans import TourScansConfig
from tasks.errors import TaskError
from tasks.object_search import SearchWorld, SearchWorldConfig

LAP = [(46.0, 19.2), (46.0, 22.6), (37.3, 22.6), (37.3, 19.2)]


def _two_laps(laser: bool) -> tuple[float, ObjectSearcher]:
    w = SearchWorld(load_floorplan("office_large"), (37.3, 19.2, 0.0),
                    SearchWorldConfig(ptz_width=160, ptz_height=120, odo_drift_rad_per_m=0.02, odo_turn_sigma=0.02), seed=2)
    try:
        agent = ObjectSearcher({}, (37.3, 19.2, 0.0), SearcherConfig(laser_track=laser, tour_closures=laser),
                               NavGraphConfig(laser_forward_m=w.laser_forward_m))
        for _ in range(2):
            agent.follow_tour(w, LAP)
        return math.hypot(agent.estimate[0] - w.true_pose[0], agent.estimate[1] - w.true_pose[1]), agent
    finally:
        w.close()


def test_the_laser_keeps_the_estimate_where_the_wheels_drift_off():
    wheels, _ = _two_laps(False)
    laser, agent = _two_laps(True)
    assert wheels > 0.4            # the wheels alone: 0.9 m off after two laps (seed 2)
    assert laser < 0.15            # with the laser: within 0.05 m
    assert agent.scans.closures > 0 and agent.scans.fixes > 0
    # the links: one from each kept scan to the next, and one per closure
    assert len(agent.scans.poses) == len(agent.scans.times) == len(agent.scans.links) + 1 - agent.scans.closures
    assert len(agent.scans.node_refs) == agent.graph.n_nodes   # every node moves with the closed loop


def test_a_bad_tour_scans_setting_is_refused_by_name():
    with pytest.raises(TaskError, match="closure_inliers"):
        TourScansConfig(closure_inliers=1.5)
    with pytest.raises(TaskError, match="laser_track_every"):
        SearcherConfig(laser_track_every=0)
