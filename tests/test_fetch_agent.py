"""The fetch agent's parts: closed-loop motions over Fetch-v0 against the simulator's ground
truth, the SIFT match scale against a closed-form rescaling, rooms from the guide's names
on a graph whose door was missed, and the tour behind the oracle wrapper."""

import math
from dataclasses import replace
from types import SimpleNamespace

import cv2
import gymnasium as gym
import numpy as np
import pytest

from ratslam.navgraph import NavigationGraph
from tasks.agents.fetch_agent import EnvWorld, FetchAgent, FetchAgentConfig
from tasks.agents.match_range import homography_scale, match_scale
from tasks.agents.scan_tracking import advance
from tasks.fetch import AGENT_INFO_KEYS
from tasks.registration import register_envs
from tasks.wrappers import AgentInfo

register_envs()

TINY = {"ptz": {"width": 32, "height": 24}, "laser": {"beams": 181}}


def _make(**kw):
    kw.setdefault("sensors", TINY)
    return AgentInfo(gym.make("ratsim/Fetch-v0", floor="office_small", **kw), AGENT_INFO_KEYS)


@pytest.fixture
def in_room_2():
    """(env, agent, world): a fresh agent standing at room_2's centre, odometry without noise."""
    env = _make(odometry_noise="none")
    try:
        obs, _ = env.reset(seed=0, options={"start": "room_2_centre"})
        agent = FetchAgent({})
        yield env, agent, EnvWorld(env, obs, agent)
    finally:
        env.close()


