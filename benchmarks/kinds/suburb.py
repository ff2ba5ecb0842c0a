"""The suburb episode kind: a car drives a town with one roof camera; camera-only RatSLAM maps it.

The paper's St Lucia experiment (001) in simulation: :func:`sim.suburb_recorder.record_suburb`
drives a route (the covering route, or one the scenario names) and records the roof camera
and ground truth, no wheel odometry; the RatSLAM stack runs on the images alone (the
``suburb`` preset: scanline visual odometry and scanline local view) and is scored against
ground truth:

- ``gt_loops``: returns to a road segment driven before, after at least ``LOOP_AWAY_M`` of
  driving away from it. A segment is one street driven in one direction (the forward camera
  sees a street driven the other way as another place); each later drive of it counts once.
- ``gt_loops_closed``: those during which the map recognised an experience made on an
  earlier drive (at least ``LOOP_AWAY_M`` of driving before) within ``CLOSURE_M`` of where the
  car really was: it became active, or a loop closure linked to it.
- ``false_loop_closures``: closures joining places more than ``CLOSURE_M`` apart.
- ``ate_rmse_m`` of the map against ``odom_ate_rmse_m``, the visual odometry alone (both
  similarity-aligned).
- ``largest_loop_m`` (the longest correct closure: metres driven between the target
  experience and the closure) and ``largest_loop_vo_error_m`` (the visual odometry's error
  accumulated over it: the end-to-start displacement by VO against ground truth, each in
  its start heading's frame).
- ``experiences_per_km`` and ``links_per_km`` (the paper: 12,881 and 14,485 over 66 km).

Plots (``suburb_map.png``): the experience map over the road network and the VO-only path
beside it, both aligned to ground truth. Beside the slam job's outputs the episode keeps the
car's true path (``groundtruth.tum``, frame times) and ``loop_closures.json`` (each closure's
time, experiences and true gap in metres), so that a false closure can be traced after the
recording is gone.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.fileio import save_figure_atomic, write_json_atomic
from ratslam.tum import write_tum

LOOP_AWAY_M = 200.0    # a return counts as a loop after at least this much driving away
CLOSURE_M = 10.0       # a closure joining places further apart than this is false

SUBURB_PARAMS: dict[str, Any] = {
    "suburb": "generated",   # a built-in suburb's name, or "generated" (from the episode's seed)
    "town": {},              # generated: overrides of sim.suburb.SuburbGenConfig
    "route": None,           # junction ids to drive (None: the covering route)
    "laps": 1,               # drive the (closed) route this many times over, without stopping
    "distance_km": None,     # drive at most this far (None: the whole route once)
    "camera": {},            # overrides of sim.suburb_world.RoofCameraConfig
    "car": {},               # overrides of sim.car.CarConfig
}


# ------------------------------------------------------------------ scoring (pure numpy)
def driven_m(xy: np.ndarray) -> np.ndarray:
    """Metres driven up to each frame."""
    xy = np.asarray(xy, float)
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))] if len(xy) else np.zeros(0)


def gt_loops(leg: np.ndarray, route: tuple[str, ...], along: np.ndarray,
             away_m: float = LOOP_AWAY_M) -> list[tuple[int, int]]:
    """(first, last) frame of every return to a street driven before in the same direction,
    after at least ``away_m`` of driving since that street was last left."""
    leg = np.asarray(leg, dtype=np.int64)
    if leg.size == 0:
        return []
    cut = np.flatnonzero(np.diff(leg) != 0) + 1
    starts, ends = np.r_[0, cut], np.r_[cut - 1, leg.size - 1]
    last_end: dict[tuple[str, str], int] = {}
    out = []
    for a, b in zip(starts, ends):
        step = int(leg[a])
        key = (route[step], route[step + 1])
        if key in last_end and along[a] - along[last_end[key]] >= away_m:
            out.append((int(a), int(b)))
        last_end[key] = int(b)
    return out


def loops_closed(events: list[tuple[int, int]], frame_experience: np.ndarray, experience_frame: np.ndarray,
                 gt_xy: np.ndarray, along: np.ndarray, closures: tuple[np.ndarray, np.ndarray] | None = None,
                 away_m: float = LOOP_AWAY_M, radius_m: float = CLOSURE_M) -> np.ndarray:
    """For each event, whether the map recognised an old experience of the place (made at
    least ``away_m`` of driving earlier, within ``radius_m`` of where the car was) during it:
    one was active at the end of a frame, or a loop closure (frame, target experience) in
    ``closures`` linked to one (a closure may move on to a new experience in the same frame)."""
    out = np.zeros(len(events), bool)
    c_frame, c_target = closures if closures is not None else (np.zeros(0, np.int64), np.zeros(0, np.int64))
    for k, (a, b) in enumerate(events):
        exps = frame_experience[a: b + 1]
        ok = exps >= 0
        frames = np.r_[np.arange(a, b + 1)[ok], c_frame[(c_frame >= a) & (c_frame <= b)]].astype(np.int64)
        made = experience_frame[np.r_[exps[ok], c_target[(c_frame >= a) & (c_frame <= b)]].astype(np.int64)]
        old = along[frames] - along[made] >= away_m
        near = np.hypot(*(gt_xy[frames] - gt_xy[made]).T) <= radius_m
        out[k] = bool(np.any(old & near))
    return out


def loop_vo_error(i: int, j: int, vo: np.ndarray, gt: np.ndarray) -> float:
    """VO's error accumulated from frame ``j`` to ``i``: its displacement against the true one,
    each expressed in its own heading at ``j`` (m)."""
    def local(p):
        d = p[i, :2] - p[j, :2]
        c, s = math.cos(p[j, 2]), math.sin(p[j, 2])
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    return float(np.hypot(*(local(vo) - local(gt))))


def suburb_metrics(rec, gt_pose: np.ndarray, leg: np.ndarray, route: tuple[str, ...]) -> dict[str, float]:
    """The suburb's metrics from a :class:`benchmarks.kinds.slam_job.RunRecord` and ground truth
    per frame (x, y, heading) and route step per frame."""
    from ratslam.evaluation import dead_reckoning

    s = rec.system
    gt_xy = gt_pose[:, :2]
    along = driven_m(gt_xy)
    km = max(along[-1] / 1000.0, 1e-9)
    events = gt_loops(leg, route, along)
    lc = s.experience_map.loop_closures
    now, then_exp, then = closure_frames(rec)
    closed = loops_closed(events, rec.frame_experience, rec.experience_frame, gt_xy, along, (now, then_exp))
    m: dict[str, float] = {"distance_km": float(along[-1] / 1000.0), "gt_loops": len(events),
                           "gt_loops_closed": int(closed.sum()),
                           "experiences_per_km": s.n_experiences / km, "links_per_km": s.n_links / km}
    gap = closure_gap_m(rec, gt_xy)
    m["loop_closures"] = len(lc)
    m["false_loop_closures"] = int(np.count_nonzero(gap > CLOSURE_M))
    vo_samples = np.asarray(s.visual_odometry_samples, float).reshape(-1, 3)
    vo = np.zeros((len(rec.frame_t), 3))
    if len(vo_samples):
        dr = dead_reckoning(vo_samples[:, 0], vo_samples[:, 1], vo_samples[:, 2])
        k = np.clip(np.searchsorted(vo_samples[:, 0], rec.frame_t, side="right") - 1, 0, len(dr) - 1)
        vo = np.where((rec.frame_t < vo_samples[0, 0])[:, None], 0.0, dr[k])
        m["vo_distance_ratio"] = float(np.sum(np.abs(vo_samples[1:, 1]) * np.diff(vo_samples[:, 0])) / max(along[-1], 1e-9))
    good = gap <= CLOSURE_M
    length = along[now] - along[then] if lc else np.zeros(0)
    if np.any(good):
        best = int(np.flatnonzero(good)[np.argmax(length[good])])
        m["largest_loop_m"] = float(length[best])
        m["largest_loop_vo_error_m"] = loop_vo_error(int(now[best]), int(then[best]), vo, gt_pose)
    else:
        m["largest_loop_m"] = 0.0
        m["largest_loop_vo_error_m"] = 0.0
    rec._vo_pose = vo   # for the plot
    return m


# ------------------------------------------------------------------ the episode
def _suburb_for(ctx):
    from sim.config import from_dict
    from sim.suburb import SuburbGenConfig, generate_suburb, load_suburb

    name = ctx.params["suburb"]
    if name == "generated":
        return generate_suburb(ctx.seed, from_dict(SuburbGenConfig, ctx.params.get("town") or {}, "params.town"))
    return load_suburb(name)


def suburb_episode(ctx) -> dict[str, float]:
    """Record the car's drive, run camera-only RatSLAM on it, score it (see the module doc)."""
    import time

    from benchmarks.harness.errors import ScenarioError
    from benchmarks.kinds.slam_job import log_frames, run_frames, score, write_outputs
    from ratslam.config import load_config
    from ratslam.system import RatSLAM
    from sim.car import CarConfig, drive_path, frame_points
    from sim.config import from_dict
    from sim.logs import LogReader
    from sim.suburb import covering_route
    from sim.suburb_recorder import record_suburb
    from sim.suburb_world import RoofCameraConfig

    scenario, params = ctx.scenario, ctx.params
    town = _suburb_for(ctx)
    route = tuple(params["route"]) if params.get("route") else covering_route(town)
    laps = params.get("laps", 1)
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise ScenarioError("must be an integer >= 1", file=scenario.file, field="params.laps", value=laps)
    if laps > 1:
        if route[0] != route[-1]:
            raise ScenarioError("laps > 1 needs a closed route (its first junction again at the end)",
                                file=scenario.file, field="params.route", value=list(route))
        route = route + route[1:] * (laps - 1)
    camera = from_dict(RoofCameraConfig, params.get("camera") or {}, "params.camera")
    car = from_dict(CarConfig, params.get("car") or {}, "params.car")
    path = drive_path(town, route, car)
    legs = path.leg[frame_points(path, car, 0.1)]
    duration = None
    if params.get("distance_km") is not None:
        from sim.car import drive

        t, poses, _ = drive(path, car, 0.1)
        along = driven_m(poses[:, :2])
        n = int(np.searchsorted(along, 1000.0 * float(params["distance_km"])))
        duration = max(n, 2) * 0.1 if n < len(t) else None
    started = time.perf_counter()
    log = record_suburb(town, ctx.work_dir, duration_s=duration, seed=ctx.seed, camera=camera, car=car, name="log",
                        route=route, progress=lambda d, n: ctx.report(d, 2 * n))
    render_s = time.perf_counter() - started
    reader = LogReader(log, verify=False)
    frames = len(reader)
    config = load_config(scenario.preset or "suburb", None, scenario.config_overrides or {})
    system = RatSLAM(config)
    rec = run_frames(system, log_frames(reader, config.system.camera, False), total=frames, progress=False)
    ctx.report(2 * frames, 2 * frames)
    gt_rows = reader.groundtruth()
    gt = np.column_stack([gt_rows[:, 1], gt_rows[:, 2], np.zeros(len(gt_rows))])
    metrics = dict(score(rec, gt, None))
    gt_pose = np.column_stack([gt_rows[:, 1], gt_rows[:, 2], _heading(gt_rows)])
    metrics.update(suburb_metrics(rec, gt_pose, legs[:frames], route))
    metrics["render_ms_per_frame"] = 1000.0 * render_s / max(frames, 1)
    metrics["frames"] = frames
    write_outputs(rec, metrics, gt, ctx.out_dir, f"{town.name}: suburb")
    write_json_atomic(ctx.out_dir / "suburb.json", _suburb_dict(town))
    n = min(len(rec.frame_t), len(gt_pose))
    write_tum(ctx.out_dir / "groundtruth.tum", rec.frame_t[:n], gt_pose[:n])
    write_json_atomic(ctx.out_dir / "loop_closures.json", closure_gaps(rec, gt_pose[:, :2]))
    plot_suburb_map(town, rec, gt_pose, ctx.out_dir / "suburb_map.png", f"{scenario.name} seed {ctx.seed}")
    return metrics


