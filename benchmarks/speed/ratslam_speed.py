"""RatSLAM speed figures (prints them; plots per-frame cost against map size).

    python -m benchmarks.speed.ratslam_speed [--log LOG_DIR] [--frames 3000] [--out DIR]

1. Per-frame time by stage at 30x30x36 pose cells (target <= 1 ms; C++ OpenRatSLAM 1.0-1.4 ms,
   its Python ports 46-60 ms) on a recorded log (``--log``) or, without one, on a synthetic
   route of camera frames, and the same at 200x100x36.
2. Local view matching against 10,000 stored templates (target <= 5 ms; C++ linear scan ~35 ms).
3. Planning (temporal map + route) over 2,000 experiences (target <= 1 ms; C++ 3.8 ms).
4. Memory per template and per experience.
5. A plot of per-frame cost against stored templates and experiences (``--out``/ratslam_cost.png).

Runs on one core: BLAS threads are set to 1 before numpy loads.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ratslam.config import ExperienceMapConfig, PlanningConfig, PoseCellConfig, load_config  # noqa: E402
from ratslam.experience_map import ExperienceMap  # noqa: E402
from ratslam.planning import Planner  # noqa: E402
from ratslam.system import STAGES, RatSLAM  # noqa: E402

PEERS = {
    "frame_30x30x36": "C++ OpenRatSLAM 1.0-1.4 ms; Python ports 46-60 ms",
    "local_view_10k": "C++ linear scan ~35 ms",
    "planning_2000": "C++ 3.8 ms",
}


def synthetic_frames(n: int, seed: int = 0):
    """(t, image, (v, omega)) along a looping route through a textured synthetic world."""
    from benchmarks.speed.local_view_speed import camera_view, textured_world

    rng = np.random.default_rng(seed)
    world = textured_world(rng, 48, 4000)
    lap = 600
    for i in range(n):
        x = (i % lap) / lap * (world.shape[1] - 80)
        yield 0.1 * i, camera_view(rng, world, x, 64, 0.02), (0.4, 2 * math.pi / (lap * 0.1))


def log_frames_with_odometry(log_dir: str, camera: str, limit: int):
    from sim.logs import LogReader

    reader = LogReader(log_dir, verify=False)
    for i, f in enumerate(reader):
        if i >= limit:
            break
        yield float(f.t), f.images[camera], f.odometry


def run_stack(dims: tuple[int, int, int], frames, preset: str = "indoor") -> RatSLAM:
    cfg = load_config(preset, overrides={"pose_cells": {"dim_x": dims[0], "dim_y": dims[1], "dim_th": dims[2]}})
    system = RatSLAM(cfg)
    last_t = None
    for t, image, odo in frames:
        if isinstance(odo, tuple):
            if last_t is not None:
                system.on_odometry(odo[0], odo[1], t - last_t)
            last_t = t
        else:
            for ot, v, omega in odo:
                if last_t is not None and ot > last_t:
                    system.on_odometry(v, omega, ot - last_t)
                last_t = ot
        system.on_image(image, t)
    return system


def report_stack(label: str, system: RatSLAM) -> dict[str, float]:
    stages = system.stage_ms()
    frame = system.frame_ms()
    warm = slice(min(20, max(0, frame.size - 1)), None)   # skip the first frames (allocation)
    print(f"\n{label}: {system.frames} frames, {system.n_templates} templates, "
          f"{system.n_experiences} experiences, {system.n_links} links, {system.n_loop_closures} closures")
    print(f"  per frame: median {np.median(frame[warm]):.3f} ms, mean {np.mean(frame[warm]):.3f} ms, "
          f"p95 {np.percentile(frame[warm], 95):.3f} ms, p10 {np.percentile(frame[warm], 10):.3f} ms "
          f"(p10 is the least disturbed by other load on the machine)")
    for s in STAGES:
        print(f"    {s:16s} median {np.median(stages[s][warm]):.3f} ms   p10 {np.percentile(stages[s][warm], 10):.3f} ms"
              f"   mean {np.mean(stages[s][warm]):.3f} ms")
    print(f"  machine load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return {"median": float(np.median(frame[warm])), "p10": float(np.percentile(frame[warm], 10))}


def time_local_view(n_templates: int, queries: int = 60) -> float:
    from benchmarks.speed.local_view_speed import filled, route_frames, textured_world
    from ratslam.local_view import LocalViewConfig

    rng = np.random.default_rng(1)
    world = textured_world(rng, 120, n_templates * 3 + 400)
    frames = route_frames(rng, n_templates, world, 160, 3.0, 0.0, 0.01)
    cfg = LocalViewConfig(fov_deg=57.8)
    cells = filled(cfg, frames, n_templates)
    revisits = route_frames(np.random.default_rng(2), n_templates, world, 160, 3.0, 1.0, 0.02)
    idx = np.random.default_rng(3).choice(n_templates, size=queries, replace=False)
    times = []
    for k in idx:
        t0 = time.perf_counter()
        cells.on_image(revisits[k])
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3), float(np.min(times) * 1e3)


def planning_map(n: int, extra: int, seed: int = 0) -> ExperienceMap:
    """A chain of ``n`` experiences with ``extra`` closure links (a looping, interlinked map)."""
    rng = np.random.default_rng(seed)
    em = ExperienceMap(ExperienceMapConfig(relax_iterations=0), (500, 500, 36))
    cells = rng.uniform(0, 500, size=(n, 2))
    em.update((cells[0, 0], cells[0, 1], 0.0), 0, 0.0)
    for i in range(1, n):
        em.integrate(0.4, rng.normal(0, 0.2), 1.0)
        em.update((cells[i, 0], cells[i, 1], 0.0), i, float(i))
    for _ in range(extra):
        a, b = rng.choice(n, size=2, replace=False)
        em._move_to(int(a))
        em.integrate(0.4, 0.0, 1.0)
        em.update((cells[b, 0], cells[b, 1], 0.0), int(b), 0.0)
    return em


def time_planning(n: int = 2000, repeats: int = 50) -> tuple[float, float]:
    em = planning_map(n, n // 10)
    planner = Planner(em, PlanningConfig())
    rng = np.random.default_rng(4)
    cold, warm = [], []
    for _ in range(repeats):
        start, goal = (int(x) for x in rng.choice(n, size=2, replace=False))
        em.version += 1                                  # a changed map: rebuild graph and temporal map
        t0 = time.perf_counter()
        planner.temporal_map(start)
        planner.route(goal, start)
        cold.append(time.perf_counter() - t0)
        goal2 = int(rng.integers(n))
        t0 = time.perf_counter()                          # same map and start: the temporal map is reused
        planner.route(goal2, start)
        warm.append(time.perf_counter() - t0)
    return float(np.median(cold) * 1e3), float(np.median(warm) * 1e3), float(np.min(cold) * 1e3)


def memory_figures() -> tuple[float, float, float]:
    from ratslam.local_view import LocalViewCells, LocalViewConfig

    lv = LocalViewCells(LocalViewConfig())
    pc = PoseCellConfig()
    per_template_lv = float(lv.bytes_per_template())
    per_template_pc = pc.max_associations * (3 * 8 + 8) + 8        # association poses, strengths, decay
    em = planning_map(200, 20)
    exp_bytes = sum(a.itemsize * int(np.prod(a.shape[1:])) for a in em._exp._cols.values())
    link_bytes = sum(a.itemsize * int(np.prod(a.shape[1:])) for a in em._link._cols.values())
    return per_template_lv + per_template_pc, float(exp_bytes), float(link_bytes)


def cost_plot(system: RatSLAM, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from benchmarks.harness.fileio import save_figure_atomic

    frame = system.frame_ms()
    exps = np.array([e for e in system.frame_experiences])
    n_exp = np.maximum.accumulate(np.where(exps >= 0, exps + 1, 0))
    stages = system.stage_ms()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(frame.size)
    for ax, (xs, label) in zip(axes, ((x, "frames processed"), (n_exp, "stored experiences"))):
        for s in STAGES:
            if stages[s].max() > 0:
                ax.plot(xs, _running_median(stages[s]), lw=1, label=s)
        ax.plot(xs, _running_median(frame), color="k", lw=1.5, label="whole frame")
        ax.set_xlabel(label)
        ax.set_ylabel("ms per frame (running 20th percentile of 101)")
        ax.axhline(1.0, color="r", ls="--", lw=0.8)
        ax.legend(fontsize=7)
    fig.suptitle("RatSLAM per-frame cost vs map size (templates grow with frames until revisits)")
    save_figure_atomic(fig, path)
    plt.close(fig)


def _running_median(a: np.ndarray, w: int = 101) -> np.ndarray:
    """Running 20th percentile: robust to the bursts other processes cause on a shared machine."""
    from scipy.ndimage import percentile_filter

    return percentile_filter(a, 20, size=w, mode="nearest") if a.size else a


def cpu_ms_per_frame(dims: tuple[int, int, int], frames: list, repeats: int) -> float:
    """Fastest of ``repeats`` whole runs in process CPU time per frame: robust to other load."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        run_stack(dims, iter(frames))
        best = min(best, (time.process_time() - t0) / max(1, len(frames)))
    return best * 1e3


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--log", default=None, help="a ratsim log directory (default: a synthetic route)")
    p.add_argument("--frames", type=int, default=3000, help="frames to run (default 3000)")
    p.add_argument("--templates", type=int, default=10000, help="stored templates for the matching figure")
    p.add_argument("--out", default="ratslam_speed_out", help="folder for the plot")
    p.add_argument("--cpu-repeats", type=int, default=3, help="runs for the CPU-time figure (0: skip)")
    args = p.parse_args(argv)

    def frames():
        if args.log:
            camera = load_config("indoor").system.camera
            return log_frames_with_odometry(args.log, camera, args.frames)
        return synthetic_frames(args.frames)

    source = args.log or "synthetic route"
    print(f"RatSLAM speed, one core (BLAS threads {os.environ.get('OPENBLAS_NUM_THREADS')}), source: {source}")
    small = run_stack((30, 30, 36), frames())
    r30 = report_stack("pose cells 30x30x36 (indoor preset otherwise)", small)
    print(f"  peers: {PEERS['frame_30x30x36']}; target <= 1 ms -> median {'OK' if r30['median'] <= 1.0 else 'ABOVE'}, "
          f"p10 {'OK' if r30['p10'] <= 1.0 else 'ABOVE'}")
    if args.cpu_repeats > 0:
        cpu = cpu_ms_per_frame((30, 30, 36), list(frames()), args.cpu_repeats)
        print(f"  CPU time (whole stack incl. Python overhead), fastest of {args.cpu_repeats} runs: "
              f"{cpu:.3f} ms per frame")
    big = run_stack((200, 100, 36), frames())
    report_stack("pose cells 200x100x36 (RatChat size)", big)

    lv_ms, lv_min = time_local_view(args.templates)
    print(f"\nlocal view (SAD 24x18, +-4 shifts) against {args.templates} templates: {lv_ms:.3f} ms per frame "
          f"median, {lv_min:.3f} ms fastest "
          f"(peers: {PEERS['local_view_10k']}; target <= 5 ms -> {'OK' if lv_ms <= 5 else 'ABOVE'})")

    cold, warm, cold_min = time_planning(2000)
    print(f"planning over 2,000 experiences: {cold:.3f} ms median, {cold_min:.3f} ms fastest "
          f"(graph rebuilt + temporal map + route), "
          f"{warm:.3f} ms (route on a cached temporal map) "
          f"(peers: {PEERS['planning_2000']}; target <= 1 ms -> {'OK' if cold <= 1 else 'ABOVE'})")

    per_template, per_exp, per_link = memory_figures()
    print(f"memory: {per_template:.0f} B per template (local view + pose-cell association), "
          f"{per_exp:.0f} B per experience, {per_link:.0f} B per link")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cost_plot(small, out / "ratslam_cost.png")
    print(f"plot: {out / 'ratslam_cost.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
