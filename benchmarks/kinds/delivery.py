"""The paper's delivery experiment (``office-delivery``): a RatSLAM robot delivering in a changing office.

On ``office_large`` with six delivery places and a charger: a guided tour teaches the
places, then a random sequence of deliveries with a docking at the charger every
``dock_every`` deliveries, while doors close and reopen (one door at a time, never one
that would cut a place off), people walk, and the light falls from day to night over the
run. Each delivery is one continued episode of ``ratsim/Delivery-v0`` driven by
:class:`tasks.agents.ratslam_navigator.RatSLAMNavigator`; the env's ground truth scores it.

Metrics: ``success_rate``, ``spl``, ``soft_spl``, ``mean_delivery_time_s``, ``collisions`` (of them
``person_collisions``, walkers passing through the robot),
``dockings``, ``failures`` (reasons in ``failures.json``), map size and timing.
:func:`run_office_delivery_episode` is the entry point; :func:`delivery_episode` is the
harness's episode kind.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.fileio import save_figure_atomic, write_json_atomic

DELIVERY_PLACES = ("cubicles_1_desk", "lab_1_bench", "kitchen", "office_1", "meeting_room", "lab_2_bench")

DELIVERY_PARAMS: dict[str, Any] = {
    "n_deliveries": 200,
    "quick_deliveries": 10,
    "places": list(DELIVERY_PLACES),
    "charger": "charger",
    "dock_every": 10,
    "door_changes": True,          # close interior doors one at a time (never cutting a place off)
    "door_closed_s": [60.0, 240.0],
    "door_open_s": [60.0, 180.0],
    "extra_people": 2,
    "people_yield_s": 0.0,         # people walk through the robot (> 0: a walker waits up to this long for it)
    "people_sidestep_m": 0.0,      # ... and keep to their paths (> 0: a walker steps this far aside to pass it)
    "day_night": True,             # light falls from day to night over the expected run length
    "frame_dt": 0.2,
    "time_limit_s": 300.0,         # the paper's robot timed out after 5 minutes
    "success_radius_m": 1.0,
    "tour_both_ways": True,        # the tour drives every leg both ways (a forward camera sees each stretch both ways)
    "tour_order": "doors",         # nearest-first through every door of cubicles_1 and lab_1 both ways, then nearest_cover's
                                   # corridor legs (tasks.delivery.tour_doors_order): every failure of the full runs with
                                   # "nearest" was a door shut on the one way its tree-shaped map knew; "cover" and
                                   # "nearest_cover" measured worse (docs/delivery-history.md has the runs)
    "navigator": {},               # NavigatorConfig overrides (driver, local_map: their configs' overrides)
    "ratslam": {},                 # RatSLAM config overrides for the navigator's preset
}


def redundant_doors(plan, grid_resolution: float = 0.1, robot_radius: float = 0.25) -> list[str]:
    """Doors open at the start whose closing leaves every place reachable from every other."""
    from dataclasses import replace

    from sim.occupancy import OccupancyConfig, build_occupancy

    base = tuple(replace(d, schedule=()) for d in plan.doors)
    out = []
    for i, d in enumerate(base):
        if not d.open:
            continue
        doors = base[:i] + (replace(d, open=False),) + base[i + 1:]
        grid = build_occupancy(plan.with_changes(doors=doors),
                               OccupancyConfig(resolution=grid_resolution, robot_radius=robot_radius, doors="open"))
        comp = grid.component_at([p.x for p in plan.places], [p.y for p in plan.places])
        if comp.min() > 0 and len(set(comp.tolist())) == 1:
            out.append(d.id)
    return out


def door_schedules(plan, horizon_s: float, rng: np.random.Generator, closed_s, open_s) -> tuple:
    """Schedules closing one redundant door at a time over ``horizon_s``; other doors keep their
    start state (their own schedules are dropped, so two closures never coincide)."""
    doors = redundant_doors(plan)
    times: dict[str, list[float]] = {d.id: [] for d in plan.doors}
    t = float(rng.uniform(*open_s))
    while doors and t < horizon_s:
        door = doors[int(rng.integers(len(doors)))]
        shut = float(rng.uniform(*closed_s))
        times[door] += [t, t + shut]
        t += shut + float(rng.uniform(*open_s))
    return tuple((d.id, tuple(times[d.id]), bool(d.open)) for d in plan.doors)


def delivery_sequence(places: list[str], charger: str, n: int, dock_every: int, rng: np.random.Generator,
                      start: str) -> list[str]:
    """Random goals, never the place the robot is at; every ``dock_every``-th goal is the charger."""
    out, here = [], start
    for i in range(n):
        if dock_every > 0 and (i + 1) % dock_every == 0:
            goal = charger
        else:
            choices = [p for p in places if p != here]
            goal = choices[int(rng.integers(len(choices)))]
        out.append(goal)
        here = goal
    return out


def navigator_config(overrides: dict[str, Any]):
    """The navigator's config with ``overrides``; a mapping given for a nested config
    (``driver``, ``local_map``, ``scan_tracker``) overrides fields of that config. An unknown
    field is a ScenarioError naming it (``params.navigator.<field>``)."""
    from dataclasses import fields, replace

    from benchmarks.harness.errors import ScenarioError
    from tasks.agents.ratslam_navigator import NavigatorConfig

    def check(config, values, where: str) -> None:
        known = {f.name for f in fields(config)}
        bad = sorted(set(values) - known)
        if bad:
            raise ScenarioError(f"unknown setting (known: {', '.join(sorted(known))})", field=f"{where}.{bad[0]}",
                                value=values[bad[0]])

    base = NavigatorConfig()
    o = dict(overrides or {})
    check(base, o, "params.navigator")
    for name in ("driver", "local_map", "scan_tracker"):
        if name in o:
            nested = getattr(base, name)
            check(nested, o[name], f"params.navigator.{name}")
            o[name] = replace(nested, **dict(o[name]))
    return replace(base, **o)


def env_options(p: dict[str, Any], floor: str, floor_seed: int | None, places: tuple[str, ...], schedules: tuple,
                camera: str, dynamics_seed: int, horizon_s: float, **extra: Any) -> dict[str, Any]:
    """``ratsim/Delivery-v0``'s options for the experiment's params ``p``: the world, its doors'
    ``schedules``, the walkers drawn from ``dynamics_seed``, a lighting cycle over ``horizon_s``."""
    return dict(floor=floor, floor_seed=floor_seed, places=places, sensors=(camera, "laser"),
                frame_dt=float(p["frame_dt"]), door_schedules=schedules, extra_people=int(p["extra_people"]),
                people_yield_s=float(p["people_yield_s"]), people_sidestep_m=float(p["people_sidestep_m"]),
                dynamics_seed=int(dynamics_seed), day_night_period_s=horizon_s if p["day_night"] else 0.0,
                success_radius_m=float(p["success_radius_m"]), time_limit_s=float(p["time_limit_s"]),
                tour_both_ways=bool(p["tour_both_ways"]), tour_order=str(p["tour_order"]), **extra)


def run_office_delivery_episode(seed: int, quick: bool, out_dir: str | Path, n_deliveries: int | None = None,
                                floor: str = "office_large", floor_seed: int | None = None,
                                params: dict[str, Any] | None = None, progress=None,
                                trace: bool = False, inspect: int | None = None,
                                agent_view: bool = True) -> dict[str, float]:
    """Run the delivery experiment once; write its records and plots into ``out_dir``; return its metrics.
    ``trace`` also writes ``trace.npz``: every delivery step's ground truth beside the
    navigator's state (:class:`benchmarks.diagnostics.delivery_trace.DeliveryTrace`), for finding out why a
    delivery failed. ``inspect`` (a delivery's index) also writes ``inspect_N.npz``, that
    delivery's local view at every step (:mod:`benchmarks.diagnostics.delivery_inspect`), and ends the
    run after it (the schedules stay those of the whole run, so it replays it exactly).
    ``agent_view`` (on) hands the navigator only the info keys an agent may read
    (:class:`tasks.wrappers.AgentInfo`; the scorer here reads the whole of it); off, the
    raw env (the same results: the navigator reads nothing else)."""
    import gymnasium as gym

    from tasks.agents.ratslam_navigator import RatSLAMNavigator, deliver
    from tasks.delivery import OUTCOMES, DeliveryTask
    from tasks.registration import register_envs
    from tasks.wrappers import AgentInfo
    from sim.floorplan import load_floorplan

    unknown = sorted(set(params or {}) - set(DELIVERY_PARAMS))
    if unknown:
        from benchmarks.harness.errors import ScenarioError

        raise ScenarioError(f"unknown delivery parameter (known: {', '.join(DELIVERY_PARAMS)})",
                            field=f"params.{unknown[0]}", value=(params or {})[unknown[0]])
    p = {**DELIVERY_PARAMS, **(params or {})}
    n = int(n_deliveries if n_deliveries is not None else (p["quick_deliveries"] if quick else p["n_deliveries"]))
    if inspect is not None and not 0 <= int(inspect) < n:
        from benchmarks.harness.errors import ScenarioError

        raise ScenarioError(f"no such delivery (0 to {n - 1})", field="inspect", value=inspect)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, 11])
    if floor_seed is not None:
        from sim.floorgen import generate_floorplan

        plan = generate_floorplan(int(floor_seed))
        delivery = [q.name for q in plan.delivery_places][:6]
        charger = plan.charger.name if plan.charger is not None else delivery.pop()
    else:
        plan = load_floorplan(floor)
        delivery, charger = list(p["places"]), p["charger"]
    places = tuple([charger] + delivery)
    horizon = 450.0 + n * 90.0  # tour plus deliveries of 1-2 minutes
    schedules = door_schedules(plan, horizon, rng, p["door_closed_s"], p["door_open_s"]) if p["door_changes"] else ()
    nav_config = navigator_config(p["navigator"])
    env_kwargs = env_options(p, floor, floor_seed, places, schedules, nav_config.camera, int(seed), horizon)
    register_envs()
    raw_env = gym.make("ratsim/Delivery-v0", **env_kwargs)
    env = AgentInfo(raw_env) if agent_view else raw_env
    task: DeliveryTask = env.unwrapped.task
    nav = RatSLAMNavigator(env.unwrapped.place_names, task.laser_angles, float(p["frame_dt"]),
                           config=nav_config, overrides=p["ratslam"] or None)
    started = time.perf_counter()
    made_at = TruthStamps(nav)  # ground truth where each experience was made (for scoring only)
    tour = scored_tour(env, task, nav, charger, int(seed), made_at)
    tour_wall = time.perf_counter() - started
    goals = delivery_sequence(delivery, charger, n, int(p["dock_every"]), rng, charger)
    records, routes = [], []
    world = {"floor": floor if floor_seed is None else None, "floor_seed": floor_seed}
    tracer = None
    if trace:
        from benchmarks.diagnostics.delivery_trace import DeliveryTrace

        tracer = DeliveryTrace(task, nav)
    inspector = None
    obs = None
    steps = 0
    for i, goal in enumerate(goals):
        t_wall = time.perf_counter()
        start_xy = tuple(float(v) for v in task._frame.pose[:2])
        if tracer is not None:
            tracer.delivery = i
        if inspect is not None and i == int(inspect):
            from benchmarks.diagnostics.delivery_inspect import DeliveryInspector

            inspector = DeliveryInspector(nav, i)
        hooks = [made_at] + [h.record for h in (tracer, inspector) if h is not None]
        obs, info, report = deliver(env, nav, goal, obs, time_limit_s=float(p["time_limit_s"]),
                                    on_step=lambda step: [h(step) for h in hooks])
        record = delivery_record(i, goal, charger, task, info, report, start_xy, time.perf_counter() - t_wall)
        steps += record["steps"]
        records.append(record)
        routes.append(np.asarray(task.trajectory, float))
        if (i + 1) % 10 == 0 and i + 1 < n:
            # a long run keeps what it has measured so far (atomically replaced; "complete": false)
            write_json_atomic(out_dir / "deliveries.json", _deliveries_record(tour, records, schedules, False, world))
            if tracer is not None:
                tracer.save(out_dir / "trace.npz")
        if progress is not None:
            progress(i + 1, n)
        if inspector is not None:
            inspector.save(out_dir / f"inspect_{i}.npz", made_at=made_at.array())
            break
    wall = time.perf_counter() - started
    env.close()
    links = map_links(task, nav, made_at.array())
    tour["map_links"] = links
    ok = [r for r in records if r["success"]]
    failures = [{"index": r["index"], "goal": r["goal"], "outcome": r["outcome"], "reason": r["reason"],
                 "declared_distance_m": r["declared_distance_m"], "final_distance_m": r["final_distance_m"],
                 "doors_shut": r["doors_shut"]} for r in records if not r["success"]]
    write_json_atomic(out_dir / "deliveries.json", _deliveries_record(tour, records, schedules, len(records) == n, world))
    write_json_atomic(out_dir / "failures.json", failures)
    np.savez_compressed(out_dir / "routes.npz", **{f"d{i:04d}": r for i, r in enumerate(routes)})
    if tracer is not None:
        tracer.save(out_dir / "trace.npz")
    plot_routes(task, records, routes, out_dir / "delivery_routes.png")
    plot_per_delivery(records, out_dir / "delivery_success_time.png")
    return {
        "deliveries": float(len(records)),
        "success_rate": float(np.mean([r["success"] for r in records])) if records else 0.0,
        "spl": float(np.mean([r["spl"] for r in records])) if records else 0.0,
        "soft_spl": float(np.mean([r["soft_spl"] for r in records])) if records else 0.0,
        "mean_delivery_time_s": float(np.mean([r["time_s"] for r in ok])) if ok else 0.0,
        "collisions": float(sum(r["collisions"] for r in records)),
        "person_collisions": float(sum(r["person_collisions"] for r in records)),
        "dockings": float(sum(1 for r in ok if r["docking"])),
        "failures": float(len(failures)),
        **{kind: float(sum(r["outcome"] == kind for r in records)) for kind in OUTCOMES if kind != "success"},
        "link_failures": float(sum(r["link_failures"] for r in records)),
        "experiences": float(nav.slam.n_experiences),
        "templates": float(nav.slam.n_templates),
        "tour_places_taught": float(len(tour["taught"])),
        "tour_map_error_m": worst_place_error(tour),
        "tour_map_ate_m": tour["map_ate_m"],
        "false_links": float(links["false"]),
        "ms_per_step": 1000.0 * wall / max(1, steps + tour["steps"]),
        "tour_wall_s": tour_wall,
    }


def delivery_record(index: int, goal: str, charger: str, task, info: dict, report, start_xy, wall_s: float) -> dict:
    """One delivery as ``deliveries.json`` keeps it: the env's verdict and metrics (ground truth,
    for the scorer), the navigator's own account, where it started, the world's time."""
    m = info.get("metrics") or task.get_metrics()
    return {
        "index": index, "goal": goal, "docking": goal == charger, "success": bool(m["success"]),
        "outcome": info["outcome"],                                # the env's verdict (ground truth)
        "declared_distance_m": info["declared_distance_m"],        # None without a declaration
        "reason": report.reason,                                   # the navigator's own account
        "time_s": float(m["time_s"]), "spl": float(m["spl"]), "soft_spl": float(m["soft_spl"]),
        "shortest_path_m": float(m["shortest_path_m"]), "path_length_m": float(m["path_length_m"]),
        "final_distance_m": float(m["final_distance_m"]), "collisions": int(m["collisions"]),
        "person_collisions": int(m["person_collisions"]),
        "replans": report.replans, "link_failures": report.link_failures,
        "start": start_xy, "steps": int(m["steps"]),
        "sim_time_s": float(info["t"]), "wall_s": float(wall_s),
        "doors_shut": list(task.closed_doors(float(info["t"]))),   # at the end (a failure's door, say)
    }


class TruthStamps:
    """An ``on_step`` hook (scoring only): where the robot truly stood when each experience was
    made, from the step's ``info``; ``array()`` gives them (E, 2), NaN where not known (an
    experience made before the stamps were kept)."""

    def __init__(self, nav, made: np.ndarray | None = None) -> None:
        self.nav = nav
        self.made: list[np.ndarray] = [] if made is None else list(np.asarray(made, float).reshape(-1, 2))

    def __call__(self, info: dict) -> None:
        while len(self.made) < self.nav.slam.n_experiences:
            self.made.append(np.asarray(info["pose"][:2], float))

    def array(self) -> np.ndarray:
        return np.asarray(self.made, float).reshape(-1, 2)

    def keep(self, kept: np.ndarray) -> None:
        """After a prune: the survivors' stamps in their new order (``PruneResult.kept``: the
        survivors' old ids), so that stamp i stays experience i's."""
        made = self.array()
        kept = np.asarray(kept, np.int64)
        out = np.full((kept.size, 2), np.nan)
        known = kept < len(made)
        out[known] = made[kept[known]]
        self.made = list(out)


def scored_tour(env, task, nav, start: str, seed: int, stamps: TruthStamps) -> dict[str, Any]:
    """The navigator's guided tour from ``start`` with ``stamps`` recording the truth, and its
    record: what the navigator says of it, the guide's door passes and stall back-offs, and the
    tour map's error against the stamps (scoring only)."""
    tour = nav.run_tour(env, start=start, seed=seed, time_limit_s=3600.0, on_step=stamps)
    guide = task.tour_plan
    tour["door_passes"] = {"driven": [d.door for d in guide.passed], "skipped": [d.door for d in guide.skipped]}
    tour["guide_unstuck"] = guide.unstuck  # the guide backed off a stall this often (TourPlan.STUCK_S)
    made = stamps.array()
    tour["map_error_m"] = tour_map_error(task, nav, made)
    tour["map_ate_m"] = tour_map_ate(nav, made)
    return tour


