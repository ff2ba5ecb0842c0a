"""Scenario `office-fetch` (paper 004, experiment 3): "fetch the rice from the kitchen" through
``ratsim/Fetch-v0`` by the baseline agent (:class:`tasks.agents.fetch_agent.FetchAgent`).

Per seed: the objects are taught once in the floor plan as shipped (the teacher shows each:
:func:`benchmarks.kinds.object_search.teach_models`, our teaching by default). The env leaves
them by the seed on the fetch rooms' tops; the guide tours the floor (the agent builds its
navigation graph, names the rooms, keeps scans to relocalise); then ``instructions`` episodes
follow one another (``continue``), each naming an object and the room it was left in. Before
an instruction for an object asked for before, the env moves it within its room or removes it,
by the seed. The agent declares "here" (with the object's position in its own frame) or
"absent"; the env judges from ground truth. The agent sees only the observation and the
guide's words (:class:`tasks.wrappers.AgentInfo`); this scorer reads the whole ``info``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

FETCH_PARAMS: dict[str, Any] = {
    "objects": ["rice", "book", "cup", "zip_disks"],
    "rooms": [],                  # empty: the env's (furnished rooms with a place)
    "instructions": 40,
    "move_probability": 0.15,
    "remove_probability": 0.15,
    "time_limit_s": 1200.0,       # per instruction (simulated)
    "ptz_width": 640,
    "ptz_height": 480,
    "odometry_noise": "default",
    "start": "charger",
    "teaching": "views",
    "teaching_views": 4,
    "agent": {},                  # FetchAgentConfig overrides
    "searcher": {},               # SearcherConfig overrides
}


def run_fetch(floor: str | None, seed: int, params: dict | None = None, floor_seed: int | None = None,
              frames: list | None = None, episodes: list | None = None, steps: list | None = None,
              out_dir: Path | None = None, progress: Callable[[int, int], None] | None = None) -> dict[str, float]:
    """Teach, tour, then ``instructions`` fetch episodes; the scored metrics. With ``out_dir``,
    ``instructions.json`` there holds every instruction's record (:func:`instruction_record`),
    rewritten after each, and ``fetch_map.png`` the agent's graph and its declarations over the
    floor; ``progress(done, total)`` is called after each instruction. Diagnostics: a list
    given as ``frames`` gets a row per grabbed frame, the truth beside the searcher's log
    (:mod:`benchmarks.diagnostics.fetch_frames`; instruction -1 is the tour); ``episodes``, each
    instruction's verdict and the agent's declaration; ``steps``, at every step the true pose
    beside the agent's estimate (:func:`benchmarks.diagnostics.fetch_frames.step_truth`)."""
    import gymnasium as gym

    from benchmarks.harness.errors import ScenarioError
    from benchmarks.kinds.object_search import OBJECT_SEARCH_PARAMS, teach_models
    from sim.config import from_dict
    from tasks.agents.fetch_agent import FetchAgent, FetchAgentConfig
    from tasks.agents.object_searcher import SearcherConfig
    from tasks.fetch import AGENT_INFO_KEYS
    from tasks.registration import register_envs
    from tasks.wrappers import AgentInfo

    p = dict(FETCH_PARAMS)
    p.update(params or {})
    if p["teaching"] not in ("paper", "views"):
        raise ScenarioError("must be 'paper' or 'views'", field="params.teaching", value=p["teaching"])
    t0 = time.perf_counter()
    register_envs()
    kwargs = dict(objects=tuple(p["objects"]), rooms=tuple(p["rooms"]), move_probability=float(p["move_probability"]),
                  remove_probability=float(p["remove_probability"]), time_limit_s=float(p["time_limit_s"]),
                  odometry_noise=p["odometry_noise"],
                  sensors={"ptz": {"width": int(p["ptz_width"]), "height": int(p["ptz_height"])}, "laser": {}})
    if floor_seed is not None:
        kwargs["floor_seed"] = int(floor_seed)
    else:
        kwargs["floor"] = floor
    env = AgentInfo(gym.make("ratsim/Fetch-v0", **kwargs), AGENT_INFO_KEYS)
    try:
        task = env.unwrapped.task
        teach = dict(OBJECT_SEARCH_PARAMS, objects=list(task.object_names), teaching=p["teaching"],
                     teaching_views=int(p["teaching_views"]))
        t_teach = time.perf_counter()
        models = teach_models(task.plan, teach, seed)
        teach_s = time.perf_counter() - t_teach
        searcher = from_dict(SearcherConfig, dict(p.get("searcher") or {}), "params.searcher")
        cfg = from_dict(FetchAgentConfig, {**dict(p.get("agent") or {}), "frame_dt": task.episode_config.frame_dt},
                        "params.agent")
        from dataclasses import replace

        agent = FetchAgent(models, replace(cfg, searcher=searcher))
        current = [-1]
        if frames is not None:
            from benchmarks.diagnostics.fetch_frames import frame_truth

            agent.on_grab = lambda k: frames.append(frame_truth(task, agent, k, current[0]))
        from benchmarks.diagnostics.fetch_frames import step_truth

        fit = RigidFit()   # the agent's estimate against the true track, for the map's overlay (scoring)

        def on_step() -> None:
            x, y = task._frame.pose[:2]
            fit.add(agent.searcher.estimate[:2], (x, y))
            if steps is not None:
                steps.append(step_truth(task, agent, current[0]))

        agent.on_step = on_step
        obs, info = env.reset(seed=int(seed), options={"tour": True, "start": p["start"]})
        origin = tuple(float(v) for v in task.start_pose)   # where the agent's frame has its origin (scoring)
        agent.tour(env, obs, info)
        tour = env.truth
        rows, records = [], []
        world = {"floor": task.plan.name, "floor_seed": floor_seed, "seed": int(seed),
                 "agent_origin": [round(v, 4) for v in origin], "tour": tour_record(tour, agent.searcher.graph)}
        n_instructions = int(p["instructions"])
        for i in range(n_instructions):
            current[0] = i
            obs, _ = env.reset(options={"continue": True})
            declared = len(agent.log.declarations)
            agent.fetch(env, obs)
            truth = env.truth
            m = dict(truth.get("metrics") or task.get_metrics())
            m.update({"outcome": truth["outcome"], "object": truth["object"], "changed": truth["changed"]})
            rows.append(m)
            made = agent.log.declarations[declared:]
            records.append(instruction_record(i, task, truth, m, made))
            if episodes is not None:
                episodes.append({**records[-1], "declaration": made})
            if out_dir is not None:
                _write_instructions(out_dir, world, records, i + 1 == n_instructions)
            if progress is not None:
                progress(i + 1, n_instructions)
        if out_dir is not None:
            if not records:
                _write_instructions(out_dir, world, records, True)
            plot_fetch_map(task.plan, agent.searcher.graph, fit, records, Path(out_dir) / "fetch_map.png")
    finally:
        env.close()
    if frames is not None:
        from benchmarks.diagnostics.fetch_frames import join_search_log

        frames[:] = join_search_log(frames, agent.searcher.log)
    return _scores(rows, tour, agent, teach_s, len(models), time.perf_counter() - t0)


