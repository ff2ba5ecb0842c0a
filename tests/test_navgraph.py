"""The navigation graph (object-search paper): nodes, door nodes from the laser, rooms,
naming and planning, against closed-form worlds ray-cast here and networkx."""

import math

import numpy as np
import pytest

from ratslam.errors import ConfigError
from ratslam.navgraph import NavGraphConfig, NavigationGraph

ANGLES = np.deg2rad(np.linspace(-90.0, 90.0, 181))
LASER_FORWARD = 0.16


def _cast(segments: np.ndarray, origin, heading: float, max_range: float = 8.0) -> np.ndarray:
    """Ranges from ``origin`` along the beams (heading + ANGLES) to the nearest of ``segments``
    (K, 4: x0, y0, x1, y1), ``max_range`` where none is hit."""
    d = np.column_stack([np.cos(heading + ANGLES), np.sin(heading + ANGLES)])
    p, q = segments[:, :2], segments[:, 2:]
    e = q - p
    o = np.asarray(origin, float)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = p[None, :, :] - o[None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    return np.minimum(np.where(ok, t, np.inf).min(axis=1), max_range)


def _box(x0, y0, x1, y1):
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


def _two_rooms(door=(1.55, 2.45), thickness=0.1, width=8.0):
    """Two 4 x 4 m rooms side by side, the wall between them at x = 4 with a doorway."""
    segs = _box(0.0, 0.0, width, 4.0)
    a, b = 4.0 - thickness / 2, 4.0 + thickness / 2
    for y0, y1 in ((0.0, door[0]), (door[1], 4.0)):
        segs += _box(a, y0, b, y1)
    return np.array(segs, float)


def _drive(graph, segments, path, step=0.1):
    """Drive along the polyline ``path`` (heading along it), feeding the graph every ``step`` m."""
    path = np.asarray(path, float)
    for p, q in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.hypot(*(q - p)) / step)))
        th = math.atan2(q[1] - p[1], q[0] - p[0])
        for f in np.linspace(0.0, 1.0, n, endpoint=False):
            xy = p + f * (q - p)
            laser = xy + LASER_FORWARD * np.array([math.cos(th), math.sin(th)])
            graph.update((xy[0], xy[1], th), _cast(segments, laser, th), ANGLES)
    th = math.atan2(*(path[-1] - path[-2])[::-1])
    graph.update((*path[-1], th), _cast(segments, path[-1] + LASER_FORWARD * np.array([math.cos(th), math.sin(th)]), th),
                 ANGLES)
    return graph


def test_a_doorway_driven_through_becomes_one_door_node_between_two_rooms():
    """Through a 0.9 m doorway in a 0.1 m wall: one door node within 0.15 m of the doorway's
    centre, the nodes either side in two rooms, about one node a metre."""
    world = _two_rooms()
    g = _drive(NavigationGraph(), world, [(0.6, 2.0), (7.4, 2.0)])
    doors = g.doors()
    assert len(doors) == 1 and np.hypot(*(doors[0] - (4.0, 2.0))) < 0.15
    rooms = g.rooms()
    xy = g.positions
    assert rooms[g.is_door].tolist() == [-1]
    assert set(rooms[xy[:, 0] < 3.8]) == {0} and set(rooms[xy[:, 0] > 4.2]) == {1}
    assert 6 <= g.n_nodes <= 9
    # driven back the same way: the same door, no new one; the rooms stay two
    _drive(g, world, [(7.4, 2.0), (0.6, 2.0)])
    assert len(g.doors()) == 1 and set(g.rooms()[~g.is_door]) == {0, 1}


def test_a_doorway_crossed_at_a_slant_is_found_at_its_centre():
    """A 1.6 m doorway crossed at 30 degrees: the width across the robot is 1.6 / cos 30 = 1.85 m,
    above the 1.7 m a doorway may have, so this scan's width alone misses it; the narrowest chord
    through the laser over the last metre's scans is the doorway's own 1.6 m, and the door node
    stands within 0.15 m of the doorway's centre (the chord's middle), not where the laser was."""
    world = _two_rooms(door=(1.2, 2.8))
    th = math.radians(30.0)
    way = np.array([math.cos(th), math.sin(th)])
    path = [np.array([4.0, 2.0]) - 3.0 * way, np.array([4.0, 2.0]) + 3.0 * way]
    g = _drive(NavigationGraph(), world, path)
    doors = g.doors()
    assert len(doors) == 1 and np.hypot(*(doors[0] - (4.0, 2.0))) < 0.15
    assert set(g.rooms()[g.positions[:, 0] < 3.5]) == {0} and set(g.rooms()[g.positions[:, 0] > 4.5]) == {1}
    this_scan_only = _drive(NavigationGraph(NavGraphConfig(scan_memory_m=0.0)), world, path)
    assert len(this_scan_only.doors()) == 0


