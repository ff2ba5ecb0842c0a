"""Worlds built from floor plans: compile cleanly, merged static geometry, doors, people, furniture."""

import math
from pathlib import Path

import numpy as np
import pytest

import assets
from sim.config import LaserConfig, SensorsConfig, SimConfig, sensors_from_names
from sim.dynamics import PERSON_PASS_GAP_M, PERSON_SIDESTEP_SPEED, PERSON_YIELD_GAP_M
from sim.errors import ConfigError
from sim.floorplan import builtin_floorplans, load_floorplan
from sim.simulator import Simulator
from sim.world import COLLIDER_GROUP, VISUAL_GROUP, box_room_plan, merged_box_mesh

EXACT_LASER = SensorsConfig(forward=None, laser=LaserConfig(noise_sigma=0.0))


def door_room(schedule=(1.0,), open_=False):
    return box_room_plan(width=8.0, depth=4.0, extra={
        "doors": [{"id": "d1", "wall": "w1", "position": 2.0, "width": 1.0, "open": open_, "schedule": list(schedule)}],
        "people": [{"id": "p1", "path": [[2.0, 3.0], [6.0, 3.0]], "speed": 1.0, "loop": False}],
        "furniture": [{"id": "t1", "type": "table", "pose": [4.0, 1.0, 0.0], "movable": True},
                      {"id": "s1", "type": "shelf", "pose": [1.0, 3.7, 0.0]}],
    })


PLANS = sorted(builtin_floorplans())


def _plan(name):
    if name == "<door_room>":
        return door_room()
    if name.startswith("<generated"):
        floorgen = pytest.importorskip("sim.floorgen")
        return floorgen.generate_floorplan(int(name.strip("<>").split(":")[1]))
    return load_floorplan(name)


@pytest.mark.parametrize("name", PLANS + ["<door_room>", "<generated:3>"])
def test_floor_compiles_and_simulates_one_second_without_warnings(name):
    plan = _plan(name)
    cfg = SimConfig(sensors=sensors_from_names(["forward", "panorama", "laser"]))
    sim = Simulator(plan, cfg, seed=0)
    frame = sim.reset()
    for _ in range(10):
        frame = sim.step(0.3, 0.1)
    assert frame.t == pytest.approx(1.0)
    assert int(sim.data.warning.number.sum()) == 0
    assert np.isfinite(sim.data.qpos).all()
    assert math.hypot(frame.x - sim.plan.routes[0].waypoints[0][0], frame.y - sim.plan.routes[0].waypoints[0][1]) > 0.1
    assert sim.room() is not None
    sim.close()


def test_builtin_floors_exist():
    assert "office_small" in PLANS


@pytest.mark.parametrize("name", PLANS)
def test_static_geometry_is_merged_for_rendering(name):
    sim = Simulator(name, SimConfig(sensors=SensorsConfig(forward=None, laser=None)), seed=0)
    m = sim.model
    static = m.geom_bodyid == 0
    colliders = int(np.sum(static & (m.geom_group == COLLIDER_GROUP)))
    drawn = int(np.sum(static & (m.geom_group == VISUAL_GROUP)))
    solids = len(sim.plan.wall_segments_with_gaps()) + len(sim.plan.furniture)
    assert colliders == solids
    materials = len({b.material for b in sim.plan.wall_segments_with_gaps()} | {f.material or f.type for f in sim.plan.furniture})
    keys = len({d.texture_key for d in sim.plan.decoration_placements()})
    assert drawn <= materials + keys + 3  # floor, ceiling, light panels
    assert drawn < solids


