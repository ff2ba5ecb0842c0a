"""Run the same episode code in-process, in a local process pool, or on Ray.

Every executor runs :func:`execute` on an :class:`EpisodeTask`: the episode works in a
private scratch folder (inside the run's ``--out``, under ``.work/``, for the local and
process executors; the system temp folder on Ray nodes), removed on any exit the process
survives, and returns its metrics, wall time and artifact files as bytes,
so nothing depends on a file system shared with the driver (true on a Ray cluster too).
Each worker process imports the episode code itself and creates its own renderer lazily;
nothing holding an OpenGL context is ever pickled. For the same seeds all three give
identical metrics (timings aside). Ray is imported only when the Ray executor is used.
"""

from __future__ import annotations

import math
import os
import queue as queue_module
import shutil
import signal
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from benchmarks.harness.context import EpisodeContext
from benchmarks.harness.errors import ScenarioError, UsageError
from benchmarks.harness.scenario import Scenario

EXECUTORS = ("local", "process", "ray")
MAX_ARTIFACT_BYTES = 64 * 1024 * 1024  # per episode; logs and images stay in the scratch folder

ProgressFn = Callable[[int, int, int], None]  # (seed, frames done, frames total)


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run: the scenario as run (quick variant already merged) and a seed."""

    scenario: Scenario
    seed: int
    scratch_root: str | None = None  # where the scratch folder goes (None: the system temp folder)


@dataclass(frozen=True)
class EpisodeOutcome:
    """What an episode hands back: metrics, compute wall time, artifacts (relative path -> bytes)."""

    seed: int
    metrics: dict[str, float]
    wall_s: float
    files: dict[str, bytes]


def execute(task: EpisodeTask, progress: Callable[[int, int], None] | None = None) -> EpisodeOutcome:
    """Run one episode in a private scratch folder and collect its metrics and artifacts."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from benchmarks.harness import registry

    kind = registry.kind(task.scenario.kind, file=task.scenario.file)
    if task.scratch_root is not None:
        Path(task.scratch_root).mkdir(parents=True, exist_ok=True)
    prefix = f"{scratch_prefix()}{task.scenario.name}-{task.seed}-"
    # named by what determines the episode's result, so a changed scenario never resumes a stale one
    resume_dir = None if task.scratch_root is None else \
        Path(task.scratch_root, f"resume-{task.scenario.name}-{task.seed}-{task.scenario.digest()}")
    with tempfile.TemporaryDirectory(prefix=prefix, dir=task.scratch_root) as scratch:
        out_dir, work_dir = Path(scratch, "out"), Path(scratch, "work")
        out_dir.mkdir()
        work_dir.mkdir()
        ctx = EpisodeContext(
            scenario=task.scenario, seed=task.seed, out_dir=out_dir, work_dir=work_dir,
            params=registry.params_of(task.scenario), progress=progress, resume_dir=resume_dir,
        )
        start = time.perf_counter()
        metrics = kind.run(ctx)
        wall_s = time.perf_counter() - start
        outcome = EpisodeOutcome(task.seed, _checked_metrics(task.scenario, metrics), wall_s, _collect(out_dir))
    if resume_dir is not None:
        shutil.rmtree(resume_dir, ignore_errors=True)   # the episode is done: nothing left to resume
    return outcome


def scratch_prefix(pid: int | None = None) -> str:
    """``ratsim-<pid>-``: how every scratch folder's name starts, naming the process that owns it."""
    return f"ratsim-{os.getpid() if pid is None else pid}-"


