"""The RatChat paper's experiment (scenario ``office-rooms``): learn room names, recognise them.

One episode drives ``ratsim/RoomLabeling-v0`` with the RatChat agent (RatSLAM + concept
learner) on ``office_small``: section 1 (learning phase, recognition phase), then
section 2. The network is trained on learning phase 1 and tested on recognition phase 1,
then trained on learning phases 1 and 2 and tested on recognition phase 2. Learning
accuracy is the trained network's labelling of the learning phase it was trained on
(the paper's Fig. 8 a, c). The plain baseline (label of the nearest labelled experience)
is scored on the same steps. Paper: 98.26 / 90.45 / 98.43 / 89.84 % correct.

Two readings are reported. The unprefixed metrics follow the paper's protocol: it trained
and tested offline on the finished experience map (section 5.3). The ``online_`` metrics
are what the agent answered while playing the env, with the map as it stood at each
step and trained when each recognition phase began (the env's rewards score these).

The agent's concept learner is the ``robot`` preset (zones centred on the robot's map
position and measured along the map's links, an unrecognised revisit takes its nearest
taught place's zone, and a step the 2/3 rule would leave uncertain is answered with its
most active output;
:mod:`ratslam.concepts`); the paper's straight-line zones (preset ``paper``) are trained
and tested on the same finished map and reported as ``paper_*``. RatSLAM runs the
``indoor`` preset with ``SLAM_OVERRIDES`` (see ``docs/room-labelling.md``).

``python -m benchmarks.kinds.room_labeling --seeds 5 [--quick] [--random] --out DIR`` prints the
table; :func:`run_office_rooms_episode` is what the harness calls.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.fileio import save_figure_atomic, write_text_atomic

PAPER = {"learning_accuracy_1": 0.9826, "recognition_accuracy_1": 0.9045,
         "learning_accuracy_2": 0.9843, "recognition_accuracy_2": 0.8984}
THRESHOLDS = {"learning_accuracy_1": 0.98, "recognition_accuracy_1": 0.90,
              "learning_accuracy_2": 0.98, "recognition_accuracy_2": 0.90}
PHASE_NAMES = ("learning_1", "recognition_1", "learning_2", "recognition_2")
CONCEPT_PRESET = "robot"          # the agent's concept learner (ours); "paper" is reported beside it
#: RatSLAM overrides for this scenario: none, the indoor preset as the delivery robot runs it.
#: (It was view injection 0.15, for the `links` concept preset, whose answers needed revisits
#: re-entered; at full seeds 0, 4, 7 and 9 it let a room's repeating furniture pull the pose
#: cells onto places 2.4-10 m away, and the false closures folded the map: docs/room-labelling.md.)
SLAM_OVERRIDES: dict[str, Any] = {}
FALSE_LINK_M = 2.0   # a map link joining places further apart than this on the floor is false


def scenario_agent_config(concept_preset: str = CONCEPT_PRESET):
    """The scenario's RatChat agent: the indoor RatSLAM preset with SLAM_OVERRIDES, and a concept preset."""
    from ratslam.concepts import concept_preset as preset
    from tasks.agents.ratchat_agent import RatChatAgentConfig

    return RatChatAgentConfig(slam_overrides=dict(SLAM_OVERRIDES) or None, concepts=preset(concept_preset))


def env_options(quick: bool) -> dict[str, Any]:
    """RoomLabeling settings of the full and the quick (CI) variant."""
    if quick:
        return {"route": {"points_per_room": 1}, "speed_mps": 0.5, "frame_dt": 0.25}
    return {}


def play_episode(env_kwargs: dict[str, Any], seed: int, agent_config=None) -> dict[str, Any]:
    """Run the RatChat agent through one RoomLabeling episode; return the step records."""
    import gymnasium as gym

    from tasks.agents.ratchat_agent import RatChatAgent
    from tasks.registration import register_envs

    register_envs()
    env = gym.make("ratsim/RoomLabeling-v0", **env_kwargs)
    try:
        t0 = time.perf_counter()
        obs, info = env.reset(seed=seed)
        concepts = tuple(info["concepts"])
        agent = RatChatAgent(concepts, agent_config or scenario_agent_config())
        infos, rewards = [info], []
        final_info = info
        while True:
            action = agent.act(obs)
            obs, reward, terminated, truncated, final_info = env.step(action)
            rewards.append(reward)
            if terminated or truncated:
                break
            infos.append(final_info)
        wall = time.perf_counter() - t0
        task = env.unwrapped.task
        return {"concepts": concepts, "infos": infos, "rewards": rewards, "agent": agent,
                "env_metrics": final_info.get("metrics", {}), "truncated": bool(truncated),
                "wall_s": wall, "plan": task.plan, "route": task.route}
    finally:
        env.close()