def test_a_pass_through_a_known_doorway_that_the_laser_missed_does_not_join_the_rooms():
    """Through the doorway once with the laser (the door found, its jambs measured), then from a
    node west of it straight to a node east of it with no scans (a pass the detector cannot
    see): the link goes through the door node, so the rooms stay two; a link between two nodes
    on one side of the wall is not routed through it."""
    world = _two_rooms(door=(1.2, 2.8))
    g = _drive(NavigationGraph(), world, [(0.6, 2.0), (7.4, 2.0)])
    assert len(g.doors()) == 1 and set(g.rooms()[~g.is_door]) == {0, 1}
    door = int(np.flatnonzero(g.is_door)[0])
    xy = g.positions
    west = [k for k in range(g.n_nodes) if k != door and 2.5 < xy[k, 0] < 3.9]
    east = [k for k in range(g.n_nodes) if k != door and 4.1 < xy[k, 0] < 5.5]
    far_west = [k for k in range(g.n_nodes) if xy[k, 0] < 2.5]
    assert west and east and far_west
    before = set(g.edges)
    for k in (far_west[-1], east[0], west[0]):   # revisits: the robot is at each node in turn
        g.update((xy[k, 0], xy[k, 1] + 0.3, 0.0))
    new = set(g.edges) - before
    assert (min(far_west[-1], east[0]), max(far_west[-1], east[0])) not in new
    assert set(g.rooms()[~g.is_door]) == {0, 1}
    assert (min(door, east[0]), max(door, east[0])) in g.edges and (min(door, west[0]), max(door, west[0])) in g.edges
    before = set(g.edges)
    g.update((xy[far_west[0], 0], xy[far_west[0], 1] + 0.3, math.pi))   # west to farther west
    assert set(g.edges) - before == {(min(west[0], far_west[0]), max(west[0], far_west[0]))}


def test_a_wide_opening_or_a_long_narrow_corridor_is_no_door():
    """A 2 m gap in the wall is open plan (one room); a 3 m corridor 1 m wide between the rooms is
    a passage, not a doorway (too deep)."""
    open_plan = _drive(NavigationGraph(), _two_rooms(door=(1.0, 3.0)), [(0.6, 2.0), (7.4, 2.0)])
    assert len(open_plan.doors()) == 0 and set(open_plan.rooms()) == {0}
    corridor = _two_rooms(door=(1.5, 2.5), thickness=3.0, width=11.0)
    g = _drive(NavigationGraph(), corridor, [(0.6, 2.0), (10.4, 2.0)])
    assert len(g.doors()) == 0


def test_rooms_named_by_the_guide_and_a_path_planned_through_the_door():
    """Three rooms in a row, doors at x = 4 and x = 8; the guide names each room in it; the
    planned path from the first room to the last goes through both doors and matches networkx."""
    import networkx as nx

    segs = _box(0.0, 0.0, 12.0, 4.0)
    for x in (4.0, 8.0):
        for y0, y1 in ((0.0, 1.55), (2.45, 4.0)):
            segs += _box(x - 0.05, y0, x + 0.05, y1)
    world = np.array(segs, float)
    g = NavigationGraph()
    for name, (a, b) in zip(("kitchen", "hall", "lab"), (((0.6, 2.0), (3.0, 2.0)), ((3.0, 2.0), (7.0, 2.0)),
                                                         ((7.0, 2.0), (11.4, 2.0)))):
        _drive(g, world, [a, b])
        g.name_room(name)
    assert len(g.doors()) == 2
    names = g.room_names()
    assert sorted(names.values()) == ["hall", "kitchen", "lab"]
    kitchen, lab = g.nodes_in("kitchen"), g.nodes_in("lab")
    assert np.all(g.positions[kitchen, 0] < 4.0) and np.all(g.positions[lab, 0] > 8.0)
    path = g.plan(int(kitchen[0]), int(lab[-1]))
    assert set(np.flatnonzero(g.is_door)) <= set(path.tolist())
    ref = nx.Graph()
    for a, b in g.edges:
        ref.add_edge(a, b, weight=float(np.hypot(*(g.positions[a] - g.positions[b]))))
    expected = nx.shortest_path_length(ref, int(kitchen[0]), int(lab[-1]), weight="weight")
    assert g.path_length(path) == pytest.approx(expected, rel=1e-6)
    # the nodes to search from: no door and no neighbour of one
    search = g.search_nodes()
    doors = set(np.flatnonzero(g.is_door))
    assert not doors & set(search.tolist())
    assert all(not ({a, b} & doors and {a, b} & set(search.tolist())) for a, b in g.edges)
    with pytest.raises(ConfigError, match="office"):
        g.nodes_in("office")


