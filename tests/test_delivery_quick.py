"""The office-delivery experiment's quick variant (about 10 deliveries on office_large) in CI.

The RatSLAM navigator learns the floor on the guided tour and then delivers through the
public env API while doors close, people walk and the light fades; the env's ground truth
scores it. The paper's robot: 1,088 of 1,089 deliveries.
"""

import json

import pytest

from benchmarks.harness import registry
from benchmarks.kinds.delivery import DELIVERY_PLACES, delivery_sequence, redundant_doors, run_office_delivery_episode


def test_delivery_scenarios_load_with_their_kind():
    for name in ("office-delivery", "office-delivery-random"):
        s = registry.load(name)
        assert s.kind == "delivery" and registry.kind(s.kind).run is not None
        assert registry.load(name, quick=True).is_quick


def test_delivery_sequence_docks_periodically_and_never_repeats_the_place():
    import numpy as np

    goals = delivery_sequence(list(DELIVERY_PLACES), "charger", 30, 10, np.random.default_rng(0), "charger")
    assert [goals[i] for i in (9, 19, 29)] == ["charger"] * 3
    assert all(a != b for a, b in zip(["charger"] + goals, goals))


def test_redundant_doors_keep_every_place_reachable():
    from sim.floorplan import load_floorplan

    doors = redundant_doors(load_floorplan("office_large"))
    # doors that are a room's only way in (office_1, kitchen, meeting room) are never closed
    assert doors and "door_office1" not in doors and "door_kitchen" not in doors


def test_an_unknown_delivery_parameter_is_refused_by_name(tmp_path):
    from benchmarks.kinds.delivery import main
    from benchmarks.harness.errors import ScenarioError

    with pytest.raises(ScenarioError, match="params.tour_ordr"):
        run_office_delivery_episode(0, True, tmp_path, params={"tour_ordr": "cover"})
    with pytest.raises(ScenarioError, match="params.navigator.keep_route"):
        run_office_delivery_episode(0, True, tmp_path, params={"navigator": {"keep_route": True}})
    with pytest.raises(ScenarioError, match="inspect=10"):
        run_office_delivery_episode(0, True, tmp_path, inspect=10)  # the quick run has 0-9
    assert main(["--params", "[1", "--out", str(tmp_path)]) == 1
    assert main(["--params", '{"tour_ordr": 1}', "--out", str(tmp_path)]) == 1
    assert not any(tmp_path.iterdir())  # nothing written


