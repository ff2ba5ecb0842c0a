"""SIGTERM ends `ratsim record` and `ratsim run` like Ctrl-C (message, clean-up, exit 143);
stale scratch of killed runs is swept; a second scenario in one --out needs --overwrite."""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from benchmarks.harness import registry
from benchmarks.harness.errors import UsageError
from benchmarks.harness.executors import sweep_scratch
from benchmarks.harness.runner import run_scenario
from benchmarks.cli import _dispatch, _SigtermHandler
from sim.errors import RenderError
from sim.logs import LogWriter, sweep_partials
from tests.test_runner import drive_scenario

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _terminate_when(proc: subprocess.Popen, ready, timeout_s: float = 90.0) -> tuple[int, str]:
    deadline = time.monotonic() + timeout_s
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None and ready(), "the command ended (or never started its work) before SIGTERM"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def test_sigterm_ends_record_with_a_message_and_no_partial_log(tmp_path):
    out = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks", "record", "office_small", "--out", str(out),
                             "--duration", "600", "--no-progress"], env=ENV, stderr=subprocess.PIPE, text=True)
    code, err = _terminate_when(proc, lambda: out.is_dir() and any(".partial-" in p.name for p in out.iterdir()))
    assert code == 143, err
    assert err.strip().splitlines()[-1].startswith("ratsim record: terminated (SIGTERM)")
    assert list(out.iterdir()) == []


def test_sigterm_ends_run_and_removes_its_scratch_folder(tmp_path):
    spec = drive_scenario(tmp_path, duration_s=600)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks", "run", str(spec), "--out", str(out), "--no-progress"],
                            env=ENV, stderr=subprocess.PIPE, text=True)
    work = out / ".work"
    code, err = _terminate_when(proc, lambda: work.is_dir() and any(work.iterdir()))
    assert code == 143 and "ratsim run: terminated (SIGTERM)" in err, err
    assert not work.exists()
    assert not list(Path(tempfile.gettempdir()).glob(f"ratsim-{proc.pid}-*"))


def test_an_error_that_a_sigterm_caused_still_ends_as_terminated(capsys):
    """A library can turn the interruption into an error of its own (a GL call cut short): the
    command was still ended by SIGTERM, so it says so and exits 143, not 1."""
    def interrupted_render(_args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises here
        except KeyboardInterrupt as exc:
            raise RenderError("no OpenGL for offscreen rendering (EGL_BAD_ALLOC)") from exc
        return 0

    def plain_error(_args):
        raise RenderError("no OpenGL for offscreen rendering (EGL_BAD_ALLOC)")

    handler = _SigtermHandler()
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        code = _dispatch(SimpleNamespace(command="record", run=interrupted_render), handler)
    finally:
        signal.signal(signal.SIGTERM, previous)
    err = capsys.readouterr().err
    assert code == 143 and handler.received
    assert err.startswith("ratsim record: terminated (SIGTERM)") and "RenderError" in err
    # without a SIGTERM the same error is an ordinary known error
    assert _dispatch(SimpleNamespace(command="record", run=plain_error), _SigtermHandler()) == 1
    assert capsys.readouterr().err.startswith("ratsim record: error: no OpenGL")


def test_a_log_writer_that_fails_while_opening_leaves_no_partial_folder(tmp_path):
    with pytest.raises(TypeError):
        LogWriter(tmp_path / "log", None, {"forward": (4, 4, 3)})  # meta must be a mapping
    assert list(tmp_path.iterdir()) == []


def test_stale_scratch_and_partial_logs_of_dead_processes_are_swept(tmp_path):
    dead = _dead_pid()
    stale = tmp_path / f"ratsim-{dead}-drive-0-abc"
    live = tmp_path / f"ratsim-{os.getpid()}-drive-1-def"
    other = tmp_path / "ratsim-notes"
    for p in (stale, live, other):
        p.mkdir()
    assert sweep_scratch(tmp_path) == [stale]
    assert live.is_dir() and other.is_dir()
    partial = tmp_path / f"office_small_seed0_60s.partial-{dead}"
    mine = tmp_path / f"office_small_seed0_60s.partial-{os.getpid()}"
    partial.mkdir()
    mine.mkdir()
    (partial / "frames.f64").write_bytes(b"\0" * 8)
    assert sweep_partials(tmp_path) == [partial]
    assert mine.is_dir()


def test_a_resumed_run_sweeps_a_killed_runs_scratch(tmp_path):
    scenario = registry.load(str(drive_scenario(tmp_path, duration_s=2)))
    stale = tmp_path / "out" / ".work" / f"ratsim-{_dead_pid()}-drive-0-xyz"
    stale.mkdir(parents=True)
    (stale / "big.bin").write_bytes(b"\0" * 1024)
    run_scenario(scenario, tmp_path / "out", seeds=[0], progress=False, report=False)
    assert not (tmp_path / "out" / ".work").exists()


def test_a_second_scenario_in_the_same_out_needs_overwrite(tmp_path):
    first = registry.load(str(drive_scenario(tmp_path, name="first", duration_s=2)))
    second = registry.load(str(drive_scenario(tmp_path, name="second", duration_s=2)))
    out = tmp_path / "out"
    done = run_scenario(first, out, seeds=[0, 1], progress=False)
    assert any(p.name == "map_seed-0001.png" for p in done.plots)
    with pytest.raises(UsageError, match=r"holds a run of first, not second.*--overwrite"):
        run_scenario(second, out, seeds=[0], progress=False)
    assert (out / "plots" / "map_seed-0001.png").exists()  # refused: nothing touched
    again = run_scenario(first, out, seeds=[0, 1], progress=False, report=False)  # the same one resumes
    assert again.ran == []
    replaced = run_scenario(second, out, seeds=[0], progress=False, overwrite=True)
    assert replaced.ran == [0] and not (out / "plots" / "map_seed-0001.png").exists()
    assert not (out / "episodes" / "seed-0001").exists()
