"""The navigator at a closed door: a stall blocks the zone where the route meets the obstacle."""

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


def test_a_stall_at_a_closed_door_blocks_the_door_not_the_way_beyond():
    """With ``block_at="obstacle"``, after ``stall_s`` one zone is blocked, on the route just
    before the wall, and none past it (where a detour would come back in)."""
    nav = _stuck_before_a_wall(NavigatorConfig().stall_s + 1.0, block_at="obstacle")
    zones = nav._blocked_zones()
    assert zones is not None and len(zones) == 1, zones
    x, y, r = zones[0]
    assert 2.0 < x < 2.0 + 0.6 and abs(y) < 0.1 and r == nav.config.block_radius_m
    # the zone is kept in its experience's frame: as the map moves, it follows
    em = nav.slam.experience_map
    em.poses[:, 1] += 1.0
    assert np.allclose(nav._blocked_zones()[0, :2], (x, y + 1.0))


def test_by_default_a_stall_blocks_the_route_points_ahead():
    """By default (``block_at="route"``) the route points 0.6-2.5 m ahead become zones, so past the
    wall too; an unknown choice is refused by name."""
    nav = _stuck_before_a_wall(NavigatorConfig().stall_s + 1.0)
    zones = nav._blocked_zones()
    x, _, _ = nav.pose
    assert zones is not None and len(zones) > 3
    d = x - zones[:, 0]
    assert d.min() >= nav.config.block_radius_m - 1e-9 and d.max() <= nav.config.failure_reach_m
    with pytest.raises(TaskError, match="block_at"):
        RatSLAMNavigator(("a",), ANGLES, 0.2, NavigatorConfig(block_at="door"))


def test_crossings_block_only_where_the_map_links_run_through_the_wall():
    """With ``block_at="crossings"`` a stall blocks one small zone where the links back to the
    start run through the wall the laser sees 2 m ahead (a shut door's leaf), nothing before or
    past it; a link that runs beside the wall is not taxed, one through it is."""
    nav = _stuck_before_a_wall(NavigatorConfig().stall_s + 1.0, block_at="crossings")
    zones = nav._blocked_zones()
    assert zones is not None and len(zones) == 1, zones
    x, y, r = zones[0]
    assert abs(x - 2.0) <= 0.1 and abs(y) < 0.1 and r == nav.config.crossing_radius_m
    from ratslam.planning import segments_through
    beside = segments_through(np.array([[2.5, 0.4], [1.0, 0.0]]), np.array([[1.5, 0.4], [3.0, 0.0]]), zones)
    assert beside.tolist() == [0.0, 1.0]


def test_crossings_block_every_pass_through_the_wall_and_keep_the_zones_apart():
    """Two more passes run through the wall 0.8 m either side of the first: blocking again adds
    a zone on each where it meets the wall and keeps the first one (they do not overlap)."""
    nav = _stuck_before_a_wall(NavigatorConfig().stall_s + 1.0, block_at="crossings")
    em = nav.slam.experience_map
    for y in (0.8, -0.8):
        a = em._add_experience(np.array([3.0, y, math.pi]), (0.0, 0.0, 0.0), 0, nav.time)
        b = em._add_experience(np.array([1.0, y, math.pi]), (0.0, 0.0, 0.0), 0, nav.time)
        em._add_link(a, b, nav.time, 0, np.array([2.0, 0.0, 0.0]))
    assert nav._block_crossings()
    zones = nav._blocked_zones()
    assert len(zones) == 3, zones
    assert np.allclose(np.sort(zones[:, 1]), [-0.8, 0.0, 0.8], atol=0.1) and np.all(np.abs(zones[:, 0] - 2.0) <= 0.15)