def paper_protocol(record: dict[str, Any], concept_config=None) -> dict[str, Any]:
    """The paper's offline protocol on the finished map (its section 5.3).

    The paper trained and tested after the whole run, on the final experience map: a
    fresh learner (same config and seed as the agent's) is trained on learning phase 1
    and tested on recognition phase 1, then trained on learning phases 1 and 2 and tested
    on recognition phase 2; the nearest-label baseline gets the same labels. Returns, per
    phase, the labels of the network and of the baseline for that phase's steps.
    ``concept_config``: the learner's config (default: the agent's own).
    """
    from ratslam.concepts import ConceptLearner, NearestLabelBaseline

    agent = record["agent"]
    positions, links = agent.positions(), agent.links()
    phases = np.asarray(agent.phases)
    ids = np.asarray(agent.experiences, dtype=np.int64)
    offsets = np.asarray(agent.offsets, float).reshape(-1, 2)
    teacher = np.asarray(agent.teacher_labels, dtype=object)
    config = agent.config.concepts if concept_config is None else concept_config
    learner = ConceptLearner(config, concepts=agent.concepts, seed=agent.config.seed)
    baseline = NearestLabelBaseline()
    out: dict[str, Any] = {"network": {}, "baseline": {}, "boundary": {}, "reports": []}
    for learn_phase, test_phase in ((0, 1), (2, 3)):
        taught = np.flatnonzero((phases == learn_phase) & (teacher != None))  # noqa: E711
        learner.add_examples(ids[taught], list(teacher[taught]), offsets=offsets[taught])
        baseline.add_examples(ids[taught], list(teacher[taught]))
        out["reports"].append(learner.train(positions, links=links))
        for phase in (learn_phase, test_phase):
            steps = np.flatnonzero(phases == phase)
            recall = learner.recall(positions, ids[steps], links=links, offsets=offsets[steps])
            out["network"][phase] = list(recall.labels)
            out["boundary"][phase] = np.zeros(steps.size, bool) if recall.boundary is None else recall.boundary
            out["baseline"][phase] = list(baseline.predict(positions, ids[steps])) if steps.size else []
    return out


def false_map_links(record: dict[str, Any], max_distance: float = FALSE_LINK_M) -> int:
    """Links of the agent's finished map joining two experiences whose places on the floor (the
    robot's true position at the first step each was active) are more than ``max_distance`` apart.

    Odometric links join places a step apart, so these are false loop closures: each folds the
    map, laying one room's experiences onto another's.
    """
    from ratslam.evaluation import false_loop_closures

    agent = record["agent"]
    ids = np.asarray(agent.experiences, dtype=np.int64)
    links = np.asarray(agent.links(), dtype=np.int64).reshape(-1, 2)
    if ids.size == 0 or links.size == 0:
        return 0
    poses = np.asarray([i["pose"][:2] for i in record["infos"][:ids.size]], float)
    first = np.full(int(max(ids.max(), links.max())) + 1, -1, dtype=np.int64)
    unique, step = np.unique(ids, return_index=True)   # each experience's earliest step
    first[unique] = step
    seen = (first[links[:, 0]] >= 0) & (first[links[:, 1]] >= 0)
    a, b = poses[first[links[seen, 0]]], poses[first[links[seen, 1]]]
    return false_loop_closures(a, b, max_distance)


