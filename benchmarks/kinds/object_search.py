"""Scenario `office-object-search` (paper 004, experiment 1, Table I): one room, four nodes,
four objects in several configurations, searched by the robot from its own map.

Per seed: the objects are taught once (in the floor plan as shipped, the robot facing each
object as the teacher shows it: :func:`benchmarks.kinds.object_recognition.teach`), with the
paper's teaching (one close-up for SIFT, one smaller view for RFCH) or with ours
(``teaching: "views"``: the same plus close-ups of the other faces, the object turned on the
spot by 90 degree steps as on a turntable). Then per configuration the targets and the
distractors are left by the seed on the room's tables and counters at any yaw
(:func:`sim.object_assets.place_objects`); the robot follows the guide's tour of the room
(its navigation graph from its odometry estimate and laser), and searches every search node
(:class:`tasks.agents.object_searcher.ObjectSearcher`). Nothing is staged: where the robot
looks from, what it sees and where it thinks it is come from its own search.

Scored here from ground truth (the agent never sees it): a recognition is correct when the
object was in the frame it came from and the recognised bearing (relative to the camera)
points at it within ``bearing_tolerance_deg`` (or 0.3 m at its range); anything else is a
false recognition. Per object: time to detection (simulated s from the search's start to the
first correct recognition), detections, triangulated position error (seen from two or more
nodes; the estimate is in the robot's map frame, anchored at its start pose); per
configuration the total search time.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

OBJECT_SEARCH_PARAMS: dict[str, Any] = {
    "room": "kitchen",
    "objects": ["rice", "book", "cup", "zip_disks"],
    "distractors": ["cereal_box", "mug", "tin"],
    "configurations": 6,
    "start_pose": [37.3, 21.0, -1.5708],
    # the guide's tour of the room (world frame)
    "tour": [[37.3, 19.2], [46.0, 19.2], [46.0, 22.6], [37.3, 22.6]],
    # instead: the floor's tour route through every room, from its first waypoint facing the
    # second, the guide naming the room or corridor at each waypoint (experiment 2)
    "floor_tour": False,
    "rooms": [],                  # several (experiment 2): each object in a room of its own, by the seed
    "max_top_m": 2.0,             # objects left on tops at most this high
    "node_spacing_m": 1.0,
    "max_nodes": 4,               # the paper's four nodes, spread over the graph
    "teaching": "paper",          # or "views": several close-ups (ours)
    "teachings": [],              # several, compared side by side (empty: just ``teaching``)
    "teaching_views": 4,
    "bearing_tolerance_deg": 4.0,
    "position_tolerance_m": 0.3,  # a triangulated object this near its true place counts as placed
    "searcher": {},               # SearcherConfig overrides
    "driving": "straight",        # between nodes: "straight" (turn toward the next, drive straight; the bumper stops
                                  # it) or "planner" (the local planner's path round what the laser sees:
                                  # tasks.agents.planned_drive)
    "timing": {},                 # sim.sensors.PTZTiming overrides
    "ptz_height_m": 1.0,
    "teach_sift": [1.0, 0.7],
    "teach_rfch": [2.0, 1.0],
    # the paper's T (0.2 small, 0.25 large objects); "calibrated" (raised above the votes on the
    # empty teaching view, the object-recognition benchmark's) left the cup no hypothesis at
    # 2-5 m: seed 0, configurations 0-1, ours' teaching: 6 / 8 detected, with T 8 / 8
    "rfch_threshold": "paper",
    "plots": True,
}


def teach_models(plan, params: dict, seed: int) -> dict[str, list]:
    """Object name -> taught ObjectModel views (see the module docstring)."""
    from benchmarks.kinds.object_recognition import OBJECT_RECOGNITION_PARAMS, PTZWorld, teach

    p = dict(OBJECT_RECOGNITION_PARAMS)
    p.update({k: params[k] for k in ("teach_sift", "teach_rfch", "rfch_threshold")})
    world = PTZWorld(plan, float(params["ptz_height_m"]))
    models: dict[str, list] = {}
    try:
        for i, name in enumerate(params["objects"]):
            if name not in world.objects:
                continue
            model, _ = teach(world, name, p, seed * 100 + i)
            if model is None:
                continue
            models[name] = [model]
            if params["teaching"] == "views":
                yaw0 = world.objects[name][3]
                mocap = world.object_mocap[name]
                k_views = int(params["teaching_views"])
                for k in range(1, k_views):
                    # the same teaching place; the object turned on the spot to show another face
                    yaw = yaw0 + 2 * math.pi * k / k_views
                    world.data.mocap_quat[mocap] = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))
                    extra, _ = teach(world, name, p, seed * 100 + i)
                    if extra is not None:
                        models[name].append(extra)
                world.turn(name, yaw0)
    finally:
        world.close()
    return models


def _in_frame(truth, point: np.ndarray, width: int, height: int, fovy_wide_deg: float) -> tuple[bool, float, float]:
    """(in the frame, true bearing relative to the camera (rad), range) of a world point."""
    yaw = truth.robot_pose[2] + math.radians(truth.pan_deg)
    tilt = math.radians(truth.tilt_deg)
    fwd = np.array([math.cos(yaw) * math.cos(tilt), math.sin(yaw) * math.cos(tilt), math.sin(tilt)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    up = np.cross(right, fwd)
    d = point - np.asarray(truth.camera_xyz)
    z = float(d @ fwd)
    half = math.atan(math.tan(math.radians(fovy_wide_deg) / 2) / truth.zoom)
    f = (height / 2) / math.tan(half)
    rel = math.remainder(math.atan2(d[1], d[0]) - yaw, 2 * math.pi)
    rng = float(np.hypot(d[0], d[1]))
    if z <= 0:
        return False, rel, rng
    u, v = width / 2 + f * float(d @ right) / z, height / 2 - f * float(d @ up) / z
    return bool(0 <= u < width and 0 <= v < height), rel, rng


def guide_tour(plan, params: dict) -> tuple[list[tuple[list, str | None]], tuple[float, float, float]]:
    """The guide's tour as stops (waypoints, the room named at the end) and the start pose:
    ``params["tour"]`` through ``params["room"]`` from ``start_pose``, named at its end; or, with
    ``floor_tour``, the floor's tour route from its start, the room or corridor named at every
    waypoint (the teacher's words)."""
    if not params["floor_tour"]:
        return [([list(map(float, w)) for w in params["tour"]], params["room"])], \
            tuple(float(v) for v in params["start_pose"])
    from sim.world import tour_route

    route = tour_route(plan)
    points = [tuple(map(float, w)) for w in route.waypoints]
    if route.loop:
        points.append(points[0])
    (x0, y0), (x1, y1) = points[0], points[1]
    return [([w], plan.room_at(*w)) for w in points[1:]], (x0, y0, math.atan2(y1 - y0, x1 - x0))


def run_configuration(plan, models: dict, params: dict, seed: int, configuration: int) -> dict[str, Any]:
    """One configuration: place, tour, search, score. Returns per-object results and the map."""
    from ratslam.navgraph import NavGraphConfig
    from ratslam.objects.triangulate import Triangulation
    from sim.config import from_dict
    from sim.object_assets import PlacementConfig, load_catalogue, place_objects
    from sim.sensors import PTZTiming
    from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig
    from tasks.agents.planned_drive import PlannedDriving
    from tasks.object_search import SearchWorld

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 25, int(configuration)]))
    names = list(params["objects"])
    rooms = list(params.get("rooms") or [])
    where = PlacementConfig(max_top_m=float(params["max_top_m"]))
    room_of = None
    if rooms:   # experiment 2: each object in its own room (rooms taken in the seed's order)
        order = rng.permutation(len(rooms))
        room_of = {n: rooms[int(order[i % len(rooms)])] for i, n in enumerate(names)}
    placed = place_objects(plan, names + list(params["distractors"]), rng, rooms=rooms or [params["room"]],
                           room_of=room_of, config=where)
    plan_c = plan.with_changes(objects=placed)
    sizes = {e["name"]: e["size_m"] for e in load_catalogue()}
    stops, start = guide_tour(plan, params)
    timing = from_dict(PTZTiming, params.get("timing") or {}, "params.timing")
    cfg = from_dict(SearcherConfig, {"max_nodes": int(params["max_nodes"]), **(params.get("searcher") or {})}, "params.searcher")
    world = SearchWorld(plan_c, start, seed=seed * 1000 + configuration, timing=timing)
    try:
        agent = ObjectSearcher(models, start, cfg, NavGraphConfig(node_spacing_m=float(params["node_spacing_m"]),
                                                                  laser_forward_m=world.laser_forward_m))
        # what the agent drives: the world itself, or the world with the local planner's drives (agent side)
        robot = PlannedDriving(world) if params["driving"] == "planner" else world
        for waypoints, room in stops:
            agent.follow_tour(robot, waypoints, room)
        agent.search(robot, [n for n in names if n in models])
        centres = world.object_centres()
        tol = math.radians(float(params["bearing_tolerance_deg"]))
        first: dict[str, float] = {}
        false = 0
        judged = []
        for r in agent.map.recognitions:
            truth = world.frames[r.frame_id]
            ok = False
            if r.name in centres:
                c = centres[r.name] + np.array([0.0, 0.0, sizes[r.name][2] / 2])
                inside, rel_true, rng_m = _in_frame(truth, c, world.config.ptz_width, world.config.ptz_height,
                                                    cfg.fovy_wide_deg)
                rel = math.remainder(r.bearing - r.camera_heading, 2 * math.pi)
                allowed = max(tol, math.atan2(0.3, max(rng_m, 1e-3)))
                ok = inside and abs(math.remainder(rel - rel_true, 2 * math.pi)) <= allowed
            judged.append((r, ok))
            if ok:
                first.setdefault(r.name, r.t - agent.log.search_start_t)
            else:
                false += 1
        per_object = {}
        for n in names:
            est = agent.map.position(n)
            err = float(np.linalg.norm(est.position - centres[n][:2])) if isinstance(est, Triangulation) else float("nan")
            per_object[n] = {"detected": n in first, "time_s": first.get(n, float("nan")),
                             "nodes_seen": len({r.node for r, ok in judged if ok and r.name == n}),
                             "position_error_m": err}
        return {"objects": per_object, "false": false, "total_s": agent.log.search_end_t - agent.log.search_start_t,
                "log": agent.log, "agent": agent, "placed": placed, "centres": centres, "judged": judged,
                "path_m": world.path_m, "blurred": sum(f.blur_sigma_px > 0.05 for f in world.frames), "frames": list(world.frames)}
    finally:
        world.close()