def test_crossings_fall_back_to_the_route_points_when_no_link_crosses_an_obstacle():
    """Stalled with nothing in sight (no link runs through an obstacle): the route points ahead
    are blocked, as by default; bad crossing settings are refused by name."""
    nav = _stuck_before_a_wall(NavigatorConfig().stall_s + 1.0, wall=None, block_at="crossings")
    zones = nav._blocked_zones()
    assert zones is not None and len(zones) > 3 and np.all(zones[:, 2] == nav.config.block_radius_m)
    for bad in ({"crossing_reach_m": 0.0}, {"crossing_radius_m": math.inf}):
        with pytest.raises(TaskError, match=next(iter(bad))):
            RatSLAMNavigator(("a",), ANGLES, 0.2, NavigatorConfig(**bad))


def test_links_made_after_the_tour_that_keep_failing_are_dropped_tour_links_are_not():
    """Stalled a minute (several stalls): the links just ahead lose confidence each time. Made
    on the tour, they stay at a floor (the door will open); made since, they are removed."""
    tour = _stuck_before_a_wall(60.0, tour_end=1e9)
    links = tour.slam.experience_map.links()
    assert tour.slam.experience_map.n_links == len(links["src"]) and tour.link_failures >= 3
    assert links["confidence"].min() >= 0.1
    since = _stuck_before_a_wall(60.0, tour_end=-1.0)
    assert len(since.slam.experience_map.links()["src"]) < len(links["src"])


def test_the_route_is_joined_only_where_the_way_is_clear_of_the_laser_grid():
    """Facing a wall 2 m ahead (map x = 2): a route point before it can be joined, one past it
    cannot (the robot would push at the wall), one off to the side can."""
    nav = _stuck_before_a_wall(1.0, join_clear_m=0.1)
    x, y, _ = nav.pose
    ok = nav._clear_way((x, y), np.array([[3.0, 0.0], [1.5, 0.0], [3.5, 1.0]]))
    assert ok.tolist() == [True, False, True]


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


def _two_passes_and_a_detour(**config):
    """Pass A runs straight along y = 0 from x = 0 to the goal at x = 10 (1 s a link); pass B runs
    beside it at y = 0.3 from x = 3 to x = 6 and leads, from x = 3, round a 17 m detour to the
    goal. The robot stands at (5, 0.15) following a route along A, its laser track anchored on B."""
    nav = RatSLAMNavigator(("start", "goal"), ANGLES, 0.2, NavigatorConfig(tour_laser_closures=False, **config))
    em = nav.slam.experience_map

    def chain(points, first=None):
        ids = ([first] if first is not None else []) + \
              [em._add_experience(np.array([x, y, 0.0]), (0.0, 0.0, 0.0), 0, 0.0) for x, y in points]
        for a, b in zip(ids, ids[1:]):
            em.rel_time = 1.0
            em._add_link(a, b, 0.0, 0, np.r_[em.poses[b, :2] - em.poses[a, :2], 0.0])
        return ids

    a = chain([(x, 0.0) for x in np.arange(0.0, 10.01, 0.5)])
    b = chain([(x, 0.3) for x in np.arange(6.0, 2.99, -0.5)])
    detour = [(3.0, y) for y in np.arange(0.8, 5.01, 0.5)] + [(x, 5.0) for x in np.arange(3.5, 10.01, 0.5)] + \
             [(10.0, y) for y in np.arange(4.5, 0.49, -0.5)]
    last = chain(detour, first=b[-1])[-1]
    em.rel_time = 1.0
    em._add_link(last, a[-1], 0.0, 0, np.array([0.0, -0.5, 0.0]))
    anchor = b[2]   # at x = 5
    nav.tracker.seed(anchor, np.zeros(3))
    nav._route_exps = np.array(a, np.int64)
    return nav, a, b, anchor


