"""Record a guided tour: drive a floor's ``tour`` route with the follower and log every frame."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable

from sim.config import SimConfig, to_dict
from sim.errors import ConfigError
from sim.floorplan import FloorPlan
from sim.follower import FollowerConfig, RouteFollower
from sim.logs import LogWriter, software_versions, sweep_partials
from sim.sensors import laser_angles
from sim.simulator import Simulator
from sim.world import tour_route


def default_log_name(floor: str, seed: int, duration_s: float) -> str:
    """``<floor>_seed<N>_<duration>s``: where ``record`` puts a log inside ``out_dir``."""
    return f"{floor}_seed{seed}_{duration_s:g}s"


def record(floorplan: FloorPlan | str | os.PathLike, out_dir: str | os.PathLike, duration_s: float, seed: int = 0,
           config: SimConfig | None = None, *, name: str | None = None, overwrite: bool = False,
           progress: Callable[[int, int], None] | None = None, follower: FollowerConfig | None = None) -> Path:
    """Drive the floor's tour (repeated as needed) for ``duration_s`` simulated seconds; return the log path.

    Frames come at ``config.frame_dt`` (10 Hz by default). The log is written to
    ``out_dir/<name>`` (default :func:`default_log_name`) under a temporary name and
    renamed when complete. ``progress(done, total)`` is called after every frame.
    """
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError("duration must be a positive number of seconds", field="duration_s", value=duration_s)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("seed must be a non-negative integer", field="seed", value=seed)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError("is a file, not a folder for the log directory", file=out, field="out_dir")
    config = config or SimConfig()
    with Simulator(floorplan, config, seed) as sim:
        plan = sim.plan
        route = tour_route(plan)
        if route is None:
            raise ConfigError("floor plan has no route to drive", file=plan.file, field="routes", value=[])
        laser = config.sensors.laser
        angles = laser_angles(laser.beams, laser.fov_deg) if laser is not None else None
        driver = RouteFollower(route.waypoints, route.loop, config.robot, angles, follower)
        total = int(round(duration_s / config.frame_dt))
        meta = {
            "floor": plan.name,
            "route": route.name,
            "seed": int(seed),
            "duration_s": float(duration_s),
            "frame_dt": config.frame_dt,
            "physics_timestep": config.timestep,
            "rates_hz": {"frames": 1.0 / config.frame_dt, "odometry": 1.0 / (config.odometry_dt or config.frame_dt)},
            "config": to_dict(config),
            "software": software_versions(),
        }
        shapes = {n: sim.sensors.image_shape(n) for n in sim.camera_names}
        path = Path(out_dir) / (name or default_log_name(plan.name, seed, duration_s))
        path.parent.mkdir(parents=True, exist_ok=True)
        sweep_partials(path.parent)
        with LogWriter(path, meta, shapes, laser.beams if laser else None,
                       len(config.sensors.sonar.angles_deg) if config.sensors.sonar else None, overwrite=overwrite) as log:
            frame = sim.reset()
            log.write(frame)
            for i in range(total):
                v, w = driver.command(frame.pose, frame.laser, frame.collision, config.frame_dt)
                frame = sim.step(v, w)
                log.write(frame)
                if progress is not None:
                    progress(i + 1, total)
            log.meta["laps"] = driver.laps
            log.meta["collisions"] = driver.collisions
        return path