def test_merged_box_mesh_matches_boxes():
    verts, faces, uv = merged_box_mesh([((1.0, 2.0, 0.5), (0.5, 0.1, 0.5), 0.0), ((0.0, 0.0, 1.0), (1.0, 0.5, 1.0), math.pi / 2)])
    assert verts.shape == (48, 3) and faces.shape == (24, 3) and uv.shape == (48, 2)
    a = verts[:24]
    assert np.allclose(a.min(0), [0.5, 1.9, 0.0]) and np.allclose(a.max(0), [1.5, 2.1, 1.0])
    b = verts[24:]  # rotated 90 deg: x and y extents swap
    assert np.allclose(b.min(0), [-0.5, -1.0, 0.0]) and np.allclose(b.max(0), [0.5, 1.0, 2.0])
    # triangles wind outward: normals point away from the box centre
    tri = verts[faces[:12]]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = tri.mean(1) - np.array([1.0, 2.0, 0.5])
    assert (np.einsum("ij,ij->i", n, out) > 0).all()


def test_door_opens_on_schedule_and_laser_sees_through():
    sim = Simulator(door_room(schedule=(1.0,), open_=False), SimConfig(sensors=EXACT_LASER, people=False), seed=0)
    frame = sim.reset(pose=(6.0, 2.0, 0.0))
    mid = len(frame.laser) // 2
    closed = frame.laser[mid]
    assert closed == pytest.approx(8.0 - 6.0 - 0.16 - 0.02, abs=0.03)  # door leaf on the wall's centre line
    assert sim.door_states() == {"d1": 0.0}
    for _ in range(30):
        frame = sim.step(0.0, 0.0)
    assert sim.door_states()["d1"] == 1.0
    assert frame.laser[mid] > closed + 1.0  # the opening is clear


def _hold_run(safety, enter_at=0.0, steps=40):
    """Robot in d1's doorway (from t = ``enter_at``) while the door's schedule shuts it at t = 1."""
    sim = Simulator(door_room(schedule=(1.0,), open_=True), SimConfig(sensors=EXACT_LASER, people=False, door_safety=safety), seed=0)
    sim.reset(pose=(6.0, 2.0, 0.0) if enter_at else (8.0, 2.0, 0.0))
    states = []
    for _ in range(steps):
        if enter_at and abs(sim.t - enter_at) < 1e-9:
            sim.set_pose(8.0, 1.9, 0.0)
        sim.step(0.0, 0.0)
        states.append(sim.door_states()["d1"])
    return sim, np.array(states)


def test_a_closing_door_holds_open_while_the_robot_is_in_its_doorway():
    sim, states = _hold_run(True)
    assert states.min() == 1.0  # never started closing
    assert np.allclose(sim.pose[:2], (8.0, 2.0), atol=0.01)  # and never pushed the robot
    sim.set_pose(6.0, 2.0, 0.0)  # out of the doorway: it shuts at its usual speed
    for _ in range(int(math.ceil(1.5 / 0.1)) + 1):
        sim.step(0.0, 0.0)
    assert sim.door_states()["d1"] == 0.0
    # without the safety sensor the leaf shuts on schedule and shoves the robot aside
    sim, states = _hold_run(False)
    assert states[-1] == 0.0
    assert math.dist(sim.pose[:2], (8.0, 2.0)) > 0.2


def test_a_door_already_closing_reopens_for_the_robot():
    _, states = _hold_run(True, enter_at=1.2)
    k = int(round(1.2 / 0.1))
    assert 0.8 < states[k - 1] < 0.9  # closing when the robot stepped in
    assert states[k] > states[k - 1]  # then it reverses
    assert states[-1] == 1.0


def test_a_shut_door_does_not_open_for_the_robot():
    sim = Simulator(door_room(schedule=(), open_=False), SimConfig(sensors=EXACT_LASER, people=False), seed=0)
    sim.reset(pose=(7.66, 2.0, 0.0))  # against the shut leaf, inside the sensor's reach
    assert sim.dynamics.in_doorways(sim.pose[:2], sim._robot_radius).tolist() == [True]
    for _ in range(20):
        sim.step(0.0, 0.0)
    assert sim.door_states()["d1"] == 0.0


