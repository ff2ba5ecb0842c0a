"""``ratsim record FLOORPLAN --out DIR --duration SECONDS --seed N``: log a guided tour."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from benchmarks.harness.errors import UsageError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("record", help="drive a floor's guided tour and write a sensor log",
                              description="Drive FLOORPLAN's tour route (repeated as needed) and write a log directory.")
    p.add_argument("floorplan", help="built-in floor name (e.g. office_small) or a floor-plan JSON file; or a suburb "
                                     "(built-in 'suburb' or a ratsim-suburb/1 file): a car drives its covering route "
                                     "with one roof camera and no wheel odometry")
    p.add_argument("--out", required=True, help="folder to put the log directory in")
    p.add_argument("--duration", default="60", help="simulated seconds to record (default 60)")
    p.add_argument("--seed", default="0", help="episode seed, a non-negative integer (noise, furniture displacement)")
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
    duration = parse_duration(args.duration)
    seed = parse_seed(args.seed)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError("is a file: --out names the folder the log directory goes into", field="--out", value=args.out)
    if _is_suburb(args.floorplan):
        return _record_suburb(args, duration, seed)
    config = replace(SimConfig(), sensors=sensors_from_names(names))
    total = int(round(duration / config.frame_dt))
    if total < 1:
        raise UsageError(f"shorter than one frame ({config.frame_dt:g} s)", field="--duration", value=args.duration)
    with tqdm(total=total, unit="frame", disable=args.no_progress, desc=f"record {args.floorplan}") as bar:
        path = record(args.floorplan, args.out, duration, seed, config, name=args.name,
                      overwrite=args.overwrite, progress=lambda done, _total: bar.update(1))
    print(path)
    return 0


def _is_suburb(source: str) -> bool:
    """A built-in suburb's name, or a JSON file in the suburb format."""
    import json

    from sim.suburb import SUBURB_FORMAT, builtin_suburbs

    if source in builtin_suburbs():
        return True
    path = Path(source)
    if path.suffix.lower() != ".json" or not path.is_file():
        return False
    try:
        return json.loads(path.read_text()).get("format") == SUBURB_FORMAT
    except (ValueError, AttributeError, OSError):
        return False


def _record_suburb(args, duration: float, seed: int) -> int:
    from tqdm import tqdm

    from sim.suburb_recorder import record_suburb

    total = int(round(duration / 0.1))
    if total < 1:
        raise UsageError("shorter than one frame (0.1 s)", field="--duration", value=args.duration)
    with tqdm(total=total, unit="frame", disable=args.no_progress, desc=f"record {args.floorplan}") as bar:
        path = record_suburb(args.floorplan, args.out, duration, seed, name=args.name, overwrite=args.overwrite,
                             progress=lambda done, _total: bar.update(1))
    print(path)
    return 0


def parse_duration(text: str) -> float:
    """``--duration``: a finite positive number of seconds."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise UsageError("must be a number of seconds", field="--duration", value=text) from None
    if not (math.isfinite(value) and value > 0):
        raise UsageError("must be a finite positive number of seconds", field="--duration", value=text)
    return value


def parse_seed(text: str) -> int:
    """``--seed``: a non-negative integer (numpy's seed sequences take no negatives)."""
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise UsageError("must be a non-negative integer", field="--seed", value=text) from None
    if value < 0:
        raise UsageError("must be a non-negative integer", field="--seed", value=value)
    return value
