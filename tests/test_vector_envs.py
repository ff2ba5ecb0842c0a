"""Gymnasium vector envs under the default ``fork`` start method (issue 24): no hang, same pixels.

Each check runs in its own process group under a timeout, so a hang in the software
renderer fails the test instead of blocking the suite.
"""

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from tasks.registration import ENVIRONMENTS

TIMEOUT_S = 120

VECTOR_SCRIPT = textwrap.dedent("""
    import sys
    import gymnasium
    import numpy as np
    from tasks.registration import register_envs

    register_envs()
    env_id, parent_renders = sys.argv[1], sys.argv[2] == "1"
    if parent_renders:  # a GL context and EGL display exist in the parent before the fork
        one = gymnasium.make(env_id)
        one.reset(seed=0)
    envs = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="async")
    obs, info = envs.reset(seed=[0, 1])
    images = [v for v in obs.values() if getattr(v, "dtype", None) == np.uint8 and v.ndim == 4]
    assert images, sorted(obs)
    for _ in range(3):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert len(reward) == 2 and np.isfinite(reward).all()
    means = [float(im.mean()) for im in images]
    envs.close()
    print("OK", env_id, means)
""")

FORK_SCRIPT = textwrap.dedent("""
    import os
    import numpy as np
    from sim.simulator import Simulator

    sim = Simulator("office_small", seed=0)
    parent = sim.reset().images["forward"].copy()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            again = sim.reset().images["forward"]  # the renderer inherited from the parent
            fresh = Simulator("office_small", seed=0).reset().images["forward"]  # a new one in the child
            code = 0 if np.array_equal(again, parent) and np.array_equal(fresh, parent) else 3
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, status
    assert np.array_equal(sim.reset().images["forward"], parent)  # the parent's context still works
    print("OK fork")
""")


def _run(script: str, *args: str) -> str:
    """Run ``script`` in a new process group; kill the whole group (workers too) on timeout."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen([sys.executable, "-c", script, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"hung for {TIMEOUT_S} s: {args}\n{out[-2000:]}")
    assert proc.returncode == 0, out[-3000:]
    return out


@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
def test_make_vec_async_default_context(env_id):
    out = _run(VECTOR_SCRIPT, env_id, "0")
    assert f"OK {env_id}" in out


def test_make_vec_async_after_the_parent_rendered():
    """The parent's EGL display exists before the fork: the workers open displays of their own."""
    env_id = "ratsim/RoomLabeling-v0"
    assert env_id in ENVIRONMENTS
    out = _run(VECTOR_SCRIPT, env_id, "1")
    assert f"OK {env_id}" in out


def test_renderer_survives_fork_with_same_pixels():
    assert "OK fork" in _run(FORK_SCRIPT)
