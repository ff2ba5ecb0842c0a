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
from typing import Any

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
              frames: list | None = None, episodes: list | None = None, steps: list | None = None) -> dict[str, float]:
    """Teach, tour, then ``instructions`` fetch episodes; the scored metrics. Diagnostics: a list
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
        if steps is not None:
            from benchmarks.diagnostics.fetch_frames import step_truth

            agent.on_step = lambda: steps.append(step_truth(task, agent, current[0]))
        obs, info = env.reset(seed=int(seed), options={"tour": True, "start": p["start"]})
        agent.tour(env, obs, info)
        tour = env.truth
        rows = []
        for i in range(int(p["instructions"])):
            current[0] = i
            obs, _ = env.reset(options={"continue": True})
            declared = len(agent.log.declarations)
            agent.fetch(env, obs)
            truth = env.truth
            m = dict(truth.get("metrics") or task.get_metrics())
            m.update({"outcome": truth["outcome"], "object": truth["object"], "changed": truth["changed"]})
            rows.append(m)
            if episodes is not None:
                episodes.append({"instruction": i, "object": truth["object"], "room": task.instruction[1],
                                 "outcome": truth["outcome"], "changed": truth["changed"],
                                 "declared_error_m": m.get("declared_error_m"), "time_s": m.get("time_s"),
                                 "declaration": agent.log.declarations[declared:]})
    finally:
        env.close()
    if frames is not None:
        from benchmarks.diagnostics.fetch_frames import join_search_log

        frames[:] = join_search_log(frames, agent.searcher.log)
    return _scores(rows, tour, agent, teach_s, len(models), time.perf_counter() - t0)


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
    if scenario.generated_world:
        return run_fetch(None, ctx.seed, dict(ctx.params), floor_seed=int(ctx.seed))
    return run_fetch(scenario.world, ctx.seed, dict(ctx.params))