def test_the_route_being_driven_stays_a_start_when_the_anchor_flips_to_a_parallel_pass():
    """Planned from the anchor alone (the default), the route runs back along B and round the
    detour; with ``keep_route`` the route along A, which passes the robot in sight, is the
    quicker start and is kept. Blocked ahead on A (a stall's zone), the detour wins again."""
    nav, a, b, anchor = _two_passes_and_a_detour(keep_route=True)
    route = nav._route_from_near(a[-1], anchor, 5.0, 0.15, None)
    assert set(route.experiences.tolist()) <= set(a) and route.travel_time < 12.0
    shut = nav._route_from_near(a[-1], anchor, 5.0, 0.15, np.array([[8.0, 0.0, 0.6]]))
    assert shut.experiences[0] == anchor and not set(shut.experiences.tolist()) <= set(a)
    off, a, b, anchor = _two_passes_and_a_detour()
    route = off._route_from_near(a[-1], anchor, 5.0, 0.15, None)
    assert route.experiences[0] == anchor and route.travel_time > 20.0


def test_a_stall_off_the_route_blames_the_routes_nearest_stretch_with_blame_off_route():
    """The local planner has taken the robot 3 m off its route (round a shut door): by default
    a stall then finds no route experience within ``failure_reach_m`` and blames nothing; with
    ``blame_off_route`` the stretch of the route nearest the robot is blocked and its links
    lose confidence."""
    for blame in (False, True):
        nav = _stuck_before_a_wall(1.0, blame_off_route=blame)
        assert len(nav._route_exps) >= 2 and not nav._blocked
        nav.slam.experience_map.rel[1] += 3.0        # sideways, in the active experience's frame
        x, y, _ = nav.pose
        route = nav.slam.experience_map.poses[nav._route_exps]
        assert np.hypot(route[:, 0] - x, route[:, 1] - y).min() > nav.config.failure_reach_m
        nav._stalled()
        zones = nav._blocked_zones()
        if blame:
            assert zones is not None and len(zones) > 0 and nav.link_failures > 0
            assert np.all(np.abs(zones[:, 1]) < 0.1)     # on the route, not where the robot stands
        else:
            assert zones is None and nav.link_failures == 0


def _person_at(y: float, x: float = 1.5, radius: float = 0.25) -> np.ndarray:
    """Ranges to a person (a circle) ``x`` m ahead of the laser and ``y`` m to its left."""
    c, s = np.cos(ANGLES), np.sin(ANGLES)
    b = x * c + y * s
    disc = b * b - (x * x + y * y - radius * radius)
    hit = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    return np.minimum(np.where(hit > 0, hit, np.inf), FREE)


def test_a_stall_behind_a_person_walking_past_blames_nothing_with_yield_to_movers():
    """A person crossing 1.5 m ahead (0.5 m/s, back and forth) holds the robot up: by default
    the stall blocks the way and lowers its links as for a shut door; with
    ``yield_to_movers`` nothing is blamed for the first ``mover_yields`` stalls, and a wall
    (nothing moves) is blamed as before."""
    def walker(k: int) -> np.ndarray:
        phase = (0.1 * k) % 4.0                      # 0.1 m a frame, 2 m across and back
        return _person_at((phase if phase < 2.0 else 4.0 - phase) - 1.0)

    stall = NavigatorConfig().stall_s + 1.0
    default = _stuck_before_a_wall(stall, scan_at=walker)
    assert default._blocked and default.link_failures > 0
    nav = _stuck_before_a_wall(stall, scan_at=walker, yield_to_movers=True)
    assert not nav._blocked and nav.link_failures == 0 and nav.stalls_yielded == 1
    assert nav.end(False).stalls_yielded == 1             # the delivery's report counts it too
    # the yields run out: a person pacing before a shut door cannot excuse it for ever
    nav = _stuck_before_a_wall(3 * stall, scan_at=walker, yield_to_movers=True)
    assert nav.stalls_yielded == nav.config.mover_yields and nav._blocked and nav.link_failures > 0
    wall = _stuck_before_a_wall(stall, yield_to_movers=True)
    assert wall._blocked and wall.link_failures > 0 and wall.stalls_yielded == 0


