"""Milliseconds per RFCH scan of a 320x240 image for five objects (target: <= 50 ms).

    python benchmarks/speed/rfch_speed.py [--repeats 50]

Models are taught from the shipped label textures; the scene is clutter with two of the
labels pasted in. Prints the median and best wall time and the thread's CPU time of the whole scan (descriptors once, five
codebook labellings, five vote matrices) and the split between its stages.
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

import assets
from ratslam.objects import rfch
from ratslam.objects.teaching import build_model

NAMES = ("rice", "book", "cup", "zip_disks", "soda_can")


def front_panel(entry: dict) -> np.ndarray:
    tex = cv2.cvtColor(cv2.imread(str(assets.path("objects", entry["texture"]))), cv2.COLOR_BGR2RGB)
    if entry["shape"] == "box":
        w, _, h = (int(round(s * 2000)) for s in entry["size_m"])
    else:
        w, h = int(round(np.pi * entry["size_m"][0] * 2000 / 2)), int(round(entry["size_m"][2] * 2000))
    return tex[:h, :w].copy()


def models_and_scene(seed: int = 0):
    rng = np.random.default_rng(seed)
    catalogue = {e["name"]: e for e in json.loads(assets.path("objects", "objects.json").read_text())["objects"]}
    scene = cv2.resize(rng.integers(0, 255, (24, 32, 3)).astype(np.uint8), (320, 240), interpolation=cv2.INTER_CUBIC)
    models = []
    for i, name in enumerate(NAMES):
        panel = front_panel(catalogue[name])
        small = cv2.resize(panel, (max(8, panel.shape[1] // 10), max(8, panel.shape[0] // 10)), interpolation=cv2.INTER_AREA)
        models.append(build_model(name, catalogue[name]["rfch_class"], small, np.ones(small.shape[:2], bool), panel, np.ones(panel.shape[:2], bool), seed=i))
        if i < 2:
            y, x = 40 + 100 * i, 60 + 150 * i
            scene[y : y + small.shape[0], x : x + small.shape[1]] = small
    return models, scene


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args(argv)
    models, scene = models_and_scene()
    config = rfch.RFCHConfig()
    rfch.scan(scene, models, config)  # warm-up
    times, cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        rfch.scan(scene, models, config)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    times_ms, cpu_ms = np.array(times) * 1000, np.array(cpu) * 1000
    # stage split (one pass, best of a few)
    def best(fn, n=10):  # CPU time of this thread: waiting for a core does not count
        out = []
        for _ in range(n):
            t0 = time.thread_time()
            fn()
            out.append(time.thread_time() - t0)
        return 1000 * float(np.median(out))
    channels = rfch._descriptor_channels(scene, config)
    prepared = rfch.prepare_descriptors(channels)
    grid = rfch.PairGrid(scene.shape[:2], config.cell_px, config.d_max)
    labels = [m.codebook.label_prepared(prepared, scene.shape[:2]) for m in models]
    stages = {
        "descriptors": best(lambda: rfch.prepare_descriptors(rfch._descriptor_channels(scene, config))),
        "pair_grid": best(lambda: rfch.PairGrid(scene.shape[:2], config.cell_px, config.d_max)),
        "label_5": best(lambda: [m.codebook.label_prepared(prepared, scene.shape[:2]) for m in models]),
        "votes_5": best(lambda: [rfch.scan_labels(l, m.histogram, rfch.window_cells_for(m.window_px, config.cell_px), config.cell_px, config.d_max, grid) for l, m in zip(labels, models)]),
    }
    print(f"RFCH scan, 320x240, {len(models)} objects, {config.n_clusters} clusters, d_max {config.d_max}, cell {config.cell_px} px")
    print(f"  median {np.median(times_ms):.1f} ms   best {times_ms.min():.1f} ms   mean {times_ms.mean():.1f} ms over {args.repeats} scans")
    print("  stages (median CPU of 10): " + ", ".join(f"{k} {v:.1f} ms" for k, v in stages.items()))
    print(f"  CPU time of this thread: median {np.median(cpu_ms):.1f} ms (wall time includes waiting for a core on a loaded machine)")
    print(f"  target <= 50 ms: {'met' if np.median(times_ms) <= 50 else 'NOT met'} (median wall), {'met' if np.median(cpu_ms) <= 50 else 'NOT met'} (median CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
