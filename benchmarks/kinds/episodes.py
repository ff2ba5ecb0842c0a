"""Episode kinds: the functions that run one episode of a scenario and score it.

Each takes an :class:`EpisodeContext` and returns its metrics (a flat mapping of numbers),
writing small artifacts (trajectories, the experience map, the floor plan) into
``ctx.out_dir`` and anything bulky (the recorded log) into ``ctx.work_dir``, which is
deleted afterwards. Simulator and stack are imported inside the functions, so importing
this module (and listing scenarios) stays cheap and free of OpenGL.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.context import EpisodeContext
from benchmarks.harness.fileio import save_figure_atomic, write_json_atomic, write_text_atomic
from benchmarks.harness.scenario import Scenario
from benchmarks.harness.trajectory import Trajectory, aligned_errors, read_tum, tum_text


# -- shared pieces ------------------------------------------------------------------

def floorplan_for(scenario: Scenario, seed: int):
    """The episode's floor plan: the built-in one named by ``world`` or one generated from the seed."""
    if scenario.generated_world:
        from sim.config import from_dict
        from sim.floorgen import FloorGenConfig, generate_floorplan

        return generate_floorplan(seed, from_dict(FloorGenConfig, scenario.world.get("params") or {}, "world.params"))
    from sim.floorplan import load_floorplan

    return load_floorplan(scenario.world)


def sim_config_for(scenario: Scenario, extra: dict[str, Any] | None = None):
    """A :class:`sim.config.SimConfig` from the scenario's ``sim``, ``sensors`` and ``odometry_noise``."""
    from sim.config import OdometryNoise, SimConfig, from_dict, to_dict

    data = dict(scenario.sim or {})
    if scenario.sensors is not None:
        data["sensors"] = {name: scenario.sensors.get(name) for name in ("forward", "panorama", "ptz", "laser", "sonar")}
        unknown = set(scenario.sensors) - set(data["sensors"])
        if unknown:
            from benchmarks.harness.errors import ScenarioError

            key = sorted(unknown)[0]
            raise ScenarioError("unknown sensor; choose from forward, panorama, ptz, laser, sonar", file=scenario.file,
                                field=f"sensors.{key}", value=scenario.sensors[key])
    if scenario.odometry_noise == "none":
        data["odometry"] = to_dict(OdometryNoise.none())
    elif isinstance(scenario.odometry_noise, dict):
        data["odometry"] = scenario.odometry_noise
    data.update(extra or {})
    from ratslam.errors import ConfigError

    try:
        return from_dict(SimConfig, data)
    except ConfigError as e:
        from benchmarks.harness.errors import ScenarioError

        # name the scenario file and the field as the file spells it (sensors.laser.beams, sim.timestep)
        field = e.field or ""
        where = field if field.startswith(("sensors", "odometry")) or not field else f"sim.{field}"
        raise ScenarioError(e.message, file=scenario.file, field=where,
                            **({"value": e.value} if e.has_value else {})) from None


# -- sim_drive: the small kind -------------------------------------------------------

SIM_DRIVE_PARAMS: dict[str, Any] = {
    "follower": {},  # overrides of sim.follower.FollowerConfig
}


def route_for(scenario: Scenario, plan: Any):
    """The route the scenario names, else the floor's tour."""
    from benchmarks.harness.errors import ScenarioError
    from sim.errors import FloorPlanError
    from sim.world import tour_route

    if scenario.route is None:
        route = tour_route(plan)
        if route is None:
            raise ScenarioError("the floor has no route to drive", file=scenario.file, field="world", value=plan.name)
        return route
    try:
        return plan.route(scenario.route)
    except FloorPlanError as exc:
        raise ScenarioError(str(exc.message), file=scenario.file, field="route", value=scenario.route) from None


def follower_config(params: dict[str, Any]):
    from sim.config import from_dict
    from sim.follower import FollowerConfig

    return from_dict(FollowerConfig, params.get("follower") or {}, "params.follower")


def integrate_odometry(samples: np.ndarray, start: tuple[float, float, float], t0: float = 0.0) -> np.ndarray:
    """Dead reckoning: (k, 3) rows ``t, v, omega`` -> (k, 3) poses ``x, y, theta`` (midpoint rule)."""
    t, v, w = samples[:, 0], samples[:, 1], samples[:, 2]
    dt = np.diff(np.concatenate([[t0], t]))
    theta = start[2] + np.cumsum(w * dt)
    mid = theta - 0.5 * w * dt
    x = start[0] + np.cumsum(v * dt * np.cos(mid))
    y = start[1] + np.cumsum(v * dt * np.sin(mid))
    return np.column_stack([x, y, theta])