def closure_frames(rec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per loop closure: the frame it was made at, its target experience, and the frame that
    experience was made at."""
    lc = rec.system.experience_map.loop_closures
    target = np.array([c.target for c in lc], dtype=np.int64)
    return rec.closure_frame[: len(lc)], target, rec.experience_frame[target]


def closure_gap_m(rec, gt_xy: np.ndarray) -> np.ndarray:
    """Each loop closure's true gap (m): where the car was against where its target experience was made."""
    now, _, then = closure_frames(rec)
    return np.hypot(*(gt_xy[now] - gt_xy[then]).T).reshape(-1)


def closure_gaps(rec, gt_xy: np.ndarray) -> list[dict[str, float]]:
    """Each loop closure: time (s), source and target experiences, and its true gap (m)."""
    lc = rec.system.experience_map.loop_closures
    return [{"time": float(rec.frame_t[frame]), "source": int(c.source), "target": int(c.target), "gap_m": float(g)}
            for c, frame, g in zip(lc, rec.closure_frame, closure_gap_m(rec, gt_xy))]


def _heading(gt_rows: np.ndarray) -> np.ndarray:
    """Heading (rad) from TUM rows ``t x y z qx qy qz qw`` (a rotation about z)."""
    return 2.0 * np.arctan2(gt_rows[:, 6], gt_rows[:, 7])


def _suburb_dict(town) -> dict:
    from sim.suburb import suburb_to_dict

    return suburb_to_dict(town)


def plot_suburb_map(town, rec, gt_pose: np.ndarray, path: Path, title: str) -> Path:
    """The experience map over the road network (left) and the VO-only path (right), both
    similarity-aligned onto ground truth."""
    from benchmarks.harness.plotting import pyplot
    from ratslam.evaluation import umeyama

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    em = rec.system.experience_map
    valid = rec.frame_experience >= 0
    poses = em.poses[:, :2]
    vo = getattr(rec, "_vo_pose", np.zeros((len(rec.frame_t), 3)))
    for ax, label in zip(axes, ("experience map", "visual odometry alone")):
        for st in town.streets:
            p = np.asarray(st.points)
            ax.plot(p[:, 0], p[:, 1], color="0.8", lw=max(1.0, st.width_m / 3), zorder=1, solid_capstyle="round")
        ax.set_aspect("equal")
        ax.set_title(f"{title}: {label}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    if valid.sum() >= 2 and len(poses):
        s, r, t = umeyama(poses[rec.frame_experience[valid]], gt_pose[valid, :2])
        aligned = s * poses @ r.T + t
        links = em.links()
        if len(links["src"]):
            from matplotlib.collections import LineCollection

            segs = np.stack([aligned[links["src"]], aligned[links["dst"]]], axis=1)
            axes[0].add_collection(LineCollection(segs, colors="tab:blue", linewidths=0.7, zorder=2, label="links"))
        axes[0].scatter(aligned[:, 0], aligned[:, 1], s=3, color="tab:green", zorder=3, label="experiences")
        for c in em.loop_closures:
            axes[0].plot(*np.stack([aligned[c.source], aligned[c.target]]).T, color="tab:red", lw=1.2, zorder=4)
        axes[0].legend(loc="best", fontsize=8)
    if len(vo) >= 2:
        s, r, t = umeyama(vo[:, :2], gt_pose[:, :2])
        v = s * vo[:, :2] @ r.T + t
        axes[1].plot(v[:, 0], v[:, 1], color="tab:orange", lw=1.0, zorder=2, label="VO only (aligned)")
        axes[1].plot(gt_pose[:, 0], gt_pose[:, 1], color="k", lw=0.5, ls="--", zorder=3, label="ground truth")
        axes[1].legend(loc="best", fontsize=8)
    for ax in axes:
        ax.autoscale()
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out


def plot_suburb(records: list[dict[str, Any]], scenario, plot_dir: Path) -> list[Path]:
    """The first episode's map figure beside the run's other plots."""
    from benchmarks.harness.fileio import write_bytes_atomic

    out = []
    for record in records[:1]:
        source = Path(record["dir"]) / "suburb_map.png"
        if source.is_file():
            out.append(write_bytes_atomic(plot_dir / f"suburb_map_seed-{record['seed']:04d}.png", source.read_bytes()))
    return out
