"""Record a car's drive through a suburb into the ``ratsim-log/1`` format (camera only).

The car drives the suburb's covering route (:func:`sim.suburb.covering_route`, repeated as
needed) with :mod:`sim.car`'s speed profile; every ``frame_dt`` the roof camera's image
and the ground-truth pose are written. There is no wheel odometry: the log says so
(``meta["odometry"]`` false) and has no ``odometry.csv``; the mapping runs on the images
(visual odometry), as the paper's suburb experiment did.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable

import numpy as np

from sim.errors import ConfigError


def record_suburb(suburb, out_dir: str | os.PathLike, duration_s: float | None = None, seed: int = 0,
                  camera=None, car=None, frame_dt: float = 0.1, name: str | None = None, overwrite: bool = False,
                  progress: Callable[[int, int], None] | None = None, route: tuple[str, ...] | None = None,
                  roads=None) -> Path:
    """Drive ``suburb`` (a :class:`sim.suburb.Suburb` or a built-in name) along ``route``
    (junction ids; None: the covering route) for ``duration_s`` simulated seconds (None: the
    route once) and write the log; returns its path."""
    from sim.car import CarConfig, drive, drive_path
    from sim.frame import SensorFrame
    from sim.logs import LogWriter, software_versions, sweep_partials
    from sim.suburb import covering_route, load_suburb
    from sim.suburb_world import RoofCameraConfig, SuburbCamera

    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("seed must be a non-negative integer", field="seed", value=seed)
    if duration_s is not None and not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
                                       and duration_s > 0):
        raise ConfigError("duration must be a positive number of seconds", field="duration_s", value=duration_s)
    if not (isinstance(frame_dt, (int, float)) and math.isfinite(frame_dt) and frame_dt > 0):
        raise ConfigError("must be a positive number of seconds", field="frame_dt", value=frame_dt)
    if isinstance(suburb, str):
        suburb = load_suburb(suburb)
    camera = camera or RoofCameraConfig()
    car = car or CarConfig()
    route = covering_route(suburb) if route is None else tuple(route)
    path = drive_path(suburb, route, car)
    t, poses, _speed = drive(path, car, frame_dt)
    if duration_s is not None:
        laps = int(math.ceil(duration_s / max(float(t[-1]), frame_dt)))
        if laps > 1:  # drive the route again (the car is back where it began)
            t = np.concatenate([t + k * (t[-1] + frame_dt) for k in range(laps)])
            poses = np.tile(poses, (laps, 1))
        n = int(round(duration_s / frame_dt))
        t, poses = t[:n], poses[:n]
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError("is a file, not a folder for the log directory", file=out, field="out_dir")
    seconds = f"{duration_s:g}" if duration_s is not None else f"{t[-1]:.0f}"
    log_path = out / (name or f"{suburb.name}_seed{seed}_{seconds}s")
    out.mkdir(parents=True, exist_ok=True)
    sweep_partials(out)
    meta = {"suburb": suburb.name, "route": "covering" if route == covering_route(suburb) else list(route), "seed": int(seed), "duration_s": float(len(t) * frame_dt),
            "frame_dt": float(frame_dt), "rates_hz": {"frames": 1.0 / frame_dt},
            "config": {"camera": {k: getattr(camera, k) for k in camera.__dataclass_fields__},
                       "car": {k: getattr(car, k) for k in car.__dataclass_fields__}},
            "route_length_m": float(path.length_m), "software": software_versions()}
    shape = (camera.height, camera.width) if camera.grayscale else (camera.height, camera.width, 3)
    with SuburbCamera(suburb, camera, seed, roads=roads) as cam, LogWriter(log_path, meta, {"forward": shape}, overwrite=overwrite,
                                                               odometry=False) as log:
        for i in range(len(t)):
            x, y, th = poses[i]
            # no odometry: v and omega are NaN (nothing measured them), the pose is ground truth
            log.write(SensorFrame(t=float(t[i]), dt=float(frame_dt), v=math.nan, omega=math.nan,
                                  images={"forward": cam.image((x, y, th))}, x=float(x), y=float(y), theta=float(th)))
            if progress is not None:
                progress(i + 1, len(t))
    return log_path