def test_turn_and_forward_reach_their_targets_by_odometry(in_room_2):
    env, agent, world = in_room_2
    x0, y0, th0 = env.truth["pose"]
    out = world.turn(math.pi / 2)
    x1, y1, th1 = env.truth["pose"]
    assert abs(math.remainder(th1 - th0 - math.pi / 2, 2 * math.pi)) < math.radians(2)
    assert sum(o.turn_rad for o in out.odometry) == pytest.approx(math.pi / 2, abs=math.radians(2))
    free = float(np.asarray(world.laser())[len(world.laser()) // 2])
    d = min(1.0, free - 0.6)
    assert d > 0.3, free
    out = world.forward(d)
    x2, y2, _ = env.truth["pose"]
    assert not out.blocked and math.hypot(x2 - x1, y2 - y1) == pytest.approx(d, abs=0.04)
    assert len(out.odometry) == len(out.scans)
    # straight at the wall: the laser stops it short of it, no collision
    out = world.forward(30.0)
    assert out.blocked and env.truth["collisions"] == 0
    assert world._ahead_m() < agent.config.stop_m + 0.15


def test_a_planned_drive_finds_the_door_a_straight_leg_would_miss():
    """From the corridor beside room_2's west door to a point in the room whose straight line
    runs into the wall: the laser planner takes the door (ground truth: arrived, no collision)."""
    env = _make(odometry_noise="none")
    try:
        obs, _ = env.reset(seed=0, options={"start": (24.6, 7.3, math.pi / 2)})
        agent = FetchAgent({}, FetchAgentConfig(local_planner=True))
        world = EnvWorld(env, obs, agent)
        goal = np.array([24.6, 9.6])
        assert math.hypot(*(goal - np.asarray(env.truth["pose"][:2]))) > 2.0
        out = world.drive(2.3, 0.0)  # straight ahead (north), through the wall west of the door
        x, y, _ = env.truth["pose"]
        assert not out.blocked and math.hypot(x - goal[0], y - goal[1]) < 0.25, (x, y)
        assert env.truth["collisions"] == 0
        assert sum(o.forward_m for o in out.odometry) > 2.3 + 0.5  # it went round, by the door
        straight = FetchAgent({}, FetchAgentConfig(local_planner=False))  # turn, then straight
        obs, _ = env.reset(seed=0, options={"start": (24.6, 7.3, math.pi / 2)})
        assert EnvWorld(env, obs, straight).forward(2.3).blocked  # the old way stops at the wall
    finally:
        env.close()


def test_wait_stopped_returns_with_the_head_at_its_new_targets(in_room_2):
    """New targets go out with the next step: the head's report is read only after it."""
    _, _, world = in_room_2
    for target in ((60.0, -8.0, 1.0), (-30.0, 5.0, 4.0)):
        world.ptz(*target)
        world.wait_stopped()
        pan, tilt, zoom, moving = world.ptz_reading()
        assert not moving and (pan, tilt) == pytest.approx(target[:2], abs=1e-3)
        assert zoom == pytest.approx(target[2], rel=1e-4)


def test_match_scale_recovers_a_known_rescaling():
    from ratslam.objects.verify import extract_sift, verify

    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (320, 240), interpolation=cv2.INTER_NEAREST)
    base = cv2.GaussianBlur(base, (0, 0), 1.5)
    kp, desc = extract_sift(base)
    model = SimpleNamespace(name="pattern", sift_keypoints=kp, sift_descriptors=desc, n_training_features=len(kp), surface="plane")
    for s in (0.5, 0.8):
        small = cv2.resize(base, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        scene = np.full((480, 640, 3), 128, np.uint8)
        scene[100:100 + small.shape[0], 150:150 + small.shape[1]] = small
        r = verify(model, scene)
        assert r.recognised
        assert match_scale(model, scene, r.scene_points) == pytest.approx(s, rel=0.05)


def test_homography_scale_is_the_vertical_scale_in_closed_form():
    """A face turned about the vertical shrinks across, not up: the vertical scale is the range's."""
    for s, across in ((2.0, 1.0), (0.5, 0.4)):
        h = np.array([[s * across, 0.0, 30.0], [0.0, s, 12.0], [0.0, 0.0, 1.0]])
        assert homography_scale(h, (50.0, 80.0)) == pytest.approx(s, rel=1e-9)
    # a projective one: the Jacobian at the point, against finite differences
    h = np.array([[1.2, 0.1, 5.0], [0.05, 0.9, -3.0], [1e-4, 2e-4, 1.0]])
    f = lambda u, v: (h @ (u, v, 1.0))[:2] / (h @ (u, v, 1.0))[2]
    dv = (f(40.0, 60.0 + 1e-4) - f(40.0, 60.0 - 1e-4)) / 2e-4
    assert homography_scale(h, (40.0, 60.0)) == pytest.approx(float(np.hypot(*dv)), rel=1e-6)


def test_rooms_split_by_the_guides_names_where_a_door_was_missed():
    agent = FetchAgent({})
    g = agent.searcher.graph = NavigationGraph()
    for x in np.arange(0.0, 10.01, 0.25):  # one straight drive, no laser: no door found
        g.update(np.array([x, 0.0, 0.0]))
        if abs(x - 1.0) < 1e-9:
            g.name_room("west")
        if abs(x - 9.0) < 1e-9:
            g.name_room("east")
    assert len(set(g.rooms())) == 1  # the graph has one room ...
    west, east = agent._room_nodes("west"), agent._room_nodes("east")
    # ... which the names split at the midpoint between where they were given
    assert west and east and not set(west) & set(east)
    assert g.positions[west, 0].max() <= 5.0 + 1e-9 and g.positions[east, 0].min() >= 5.0 - 1e-9
    assert set(west) | set(east) == set(int(k) for k in g.search_nodes())
    assert agent._room_nodes("attic") == [int(k) for k in g.search_nodes()]  # never named: search everywhere


def test_search_rings_grow_outward_from_where_the_guide_named_the_room():
    agent = FetchAgent({}, FetchAgentConfig(search_ring_m=3.0))
    g = agent.searcher.graph = NavigationGraph()
    for x in np.arange(0.0, 12.01, 0.25):  # a corridor (x < 6) and a room (x > 6) with no door found between
        g.update(np.array([x, 0.0, 0.0]))
        if abs(x - 10.0) < 1e-9:
            g.name_room("room")           # the guide names only the room, at x = 10
    rings = agent._rings("room")
    xy = g.positions
    (named,) = g.names                    # the node the name was given at
    # the ring is the distance along the graph (the straight drive) from it, in steps of 3 m
    np.testing.assert_array_equal(rings, np.floor(np.abs(xy[:, 0] - xy[named, 0]) / 3.0))
    assert rings[np.argmin(xy[:, 0])] == 3 and rings[np.argmax(xy[:, 0])] == 0
    assert np.all(agent._rings("attic") == 0)                      # never named: one ring, nearest first as before


def test_the_tour_behind_the_oracle_wrapper_names_the_rooms_it_drove_through():
    env = _make(rooms=("room_2", "room_4"))
    try:
        obs, info = env.reset(seed=1, options={"tour": True, "start": "charger"})
        start = np.asarray(env.truth["pose"], float)
        agent = FetchAgent({})
        agent.tour(env, obs, info)  # reads only the guide's words: any other key would raise OracleError
        assert env.truth["outcome"] == "tour_done"
        # laser odometry on the tour (the default: the walls not asked): the heading turned by the estimate (from
        # 0 at the start) is the true turn within 7 degrees at the end (3.9; the wheels alone: 10.9
        # here, 50 on seed 0's tour of room_2 alone)
        turned = math.remainder(np.asarray(env.truth["pose"], float)[2] - start[2] - agent.searcher.estimate[2], 2 * math.pi)
        assert abs(math.degrees(turned)) < 7.0 and agent.log.tour_fixes > 100
        named = set(agent.searcher.graph.names.values())
        assert {"room_2", "room_4"} <= named
        assert agent.scans.tracker is not None and agent.scans.tracker.n_refs >= 10
        for room in ("room_2", "room_4"):
            assert agent._room_nodes(room)
    finally:
        env.close()


def test_the_tours_heading_held_to_the_walls():
    """The same tour with ``wall_heading``: the heading turned by the estimate is the true turn
    within 1 degree at the end (0.3; laser odometry without the walls: 3.9), the axes learnt at
    the charger before the first turn (after it they were 5 degrees off)."""
    env = _make(rooms=("room_2", "room_4"))
    try:
        obs, info = env.reset(seed=1, options={"tour": True, "start": "charger"})
        start = np.asarray(env.truth["pose"], float)
        agent = FetchAgent({}, FetchAgentConfig(wall_heading=True))
        agent.tour(env, obs, info)
        turned = math.remainder(np.asarray(env.truth["pose"], float)[2] - start[2] - agent.searcher.estimate[2], 2 * math.pi)
        assert abs(math.degrees(turned)) < 1.0 and agent.walls.corrections > 100
    finally:
        env.close()


def test_aiming_at_a_point_of_the_estimate_points_the_true_camera_at_it(in_room_2):
    """The approach's aim (body turned to face the point, head straight, tilted over it) and the
    robot-frame declaration of a remembered point, against the simulator's true pose and head."""
    env, agent, world = in_room_2
    x0, y0, th0 = env.truth["pose"]
    ex, ey, eth = agent.searcher.estimate
    ahead, left, dz = 3.0, 1.5, -0.3  # a point 3 m ahead, 1.5 m to the left, 0.3 m under the camera
    point = (ex + ahead * math.cos(eth) - left * math.sin(eth), ey + ahead * math.sin(eth) + left * math.cos(eth))
    true_point = (x0 + ahead * math.cos(th0) - left * math.sin(th0), y0 + ahead * math.sin(th0) + left * math.cos(th0))
    agent._aim_at(world, point, dz, 2.0)
    world.wait_stopped()
    x, y, th = env.truth["pose"]
    pan, tilt, zoom, _ = world.ptz_reading()
    cam = (x + agent.config.camera_forward_m * math.cos(th), y + agent.config.camera_forward_m * math.sin(th))
    bearing = math.atan2(true_point[1] - cam[1], true_point[0] - cam[0])
    d = math.hypot(true_point[0] - cam[0], true_point[1] - cam[1])
    assert abs(math.degrees(math.remainder(th + math.radians(pan) - bearing, 2 * math.pi))) < 1.0
    assert tilt == pytest.approx(math.degrees(math.atan2(dz, d)), abs=0.3) and zoom == pytest.approx(2.0, rel=1e-3)
    # the point in the robot's own frame, as the env would judge a declaration of it
    xr, yr = agent._in_robot_frame(point)
    dx, dy = true_point[0] - x, true_point[1] - y
    assert (xr, yr) == pytest.approx((dx * math.cos(th) + dy * math.sin(th), -dx * math.sin(th) + dy * math.cos(th)), abs=0.03)


def test_teaching_skips_a_face_too_thin_to_learn_instead_of_failing():
    """Seed 2 turns the book so that one taught view shows its 3.5 cm spine: fewer pixels in
    the small RFCH view than the colour codebook has clusters. That view is left out (the run
    used to end with an InputError); the other faces are taught."""
    from benchmarks.kinds.object_search import OBJECT_SEARCH_PARAMS, teach_models
    from ratslam.objects.rfch import RFCHConfig

    env = gym.make("ratsim/Fetch-v0", floor="office_small", objects=("book", "rice"), rooms=("room_2",))
    try:
        task = env.unwrapped.task
        params = dict(OBJECT_SEARCH_PARAMS, objects=list(task.object_names), teaching="views", teaching_views=4)
        models = teach_models(task.plan, params, 2)
    finally:
        env.close()
    assert {n: len(v) for n, v in models.items()} == {"book": 3, "rice": 4}
    assert all(int(m.rfch_mask.sum()) >= RFCHConfig().n_clusters for views in models.values() for m in views)


def _keep_scan(agent, world) -> None:
    """Keep a scan here whatever the spacing (as the tour keeps one every 0.5 m)."""
    agent.scans.last = None
    agent._keep_reference(world.laser())
    agent._anchor_nodes()


def _scans_all_round(agent, world) -> None:
    """A scan here and after each of three quarter turns, then the fourth turn back to the start heading."""
    _keep_scan(agent, world)
    for _ in range(3):
        agent.searcher.observe(world.turn(math.pi / 2), world)
        _keep_scan(agent, world)
    agent.searcher.observe(world.turn(math.pi / 2), world)


def _carry(pose, odo):
    """``pose`` carried by one odometry reading (midpoint heading), as a new array."""
    out = np.array(pose, np.float64)
    advance(out, odo.forward_m, odo.turn_rad, 1.0)
    return out


def test_a_far_fix_is_taken_only_when_a_second_view_confirms_it(in_room_2):
    """Scans kept round a spot of room_2 (no odometry noise: the estimate is the truth in the
    start's frame); the estimate then put 1.5 m off. A fix that far is refused at once and again
    from the same spot, and taken when a second one from another viewpoint agrees: the estimate
    is back within 0.15 m of the truth. Without the rule no fix that far is taken."""
    env, agent, world = in_room_2
    agent.config = replace(agent.config, confirm_jumps=True)
    _scans_all_round(agent, world)
    agent.searcher.observe(world.forward(0.6), world)
    _keep_scan(agent, world)
    offset = np.array([1.5, 0.0, 0.0])
    agent.searcher.estimate = agent.searcher.estimate + offset
    assert not agent.relocalise(world) and agent.log.fixes_rejected["jump"] == 1  # proposed, not taken
    assert not agent.relocalise(world) and agent.log.jumps == 0  # the same view again is no evidence
    agent.searcher.observe(world.turn(math.pi), world)
    agent.searcher.observe(world.forward(0.6), world)
    truth = agent.searcher.estimate - offset
    assert agent.relocalise(world) and agent.log.jumps == 1
    est = agent.searcher.estimate
    assert math.hypot(est[0] - truth[0], est[1] - truth[1]) < 0.15
    agent.config = replace(agent.config, confirm_jumps=False)
    agent.searcher.estimate = est + offset  # the same two views without the rule: nothing that far is taken
    agent.relocalise(world)
    agent.searcher.observe(world.turn(math.pi), world)
    agent.relocalise(world)
    assert agent.log.jumps == 1


def test_the_fetch_track_pulls_an_estimate_off_its_map_back_onto_the_tours_scans(in_room_2):
    """``track_fetch``: scans kept round a spot of room_2 as on a tour (no odometry noise: the
    estimate is the truth in the start's frame), then the estimate put 0.2 m and 3 degrees off
    before the track starts. The track registers the live scan to those scans as the robot turns
    and drives: at the end the estimate is back within 0.08 m and 1 degree of the truth, where
    the same motions by odometry alone carry the error along."""
    env, agent, world = in_room_2
    agent.config = replace(agent.config, track_fetch=True)
    _scans_all_round(agent, world)
    truth = agent.searcher.estimate.copy()
    offset = np.array([0.2, -0.05, math.radians(3)])
    agent.searcher.estimate = truth + offset
    agent.start_tracking()
    plain = agent.searcher.estimate.copy()
    for turn, ahead in ((math.pi / 2, 0.5), (-math.pi, 0.5), (math.pi / 2, 0.3)):
        for motion in (world.turn(turn), world.forward(ahead)):
            agent.searcher.observe(motion, world)
            for o in motion.odometry:  # odometry without noise: the truth, and the offset carried along
                truth, plain = _carry(truth, o), _carry(plain, o)
    est = agent.searcher.estimate
    assert agent.log.relocalisations > 0 and np.allclose(agent.tracked_pose(), est)
    assert math.hypot(est[0] - truth[0], est[1] - truth[1]) < 0.08
    assert abs(math.remainder(est[2] - truth[2], 2 * math.pi)) < math.radians(1)
    assert math.hypot(plain[0] - truth[0], plain[1] - truth[1]) > 0.15


def test_a_tour_loop_closure_pulls_the_drifted_scans_and_the_estimate_back(in_room_2):
    """``tour_closures``: scans kept round a spot of room_2 (no odometry noise: the estimate is
    the truth in the start's frame), then a drive of 1.2 m over which the estimate drifts 0.4 m
    sideways, a scan kept every 0.3 m (a node of the graph placed on the way), and a turn back.
    The live scan fits the spot's scans: the loop closes, the estimate comes back within 0.08 m
    of the truth, the drifted scans move most of the way back (the pose graph spreads the error
    over the drive's links), the first stays put and the graph's nodes move with their scans."""
    env, agent, world = in_room_2
    agent.config = replace(agent.config, tour_closures=True)
    _scans_all_round(agent, world)
    spot = len(agent.scans.poses) - 1
    first = agent.scans.poses[0].copy()
    truth = agent.searcher.estimate.copy()
    drift = np.array([0.0, 0.1, 0.0])  # sideways, 0.1 m a leg
    for _ in range(4):
        motion = world.forward(0.3)
        agent.searcher.observe(motion, world)
        for o in motion.odometry:
            truth = _carry(truth, o)
        agent.searcher.estimate = agent.searcher.estimate + drift
        _keep_scan(agent, world)
    motion = world.turn(math.pi)  # back toward the spot: the view its scans had (facing the wall 0.6 m
    agent.searcher.observe(motion, world)  # ahead, a fit 1.7 m off explains more of the scan than the right one)
    for o in motion.odometry:
        truth = _carry(truth, o)
    nodes_before = agent.searcher.graph.positions
    off = math.hypot(*(agent.scans.poses[-1][:2] - truth[:2]))
    assert off > 0.35
    # only the spot's scans are old enough to close onto (the drive's are the robot's fresh trail)
    agent.scans.config = replace(agent.scans.config, closure_age_s=agent.clock - agent.scans.times[spot] - 1e-6)
    agent._close_tour_loop(world)
    est = agent.searcher.estimate
    assert agent.tour_closures == 1
    assert math.hypot(est[0] - truth[0], est[1] - truth[1]) < 0.08
    assert math.hypot(*(agent.scans.poses[-1][:2] - truth[:2])) < 0.5 * off
    np.testing.assert_allclose(agent.scans.poses[0], first)
    moved = np.hypot(*(agent.searcher.graph.positions - nodes_before).T)
    assert len(moved) >= 2 and moved.max() > 0.1 and moved[0] < 1e-5


def test_an_object_asked_for_again_is_looked_for_where_it_was_declared():
    """``look_where_declared``: told where it declared the rice before and where it stood then
    (here: the true place and a spot in the aisle 1.2 m from it, in its own frame), the agent
    drives back to that spot, aims the head at the point and verifies the rice."""
    from benchmarks.kinds.object_search import OBJECT_SEARCH_PARAMS, teach_models

    env = AgentInfo(gym.make("ratsim/Fetch-v0", floor="office_small", objects=("rice",), rooms=("room_2",),
                             odometry_noise="none", sensors={"ptz": {"width": 640, "height": 480}, "laser": {}}),
                    AGENT_INFO_KEYS)
    try:
        env.reset(seed=0, options={"start": "room_2_centre"})
        task = env.unwrapped.task
        models = teach_models(task.plan, dict(OBJECT_SEARCH_PARAMS, objects=["rice"], teaching="views"), 0)
        ox, oy, oz, _ = task._poses["rice"]
        start = (ox + 3.0, oy + 1.2, 0.0)  # in the aisle 3 m east of it, facing away
        obs, _ = env.reset(options={"continue": True, "start": start, "change": "none"})
        agent = FetchAgent(models)
        world = EnvWorld(env, obs, agent)
        # the agent's frame starts at its pose now: the rice 3 m behind it and 1.2 m to its right
        stood = np.array([ox + 0.3 - start[0], oy + 1.2 - start[1]])  # where the camera stood: in the aisle by the rice
        agent._declared[("rice", "room_2")] = (np.array([ox - start[0], oy - start[1]]), oz + 0.1 - 1.0, stood)
        seen = agent._look_where_declared(world, "rice", "room_2")
        assert seen is not None
        x, y, th = env.truth["pose"]
        cam = (x + agent.config.camera_forward_m * math.cos(th), y + agent.config.camera_forward_m * math.sin(th))
        assert math.hypot(cam[0] - (ox + 0.3), cam[1] - (oy + 1.2)) < 0.35  # back where it stood (arrive_m and odometry)
        # centre_before_declaring: the head on the verified matches, zoomed out; the env's judge sees the rice's centre
        agent._centre_on(world, seen)
        reading = world.ptz_reading()
        assert reading[2] == pytest.approx(max(1.0, seen[3][2] / 2), abs=0.05) and not reading[3]
        assert task.in_view("rice")
    finally:
        env.close()