def score_episode(record: dict[str, Any]) -> tuple[dict[str, float], dict[str, Any]]:
    """Metrics of one played episode and the confusion matrices (per phase, agent and baseline)."""
    from tasks.room_scoring import confusion_matrix, outcome_rates

    agent = record["agent"]
    infos = record["infos"]
    n = len(agent.labels)
    truth = [i["room"] for i in infos[:n]]
    phase = [i["phase"] for i in infos[:n]]
    concepts = record["concepts"]
    from ratslam.concepts import concept_preset

    offline = paper_protocol(record)
    record["offline"] = offline
    paper = paper_protocol(record, concept_preset("paper"))
    metrics: dict[str, float] = {}
    confusions: dict[str, Any] = {"concepts": list(concepts)}
    for k, name in enumerate(PHASE_NAMES):
        steps = [s for s in range(n) if phase[s] == name]
        kind, section = name.split("_")
        gt = [truth[s] for s in steps]
        # the paper's protocol: offline, on the finished map
        labels, base = offline["network"][k], offline["baseline"][k]
        ours, theirs = outcome_rates(gt, labels), outcome_rates(gt, base)
        metrics[f"{kind}_accuracy_{section}"] = ours["accuracy"]
        metrics[f"{kind}_uncertain_{section}"] = ours["uncertain_rate"]
        metrics[f"{kind}_wrong_{section}"] = ours["wrong_rate"]
        metrics[f"{kind}_steps_{section}"] = float(ours["steps"])
        scored = np.asarray([t is not None for t in gt], bool)
        metrics[f"{kind}_boundary_{section}"] = float(np.mean(offline["boundary"][k][scored])) if scored.any() else 0.0
        metrics[f"baseline_{kind}_accuracy_{section}"] = theirs["accuracy"]
        metrics[f"baseline_{kind}_wrong_{section}"] = theirs["wrong_rate"]
        theirs_paper = outcome_rates(gt, paper["network"][k])
        metrics[f"paper_{kind}_accuracy_{section}"] = theirs_paper["accuracy"]
        metrics[f"paper_{kind}_uncertain_{section}"] = theirs_paper["uncertain_rate"]
        confusions[name] = confusion_matrix(gt, labels, concepts).tolist()
        confusions[f"baseline_{name}"] = confusion_matrix(gt, base, concepts).tolist()
        # online: what the agent answered in the env, with the map as it was then
        if kind == "learning":
            online = agent.learning_labels.get(k, [None] * len(steps))
            online_base = agent.learning_baseline_labels.get(k, [None] * len(steps))
        else:
            online = [agent.labels[s] for s in steps]
            online_base = [agent.baseline_labels[s] for s in steps]
        live, live_base = outcome_rates(gt, online), outcome_rates(gt, online_base)
        metrics[f"online_{kind}_accuracy_{section}"] = live["accuracy"]
        metrics[f"online_{kind}_uncertain_{section}"] = live["uncertain_rate"]
        metrics[f"online_{kind}_wrong_{section}"] = live["wrong_rate"]
        metrics[f"online_baseline_{kind}_accuracy_{section}"] = live_base["accuracy"]
        confusions[f"online_{name}"] = confusion_matrix(gt, online, concepts).tolist()
    counters = agent.slam.counters()
    metrics["false_loop_closures"] = float(false_map_links(record))
    metrics.update({
        "experiences": float(counters["experiences"]),
        "templates": float(counters["templates"]),
        "loop_closures": float(counters["loop_closures"]),
        "steps": float(n),
        "route_length_m": float(record["route"].length),
        "collisions": float(record["env_metrics"].get("collisions", np.nan)),
        "episode_wall_s": float(record["wall_s"]),
    })
    env_m = record["env_metrics"]
    for section in ("1", "2"):      # the env scores the same recognition answers itself
        metrics[f"env_recognition_accuracy_{section}"] = float(env_m.get(f"recognition_accuracy_{section}",
                                                                       np.nan))
    return metrics, confusions


# --------------------------------------------------------------------------------- plots

