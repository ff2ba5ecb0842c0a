"""Env throughput: ``ratsim/Delivery-v0`` steps per second, one env and AsyncVectorEnv with 2 workers.

    python -m benchmarks.speed.env_speed [--steps 300] [--floor office_large] [--sensors panorama laser] [--context fork]

``--context`` is the workers' start method (default: the platform's, ``fork`` on Linux).

Prints steps/s (env steps; a vector step of 2 envs counts 2) with random actions. Timings
depend on the machine and its load (software rendering, 2 cores shared).
"""

from __future__ import annotations

import argparse
import os
import time


def make_env(floor: str, sensors: tuple[str, ...], frame_dt: float):
    def thunk():
        os.environ.setdefault("MUJOCO_GL", "egl")
        import gymnasium as gym

        from tasks.registration import register_envs

        register_envs()
        return gym.make("ratsim/Delivery-v0", floor=floor, sensors=sensors, frame_dt=frame_dt)

    return thunk


def single(steps: int, floor: str, sensors: tuple[str, ...], frame_dt: float) -> float:
    env = make_env(floor, sensors, frame_dt)()
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(10):
        env.step(env.action_space.sample())
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def vector(steps: int, floor: str, sensors: tuple[str, ...], frame_dt: float, workers: int = 2,
           context: str | None = None) -> float:
    import gymnasium as gym

    envs = gym.vector.AsyncVectorEnv([make_env(floor, sensors, frame_dt) for _ in range(workers)], context=context)
    try:
        envs.reset(seed=list(range(workers)))
        envs.action_space.seed(0)
        for _ in range(10):
            envs.step(envs.action_space.sample())
        t0 = time.perf_counter()
        for _ in range(steps):
            envs.step(envs.action_space.sample())
        return workers * steps / (time.perf_counter() - t0)
    finally:
        envs.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="ratsim/Delivery-v0 env steps per second")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--floor", default="office_large")
    ap.add_argument("--sensors", nargs="+", default=["panorama", "laser"])
    ap.add_argument("--frame-dt", type=float, default=0.1)
    ap.add_argument("--context", choices=("fork", "spawn", "forkserver"), default=None,
                    help="the workers' start method (default: the platform's; fork on Linux)")
    args = ap.parse_args(argv)
    sensors = tuple(args.sensors)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    one = single(args.steps, args.floor, sensors, args.frame_dt)
    two = vector(args.steps, args.floor, sensors, args.frame_dt, context=args.context)
    import multiprocessing

    context = args.context or multiprocessing.get_start_method()
    print(f"floor {args.floor}, sensors {' '.join(sensors)}, frame_dt {args.frame_dt} s, load average {load:.1f}")
    print(f"1 env:                      {one:8.1f} env steps/s")
    print(f"AsyncVectorEnv (2 workers, {context}): {two:8.1f} env steps/s ({two / one:.2f}x)")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    raise SystemExit(main())
