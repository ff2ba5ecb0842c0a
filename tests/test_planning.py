"""Temporal-map planning agrees with networkx shortest paths; routes follow the gradient."""

import math

import networkx as nx
import numpy as np
import pytest

from ratslam.config import ExperienceMapConfig, PlanningConfig
from ratslam.errors import ConfigError, InputError
from ratslam.experience_map import ExperienceMap
from ratslam.planning import Planner


def _random_map(rng: np.random.Generator, n: int, extra: int) -> ExperienceMap:
    """A chain of n experiences (random travel times) plus ``extra`` random shortcut links."""
    em = ExperienceMap(ExperienceMapConfig(relax_iterations=0), (500, 500, 36))
    cells = rng.uniform(0, 500, size=(n, 2))
    em.update((cells[0, 0], cells[0, 1], 0.0), 0, 0.0)
    for i in range(1, n):
        em.integrate(rng.uniform(0.1, 1.0), 0.0, rng.uniform(0.5, 5.0))
        em.update((cells[i, 0], cells[i, 1], 0.0), i, float(i))
    for _ in range(extra):
        a, b = rng.choice(n, size=2, replace=False)
        em._move_to(int(a))
        em.integrate(0.5, 0.0, rng.uniform(0.5, 20.0))
        em.update((cells[b, 0], cells[b, 1], 0.0), int(b), 0.0)
    return em


def _networkx(em: ExperienceMap) -> nx.Graph:
    g = nx.Graph()
    g.add_nodes_from(range(em.n_experiences))
    links = em.links()
    for s, d, t in zip(links["src"], links["dst"], links["dt"]):
        if not g.has_edge(s, d) or g[s][d]["weight"] > t:
            g.add_edge(int(s), int(d), weight=float(t))
    return g


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_temporal_map_equals_networkx_shortest_paths(seed):
    rng = np.random.default_rng(seed)
    em = _random_map(rng, 60, 40)
    planner = Planner(em, PlanningConfig())
    start = int(rng.integers(60))
    times = planner.temporal_map(start)
    ref = nx.single_source_dijkstra_path_length(_networkx(em), start)
    assert set(np.flatnonzero(np.isfinite(times))) == set(ref)
    for node, t in ref.items():
        assert times[node] == pytest.approx(t)
    goal = int(rng.integers(60))
    route = planner.route(goal, start)
    assert route.experiences[0] == start and route.experiences[-1] == goal
    assert route.travel_time == pytest.approx(ref[goal])
    # the route is a path of links whose times add up, descending the temporal map
    g = _networkx(em)
    total = sum(g[a][b]["weight"] for a, b in zip(route.experiences[:-1], route.experiences[1:]))
    assert total == pytest.approx(ref[goal])
    assert np.all(np.diff(times[route.experiences]) > 0)
    assert np.allclose(route.waypoints, em.poses[route.experiences, :2])


def test_unreachable_goal_and_removed_links():
    em = ExperienceMap(ExperienceMapConfig(), (30, 30, 36))
    em.update((0.0, 0.0, 0.0), 0, 0.0)
    em.integrate(1.0, 0.0, 2.0)
    em.update((8.0, 0.0, 0.0), 1, 2.0)
    em.integrate(1.0, 0.0, 3.0)
    em.update((16.0, 0.0, 0.0), 2, 5.0)
    planner = Planner(em, PlanningConfig())
    assert planner.temporal_map(0)[2] == pytest.approx(5.0)
    while em.find_link(1, 2) >= 0:
        em.report_traversal(1, 2, False)
    assert math.isinf(planner.temporal_map(0)[2])
    assert planner.route(2, 0) is None
    assert planner.route(1, 0).travel_time == pytest.approx(2.0)