def sim_drive(ctx: EpisodeContext) -> dict[str, float]:
    """Drive the floor's route in MuJoCo for ``duration_s``; score dead reckoning against ground truth.

    Metrics: ``distance_m`` (ground-truth path length), ``final_drift_m`` (dead-reckoning
    end position error, from the true start pose), ``drift_pct`` (that per distance
    travelled), ``odom_ate_rmse_m`` (after similarity alignment), ``collisions`` (frames
    with a contact), ``frames`` and the timing ``sim_ms_per_frame``.
    """
    import time

    from sim.floorplan import floorplan_to_dict
    from sim.follower import RouteFollower
    from sim.sensors import laser_angles
    from sim.simulator import Simulator

    scenario = ctx.scenario
    plan = floorplan_for(scenario, ctx.seed)
    config = sim_config_for(scenario)
    route = route_for(scenario, plan)
    frames = int(round(scenario.duration_s / config.frame_dt))
    truth = np.zeros((frames + 1, 4))
    samples, collisions = [], 0
    with Simulator(plan, config, seed=ctx.seed) as sim:
        frame = sim.reset()
        truth[0] = (frame.t, *frame.pose)
        laser = config.sensors.laser
        angles = laser_angles(laser.beams, laser.fov_deg) if laser is not None else None
        driver = RouteFollower(route.waypoints, route.loop, config.robot, angles, follower_config(ctx.params))
        started = time.perf_counter()
        for i in range(frames):
            frame = sim.step(*driver.command(frame.pose, frame.laser, frame.collision, config.frame_dt))
            truth[i + 1] = (frame.t, *frame.pose)
            samples.append(frame.odometry)
            collisions += bool(frame.collision)
            ctx.report(i + 1, frames)
        ms_per_frame = 1000.0 * (time.perf_counter() - started) / max(frames, 1)
    odo = np.concatenate(samples) if samples else np.zeros((0, 3))
    dead = integrate_odometry(odo, tuple(truth[0, 1:]), truth[0, 0])
    # dead reckoning at the frame times (odometry may be sampled faster than frames)
    at_frames = np.column_stack([np.interp(truth[:, 0], np.r_[truth[0, 0], odo[:, 0]], np.r_[truth[0, k + 1], dead[:, k]]) for k in range(3)])
    gt = Trajectory(truth[:, 0], truth[:, 1:3], truth[:, 3])
    est = Trajectory(truth[:, 0], at_frames[:, :2], at_frames[:, 2])
    write_text_atomic(ctx.out_dir / "groundtruth.tum", tum_text(gt.t, gt.xy, gt.theta))
    write_text_atomic(ctx.out_dir / "odometry.tum", tum_text(est.t, est.xy, est.theta))
    write_json_atomic(ctx.out_dir / "floorplan.json", floorplan_to_dict(plan))
    distance = float(np.linalg.norm(np.diff(gt.xy, axis=0), axis=1).sum())
    final = float(np.linalg.norm(gt.xy[-1] - est.xy[-1]))
    _, errors = aligned_errors(gt, est)
    return {
        "distance_m": distance,
        "final_drift_m": final,
        "drift_pct": 100.0 * final / distance if distance > 0 else 0.0,
        "mean_speed_mps": distance / scenario.duration_s,
        "odom_ate_rmse_m": float(np.sqrt(np.mean(errors ** 2))) if len(errors) else 0.0,
        "collisions": collisions,
        "frames": frames,
        "sim_ms_per_frame": ms_per_frame,
    }


def plot_sim_drive(records: list[dict[str, Any]], scenario: Scenario, plot_dir: Path) -> list[Path]:
    """Dead-reckoning drift over time, per seed."""
    from benchmarks.harness.plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3))
    drawn = 0
    for record in records:
        folder = Path(record["dir"])
        truth, odo = folder / "groundtruth.tum", folder / "odometry.tum"
        if not (truth.is_file() and odo.is_file()):
            continue
        gt, est = read_tum(truth), read_tum(odo)
        n = min(len(gt.t), len(est.t))
        drift = np.linalg.norm(gt.xy[:n] - est.xy[:n], axis=1)
        ax.plot(gt.t[:n], drift, lw=1.0, label=f"seed {record['seed']}")
        drawn += 1
    if not drawn:
        plt.close(fig)
        return []
    ax.set_xlabel("time (s)")
    ax.set_ylabel("dead-reckoning drift (m)")
    ax.set_title(f"{scenario.name}: raw odometry drift from the true start pose")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    path = save_figure_atomic(fig, plot_dir / "odometry_drift.png")
    plt.close(fig)
    return [path]


