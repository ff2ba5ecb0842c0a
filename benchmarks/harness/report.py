"""``report.md`` and PNG plots for a finished run (matplotlib, headless Agg backend).

Generic plots come from the standard episode artifacts:

* ``floorplan.json`` + ``groundtruth.tum`` (+ ``experience_map.json``, ``trajectory.tum``,
  ``odometry.tum``): the experience map (or the estimated path) over the ground-truth floor
  plan, aligned to ground truth by a similarity transform;
* ``groundtruth.tum`` + ``trajectory.tum`` / ``odometry.tum``: position error over time.

Per-task plots are delegated to the episode kind's ``plot`` function.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.fileio import episode_dir, save_figure_atomic, write_text_atomic
from benchmarks.harness.plotting import pyplot
from benchmarks.harness.scenario import Scenario
from benchmarks.harness.trajectory import Trajectory, aligned_errors, apply, associate, read_tum, similarity_align

MAX_MAP_PLOTS = 2  # experience-map figures per run (the first seeds)
MAX_ERROR_LINES = 8



def write_report(results: dict[str, Any], out_dir: str | Path, scenario: Scenario) -> tuple[Path, list[Path]]:
    """Draw the plots into ``out_dir/plots`` and write ``out_dir/report.md``; return their paths."""
    out_dir = Path(out_dir)
    plot_dir = out_dir / "plots"
    plots = make_plots(results, out_dir, scenario, plot_dir)
    text = render_markdown(results, scenario, [p.relative_to(out_dir) for p in plots])
    return write_text_atomic(out_dir / "report.md", text), plots


# -- plots --------------------------------------------------------------------------

def make_plots(results: dict[str, Any], out_dir: Path, scenario: Scenario, plot_dir: Path) -> list[Path]:
    plots: list[Path] = []
    seeds = results["seeds"]
    for seed in seeds[:MAX_MAP_PLOTS]:
        label = f"{scenario.name}{' (quick)' if scenario.is_quick else ''} seed {seed}"
        path = plot_map(episode_dir(out_dir, seed), plot_dir / f"map_seed-{seed:04d}.png", label)
        if path is not None:
            plots.append(path)
    path = plot_trajectory_error([episode_dir(out_dir, s) for s in seeds[:MAX_ERROR_LINES]], seeds[:MAX_ERROR_LINES],
                                 plot_dir / "trajectory_error.png", scenario.name)
    if path is not None:
        plots.append(path)
    from benchmarks.harness import registry

    kind = registry.kind(scenario.kind)
    if kind.plot is not None:
        records = [dict(e, dir=episode_dir(out_dir, e["seed"])) for e in results["episodes"]]
        plots.extend(kind.plot(records, scenario, plot_dir))
    return plots


def _optional_tum(folder: Path, name: str) -> Trajectory | None:
    path = folder / name
    return read_tum(path) if path.is_file() else None


def plot_map(folder: Path, path: Path, title: str) -> Path | None:
    """Experience map (or estimated path) over the floor plan, aligned to ground truth."""
    truth = _optional_tum(folder, "groundtruth.tum")
    if truth is None or len(truth.t) == 0:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 6))
    floor = folder / "floorplan.json"
    if floor.is_file():
        from sim.floorplan import load_floorplan
        from sim.floorplot import plot_floorplan

        plan = load_floorplan(floor, validate=False)
        plot_floorplan(plan, ax, routes=False, show_furniture=True)
        title = f"{title} on {plan.name}"
    ax.plot(truth.xy[:, 0], truth.xy[:, 1], color="black", lw=1.2, alpha=0.6, zorder=6, label="ground truth")
    estimate = _optional_tum(folder, "trajectory.tum")
    odometry = _optional_tum(folder, "odometry.tum")
    extent = [truth.xy]
    if odometry is not None and len(odometry.t):
        _, xy = _aligned(truth, odometry)
        extent.append(xy)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:orange", lw=0.9, ls="--", zorder=7, label="dead reckoning (aligned)")
    emap = folder / "experience_map.json"
    if estimate is not None and len(estimate.t):
        transform, xy = _aligned(truth, estimate)
        if emap.is_file():
            nodes, links = read_experience_map(emap)
            if len(nodes):
                placed = apply(*transform, nodes)
                extent.append(placed)
                if len(links):
                    segs = placed[links]
                    from matplotlib.collections import LineCollection

                    ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=0.6, alpha=0.7, zorder=8))
                ax.scatter(placed[:, 0], placed[:, 1], s=6, color="tab:blue", zorder=9, label=f"experience map ({len(nodes)} experiences)")
        else:
            extent.append(xy)
            ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.0, zorder=8, label="estimate (aligned)")
    points = np.concatenate(extent)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()  # the floor plan's, when drawn
    if not floor.is_file():
        x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    ax.set_xlim(min(x0, points[:, 0].min() - 0.5), max(x1, points[:, 0].max() + 0.5))
    ax.set_ylim(min(y0, points[:, 1].min() - 0.5), max(y1, points[:, 1].max() + 0.5))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    save_figure_atomic(fig, path)
    plt.close(fig)
    return path


def _aligned(truth: Trajectory, estimate: Trajectory) -> tuple[tuple, np.ndarray]:
    i_ref, i_est = associate(truth, estimate)
    transform = similarity_align(estimate.xy[i_est], truth.xy[i_ref])
    return transform, apply(*transform, estimate.xy)


def read_experience_map(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Node positions (N, 2) and link index pairs (M, 2) from an ``experience_map.json``."""
    data = json.loads(path.read_text(encoding="utf-8"))
    nodes = data.get("experiences", data.get("nodes", []))
    ids = {node.get("id", i): i for i, node in enumerate(nodes)}
    xy = np.array([[node["x"], node["y"]] for node in nodes], dtype=float).reshape(-1, 2)
    pairs = []
    for link in data.get("links", []):
        a = link.get("from", link.get("source"))
        b = link.get("to", link.get("target"))
        if a in ids and b in ids:
            pairs.append((ids[a], ids[b]))
    return xy, np.array(pairs, dtype=int).reshape(-1, 2)


