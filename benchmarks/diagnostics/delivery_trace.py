"""Why did a delivery fail? A delivery run's ``trace.npz``, written and read beside its ``deliveries.json``.

``python -m benchmarks.kinds.delivery --trace`` writes a row per step: the ground truth (pose,
collisions, geodesic distance to the goal, the nearest walker) and the navigator's own
state (map pose, laser track, stalls, excused stalls, link failures, blocked zones). This
module puts the navigator's map pose into world coordinates (one rigid fit over the run's
delivered steps, the tour map being frozen), so that a lost track shows as a growing
track error, and summarises or plots one delivery. ``ratsim trace`` is its command.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import write_bytes_atomic

ROUTE_JUMP_M = 1.5  # a step moving the route's point 3 m ahead farther than this chose a new way (driving: 0.1 m)
TRACE_COLUMNS = ("delivery", "t", "x", "y", "yaw", "collisions", "geodesic_m", "walker_m", "map_x", "map_y",
                 "map_th", "track_valid", "track_anchor", "stalls", "link_failures", "replans",
                 "blocked_zones", "laser_min")


class DeliveryTrace:
    """Per-step columns of a delivery run: the delivery's index, the ground truth (time, pose,
    collisions, geodesic distance to the goal, the nearest walker) and the navigator's own
    state (:meth:`RatSLAMNavigator.diagnostics`). Ground truth here is for diagnosis only;
    the navigator never sees it."""

    def __init__(self, task, nav) -> None:
        self.task, self.nav = task, nav
        self.delivery = -1
        self.columns: dict[str, list[float]] = {}

    def record(self, info: dict) -> None:
        """Add one step's row (``deliver``'s ``on_step`` hook: the step's ``info``)."""
        pose = np.asarray(info["pose"], float)
        people = self.task.sim.dynamics.walker_positions(float(info["t"]))
        walker = float(np.hypot(*(people - pose[:2]).T).min()) if len(people) else np.nan
        row = {"delivery": float(self.delivery), "t": float(info["t"]), "x": pose[0], "y": pose[1], "yaw": pose[2],
               "collisions": float(info["collisions"]), "geodesic_m": float(info["geodesic_distance"]),
               "walker_m": walker, **self.nav.diagnostics()}
        for k, v in row.items():
            self.columns.setdefault(k, []).append(float(v))

    DOUBLE = ("t", "x", "y", "yaw", "geodesic_m")  # the ground truth the records are checked against

    def save(self, path: Path) -> Path:
        """Write the columns so far as one array each (``np.load``), atomically: compressed, the
        ground truth (DOUBLE) in double precision and the rest in single (a day of office_large,
        73,000 steps, took 15.7 MB all double and uncompressed; eight days' traces must fit an
        episode's 64 MB of artifacts)."""
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **{k: np.asarray(v, np.float64 if k in self.DOUBLE else np.float32)
                                       for k, v in self.columns.items()})
        return write_bytes_atomic(path, buffer.getvalue())