def instruction_record(i: int, task, truth: dict, metrics: dict, declarations: list) -> dict[str, Any]:
    """One instruction as ``instructions.json`` keeps it: what was asked, what the env did to the
    object before it, the verdict, the declaration (world frame, judged by the env) beside the
    object's true place, the robot's true place and room at the end, time and path."""
    def xy(v):
        return None if v is None else [round(float(c), 4) for c in np.asarray(v, float)[:2]]

    last = declarations[-1] if declarations else None
    return {
        "instruction": int(i), "object": truth["object"], "room": task.instruction[1], "changed": truth["changed"],
        "outcome": truth["outcome"], "success": bool(truth["success"]),
        "declared": last[2] if last else "", "how": last[4] if last else "",
        "declared_xy": xy(truth.get("declared_xy")), "object_xy": xy(truth["object_xy"]) if truth["object_present"] else None,
        "object_room": truth["object_room"], "declared_error_m": _finite_or_none(metrics.get("declared_error_m")),
        "robot_xy": xy(truth["pose"]), "robot_room": truth["robot_room"],
        "time_s": round(float(metrics["time_s"]), 2), "path_length_m": round(float(metrics["path_length_m"]), 3),
        "shortest_path_m": round(float(metrics["shortest_path_m"]), 3), "spl": round(float(metrics["spl"]), 4),
        "collisions": int(metrics.get("collisions", 0)),
    }


