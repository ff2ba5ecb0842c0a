"""``import tasks`` registers the ``ratsim/*`` gymnasium environments, and nothing else."""

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import sys, warnings
    import gymnasium
    before = set(gymnasium.registry)
    assert not any(k.startswith("ratsim/") for k in before), sorted(before)
    import tasks
    from tasks.registration import ENVIRONMENTS, register_envs
    added = set(gymnasium.registry) - before
    assert added == set(ENVIRONMENTS), sorted(added)
    for env_id, entry in ENVIRONMENTS.items():
        assert gymnasium.spec(env_id).entry_point == entry
    # registration is lazy: no env module (MuJoCo, the tasks) is imported by it
    assert not [m for m in sys.modules if m.startswith("tasks.envs") or m == "mujoco"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()  # again: harmless, no "overriding environment" warning
    env = gymnasium.make("ratsim/Delivery-v0", floor="office_small", sensors=("laser",))
    print(type(env.unwrapped).__name__, env.spec.id)
    env.close()
    """
)


def test_import_tasks_registers_exactly_the_ratsim_envs():
    """A fresh interpreter: nothing registered before ``import tasks``, exactly ENVIRONMENTS after."""
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["DeliveryEnv", "ratsim/Delivery-v0"]


def test_make_with_the_module_prefix_in_a_fresh_interpreter():
    """``gymnasium.make("tasks:ratsim/...")`` imports ``tasks`` itself, which registers the env."""
    code = (
        "import gymnasium\n"
        "assert 'ratsim/Delivery-v0' not in gymnasium.registry\n"
        "env = gymnasium.make('tasks:ratsim/Delivery-v0', floor='office_small', sensors=('laser',))\n"
        "print(type(env.unwrapped).__name__)\n"
        "env.close()\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "DeliveryEnv"
