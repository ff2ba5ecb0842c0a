"""The navigator at a goal the env keeps refusing: with relocalise_when_refused the laser
track, wrong by 2.7 m, is found again by a global laser search after the look-around."""

import math

import numpy as np

from tasks.agents.ratslam_navigator import NavigatorConfig, RatSLAMNavigator
from tasks.agents.scan_tracking import ScanTrackerConfig
from test_scan_tracking import ANGLES, cast


def _refused(relocalise: bool, seconds: float = 25.0) -> tuple[RatSLAMNavigator, np.ndarray]:
    """Tour experiences every 0.5 m through the L-shaped room (each with its scan); the goal is
    taught at (4, 3.6). The track says the robot stands there; it truly stands 2.7 m on, at
    (6.7, 3.6), where the env would not accept it. ``seconds`` of control steps at the goal."""
    cfg = NavigatorConfig(tour_laser_closures=False, relocalise_when_refused=relocalise,
                          scan_tracker=ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1))
    nav = RatSLAMNavigator(("goal",), ANGLES, 0.2, cfg)
    em = nav.slam.experience_map
    for x in np.arange(1.0, 11.0, 0.5):
        pose = np.array([x, 3.6, 0.0])
        i = em._add_experience(pose, (0.0, 0.0, 0.0), 0, 0.0)
        nav.tracker.add_reference(i, cast(pose))
    goal = 6                                          # x = 4.0
    nav.places["goal"] = (goal, np.zeros(2))
    nav.tracker.seed(goal, np.zeros(3))
    true = np.array([6.7, 3.6, 0.0])
    nav._last_laser = cast(true)
    nav.begin("goal")
    obs = {"laser": nav._last_laser}
    for _ in range(int(seconds / nav.frame_dt)):      # the env never accepts; the robot does not move
        nav.act(obs)
        nav.time += nav.frame_dt
    return nav, true


def test_a_refused_goal_after_the_look_around_relocalises_the_track():
    nav, true = _refused(True)
    assert nav.refused_relocalisations == 1
    assert math.hypot(nav.pose[0] - true[0], nav.pose[1] - true[1]) < 0.1
    # now 2.7 m from the goal by its own pose: it drives there again instead of waiting
    assert math.hypot(*(nav.place_position("goal") - nav.pose[:2])) > 2.5


def test_off_the_robot_keeps_turning_at_the_wrong_place():
    nav, _ = _refused(False)
    assert nav.refused_relocalisations == 0
    assert math.hypot(nav.pose[0] - 4.0, nav.pose[1] - 3.6) < 1e-9