def test_the_covering_tour_drives_the_main_corridor_the_nearest_first_tour_skips():
    """office_large's nearest-first tour (charger, cubicles_1, lab_1, ...) never drives the main
    corridor west of lab_2, so every route from the charger went round through two rooms;
    the covering order's legs hold the charger's shortest ways to office_1 and lab_2."""
    import numpy as np
    from scipy.spatial import cKDTree

    from sim.routes import densify
    from tasks.delivery import DeliveryConfig, DeliveryTask, tour_cover_order, tour_nearest_cover_order, tour_order

    task = DeliveryTask(DeliveryConfig(places=("charger",) + DELIVERY_PLACES, sensors=("laser",)))
    xy = {n: (task.plan.place(n).x, task.plan.place(n).y) for n in task.place_names}

    def driven(stops, a, b):
        legs = cKDTree(np.vstack([densify(task.guide_path(xy[p], xy[q]), 0.2) for p, q in zip(stops, stops[1:])]))
        way = densify(task.shortest_path(xy[a], xy[b])[0], 0.2)
        return float(np.mean(legs.query(way)[0] <= 1.0))

    nearest = tour_order(task, "charger", True)
    cover = tour_cover_order(task, "charger", True)
    assert cover[0] == cover[-1] == "charger" and sorted(set(cover)) == sorted(task.place_names)
    assert cover[1:7] == cover[-2:5:-1]  # both ways: back through the same places
    for goal in ("office_1", "lab_2_bench"):
        assert driven(nearest, "charger", goal) < 0.5 and driven(cover, "charger", goal) > 0.9, goal
    # the nearest-first tour, then out and back along the main corridor (to office_1, whose way
    # from the charger runs its length); after that no leg would add 20 m of undriven ways
    both = tour_nearest_cover_order(task, "charger", True)
    assert both == nearest + ("office_1", "charger")
    for goal in ("office_1", "meeting_room"):
        assert driven(both, "charger", goal) > 0.9, goal


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``ratsim run office-delivery --quick`` as a user runs it: the scenario's own quick seeds,
    the navigator behind the agent view (it is handed only the teacher's words of ``info``)."""
    from benchmarks.cli import main

    out = tmp_path_factory.mktemp("office-delivery-quick")
    code = main(["run", "office-delivery", "--quick", "--out", str(out), "--no-progress",
                 "--executor", "process", "--workers", "2"])
    return code, out, json.loads((out / "results.json").read_text())


def test_office_delivery_quick_passes_its_thresholds_on_every_seed(quick_run):
    """Each quick seed: 10 deliveries the robot declares itself, each judged from ground truth;
    every threshold of the quick variant (the full one's, SPL included, some relaxed) holds on
    every seed it runs."""
    code, out, results = quick_run
    seeds = registry.load("office-delivery", quick=True).seeds
    assert len(seeds) >= 2 and sorted(e["seed"] for e in results["episodes"]) == sorted(seeds)
    assert {t["metric"] for t in results["aggregate"]["thresholds"]} >= {"success_rate", "spl", "declared_elsewhere"}
    for episode in results["episodes"]:
        m = episode["metrics"]
        folder = out / "episodes" / f"seed-{episode['seed']:04d}"
        assert m["deliveries"] == 10 and m["tour_places_taught"] == 7
        # the frozen tour map is straight around every place (pairwise tour closures: the worst
        # place's median residual was 0.10 m at seed 0) and as a whole (one rigid fit: 0.41 m)
        assert m["tour_map_error_m"] < 0.25 and m["tour_map_ate_m"] < 0.8
        failures = json.loads((folder / "failures.json").read_text())
        assert len(failures) == m["failures"] == m["declared_elsewhere"] + m["declared_moving"] + m["timed_out"]
        record = json.loads((folder / "deliveries.json").read_text())
        assert record["complete"] is True and len(record["deliveries"]) == 10
        assert sorted(record["tour"]["map_error_m"]) == sorted(record["tour"]["taught"]) and record["tour"]["completed"]
        # each delivery says which doors were shut at its end, from the schedules it ran under
        doors = {d[0] for d in record["doors"]}
        assert all(set(r["doors_shut"]) <= doors for r in record["deliveries"])
        # a success is a declaration the env judged right: within 1 m by the geodesic distance
        for r in record["deliveries"]:
            assert r["success"] == (r["outcome"] == "success")
            if r["outcome"] != "timed_out":
                assert r["reason"] == "declared" and r["declared_distance_m"] == r["final_distance_m"]
            if r["success"]:
                assert r["declared_distance_m"] <= 1.0
        assert m["dockings"] >= 1
        assert (folder / "delivery_routes.png").is_file() and (folder / "delivery_success_time.png").is_file()
    assert code == 0 and results["aggregate"]["passed"], results["aggregate"]["thresholds"]


def test_the_navigator_reads_nothing_but_the_teachers_words(quick_run, tmp_path):
    """The same seed without the agent view (the raw env's whole ``info`` in reach) gives the
    identical deliveries: the navigator reads nothing else. (A navigator that read any other
    key behind the agent view would have raised OracleError in the quick run.) The run stops
    after delivery 1 with its inspection (the schedules are the whole run's: an exact replay)."""
    import numpy as np

    _, out, _ = quick_run
    view = json.loads((out / "episodes" / "seed-0000" / "deliveries.json").read_text())["deliveries"]
    m = run_office_delivery_episode(0, True, tmp_path, trace=True, inspect=1, agent_view=False)
    record = json.loads((tmp_path / "deliveries.json").read_text())
    keys = ("goal", "success", "outcome", "reason", "time_s", "path_length_m", "final_distance_m", "replans",
            "link_failures", "collisions")
    assert len(record["deliveries"]) == 2 and m["deliveries"] == 2
    assert [[r[k] for k in keys] for r in record["deliveries"]] == [[r[k] for k in keys] for r in view[:2]]
    # the trace has a row per step of every delivery, in order, ending where the env scored it
    trace = np.load(tmp_path / "trace.npz")
    k = trace["delivery"].astype(int)
    assert np.all(np.diff(k) >= 0) and sorted(set(k.tolist())) == [0, 1]
    for r in record["deliveries"]:
        rows = np.flatnonzero(k == r["index"])
        assert abs(len(rows) * 0.2 - r["time_s"]) < 0.3
        assert abs(trace["geodesic_m"][rows[-1]] - r["final_distance_m"]) < 1e-6
    assert np.all(np.diff(trace["t"]) > 0) and np.all(trace["walker_m"] > 0)
    # the navigator's map pose, put into world coordinates, follows the truth (its laser track)
    from benchmarks.diagnostics.delivery_trace import load_run, map_to_world, track_error

    trace, record = load_run(tmp_path)
    _, err = track_error(trace, *map_to_world(trace, record))
    assert np.median(err) < 0.5 and record["floor"] == "office_large"
    # delivery 1's local view, every step: the robot inside its grid, walls in the grid,
    # the map route starting where the robot stood when it last planned (plans come every 1 s)
    from benchmarks.cli import main
    from benchmarks.diagnostics.delivery_inspect import load_inspection

    view = load_inspection(tmp_path / "inspect_1.npz")
    rows = np.flatnonzero(trace["delivery"] == 1)
    assert int(view["delivery"]) == 1 and len(view["t"]) == len(rows)
    assert np.allclose(view["t"], trace["t"][rows]) and np.allclose(view["truth"][:, :2], np.c_[trace["x"], trace["y"]][rows])
    n = view["evidence"].shape[1]
    inside = (view["pose"][:, :2] - view["origin"]) / view["resolution"]
    assert np.all((inside > 0) & (inside < n))
    assert np.all((view["evidence"] / 50.0 > view["occupied"]).sum(axis=(1, 2)) > 50)
    planned = np.isfinite(view["route"][:, 0, 0])
    assert planned.mean() > 0.9
    gap = np.hypot(*(view["route"][planned, 0] - view["pose"][planned, :2]).T)
    assert np.median(gap) < 0.3 and gap.max() < 1.5
    # the route's points between the robot and the goal are its experiences' (one id each), and
    # every experience has the true place it was made at
    n_points = np.isfinite(view["route"][:, :, 0]).sum(axis=1)
    n_exps = np.isfinite(view["route_experiences"]).sum(axis=1)
    whole = planned & (n_points < view["route"].shape[1])
    assert whole.mean() > 0.5 and np.all(n_exps[whole] == n_points[whole] - 2)
    assert len(view["made_at"]) == len(view["map_poses"]) and np.all(np.isfinite(view["made_at"]))
    # nearly every map link joins places the robot truly drove between (ground truth)
    links = record["tour"]["map_links"]
    assert links["judged"] == links["links"] > 1000 and links["false"] == m["false_links"]
    assert links["false"] < 0.01 * links["links"], links
    assert main(["trace", str(tmp_path), "--delivery", "1", "--local", str(tmp_path / "local.png"), "--at", "0,5"]) == 0
    assert (tmp_path / "local.png").stat().st_size > 0


def _wall_scan(angles, x_wall, gap):
    """Ranges of a 180-degree laser at the origin facing +x to a wall at x = x_wall with a gap."""
    import numpy as np

    r = np.full(len(angles), 8.0)
    c = np.cos(angles)
    hit = c > 1e-3
    d = np.where(hit, x_wall / np.where(hit, c, 1.0), np.inf)
    y = d * np.sin(angles)
    blocked = hit & ~((y > gap[0]) & (y < gap[1])) & (d < 8.0)
    r[blocked] = d[blocked]
    return r


def test_local_planner_finds_a_doorway_the_route_misses():
    """The route's target is straight ahead through a wall; the only way is a 1 m gap 0.8-1.8 m
    to the left: the local path must pass through the gap, clear of the wall by the robot radius."""
    import numpy as np

    from tasks.driving import LocalMapConfig, LocalPlanner

    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    cfg = LocalMapConfig(laser_forward_m=0.0)
    lp = LocalPlanner(angles, cfg)
    scan = _wall_scan(angles, 2.0, (0.8, 1.8))
    for _ in range(3):
        lp.integrate((0.0, 0.0, 0.0), scan, 0.2)
    assert lp.plan((0.0, 0.0, 0.0), np.array([4.0, 0.0]))
    p = lp.path
    assert p[-1, 0] > 2.5  # it got past the wall
    crossing = p[np.argmin(np.abs(p[:, 0] - 2.0)), 1]
    assert 0.8 + cfg.robot_radius - 0.1 <= crossing <= 1.8 - cfg.robot_radius + 0.1
    # a closed wall: the path ends short of it, nearest the target
    lp2 = LocalPlanner(angles, cfg)
    for _ in range(3):
        lp2.integrate((0.0, 0.0, 0.0), _wall_scan(angles, 2.0, (9.0, 9.0)), 0.2)
    # the wall is only known where the laser saw it: unknown space beyond its ends stays passable
    assert lp2.plan((0.0, 0.0, 0.0), np.array([4.0, 0.0]))
    assert not np.any((np.abs(lp2.path[:, 0] - 2.0) < 0.15) & (np.abs(lp2.path[:, 1]) < 7.5))


def test_an_insisting_local_planner_goes_round_through_the_door():
    """The target lies 1 m past a wall 0.6 m ahead, the door 2.2-3.2 m to the left. Measuring the
    miss in a straight line (``detour_m=0``) at the default cost the path settles at the wall;
    insisting (the navigator's weight after repeated stalls) it goes round through the door and
    ends at the target."""
    import numpy as np

    from tasks.agents.ratslam_navigator import NavigatorConfig
    from tasks.driving import LocalMapConfig, LocalPlanner

    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    cfg = LocalMapConfig(laser_forward_m=0.0, detour_m=0.0)
    lp = LocalPlanner(angles, cfg)
    for _ in range(3):
        lp.integrate((0.0, 0.0, 0.0), _wall_scan(angles, 0.6, (2.2, 3.2)), 0.2)
    target = np.array([1.6, 0.0])
    assert lp.plan((0.0, 0.0, 0.0), target)
    assert lp.path[-1, 0] < 0.6 and np.hypot(*(lp.path[-1] - target)) > 1.0
    assert lp.plan((0.0, 0.0, 0.0), target, target_weight=NavigatorConfig().insist_weight)
    p = lp.path
    assert np.hypot(*(p[-1] - target)) < 0.2
    crossing = p[np.argmin(np.abs(p[:, 0] - 0.6)), 1]
    assert 2.2 <= crossing <= 3.2


def test_a_local_planner_measuring_the_miss_through_free_space_goes_through_the_door():
    """The same wall and door: with ``detour_m`` the miss is the way round through free space,
    so at the usual weight the path goes through the door and ends at the target. A door far
    along (a longer way round than ``detour_m``) counts as that much: the path ends at the wall."""
    import numpy as np

    from tasks.driving import LocalMapConfig, LocalPlanner

    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    cfg = LocalMapConfig(laser_forward_m=0.0, detour_m=2.0)
    lp = LocalPlanner(angles, cfg)
    for _ in range(3):
        lp.integrate((0.0, 0.0, 0.0), _wall_scan(angles, 0.6, (2.2, 3.2)), 0.2)
    target = np.array([1.6, 0.0])
    assert lp.plan((0.0, 0.0, 0.0), target)
    p = lp.path
    assert np.hypot(*(p[-1] - target)) < 0.2
    crossing = p[np.argmin(np.abs(p[:, 0] - 0.6)), 1]
    assert 2.2 <= crossing <= 3.2
    far = LocalPlanner(angles, cfg)
    for _ in range(3):
        far.integrate((0.0, 0.0, 0.0), _wall_scan(angles, 0.6, (6.0, 7.0)), 0.2)
    assert far.plan((0.0, 0.0, 0.0), target)
    assert far.path[-1, 0] < 0.6 and np.hypot(*(far.path[-1] - target)) > 1.0


def test_local_map_settings_out_of_range_are_refused_by_name():
    import math

    import pytest

    from tasks.driving import LocalMapConfig
    from tasks.errors import TaskError

    for bad in ({"detour_m": -1.0}, {"resolution": 0.0}, {"forget_per_s": 1.5}, {"speed": math.nan},
                {"target_weight": "3"}):
        with pytest.raises(TaskError, match=next(iter(bad))):
            LocalMapConfig(**bad)


def test_local_planner_forgets_a_passer_by():
    """An obstacle seen once fades when the laser later sees through its cells."""
    import numpy as np

    from tasks.driving import LocalPlanner

    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    lp = LocalPlanner(angles)
    person = np.full(181, 8.0)
    person[85:96] = 1.0
    lp.integrate((0.0, 0.0, 0.0), person, 0.2)
    assert (lp.ev > lp.cfg.occupied).sum() > 0
    for _ in range(4):
        lp.integrate((0.0, 0.0, 0.0), np.full(181, 8.0), 0.2)
    assert (lp.ev > lp.cfg.occupied).sum() == 0


