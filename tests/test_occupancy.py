"""Occupancy grid: clearance against closed-form distances, connectivity through doors,
geodesic distances and shortest paths against closed-form lengths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.errors import FloorPlanError
from sim.floorplan import FORMAT, load_floorplan, parse_floorplan
from sim.occupancy import (OccupancyConfig, build_occupancy, obstacle_distance, room_connectivity, room_raster)

RES = 0.05


def box(width=6.0, depth=4.0, thickness=0.1, walls_extra=(), doors=(), rooms=None, furniture=()):
    corners = [(0, 0), (width, 0), (width, depth), (0, depth)]
    data = {
        "format": FORMAT, "name": "box", "seed": 0,
        "defaults": {"wall_thickness": thickness},
        "rooms": rooms or [{"name": "r", "kind": "room", "polygon": [list(c) for c in corners]}],
        "walls": [{"id": f"w{i}", "start": list(corners[i]), "end": list(corners[(i + 1) % 4])} for i in range(4)]
        + list(walls_extra),
        "doors": list(doors), "furniture": list(furniture),
    }
    return parse_floorplan(data, file="<box>")


def two_rooms(door_open=True, schedule=()):
    return box(10.0, 6.0, 0.1, walls_extra=[{"id": "mid", "start": [5, 0], "end": [5, 6]}],
               doors=[{"id": "d", "wall": "mid", "position": 3.0, "width": 1.0, "open": door_open,
                       "schedule": list(schedule)}],
               rooms=[{"name": "a", "kind": "office", "polygon": [[0, 0], [5, 0], [5, 6], [0, 6]]},
                      {"name": "b", "kind": "lab", "polygon": [[5, 0], [10, 0], [10, 6], [5, 6]]}])


def test_clearance_in_an_empty_room_matches_closed_form():
    plan = box()
    grid = build_occupancy(plan, OccupancyConfig(resolution=RES, robot_radius=0.25))
    # inner faces at x = 0.05, 5.95 and y = 0.05, 3.95
    for x, y in [(3.0, 2.0), (1.0, 2.0), (3.0, 0.5), (5.5, 3.5), (0.3, 0.3)]:
        exact = min(x - 0.05, 5.95 - x, y - 0.05, 3.95 - y)
        assert grid.clearance_at(x, y) == pytest.approx(exact, abs=RES)
    # free space of the robot's centre: the inner rectangle shrunk by the radius
    area = grid.free.sum() * RES * RES
    assert area == pytest.approx((5.9 - 0.5) * (3.9 - 0.5), rel=0.03)
    assert grid.n_components == 1
    assert not grid.is_free(-5.0, 1.0) and not grid.is_free(0.1, 2.0) and grid.is_free(3.0, 2.0)


def test_grid_clearance_agrees_with_exact_distances_on_a_real_floor():
    plan = load_floorplan("office_small")
    grid = build_occupancy(plan)
    rng = np.random.default_rng(0)
    xs = rng.uniform(0.2, 42.8, 3000)
    ys = rng.uniform(0.2, 12.8, 3000)
    exact = obstacle_distance(plan, xs, ys)
    inside = plan.room_index_at(xs, ys) >= 0
    approx = grid.clearance_at(xs, ys)
    err = np.abs(approx - exact)[inside & (exact > 0)]
    # cell-centre rasterisation: half a cell, plus the query point's offset from its cell centre
    assert np.percentile(err, 99) <= RES and err.max() <= 1.25 * RES


def test_connectivity_through_doors_and_schedules():
    open_plan = two_rooms(door_open=True)
    g = build_occupancy(open_plan)
    assert g.n_components == 1 and g.connected((2.5, 3.0), (7.5, 3.0))
    conn = room_connectivity(open_plan, g)
    assert conn["a"] == conn["b"] != 0

    shut = two_rooms(door_open=False)
    g = build_occupancy(shut)
    assert g.n_components == 2 and not g.connected((2.5, 3.0), (7.5, 3.0))
    conn = room_connectivity(shut, g)
    assert conn["a"] != conn["b"]

    later = two_rooms(door_open=False, schedule=[30.0])
    assert build_occupancy(later, OccupancyConfig(doors="ever_open")).connected((2.5, 3.0), (7.5, 3.0))
    assert not build_occupancy(later, OccupancyConfig(doors="open", t=0.0)).connected((2.5, 3.0), (7.5, 3.0))
    assert build_occupancy(later, OccupancyConfig(doors="open", t=31.0)).connected((2.5, 3.0), (7.5, 3.0))
    assert not build_occupancy(open_plan, OccupancyConfig(doors="none")).connected((2.5, 3.0), (7.5, 3.0))
    # a robot too wide for the 1 m door cannot pass it
    assert not build_occupancy(open_plan, OccupancyConfig(robot_radius=0.55)).connected((2.5, 3.0), (7.5, 3.0))


def test_room_raster_matches_room_index():
    plan = two_rooms()
    g = build_occupancy(plan)
    rr = room_raster(plan, g)
    rows = np.arange(0, g.shape[0], 7)
    cols = np.arange(0, g.shape[1], 7)
    R, C = np.meshgrid(rows, cols, indexing="ij")
    x, y = g.cell_to_world(R, C)
    expect = plan.room_index_at(x, y)
    # only cells whose centre lies on a shared edge may differ
    assert (rr[R, C] == expect).mean() > 0.99


def test_geodesic_distance_in_empty_room_is_octile_distance():
    plan = box(8.0, 6.0)
    g = build_occupancy(plan)
    src = (1.0, 1.0)
    dist = g.geodesic_distance(src)
    r0, c0 = g.world_to_cell(*src)
    for x, y in [(7.0, 1.0), (4.0, 5.0), (7.0, 5.0), (2.2, 1.3)]:
        r1, c1 = g.world_to_cell(x, y)
        di, dj = abs(int(r1) - int(r0)), abs(int(c1) - int(c0))
        octile = RES * (max(di, dj) - min(di, dj)) + RES * math.sqrt(2) * min(di, dj)
        assert dist[r1, c1] == pytest.approx(octile, abs=1e-9)
    assert np.isinf(dist[g.obstacles]).all()
    path, length = g.shortest_path((1.0, 1.0), (7.0, 5.0))
    # line of sight in an empty room: one straight segment
    assert len(path) == 2 and np.linalg.norm(path[-1] - path[0]) == pytest.approx(math.hypot(6, 4))


def _around_corner_length(a, b, c1, c2, r):
    """Shortest path a -> b over a thin wall whose top corners c1 (left) and c2 (right) are
    inflated to circles of radius r: tangent + arc + top + arc + tangent."""
    def leg(p, c, side):
        d = math.dist(p, c)
        tangent = math.sqrt(d * d - r * r)
        ang_p = math.atan2(p[1] - c[1], p[0] - c[0])
        tang = ang_p - side * math.acos(r / d)  # tangent point angle seen from the centre
        arc = abs((tang - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi)
        return tangent + r * arc

    return leg(a, c1, +1) + math.dist(c1, c2) + leg(b, c2, -1)


def test_shortest_path_around_a_wall_matches_closed_form():
    # 10 x 6 room with a wall from the floor to y = 4 at x = 5: the robot goes over its top end
    plan = box(10.0, 6.0, 0.1, walls_extra=[{"id": "part", "start": [5, 0], "end": [5, 4]}])
    r = 0.25
    g = build_occupancy(plan, OccupancyConfig(robot_radius=r))
    a, b = (2.0, 1.0), (8.0, 1.0)
    # the partition's full-height piece extends half a thickness past its end: corners at y = 4.05
    expect = _around_corner_length(a, b, (4.95, 4.05), (5.05, 4.05), r)
    path, grid_len = g.shortest_path(a, b)
    simplified = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert grid_len == pytest.approx(expect, rel=0.06)  # 8-connected metric overestimates a little
    assert simplified == pytest.approx(expect, rel=0.02)
    assert simplified <= grid_len + 1e-9
    for p, q in zip(path[:-1], path[1:]):
        assert g.segment_free(p, q)
    assert path[:, 1].max() > 4.05 + r - 2 * RES  # it goes over the top
    d = g.geodesic_distance(a)
    rb, cb = g.world_to_cell(*b)
    assert d[rb, cb] == pytest.approx(grid_len)


def test_shortest_path_errors():
    g = build_occupancy(two_rooms(door_open=False))
    with pytest.raises(FloorPlanError, match="unreachable"):
        g.shortest_path((2.5, 3.0), (7.5, 3.0))
    with pytest.raises(FloorPlanError, match="not in the robot's free space"):
        g.shortest_path((0.0, 3.0), (2.5, 3.0))


def test_segment_checks():
    plan = box(6.0, 4.0, furniture=[{"id": "t", "type": "table", "pose": [3.0, 2.0, 0.0]}])
    g = build_occupancy(plan)
    assert not g.segment_free((1.0, 2.0), (5.0, 2.0))
    hit = g.first_blocked((1.0, 2.0), (5.0, 2.0))
    # table spans x 2.1..3.9, so a 0.25 m robot is stopped at about x = 1.85
    assert hit[0] == pytest.approx(1.85, abs=2 * RES) and hit[1] == pytest.approx(2.0)
    assert g.segment_free((1.0, 0.6), (5.0, 0.6))
    assert g.segment_free((1.0, 3.4), (5.0, 3.4))


def test_builtin_floors_are_one_connected_piece():
    for name in ("office_small", "office_large"):
        plan = load_floorplan(name)
        g = build_occupancy(plan)
        conn = room_connectivity(plan, g)
        assert len(set(conn.values())) == 1 and 0 not in conn.values(), name
        # from the start of the tour every place can be reached
        start = plan.route("tour").waypoints[0]
        dist = g.geodesic_distance(start)
        for p in plan.places:
            r, c = g.world_to_cell(p.x, p.y)
            assert np.isfinite(dist[r, c]), p.name