def _finite_or_none(v) -> float | None:
    return None if v is None or not math.isfinite(float(v)) else round(float(v), 4)


def tour_record(tour: dict, graph) -> dict[str, Any]:
    """The tour as ``instructions.json`` keeps it: its time and the graph it left (nodes, doors,
    nodes per room name)."""
    from collections import Counter

    names = graph.room_names()
    counts = Counter(names[int(r)] for r in graph.rooms() if int(r) in names)
    return {"elapsed_s": round(float(tour.get("elapsed_s", 0.0)), 1), "graph_nodes": int(graph.n_nodes),
            "graph_doors": int(graph.is_door.sum()), "graph_room_nodes": dict(sorted(counts.items()))}


def _write_instructions(out_dir, world: dict, records: list[dict], complete: bool) -> None:
    """``instructions.json``, written whole each time (atomic): a killed run keeps the instructions done."""
    from benchmarks.harness.fileio import write_json_atomic

    write_json_atomic(Path(out_dir) / "instructions.json", {"complete": bool(complete), **world, "instructions": records})


class RigidFit:
    """The rigid transform that best carries one 2-D track onto another
    (:func:`ratslam.evaluation.umeyama` without scale), from every ``every``-th pair of points
    added (a fetch run has a step every 0.1 s for hours)."""

    def __init__(self, every: int = 10) -> None:
        self.every = int(every)
        self._seen = 0
        self._a: list[np.ndarray] = []
        self._b: list[np.ndarray] = []

    def add(self, a, b) -> None:
        if self._seen % self.every == 0:
            self._a.append(np.asarray(a, float)[:2].copy())
            self._b.append(np.asarray(b, float)[:2].copy())
        self._seen += 1

    def transform(self, xy) -> np.ndarray:
        """Points of the first track's frame carried onto the second's ((N, 2))."""
        from ratslam.evaluation import umeyama

        xy = np.asarray(xy, float).reshape(-1, 2)
        if len(self._a) < 2:
            return xy.copy()
        _, rot, trans = umeyama(np.array(self._a), np.array(self._b), with_scale=False)
        return xy @ rot.T + trans


def plot_fetch_map(plan, graph, fit: RigidFit, records: list[dict], path: Path) -> Path:
    """The agent's navigation graph laid over the floor by the rigid fit of its estimate to the
    true track (so a node stands about where the robot truly was; what the fit cannot take out
    is the map's bending) coloured by the room the guide's names give each node, its doors, and
    per instruction the declared position (x, green right / red wrong: the env's judgement, in
    the world frame) joined to the object's true place (o)."""
    from benchmarks.harness.fileio import save_figure_atomic
    from benchmarks.harness.plotting import pyplot
    from sim.floorplot import plot_floorplan

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(11, 7))
    plot_floorplan(plan, ax, routes=False, show_places=False)
    xy = fit.transform(graph.positions) if graph.n_nodes else np.zeros((0, 2))
    rooms, names = graph.rooms(), graph.room_names()
    for a, b in graph.edges:
        ax.plot(xy[[a, b], 0], xy[[a, b], 1], "-", color="0.6", lw=0.7, zorder=2)
    named = sorted(set(names.values()))
    cmap = plt.get_cmap("tab10")
    label = np.array([names.get(int(r), "") if r >= 0 else "" for r in rooms]) if len(rooms) else np.zeros(0, str)
    unnamed = (label == "") & ~graph.is_door
    ax.plot(xy[unnamed, 0], xy[unnamed, 1], ".", color="0.4", ms=6, zorder=3, label="nodes, room not named")
    for k, name in enumerate(named):
        sel = label == name
        ax.plot(xy[sel, 0], xy[sel, 1], "o", color=cmap(k % 10), ms=5, zorder=3, label=f"nodes named {name}")
    if graph.is_door.any():
        ax.plot(xy[graph.is_door, 0], xy[graph.is_door, 1], "*", color="orange", mec="k", ms=14, zorder=4, label="doors found")
    for r in records:
        if r["object_xy"] is not None:
            ax.plot(*r["object_xy"], "o", mfc="none", color="k", ms=9, zorder=5)
        if r["declared_xy"] is not None:
            colour = "tab:green" if r["success"] else "tab:red"
            ax.plot(*r["declared_xy"], "x", color=colour, ms=9, mew=2, zorder=6)
            if r["object_xy"] is not None:
                ax.plot([r["declared_xy"][0], r["object_xy"][0]], [r["declared_xy"][1], r["object_xy"][1]], "-",
                        color=colour, lw=1, zorder=5)
            ax.annotate(f"{r['instruction']} {r['object']}", r["declared_xy"], fontsize=6, xytext=(3, 3), textcoords="offset points")
    ok = sum(r["success"] for r in records)
    ax.set_title(f"fetch: the agent's graph and its declarations (x) against the objects (o); {ok} / {len(records)} right")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper right")
    return save_figure_atomic(fig, path)