def _scores(results: list[dict], names: list[str], tolerance_m: float = 0.3) -> dict[str, float]:
    """Per-object and overall figures of one teaching's configurations."""
    m: dict[str, float] = {}
    detections = 0
    errors = []
    for n in names:
        rows = [r["objects"][n] for r in results]
        found = [row for row in rows if row["detected"]]
        detections += len(found)
        m[f"detected_{n}"] = float(len(found))
        # the paper's average time to detection: over the configurations it was found in; found in
        # none, the whole search's mean time (a lower bound, so that a miss never reads as fast)
        m[f"time_to_detection_min_{n}"] = float(np.mean([row["time_s"] for row in found] if found else
                                                        [r["total_s"] for r in results])) / 60
        errs = [row["position_error_m"] for row in rows if np.isfinite(row["position_error_m"])]
        errors += errs
        m[f"position_error_m_{n}"] = float(np.median(errs)) if errs else float("nan")
        m[f"nodes_seen_mean_{n}"] = float(np.mean([row["nodes_seen"] for row in rows]))
    m["detections"] = float(detections)
    m["detections_possible"] = float(len(names) * len(results))
    m["detection_rate"] = detections / max(len(names) * len(results), 1)
    m["false_recognitions"] = float(sum(r["false"] for r in results))
    m["total_search_time_min"] = float(np.mean([r["total_s"] for r in results])) / 60
    times = np.array([m[f"time_to_detection_min_{n}"] for n in names])
    m["time_to_detection_min_max"] = float(np.nanmax(times)) if np.isfinite(times).any() else float("nan")
    m["position_error_m"] = float(np.median(errors)) if errors else float("nan")
    m["position_error_m_max"] = float(np.max(errors)) if errors else float("nan")
    m["triangulated"] = float(len(errors))
    m["triangulated_within_tolerance"] = float(sum(e <= tolerance_m for e in errors))
    return m


