"""Per-frame cost of this tree's RatSLAM against another checkout's, side by side (prints figures).

    python -m benchmarks.speed.frame_ratio --baseline DIR --log LOG_DIR [--frames 3000]
        [--rounds 3] [--dims 30x30x36] [--preset indoor]

Machines differ by 2-3x and a shared one changes speed from minute to minute, so a speed-up is
a ratio measured in one sitting: each round runs the same log through the whole stack once
with ``ratslam`` from ``--baseline`` (a checkout of the older commit, e.g. made with
``git worktree add /tmp/wt_c61996c c61996c``) and once with this tree's, in fresh processes,
alternating; each stage's time is thread CPU time (other processes do not count). It prints
the fastest round of each side by stage, the ratios, and whether the two final maps
(experience poses and links, the pose-cell state) are identical. Runs on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

STAGES = ("local_view", "pose_cells", "experience_map")
HERE = Path(__file__).resolve()
TREE = HERE.parents[2]


def child(log: str, frames: int, dims: str, preset: str, out: str) -> None:
    """Run the stack (whichever ``ratslam`` is first on the path) and write timings and the map."""
    import time
    import types

    import numpy as np

    import ratslam
    import ratslam.system as system_module
    from ratslam.config import load_config
    from ratslam.system import RatSLAM
    from sim.logs import LogReader

    system_module._time = types.SimpleNamespace(perf_counter=time.thread_time)  # stage times in CPU time
    nx, ny, nt = (int(v) for v in dims.split("x"))
    data = []
    for i, f in enumerate(LogReader(log, verify=False)):
        if i >= frames:
            break
        data.append((float(f.t), f.images["forward"].copy(), f.odometry))
    s = RatSLAM(load_config(preset, overrides={"pose_cells": {"dim_x": nx, "dim_y": ny, "dim_th": nt}}))
    last = None
    for t, image, odometry in data:
        for ot, v, omega in odometry:
            if last is not None and ot > last:
                s.on_odometry(v, omega, ot - last)
            last = ot
        s.on_image(image, t)
    stages = s.stage_ms()
    warm = slice(20, None)
    em = s.experience_map
    links = em.links()
    np.savez(out + ".npz", poses=em.poses, cells=em.cells, templates=em.templates,
             activity=s.pose_cells.activity, best=np.array(s.pose_cells.best),
             **{f"link_{k}": v for k, v in links.items()})
    figures = {k: float(np.mean(stages[k][warm])) for k in STAGES}
    figures["frame"] = float(np.mean(s.frame_ms()[warm]))
    figures["ratslam"] = str(Path(ratslam.__file__).resolve().parents[1])
    figures["experiences"] = em.n_experiences
    Path(out + ".json").write_text(json.dumps(figures))


def run_side(tree: Path, args, out: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    subprocess.run([sys.executable, str(HERE), "--child", "--log", args.log, "--frames", str(args.frames),
                    "--dims", args.dims, "--preset", args.preset, "--out", out], env=env, check=True)
    return json.loads(Path(out + ".json").read_text())


def same_maps(a: str, b: str) -> tuple[bool, float]:
    import numpy as np

    x, y = np.load(a + ".npz"), np.load(b + ".npz")
    if set(x.files) != set(y.files):
        return False, float("inf")
    worst = 0.0
    for k in x.files:
        if x[k].shape != y[k].shape:
            return False, float("inf")
        if x[k].size:
            worst = max(worst, float(np.max(np.abs(x[k].astype(float) - y[k].astype(float)))))
    return worst == 0.0, worst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--baseline", help="a checkout of the commit to compare with")
    p.add_argument("--log", required=True, help="a ratsim log directory (forward camera)")
    p.add_argument("--frames", type=int, default=3000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--dims", default="30x30x36", help="pose cells x'x y' x theta' (default 30x30x36)")
    p.add_argument("--preset", default="indoor")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        child(args.log, args.frames, args.dims, args.preset, args.out)
        return 0
    if not args.baseline or not (Path(args.baseline) / "ratslam").is_dir():
        p.error(f"--baseline must be a checkout with a ratslam/ folder (got {args.baseline})")
    if args.rounds < 1 or args.frames < 40:
        p.error("--rounds must be >= 1 and --frames >= 40")
    sides = {"baseline": Path(args.baseline).resolve(), "this tree": TREE}
    best: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="frame_ratio_") as tmp:
        for r in range(args.rounds):
            for name, tree in sides.items():
                fig = run_side(tree, args, os.path.join(tmp, name.replace(" ", "_")))
                print(f"round {r + 1} {name:9s} ({fig['ratslam']}): " + ", ".join(
                    f"{k} {fig[k]:.3f}" for k in STAGES + ("frame",)) + " CPU ms per frame")
                if name not in best or fig["frame"] < best[name]["frame"]:
                    best[name] = fig
        identical, worst = same_maps(os.path.join(tmp, "baseline"), os.path.join(tmp, "this_tree"))
    b, t = best["baseline"], best["this tree"]
    print(f"\nfastest round of {args.rounds}, {args.frames} frames of {args.log}, {args.dims}, preset {args.preset}:")
    for k in STAGES + ("frame",):
        ratio = t[k] / b[k] if b[k] > 0 else float("nan")
        print(f"  {k:15s} baseline {b[k]:.3f} ms   this tree {t[k]:.3f} ms   ratio {ratio:.2f}")
    print(f"  final maps identical: {identical} (largest difference {worst:.3g}; "
          f"{b['experiences']} vs {t['experiences']} experiences)")
    print(f"  machine load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