def test_an_excused_stall_holds_the_robot_still_for_mover_hold_s():
    """With ``mover_hold_s``, the robot stands still that long after a stall excused for a
    person walking past (no stall counts meanwhile), then drives on; by default it drives
    on at once."""
    def walker(k: int) -> np.ndarray:
        phase = (0.1 * k) % 4.0
        return _person_at((phase if phase < 2.0 else 4.0 - phase) - 1.0)

    stall_s, hold_s, dt = NavigatorConfig().stall_s, 4.0, 0.2
    frames = int((stall_s + hold_s + 3.0) / dt)
    held: list = []
    nav = _stuck_before_a_wall(frames * dt, scan_at=walker, actions=held, yield_to_movers=True, mover_hold_s=hold_s)
    assert nav.stalls_yielded == 1 and nav.link_failures == 0 and not nav._blocked
    moving = np.array([np.any(a != 0) for a in held])
    still = np.flatnonzero(~moving)
    # one run of still frames, hold_s long, starting where the stall was excused
    assert len(still) == round(hold_s / dt) and np.all(np.diff(still) == 1), still
    assert abs(still[0] * dt - stall_s) <= 2 * dt and moving[still[-1] + 1:].all()
    at_once: list = []
    _stuck_before_a_wall(frames * dt, scan_at=walker, actions=at_once, yield_to_movers=True)
    assert all(np.any(a != 0) for a in at_once)
    with pytest.raises(TaskError, match="mover_hold_s"):
        NavigatorConfig(mover_hold_s=-1.0)
    with pytest.raises(TaskError, match="mover_heading_deg"):
        NavigatorConfig(mover_heading_deg=math.nan)


def _strayed(limit: float, jump: float):
    """Two aisles 4 m apart, y = 0 and y = 4, each a chain of experiences 0.5 m apart (the
    tour's, each with its scan, frozen). The laser track holds at (3, 0) in the first; RatSLAM has
    just recognised the look-alike experience ``jump`` m up at (3, jump) and linked to it."""
    cfg = NavigatorConfig(tour_laser_closures=False, slam_follows_track_m=limit)
    nav = RatSLAMNavigator(("start", "goal"), ANGLES, 0.2, cfg)
    em = nav.slam.experience_map
    ids = {}
    for y in (0.0, jump):
        prev = None
        for x in np.arange(0.0, 6.01, 0.5):
            i = em._add_experience(np.array([x, y, 0.0]), (2.0 * x, 2.0 * y + 1.0, 0.0), 0, 0.0)
            nav.tracker.add_reference(i, np.full(len(ANGLES), FREE))
            if prev is not None:
                em.rel_time = 0.5
                em._add_link(prev, i, 0.0, 0, np.array([0.5, 0.0, 0.0]))
            ids[(float(x), y)], prev = i, i
    nav._tour_end_time, nav._touring = 0.0, False
    em.freeze()                                       # the tour map keeps its poses (freeze_tour_map)
    here, there = ids[(3.0, 0.0)], ids[(3.0, jump)]
    nav.tracker.seed(here, np.array([0.1, 0.0, 0.0]))
    em.relocate(ids[(2.5, 0.0)], np.array([0.5, 0.0, 0.0]))
    before = len(em.loop_closures)
    em.close_loop(there, np.zeros(3), 1.0)            # the false recognition: a link 4 m long in no time
    return nav, before, ids[(2.5, 0.0)], there, here


