"""``ratsim slam SOURCE --out DIR [--preset NAME] [--config FILE]``: run RatSLAM over recorded data.

SOURCE is a simulator log directory (or the folder ``ratsim record --out`` wrote it into, when
it holds one log), a video file or an image folder. Logs are checked against their SHA-256
sums first (``--no-verify`` skips that). Videos and folders take ``--odometry t,v,omega.csv``
(wheel odometry, covering the images' time span) or, without it, run the camera_only preset
(visual odometry), and an optional ``--groundtruth`` TUM file for the accuracy metrics.

Calibrating visual odometry for another camera: drive a known distance D metres, run
``ratsim slam VIDEO --out DIR`` and read ``vo_distance_m`` in DIR/metrics.json; then pass
``--vo-scale D/vo_distance_m`` on every run with that camera.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("slam", help="run the RatSLAM stack over a log, a video or an image folder",
                              description="Run RatSLAM over SOURCE and write metrics.json, trajectory.tum, "
                                          "experience_map.json and map.png to --out.",
                              epilog=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="LOG_DIR", help="a ratsim log directory, a video file or an image folder")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--preset", default=None,
                   help="preset name (indoor, panoramic, camera_only) or JSON file (default: indoor for logs and "
                        "with --odometry, camera_only for videos and folders without it)")
    p.add_argument("--config", default=None, help="JSON file overriding the preset ({section: {field: value}})")
    p.add_argument("--odometry", default=None, help="video/folder: odometry CSV with header t,v,omega")
    p.add_argument("--groundtruth", default=None, help="video/folder: ground-truth TUM file")
    p.add_argument("--fps", type=float, default=None, help="video/folder: frame rate (default: the video's, or 10)")
    p.add_argument("--vo-scale", type=float, default=None, metavar="FACTOR",
                   help="multiply visual odometry's distance scale (calibration: known distance / vo_distance_m)")
    p.add_argument("--native-size", action="store_true",
                   help="video/folder: keep the frames' size (default: scaled to 48 rows, the presets' camera)")
    p.add_argument("--no-verify", action="store_true", help="log: skip the SHA-256 check of its files")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from benchmarks.kinds.slam_job import MEDIA_ROWS, check_fps, resolve_source, run_slam

    from ratslam.config import load_config

    check_fps(args.fps)
    load_config(args.preset or "indoor", args.config)  # a bad preset or config file: said before the source is read
    source, note = resolve_source(args.source)
    if note:
        print(f"ratsim slam: {note}", file=sys.stderr)
    kwargs = {"preset": args.preset, "config_file": args.config, "progress": not args.no_progress,
              "vo_scale": args.vo_scale, "verify": not args.no_verify,
              "rows": None if args.native_size else MEDIA_ROWS}
    kwargs.update(odometry_csv=args.odometry, groundtruth=args.groundtruth, fps=args.fps)
    metrics = run_slam(source, args.out, **kwargs)
    print(json.dumps(metrics, indent=2, sort_keys=True, default=str))
    return 0
