"""The fetch benchmark's per-instruction record and map (scorer side): a scripted declaration's
world position, verdict and the object's true place as ``instructions.json`` keeps them, and
the map of the agent's graph over the floor."""

import json
import math

import gymnasium as gym
import numpy as np

from benchmarks.kinds.fetch import RigidFit, instruction_record, plot_fetch_map
from ratslam.navgraph import NavigationGraph
from tasks.registration import register_envs

register_envs()


def _act(ptz=(0.0, 0.0, 1.0), declare=0, position=(0.0, 0.0)):
    return {"motion": np.zeros(2, np.float32), "ptz": np.array(ptz, np.float32), "declare": declare,
            "position": np.array(position, np.float32)}


def test_a_wrong_declaration_is_recorded_where_it_was_made_beside_the_objects_true_place(tmp_path):
    env = gym.make("ratsim/Fetch-v0", floor="office_small", odometry_noise="none",
                   sensors={"ptz": {"width": 160, "height": 120}, "laser": {"beams": 91}})
    try:
        task = env.unwrapped.task
        env.reset(seed=1)
        env.reset(options={"continue": True, "change": "none"})
        name, room = task.instruction
        _, _, _, _, info = env.step(_act())
        x, y, th = info["pose"]
        ox, oy = info["object_xy"]
        # a point 0.7 m east of the object, given in the robot's frame as an agent declares
        wx, wy = ox + 0.7, oy
        rel = (math.cos(th) * (wx - x) + math.sin(th) * (wy - y), -math.sin(th) * (wx - x) + math.cos(th) * (wy - y))
        _, _, terminated, _, info = env.step(_act(declare=1, position=rel))
        assert terminated and info["outcome"] in ("wrong_position", "wrong_room")
        assert np.allclose(info["declared_xy"], (wx, wy), atol=1e-3)
        record = instruction_record(0, task, info, info["metrics"], [(name, room, "here", rel, "scripted")])
    finally:
        env.close()
    assert record["object"] == name and record["room"] == room and record["declared"] == "here"
    assert record["how"] == "scripted" and not record["success"]
    assert abs(math.hypot(*np.subtract(record["declared_xy"], record["object_xy"])) - 0.7) < 1e-3
    assert abs(record["declared_error_m"] - 0.7) < 1e-3 and record["object_room"] == room
    json.dumps(record)   # the record is plain JSON


def test_the_agents_graph_is_laid_over_the_floor_by_the_fit_of_its_track_to_the_truth(tmp_path):
    """The rigid fit (every tenth pair kept) recovers a known rotation and shift exactly, and the
    map of the graph and the declarations is drawn with it."""
    rng = np.random.default_rng(3)
    est = rng.uniform(-5, 5, (200, 2))
    th, shift = 0.3, np.array([3.0, 2.0])
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    fit = RigidFit()
    for a, b in zip(est, est @ rot.T + shift):
        fit.add(a, b)
    assert np.allclose(fit.transform([[0.0, 0.0], [1.0, 0.0]]), [shift, shift + rot[:, 0]], atol=1e-9)
    from sim.floorplan import load_floorplan

    g = NavigationGraph()
    for x in np.arange(0.0, 4.1, 0.25):
        g.update((x, 0.0, 0.0))
    g.name_room("room_2")
    records = [{"instruction": 0, "object": "book", "success": False, "declared_xy": [4.0, 3.0], "object_xy": [4.5, 3.2]},
               {"instruction": 1, "object": "rice", "success": True, "declared_xy": [5.0, 2.5], "object_xy": None}]
    out = plot_fetch_map(load_floorplan("office_small"), g, fit, records, tmp_path / "fetch_map.png")
    assert out.is_file() and out.stat().st_size > 10_000