def test_ratslam_put_back_on_the_laser_track_when_a_look_alike_view_moves_it_away():
    """With ``slam_follows_track_m``, RatSLAM's pose 4 m off the track: the closure it just made
    is dropped and it continues from the track's anchor, at the track's pose; not while the
    track itself has just jumped. Within the limit, or off (the default), nothing changes."""
    nav, before, src, there, here = _strayed(1.5, 4.0)
    em = nav.slam.experience_map
    assert em.find_link(src, there) >= 0 and em.current == there
    nav._follow_track(before)
    assert em.find_link(src, there) < 0 and nav.closures_dropped == 1 and nav.slam_relocalisations == 1
    assert em.current == here and np.allclose(nav.slam.robot_map_pose, nav.pose)
    assert np.allclose(nav.pose, [3.1, 0.0, 0.0])
    nav._follow_track(len(em.loop_closures))          # back on the track: nothing more to do
    assert nav.slam_relocalisations == 1
    # the track itself has just jumped 3 m: RatSLAM is left alone for slam_follow_hold_s
    nav, before, src, there, here = _strayed(1.5, 4.0)
    nav._last_track = np.array([3.1, 3.0])
    nav._follow_track(before)
    assert nav.slam_relocalisations == 0 and nav.slam.experience_map.current == there
    nav.time += nav.config.slam_follow_hold_s
    nav._follow_track(before)
    assert nav.slam_relocalisations == 1 and nav.slam.experience_map.current == here
    for limit, jump in ((1.5, 1.0), (0.0, 4.0)):
        nav, before, src, there, _ = _strayed(limit, jump)
        nav._follow_track(before)
        em = nav.slam.experience_map
        assert em.find_link(src, there) >= 0 and em.current == there and nav.slam_relocalisations == 0


def _two_ways(margin: float):
    """From S at (0, 0) two ways to G at (10, 0): the upper one along y = 1 (10 links of 1 s),
    the lower along y = -1 (10 links of 0.9 s: 9 s). The robot stands at S driving the upper."""
    nav = RatSLAMNavigator(("start", "goal"), ANGLES, 0.2,
                           NavigatorConfig(tour_laser_closures=False, route_margin_s=margin))
    em = nav.slam.experience_map
    s = em._add_experience(np.array([0.0, 0.0, 0.0]), (0.0, 0.0, 0.0), 0, 0.0)
    g = em._add_experience(np.array([10.0, 0.0, 0.0]), (0.0, 0.0, 0.0), 0, 0.0)
    ways = {}
    for y, dt in ((1.0, 1.0), (-1.0, 0.9)):
        ids = [s] + [em._add_experience(np.array([x, y, 0.0]), (0.0, 0.0, 0.0), 0, 0.0) for x in range(1, 10)] + [g]
        for a, b in zip(ids, ids[1:]):
            em.rel_time = dt
            em._add_link(a, b, 0.0, 0, np.r_[em.poses[b, :2] - em.poses[a, :2], 0.0])
        ways[y] = ids
    nav.tracker.seed(s, np.zeros(3))
    nav._route_exps = np.array(ways[1.0], np.int64)
    return nav, ways, s, g


def test_the_route_being_driven_is_kept_unless_a_fresh_plan_is_quicker_by_the_margin():
    """The fresh plan takes the lower way (9 s); with a 5 s margin the upper way being driven is
    kept, joined at its farthest point near the robot (1.4 m at the driving speed, then 9 s
    of links); with 0.5 s, or off, the fresh plan wins; a blocked zone
    on the upper way makes it cost 600 s more and the fresh plan wins."""
    nav, ways, s, g = _two_ways(5.0)
    fresh = nav.slam.planner.route(g, s)
    assert fresh.experiences.tolist() == ways[-1.0] and fresh.travel_time == pytest.approx(9.0)
    kept = nav._keep_driven(fresh, g, 0.0, 0.0, None)
    assert kept.experiences.tolist() == ways[1.0][1:]
    assert kept.travel_time == pytest.approx(math.sqrt(2.0) / nav._speed() + 9.0)
    assert nav.routes_kept == 1
    np.testing.assert_allclose(kept.waypoints[0], [1.0, 1.0])
    shut = np.array([[5.0, 1.0, 0.3]])
    fresh_shut = nav.slam.planner.route(g, s, blocked=shut)
    assert nav._keep_driven(fresh_shut, g, 0.0, 0.0, shut) is fresh_shut
    for margin in (0.5, 0.0):
        nav, ways, s, g = _two_ways(margin)
        fresh = nav.slam.planner.route(g, s)
        assert nav._keep_driven(fresh, g, 0.0, 0.0, None) is fresh