def map_to_world(record: dict[str, Any]) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity transform from the experience map to the floor (active experience <-> pose)."""
    from benchmarks.harness.trajectory import similarity_align

    agent = record["agent"]
    n = len(agent.experiences)
    positions = agent.positions()
    source = positions[np.asarray(agent.experiences)]
    target = np.asarray([i["pose"][:2] for i in record["infos"][:n]], float)
    return similarity_align(source, target)


def plot_fig8(record: dict[str, Any], path: Path, title: str) -> Path:
    """Four panels like the paper's Fig. 8: the experience map (aligned to the floor),
    each step's experience coloured by the label given there, uncertain places as black
    crosses, room boundaries from the floor plan's polygons."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from benchmarks.harness.trajectory import apply
    from sim.floorplot import plot_floorplan
    from tasks.room_labeling import label_colours

    agent = record["agent"]
    concepts = record["concepts"]
    scale, rot, trans = map_to_world(record)
    world = apply(scale, rot, trans, agent.positions())
    phase = [i["phase"] for i in record["infos"][:len(agent.labels)]]
    colours = [tuple(c / 255 for c in rgb) for rgb in label_colours(len(concepts))]
    plan = record["plan"]
    xmin, ymin, xmax, ymax = plan.bounds
    panel_height = 10.0 * (ymax - ymin + 2.0) / (xmax - xmin + 2.0) + 0.7
    fig, axes = plt.subplots(4, 1, figsize=(10.5, 4 * panel_height + 0.8))
    for k, (ax, name) in enumerate(zip(axes, PHASE_NAMES)):
        plot_floorplan(plan, ax, routes=False, show_places=False, show_furniture=False)
        steps = [s for s in range(len(phase)) if phase[s] == name]
        ids = np.asarray([agent.experiences[s] for s in steps], dtype=np.int64)
        labels = record["offline"]["network"][k]
        if len(ids) and len(labels) == len(ids):
            idx = np.asarray([len(concepts) if lab is None else concepts.index(lab) for lab in labels])
            pts = world[ids]
            sure = idx < len(concepts)
            ax.scatter(pts[sure, 0], pts[sure, 1], s=7, c=[colours[i] for i in idx[sure]], zorder=6)
            ax.scatter(pts[~sure, 0], pts[~sure, 1], s=18, c="k", marker="x", zorder=7,
                       label="uncertain")
        ax.set_title(f"{title}: {name.replace('_', ' phase ')}", fontsize=9)
    handles = [plt.Line2D([], [], ls="", marker="o", color=colours[i], label=c) for i, c in enumerate(concepts)]
    handles.append(plt.Line2D([], [], ls="", marker="x", color="k", label="uncertain"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    save_figure_atomic(fig, path)
    plt.close(fig)
    return path


def plot_confusion(confusions: dict[str, Any], path: Path, title: str) -> Path:
    """Confusion matrices of the four phases (rows: ground truth; columns: label given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    concepts = confusions["concepts"]
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.8))
    for ax, name in zip(axes, PHASE_NAMES):
        m = np.asarray(confusions[name], float)
        rows = m.sum(axis=1, keepdims=True)
        frac = np.divide(m, rows, out=np.zeros_like(m), where=rows > 0)
        ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                if m[i, j]:
                    ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", fontsize=7,
                            color="white" if frac[i, j] > 0.6 else "black")
        ax.set_xticks(range(len(concepts) + 1), list(concepts) + ["uncertain"], rotation=60, fontsize=7)
        ax.set_yticks(range(len(concepts)), concepts, fontsize=7)
        ax.set_title(name.replace("_", " "), fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- episodes

def run_episode(seed: int, quick: bool, out_dir: str | os.PathLike | None, *,
                floor_seed: int | None = None, plots: bool = True) -> dict[str, float]:
    """One protocol episode; metrics as floats. Writes confusion.json and plots to out_dir."""
    kwargs = env_options(quick)
    if floor_seed is not None:
        kwargs["floor_seed"] = int(floor_seed)
    record = play_episode(kwargs, seed)
    metrics, confusions = score_episode(record)
    reports = record["offline"]["reports"]
    metrics["final_training_error"] = float(reports[-1].final_error) if reports else float("nan")
    if out_dir is not None:
        out = Path(out_dir)
        name = record["plan"].name
        record_json = {"seed": seed, "quick": quick, "floor": name, "metrics": metrics, "confusion": confusions}
        write_text_atomic(out / "room_labeling.json", json.dumps(record_json, indent=1))
        if plots:
            plot_fig8(record, out / "room_labels_map.png", f"{name} seed {seed}")
            plot_confusion(confusions, out / "room_labels_confusion.png", f"{name} seed {seed}")
    return metrics


def run_office_rooms_episode(seed: int, quick: bool, out_dir: str | os.PathLike | None) -> dict[str, float]:
    """Scenario ``office-rooms``: the protocol on ``office_small`` with the route drawn by ``seed``."""
    return run_episode(seed, quick, out_dir)


def run_office_rooms_random_episode(seed: int, quick: bool, out_dir: str | os.PathLike | None) -> dict[str, float]:
    """Scenario ``office-rooms-random``: the same protocol on a floor generated from ``seed``."""
    return run_episode(seed, quick, out_dir, floor_seed=seed)


# ---------------------------------------------------------------------------------- CLI

def summarise(per_seed: list[dict[str, float]]) -> str:
    """A Markdown table: min, mean and max over seeds of ours, the paper's preset and the baseline."""
    lines = ["| metric | ours min | ours mean | ours max | paper's method min | baseline min | paper | threshold |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for k in THRESHOLDS:
        v = np.array([m[k] for m in per_seed])
        p = np.array([m[f"paper_{k}"] for m in per_seed])
        b = np.array([m[f"baseline_{k}"] for m in per_seed])
        lines.append(f"| {k} | {v.min():.4f} | {v.mean():.4f} | {v.max():.4f} | {p.min():.4f} | {b.min():.4f} | "
                     f"{PAPER[k]:.4f} | >= {THRESHOLDS[k]:.2f} |")
    for k in ("learning_uncertain_1", "learning_wrong_1", "recognition_uncertain_1", "recognition_wrong_1",
              "learning_uncertain_2", "learning_wrong_2", "recognition_uncertain_2", "recognition_wrong_2",
              "learning_boundary_1", "recognition_boundary_1", "learning_boundary_2", "recognition_boundary_2",
              "online_learning_accuracy_1", "online_recognition_accuracy_1", "online_learning_accuracy_2",
              "online_recognition_accuracy_2", "online_recognition_uncertain_1", "online_recognition_uncertain_2",
              "online_baseline_recognition_accuracy_1", "online_baseline_recognition_accuracy_2",
              "experiences", "loop_closures", "steps", "episode_wall_s"):
        v = np.array([m[k] for m in per_seed])
        lines.append(f"| {k} | {v.min():.4g} | {v.mean():.4g} | {v.max():.4g} | | | | |")
    return "\n".join(lines)


def shortfalls(metrics: dict[str, float]) -> list[str]:
    """What one seed misses: a threshold, or ours below the nearest-label baseline."""
    out = [f"{k} {metrics[k]:.4f} < {t:.2f}" for k, t in THRESHOLDS.items() if not metrics[k] >= t]
    out += [f"{k} {metrics[k]:.4f} < baseline {metrics['baseline_' + k]:.4f}" for k in THRESHOLDS
            if not metrics[k] >= metrics[f"baseline_{k}"]]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.kinds.room_labeling", description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds (0..N-1)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="the CI variant (shorter route)")
    parser.add_argument("--random", action="store_true", help="generated floors (office-rooms-random)")
    parser.add_argument("--out", default=None, help="folder for per-seed results and plots")
    args = parser.parse_args(argv)
    per_seed = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        out = None if args.out is None else Path(args.out) / f"seed_{seed}"
        run = run_office_rooms_random_episode if args.random else run_office_rooms_episode
        metrics = run(seed, args.quick, out)
        per_seed.append(metrics)
        missed = shortfalls(metrics)
        print(f"seed {seed}: ours " + " ".join(f"{metrics[k]:.4f}" for k in THRESHOLDS)
              + " | paper's method " + " ".join(f"{metrics['paper_' + k]:.4f}" for k in THRESHOLDS)
              + " | baseline " + " ".join(f"{metrics['baseline_' + k]:.4f}" for k in THRESHOLDS)
              + f" | steps={metrics['steps']:.0f}, wall={metrics['episode_wall_s']:.0f}s"
              + (" | MISSED: " + "; ".join(missed) if missed else ""), flush=True)
    print(summarise(per_seed))
    every_ok = all(not shortfalls(m) for m in per_seed)
    print("thresholds and the baseline on every seed:", "pass" if every_ok else "FAIL")
    return 0 if every_ok else 1


if __name__ == "__main__":
    sys.exit(main())