def sweep_scratch(root: str | os.PathLike) -> list[Path]:
    """Remove the scratch folders under ``root`` whose owning process is gone (a killed run's)."""
    root = Path(root)
    from sim.logs import process_alive

    removed = []
    if not root.is_dir():
        return removed
    for path in root.iterdir():
        parts = path.name.split("-")
        if path.is_dir() and len(parts) > 2 and parts[0] == "ratsim" and parts[1].isdigit() and not process_alive(int(parts[1])):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def _checked_metrics(scenario: Scenario, metrics: Any) -> dict[str, float]:
    if not isinstance(metrics, dict):
        raise ScenarioError(f"episode kind {scenario.kind!r} returned no metrics mapping", field="metrics", value=type(metrics).__name__)
    out: dict[str, float] = {}
    declared = set(scenario.metric_names)
    for name, value in metrics.items():
        if name not in declared and isinstance(value, float) and not math.isfinite(value):
            continue  # an undefined extra (e.g. a ratio over zero): nothing to store or aggregate
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(f"episode kind {scenario.kind!r} reported a non-finite or non-numeric metric", field=f"metrics.{name}", value=value)
        out[name] = int(value) if isinstance(value, int) else float(value)
    missing = [m for m in scenario.metric_names if m not in out]
    if missing:
        raise ScenarioError(
            f"episode kind {scenario.kind!r} does not report this metric; it reports {', '.join(sorted(out))}",
            file=scenario.file, field="metrics", value=missing[0],
        )
    return out


def _collect(out_dir: Path) -> dict[str, bytes]:
    files, total = {}, 0
    for path in sorted(p for p in out_dir.rglob("*") if p.is_file()):
        data = path.read_bytes()
        total += len(data)
        if total > MAX_ARTIFACT_BYTES:
            raise ScenarioError(f"episode artifacts exceed {MAX_ARTIFACT_BYTES} bytes; keep bulky data in ctx.work_dir", field="artifact", value=str(path.relative_to(out_dir)))
        files[path.relative_to(out_dir).as_posix()] = data
    return files


class LocalExecutor:
    """Episodes one after another in this process (frame progress reported directly)."""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        self.workers = 1

    def run(self, tasks: list[EpisodeTask], on_progress: ProgressFn | None = None) -> Iterator[EpisodeOutcome]:
        for task in tasks:
            callback = None if on_progress is None else (lambda done, total, seed=task.seed: on_progress(seed, done, total))
            yield execute(task, callback)

    def close(self) -> None:
        pass


class _QueueProgress:
    """Picklable frame-progress callback that posts (seed, done, total) to a manager queue, throttled."""

    def __init__(self, queue: Any, seed: int, interval_s: float = 0.2) -> None:
        self.queue, self.seed, self.interval_s, self._last = queue, seed, interval_s, 0.0

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if done >= total or now - self._last >= self.interval_s:
            self._last = now
            self.queue.put((self.seed, done, total))


def _execute_reporting(task: EpisodeTask, queue: Any) -> EpisodeOutcome:
    return execute(task, None if queue is None else _QueueProgress(queue, task.seed))