def test_people_walk_their_paths_as_obstacles():
    plan = door_room()
    sim = Simulator(plan, SimConfig(sensors=EXACT_LASER), seed=0)
    sim.reset(pose=(4.0, 1.8, math.pi / 2))  # facing the person's path at y = 3
    seen = []
    for _ in range(40):
        frame = sim.step(0.0, 0.0)
        body = sim.model.body("person:p1").id
        assert np.allclose(sim.data.xpos[body][:2], plan.people[0].position_at(sim.t), atol=1e-9)
        seen.append(frame.laser[len(frame.laser) // 2])
    seen = np.array(seen)
    wall = 4.0 - 0.05 - 1.8 - 0.16
    assert seen.max() == pytest.approx(wall, abs=0.03)  # nobody in front
    assert seen.min() < wall - 0.5  # the person passed in front


def _walker_meets_robot(people_yield_s: float, steps: int = 40):
    """The door room's walker (from (2, 3), east at 1 m/s) and the robot standing on its path
    at (4.5, 3), facing it; returns the simulator, the walker's x per step and the collisions."""
    sim = Simulator(door_room(), SimConfig(sensors=EXACT_LASER, people_yield_s=people_yield_s), seed=0)
    sim.reset(pose=(4.5, 3.0, math.pi))
    body = sim.model.body("person:p1").id
    xs, hits = [], []
    for _ in range(steps):
        frame = sim.step(0.0, 0.0)
        xs.append(float(sim.data.xpos[body][0]))
        hits.append(frame.collision)
    return sim, np.array(xs), np.array(hits)


def test_a_walker_waits_for_the_robot_in_its_way_with_people_yield_s():
    """By default people walk their paths through the robot (a collision); with
    ``people_yield_s`` the walker stops short of the robot standing in its way, and once the
    robot has gone walks on, as far behind its timetable as it waited."""
    _, xs, hits = _walker_meets_robot(0.0)
    assert hits.any() and xs.max() > 4.5
    sim, xs, hits = _walker_meets_robot(10.0)
    reach = 0.25 + sim._robot_radius
    assert not hits.any() and xs.max() < 4.5 - reach
    assert xs.max() > 4.5 - reach - PERSON_YIELD_GAP_M - 0.15   # walked up to it (0.1 m a step)
    assert np.allclose(xs[-10:], xs[-1])                   # and stands there
    waited = float(sim.dynamics._wait[0])
    assert waited > 1.0
    sim.set_pose(4.5, 1.0, 0.0)                            # out of the way: on it walks
    person = sim.plan.people[0]
    for _ in range(10):
        sim.step(0.0, 0.0)
    x = float(sim.data.xpos[sim.model.body("person:p1").id][0])
    assert x == pytest.approx(float(person.position_at(sim.t - waited)[0]), abs=1e-9) and x > xs[-1] + 0.5


def test_a_walker_waits_for_the_robot_only_people_yield_s_at_a_time():
    """A robot that never moves cannot hold a walker for ever: after 1 s it walks on through."""
    sim, xs, hits = _walker_meets_robot(1.0)
    assert float(sim.dynamics._wait[0]) == pytest.approx(1.0, abs=1e-6)
    assert hits.any() and xs.max() > 4.5
    with pytest.raises(ConfigError) as e:
        Simulator(door_room(), SimConfig(sensors=EXACT_LASER, people_yield_s=-1.0), seed=0)
    assert e.value.field == "sim.people_yield_s"


def test_a_walker_does_not_wait_for_a_robot_behind_it():
    """The robot behind the walker (not in its way) holds nobody up: it walks to its timetable."""
    sim = Simulator(door_room(), SimConfig(sensors=EXACT_LASER, people_yield_s=10.0), seed=0)
    sim.reset(pose=(1.5, 2.5, 0.0))      # the walker starts at (2, 3) going east: the robot is near, behind it
    assert sim.dynamics.in_walkers_way(0.5, sim.pose[:2], sim._robot_radius).tolist() == [False]
    person = sim.plan.people[0]
    for _ in range(20):
        sim.step(0.0, 0.0)
        assert np.allclose(sim.data.xpos[sim.model.body("person:p1").id][:2], person.position_at(sim.t), atol=1e-9)


def test_furniture_displaced_by_seed_only_if_movable():
    plan = door_room()
    a = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None, laser=None)), seed=1).furniture
    b = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None, laser=None)), seed=1).furniture
    c = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None, laser=None)), seed=2).furniture
    assert a == b
    moved = {f.id: (f.x, f.y) for f in a}
    other = {f.id: (f.x, f.y) for f in c}
    assert moved["s1"] == (1.0, 3.7)  # fixed furniture stays
    assert moved["t1"] != (4.0, 1.0) and moved["t1"] != other["t1"]
    assert math.hypot(moved["t1"][0] - 4.0, moved["t1"][1] - 1.0) <= 0.1 * math.sqrt(2) + 1e-9


