"""Local view matching speed against the number of stored templates (prints figures).

    python -m benchmarks.speed.local_view_speed [--max-templates 10000] [--queries 60]
        [--agreement 200] [--threads 1] [--plot FILE.png]

For each matcher (SAD 24x18 with +-4 column shifts and its prefilter, the same SAD
searched exhaustively, the FFT panoramic matcher at 64x16 with and without its
low-frequency prefilter, scanline profiles of 64 columns) it fills the store with templates from a synthetic route, then times
``on_image`` on noisy revisits at several store sizes: median milliseconds per frame,
with the fastest frame beside it (the cost without other processes' interference) and the
preprocessing (crop, downsample, normalise) share. It prints memory
per template and checks, on revisits of the largest store, that the prefilter picks the
same template (and the same new/known decision) as exhaustive search.

Targets (issue 3): <= 5 ms per frame at 10,000 templates for SAD with shift matching; the
C++ OpenRatSLAM linear scan takes ~35 ms there (~3.5 us per template). Runs on one core
(BLAS threads = 1) unless ``--threads`` says otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from scipy import ndimage

from ratslam.local_view import LocalViewCells, LocalViewConfig

THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
CAMERA_SHAPE = (120, 160)  # forward camera frame (rows, columns) fed to the SAD/scanline matchers
PANORAMA_SHAPE = (64, 256)


def textured_world(rng: np.random.Generator, rows: int, columns: int, wrap: bool = False) -> np.ndarray:
    """A wide smooth random scene in [0, 1]: features at several scales, like walls and furniture."""
    fine = ndimage.gaussian_filter(rng.random((rows, columns)), 2.0, mode="wrap" if wrap else "reflect")
    coarse = ndimage.gaussian_filter(rng.random((rows, columns)), (rows / 8, 12.0),
                                     mode="wrap" if wrap else "reflect")
    img = 0.6 * (fine - fine.mean()) / fine.std() + (coarse - coarse.mean()) / coarse.std()
    return (img - img.min()) / (img.max() - img.min())


def camera_view(rng: np.random.Generator, world: np.ndarray, x: float, width: int,
                noise: float, zoom: float = 1.0, gain: float = 1.0) -> np.ndarray:
    """A uint8 camera frame of ``world`` at column ``x``: zoomed (forward motion), gain, noise."""
    rows = world.shape[0]
    span = width / zoom
    cols = np.clip(x + (np.arange(width) + 0.5) / width * span, 0, world.shape[1] - 1)
    ys = np.clip(rows / 2 + (np.arange(rows) - rows / 2) / zoom, 0, rows - 1)
    frame = ndimage.map_coordinates(world, np.meshgrid(ys, cols, indexing="ij"), order=1)
    frame = np.clip(frame * gain + rng.normal(0.0, noise, frame.shape), 0.0, 1.0)
    return (frame * 255).astype(np.uint8)


def route_frames(rng: np.random.Generator, n: int, world: np.ndarray, width: int, spacing: float,
                 jitter: float, noise: float) -> list[np.ndarray]:
    """Frames along a route through ``world``; revisits use jitter (pose) and zoom (distance)."""
    xs = np.arange(n) * spacing + rng.uniform(-jitter, jitter, n)
    xs = np.clip(xs, 0, world.shape[1] - width - 1)
    zooms = 1.0 + rng.uniform(-0.04, 0.04, n) * (jitter > 0)
    gains = rng.uniform(0.8, 1.2, n)
    return [camera_view(rng, world, x, width, noise, z, g) for x, z, g in zip(xs, zooms, gains)]


def panorama(rng: np.random.Generator, place: np.ndarray, noise: float) -> np.ndarray:
    """A panoramic frame of a place: its 360-degree strip, randomly rotated, with sensor noise."""
    strip = np.roll(place, int(rng.integers(0, place.shape[1])), axis=1)
    return (np.clip(strip + rng.normal(0.0, noise, strip.shape), 0, 1) * 255).astype(np.uint8)


def filled(config: LocalViewConfig, frames: list[np.ndarray], n: int) -> LocalViewCells:
    """A store holding the templates of the first ``n`` route frames (learnt without matching)."""
    source = LocalViewCells(config)
    templates = np.stack([source.preprocess(f) for f in frames[:n]])
    cells = LocalViewCells(config)
    cells.load_state_dict({**source.state_dict(), "templates": templates})
    return cells


def time_frames(cells: LocalViewCells, queries: list[np.ndarray]) -> tuple[float, float, float]:
    """Median and fastest total ms per frame, and median preprocessing ms.

    The store is restored after a frame that learnt a template, so its size stays fixed.
    The fastest frame shows the cost without interference from other processes.
    """
    state = cells.state_dict()
    total, prep = [], []
    for q in queries:
        t0 = time.perf_counter()
        cells.preprocess(q)
        t1 = time.perf_counter()
        match = cells.on_image(q)
        t2 = time.perf_counter()
        total.append(t2 - t1)
        prep.append(t1 - t0)
        if match.is_new:  # keep the store size fixed for the next timing
            cells.load_state_dict(state)
    return 1e3 * float(np.median(total)), 1e3 * float(np.min(total)), 1e3 * float(np.median(prep))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.speed.local_view_speed", description=__doc__.split("\n")[0])
    parser.add_argument("--max-templates", type=int, default=10_000)
    parser.add_argument("--queries", type=int, default=60, help="timed frames per store size")
    parser.add_argument("--agreement", type=int, default=200, help="revisits checked against exhaustive search")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (the issue measures one core)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", default=None, help="write ms/frame vs templates to this PNG")
    args = parser.parse_args(argv)
    wanted = str(args.threads)
    if any(os.environ.get(v) != wanted for v in THREAD_VARS):
        env = {**os.environ, **{v: wanted for v in THREAD_VARS}}
        argv = sys.argv[1:] if argv is None else argv
        os.execve(sys.executable, [sys.executable, "-m", "benchmarks.speed.local_view_speed", *argv], env)

    rng = np.random.default_rng(args.seed)
    n_max = args.max_templates
    sizes = [s for s in (100, 1000, 2000, 5000, 10_000, 20_000) if s < n_max] + [n_max]
    width = CAMERA_SHAPE[1]
    spacing = 12.0
    world = textured_world(rng, CAMERA_SHAPE[0], int(n_max * spacing + 2 * width))
    print(f"building {n_max} route frames ({CAMERA_SHAPE[1]}x{CAMERA_SHAPE[0]} uint8) ...", flush=True)
    first_lap = route_frames(rng, n_max, world, width, spacing, 0.0, 0.02)
    revisit_idx = np.sort(rng.choice(n_max, max(args.queries, args.agreement), replace=False))
    revisit_x = revisit_idx * spacing + rng.uniform(-6, 6, revisit_idx.size)
    revisit_frames = [camera_view(rng, world, x, width, 0.04, 1.0 + rng.uniform(-0.04, 0.04),
                                  rng.uniform(0.8, 1.2)) for x in revisit_x]
    places = [textured_world(rng, *PANORAMA_SHAPE, wrap=True) for _ in range(n_max)]
    pano_places = [panorama(rng, place, 0.0) for place in places]

    setups = {
        "sad 24x18 +-4 prefilter": (LocalViewConfig(matcher="sad"), first_lap),
        "sad 24x18 +-4 exhaustive": (LocalViewConfig(matcher="sad", prefilter_candidates=0), first_lap),
        "fft 64x16 panoramic": (LocalViewConfig(matcher="fft", template_width=64, template_height=16,
                                                fov_deg=360.0), pano_places),
        "fft 64x16 exhaustive": (LocalViewConfig(matcher="fft", template_width=64, template_height=16,
                                                 fov_deg=360.0, prefilter_candidates=0), pano_places),
        "scanline 64 +-6": (LocalViewConfig(matcher="scanline", template_width=64, shift_max=6), first_lap),
    }
    results: dict[str, list[tuple[int, float, float, float]]] = {}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nms per frame, median / fastest of {args.queries} (matching + preprocessing) vs stored "
          f"templates; BLAS threads={args.threads}, load average {load:.1f} on {os.cpu_count()} CPUs")
    print(f"{'matcher':28s} " + " ".join(f"{s:>13d}" for s in sizes) + "   bytes/template")
    for name, (config, frames) in setups.items():
        row = []
        if name.startswith("fft"):
            queries = [panorama(rng, places[int(i)], 0.04) for i in revisit_idx[:args.queries]]
        else:
            queries = revisit_frames[:args.queries]
        cells = None
        for size in sizes:
            if "exhaustive" in name and size > 2000 and size != n_max:
                row.append((size, float("nan"), float("nan"), float("nan")))
                continue
            cells = filled(config, frames, size)
            qs = queries if "exhaustive" not in name else queries[:max(5, args.queries // 6)]
            row.append((size,) + time_frames(cells, qs))
        results[name] = row
        memory = cells.bytes_per_template() if cells is not None else 0
        print(f"{name:28s} " + " ".join(f"{t:6.2f} /{f:5.2f}" for _, t, f, _ in row) + f"   {memory}",
              flush=True)
    print(f"{'(sad preprocessing, median)':28s} "
          + " ".join(f"{p:13.2f}" for _, _, _, p in results["sad 24x18 +-4 prefilter"]))
    print("peers: OpenRatSLAM C++ linear scan ~3.5 us/template (~35 ms at 10,000); target <= 5 ms at 10,000")

    # prefilter agreement with exhaustive search on revisits of the full store
    config = setups["sad 24x18 +-4 prefilter"][0]
    fast = filled(config, first_lap, n_max)
    exact = filled(LocalViewConfig(matcher="sad", prefilter_candidates=0), first_lap, n_max)
    state_fast, state_exact = fast.state_dict(), exact.state_dict()
    same = recognised = 0
    checks = revisit_frames[:args.agreement]
    px_per_column = width / config.template_width
    for q, x in zip(checks, revisit_x):
        a, b = fast.on_image(q), exact.on_image(q)
        same += (a.template_id, a.is_new) == (b.template_id, b.is_new)
        # ground truth: the template's window, moved by the reported shift, lies on the query's
        offset = a.template_id * spacing - a.shift * px_per_column - x
        recognised += (not a.is_new) and abs(offset) <= 0.5 * px_per_column
        if a.is_new:
            fast.load_state_dict(state_fast)
        if b.is_new:
            exact.load_state_dict(state_exact)
    print(f"\nprefilter (best {config.prefilter_candidates} of {n_max}) vs exhaustive on {len(checks)} noisy "
          f"revisits: same decision {same}/{len(checks)}; recognised with the right place and "
          f"shift (within half a template column) {recognised}/{len(checks)}")
    unseen = textured_world(rng, CAMERA_SHAPE[0], 60 * width)
    novel = [camera_view(rng, unseen, x, width, 0.04) for x in np.arange(0, 58 * width, width)]
    same_novel = new_novel = 0
    for q in novel:
        a, b = fast.on_image(q), exact.on_image(q)
        same_novel += (a.template_id, a.is_new) == (b.template_id, b.is_new)
        new_novel += b.is_new
        if a.is_new:
            fast.load_state_dict(state_fast)
        if b.is_new:
            exact.load_state_dict(state_exact)
    print(f"on {len(novel)} views of an unseen place: same decision {same_novel}/{len(novel)}; "
          f"learnt as new {new_novel}/{len(novel)}")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for name, row in results.items():
            xs = [s for s, t, _, _ in row if np.isfinite(t)]
            ax.plot(xs, [t for _, t, _, _ in row if np.isfinite(t)], marker="o", label=name)
        ax.plot(sizes, [3.5e-3 * s for s in sizes], "k--", label="OpenRatSLAM C++ (3.5 us/template)")
        ax.set_xlabel("stored templates")
        ax.set_ylabel("ms per frame")
        ax.set_yscale("log")
        ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        tmp = args.plot + ".tmp.png"
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, args.plot)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
