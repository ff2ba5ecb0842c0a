"""Simulator throughput: frames/s per camera mode and resolution, panorama cost, recording speed.

    python -m benchmarks.speed.sim_throughput [--floor office_small] [--record-minutes 10] [--threads 1]

Prints, on the given floor with software EGL (or whatever MUJOCO_GL selects):

* physics only, and physics + one camera mode per resolution (frames/s, 10 Hz frames);
* capture-only cost of a panorama vs a forward capture of the same pixel count (ratio);
* recording ``--record-minutes`` simulated minutes with forward + panorama + laser
  (times faster than real time).

Targets (one core): forward 64x48 + physics >= 200 frames/s; panorama <= 2x a forward
capture of equal pixels; recording >= 20x real time. ``--threads 1`` pins llvmpipe to one
rendering thread (LP_NUM_THREADS) so figures mean "one core".
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--floor", default="office_small")
    p.add_argument("--frames", type=int, default=50, help="frames per timed repeat")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats; the fastest counts (machines are shared)")
    p.add_argument("--record-minutes", type=float, default=10.0)
    p.add_argument("--threads", type=int, default=1, help="llvmpipe rendering threads (LP_NUM_THREADS)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    os.environ.setdefault("LP_NUM_THREADS", str(args.threads))
    import sim  # noqa: F401  (importing sim sets the headless GL default)
    from dataclasses import replace

    from sim.config import CameraConfig, PanoramaConfig, SensorsConfig, SimConfig
    from sim.floorplan import load_floorplan
    from sim.recorder import record
    from sim.simulator import Simulator

    plan = load_floorplan(args.floor)
    n = args.frames
    print(f"floor {args.floor}; CPU time, fastest of {args.repeats} x {n} frames; load {os.getloadavg()[0]:.1f}; MUJOCO_GL={os.environ.get('MUJOCO_GL')}; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}")

    def best(fn) -> float:
        """Fastest of ``--repeats`` timings of ``n`` calls, CPU seconds per call.

        CPU time of this process (all its threads): what one core delivers, even on a
        machine shared with other jobs (wall time then only says how busy it is).
        """
        fn()
        times = []
        for _ in range(args.repeats):
            t = time.process_time()
            for _ in range(n):
                fn()
            times.append((time.process_time() - t) / n)
        return min(times)

    def stepping(sensors: SensorsConfig) -> float:
        s = Simulator(plan, SimConfig(sensors=sensors), seed=0)
        s.reset()
        turn = [0.2]

        def one():
            turn[0] = -turn[0] if s.t % 4 < 0.1 else turn[0]
            s.step(0.3, turn[0])

        fps = 1.0 / best(one)
        s.close()
        return fps

    def capture_ms(sensors: SensorsConfig) -> float:
        s = Simulator(plan, SimConfig(sensors=sensors), seed=0)
        s.reset()
        ms = 1000 * best(lambda: s.sensors.render_images(s.data))
        s.close()
        return ms

    none = SensorsConfig(forward=None, laser=None)
    print(f"physics only (10 Hz frames, {SimConfig().substeps} substeps):  {stepping(none):8.1f} frames/s")
    print(f"physics + laser:                              {stepping(SensorsConfig(forward=None)):8.1f} frames/s")
    print("\nforward camera + physics + laser (frames/s):")
    for w, h, gray in ((24, 18, True), (64, 48, True), (64, 48, False), (128, 96, True), (320, 240, False)):
        fps = stepping(SensorsConfig(forward=CameraConfig(width=w, height=h, grayscale=gray)))
        print(f"  {w:4d}x{h:<4d} {'gray' if gray else 'rgb '}   {fps:8.1f}")
    print("\npanorama + physics + laser (frames/s), and capture cost vs a forward capture of equal pixels:")
    ratios = []
    for w, h in ((64, 16), (128, 32), (256, 64), (512, 128)):
        fps = stepping(SensorsConfig(forward=None, panorama=PanoramaConfig(width=w, height=h)))
        pano = capture_ms(SensorsConfig(forward=None, laser=None, panorama=PanoramaConfig(width=w, height=h)))
        fwd = capture_ms(SensorsConfig(forward=CameraConfig(width=w, height=h), laser=None))
        ratios.append(pano / fwd)
        print(f"  {w:4d}x{h:<4d} {fps:8.1f} frames/s   capture {pano:6.2f} ms vs forward {fwd:6.2f} ms  ratio {pano / fwd:4.2f}")
    print(f"  max panorama/forward ratio: {max(ratios):.2f} (target <= 2)")
    for w, h in ((256, 64),):  # fewer source pixels: cheaper, blurrier strip
        pano = capture_ms(SensorsConfig(forward=None, laser=None, panorama=PanoramaConfig(width=w, height=h, oversample=0.5)))
        fwd = capture_ms(SensorsConfig(forward=CameraConfig(width=w, height=h), laser=None))
        print(f"  {w}x{h} with oversample 0.5: capture {pano:6.2f} ms vs forward {fwd:6.2f} ms  ratio {pano / fwd:4.2f}")

    cfg = replace(SimConfig(), sensors=SensorsConfig(forward=CameraConfig(), panorama=PanoramaConfig()))
    duration = args.record_minutes * 60
    with tempfile.TemporaryDirectory() as tmp:
        t, c = time.perf_counter(), time.process_time()
        path = record(plan, tmp, duration, seed=0, config=cfg)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        size = sum(p.stat().st_size for p in path.iterdir())
    print(f"\nrecord {args.record_minutes:g} simulated min at 10 Hz, forward 64x48 + panorama 128x32 + laser "
          f"({size / 1e6:.1f} MB): {cpu:.1f} CPU s = {duration / cpu:.1f}x real time per core "
          f"({wall:.1f} s wall = {duration / wall:.1f}x on this machine now; load {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