def plot_trajectory_error(folders: list[Path], seeds: list[int], path: Path, title: str) -> Path | None:
    """Position error over time of the map (solid) and dead reckoning (dashed), after alignment."""
    series = []
    for folder, seed in zip(folders, seeds):
        truth = _optional_tum(folder, "groundtruth.tum")
        if truth is None:
            continue
        for name, style in (("trajectory.tum", "-"), ("odometry.tum", "--")):
            estimate = _optional_tum(folder, name)
            if estimate is not None and len(estimate.t) > 1:
                t, err = aligned_errors(truth, estimate)
                series.append((seed, name, style, t, err))
    if not series:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    colours = {seed: f"C{i % 10}" for i, seed in enumerate(seeds)}
    for seed, name, style, t, err in series:
        label = f"seed {seed} {'map' if name == 'trajectory.tum' else 'odometry'} (RMSE {math.sqrt(float(np.mean(err ** 2))):.2f} m)"
        ax.plot(t, err, ls=style, color=colours[seed], lw=1.0, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (m)")
    ax.set_title(f"{title}: trajectory error after similarity alignment")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    save_figure_atomic(fig, path)
    plt.close(fig)
    return path


# -- markdown -----------------------------------------------------------------------

def _fmt(x: Any) -> str:
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return f"{x:.4g}" if math.isfinite(x) else str(x)
    return str(x)


def _table(header: list[str], rows: list[list[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return lines + [""]


def per_seed_verdicts(results: dict[str, Any]) -> dict[int, dict[str, dict[str, Any]]]:
    """seed -> threshold label -> {value, bound, passed}, for the thresholds that hold on every seed."""
    return {e["seed"]: {v["label"]: v for v in e.get("thresholds", [])} for e in results["episodes"]}


def threshold_lines(results: dict[str, Any]) -> list[str]:
    """One plain line per threshold with its verdict on each seed (or on the mean of seeds).

    ``FAIL spl >= 0.7: seed 0 PASS 0.91, seed 1 FAIL 0.65``: it fails as a whole when any seed
    fails; a ``mean`` threshold reads ``PASS mean spl >= 0.7 (mean of seeds 0, 1): 0.78 vs 0.7``.
    """
    grid = per_seed_verdicts(results)
    lines = []
    for t in results["aggregate"]["thresholds"]:
        head = f"{'PASS' if t['passed'] else 'FAIL'} {t['label']}"
        if t.get("over") == "mean":
            seeds = ", ".join(map(str, results["seeds"]))
            lines.append(f"{head} (mean of seeds {seeds}): {_fmt(t['value'])} vs {_fmt(t['bound'])}")
            continue
        cells = []
        for seed in results["seeds"]:
            v = grid.get(seed, {}).get(t["label"])
            cells.append(f"seed {seed} " + _verdict_cell(v, "ref" in t, bold=False))
        lines.append(f"{head}: {', '.join(cells)}")
    return lines


def _verdict_cell(v: dict[str, Any] | None, relative: bool, bold: bool = True) -> str:
    """``PASS 0.42`` (``vs`` the seed's own bound when it is relative to another metric); ``?`` if unknown."""
    if v is None:
        return "?"
    word = "PASS" if v["passed"] else ("**FAIL**" if bold else "FAIL")
    return f"{word} {_fmt(v['value'])}" + (f" vs {_fmt(v['bound'])}" if relative else "")


def render_markdown(results: dict[str, Any], scenario: Scenario, plots: list[Path]) -> str:
    """The report text: setup, metrics, thresholds, our figures beside the paper's, episodes, plots."""
    agg = results["aggregate"]
    verdict = "PASS" if agg["passed"] else "FAIL"
    title = f"{scenario.name}{' (quick)' if scenario.is_quick else ''}"
    lines = [f"# {title}: {verdict}", "", scenario.description, ""]
    setup = [["kind", scenario.kind], ["seeds", ", ".join(map(str, results["seeds"]))]]
    for key in ("world", "route", "duration_s", "preset", "odometry_noise", "sensors", "task", "params"):
        value = getattr(scenario, key)
        if value not in (None, {}, ""):
            setup.append([key, f"`{json.dumps(value, sort_keys=True)}`" if isinstance(value, (dict, list)) else value])
    versions = ", ".join(f"{k} {v}" for k, v in results["versions"].items())
    setup.append(["software", versions])
    lines += ["## Setup", ""] + _table(["", ""], setup)

    rows = []
    for name, stats in agg["metrics"].items():
        spec = scenario.metric(name)
        rows.append([f"`{name}`", stats["mean"], stats["std"], stats["min"], stats["max"], spec.unit, spec.better])
    lines += ["## Metrics (over episodes)", ""] + _table(["metric", "mean", "std", "min", "max", "unit", "better"], rows)

    if agg["thresholds"]:
        rows = []
        for t in agg["thresholds"]:
            failed = ", ".join(map(str, t.get("failed_seeds", []))) or "-"
            worst = f"{_fmt(t['value'])} vs {_fmt(t['bound'])}"
            if "worst_seed" in t:
                worst += f" (seed {t['worst_seed']})"
            over = "mean of seeds" if t.get("over") == "mean" else "every seed"
            rows.append([f"`{t['label']}`", over, "PASS" if t["passed"] else "**FAIL**", worst, failed])
        lines += ["## Ground-truth thresholds", ""] + _table(["threshold", "must hold on", "result", "closest (value vs bound)", "failing seeds"], rows)
        seeds = results["seeds"]
        grid = per_seed_verdicts(results)
        rows = []
        for t in agg["thresholds"]:
            if t.get("over") == "mean":
                cells = ["-"] * len(seeds) + [f"{'PASS' if t['passed'] else '**FAIL**'} {_fmt(t['value'])}"]
            else:
                cells = [_verdict_cell(grid.get(seed, {}).get(t["label"]), "ref" in t) for seed in seeds] + ["-"]
            rows.append([f"`{t['label']}`", *cells])
        lines += ["## Thresholds per seed", ""] + _table(["threshold", *[f"seed {s}" for s in seeds], "mean of seeds"], rows)

    if scenario.paper:
        rows = []
        for fig in scenario.paper:
            ours = "-"
            if fig.metric is not None and fig.metric in agg["metrics"]:
                stats = agg["metrics"][fig.metric]
                unit = scenario.metric(fig.metric).unit
                ours = f"{_fmt(stats['mean'])}" + (f" +- {_fmt(stats['std'])}" if stats["n"] > 1 else "") + (f" {unit}" if unit else "")
            rows.append([fig.label, fig.paper, ours, fig.note])
        lines += ["## Beside the paper", ""]
        if scenario.paper_source:
            lines += [f"Source: {scenario.paper_source}", ""]
        lines += _table(["figure", "paper", "ours", "note"], rows)

    names = list(agg["metrics"])
    rows = [[e["seed"], *[e["metrics"][n] for n in names], e["wall_s"]] for e in results["episodes"]]
    lines += ["## Episodes", ""] + _table(["seed", *[f"`{n}`" for n in names], "wall s"], rows)

    if plots:
        lines += ["## Plots", ""]
        lines += [f"![{p.stem}]({p.as_posix()})" for p in plots] + [""]
    videos = [(e["seed"], f) for e in results["episodes"] for f in e["files"] if f.endswith(".mp4")]
    if videos:
        lines += ["## Camera videos", ""]
        lines += [f"- seed {seed}: [{name}](episodes/seed-{seed:04d}/{name})" for seed, name in videos] + [""]
    return "\n".join(lines)