def load_arrays(path: Path, required, kind: str, part: str, absent: str, dtype=None) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` the delivery benchmark wrote (a trace, an inspection); UsageError
    naming the file when it is missing (``absent`` says how to make it), corrupt, or lacks any
    of ``required`` (its ``part``: columns, arrays)."""
    try:
        with np.load(path) as data:
            out = {k: np.asarray(data[k], dtype) for k in data.files}
    except FileNotFoundError:
        raise UsageError(absent, file=path) from None
    except (OSError, ValueError, zipfile.BadZipFile, NotImplementedError) as exc:
        raise UsageError(f"not a {kind} file: {exc}", file=path) from None
    missing = [c for c in required if c not in out]
    if missing:
        raise UsageError(f"{kind} lacks {part}", file=path, field=part, value=missing)
    return out


def load_run(run_dir: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The trace's columns and the ``deliveries.json`` record of a run folder (or the ``day.json``
    of one day's folder of office-delivery-days run with ``trace``); UsageError naming the file
    when either is missing, corrupt or lacks a column."""
    run_dir = Path(run_dir)
    trace_path, record_path = run_dir / "trace.npz", run_dir / "deliveries.json"
    if not record_path.exists() and (run_dir / "day.json").exists():
        record_path = run_dir / "day.json"   # a day of office-delivery-days (its deliveries numbered across days)
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
        record["deliveries"]
    except FileNotFoundError:
        raise UsageError("no deliveries.json: not a delivery run folder", file=record_path) from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise UsageError(f"not a delivery record: {exc}", file=record_path) from None
    trace = load_arrays(trace_path, TRACE_COLUMNS, "trace", "columns", "no trace.npz (run python -m benchmarks.kinds.delivery"
                        " with --trace)", dtype=float)
    lengths = {len(v) for v in trace.values()}
    if len(lengths) != 1:
        raise UsageError("trace columns differ in length", file=trace_path, field="columns", value=sorted(lengths))
    return trace, record


def map_to_world(trace: dict[str, np.ndarray], record: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The rigid (R, t) taking map poses to world ones: fitted over the steps of delivered
    deliveries while the laser track held (a lost track's steps would pull the fit)."""
    from ratslam.evaluation import umeyama

    delivered = [r["index"] for r in record["deliveries"] if r["success"]]
    use = np.isin(trace["delivery"].astype(int), delivered) & (trace["track_valid"] > 0)
    if use.sum() < 2:
        use = np.ones(len(trace["t"]), bool)
    if use.sum() < 2:
        raise UsageError("trace has fewer than 2 steps", field="steps", value=int(use.sum()))
    src = np.column_stack([trace["map_x"][use], trace["map_y"][use]])
    dst = np.column_stack([trace["x"][use], trace["y"][use]])
    _, rot, trans = umeyama(src, dst, with_scale=False)
    return rot, trans


def track_error(trace: dict[str, np.ndarray], rot: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The navigator's map positions in world coordinates (N, 2) and their distance from the truth (N,)."""
    world = np.column_stack([trace["map_x"], trace["map_y"]]) @ rot.T + trans
    return world, np.hypot(world[:, 0] - trace["x"], world[:, 1] - trace["y"])


def delivery_rows(trace: dict[str, np.ndarray], index: int) -> np.ndarray:
    """The trace's row numbers of delivery ``index``; UsageError when the run has none."""
    rows = np.flatnonzero(trace["delivery"].astype(int) == int(index))
    if not rows.size:
        known = sorted({int(k) for k in trace["delivery"]})
        raise UsageError(f"no steps of that delivery in the trace (it has {known[0]}-{known[-1]})" if known
                         else "the trace is empty", field="delivery", value=index)
    return rows


def summarise(trace: dict[str, np.ndarray], record: dict[str, Any], index: int, every_s: float = 5.0) -> list[dict]:
    """One row per ``every_s`` of delivery ``index``: time into it, where it truly was, how far
    the navigator's map pose was from there, the nearest walker (the least over the stretch),
    and the navigator's counts at the stretch's end (stalls, excused stalls, link failures,
    blocked zones, collisions since the delivery began); from traces that hold the route
    (``route_ahead_x``), also how often in the stretch the route's point 3 m ahead jumped
    over ``ROUTE_JUMP_M`` (a new way chosen) and the route's travel time at its end; from traces
    that hold the track's counts (``track_jumps``), the jumps the laser track took in the stretch
    and whether a proposed jump awaited confirmation at its end."""
    if not every_s > 0:
        raise UsageError("must be a positive number of seconds", field="every_s", value=every_s)
    rot, trans = map_to_world(trace, record)
    _, err = track_error(trace, rot, trans)
    rows = delivery_rows(trace, index)
    t = trace["t"][rows]
    bins = np.floor((t - t[0]) / every_s).astype(int)
    out = []
    c0 = trace["collisions"][rows[0]]
    jumps = None
    if "route_ahead_x" in trace:
        ahead = np.column_stack([trace["route_ahead_x"][rows], trace["route_ahead_y"][rows]])
        jumps = np.r_[False, np.hypot(*np.diff(ahead, axis=0).T) > ROUTE_JUMP_M]
    track_jumps = np.r_[0.0, np.diff(trace["track_jumps"][rows])] if "track_jumps" in trace else None
    for b in np.unique(bins):
        sel = rows[bins == b]
        last = sel[-1]
        out.append({
            "t_s": round(float(trace["t"][last] - t[0]), 1), "x": round(float(trace["x"][last]), 2),
            "y": round(float(trace["y"][last]), 2), "goal_m": round(float(trace["geodesic_m"][last]), 1),
            "track_err_m": round(float(err[last]), 2), "track": int(trace["track_valid"][last]),
            "walker_m": round(float(np.nanmin(trace["walker_m"][sel])), 2),
            "laser_min_m": round(float(np.nanmin(trace["laser_min"][sel])), 2),
            "stalls": int(trace["stalls"][last]),
            "link_failures": int(trace["link_failures"][last]), "zones": int(trace["blocked_zones"][last]),
            "collisions": int(trace["collisions"][last] - c0),
        })
        if jumps is not None:
            out[-1]["route_jumps"] = int(jumps[bins == b].sum())
            out[-1]["route_s"] = round(float(trace["route_s"][last]), 1)
        if track_jumps is not None:
            # the laser track's jumps taken in the stretch, and whether one waits for confirmation at its end
            out[-1]["track_jumps"] = int(track_jumps[bins == b].sum())
            out[-1]["proposal"] = int(trace["track_proposal"][last])
    return out


def floor_obstacles(plan) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The floor's walls, furniture and doors on a 0.1 m grid (rows y, columns x) and its
    ``imshow`` extent, to draw beneath a delivery."""
    from sim.occupancy import OccupancyConfig, build_occupancy

    g = build_occupancy(plan, OccupancyConfig(resolution=0.1, robot_radius=0.0, doors="all"))
    h, w = g.obstacles.shape
    return g.obstacles, (g.origin[0], g.origin[0] + w * g.resolution, g.origin[1], g.origin[1] + h * g.resolution)


def plot_delivery_trace(trace: dict[str, np.ndarray], record: dict[str, Any], index: int, path: str | Path,
                        plan=None) -> Path:
    """Delivery ``index`` over the floor plan (``plan``, if given): the true path, the
    navigator's map path in world coordinates, where it stalled; below, the goal's geodesic
    distance, the track error and the nearest walker against time."""
    from benchmarks.harness.fileio import save_figure_atomic
    from benchmarks.harness.plotting import pyplot

    plt = pyplot()
    rot, trans = map_to_world(trace, record)
    world, err = track_error(trace, rot, trans)
    rows = delivery_rows(trace, index)
    rec = next((r for r in record["deliveries"] if r["index"] == index), None)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(11, 9), gridspec_kw={"height_ratios": [2.2, 1]})
    if plan is not None:
        walls, extent = floor_obstacles(plan)
        ax.imshow(np.where(walls, 0.25, 1.0), cmap="gray", origin="lower", vmin=0, vmax=1, extent=extent)
    ax.plot(trace["x"][rows], trace["y"][rows], "-", color="tab:blue", lw=1.4, label="true path")
    ax.plot(world[rows, 0], world[rows, 1], "--", color="tab:orange", lw=1.0, label="navigator's map pose")
    ax.plot(trace["x"][rows[0]], trace["y"][rows[0]], "o", color="tab:green", label="start")
    if plan is not None and rec is not None and any(q.name == rec["goal"] for q in plan.places):
        goal = plan.place(rec["goal"])
        ax.plot(goal.x, goal.y, "*", color="gold", mec="black", ms=14, label=f"goal ({rec['goal']})")
    stall = rows[1:][np.diff(trace["stalls"][rows]) > 0]
    ax.plot(trace["x"][stall], trace["y"][stall], "x", color="tab:red", ms=8, label="stall blamed")
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="best")
    verdict = "delivered" if rec and rec["success"] else f"failed ({rec['reason']})" if rec else ""
    ax.set_title(f"delivery {index}" + (f" to {rec['goal']}: {verdict}, {rec['time_s']:.0f} s" if rec else ""))
    t = trace["t"][rows] - trace["t"][rows[0]]
    ax2.plot(t, trace["geodesic_m"][rows], color="tab:blue", label="geodesic distance to goal (m)")
    ax2.plot(t, err[rows], color="tab:orange", label="track error (m)")
    ax2.plot(t, np.minimum(trace["walker_m"][rows], 10.0), color="tab:gray", lw=0.8, label="nearest walker (m, to 10)")
    for r in stall:
        ax2.axvline(trace["t"][r] - trace["t"][rows[0]], color="tab:red", lw=0.8, alpha=0.6)
    ax2.set_xlabel("time into the delivery (s)")
    ax2.legend(fontsize=8, loc="upper right")
    ax2.grid(alpha=0.3)
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out