def test_bad_settings_and_inputs_are_refused_by_name():
    for field, bad in (("node_spacing_m", 0.0), ("door_max_width_m", math.nan), ("revisit_m", 2.0),
                       ("approach_m", -1.0), ("wide_m", 1.0), ("scan_memory_m", -0.5), ("chord_spread_deg", 90.0),
                       ("chord_spread_deg", math.nan)):
        with pytest.raises(ConfigError) as e:
            NavGraphConfig(**{field: bad})
        assert field in str(e.value) or "door_max_width_m" in str(e.value)
    g = NavigationGraph()
    with pytest.raises(ConfigError, match="pose"):
        g.update((math.nan, 0.0, 0.0))
    with pytest.raises(ConfigError, match="no node yet"):
        g.name_room("kitchen")
    g.update((0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="goal"):
        g.plan(0, 5)
    with pytest.raises(ConfigError, match="room_name"):
        g.name_room("")


def test_in_the_simulator_every_door_driven_through_is_found_and_nothing_else():
    """office_small's tour driven in MuJoCo (laser only, doors open, no people), the graph fed
    the true pose and the simulated laser: every door the robot drove through (its path within
    0.15 m of the door's centre) has a door node within 0.3 m; every door node stands in a
    narrow place of the floor (a doorway, or a gateway between furniture: the paper's
    "door/gateway nodes"), most of them at real doors; each room of the graph lies in one room
    or corridor of the floor plan."""
    from dataclasses import replace

    from sim.config import SimConfig, sensors_from_names
    from sim.follower import RouteFollower
    from sim.sensors import laser_angles
    from sim.simulator import Simulator
    from sim.world import tour_route

    cfg = replace(SimConfig(), sensors=sensors_from_names(["laser"]), people=False, door_schedule=False)
    with Simulator("office_small", cfg, 0) as sim:
        plan = sim.plan
        las = cfg.sensors.laser
        angles = laser_angles(las.beams, las.fov_deg)
        route = tour_route(plan)
        driver = RouteFollower(route.waypoints, route.loop, cfg.robot, angles)
        frame = sim.reset()
        g = NavigationGraph(NavGraphConfig(laser_forward_m=las.forward_m, max_range_m=las.max_range))
        path = []
        for _ in range(int(400.0 / cfg.frame_dt)):
            frame = sim.step(*driver.command(frame.pose, frame.laser, frame.collision, cfg.frame_dt))
            g.update(frame.pose, frame.laser, angles)
            path.append(frame.pose[:2])
    path = np.array(path)
    true = np.array([d.center for d in plan.doors if d.open])
    found = g.doors()
    passed = [t for t in true if np.hypot(*(path - t).T).min() < 0.15]
    assert len(passed) >= 6
    for t in passed:
        assert np.hypot(*(found - t).T).min() < 0.3, t
    from sim.occupancy import OccupancyConfig, build_occupancy

    grid = build_occupancy(plan, OccupancyConfig(resolution=0.05, robot_radius=0.0, doors="all"))
    at_doors = np.array([np.hypot(*(true - f).T).min() < 0.5 for f in found])
    assert np.all(grid.clearance_at(found[:, 0], found[:, 1]) < 0.5 * g.config.door_max_width_m + 0.1)
    assert at_doors.mean() >= 0.8, found[~at_doors]
    rooms = g.rooms()
    xy = g.positions
    for r in set(rooms[rooms >= 0].tolist()):
        where = [plan.room_at(float(x), float(y)) for x, y in xy[rooms == r]]
        named = [w for w in where if w is not None]
        top = max(set(named), key=named.count)
        assert named.count(top) >= 0.9 * len(where), (r, where)