def run_object_search(world_name, seed: int, out_dir=None, params: dict | None = None) -> dict[str, float]:
    """Teach, then run every configuration, for each teaching of ``params["teachings"]``: the
    first gives the headline metrics, the others the same names suffixed ``_<teaching>_teaching``."""
    import time

    from benchmarks.harness.errors import ScenarioError
    from sim.floorplan import FloorPlan, load_floorplan

    p = dict(OBJECT_SEARCH_PARAMS)
    p.update(params or {})
    teachings = list(p.get("teachings") or [p["teaching"]])
    for t in teachings:
        if t not in ("paper", "views"):
            raise ScenarioError("must be 'paper' or 'views'", field="params.teachings", value=t)
    if p["driving"] not in ("straight", "planner"):
        raise ScenarioError("must be 'straight' or 'planner'", field="params.driving", value=p["driving"])
    plan = world_name if isinstance(world_name, FloorPlan) else load_floorplan(world_name)
    t0 = time.perf_counter()
    names = list(p["objects"])
    m: dict[str, float] = {}
    for i, teaching in enumerate(teachings):
        q = dict(p, teaching=teaching)
        t_teach = time.perf_counter()
        models = teach_models(plan, q, seed)
        teach_s = time.perf_counter() - t_teach
        results = [run_configuration(plan, models, q, seed, k) for k in range(int(p["configurations"]))]
        scores = _scores(results, names, float(p["position_tolerance_m"]))
        if i == 0:
            m.update(scores)
            m.update({"objects_taught": float(len(models)), "configurations": float(len(results)), "teach_runtime_s": teach_s})
            logs = [r["log"] for r in results]
            rfch_passes = sum(lg.rfch_passes for lg in logs)
            sift_passes = sum(lg.sift_passes for lg in logs)
            m["rfch_pass_wall_s"] = sum(lg.rfch_wall_s for lg in logs) / max(rfch_passes, 1)
            m["sift_pass_wall_s"] = sum(lg.sift_wall_s for lg in logs) / max(sift_passes, 1)
            m["frames_per_search"] = float(np.mean([lg.frames for lg in logs]))
            m["nodes_searched_mean"] = float(np.mean([len(lg.nodes_searched) for lg in logs]))
            m["blocked_drives"] = float(sum(lg.blocked for lg in logs))
            m["second_views"] = float(sum(len(lg.second_views) for lg in logs))
            m["second_views_found"] = float(sum(found for lg in logs for _, _, found in lg.second_views))
            m["blurred_frames"] = float(sum(r["blurred"] for r in results))
            if out_dir is not None and p.get("plots") and results:
                plot_search(plan, results[0], p, Path(out_dir) / "search_map.png")
        else:
            m.update({f"{k}_{teaching}_teaching": v for k, v in scores.items()})
    m["runtime_s"] = time.perf_counter() - t0
    return m


