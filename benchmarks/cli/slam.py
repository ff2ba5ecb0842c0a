"""``ratsim slam SOURCE --out DIR [--preset NAME] [--config FILE]``: run RatSLAM over recorded data.

SOURCE is a simulator log directory, a video file or an image folder. Videos and folders take
``--odometry t,v,omega.csv`` (wheel odometry) or, without it, use visual odometry, and an
optional ``--groundtruth`` TUM file for the accuracy metrics.
"""

from __future__ import annotations

import argparse
import json


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("slam", help="run the RatSLAM stack over a log, a video or an image folder",
                              description="Run RatSLAM over SOURCE and write metrics.json, trajectory.tum, "
                                          "experience_map.json and map.png to --out.")
    p.add_argument("source", metavar="LOG_DIR", help="a ratsim log directory, a video file or an image folder")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--preset", default="indoor", help="preset name (indoor, panoramic, camera_only) or JSON file")
    p.add_argument("--config", default=None, help="JSON file overriding the preset ({section: {field: value}})")
    p.add_argument("--odometry", default=None, help="video/folder: odometry CSV with header t,v,omega")
    p.add_argument("--groundtruth", default=None, help="video/folder: ground-truth TUM file")
    p.add_argument("--fps", type=float, default=None, help="video/folder: frame rate (default: the video's, or 10)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from benchmarks.slam_job import run_slam

    kwargs = {"preset": args.preset, "config_file": args.config, "progress": not args.no_progress}
    kwargs.update(odometry_csv=args.odometry, groundtruth=args.groundtruth, fps=args.fps)
    metrics = run_slam(args.source, args.out, **kwargs)
    print(json.dumps(metrics, indent=2, sort_keys=True, default=str))
    return 0
