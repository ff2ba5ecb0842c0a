"""``ratsim record FLOORPLAN --out DIR --duration SECONDS --seed N``: log a guided tour."""

from __future__ import annotations

import argparse

from benchmarks.errors import UsageError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("record", help="drive a floor's guided tour and write a sensor log",
                              description="Drive FLOORPLAN's tour route (repeated as needed) and write a log directory.")
    p.add_argument("floorplan", help="built-in floor name (e.g. office_small) or a floor-plan JSON file")
    p.add_argument("--out", required=True, help="folder to put the log directory in")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds to record (default 60)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (noise, furniture displacement)")
    p.add_argument("--sensors", default="forward,panorama,laser",
                   help="comma-separated sensors: forward, panorama, ptz, laser, sonar (default forward,panorama,laser)")
    p.add_argument("--name", default=None, help="log directory name (default <floor>_seed<N>_<duration>s)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing log of that name")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from dataclasses import replace

    from tqdm import tqdm

    from sim.config import SimConfig, sensors_from_names
    from sim.recorder import record

    names = [s.strip() for s in args.sensors.split(",") if s.strip()]
    if not names:
        raise UsageError("at least one sensor is needed", field="--sensors", value=args.sensors)
    if args.duration <= 0:
        raise UsageError("duration must be positive", field="--duration", value=args.duration)
    config = replace(SimConfig(), sensors=sensors_from_names(names))
    total = int(round(args.duration / config.frame_dt))
    with tqdm(total=total, unit="frame", disable=args.no_progress, desc=f"record {args.floorplan}") as bar:
        path = record(args.floorplan, args.out, args.duration, args.seed, config, name=args.name,
                      overwrite=args.overwrite, progress=lambda done, _total: bar.update(1))
    print(path)
    return 0
