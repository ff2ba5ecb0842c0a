"""``ratsim trace RUN_DIR --delivery N``: what happened in one delivery of a traced delivery run.

The run folder is one written by ``python -m benchmarks.kinds.delivery --trace`` (``trace.npz``
beside ``deliveries.json``), or one day's folder of ``office-delivery-days`` run with the
parameter ``trace`` (``OUT/episodes/.../day-NN``: ``trace.npz`` beside ``day.json``). Prints a
table, one row every ``--every`` seconds: where the robot truly was, how far its map pose was
from there (a lost laser track shows as a growing error), the nearest walker, and the
navigator's stalls, link failures and blocked zones. ``--plot FILE`` also draws the delivery over the floor plan.
``--local FILE --at T1,T2,...`` draws the local planner's view T seconds into the delivery
(its laser grid, local path, map route, blocked zones), from the ``inspect_N.npz`` that
``python -m benchmarks.kinds.delivery --inspect N`` wrote. Without ``--delivery``, lists the run's
failed deliveries.
"""

from __future__ import annotations

import argparse

from benchmarks.harness.errors import UsageError


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("trace", help="explain one delivery of a traced delivery run", description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder of a run made with python -m benchmarks.kinds.delivery --trace, "
                        "or a day's folder of office-delivery-days run with trace")
    parser.add_argument("--delivery", type=int, default=None, metavar="N", help="the delivery's index (0-based)")
    parser.add_argument("--every", type=float, default=5.0, metavar="S", help="seconds per table row (default 5)")
    parser.add_argument("--plot", default=None, metavar="FILE", help="also draw the delivery into this PNG")
    parser.add_argument("--floor", default=None, metavar="NAME",
                        help="the floor to draw under it (default: the one deliveries.json names)")
    parser.add_argument("--local", default=None, metavar="FILE",
                        help="also draw the local planner's view at the --at times into this PNG (needs inspect_N.npz)")
    parser.add_argument("--at", default=None, metavar="T1,T2,...", help="seconds into the delivery, for --local")
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from benchmarks.diagnostics.delivery_trace import delivery_rows, load_run, plot_delivery_trace, summarise

    trace, record = load_run(args.run_dir)
    deliveries = record["deliveries"]
    if args.delivery is None:
        failed = [r for r in deliveries if not r["success"]]
        print(f"{len(deliveries) - len(failed)} / {len(deliveries)} delivered" + ("; failed:" if failed else ""))
        for r in failed:
            print(f"  {r['index']}: to {r['goal']}, {r['reason']}, {r['final_distance_m']:.1f} m short")
        return 0
    if not args.every > 0:
        raise UsageError("must be a positive number of seconds", field="--every", value=args.every)
    inspection = times = None
    if args.local:  # refused before anything is printed: no such file, no such times
        from pathlib import Path

        from benchmarks.diagnostics.delivery_inspect import load_inspection, steps_at

        times = _times(args.at)
        inspection = load_inspection(Path(args.run_dir) / f"inspect_{args.delivery}.npz")
        steps_at(inspection, times)
    delivery_rows(trace, args.delivery)  # an unknown delivery is refused before anything is printed
    rec = next((r for r in deliveries if r["index"] == args.delivery), None)
    if rec is not None:
        verdict = "delivered" if rec["success"] else f"failed: {rec['reason']}"
        print(f"delivery {args.delivery} to {rec['goal']}: {verdict}, {rec['time_s']:.0f} s, "
              f"doors shut at the end: {', '.join(rec['doors_shut']) or 'none'}")
    rows = summarise(trace, record, args.delivery, args.every)
    keys = list(rows[0])
    widths = [max(len(k), *(len(str(r[k])) for r in rows)) for k in keys]
    print("  ".join(k.rjust(w) for k, w in zip(keys, widths)))
    for r in rows:
        print("  ".join(str(r[k]).rjust(w) for k, w in zip(keys, widths)))
    if args.plot:
        print(f"plot: {plot_delivery_trace(trace, record, args.delivery, args.plot, _plan(args, record))}")
    if inspection is not None:
        from benchmarks.diagnostics.delivery_inspect import odometry_to_world, plot_local_views
        from benchmarks.diagnostics.delivery_trace import map_to_world

        frames = odometry_to_world(inspection, trace, *map_to_world(trace, record))
        print(f"local views: {plot_local_views(inspection, times, args.local, frames=frames, plan=_plan(args, record))}")
    return 0


def _plan(args: argparse.Namespace, record: dict):
    """The floor to draw under the plots: ``--floor``, else the one the run names, else none."""
    if args.floor or record.get("floor"):
        from sim.floorplan import load_floorplan

        return load_floorplan(args.floor or record["floor"])
    if record.get("floor_seed") is not None:
        from sim.floorgen import generate_floorplan

        return generate_floorplan(int(record["floor_seed"]))
    return None


def _times(text: str | None) -> list[float]:
    """``--at``'s comma-separated seconds; UsageError naming the flag when absent or not numbers."""
    if not text:
        raise UsageError("--local needs the times to draw", field="--at", value=text)
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError("not comma-separated seconds", field="--at", value=text) from None