# -- slam_mapping: record a tour, run RatSLAM, score it ------------------------------

SLAM_MAPPING_PARAMS: dict[str, Any] = {
    "follower": {},  # overrides of sim.follower.FollowerConfig
    "video": False,  # also keep an mp4 of the camera streams (camera_<name>.mp4)
}


def slam_mapping(ctx: EpisodeContext) -> dict[str, float]:
    """Record the floor's tour with the simulator, run the RatSLAM stack on the log, score against ground truth.

    Metrics are the stack's (``ate_rmse_m``, ``odom_ate_rmse_m``, ``loop_closures``,
    ``false_loop_closures``, ``experiences``, ``templates``, ``ms_per_frame``, ``revisits``:
    returns to a tour waypoint after a minute away, ``revisits_recognised``: those on which
    the map closed onto its older experiences of the place, ...). Artifacts: the stack's
    outputs plus ``groundtruth.tum`` and ``floorplan.json`` for the report's plots.
    """
    from benchmarks.kinds.slam_job import run_slam_on_log
    from sim.floorplan import floorplan_to_dict
    from sim.recorder import record
    from sim.world import tour_route

    scenario = ctx.scenario
    plan = floorplan_for(scenario, ctx.seed)
    route = route_for(scenario, plan)
    if route is not tour_route(plan):  # the recorder drives the plan's tour: make the chosen route the only one
        plan = dataclasses.replace(plan, routes=(route,))
    config = sim_config_for(scenario)
    frames = int(round(scenario.duration_s / config.frame_dt))
    log_dir = record(plan, ctx.work_dir, scenario.duration_s, ctx.seed, config, name="log",
                     progress=lambda done, total: ctx.report(done, 2 * total), follower=follower_config(ctx.params))
    ctx.report(frames, 2 * frames)
    if ctx.params["video"]:
        write_camera_videos(Path(log_dir), ctx.out_dir, ctx.work_dir, 1.0 / config.frame_dt)
    metrics = dict(run_slam_on_log(log_dir, ctx.out_dir, scenario.preset, scenario.config_overrides or {}))
    ctx.report(2 * frames, 2 * frames)
    truth_text = (Path(log_dir) / "groundtruth.tum").read_text()
    write_text_atomic(ctx.out_dir / "groundtruth.tum", truth_text)
    write_json_atomic(ctx.out_dir / "floorplan.json", floorplan_to_dict(plan))
    if "revisits" not in metrics:  # the stack scores revisits only on floors it can look up by name
        metrics.update(revisit_recognition(ctx.out_dir, np.asarray(route.waypoints, float)))
    return metrics


