"""Lifelong figures (prints them): map size, cost per step and memory against simulated hours.

    python -m benchmarks.speed.map_growth [--hours 1.0] [--presets indoor,lifelong] [--seed 0]
        [--json FILE] [--prune-every-h H [--prune-radius M] [--retire | --no-retire]]

The whole RatSLAM stack (local view, pose cells, experience map) runs on one synthetic robot
driving one 24 m loop through a textured world again and again at 0.4 m/s, 10 frames a
second, with seeded odometry noise (a 1 % scale error per reading and 0.01 rad/s of turn-rate
noise) and sensor noise on every frame: the setting in which a map should stop growing (issue
27; the paper's robot ended eight days with about 1,000 templates and 1,500 experiences). Each
preset runs in a fresh process (its memory figures are its own); every tenth of the run it prints the simulated hours, templates, experiences,
links, the median CPU ms per step over that tenth (thread CPU time, so other processes on a
shared machine do not count) and the process's resident memory (RSS), and
at the end the cost ratio of the last tenth to the first (goal: at most 1.2). With
--prune-every-h the map is pruned (RatSLAM.prune_map) that often, and with --retire the templates
no experience refers to any more are retired (system.retire_templates; --no-retire: kept); live templates are printed beside all. Runs on one core
(BLAS threads = 1). It is a benchmark, not a test: the figures depend on the machine and its
load; the ratio within one run is the comparable figure.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks.harness.memory import rss_mb  # noqa: E402
from benchmarks.speed.local_view_speed import camera_view, textured_world  # noqa: E402
from ratslam.config import load_config  # noqa: E402
from ratslam.system import RatSLAM  # noqa: E402

FRAME_DT = 0.1          # s between frames
SPEED = 0.4             # m/s
LAP_FRAMES = 600        # frames per lap: a 24 m loop
WIDTH = 64              # camera columns


def lap_views(seed: int) -> np.ndarray:
    """The noise-free camera frame at each of a lap's frames (uint8, (LAP_FRAMES, 48, WIDTH))."""
    rng = np.random.default_rng(seed)
    world = textured_world(rng, 48, 4000)
    span = world.shape[1] - 2 * WIDTH
    return np.stack([camera_view(rng, world, (i / LAP_FRAMES) * span, WIDTH, 0.0) for i in range(LAP_FRAMES)])