def worst_place_error(tour: dict[str, Any]) -> float:
    """A tour record's worst place error (:func:`tour_map_error`); NaN where none is known."""
    return max((v for v in (tour.get("map_error_m") or {}).values() if v is not None), default=math.nan)


def tour_map_error(task, nav, made_at: np.ndarray) -> dict[str, float | None]:
    """How bent the tour map is around each taught place: the median residual (m) of the
    experiences within 6 m, after their best rigid fit from ground truth (ratslam.evaluation.
    local_map_error); None where too few lie near. The navigator freezes this map, so a bent
    place stays bent for the whole run."""
    from ratslam.evaluation import local_map_error

    names = sorted(nav.places)
    if not names or len(made_at) == 0:
        return {n: None for n in names}
    centres = np.array([[task.plan.place(n).x, task.plan.place(n).y] for n in names])
    err = local_map_error(nav.slam.experience_map.poses[: len(made_at), :2], made_at, centres)
    return {n: (round(float(e), 4) if np.isfinite(e) else None) for n, e in zip(names, err)}


def link_grid(plan):
    """The floor's walls and furniture with every door open, 5 cm cells: what a link's straight
    way is checked against (:mod:`benchmarks.diagnostics.link_truth`)."""
    from sim.occupancy import OccupancyConfig, build_occupancy

    return build_occupancy(plan, OccupancyConfig(resolution=0.05, robot_radius=0.0, doors="all"))