def _worker_sigterm(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt("SIGTERM")  # unwinds the episode: its scratch folder is removed


# Imported once by the fork server, so each worker forks with them loaded instead of importing
# them anew (about 0.9 s a worker with spawn); none of them opens an OpenGL context at import.
WORKER_PRELOAD = ("sim",  # first: it sets the headless MUJOCO_GL default, which mujoco reads at import
                  "numpy", "scipy.ndimage", "scipy.spatial", "cv2", "mujoco", "gymnasium",
                  "ratslam", "tasks", "benchmarks.kinds.builtin")


def render_threads(workers: int, cpus: int | None = None) -> int:
    """llvmpipe threads per worker: the machine's cores shared out among the workers (at least 1),
    so that ``workers`` software renderers do not each start a thread per core."""
    return max(1, (cpus or os.cpu_count() or 1) // max(1, workers))


def _worker_init(lp_threads: str | None = None) -> None:
    """Pool workers end on SIGTERM by unwinding (clean-up runs), not by dying on the spot; their
    software renderer gets its share of the cores unless the user set LP_NUM_THREADS."""
    signal.signal(signal.SIGTERM, _worker_sigterm)
    if lp_threads is not None:
        os.environ.setdefault("LP_NUM_THREADS", lp_threads)


class ProcessExecutor:
    """A local pool of ``workers`` processes forked from a fork server that has the episode code
    imported (``WORKER_PRELOAD``); the server itself never renders, so no EGL state is inherited.
    Where there is no fork server (Windows), or with ``start_method="spawn"``, the workers are
    spawned and import everything themselves."""

    name = "process"

    def __init__(self, workers: int = 2, start_method: str | None = None) -> None:
        import multiprocessing

        self.workers = workers
        methods = multiprocessing.get_all_start_methods()
        method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
        if method not in ("forkserver", "spawn") or method not in methods:
            raise UsageError(f"choose from {', '.join(m for m in methods if m != 'fork')}", field="start_method", value=method)
        self._context = multiprocessing.get_context(method)
        if method == "forkserver":
            self._context.set_forkserver_preload(list(WORKER_PRELOAD))
        self._pool: ProcessPoolExecutor | None = None
        self._manager = None
        self._unfinished = False  # a run() that did not reach its end (interrupted): stop the workers

    def run(self, tasks: list[EpisodeTask], on_progress: ProgressFn | None = None) -> Iterator[EpisodeOutcome]:
        if not tasks:
            return
        if self._pool is None:
            n = min(self.workers, len(tasks))
            self._pool = ProcessPoolExecutor(max_workers=n, mp_context=self._context, initializer=_worker_init,
                                             initargs=(str(render_threads(n)),))
        self._unfinished = True
        queue = None
        if on_progress is not None:
            self._manager = self._manager or self._context.Manager()
            queue = self._manager.Queue()
        pending = {self._pool.submit(_execute_reporting, task, queue) for task in tasks}
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            _drain(queue, on_progress)
            for future in done:
                yield future.result()
        _drain(queue, on_progress)
        self._unfinished = False

    def close(self) -> None:
        if self._pool is not None:
            if self._unfinished:  # interrupted: episodes still running are stopped, and clean up
                for process in list(getattr(self._pool, "_processes", {}).values()):
                    if process.is_alive():
                        process.terminate()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            self._unfinished = False
        if self._manager is not None:
            self._manager.shutdown()
            self._manager = None


def _drain(queue: Any, on_progress: ProgressFn | None) -> None:
    if queue is None or on_progress is None:
        return
    while True:
        try:
            seed, done, total = queue.get_nowait()
        except (queue_module.Empty, EOFError, OSError):
            return
        on_progress(seed, done, total)


class RayExecutor:
    """Episodes as Ray tasks: an existing cluster when ``RAY_ADDRESS`` is set, else a local runtime.

    At most ``workers`` episodes are in flight. A runtime this executor started is shut down
    by :meth:`close`; one that was already running is left alone.
    """

    name = "ray"

    def __init__(self, workers: int = 2) -> None:
        try:
            import ray
        except ModuleNotFoundError:
            raise UsageError('the ray executor needs Ray: pip install "ratsim[cluster]"', field="--executor", value="ray") from None
        self.workers = workers
        self._ray = ray
        self._started = False

    def _ensure_runtime(self) -> None:
        ray = self._ray
        if ray.is_initialized():
            return
        env = {"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
        if os.environ.get("RAY_ADDRESS"):
            ray.init(address=os.environ["RAY_ADDRESS"], runtime_env=env, log_to_driver=False)
        else:
            ray.init(num_cpus=self.workers, include_dashboard=False, runtime_env=env, log_to_driver=False)
        self._started = True

    def run(self, tasks: list[EpisodeTask], on_progress: ProgressFn | None = None) -> Iterator[EpisodeOutcome]:
        if not tasks:
            return
        self._ensure_runtime()
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(execute)
        queued = list(tasks)
        in_flight: list[Any] = []
        while queued or in_flight:
            while queued and len(in_flight) < self.workers:
                in_flight.append(remote.remote(queued.pop(0)))
            done, in_flight = ray.wait(in_flight, num_returns=1)
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                raise (cause if isinstance(cause, BaseException) else exc) from None

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


def make_executor(name: str, workers: int | None = None) -> LocalExecutor | ProcessExecutor | RayExecutor:
    """The executor called ``name`` with ``workers`` parallel episodes (default: CPU count)."""
    if name not in EXECUTORS:
        raise UsageError(f"choose from {', '.join(EXECUTORS)}", field="--executor", value=name)
    if workers is None:
        workers = 1 if name == "local" else max(1, os.cpu_count() or 1)
    if workers < 1:
        raise UsageError("must be at least 1", field="--workers", value=workers)
    return {"local": LocalExecutor, "process": ProcessExecutor, "ray": RayExecutor}[name](workers)
