"""The navigator at a closed door (a stall blocks the zones where the route meets the obstacle)
and at its goal (it declares arrival itself, once its own odometry says it stands still)."""

import math

import numpy as np
import pytest

from tasks.agents.ratslam_navigator import NavigatorConfig, RatSLAMNavigator
from tasks.agents.scan_tracking import ScanTrackerConfig
from tasks.errors import TaskError

ANGLES = np.deg2rad(np.linspace(-90.0, 90.0, 61))
FREE = 8.0      # the laser's range: no hit


def _wall_at(x_wall: float) -> np.ndarray:
    """Ranges to a wall across the way ``x_wall`` m ahead of the axle (the laser sits 0.16 m on)."""
    c = np.cos(ANGLES)
    d = np.where(c > 1e-3, (x_wall - 0.16) / np.maximum(c, 1e-3), np.inf)
    return np.minimum(d, FREE)


def _stuck_before_a_wall(stall_seconds: float, tour_end: float | None = None, wall: float | None = 2.0,
                         scan_at=None, actions: list | None = None, **config) -> RatSLAMNavigator:
    """Taught 'start', then 4 m on (a fresh view every frame) 'room'; turned round there and
    sent back to the start, the robot finds a wall 2 m ahead and cannot move for
    ``stall_seconds``. ``tour_end``: links made until then count as the tour's; ``wall``: how far
    ahead the wall is (None: no wall, nothing in sight, and still it cannot move); ``scan_at``:
    instead, the laser ranges of stalled frame k; ``actions``: collects each stalled frame's command;
    ``config``: navigator settings."""
    cfg = NavigatorConfig(scan_tracker=ScanTrackerConfig(enabled=False), tour_laser_closures=False, **config)
    nav = RatSLAMNavigator(("start", "room"), ANGLES, 0.2, cfg)
    rng = np.random.default_rng(3)
    free = np.full(len(ANGLES), FREE)

    def frame(v, w, laser, img=None):
        img = rng.integers(0, 256, (48, 64), dtype=np.uint8) if img is None else img
        return {"odometry": np.array([v, w]), "forward": img, "laser": laser}

    nav._first_view(frame(0.0, 0.0, free))
    nav.teach("start")
    for _ in range(20):                          # 4 m at 1 m/s
        nav.observe(frame(1.0, 0.0, free))
    nav.teach("room")
    for _ in range(10):                          # turn round on the spot
        last = frame(0.0, math.pi / 2, free)
        nav.observe(last)
    assert math.hypot(nav.pose[0] - 4.0, nav.pose[1]) < 1e-6 and abs(abs(nav.pose[2]) - math.pi) < 1e-6
    nav._tour_end_time = tour_end
    nav.begin("start")
    obs = frame(0.0, 0.0, free if wall is None else _wall_at(wall), last["forward"])   # the view it already has: no new experience
    for k in range(int(stall_seconds / 0.2)):              # it does not move, whatever it asks
        if scan_at is not None:
            obs = {**obs, "laser": scan_at(k)}
        nav.observe(obs)
        action = nav.act(obs)
        if actions is not None:
            actions.append(action)
    return nav


def test_by_default_a_stall_blocks_the_route_points_ahead():
    """The route points 0.6-2.5 m ahead become zones, so past the wall too."""
    nav = _stuck_before_a_wall(NavigatorConfig().stall_s + 1.0)
    zones = nav._blocked_zones()
    x, _, _ = nav.pose
    assert zones is not None and len(zones) > 3
    d = x - zones[:, 0]
    assert d.min() >= nav.config.block_radius_m - 1e-9 and d.max() <= nav.config.failure_reach_m


def test_links_made_after_the_tour_that_keep_failing_are_dropped_tour_links_are_not():
    """Stalled a minute (several stalls): the links just ahead lose confidence each time. Made
    on the tour, they stay at a floor (the door will open); made since, they are removed."""
    tour = _stuck_before_a_wall(60.0, tour_end=1e9)
    links = tour.slam.experience_map.links()
    assert tour.slam.experience_map.n_links == len(links["src"]) and tour.link_failures >= 3
    assert links["confidence"].min() >= 0.1
    since = _stuck_before_a_wall(60.0, tour_end=-1.0)
    assert len(since.slam.experience_map.links()["src"]) < len(links["src"])


def test_the_local_planner_insists_on_the_route_from_the_second_stall_on():
    """One stall: the local planner keeps its usual cost of missing the carrot; from the second
    on it insists for ``insist_s``; bad settings are refused by name."""
    cfg = NavigatorConfig()
    once = _stuck_before_a_wall(cfg.stall_s + 1.0)
    assert once._stalls == 1 and once._insist_until < once.time
    twice = _stuck_before_a_wall(2 * cfg.stall_s + cfg.recover_s + 2.0)
    assert twice._stalls == 2 and twice.time < twice._insist_until <= twice.time + cfg.insist_s
    off = _stuck_before_a_wall(2 * cfg.stall_s + cfg.recover_s + 2.0, insist_after_stalls=0)
    assert off._stalls == 2 and off._insist_until < off.time
    for bad in ({"insist_weight": -1.0}, {"insist_s": math.nan}, {"insist_after_stalls": 1.5}):
        with pytest.raises(TaskError, match=next(iter(bad))):
            RatSLAMNavigator(("a",), ANGLES, 0.2, NavigatorConfig(**bad))


def test_the_tracker_is_handed_what_the_laser_grid_saw_round_the_robot():
    """Facing a wall 2 m ahead: the obstacles the local grid holds within 4 m, in the robot's
    own frame, lie on the wall (x = 2 m ahead, within a cell), none farther than 4 m."""
    nav = _stuck_before_a_wall(1.0)
    pts = nav._seen_around(4.0)
    assert len(pts) > 20
    assert np.all(np.abs(pts[:, 0] - 2.0) < 0.15) and np.all(np.hypot(pts[:, 0], pts[:, 1]) < 4.0)


def test_at_the_taught_place_it_stops_and_then_declares_arrival_itself():
    """Sent to 'room' while standing there: it commands no motion, and once its odometry has
    read still for ``declare_still_steps`` steps it declares (``deliver`` 1), from its own map
    pose alone; while its odometry reads motion it does not."""
    nav = _stuck_before_a_wall(0.2)
    free = np.full(len(ANGLES), FREE)
    img = np.zeros((48, 64), np.uint8)
    nav.begin("room")
    moving = {"odometry": np.array([0.0, 0.3]), "forward": img, "laser": free}
    for _ in range(5):
        nav.observe(moving)
        a = nav.act(moving)
        assert a["deliver"] == 0 and not a["motion"].any()
    still = {**moving, "odometry": np.zeros(2)}
    out = []
    for _ in range(nav.config.declare_still_steps):
        nav.observe(still)
        out.append(nav.act(still)["deliver"])
    assert out == [0] * (nav.config.declare_still_steps - 1) + [1]
    report = nav.end()
    assert report.declared and report.reason == "declared" and report.goal == "room"