def plot_search(plan, result: dict, params: dict, path: Path) -> Path:
    """The floor around the room: graph nodes and edges, doors, recognition rays, the
    triangulated objects (crosses) and the true ones (circles)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from benchmarks.harness.fileio import save_figure_atomic
    from ratslam.objects.triangulate import Triangulation

    agent = result["agent"]
    g = agent.graph
    several = bool(params.get("rooms"))
    fig, ax = plt.subplots(figsize=(12, 5) if several else (8, 5))
    if several:   # the whole floor
        from sim.floorplot import plot_floorplan

        plot_floorplan(plan, ax, routes=False, show_places=False)
        b = plan.bounds
        v = np.array([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]], float)
    else:
        v = plan.room(params["room"]).vertices
        ax.fill(v[:, 0], v[:, 1], color="0.95")
        for f in plan.furniture:
            c = f.corners()
            if (np.abs(c - v.mean(axis=0)) < np.ptp(v, axis=0)).all():
                ax.fill(c[:, 0], c[:, 1], color="0.75")
    xy = g.positions
    for a, b in g.edges:
        ax.plot(xy[[a, b], 0], xy[[a, b], 1], "-", color="0.5", lw=1)
    ax.plot(xy[~g.is_door, 0], xy[~g.is_door, 1], "k*", ms=10, label="nodes")
    searched = agent.log.nodes_searched
    ax.plot(xy[searched, 0], xy[searched, 1], "s", mfc="none", color="k", ms=14, label="searched")
    if g.is_door.any():
        ax.plot(xy[g.is_door, 0], xy[g.is_door, 1], "*", color="orange", ms=16, label="doors")
    colours = dict(zip(params["objects"], ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:brown")))
    for r, ok in result["judged"]:
        col = colours.get(r.name, "k") if ok else "k"
        ax.plot([r.camera_x, r.camera_x + 3 * math.cos(r.bearing)], [r.camera_y, r.camera_y + 3 * math.sin(r.bearing)],
                "-" if ok else ":", color=col, lw=0.8)
    for n, col in colours.items():
        if n in result["centres"]:
            c = result["centres"][n]
            ax.plot(c[0], c[1], "o", mfc="none", color=col, ms=9, label=n)
            est = agent.map.position(n)
            if isinstance(est, Triangulation):
                ax.plot(*est.position, "x", color=col, ms=10, mew=2)
    ax.set_aspect("equal")
    ax.set_xlim(v[:, 0].min() - 0.5, v[:, 0].max() + 0.5)
    ax.set_ylim(v[:, 1].min() - 0.5, v[:, 1].max() + 0.5)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("navigation graph, recognitions (rays), triangulated (x) and true (o) objects")
    return save_figure_atomic(fig, path)


def object_search(ctx) -> dict[str, float]:
    """Episode-kind adapter: ``ctx.scenario.world``, ``ctx.seed``, ``ctx.out_dir``, ``ctx.params``."""
    return run_object_search(ctx.scenario.world, ctx.seed, ctx.out_dir, dict(ctx.params))


def plot_object_search(records, scenario, plot_dir: Path) -> list[Path]:
    from benchmarks.kinds.episodes import copy_episode_plots

    return copy_episode_plots(records, plot_dir, ("search_map.png",))