def test_low_confidence_links_cost_more():
    em = ExperienceMap(ExperienceMapConfig(link_failure_factor=0.5, link_min_confidence=0.05), (30, 30, 36))
    # experiences 0, 1, 2 (view 3) in a row, then 3 from 0 to 2: routes 0-1-2 (4 s), 0-3-2 (5 s)
    em.update((0.0, 0.0, 0.0), 0, 0.0)
    em.integrate(1.0, 0.0, 2.0); em.update((8.0, 0.0, 0.0), 1, 0.0)
    em.integrate(1.0, 0.0, 2.0); em.update((16.0, 0.0, 0.0), 3, 0.0)
    em._move_to(0)
    em.integrate(1.0, 0.0, 2.5); em.update((8.0, 8.0, 0.0), 2, 0.0)
    em.integrate(1.0, 0.0, 2.5); em.update((16.0, 0.0, 0.0), 3, 0.0)
    planner = Planner(em, PlanningConfig())
    assert em.n_experiences == 4 and len(em.loop_closures) == 1
    assert list(planner.route(2, 0).experiences) == [0, 1, 2]
    em.report_traversal(0, 1, False)                  # confidence 0.5: 2 s now costs 4 s
    assert list(planner.route(2, 0).experiences) == [0, 3, 2]


def test_a_short_link_that_failed_costs_its_failed_tries():
    """A 1 s link tried and failed three times (confidence 0.125) against a 40 s way round:
    time / confidence alone (8 s) keeps the short link; with failure_cost_s its expected cost,
    time / c + failure_cost_s * (1 - c) / c, is 218 s and the way round wins."""
    cfg = ExperienceMapConfig(relax_iterations=0, link_failure_factor=0.5, link_min_confidence=0.1)
    em = ExperienceMap(cfg, (500, 500, 36))
    em.update((0.0, 0.0, 0.0), 0, 0.0)
    em.integrate(1.0, 0.0, 1.0); em.update((50.0, 0.0, 0.0), 1, 1.0)         # 0 -> 1: 1 s
    em.integrate(1.0, 0.0, 20.0); em.update((100.0, 100.0, 0.0), 2, 21.0)    # 1 -> 2: 20 s
    em.integrate(1.0, 0.0, 20.0); em.update((0.0, 0.0, 0.0), 0, 41.0)        # 2 -> 0: 20 s (closure)
    assert em.n_experiences == 3
    for _ in range(3):
        em.report_traversal(0, 1, False)
    conf = em.links()["confidence"][em.find_link(0, 1)]
    assert conf == pytest.approx(0.125)
    plain = Planner(em, PlanningConfig())
    assert plain.temporal_map(0)[1] == pytest.approx(1.0 / 0.125)
    assert list(plain.route(1, 0).experiences) == [0, 1]
    costed = Planner(em, PlanningConfig(failure_cost_s=30.0))
    assert costed.path_cost([0, 1]) == pytest.approx(1.0 / 0.125 + 30.0 * 0.875 / 0.125)
    assert costed.temporal_map(0)[1] == pytest.approx(40.0)
    assert list(costed.route(1, 0).experiences) == [0, 2, 1]
    # an untried link (confidence 1) costs its time, with or without the failure cost
    assert costed.path_cost([1, 2]) == pytest.approx(20.0)
    with pytest.raises(ConfigError, match="failure_cost_s"):
        PlanningConfig(failure_cost_s=-1.0)


def test_made_until_plans_only_over_the_core_map():
    """A shortcut learned later is used by default and ignored when planning on the core map."""
    em = ExperienceMap(ExperienceMapConfig(relax_iterations=0), (500, 500, 36))
    em.update((0.0, 0.0, 0.0), 0, 0.0)
    for i in range(1, 10):
        em.integrate(1.0, 0.0, 2.0)
        em.update((10.0 * i, 0.0, 0.0), i, float(i))
    em._move_to(0)
    em.integrate(1.0, 0.0, 3.0)
    em.update((90.0, 0.0, 0.0), 9, 100.0)  # 0 -> 9 recognised at map time 100: a shortcut link
    planner = Planner(em, PlanningConfig())
    assert list(planner.route(9, 0).experiences) == [0, 9]
    core = planner.route(9, 0, made_until=50.0)
    assert list(core.experiences) == list(range(10))
    assert core.travel_time == pytest.approx(18.0)
    with pytest.raises(Exception, match="made_until"):
        planner.route(9, 0, made_until=float("nan"))


