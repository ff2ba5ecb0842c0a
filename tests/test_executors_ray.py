"""The Ray executor on a real local Ray runtime with two CPUs gives the in-process metrics."""

import pytest

from benchmarks.harness import registry
from benchmarks.harness.executors import RayExecutor, make_executor
from benchmarks.harness.fileio import episode_dir
from benchmarks.harness.runner import run_scenario
from test_runner import deterministic, drive_scenario

ray = pytest.importorskip("ray", reason="ray is not installed: pip install -e '.[cluster]' (CI installs it)")


def test_ray_gives_the_same_results_as_in_process(tmp_path, monkeypatch):
    # RAY_AUTH_MODE is left as the environment has it: Ray 2.61 reads it when imported, so
    # changing it here would start a runtime with another auth mode than this client's
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    scenario = registry.load(str(drive_scenario(tmp_path, duration_s=6)))
    local = run_scenario(scenario, tmp_path / "local", seeds=[0, 1, 2], progress=False, report=False)

    executor = make_executor("ray", 2)
    assert isinstance(executor, RayExecutor)
    try:
        remote = run_scenario(scenario, tmp_path / "ray", seeds=[0, 1, 2], executor=executor, progress=False, report=False)
        assert ray.is_initialized()
        assert ray.cluster_resources().get("CPU") == 2
    finally:
        executor.close()
    assert not ray.is_initialized()  # the runtime it started is shut down again
    assert deterministic(remote.results) == deterministic(local.results)
    for seed in (0, 1, 2):
        assert (episode_dir(tmp_path / "ray", seed) / "odometry.tum").read_bytes() == \
            (episode_dir(tmp_path / "local", seed) / "odometry.tum").read_bytes()
