"""ratsim/Fetch-v0: spaces, check_env, rendering, bad input, and declarations judged against
the simulator's ground truth on scripted episodes (the test is the scorer: it aims the camera
from the true pose; an agent never could)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tasks.errors import TaskError
from tasks.fetch import AGENT_INFO_KEYS
from tasks.registration import register_envs
from tasks.wrappers import AgentInfo, OracleError

register_envs()

SMALL = {"ptz": {"width": 160, "height": 120}, "laser": {"beams": 91}}


def _make(**kw):
    kw.setdefault("sensors", SMALL)
    kw.setdefault("odometry_noise", "none")
    return gym.make("ratsim/Fetch-v0", floor="office_small", **kw)


def _act(v=0.0, w=0.0, ptz=(0.0, 0.0, 1.0), declare=0, position=(0.0, 0.0)):
    return {"motion": np.array([v, w], np.float32), "ptz": np.array(ptz, np.float32), "declare": declare,
            "position": np.array(position, np.float32)}


@pytest.fixture(scope="module")
def env():
    e = _make(render_mode="rgb_array")
    yield e
    e.close()


def _viewpoint(task, name, room):
    """A free pose in ``room`` 1.2-2.5 m from the object, facing it, from which it is in view
    with the head aimed at it (ground truth: the test's, as a scorer)."""
    x, y, z, _ = task._poses[name]
    for r in (1.5, 2.0, 1.2, 2.5):
        for a in np.linspace(-math.pi, math.pi, 24, endpoint=False):
            px, py = x + r * math.cos(a), y + r * math.sin(a)
            if not task.grid.is_free(px, py) or task.plan.room_at(px, py) != room:
                continue
            th = a + math.pi
            task.sim.set_pose(px, py, th)
            cam = task.sim.data.cam_xpos[task.sim.model.camera("ptz").id]
            tilt = math.degrees(math.atan2(z + task._heights[name] / 2 - cam[2], r))
            s = task.sim.sensors.ptz.state
            s.pan = s.target_pan = 0.0
            s.tilt = s.target_tilt = tilt
            if task.in_view(name):
                return (px, py, th), tilt
    raise AssertionError("no viewpoint found")


def _settle(env, ptz, steps=12):
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(_act(ptz=ptz))
        assert not terminated
    return obs, info


def _relative(info):
    x, y, th = info["pose"]
    dx, dy = np.asarray(info["object_xy"]) - (x, y)
    return (math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy)


def test_spaces_hold_no_ground_truth_and_check_env_passes(env):
    obs, info = env.reset(seed=0)
    assert set(obs) == {"ptz", "odometry", "laser", "ptz_state", "instruction"}
    assert env.observation_space.contains(obs)
    assert set(env.action_space.spaces) == {"motion", "ptz", "declare", "position"}
    assert env.action_space["declare"].n == 3
    # the instruction names the object and the room it is in (nothing moved yet)
    task = env.unwrapped.task
    obj, room = info["object"], info["room"]
    assert env.unwrapped.object_names[obs["instruction"]["object"]] == obj
    assert env.unwrapped.room_names[obs["instruction"]["room"]] == room
    assert task.plan.room_at(*info["object_xy"]) == room
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    check_env(env.unwrapped, skip_render_check=False)


def test_same_seed_same_placement_and_objects_on_furniture_in_their_rooms():
    a, b = _make(), _make()
    try:
        a.reset(seed=5)
        b.reset(seed=5)
        ta, tb = a.unwrapped.task, b.unwrapped.task
        assert ta._poses == tb._poses
        for name, (x, y, z, _) in ta._poses.items():
            assert ta.plan.room_at(x, y) in ta.room_names
            assert z > 0.3  # on a top, not on the floor
            # the simulator's ground truth is where the task put it
            assert np.allclose(ta.sim.object_poses()[name][:3], (x, y, z))
        a.reset(seed=6)
        assert ta._poses != tb._poses
    finally:
        a.close()
        b.close()


def test_declarations_are_judged_from_ground_truth(env):
    task = env.unwrapped.task
    env.reset(seed=1)
    name, room = task.instruction
    pose, tilt = _viewpoint(task, name, room)
    ptz = (0.0, tilt, 1.0)
    env.reset(options={"object": name, "room": room, "start": pose, "continue": True})
    obs, info = _settle(env, ptz)
    assert obs["ptz_state"][3] == 0.0  # the head has stopped
    rel = _relative(info)
    # right place, in view, in the room: a success, with the bonus
    obs, reward, terminated, truncated, info = env.step(_act(ptz=ptz, declare=1, position=rel))
    assert terminated and info["success"] and info["outcome"] == "success"
    assert info["declared_error_m"] < 0.05 and reward > 5
    m = info["metrics"]
    assert m["success"] == 1 and m["false_declarations"] == 0 and 0 < m["spl"] <= 1

    # 0.6 m off: wrong position (the radius is 0.5 m)
    env.reset(options={"object": name, "room": room, "start": pose, "continue": True, "change": "none"})
    _settle(env, ptz)
    obs, reward, terminated, _, info = env.step(_act(ptz=ptz, declare=1, position=(rel[0] + 0.6, rel[1])))
    assert terminated and info["outcome"] == "wrong_position" and info["declared_error_m"] == pytest.approx(0.6, abs=0.05)
    assert info["metrics"]["false_declarations"] == 1 and reward < 0

    # the right point with the camera turned away: not in view
    env.reset(options={"object": name, "room": room, "start": pose, "continue": True, "change": "none"})
    away = (170.0, tilt, 1.0)
    _, info = _settle(env, away, steps=30)
    rel = _relative(info)
    _, _, terminated, _, info = env.step(_act(ptz=away, declare=1, position=rel))
    assert terminated and info["outcome"] == "not_in_view"

    # "absent" while it is there: a false declaration
    env.reset(options={"object": name, "room": room, "start": pose, "continue": True, "change": "none"})
    _, _, terminated, _, info = env.step(_act(declare=2))
    assert terminated and info["outcome"] == "object_present" and not info["success"]

    # the same object, named in another room: "absent" is right there
    other = next(r for r in task.room_names if r != room)
    env.reset(options={"object": name, "room": other, "start": pose, "continue": True, "change": "none"})
    _, _, terminated, _, info = env.step(_act(declare=2))
    assert info["outcome"] == "success"


def test_declaring_from_outside_the_named_room_fails(env):
    task = env.unwrapped.task
    env.reset(seed=2)
    name, room = task.instruction
    pose, tilt = _viewpoint(task, name, room)
    # a pose in the corridor, the same relative offset declared: wrong room
    corridor = next(r.name for r in task.plan.rooms if r.kind == "corridor")
    rows, cols = np.nonzero(task.grid.free)
    xs, ys = task.grid.cell_to_world(rows, cols)
    k = next(i for i in range(0, len(xs), 7) if task.plan.room_at(xs[i], ys[i]) == corridor)
    env.reset(options={"object": name, "room": room, "start": (xs[k], ys[k], 0.0), "continue": True, "change": "none"})
    _, _, _, _, info = env.step(_act())
    _, _, terminated, _, info = env.step(_act(declare=1, position=_relative(info)))
    assert terminated and info["outcome"] == "wrong_room"


def test_removed_and_moved_objects(env):
    task = env.unwrapped.task
    env.reset(seed=3)
    name, room = task.instruction
    before = np.array(task._poses[name][:2])
    _, info = env.reset(options={"object": name, "continue": True, "change": "move"})
    assert info["changed"] == "move" and info["object_present"] and info["room"] == room
    assert info["object_room"] == room and np.hypot(*(info["object_xy"] - before)) > 1e-3
    assert np.allclose(task.sim.object_poses()[name][:2], info["object_xy"])
    _, info = env.reset(options={"object": name, "continue": True, "change": "remove"})
    assert info["changed"] == "remove" and not info["object_present"] and info["room"] == room
    assert task.sim.object_poses()[name][2] < -1  # below the floor: no camera sees it
    _, _, terminated, _, info = env.step(_act(declare=1, position=(1.0, 0.0)))
    assert terminated and info["outcome"] == "object_absent"
    _, info = env.reset(options={"object": name, "continue": True})
    assert not info["object_present"]  # stays removed while the episodes continue
    _, _, _, _, info = env.step(_act(declare=2))
    assert info["success"] and info["metrics"]["absent_episode"] == 1


def test_changes_are_drawn_only_for_objects_asked_for_before():
    e = _make(move_probability=0.5, remove_probability=0.5)
    try:
        _, info = e.reset(seed=4)
        first = info["object"]
        assert info["changed"] == "none"
        others = [n for n in e.unwrapped.object_names if n != first]
        _, info = e.reset(options={"object": others[0], "continue": True})
        assert info["changed"] == "none"  # never asked for: nobody searched for it yet
        _, info = e.reset(options={"object": first, "continue": True})
        assert info["changed"] in ("move", "remove")  # probabilities sum to 1
    finally:
        e.close()


@pytest.mark.parametrize("options,field", [
    ({"object": "teapot"}, "options.object"),
    ({"room": "attic"}, "options.room"),
    ({"change": "swap"}, "options.change"),
    ({"goal": "room_1"}, "options.goal"),
])
def test_bad_options_name_the_value(env, options, field):
    with pytest.raises(TaskError) as e:
        env.reset(seed=0, options=options)
    assert e.value.field == field and list(options.values())[0] in str(e.value)


@pytest.mark.parametrize("ptz,field", [
    ((float("nan"), 0.0, 1.0), "action.ptz.pan_deg"),
    ((0.0, -45.0, 1.0), "action.ptz.tilt_deg"),
    ((0.0, 0.0, 20.0), "action.ptz.zoom"),
])
def test_bad_ptz_targets_name_the_value(env, ptz, field):
    env.reset(seed=0)
    with pytest.raises(TaskError) as e:
        env.step(_act(ptz=ptz))
    assert e.value.field == (field if not math.isnan(ptz[0]) else "action.ptz")
    if not math.isnan(ptz[0]):
        assert str(max(ptz[1:], key=abs)).rstrip("0").rstrip(".") in str(e.value)


def test_bad_construction_names_the_value():
    with pytest.raises(TaskError) as e:
        _make(objects=("teapot",))
    assert e.value.field == "fetch.objects" and "teapot" in str(e.value)
    with pytest.raises(TaskError) as e:
        _make(rooms=("attic",))
    assert e.value.field == "fetch.rooms"
    with pytest.raises(TaskError) as e:
        _make(remove_probability=1.5)
    assert e.value.field == "fetch.remove_probability"
    with pytest.raises(TaskError) as e:
        _make(sensors={"laser": {}})
    assert e.value.field == "sensors.ptz"


def test_agent_info_hides_ground_truth_and_the_tour_names_rooms_truly():
    """On the guide's tour the teacher names each stop's room; it is the room the robot is
    really in. An agent behind AgentInfo reads only the teacher's words."""
    e = AgentInfo(_make(sensors={"ptz": {"width": 32, "height": 24}, "laser": {"beams": 61}}, rooms=("room_2", "room_4")),
                  AGENT_INFO_KEYS)
    try:
        obs, info = e.reset(seed=0, options={"tour": True})
        with pytest.raises(OracleError):
            info["object_xy"]
        named = []
        for _ in range(20000):
            act = info["guide_action"]
            obs, _, terminated, truncated, info = e.step(act)
            if info["tour_room"]:
                named.append(info["tour_room"])
                assert e.truth["robot_room"] == info["tour_room"]
            if terminated or truncated:
                break
        assert terminated and e.truth["outcome"] == "tour_done"
        task = e.unwrapped.task
        assert set(task.room_names) <= set(named)
        # the guide stopped at spots spread over each room, not only at its place
        views = [s for s in task.tour_plan.stops if "_view_" in s]
        assert views and {task.plan.room_at(task.plan.place(s).x, task.plan.place(s).y) for s in views} == set(task.room_names)
    finally:
        e.close()
