"""The navigator's lessons: a place the guide names again closes the loop to its first lesson."""

import math

import numpy as np

from tasks.agents.ratslam_navigator import NavigatorConfig, RatSLAMNavigator
from tasks.agents.scan_tracking import ScanTrackerConfig, compose

ANGLES = np.deg2rad(np.linspace(-90.0, 90.0, 61))


def _drive_a_square(retaught: bool) -> RatSLAMNavigator:
    """Teach 'start', drive a 3 m square whose turns odometry over-reads by 4 %, and be told
    'start' again. Every camera frame is fresh noise, so views never close the loop."""
    cfg = NavigatorConfig(retaught_closures=retaught, scan_tracker=ScanTrackerConfig(enabled=False),
                          tour_laser_closures=False)
    nav = RatSLAMNavigator(("start",), ANGLES, 0.2, cfg)
    rng = np.random.default_rng(7)

    def frame(v, w):
        img = rng.integers(0, 256, (48, 64), dtype=np.uint8)
        return {"odometry": np.array([v, w]), "forward": img, "laser": np.full(len(ANGLES), 5.0)}

    nav._first_view(frame(0.0, 0.0))
    nav.teach("start")
    for _ in range(4):
        for _ in range(25):                      # 3 m at 0.6 m/s
            nav.observe(frame(0.6, 0.0))
        for _ in range(10):                      # a right angle, read 4 % long
            nav.observe(frame(0.0, 1.04 * math.pi / 4))
    nav.teach("start")
    return nav


def test_a_place_named_again_closes_the_loop_to_its_first_lesson():
    nav = _drive_a_square(True)
    em = nav.slam.experience_map
    assert nav.retaught == 1
    assert em.current == nav.places["start"][0]
    assert math.hypot(*(nav.pose[:2] - nav.place_position("start"))) < 0.05


def test_without_retaught_closures_the_odometry_error_stays():
    nav = _drive_a_square(False)
    assert nav.retaught == 0
    assert math.hypot(*(nav.pose[:2] - nav.place_position("start"))) > 0.2


def _closure_at_a_turned_heading(turn_gate: float, off: float = 0.2) -> RatSLAMNavigator:
    """On the tour, back beside two old experiences of the L-room (their scans kept), with
    RatSLAM's heading ``off`` rad wrong: the live scan fits them only at the true heading, so
    the laser closure would turn the map's heading by ``off``."""
    from tests.test_scan_tracking import ANGLES as SCAN_ANGLES, cast

    nav = RatSLAMNavigator(("start",), SCAN_ANGLES, 0.2, NavigatorConfig(tour_closure_turn_rad=turn_gate))
    em = nav.slam.experience_map
    for x in (4.0, 4.3):
        e = em._add_experience(np.array([x, 4.0, 0.0]), (0.0, 0.0, 0.0), 0, 0.0)
        nav.tracker.add_reference(e, cast((x, 4.0, 0.0)))
    nav.slam.time = 100.0
    now = em._add_experience(np.array([4.15, 4.0, off]), (0.0, 0.0, 0.0), 1, 100.0)
    nav.tracker.add_reference(now, cast((4.15, 4.0, 0.0)))
    em.current = now
    em.rel[:] = 0.0
    nav._last_laser = cast((4.15, 4.0, 0.0))
    nav._tour_closure()
    return nav


def test_a_tour_laser_closure_that_turns_the_heading_too_far_is_refused():
    """A fit turned 72 degrees at the charger's dead end bent a tour map 20 m; a closure may
    turn the heading by at most ``tour_closure_turn_rad``. By default (0.5 rad) the closure
    here is taken and turns the heading toward the truth (0); with the gate below the turn
    it needs (0.05 rad), the same closure is refused and the heading stays."""
    taken = _closure_at_a_turned_heading(NavigatorConfig().tour_closure_turn_rad)
    assert taken.tour_laser_closures == 1 and abs(taken.slam.robot_map_pose[2]) < 0.2 - 0.05
    refused = _closure_at_a_turned_heading(0.05)
    assert refused.tour_laser_closures == 0 and abs(refused.slam.robot_map_pose[2] - 0.2) < 1e-9