def checked_links(grid, nav, made_at: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The map's links and, per link, :func:`benchmarks.diagnostics.link_truth.link_truth`'s verdict
    against where their experiences were truly made."""
    from benchmarks.diagnostics.link_truth import link_truth

    links = nav.slam.experience_map.links()
    truth = link_truth(grid.obstacles, grid.origin, grid.resolution, made_at, links["src"], links["dst"],
                       links["d"])
    return links, truth


def map_links(task, nav, made_at: np.ndarray) -> dict[str, int]:
    """The map's links checked against where their experiences were truly made
    (:mod:`benchmarks.diagnostics.link_truth`): how many are false, and how many of those were made
    after the tour (while delivering)."""
    from benchmarks.diagnostics.link_truth import link_summary

    links, truth = checked_links(link_grid(task.plan), nav, made_at)
    return link_summary(truth, links["time"], nav.tour_end_time)


def tour_map_ate(nav, made_at: np.ndarray) -> float:
    """How bent the tour map is as a whole: RMS residual (m) of every tour experience after one
    rigid fit to where it was made (ground truth). A map right around each place can still be
    bent between them (a long corridor leg turned a few degrees against the rooms)."""
    from ratslam.evaluation import ate_rmse

    if len(made_at) < 3:
        return float("nan")
    return round(float(ate_rmse(nav.slam.experience_map.poses[: len(made_at), :2], made_at, with_scale=False)), 4)


def _deliveries_record(tour: dict, records: list[dict], schedules: tuple, complete: bool, world: dict) -> dict:
    """The contents of ``deliveries.json``: the world (floor, floor_seed), the tour, the
    deliveries so far, the door schedules."""
    return {"complete": bool(complete), **world, "tour": tour, "deliveries": records,
            "doors": [list(s[:1]) + [list(s[1]), s[2]] for s in schedules]}


def plot_routes(task, records: list[dict], routes: list[np.ndarray], path: Path) -> Path:
    """Every delivery's driven route over the floor plan (failures in red)."""
    from benchmarks.harness.plotting import pyplot

    plt = pyplot()
    g = task.grid
    h, w = g.shape
    extent = (g.origin[0], g.origin[0] + w * g.resolution, g.origin[1], g.origin[1] + h * g.resolution)
    fig, ax = plt.subplots(figsize=(12, 6.5))
    ax.imshow(np.where(g.obstacles, 0.25, 1.0), cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    cmap = plt.get_cmap("viridis")
    for i, (rec, xy) in enumerate(zip(records, routes)):
        colour = "red" if not rec["success"] else cmap(i / max(1, len(routes) - 1))
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=0.8 if rec["success"] else 1.6, alpha=0.7)
    for name in task.place_names:
        pl = task.plan.place(name)
        ax.plot(pl.x, pl.y, "s" if pl.kind == "charger" else "o", color="tab:orange", ms=8)
        ax.annotate(name, (pl.x, pl.y), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_title(f"{len(records)} delivery routes (ground truth), failures in red")
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out


def plot_per_delivery(records: list[dict], path: Path) -> Path:
    """Success and time of each delivery, in order."""
    from benchmarks.harness.plotting import pyplot

    plt = pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    idx = np.arange(len(records))
    ok = np.array([bool(r["success"]) for r in records], bool)
    a1.bar(idx, np.ones(len(records)), width=1.0, color=np.where(ok, "tab:green", "tab:red"))
    a1.set_yticks([])
    a1.set_ylabel("outcome")
    a1.set_title(f"{int(ok.sum())} / {len(records)} delivered (red: failed)")
    times = np.array([r["time_s"] for r in records], float)
    a2.plot(idx, times, "-", color="tab:blue", lw=0.8)
    a2.plot(idx[ok], times[ok], "o", ms=3, color="tab:blue", label="delivered")
    a2.plot(idx[~ok], times[~ok], "x", ms=5, color="tab:red", label="failed")
    a2.legend(loc="upper left", fontsize=8)
    a2.set_ylabel("time (s)")
    a2.set_xlabel("delivery")
    a2.grid(alpha=0.3)
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out


def delivery_episode(ctx) -> dict[str, float]:
    """Episode kind ``delivery``: the scenario's world (built-in or generated from the seed)."""
    params = dict(ctx.params)
    quick = bool(ctx.scenario.is_quick)
    n = params.pop("n_deliveries")
    nq = params.pop("quick_deliveries")
    scenario = ctx.scenario
    floor_seed = ctx.seed if scenario.generated_world else None
    floor = scenario.world if isinstance(scenario.world, str) else "office_large"
    return run_office_delivery_episode(ctx.seed, quick, ctx.out_dir, n_deliveries=nq if quick else n, floor=floor,
                                       floor_seed=floor_seed, params=params, progress=ctx.report)


def plot_delivery(records: list[dict[str, Any]], scenario, plot_dir: Path) -> list[Path]:
    """The per-episode plots are drawn by the episode itself; collect them into the report folder."""
    import shutil

    out = []
    for record in records:
        folder = Path(record["dir"])
        for name in ("delivery_routes.png", "delivery_success_time.png"):
            src = folder / name
            if src.is_file():
                dst = Path(plot_dir) / f"seed{record['seed']}_{name}"
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                out.append(dst)
    return out


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - a script entry for manual runs
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--deliveries", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="runs/office-delivery")
    ap.add_argument("--trace", action="store_true", help="also write trace.npz (every step's truth and navigator state)")
    ap.add_argument("--inspect", type=int, default=None, metavar="N",
                    help="also write inspect_N.npz (delivery N's local view at every step) and stop after it")
    ap.add_argument("--params", default=None, metavar="JSON",
                    help='overrides of DELIVERY_PARAMS, e.g. \'{"tour_order": "cover", "navigator": {"local_map": {"detour_m": 0}}}\'')
    args = ap.parse_args(argv)
    from ratslam.errors import RatsimError

    try:
        params = json.loads(args.params) if args.params else None
        if params is not None and not isinstance(params, dict):
            raise ValueError("not a JSON object")
    except ValueError as e:
        print(f"error: --params: {e}", file=sys.stderr)
        return 1
    try:
        metrics = run_office_delivery_episode(args.seed, args.quick, args.out, args.deliveries, params=params,
                                              progress=lambda i, n: print(f"delivery {i}/{n}", flush=True),
                                              trace=args.trace, inspect=args.inspect)
    except RatsimError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for k, v in metrics.items():
        print(f"{k}: {v:.4g}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
