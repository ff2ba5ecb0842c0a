"""``ratsim floor show FLOORPLAN --out plan.png``: draw a floor plan (built-in name or JSON file).

Rooms by kind with their names, walls, doors (green open, red shut at ``--t``), furniture,
places, people and every route with its direction. The plan is validated first, so the
command also checks a plan being edited (a problem is one line naming the file and field);
``--no-validate`` draws a plan that does not validate yet.
"""

from __future__ import annotations

import argparse
import math

from benchmarks.harness.errors import UsageError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("floor", help="floor-plan tools (show)", description="Floor-plan tools.")
    sub = p.add_subparsers(dest="floor_command", metavar="ACTION", required=True)
    show = sub.add_parser("show", help="draw a floor plan as a PNG", description=__doc__,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    show.add_argument("floorplan", metavar="FLOORPLAN", help="a built-in floor name (e.g. office_small) or a floor-plan JSON file")
    show.add_argument("--out", required=True, metavar="FILE.png", help="the picture to write")
    show.add_argument("--t", default="0", metavar="SECONDS", help="the time whose doors and people are drawn (default 0)")
    show.add_argument("--no-validate", action="store_true", help="draw without validating the plan first")
    show.set_defaults(run=run)
    return p


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from benchmarks.harness.fileio import check_output_file, save_figure_atomic
    from sim.floorplan import load_floorplan
    from sim.floorplot import plot_floorplan

    out = check_output_file(args.out, ".png", "a .png file")
    try:
        t = float(args.t)
    except ValueError:
        raise UsageError("must be a number of seconds", field="--t", value=args.t) from None
    if not (math.isfinite(t) and t >= 0):
        raise UsageError("must be a finite number of seconds >= 0", field="--t", value=args.t)
    plan = load_floorplan(args.floorplan, validate=not args.no_validate)
    xmin, ymin, xmax, ymax = plan.bounds
    width = min(16.0, max(6.0, 0.4 * (xmax - xmin)))
    fig, ax = plt.subplots(figsize=(width, max(3.0, width * (ymax - ymin + 1) / (xmax - xmin + 1))))
    try:
        plot_floorplan(plan, ax, t=t, routes=True)
        save_figure_atomic(fig, out)
    finally:
        plt.close(fig)
    print(out)
    return 0