def test_room_ground_truth_follows_robot():
    plan = load_floorplan("office_small")
    sim = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None, laser=None)), seed=0)
    for room in plan.rooms[:3]:
        cx, cy = room.centroid
        if plan.room_at(cx, cy) != room.name:
            continue
        sim.set_pose(cx, cy, 0.0)
        assert sim.room() == room.name


def test_objects_have_ground_truth_poses():
    meshes = {p.stem for p in Path(assets.path("objects")).glob("*.obj")} if Path(assets.path("objects")).is_dir() else set()
    plans = [load_floorplan(n) for n in PLANS]
    with_objects = [(p, [o for o in p.objects if o.name in meshes]) for p in plans]
    with_objects = [(p, objs) for p, objs in with_objects if objs]
    if not with_objects:
        pytest.skip("no floor places an object whose mesh is in assets/objects yet")
    plan, objs = with_objects[0]
    sim = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None, laser=None), displace_furniture=False), seed=0)
    poses = sim.object_poses()
    for o in objs:
        x, y, z, yaw = plan.object_pose(o)
        assert poses[o.name] == pytest.approx((x, y, z, yaw))
        body = sim.model.body(f"object:{o.name}").id
        assert np.allclose(sim.data.xpos[body], (x, y, z))


def test_person_walking_into_robot_is_a_collision_but_does_not_push_it():
    sim = Simulator(door_room(), SimConfig(sensors=SensorsConfig(forward=None, laser=None)), seed=0)
    sim.reset(pose=(4.0, 3.0, 0.0))  # standing on the person's path
    frames = [sim.step(0.0, 0.0) for _ in range(60)]
    hits = [f.collision for f in frames]
    assert any(hits) and not all(hits)
    # the robot stands in open floor, so every collision here is the walker, and says so
    assert [f.person_contact for f in frames] == hits
    x, y, th = sim.pose
    assert math.hypot(x - 4.0, y - 3.0) < 0.01 and abs(th) < 0.01
    assert abs(sim.data.qpos[2] - sim.config.robot.wheel_radius) < 0.005  # still on its wheels


def test_follower_drives_the_tour_back_and_forth_without_collisions():
    from sim.follower import RouteFollower
    from sim.sensors import laser_angles
    from sim.world import tour_route

    plan = box_room_plan(width=8.0, depth=4.0, furniture=[{"id": "b", "type": "bin", "pose": [4.0, 3.4, 0.0]}])
    sim = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None)), seed=0)
    route = tour_route(plan)
    driver = RouteFollower(route.waypoints, route.loop, sim.config.robot, laser_angles(181, 180.0))
    frame = sim.reset()
    xs, hits = [], 0
    for _ in range(500):  # 50 s: 6 m each way at 0.4 m/s, turning at the ends
        v, w = driver.command(frame.pose, frame.laser, frame.collision)
        frame = sim.step(v, w)
        xs.append(frame.x)
        hits += frame.collision
    assert driver.laps >= 2 and hits == 0
    assert max(xs) > 6.6 and min(xs[100:]) < 1.4  # reached both ends
    assert abs(frame.y - 2.0) < 0.3