def run(preset: str, hours: float, seed: int, views: np.ndarray, rows: int = 10, prune_every_h: float = 0.0,
        prune_radius: float | None = None, retire: bool | None = None) -> dict:
    """Drive the loop for ``hours`` of simulated time with ``preset``; figures every tenth. With
    ``prune_every_h`` the map is pruned to ``prune_radius`` (the preset's prune_radius_m when None)
    after every that many simulated hours (``retire``: system.retire_templates; None: the preset's)."""
    overrides = {} if retire is None else {"system": {"retire_templates": retire}}
    system = RatSLAM(load_config(preset, overrides=overrides))
    retire = system.config.system.retire_templates
    rng = np.random.default_rng(seed + 1)
    frames = max(rows, int(round(hours * 3600 / FRAME_DT)))
    prune_frames = int(round(prune_every_h * 3600 / FRAME_DT)) if prune_every_h > 0 else 0
    pruned = 0
    omega = 2 * math.pi / (LAP_FRAMES * FRAME_DT)
    step_ms = np.zeros(frames)
    table = []
    edges = np.linspace(0, frames, rows + 1).astype(int)
    for i in range(frames):
        noise = rng.normal(0.0, 0.02, views.shape[1:])
        image = np.clip(views[i % LAP_FRAMES] / 255.0 + noise, 0.0, 1.0)
        image = (image * 255).astype(np.uint8)
        v = SPEED * (1.0 + rng.normal(0.0, 0.01))
        w = omega + rng.normal(0.0, 0.01)
        t0 = time.thread_time()      # CPU time: other processes on a shared machine do not count
        system.on_odometry(v, w, FRAME_DT)
        system.on_image(image, (i + 1) * FRAME_DT)
        step_ms[i] = (time.thread_time() - t0) * 1e3
        if prune_frames and (i + 1) % prune_frames == 0:
            pruned += system.prune_map(prune_radius).removed
        if i + 1 in edges[1:]:
            k = int(np.searchsorted(edges, i + 1)) - 1
            table.append({"hours": (i + 1) * FRAME_DT / 3600, "templates": system.n_templates,
                          "templates_live": system.n_live_templates,
                          "experiences": system.n_experiences, "links": system.n_links,
                          "ms_per_step": float(np.median(step_ms[edges[k]:i + 1])), "rss_mb": rss_mb()})
    first, last = table[0]["ms_per_step"], table[-1]["ms_per_step"]
    return {"preset": preset, "frames": frames, "rows": table, "first_tenth_ms": first, "last_tenth_ms": last,
            "ratio": last / first if first > 0 else math.inf, "loop_closures": system.n_loop_closures,
            "prune_every_h": prune_every_h, "retire": retire, "pruned_experiences": pruned,
            "mean_ms_per_step": float(step_ms.mean())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hours", type=float, default=1.0, help="simulated hours per preset (default 1)")
    p.add_argument("--presets", default="indoor,lifelong", help="comma-separated presets (default indoor,lifelong)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    p.add_argument("--prune-every-h", type=float, default=0.0,
                   help="prune the map (RatSLAM.prune_map) after every this many simulated hours (default 0: never)")
    p.add_argument("--prune-radius", type=float, default=None,
                   help="radius of those prunes in m (default: the preset's prune_radius_m)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--retire", dest="retire", action="store_true", default=None,
                       help="retire templates no experience refers to after each prune (system.retire_templates)")
    group.add_argument("--no-retire", dest="retire", action="store_false",
                       help="keep every template matched after a prune (default: the preset's setting)")
    p.add_argument("--quiet", action="store_true", help=argparse.SUPPRESS)   # a child run: JSON only
    args = p.parse_args(argv)
    if not (math.isfinite(args.hours) and args.hours > 0):
        p.error(f"--hours must be > 0 (got {args.hours})")
    if not (math.isfinite(args.prune_every_h) and args.prune_every_h >= 0):
        p.error(f"--prune-every-h must be >= 0 (got {args.prune_every_h})")
    if args.prune_radius is not None and not (math.isfinite(args.prune_radius) and args.prune_radius > 0):
        p.error(f"--prune-radius must be > 0 (got {args.prune_radius})")
    prune = {"prune_every_h": args.prune_every_h, "prune_radius": args.prune_radius, "retire": args.retire}
    presets = [name.strip() for name in args.presets.split(",") if name.strip()]
    if len(presets) == 1:
        results = [run(presets[0], args.hours, args.seed, lap_views(args.seed), **prune)]
    else:
        # one fresh process per preset, so each one's memory figures are its own
        import subprocess
        import tempfile

        results = []
        with tempfile.TemporaryDirectory(prefix="map_growth_") as tmp:
            for name in presets:
                out = Path(tmp) / f"{name}.json"
                subprocess.run([sys.executable, "-m", "benchmarks.speed.map_growth", "--hours", str(args.hours),
                                "--presets", name, "--seed", str(args.seed), "--json", str(out), "--quiet",
                                "--prune-every-h", str(args.prune_every_h)]
                               + ([] if args.prune_radius is None else ["--prune-radius", str(args.prune_radius)])
                               + ({True: ["--retire"], False: ["--no-retire"]}.get(args.retire, [])),
                               check=True)
                results.extend(json.loads(out.read_text())["results"])
    if args.quiet:
        _write(args, results)
        return 0
    print(f"map growth: one 24 m loop at {SPEED} m/s, {1 / FRAME_DT:.0f} frames/s, {args.hours} h per preset, "
          f"seed {args.seed}, one core, one process per preset")
    for r in results:
        pruning = (f", pruned every {r['prune_every_h']} h ({r['pruned_experiences']} experiences merged), "
                   f"retirement {'on' if r['retire'] else 'off'}") if r["prune_every_h"] else ""
        print(f"\npreset {r['preset']}: {r['frames']} frames, {r['loop_closures']} loop closures{pruning}")
        print(f"  {'hours':>6} {'templates':>9} {'live':>6} {'experiences':>11} {'links':>7} {'CPU ms':>8} {'RSS MB':>7}")
        for row in r["rows"]:
            print(f"  {row['hours']:6.2f} {row['templates']:9d} {row['templates_live']:6d} {row['experiences']:11d} "
                  f"{row['links']:7d} "
                  f"{row['ms_per_step']:8.3f} {row['rss_mb']:7.1f}")
        verdict = "OK" if r["ratio"] <= 1.2 else "ABOVE"
        print(f"  CPU ms per step, last tenth / first tenth: {r['last_tenth_ms']:.3f} / {r['first_tenth_ms']:.3f} = "
              f"{r['ratio']:.2f} (goal <= 1.2: {verdict}); mean over the run {r['mean_ms_per_step']:.3f}")
    print(f"  machine load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    _write(args, results)
    return 0


def _write(args, results: list[dict]) -> None:
    if args.json:
        from ratslam.atomic import atomic_open

        with atomic_open(Path(args.json), "w") as fh:
            json.dump({"hours": args.hours, "seed": args.seed, "results": results}, fh, indent=1)


if __name__ == "__main__":
    sys.exit(main())