def _scores(rows: list[dict], tour: dict, agent, teach_s: float, taught: int, runtime_s: float) -> dict[str, float]:
    def mean(key, sel=None):
        vals = [r[key] for r in rows if sel is None or sel(r)]
        return float(np.mean(vals)) if vals else float("nan")

    # rates over no episodes and errors of no declaration are NaN: undeclared extras the harness drops
    errors = [r["declared_error_m"] for r in rows if math.isfinite(r["declared_error_m"])]
    m: dict[str, float] = {
        "success_rate": mean("success"),
        "instructions": float(len(rows)),
        "time_min": mean("time_s") / 60,
        "path_length_m": mean("path_length_m"),
        "spl": mean("spl"),
        "false_declarations": float(sum(r["false_declarations"] for r in rows)),
        "timed_out": float(sum(r["timed_out"] for r in rows)),
        "absent_episodes": float(sum(r["absent_episode"] for r in rows)),
        "absent_correct": float(sum(r["success"] for r in rows if r["absent_episode"] == 1)),
        "absent_success_rate": mean("success", lambda r: r["absent_episode"] == 1),
        "moved_episodes": float(sum(r["moved"] for r in rows)),
        "moved_correct": float(sum(r["success"] for r in rows if r["moved"] == 1)),
        "moved_success_rate": mean("success", lambda r: r["moved"] == 1),
        "declared_here": float(len(errors)),
        "declared_error_m": float(np.median(errors)) if errors else float("nan"),
        "declared_error_m_max": float(np.max(errors)) if errors else float("nan"),
        "tour_min": float(tour.get("elapsed_s", 0.0)) / 60,
        "relocalisations": float(agent.log.relocalisations),
        "relocalisation_jumps": float(agent.log.jumps),
        **{f"fixes_rejected_{k}": float(v) for k, v in agent.log.fixes_rejected.items()},
        "blocked_drives": float(agent.log.blocked),
        "searches_skipped": float(agent.log.searches_skipped),
        "approaches": float(len(agent.log.approaches)),
        "approaches_verified": float(sum(a[3] for a in agent.log.approaches)),
        "objects_taught": float(taught),
        "teach_runtime_s": teach_s,
        "runtime_s": runtime_s,
    }
    for outcome in ("wrong_position", "not_in_view", "wrong_room", "object_absent", "object_present"):
        m[f"outcome_{outcome}"] = float(sum(r["outcome"] == outcome for r in rows))
    return m


def fetch_episode(ctx) -> dict[str, float]:
    """Episode-kind adapter: ``ctx.scenario.world`` (or a floor generated from ``ctx.seed``), ``ctx.seed``, ``ctx.params``."""
    scenario = ctx.scenario
    out = dict(out_dir=ctx.out_dir, progress=ctx.report)
    if scenario.generated_world:
        return run_fetch(None, ctx.seed, dict(ctx.params), floor_seed=int(ctx.seed), **out)
    return run_fetch(scenario.world, ctx.seed, dict(ctx.params), **out)


def plot_fetch(records: list[dict[str, Any]], scenario, plot_dir: Path) -> list[Path]:
    """The first seed's map of the graph and the declarations."""
    from benchmarks.kinds.episodes import copy_episode_plots

    return copy_episode_plots(records, plot_dir, ("fetch_map.png",))