def write_camera_videos(log_dir: Path, out_dir: Path, work_dir: Path, fps: float, scale: int = 4) -> list[Path]:
    """One mp4 per camera of a log (frames enlarged ``scale`` times, nearest neighbour)."""
    import os

    import cv2

    from sim.logs import LogReader

    reader = LogReader(log_dir, verify=False)
    written = []
    for camera in sorted(reader.cameras):
        images = reader.images(camera)
        height, width = images.shape[1] * scale, images.shape[2] * scale
        tmp = work_dir / f"camera_{camera}.mp4"
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height), True)
        try:
            for image in images:
                big = cv2.resize(np.asarray(image), (width, height), interpolation=cv2.INTER_NEAREST)
                writer.write(cv2.cvtColor(big, cv2.COLOR_GRAY2BGR) if big.ndim == 2 else cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
        finally:
            writer.release()
        target = out_dir / tmp.name
        os.replace(tmp, target)
        written.append(target)
    return written


def revisit_recognition(episode_dir: Path, places: np.ndarray) -> dict[str, int]:
    """``revisits`` and ``revisits_recognised`` from an episode's artifacts, as the stack's scoring counts them.

    A revisit is a return within ``REVISIT_RADIUS_M`` of a tour waypoint after at least
    ``REVISIT_GAP_S`` away (:func:`benchmarks.kinds.slam_job.place_revisits`); it is recognised when
    an experience made at least that long before, within ``FALSE_CLOSURE_M`` in ground truth,
    becomes active during it. The active experience of each frame is the node whose map pose
    ``trajectory.tum`` records.
    """
    from scipy.spatial import cKDTree

    from benchmarks.kinds.slam_job import FALSE_CLOSURE_M, REVISIT_GAP_S, REVISIT_RADIUS_M, place_revisits
    from benchmarks.harness.trajectory import associate

    truth = read_tum(episode_dir / "groundtruth.tum")
    trajectory = read_tum(episode_dir / "trajectory.tum")
    nodes = json.loads((episode_dir / "experience_map.json").read_text())["nodes"]
    if not nodes or len(trajectory.t) == 0:
        return {"revisits": 0, "revisits_recognised": 0}
    node_xy = np.array([[n["x"], n["y"]] for n in nodes], float)
    made_t = np.array([n["time"] for n in nodes], float)
    distance, active = cKDTree(node_xy).query(trajectory.xy)
    ok = distance < 1e-4
    t, active = trajectory.t[ok], active[ok]
    i_gt, i_est = associate(truth, Trajectory(t, trajectory.xy[ok], trajectory.theta[ok]))
    t, active, gt_xy = t[i_est], active[i_est], truth.xy[i_gt]
    made_xy = truth.xy[np.clip(np.searchsorted(truth.t, made_t), 0, len(truth.t) - 1)]
    events = place_revisits(t, gt_xy, places, REVISIT_RADIUS_M, REVISIT_GAP_S)
    recognised = 0
    for _, a, b in events:
        exps = active[a: b + 1]
        old = made_t[exps] <= t[a] - REVISIT_GAP_S
        near = np.hypot(*(made_xy[exps] - gt_xy[a: b + 1]).T) <= FALSE_CLOSURE_M
        recognised += bool(np.any(old & near))
    return {"revisits": len(events), "revisits_recognised": recognised}


# -- room_labeling: the RatChat protocol (delegated to benchmarks.kinds.room_labeling) -----

ROOM_LABELING_PARAMS: dict[str, Any] = {}


def room_labeling(ctx: EpisodeContext) -> dict[str, float]:
    """The RatChat paper's room-labelling protocol on ``office_small`` or on a floor generated from the seed.

    Runs ``ratsim/RoomLabeling-v0`` with the RatChat agent; the quick variant of the scenario
    runs the protocol's quick (CI) settings. Metrics: learning and recognition accuracy per
    section, uncertain and wrong rates, the nearest-label baseline, map size.
    """
    from benchmarks.kinds.room_labeling import run_office_rooms_episode, run_office_rooms_random_episode

    run = run_office_rooms_random_episode if ctx.scenario.generated_world else run_office_rooms_episode
    return dict(run(ctx.seed, ctx.scenario.is_quick, ctx.out_dir))


def copy_episode_plots(records: list[dict[str, Any]], plot_dir: Path, names: tuple[str, ...]) -> list[Path]:
    """The first episode's own PNG figures (``names``), copied beside the run's other plots."""
    from benchmarks.harness.fileio import write_bytes_atomic

    out = []
    for record in records[:1]:
        for name in names:
            source = Path(record["dir"]) / name
            if source.is_file():
                out.append(write_bytes_atomic(plot_dir / f"{source.stem}_seed-{record['seed']:04d}.png", source.read_bytes()))
    return out


def plot_room_labeling(records: list[dict[str, Any]], scenario: Scenario, plot_dir: Path) -> list[Path]:
    """The Fig. 8-like label map and the confusion matrices."""
    return copy_episode_plots(records, plot_dir, ("room_labels_map.png", "room_labels_confusion.png"))


# -- object_recognition: the active recognition stack (delegated) --------------------

def object_recognition(ctx: EpisodeContext) -> dict[str, float]:
    """RFCH hypotheses, zoom cover, SIFT verification and triangulation on rendered PTZ views
    (:mod:`benchmarks.kinds.object_recognition`); ``params`` are that module's."""
    from benchmarks.kinds.object_recognition import object_recognition as run

    return dict(run(ctx))


def plot_object_recognition(records: list[dict[str, Any]], scenario: Scenario, plot_dir: Path) -> list[Path]:
    """The vote matrices and the zoom locations of the first episode."""
    return copy_episode_plots(records, plot_dir, ("vote_matrices.png", "zoom_locations.png"))