def test_a_tour_laser_closure_links_only_an_experience_in_sight():
    """Two rooms and a wall with a door between them. The robot stands in the north room 1 m
    from the wall; the one old experience near it was made 1.8 m south, behind the wall, and its
    scan of the same wall (seen from the other side) and through the door fits the live scan.
    The planner drives a closure's link straight, through that wall: the pairwise closure takes
    only experiences the local map shows in sight of the fix (``tour_closure_in_sight``), so
    here there is none. With the sight check out of the way (no local map), the same fit would
    have closed onto it."""
    from tests.test_scan_tracking import ANGLES as SCAN_ANGLES, cast

    rooms = np.array([(0, 0, 8, 0), (8, 0, 8, 8), (8, 8, 0, 8), (0, 8, 0, 0),
                      (0, 4, 3.5, 4), (4.5, 4, 8, 4),                        # the wall, a door at x 3.5-4.5
                      (1, 6, 1.8, 6), (1.8, 6, 1.8, 6.6), (6, 1, 7, 1), (7, 1, 7, 1.5)], float)
    cfg = NavigatorConfig(tour_closure_pair_inliers=0.3, tour_closure_pair_pinned=0.0, tour_closure_in_sight=True)
    nav = RatSLAMNavigator(("start",), SCAN_ANGLES, 0.2, cfg)
    em = nav.slam.experience_map
    behind = np.array([3.0, 3.2, math.pi / 2])
    e = em._add_experience(behind, (0.0, 0.0, 0.0), 0, 0.0)
    nav.tracker.add_reference(e, cast(tuple(behind), segments=rooms))
    robot = np.array([3.0, 5.0, -math.pi / 2])
    nav._last_laser = cast(tuple(robot), segments=rooms)
    usable = np.ones(1, bool)
    assert nav.tracker.locate(nav._last_laser, em.poses[:1], robot, usable) is not None
    assert not nav.tracker.in_sight(robot[:2], behind[None, :2], nav.tracker.last_local)[0]
    assert nav._pair_closure(usable, robot) is None
    nav.tracker.last_local = None                              # no local map: every experience "in sight"
    paired = nav._pair_closure(usable, robot)
    assert paired is not None and paired[0] == e


def _closure_after_a_fix(driven_m: float) -> RatSLAMNavigator:
    """The L-room closure of :func:`_closure_at_a_turned_heading` (heading right), but the last
    closure's fix, carried by odometry since, puts the robot 1 m west of where the scan fits,
    after ``driven_m`` of driving."""
    from tests.test_scan_tracking import ANGLES as SCAN_ANGLES, cast

    cfg = NavigatorConfig(tour_closure_drift=0.1, tour_closure_drift_floor_m=0.3)
    nav = RatSLAMNavigator(("start",), SCAN_ANGLES, 0.2, cfg)
    em = nav.slam.experience_map
    for x in (4.0, 4.3):
        e = em._add_experience(np.array([x, 4.0, 0.0]), (0.0, 0.0, 0.0), 0, 0.0)
        nav.tracker.add_reference(e, cast((x, 4.0, 0.0)))
    nav.slam.time = 100.0
    now = em._add_experience(np.array([4.15, 4.0, 0.0]), (0.0, 0.0, 0.0), 1, 100.0)
    nav.tracker.add_reference(now, cast((4.15, 4.0, 0.0)))
    em.current = now
    em.rel[:] = 0.0
    nav._last_laser = cast((4.15, 4.0, 0.0))
    nav._fixed_at(0, np.array([-0.85, 0.0, 0.0]))            # (3.15, 4.0): 1 m from the scan's fit
    for _ in range(5):                                       # odometry carries it: 0.5 m east, then back
        nav._carry_last_fix(0.5, 0.0)
    for _ in range(5):
        nav._carry_last_fix(-0.5, 0.0)
    nav._driven_since_fix = driven_m
    nav._tour_closure()
    return nav


def test_a_tour_laser_closure_farther_than_odometry_drifts_since_the_last_is_refused():
    """``tour_closure_drift`` 0.1 with a 0.3 m floor: a fit 1 m from where odometry carried the
    last closure's fix is refused after 1 m of driving (0.4 m allowed: a look-alike one desk
    along a row) and taken after 10 m (1.3 m allowed), which then becomes the fix carried on."""
    near = _closure_after_a_fix(1.0)
    assert near.tour_laser_closures == 0 and near.tour_closures_drifted == 1
    far = _closure_after_a_fix(10.0)
    assert far.tour_laser_closures == 1 and far.tour_closures_drifted == 0
    assert far._driven_since_fix == 0.0 and far._last_fix[0] in (0, 1)
    carried = compose(far.slam.experience_map.poses[far._last_fix[0]], far._last_fix[1])
    assert math.hypot(carried[0] - 4.15, carried[1] - 4.0) < 0.1