def test_follower_waits_for_an_obstacle_in_its_way():
    from sim.follower import RouteFollower
    from sim.sensors import laser_angles

    plan = box_room_plan(width=8.0, depth=4.0, furniture=[{"id": "box", "type": "cabinet", "pose": [5.0, 2.0, 0.0]}])
    sim = Simulator(plan, SimConfig(sensors=SensorsConfig(forward=None)), seed=0)
    driver = RouteFollower([(1.0, 2.0), (7.0, 2.0)], False, sim.config.robot, laser_angles(181, 180.0))
    frame = sim.reset()
    for _ in range(130):  # reaches the cabinet after ~10 s, then waits (it backs off after 6 s blocked)
        frame = sim.step(*driver.command(frame.pose, frame.laser, frame.collision))
        assert not frame.collision
    front = frame.x + sim.config.robot.body_length / 2
    assert 4.6 - 0.3 < front < 4.6  # stopped just short of the cabinet's face (x = 4.6)


def _walker_passes_robot(robot_y: float, sidestep_m: float, path_y: float = 3.0, steps: int = 60):
    """A walker on y = ``path_y`` (east at 1 m/s from x = 1) and the robot standing at
    (4.5, ``robot_y``); returns the simulator and the walker's (x, y) per step."""
    plan = box_room_plan(width=8.0, depth=4.0, extra={
        "people": [{"id": "p1", "path": [[1.0, path_y], [7.5, path_y]], "speed": 1.0, "loop": False}]})
    sim = Simulator(plan, SimConfig(sensors=EXACT_LASER, people_sidestep_m=sidestep_m), seed=0)
    sim.reset(pose=(4.5, robot_y, math.pi))
    body = sim.model.body("person:p1").id
    xy = []
    for _ in range(steps):
        sim.step(0.0, 0.0)
        xy.append(np.array(sim.data.xpos[body][:2]))
    return sim, np.array(xy)


def test_a_walker_steps_round_the_robot_with_people_sidestep_m():
    """By default a walker keeps to its path, through the robot; with ``people_sidestep_m`` it
    steps aside, passes the robot's body at least PERSON_PASS_GAP_M clear, and steps back onto
    its path once past, on its timetable."""
    _, xy = _walker_passes_robot(3.0, 0.0)
    assert np.hypot(xy[:, 0] - 4.5, xy[:, 1] - 3.0).min() < 0.05
    sim, xy = _walker_passes_robot(3.0, 1.0)
    gap = np.hypot(xy[:, 0] - 4.5, xy[:, 1] - 3.0) - 0.25 - sim._robot_radius
    assert gap.min() >= PERSON_PASS_GAP_M - 0.05, gap.min()
    assert np.abs(xy[:, 1] - 3.0).max() <= 1.0 + 1e-9
    person = sim.plan.people[0]
    assert np.allclose(xy[-1], person.position_at(sim.t), atol=1e-6)    # back on its path, on time
    assert np.all(np.abs(np.diff(xy[:, 1])) <= PERSON_SIDESTEP_SPEED * 0.1 + 1e-9)  # no jumps sideways


def test_a_walker_steps_round_on_the_side_with_room_or_keeps_its_line():
    """The walker steps to the side away from the wall when the nearer side has no room; with
    neither side within ``people_sidestep_m`` free it keeps its line (through the robot)."""
    sim, xy = _walker_passes_robot(3.2, 1.0, path_y=3.4)
    clear = sim.dynamics._clearance(xy)
    assert clear.min() >= 0.25 - 1e-6 and xy[:, 1].min() < 3.4 - 0.5     # went south, clear of the north wall
    gap = np.hypot(xy[:, 0] - 4.5, xy[:, 1] - 3.2) - 0.25 - sim._robot_radius
    assert gap.min() >= PERSON_PASS_GAP_M - 0.05
    _, xy = _walker_passes_robot(3.0, 0.3)
    assert np.hypot(xy[:, 0] - 4.5, xy[:, 1] - 3.0).min() < 0.05
    with pytest.raises(ConfigError) as e:
        Simulator(door_room(), SimConfig(sensors=EXACT_LASER, people_sidestep_m=float("nan")), seed=0)
    assert e.value.field == "sim.people_sidestep_m"
