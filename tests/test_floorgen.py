"""Random floors: deterministic, valid like files, every room reachable (checked on the
occupancy grid and, independently, on a networkx graph of rooms and doors)."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from sim.floorgen import FloorGenConfig, generate_floorplan
from sim.floorplan import floorplan_to_dict, load_floorplan, save_floorplan
from sim.occupancy import OccupancyConfig, build_occupancy, obstacle_distance, room_connectivity
from sim.routes import densify

SEEDS = range(24)


def door_graph(plan) -> nx.Graph:
    """Rooms as nodes, an edge for every door that is ever open, joining the rooms on its two sides."""
    g = nx.Graph()
    g.add_nodes_from(plan.room_names)
    for d in plan.doors:
        if not d.ever_open:
            continue
        nx_, ny_ = -math.sin(d.yaw), math.cos(d.yaw)
        a = plan.room_at(d.center[0] + 0.3 * nx_, d.center[1] + 0.3 * ny_)
        b = plan.room_at(d.center[0] - 0.3 * nx_, d.center[1] - 0.3 * ny_)
        if a and b and a != b:
            g.add_edge(a, b)
    # corridors that meet without a door (an open junction) touch along a shared edge
    corridors = [r for r in plan.rooms if r.kind == "corridor"]
    for i, r in enumerate(corridors):
        for q in corridors[i + 1:]:
            va, vb = r.vertices, q.vertices
            if (max(va[:, 0].min(), vb[:, 0].min()) <= min(va[:, 0].max(), vb[:, 0].max()) + 1e-6
                    and max(va[:, 1].min(), vb[:, 1].min()) <= min(va[:, 1].max(), vb[:, 1].max()) + 1e-6):
                g.add_edge(r.name, q.name)
    return g


def test_same_seed_same_plan_and_seeds_differ():
    a = floorplan_to_dict(generate_floorplan(7))
    b = floorplan_to_dict(generate_floorplan(7))
    c = floorplan_to_dict(generate_floorplan(8))
    assert a == b
    assert a != c


@pytest.mark.parametrize("seed", SEEDS)
def test_random_floor_is_valid_and_connected(seed):
    plan = generate_floorplan(seed)  # runs the same validation as loading a file
    grid = build_occupancy(plan)
    conn = room_connectivity(plan, grid)
    assert 0 not in conn.values() and len(set(conn.values())) == 1, conn
    g = door_graph(plan)
    assert nx.is_connected(g), [sorted(c) for c in nx.connected_components(g)]
    # every non-corridor room opens onto a corridor (the door graph alone proves reachability)
    corridors = {r.name for r in plan.rooms if r.kind == "corridor"}
    for r in plan.rooms:
        if r.kind != "corridor":
            assert any(n in corridors for n in g.neighbors(r.name)), r.name
    # places: >= 6 deliveries and a charger
    assert len(plan.delivery_places) >= 6 and plan.charger is not None
    tour = plan.route("tour")
    assert tour.loop
    dense = densify(tour.points, 0.05)
    assert set(plan.rooms_at(dense[:, 0], dense[:, 1])) == set(plan.room_names)
    for p in plan.delivery_places:
        assert np.hypot(dense[:, 0] - p.x, dense[:, 1] - p.y).min() < 0.06, p.name
    # the tour only uses doors that never close
    from sim.routes import doors_crossed

    crossed = set(doors_crossed(plan, tour))
    assert crossed and all(plan.door(d).open and not plan.door(d).schedule for d in crossed)
    # exact geometry: waypoints >= 0.45 m from everything, segments >= robot radius + 5 cm
    wp = np.asarray(tour.waypoints)
    assert obstacle_distance(plan, wp[:, 0], wp[:, 1]).min() >= 0.45
    assert obstacle_distance(plan, dense[:, 0], dense[:, 1]).min() >= 0.30


def test_networkx_grid_components_agree_with_labels():
    """An independent flood fill (networkx on the free cells, 8-neighbours) finds the same pieces."""
    for seed in (3, 11):
        plan = generate_floorplan(seed)
        grid = build_occupancy(plan, OccupancyConfig(resolution=0.1))
        free = grid.free
        g = nx.Graph()
        rows, cols = np.nonzero(free)
        g.add_nodes_from(zip(rows.tolist(), cols.tolist()))
        h, w = free.shape
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r2, c2 = rows + dr, cols + dc
            ok = (r2 < h) & (c2 >= 0) & (c2 < w)
            ok[ok] = free[r2[ok], c2[ok]]
            g.add_edges_from(zip(zip(rows[ok].tolist(), cols[ok].tolist()), zip(r2[ok].tolist(), c2[ok].tolist())))
        comps = list(nx.connected_components(g))
        assert len(comps) == grid.n_components
        big = max(comps, key=len)
        assert len(big) == np.bincount(grid.labels[free]).max()


def test_generated_floor_round_trips_through_a_file(tmp_path):
    plan = generate_floorplan(5)
    path = save_floorplan(plan, tmp_path / "gen5.json")
    again = load_floorplan(path)
    assert floorplan_to_dict(again) == floorplan_to_dict(plan)


def test_generator_config_more_deliveries_than_rooms_and_no_extras():
    cfg = FloorGenConfig(rooms_per_side=(1, 1), room_width=(5.0, 6.0), east_corridor_probability=0.0,
                         delivery_places=8, people=0, objects=0, charger=False)
    plan = generate_floorplan(2, cfg)
    rooms = [r for r in plan.rooms if r.kind != "corridor"]
    assert len(rooms) < 8 and len(plan.delivery_places) == 8
    assert plan.charger is None and not plan.people and not plan.objects


def test_generated_floors_vary():
    sizes = set()
    kinds = set()
    east = 0
    for seed in range(12):
        plan = generate_floorplan(seed)
        sizes.add(round(plan.bounds[2], 1))
        kinds |= {r.kind for r in plan.rooms}
        east += any(r.name == "corridor_east" for r in plan.rooms)
    assert len(sizes) >= 8
    assert {"office", "open_plan", "lab", "cubicles", "corridor"} <= kinds
    assert 2 <= east <= 10
