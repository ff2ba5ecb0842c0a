"""Objects placed by the seed on desks, tables, counters and shelves: checked against the
floor's own geometry (support tops, other furniture, walls) with points sampled over each
object's footprint, independent of the placement code's own tests."""

import math

import numpy as np
import pytest

from sim.errors import SimError
from sim.floorplan import load_floorplan
from sim.object_assets import PlacementConfig, load_catalogue, place_objects

NAMES = ["rice", "book", "cup", "zip_disks", "soda_can"]


def _footprint_points(plan, placement, size, n=7):
    """World (x, y) of an n x n grid over the object's footprint (edges included), and its yaw."""
    x, y, z, yaw = plan.object_pose(placement)
    u, v = np.meshgrid(np.linspace(-0.5, 0.5, n) * size[0], np.linspace(-0.5, 0.5, n) * size[1])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * u.ravel() - s * v.ravel(), y + s * u.ravel() + c * v.ravel()]), z, yaw


def _in_box(points, cx, cy, yaw, hx, hy, grow=0.0):
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = points[:, 0] - cx, points[:, 1] - cy
    return (np.abs(c * dx + s * dy) <= hx + grow) & (np.abs(-s * dx + c * dy) <= hy + grow)


@pytest.mark.parametrize("world", ["office_small", "office_large"])
def test_objects_stand_on_furniture_tops_clear_of_furniture_walls_and_each_other(world):
    plan = load_floorplan(world)
    sizes = {e["name"]: e["size_m"] for e in load_catalogue()}
    cfg = PlacementConfig()
    walls = plan.wall_segments_with_gaps("all")
    yaws, kinds = [], set()
    for seed in range(12):
        placed = place_objects(plan, NAMES, np.random.default_rng(seed))
        assert [p.name for p in placed] == NAMES
        centres = []
        for p in placed:
            pts, z, yaw = _footprint_points(plan, p, sizes[p.name])
            support = plan.furniture_item(p.furniture)
            kinds.add(support.type)
            assert support.type in cfg.supports
            assert z == pytest.approx(support.size[2])  # standing on the top
            assert _in_box(pts, support.x, support.y, support.theta, *np.array(support.size[:2]) / 2).all()
            for f in plan.furniture:
                if f.id != support.id:
                    assert not _in_box(pts, f.x, f.y, f.theta, f.size[0] / 2, f.size[1] / 2).any(), (p, f.id)
            for w in walls:
                if w.center[2] - w.half_size[2] < z + sizes[p.name][2]:
                    assert not _in_box(pts, w.center[0], w.center[1], w.yaw, w.half_size[0], w.half_size[1]).any(), (p, w.wall)
            centres.append(pts.mean(axis=0))
            yaws.append(yaw)
        centres = np.array(centres)
        gaps = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1))
        assert gaps[np.triu_indices(len(NAMES), 1)].min() >= cfg.spacing_m
    # any yaw: every quadrant is used; more than one kind of support
    quadrant = np.floor(((np.array(yaws) % (2 * math.pi)) / (math.pi / 2))).astype(int)
    assert set(quadrant.tolist()) == {0, 1, 2, 3}
    assert len(kinds) >= 2


def test_placement_is_deterministic_from_the_seed_and_limited_to_the_rooms():
    plan = load_floorplan("office_large")
    a = place_objects(plan, NAMES[:4], np.random.default_rng(5), rooms=["kitchen"])
    b = place_objects(plan, NAMES[:4], np.random.default_rng(5), rooms=["kitchen"])
    c = place_objects(plan, NAMES[:4], np.random.default_rng(6), rooms=["kitchen"])
    assert a == b and a != c
    for p in a:
        support = plan.furniture_item(p.furniture)
        assert plan.room_at(support.x, support.y) == "kitchen"


def test_an_object_given_a_room_of_its_own_is_placed_there_and_the_others_anywhere_in_the_rooms():
    """Experiment 2's placement: each named object on a top of its own room."""
    plan = load_floorplan("office_small")
    rooms = ["room_1", "room_2", "room_3", "room_4"]
    for seed in range(6):
        placed = place_objects(plan, ["soda_can", "rice", "book"], np.random.default_rng(seed), rooms=rooms,
                               room_of={"soda_can": "room_3", "rice": "room_2"})
        where = [plan.room_at(plan.furniture_item(p.furniture).x, plan.furniture_item(p.furniture).y) for p in placed]
        assert where[:2] == ["room_3", "room_2"] and where[2] in rooms


def test_bad_requests_are_refused_by_name():
    plan = load_floorplan("office_small")
    with pytest.raises(SimError, match="teapot"):
        place_objects(plan, ["teapot"], np.random.default_rng(0))
    with pytest.raises(SimError, match="corridor_1"):
        place_objects(plan, ["rice"], np.random.default_rng(0), rooms=["corridor_1"])
    with pytest.raises(SimError, match="room_of"):
        place_objects(plan, ["rice"], np.random.default_rng(0), rooms=["room_1"], room_of={"rice": "room_2"})


def test_the_guide_of_experiment_two_leads_through_every_room_and_names_each():
    """``floor_tour``: the floor's tour route from its first waypoint facing the second, back to
    the start; the guide names every room of office_small at some waypoint (and the corridor it
    stops in; corridor_2, only driven through, is never named)."""
    from benchmarks.kinds.object_search import OBJECT_SEARCH_PARAMS, guide_tour
    from sim.world import tour_route

    plan = load_floorplan("office_small")
    stops, start = guide_tour(plan, dict(OBJECT_SEARCH_PARAMS, floor_tour=True))
    route = np.asarray(tour_route(plan).waypoints, float)
    assert start[:2] == tuple(route[0]) and start[2] == pytest.approx(math.atan2(*(route[1] - route[0])[::-1]))
    assert np.allclose(stops[-1][0][0], route[0])
    assert {room for _, room in stops} == {"room_1", "room_2", "room_3", "room_4", "corridor_1"}
    assert all(plan.room_at(*w[0]) == room for w, room in stops)