def test_a_blocked_zone_sends_every_route_around_it():
    """Two parallel chains pass a doorway at x = 10 on their way to the goal; a detour runs far
    to the north. Blocking the doorway costs both chains through it (not just the one tried),
    so the route takes the detour."""
    em = ExperienceMap(ExperienceMapConfig(relax_iterations=0), (500, 500, 36))

    def visit(x, y, view):
        """Turn to face (x, y) (1 s), drive there at 1 m/s and see ``view`` there."""
        px, py, th = em.robot_pose()
        turn = (math.atan2(y - py, x - px) - th + math.pi) % (2 * math.pi) - math.pi
        em.integrate(0.0, turn, 1.0)
        em.integrate(1.0, 0.0, math.hypot(x - px, y - py))
        em.update((x + 100.0, y + 100.0, 0.0), view, 0.0)

    em.update((100.0, 100.0, 0.0), 0, 0.0)
    for i, x in enumerate((4.0, 8.0, 12.0, 16.0)):       # chain A along y = 0 ...
        visit(x, 0.0, 1 + i)
    visit(20.0, 0.0, 100)                                 # ... to the goal
    goal = em.current
    for start, route in ((0, [(4.0, 1.0), (8.0, 1.0), (12.0, 1.0), (16.0, 1.0)]),  # chain B beside it
                         (0, [(0.0, 20.0), (10.0, 40.0), (20.0, 20.0)])):          # the long way round
        em._move_to(start)
        for j, (x, y) in enumerate(route):
            visit(x, y, 10 + 10 * len(em.poses) + j)
        visit(20.0, 0.0, 100)                             # recognises the goal
    planner = Planner(em, PlanningConfig(blocked_cost_s=600.0))
    poses = em.poses
    direct = planner.route(goal, 0)
    assert poses[direct.experiences, 1].max() < 2.0      # through the doorway
    around = planner.route(goal, 0, blocked=np.array([[10.0, 0.5, 1.5]]))
    assert poses[around.experiences, 1].max() > 30.0     # round by the north
    assert around.travel_time < 600.0                    # the detour itself pays nothing
    assert planner.route(goal, 0).travel_time == pytest.approx(direct.travel_time)  # zones are per call
    with pytest.raises(Exception, match="blocked"):
        planner.route(goal, 0, blocked=np.array([[1.0, 2.0]]))


@pytest.mark.parametrize("seed", [0, 1])
def test_route_from_best_start_minimises_reach_plus_travel_time(seed):
    """Against networkx: of several starts, each with a cost to reach it, the route begins at
    the one whose cost plus its shortest travel time to the goal is least."""
    rng = np.random.default_rng(seed)
    em = _random_map(rng, 60, 40)
    planner = Planner(em, PlanningConfig())
    goal = int(rng.integers(60))
    starts = rng.choice(60, size=5, replace=False)
    costs = rng.uniform(0.0, 20.0, size=5)
    ref = nx.single_source_dijkstra_path_length(_networkx(em), goal)
    totals = [ref.get(int(s), math.inf) + c for s, c in zip(starts, costs)]
    best = int(np.argmin(totals))
    route = planner.route_from_best(goal, starts, costs)
    assert route.experiences[0] == starts[best] and route.experiences[-1] == goal
    assert route.travel_time == pytest.approx(ref[int(starts[best])])
    g = _networkx(em)
    total = sum(g[a][b]["weight"] for a, b in zip(route.experiences[:-1], route.experiences[1:]))
    assert total == pytest.approx(route.travel_time)
    with pytest.raises(InputError, match="starts"):
        planner.route_from_best(goal, starts, costs[:2])


@pytest.mark.parametrize("seed", [0, 1])
def test_path_cost_adds_the_links_of_any_path_and_is_inf_off_the_links(seed):
    """A route's own cost is its travel time; any walk over links costs the sum of networkx's
    edge weights (the cheapest link per pair); a pair with no link makes it inf."""
    rng = np.random.default_rng(seed)
    em = _random_map(rng, 60, 40)
    planner = Planner(em, PlanningConfig())
    route = planner.route(int(rng.integers(60)), int(rng.integers(60)))
    assert planner.path_cost(route.experiences) == pytest.approx(route.travel_time)
    g = _networkx(em)
    walk = [int(rng.integers(60))]
    for _ in range(15):
        walk.append(int(rng.choice(list(g.neighbors(walk[-1])))))
    assert planner.path_cost(walk) == pytest.approx(sum(g[a][b]["weight"] for a, b in zip(walk[:-1], walk[1:])))
    missing = next(b for b in range(60) if b != walk[-1] and not g.has_edge(walk[-1], b))
    assert planner.path_cost(walk + [missing]) == math.inf
    assert planner.path_cost(walk[:1]) == 0.0
    with pytest.raises(InputError, match="experiences"):
        planner.path_cost([0, 60])
