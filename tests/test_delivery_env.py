"""ratsim/ gymnasium envs: check_env over the registry, AsyncVectorEnv (spawn), and the Delivery
task's reward, declarations and termination against the simulator's ground truth on scripted
episodes (the agent declares arrival; the env judges the declaration)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tasks.errors import TaskError
from tasks.registration import register_envs

register_envs()

RATSIM_IDS = sorted(i for i in gym.envs.registry if i.startswith("ratsim/"))


@pytest.mark.parametrize("env_id", RATSIM_IDS)
def test_check_env_over_registry(env_id):
    env = gym.make(env_id)
    try:
        check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


def _box_floor(tmp_path):
    from sim.floorplan import save_floorplan
    from sim.world import box_room_plan

    plan = box_room_plan(width=8.0, depth=4.0, name="delivery_box", extra={"places": [
        {"name": "a", "pose": [1.5, 2.0, 0.0], "kind": "delivery"},
        {"name": "b", "pose": [6.5, 2.0, 0.0], "kind": "delivery"},
        {"name": "dock", "pose": [1.5, 3.2, 0.0], "kind": "charger"},
    ]})
    return str(save_floorplan(plan, tmp_path / "delivery_box.json"))


def _act(v=0.0, w=0.0, deliver=0):
    return {"motion": np.array([v, w], np.float32), "deliver": deliver}


def _make(floor, **kw):
    kw.setdefault("sensors", {"forward": {"width": 32, "height": 24}, "laser": {"beams": 61}})
    kw.setdefault("odometry_noise", "none")
    return gym.make("ratsim/Delivery-v0", floor=floor, people=False, doors=False, **kw)


def test_scripted_episode_reward_and_termination_match_ground_truth(tmp_path):
    """Drive to b and stop there: standing at the goal ends nothing; the declaration ends the
    episode, judged a success, with the bonus on that step only."""
    env = _make(_box_floor(tmp_path), success_radius_m=0.5, time_limit_s=60.0)
    obs, info = env.reset(seed=3, options={"start": "a", "goal": "b"})
    assert env.observation_space.contains(obs)
    assert env.action_space.contains(_act(0.1, 0.0, 1))
    assert obs["goal"].argmax() == env.unwrapped.place_names.index("b")
    # geodesic distance in an empty room is the straight-line distance (grid error only)
    assert info["geodesic_distance"] == pytest.approx(5.0, abs=0.1)
    rc = env.unwrapped.task.config.reward
    prev_d = info["geodesic_distance"]
    steps, still, declared = 0, 0, False
    while True:
        x, y, th = info["pose"]
        err = math.atan2(2.0 - y, 6.5 - x + 1e-9) - th
        dist = 6.5 - x
        v = float(np.clip(0.8 * dist, 0.0, 0.5)) if dist > 0.1 else 0.0
        still = still + 1 if v == 0.0 else 0
        declared = still >= 20  # 2 s standing at the goal before it says so
        obs, r, terminated, truncated, info = env.step(_act(v, 2.0 * err if v else 0.0, int(declared)))
        steps += 1
        # each reward is the geodesic progress minus the time cost (plus the bonus on a right declaration)
        expected = rc.progress_per_m * (prev_d - info["geodesic_distance"]) - rc.time_cost_per_s * 0.1
        if declared:
            expected += rc.success_bonus
        assert r == pytest.approx(expected, abs=1e-9)
        assert info["geodesic_distance"] == pytest.approx(info["euclidean_distance"], abs=0.12)
        prev_d = info["geodesic_distance"]
        assert terminated == declared and not truncated, "only the declaration ends the episode"
        if terminated:
            break
    assert info["success"] and info["outcome"] == "success"
    assert info["declared_distance_m"] == pytest.approx(info["geodesic_distance"]) and info["euclidean_distance"] <= 0.5
    m = info["metrics"]
    assert m["success"] == 1.0 and m["declared"] == 1.0 and m["declared_elsewhere"] == 0.0
    assert m["path_length_m"] == pytest.approx(info["path_length"])
    assert m["spl"] == pytest.approx(m["shortest_path_m"] / max(m["path_length_m"], m["shortest_path_m"]))
    assert 0.85 < m["spl"] <= 1.0
    assert m["collisions"] == 0
    assert m["time_s"] == pytest.approx(steps * 0.1)
    env.close()


def test_a_declaration_elsewhere_or_while_turning_fails_with_its_reason(tmp_path):
    """Declared at the start, 5 m from the goal: ``declared_elsewhere`` with that geodesic
    distance, no bonus, SPL 0. Declared at the goal while turning on the spot (a robot spinning
    within the radius used to count as arrived): ``declared_moving``."""
    env = _make(_box_floor(tmp_path), success_radius_m=1.0, time_limit_s=60.0)
    obs, info = env.reset(seed=0, options={"start": "a", "goal": "b"})
    obs, r, terminated, truncated, info = env.step(_act(0.0, 0.0, 1))
    assert terminated and not truncated and not info["success"]
    assert info["outcome"] == "declared_elsewhere" and info["declared_distance_m"] == pytest.approx(5.0, abs=0.15)
    m = info["metrics"]
    assert m["success"] == 0.0 and m["spl"] == 0.0 and m["declared_elsewhere"] == 1.0 and r < 1.0
    env.reset(seed=0, options={"start": "b", "goal": "b"})
    for _ in range(5):
        env.step(_act(0.0, 1.5))
    obs, r, terminated, truncated, info = env.step(_act(0.0, 1.5, 1))
    assert terminated and info["outcome"] == "declared_moving" and info["geodesic_distance"] < 0.2
    env.close()


def test_a_declaration_beside_the_goal_through_a_wall_is_elsewhere(tmp_path):
    """0.8 m from the goal in a straight line but through the dividing wall (the doors far
    off): the geodesic distance is what counts, and the declaration fails."""
    floor = _two_doors_floor(tmp_path)
    env = gym.make("ratsim/Delivery-v0", floor=floor, people=False, doors=False, odometry_noise="none",
                   sensors={"forward": {"width": 32, "height": 24}, "laser": {"beams": 61}}, success_radius_m=1.0)
    obs, info = env.reset(seed=0, options={"start": (3.55, 3.0, 0.0), "goal": "c"})
    assert info["euclidean_distance"] < 1.0 < info["geodesic_distance"]
    obs, r, terminated, truncated, info = env.step(_act(0.0, 0.0, 1))
    assert terminated and info["outcome"] == "declared_elsewhere" and info["declared_distance_m"] > 1.0
    env.close()


def test_the_agent_sees_only_the_teachers_words(tmp_path):
    """``AgentInfo`` hands an agent the allowed keys of ``info`` and refuses the rest by name;
    the scorer still has the whole of it."""
    from tasks.delivery import AGENT_INFO_KEYS
    from tasks.wrappers import AgentInfo, OracleError

    env = AgentInfo(_make(_box_floor(tmp_path), time_limit_s=30.0))
    obs, info = env.reset(seed=0, options={"tour": True, "start": "a"})
    assert set(info) <= set(AGENT_INFO_KEYS) and "guide_action" in info and "tour_place" in info
    for key in ("pose", "success", "outcome", "geodesic_distance"):
        with pytest.raises(OracleError, match=key):
            info[key]
        with pytest.raises(OracleError):
            info.get(key)
    obs, r, terminated, truncated, info = env.step(info["guide_action"])
    assert env.truth["pose"].shape == (3,) and "outcome" in env.truth
    with pytest.raises(OracleError):
        info["pose"]
    env.close()


def test_a_walker_passing_through_the_standing_robot_counts_as_one_person_collision(tmp_path):
    """The task counts collision events and, of them, walkers overlapping the robot: a
    walker that crosses the robot standing at place ``a`` is one of each; a wall is none."""
    from sim.floorplan import save_floorplan
    from sim.world import box_room_plan

    plan = box_room_plan(width=8.0, depth=4.0, name="delivery_walker", extra={
        "places": [{"name": "a", "pose": [4.0, 2.0, 0.0], "kind": "delivery"},
                   {"name": "b", "pose": [6.5, 1.0, 0.0], "kind": "delivery"}],
        "people": [{"id": "p1", "path": [[1.0, 2.0], [7.0, 2.0]], "speed": 1.0, "loop": False}]})
    floor = str(save_floorplan(plan, tmp_path / "delivery_walker.json"))
    env = gym.make("ratsim/Delivery-v0", floor=floor, people=True, doors=False, odometry_noise="none",
                   sensors={"forward": {"width": 32, "height": 24}, "laser": {"beams": 61}}, time_limit_s=8.0)
    env.reset(seed=0, options={"start": "a", "goal": "b"})
    truncated = False
    touching = []
    while not truncated:
        _, _, terminated, truncated, info = env.step(_act())
        touching.append(info["collision"])
        assert not terminated
    m = info["metrics"]
    assert any(touching) and not touching[-1]          # the walker came through and went on
    assert m["person_collisions"] == 1 and m["collisions"] == 1
    assert info["person_collisions"] == 1
    env.close()


def test_truncation_continue_and_bad_input(tmp_path):
    env = _make(_box_floor(tmp_path), time_limit_s=1.0)
    obs, info = env.reset(seed=0, options={"start": "b", "goal": "b"})
    for _ in range(10):
        # standing at the goal without declaring is no arrival: the time limit truncates it
        obs, r, terminated, truncated, info = env.step(_act())
    assert truncated and not terminated and info["metrics"]["success"] == 0.0
    assert info["outcome"] == "timed_out" and info["metrics"]["timed_out"] == 1.0
    t_end, pose = info["t"], info["pose"]
    # a continued episode starts where the last ended, the world's clock running on
    obs, info = env.reset(options={"goal": "dock", "continue": True})
    assert info["t"] == pytest.approx(t_end) and np.allclose(info["pose"], pose)
    assert info["elapsed_s"] == 0.0 and info["goal"] == "dock" and info["outcome"] == ""
    for bad, field in ((_act(np.nan, 0.0, 1), "action.motion"), (_act(0.0, math.inf), "action.motion"),
                       ({"motion": np.zeros(3), "deliver": 0}, "action.motion"),
                       ({"motion": "fast", "deliver": 0}, "action.motion"),
                       (_act(deliver=2), "action.deliver"), (_act(deliver=0.5), "action.deliver"),
                       ({"motion": np.zeros(2)}, "action"), ({**_act(), "pan": 1.0}, "action"),
                       (np.array([0.2, 0.0]), "action"), (None, "action")):
        with pytest.raises(TaskError) as e:
            env.step(bad)
        assert e.value.field == field, bad
    with pytest.raises(TaskError) as e:
        env.reset(options={"goal": "nowhere"})
    assert e.value.field == "options.goal"
    with pytest.raises(TaskError) as e:
        env.reset(options={"colour": "red"})
    assert e.value.field == "options.colour"
    env.close()


def test_an_unknown_floor_or_place_is_a_task_error_naming_it():
    with pytest.raises(TaskError) as e:
        gym.make("ratsim/Delivery-v0", floor="nowhere")
    assert e.value.field == "floor" and "nowhere" in str(e.value)
    with pytest.raises(TaskError) as e:
        gym.make("ratsim/Delivery-v0", places=("kitchen", "nowhere"), sensors=("laser",))
    assert e.value.field == "places" and "nowhere" in str(e.value) and "kitchen" in str(e.value)


def test_delivery_settings_out_of_range_are_refused_by_name():
    from tasks.delivery import DeliveryConfig

    for field, bad in (("frame_dt", 0.0), ("time_limit_s", math.nan), ("stop_speed_mps", -0.1),
                       ("guide_robot_radius_m", 0.0), ("day_night_period_s", -1.0), ("extra_people", 1.5),
                       ("dynamics_seed", -1), ("doors", 1), ("tour_order", "random"), ("odometry_noise", "high"),
                       ("floor_seed", "7"), ("people_yield_s", -1.0), ("people_sidestep_m", math.inf)):
        with pytest.raises(TaskError) as e:
            DeliveryConfig(**{field: bad})
        assert e.value.field == f"delivery.{field}"
    # numpy scalars from a user's own arrays are numbers like any other
    cfg = DeliveryConfig(floor_seed=np.int64(3), dynamics_seed=np.int64(2), frame_dt=np.float32(0.2))
    assert cfg.floor_seed == 3 and cfg.dynamics_seed == 2


def test_people_yield_s_and_sidestep_reach_the_simulator_and_can_change_at_reset(tmp_path):
    """``people_yield_s`` and ``people_sidestep_m`` (walkers wait for, or step round, the robot
    in their way; tests/test_world.py) are world options: set at make, changed by a reset's
    options, they are what the simulator runs."""
    env = _make(_box_floor(tmp_path), people_yield_s=5.0, people_sidestep_m=0.8)
    env.reset(seed=0, options={"start": "a", "goal": "b"})
    dyn = env.unwrapped.task.sim.dynamics
    assert (dyn.people_yield_s, dyn.people_sidestep_m) == (5.0, 0.8)
    env.reset(seed=0, options={"start": "a", "goal": "b", "people_yield_s": 0.0, "people_sidestep_m": 0.0})
    dyn = env.unwrapped.task.sim.dynamics
    assert (dyn.people_yield_s, dyn.people_sidestep_m) == (0.0, 0.0)
    env.close()


def test_render_shows_robot_goal_and_route(tmp_path):
    env = _make(_box_floor(tmp_path), render_mode="rgb_array")
    env.reset(seed=0, options={"start": "a", "goal": "b"})
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert ((img[..., 0] < 60) & (img[..., 1] > 120)).any()      # the green planned route
    assert ((img[..., 2] > 200) & (img[..., 0] < 60)).any()      # the robot (blue-ish)
    # a labelled band below the map: black legend text and scale bar on white
    task = env.unwrapped.task
    band = img[-(14 * (len(task.LEGEND) // 3 + 1) + 6):]
    assert (band.min(axis=2) < 60).sum() > 100 and (band.min(axis=2) == 255).mean() > 0.7
    env.close()


def _make_box_env(floor):
    return lambda: _make(floor)


def test_async_vector_env_spawn(tmp_path):
    floor = _box_floor(tmp_path)
    envs = gym.vector.AsyncVectorEnv([_make_box_env(floor) for _ in range(2)], context="spawn")
    try:
        obs, infos = envs.reset(seed=[0, 1])
        assert obs["laser"].shape == (2, 61)
        for _ in range(3):
            obs, rew, term, trunc, infos = envs.step({"motion": np.tile(np.array([0.2, 0.0], np.float32), (2, 1)),
                                                      "deliver": np.zeros(2, np.int64)})
        assert rew.shape == (2,) and np.all(np.isfinite(rew))
        assert obs["forward"].shape == (2, 24, 32, 1)
    finally:
        envs.close()


def _two_doors_floor(tmp_path):
    """An 8 x 6 m box halved by a wall at x = 4 with two doors, one on the straight way from
    'a' to 'b' (y = 1.2) and one 3.6 m round (y = 4.8)."""
    from sim.floorplan import save_floorplan
    from sim.world import box_room_plan

    plan = box_room_plan(width=8.0, depth=6.0, name="two_doors", extra={
        "walls": [{"id": "mid", "start": [4.0, 0.0], "end": [4.0, 6.0], "material": "wall"}],
        "doors": [{"id": "door_s", "wall": "mid", "center": [4.0, 1.2], "width": 1.0},
                  {"id": "door_n", "wall": "mid", "center": [4.0, 4.8], "width": 1.0}],
        "places": [{"name": "a", "pose": [1.5, 1.2, 0.0], "kind": "delivery"},
                   {"name": "b", "pose": [6.5, 1.2, 0.0], "kind": "delivery"},
                   {"name": "c", "pose": [4.45, 3.0, 0.0], "kind": "delivery"}],
        "routes": [{"name": "tour", "waypoints": [[1.5, 1.2], [6.5, 1.2]]}]})
    return str(save_floorplan(plan, tmp_path / "two_doors.json"))


def test_the_tour_guide_goes_round_a_door_that_shuts_across_its_way(tmp_path):
    """The straight door shuts 2 s into the tour for 200 s: the guide takes the other door
    and names 'b' long before the first reopens (it used to push at the shut door)."""
    env = gym.make("ratsim/Delivery-v0", floor=_two_doors_floor(tmp_path), people=False, doors=True,
                   door_schedules=(("door_s", (2.0, 200.0), True), ("door_n", (), True)),
                   sensors={"forward": {"width": 32, "height": 24}, "laser": {"beams": 61}},
                   odometry_noise="none")
    obs, info = env.reset(seed=0, options={"tour": True, "start": "a", "time_limit_s": 150.0})
    task = env.unwrapped.task
    named, ys = None, []
    while named is None:
        obs, _, terminated, truncated, info = env.step(info["guide_action"])
        ys.append(info["pose"][1])
        if info.get("tour_place") == "b":
            named = info["t"]
        assert not (terminated or truncated), "the guide never reached b"
    assert task.closed_doors(named) == ("door_s",)
    assert named < 100.0 and max(ys) > 4.0      # through the north door, well before the south one opens
    env.close()
