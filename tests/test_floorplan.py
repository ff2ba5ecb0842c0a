"""Floor-plan schema, loader, validation errors, queries, built-in floors, plotting, textures."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from sim.errors import FloorPlanError, RenderError
from sim.floorplan import (FORMAT, FURNITURE_TYPES, FloorPlan, ValidationConfig, builtin_floorplans, floorplan_to_dict,
                           load_floorplan, parse_floorplan, save_floorplan)

ROBOT_R = 0.25


def base_plan() -> dict:
    """Two 5 x 6 m rooms side by side joined by a 1 m door; a table; two places; a loop."""
    return {
        "format": FORMAT, "name": "two_rooms", "seed": 1,
        "materials": {"paint_white": {"pattern": "plain", "color": [230, 230, 230]}},
        "rooms": [
            {"name": "a", "kind": "office", "polygon": [[0, 0], [5, 0], [5, 6], [0, 6]]},
            {"name": "b", "kind": "lab", "polygon": [[5, 0], [10, 0], [10, 6], [5, 6]]},
        ],
        "walls": [
            {"id": "s", "start": [0, 0], "end": [10, 0]},
            {"id": "n", "start": [0, 6], "end": [10, 6],
             "decorations": [{"kind": "poster", "position": 2.0, "side": "right", "width": 0.6, "height": 0.8, "z": 1.5, "seed": 3}]},
            {"id": "w", "start": [0, 0], "end": [0, 6]},
            {"id": "e", "start": [10, 0], "end": [10, 6]},
            {"id": "mid", "start": [5, 0], "end": [5, 6]},
        ],
        "doors": [{"id": "d", "wall": "mid", "position": 3.0, "width": 1.0, "open": True, "schedule": [10.0, 20.0]}],
        "furniture": [{"id": "t1", "type": "table", "pose": [2.5, 1.0, 0.0]}],
        "lights": [{"id": "l1", "position": [2.5, 3.0]}],
        "places": [{"name": "pa", "pose": [2.5, 3.0, 0.0], "kind": "delivery"},
                   {"name": "pb", "pose": [7.5, 3.0, 0.0], "kind": "charger"}],
        "routes": [{"name": "tour", "waypoints": ["pa", "pb", [7.5, 4.5], [6.0, 3.0]], "loop": True}],
        "objects": [{"name": "cup", "furniture": "t1", "offset": [0.3, 0.1]}],
        "people": [{"id": "p", "path": [[1.0, 5.0], [4.0, 5.0]], "speed": 1.0, "loop": False}],
    }


def write(tmp_path, data, name="plan.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


def load_bad(tmp_path, data):
    path = write(tmp_path, data)
    with pytest.raises(FloorPlanError) as e:
        load_floorplan(path)
    assert str(path) in str(e.value)  # the error names the file
    return e.value


# ----------------------------------------------------------------------------- loading and queries


def test_base_plan_loads_and_queries(tmp_path):
    plan = load_floorplan(write(tmp_path, base_plan()))
    assert isinstance(plan, FloorPlan)
    assert plan.room_at(1.0, 1.0) == "a" and plan.room_at(9.0, 5.0) == "b" and plan.room_at(11.0, 1.0) is None
    names = plan.rooms_at(np.array([1.0, 9.0, -3.0]), np.array([1.0, 5.0, 0.0]))
    assert list(names) == ["a", "b", None]
    idx = plan.room_index_at(np.array([[1.0, 6.0]]), np.array([[1.0, 1.0]]))
    assert idx.shape == (1, 2) and idx.tolist() == [[0, 1]]
    assert plan.room("b").area == pytest.approx(30.0)
    assert plan.room("a").centroid == pytest.approx((2.5, 3.0))
    assert plan.bounds == pytest.approx((-0.075, -0.075, 10.075, 6.075))
    assert plan.place("pb").kind == "charger" and plan.charger.name == "pb"
    assert plan.route("tour").waypoints[0] == (2.5, 3.0)  # place names resolve to their position
    assert plan.route("tour").points.shape == (5, 2)  # loop closes back to the start
    r = plan.route("tour")
    assert r.length == pytest.approx(5.0 + 1.5 + math.hypot(1.5, 1.5) + 3.5)
    with pytest.raises(FloorPlanError, match="no place"):
        plan.place("nowhere")


def test_door_schedule_and_person_motion(tmp_path):
    plan = load_floorplan(write(tmp_path, base_plan()))
    d = plan.door("d")
    assert d.center == pytest.approx((5.0, 3.0)) and d.yaw == pytest.approx(math.pi / 2)
    assert d.is_open_at(0.0) and not d.is_open_at(10.0) and not d.is_open_at(15.0) and d.is_open_at(25.0)
    assert list(d.is_open_at(np.array([5.0, 12.0, 21.0]))) == [True, False, True]
    p = plan.people[0]
    assert p.position_at(0.0) == pytest.approx([1.0, 5.0])
    assert p.position_at(1.5) == pytest.approx([2.5, 5.0])
    assert p.position_at(4.0) == pytest.approx([3.0, 5.0])  # walked 3 m, turned back 1 m
    assert p.position_at(np.array([0.0, 6.0])).shape == (2, 2)


def test_wall_pieces_cut_door_openings(tmp_path):
    plan = load_floorplan(write(tmp_path, base_plan()))
    mid = [b for b in plan.wall_segments_with_gaps() if b.wall == "mid"]
    full = [b for b in mid if b.center[2] - b.half_size[2] == 0.0]
    lintel = [b for b in mid if b.center[2] - b.half_size[2] > 0.0]
    # 6 m wall, 1 m door at 3 m: pieces [-t/2, 2.5] and [3.5, 6 + t/2] plus a lintel above the door
    assert sorted(2 * b.half_size[0] for b in full) == pytest.approx([2.575, 2.575])
    assert len(lintel) == 1 and lintel[0].center[2] - lintel[0].half_size[2] == pytest.approx(2.1)
    assert 2 * lintel[0].half_size[0] == pytest.approx(1.0)
    # closed at t = 15: with which="open" the opening is not cut
    closed = [b for b in plan.wall_segments_with_gaps(which="open", t=15.0) if b.wall == "mid"]
    assert len(closed) == 1 and 2 * closed[0].half_size[0] == pytest.approx(6.15)
    (door, gap), = plan.door_gaps()
    assert gap.center[:2] == pytest.approx((5.0, 3.0)) and 2 * gap.half_size[0] == pytest.approx(1.0)
    fb = plan.furniture_boxes()
    assert fb.shape == (1, 7) and fb[0, :3] == pytest.approx([2.5, 1.0, 0.375])
    (dec,) = plan.decoration_placements()
    # poster on the south face (right of west->east) of the north wall, facing -y
    assert dec.center[1] == pytest.approx(6.0 - 0.075 - 0.005) and dec.facing == pytest.approx(-math.pi / 2)
    assert plan.object_pose(plan.objects[0]) == pytest.approx((2.8, 1.1, 0.75, 0.0))


def test_save_and_reload_round_trip(tmp_path):
    plan = load_floorplan(write(tmp_path, base_plan()))
    out = save_floorplan(plan, tmp_path / "sub" / "copy.json")
    again = load_floorplan(out)
    a, b = floorplan_to_dict(plan), floorplan_to_dict(again)
    assert a == b
    assert not list((tmp_path / "sub").glob("*.tmp"))


def test_round_trip_without_materials(tmp_path):
    data = base_plan()
    del data["materials"]
    plan = load_floorplan(write(tmp_path, data))
    assert plan.walls[0].material == "paint_white"  # the default name, no texture defined
    again = load_floorplan(save_floorplan(plan, tmp_path / "copy.json"))
    assert again.walls == plan.walls and again.rooms == plan.rooms


def test_furniture_default_size_and_yaw_corners(tmp_path):
    data = base_plan()
    data["furniture"] = [{"id": "d1", "type": "desk", "pose": [7.5, 1.0, math.pi / 2]}]
    data["objects"] = []
    plan = load_floorplan(write(tmp_path, data))
    f = plan.furniture[0]
    assert f.size == FURNITURE_TYPES["desk"]
    c = f.corners()
    assert c[:, 0].max() - c[:, 0].min() == pytest.approx(0.8) and c[:, 1].max() - c[:, 1].min() == pytest.approx(1.6)


# ----------------------------------------------------------------------------- validation errors, one by one


def test_error_missing_field(tmp_path):
    data = base_plan()
    del data["rooms"][1]["kind"]
    e = load_bad(tmp_path, data)
    assert e.field == "rooms[1].kind" and "missing" in str(e)
    data = base_plan()
    del data["walls"][0]["start"]
    assert load_bad(tmp_path, data).field == "walls[0].start"
    data = base_plan()
    del data["rooms"]
    assert load_bad(tmp_path, data).field == "<top>.rooms"


def test_error_bad_types_and_nan(tmp_path):
    data = base_plan()
    data["furniture"][0]["pose"] = [2.5, "one", 0.0]
    e = load_bad(tmp_path, data)
    assert e.field == "furniture[0].pose[1]" and e.value == "one"
    data = base_plan()
    data["walls"][1]["end"] = [10, float("nan")]
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(data))  # json writes NaN literally
    with pytest.raises(FloorPlanError, match="finite") as ei:
        load_floorplan(path)
    assert ei.value.field == "walls[1].end[1]"
    data = base_plan()
    data["routes"][0]["loop"] = "yes"
    assert load_bad(tmp_path, data).field == "routes[0].loop"
    data = base_plan()
    data["seed"] = 1.5
    assert load_bad(tmp_path, data).field == "seed"
    data = base_plan()
    data["rooms"][0]["kind"] = "bathroom"
    e = load_bad(tmp_path, data)
    assert e.field == "rooms[0].kind" and e.value == "bathroom"
    data = base_plan()
    data["walls"][0]["colour"] = "red"
    assert load_bad(tmp_path, data).field == "walls[0].colour"  # unknown field


def test_error_invalid_json(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"format": ')
    with pytest.raises(FloorPlanError, match="invalid JSON") as e:
        load_floorplan(p)
    assert e.value.file == str(p)
    with pytest.raises(FloorPlanError, match="unknown floor plan"):
        load_floorplan("no_such_floor")


def test_error_unknown_furniture_type(tmp_path):
    data = base_plan()
    data["furniture"][0]["type"] = "piano"
    e = load_bad(tmp_path, data)
    assert e.field == "furniture[0].type" and e.value == "piano" and "unknown furniture type" in str(e)


def test_error_overlapping_walls(tmp_path):
    data = base_plan()
    data["walls"].append({"id": "dup", "start": [2, 0.05], "end": [6, 0.05]})
    e = load_bad(tmp_path, data)
    assert e.field == "walls[5].id" and e.value == "dup" and "overlaps wall 's'" in str(e)
    # collinear walls meeting end to end and T junctions are fine
    data = base_plan()
    data["walls"][0] = {"id": "s1", "start": [0, 0], "end": [5, 0]}
    data["walls"].append({"id": "s2", "start": [5, 0], "end": [10, 0]})
    load_floorplan(write(tmp_path, data))


def test_error_overlapping_rooms(tmp_path):
    data = base_plan()
    data["rooms"][1]["polygon"] = [[4, 0], [10, 0], [10, 6], [4, 6]]
    e = load_bad(tmp_path, data)
    assert e.field == "rooms[1].polygon" and "overlaps room 'a'" in str(e)


def test_error_door_not_in_wall(tmp_path):
    data = base_plan()
    data["doors"][0]["wall"] = "nowhere"
    e = load_bad(tmp_path, data)
    assert e.field == "doors[0].wall" and e.value == "nowhere" and "not in a wall" in str(e)
    data = base_plan()
    data["doors"][0]["position"] = 5.8  # opening [5.3, 6.3] sticks out of the 6 m wall
    e = load_bad(tmp_path, data)
    assert e.field == "doors[0].position" and e.value == 5.8 and "not in wall 'mid'" in str(e)
    data = base_plan()
    del data["doors"][0]["position"]
    data["doors"][0]["center"] = [5.5, 3.0]  # half a metre off the wall
    e = load_bad(tmp_path, data)
    assert e.field == "doors[0].center" and e.value == [5.5, 3.0]


def test_error_door_too_narrow_or_overlapping(tmp_path):
    data = base_plan()
    data["doors"][0]["width"] = 0.7
    e = load_bad(tmp_path, data)
    assert e.field == "doors[0].width" and e.value == 0.7
    data = base_plan()
    data["doors"].append({"id": "d2", "wall": "mid", "position": 3.5, "width": 1.0})
    assert load_bad(tmp_path, data).field == "doors[1].position"


def test_error_place_inside_wall(tmp_path):
    data = base_plan()
    data["places"][0]["pose"] = [5.0, 1.0, 0.0]
    data["routes"][0]["waypoints"] = [[2.5, 3.0], [7.5, 3.0], [7.5, 4.5], [6.0, 3.0]]
    e = load_bad(tmp_path, data)
    assert e.field == "places[0].pose" and e.value == [5.0, 1.0] and "inside wall 'mid'" in str(e)


def test_error_route_waypoint_inside_wall_or_furniture(tmp_path):
    data = base_plan()
    data["routes"][0]["waypoints"] = ["pa", [10.0, 3.0], "pb"]
    e = load_bad(tmp_path, data)
    assert e.field == "routes[0].waypoints[1]" and "inside wall 'e'" in str(e)
    data = base_plan()
    data["routes"][0]["waypoints"] = ["pa", [2.5, 1.0], "pb"]
    e = load_bad(tmp_path, data)
    assert e.field == "routes[0].waypoints[1]" and "inside furniture 't1'" in str(e)


def test_error_waypoint_too_close_to_furniture(tmp_path):
    data = base_plan()
    data["routes"][0]["waypoints"] = ["pa", [2.5, 1.8], [3.5, 3.0], "pb"]  # 0.35 m from the table's edge (1.45)
    e = load_bad(tmp_path, data)
    assert e.field == "routes[0].waypoints[1]" and "clearance" in str(e)
    # the same point passes with a smaller required clearance
    plan = parse_floorplan(data, file="x")
    from sim.floorplan import validate_floorplan
    validate_floorplan(plan, ValidationConfig(waypoint_clearance=0.3))


def test_error_unreachable_place_and_waypoint(tmp_path):
    data = base_plan()
    data["doors"][0]["open"] = False
    data["doors"][0]["schedule"] = []  # shut for good: room b is cut off
    data["routes"][0]["waypoints"] = [[2.5, 3.0], [2.5, 4.5], [1.0, 4.5]]
    e = load_bad(tmp_path, data)
    assert e.field == "places[1].pose" and "unreachable" in str(e)
    data["places"].pop()
    data["routes"][0]["waypoints"] = [[2.5, 3.0], [2.5, 4.5], [7.5, 4.5]]
    e = load_bad(tmp_path, data)
    assert e.field == "routes[0].waypoints[2]" and "unreachable" in str(e)
    # a door closed at the start that opens later counts as passable
    data = base_plan()
    data["doors"][0]["open"] = False
    load_floorplan(write(tmp_path, data))


def test_error_route_segment_blocked(tmp_path):
    data = base_plan()
    data["furniture"].append({"id": "shelf", "type": "shelf", "pose": [7.5, 3.75, 0.0], "size": [2.0, 0.3, 1.8]})
    e = load_bad(tmp_path, data)
    assert e.field == "routes[0].waypoints[1]" and "not drivable" in str(e) and "shelf" in str(e)


def test_error_furniture_in_a_wall_or_outside_and_bad_lights(tmp_path):
    data = base_plan()
    data["furniture"].append({"id": "sh", "type": "shelf", "pose": [5.0, 5.0, 0.0]})  # straddles the middle wall
    e = load_bad(tmp_path, data)
    assert e.field == "furniture[1].pose" and "overlapping wall 'mid'" in str(e)
    data = base_plan()
    data["furniture"].append({"id": "out", "type": "plant", "pose": [12.0, 3.0, 0.0]})
    e = load_bad(tmp_path, data)
    assert e.field == "furniture[1].pose" and "outside every room" in str(e)
    data = base_plan()
    data["lights"][0]["position"] = [2.5, 3.0, 3.5]  # above the 2.7 m ceiling
    assert load_bad(tmp_path, data).field == "lights[0].position"
    data = base_plan()
    data["lights"][0]["position"] = [-2.0, 3.0]
    assert load_bad(tmp_path, data).field == "lights[0].position"


def test_error_person_walks_through_a_wall(tmp_path):
    data = base_plan()
    data["people"][0]["path"] = [[1.0, 5.0], [8.0, 5.0]]  # crosses the middle wall away from the door
    e = load_bad(tmp_path, data)
    assert e.field == "people[0].path[0]" and "wall 'mid'" in str(e)
    data["people"][0]["path"] = [[1.0, 3.0], [8.0, 3.0]]  # through the door
    load_floorplan(write(tmp_path, data))


def test_error_movable_furniture_near_a_route(tmp_path):
    data = base_plan()
    # a chair 0.35 m below the route's first leg (y = 3): clear for the robot, but it may be displaced
    data["furniture"].append({"id": "c1", "type": "chair", "pose": [3.5, 2.4, 0.0], "movable": True})
    e = load_bad(tmp_path, data)
    assert e.field == "furniture[1].pose" and "movable" in str(e) and "'tour'" in str(e)
    data["furniture"][1]["movable"] = False
    load_floorplan(write(tmp_path, data))


def test_error_decoration_and_object_placement(tmp_path):
    data = base_plan()
    data["walls"][1]["decorations"][0]["position"] = 9.9
    assert load_bad(tmp_path, data).field == "walls[1].decorations[0].position"
    data = base_plan()
    data["walls"][4]["decorations"] = [{"kind": "poster", "position": 3.0, "side": "left", "width": 0.6,
                                        "height": 0.8, "z": 1.2}]
    e = load_bad(tmp_path, data)
    assert "covers door 'd'" in str(e)
    data = base_plan()
    data["objects"][0]["offset"] = [1.5, 0.0]
    assert load_bad(tmp_path, data).field == "objects[0].offset"
    data = base_plan()
    data["objects"][0]["furniture"] = "sofa9"
    assert load_bad(tmp_path, data).field == "objects[0].furniture"


def test_error_unknown_references_and_duplicates(tmp_path):
    data = base_plan()
    data["routes"][0]["waypoints"] = ["pa", "nowhere"]
    assert load_bad(tmp_path, data).field == "routes[0].waypoints[1]"
    data = base_plan()
    data["walls"][2]["material"] = "gold"
    assert load_bad(tmp_path, data).field == "walls[2].material"
    data = base_plan()
    data["places"][1]["name"] = "pa"
    e = load_bad(tmp_path, data)
    assert e.field == "places[1]" and "duplicate" in str(e)


# ----------------------------------------------------------------------------- built-in floors


def _exact_clearance(plan: FloorPlan, pts: np.ndarray) -> np.ndarray:
    """Exact distance from points to the nearest solid wall piece or furniture box (no grid)."""
    boxes = [b for b in plan.wall_segments_with_gaps(which="ever_open") if b.center[2] - b.half_size[2] <= 0]
    rects = [(b.center[0], b.center[1], b.yaw, b.half_size[0], b.half_size[1]) for b in boxes]
    rects += [(f.x, f.y, f.theta, f.size[0] / 2, f.size[1] / 2) for f in plan.furniture]
    for d in plan.doors:
        if not d.ever_open:
            w = plan.wall(d.wall)
            rects.append((d.center[0], d.center[1], w.yaw, d.width / 2, w.thickness / 2))
    r = np.array(rects)
    dx = pts[:, None, 0] - r[None, :, 0]
    dy = pts[:, None, 1] - r[None, :, 1]
    c, s = np.cos(r[:, 2]), np.sin(r[:, 2])
    lx = np.abs(c * dx + s * dy) - r[:, 3]
    ly = np.abs(-s * dx + c * dy) - r[:, 4]
    out = np.hypot(np.clip(lx, 0, None), np.clip(ly, 0, None))
    inside = (lx < 0) & (ly < 0)
    out[inside] = 0.0
    return out.min(axis=1)


def _dense(points: np.ndarray, step: float = 0.02) -> np.ndarray:
    out = []
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        t = np.linspace(0, 1, n)[:, None]
        out.append(a * (1 - t) + b * t)
    return np.vstack(out)


@pytest.mark.parametrize("name", ["office_small", "office_large"])
def test_builtin_routes_are_drivable_exactly(name):
    plan = load_floorplan(name)
    for route in plan.routes:
        wp = np.asarray(route.waypoints)
        assert _exact_clearance(plan, wp).min() >= 0.45, route.name
        dense = _dense(route.points)
        assert _exact_clearance(plan, dense).min() >= ROBOT_R + 0.05, route.name
        assert (plan.room_index_at(dense[:, 0], dense[:, 1]) >= 0).all()


def test_builtin_names():
    assert {"office_small", "office_large"} <= set(builtin_floorplans())


def test_office_small_is_like_the_ratchat_floor():
    plan = load_floorplan("office_small")
    xmin, ymin, xmax, ymax = plan.bounds
    assert 41 <= xmax - xmin <= 45 and 12 <= ymax - ymin <= 14
    kinds = [r.kind for r in plan.rooms]
    assert kinds.count("corridor") == 2 and len(plan.rooms) == 6
    assert sum(k == "open_plan" for k in kinds) >= 3
    tour = plan.route("tour")
    assert tour.loop
    dense = _dense(tour.points)
    assert set(plan.rooms_at(dense[:, 0], dense[:, 1])) == set(plan.room_names)
    # each section visits its half's rooms in the first pass and again in the revisit
    halves = {"section_1": {"room_1", "room_2", "corridor_1"}, "section_2": {"room_3", "room_4", "corridor_2"}}
    for name, rooms in halves.items():
        r = plan.route(name)
        assert r.revisit_from is not None
        p = np.asarray(r.waypoints)
        first = _dense(p[: r.revisit_from + 1])
        second = _dense(p[r.revisit_from:])
        seen1 = set(plan.rooms_at(first[:, 0], first[:, 1]))
        seen2 = set(plan.rooms_at(second[:, 0], second[:, 1]))
        assert seen1 == rooms and seen2 == rooms, name  # each section stays in its half
        # every place of the first pass is visited again: each first-pass point lies within 0.3 m of the second pass
        d = np.linalg.norm(first[::10, None, :] - second[None, :, :], axis=2).min(axis=1)
        assert d.max() < 0.3, name


def test_office_large_is_like_the_delivery_floor():
    plan = load_floorplan("office_large")
    assert len(plan.delivery_places) >= 6 and plan.charger is not None
    kinds = {r.kind for r in plan.rooms}
    assert {"cubicles", "lab", "corridor", "office", "kitchen"} <= kinds
    tour = plan.route("tour")
    assert tour.loop
    dense = _dense(tour.points)
    assert set(plan.rooms_at(dense[:, 0], dense[:, 1])) == set(plan.room_names)
    for p in plan.places:
        if p.kind != "charger":
            assert np.hypot(dense[:, 0] - p.x, dense[:, 1] - p.y).min() < 0.1, p.name
    # a loop: the end joins the start with a drivable segment, so it can be driven 3+ times
    assert np.allclose(tour.points[0], tour.points[-1])
    # the cubicle farms are made of identical cubicles (perceptual aliasing)
    parts = [f for f in plan.furniture if f.type == "cubicle_partition"]
    assert len(parts) >= 20
    assert any(d.schedule for d in plan.doors) and plan.people


def test_builtins_are_decorated_per_room():
    for name in ("office_small", "office_large"):
        plan = load_floorplan(name)
        decs = plan.decoration_placements()
        assert len(decs) >= 30
        rooms = set()
        for d in decs:
            # step 0.2 m from the face into the room it faces
            x = d.center[0] + 0.2 * math.cos(d.facing)
            y = d.center[1] + 0.2 * math.sin(d.facing)
            rooms.add(plan.room_at(x, y))
        assert set(plan.room_names) <= rooms, name
        assert len({m.name for m in plan.materials}) >= 10


# ----------------------------------------------------------------------------- plotting


def test_render_topdown_pixels_and_transform():
    from sim.floorplot import DOOR_OPEN, FURNITURE, ROOM_COLORS, WALL, draw_robot, render_topdown

    plan = load_floorplan("office_small")
    img, tf = render_topdown(plan, 10.0, routes=["tour"], show_places=False)
    assert img.dtype == np.uint8 and img.shape == (tf.height, tf.width, 3)
    assert img.shape[1] == pytest.approx((43.15 + 1.0) * 10, abs=1)

    def px(x, y):
        u, v = tf(x, y)
        return tuple(int(c) for c in img[int(v), int(u)])

    assert px(20.0, 0.0) == WALL  # exterior wall
    assert px(20.2, 1.5) == ROOM_COLORS["corridor"]
    assert px(10.0, 2.0) == ROOM_COLORS["open_plan"]
    assert px(4.0, 8.0) == DOOR_OPEN
    desk = plan.furniture[0]
    assert px(desk.x, desk.y) == FURNITURE
    u, v = tf(np.array([3.0]), np.array([4.0]))
    assert np.allclose(tf.inverse(u, v), ([3.0], [4.0]))
    m = tf.matrix()
    assert np.allclose(m @ np.array([3.0, 4.0, 1.0]), [u[0], v[0]])
    before = img.copy()
    draw_robot(img, tf, (10.0, 7.0, 0.0))
    assert (img != before).any()
    again, _ = render_topdown(plan, 10.0, routes=["tour"], show_places=False)
    assert np.array_equal(before, again)
    # people are drawn where they are at time t
    from sim.floorplot import PERSON

    big = load_floorplan("office_large")
    person = big.people[0]
    for t in (0.0, 60.0):
        img, tf = render_topdown(big, 10.0, t=t)
        u, v = tf(*person.position_at(t))
        assert tuple(int(c) for c in img[int(v), int(u)]) == PERSON


def test_plot_floorplan_draws_everything():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.floorplot import plot_floorplan

    plan = load_floorplan("office_large")
    fig, ax = plt.subplots()
    plot_floorplan(plan, ax, routes=True)
    texts = {t.get_text() for t in ax.texts}
    assert set(plan.room_names) <= texts and {p.name for p in plan.places} <= texts
    assert len(ax.collections) >= 4 and len(ax.lines) >= 1 + len(plan.places) + 2 * len(plan.people)
    plt.close(fig)


# ----------------------------------------------------------------------------- textures


def test_textures_deterministic_tileable_and_written(tmp_path):
    from sim import textures

    plan = load_floorplan("office_small")
    keys = textures.plan_texture_keys(plan)
    assert len(keys) == len(plan.materials) + len({d.texture_key for w in plan.walls for d in w.decorations
                                                   if d.material is None})
    for m in plan.materials:
        a = textures.material_texture(m)
        assert a.shape == (64, 64, 3) and a.dtype == np.uint8
        assert np.array_equal(a, textures.material_texture(m))
        # seamless: the jump across each tile edge is no bigger than the jumps inside the tile
        img = a.astype(int)
        for axis in (0, 1):
            inner = np.abs(np.diff(img, axis=axis)).mean(axis=(1 - axis, 2)).max()
            edge = np.abs(np.take(img, 0, axis=axis) - np.take(img, -1, axis=axis)).mean()
            assert edge <= 1.2 * inner + 2, (m.name, axis)
    posters = [k for k in keys if k.startswith("poster_")]
    imgs = [textures.texture_for_key(plan, k) for k in posters[:6]]
    assert all(not np.array_equal(imgs[0], x) for x in imgs[1:])
    written = textures.write_textures(plan, tmp_path / "tex", keys=keys[:5] + posters[:3])
    for key, path in written.items():
        back = cv2.imread(str(path))[..., ::-1]
        assert np.array_equal(back, textures.texture_for_key(plan, key)), key
    with pytest.raises(RenderError):
        textures.texture_for_key(plan, "nonexistent")
    with pytest.raises(RenderError):
        textures.generate_texture("zebra", (0, 0, 0), (1, 1, 1), 0)
    a = textures.generate_texture("noise", (10, 20, 30), (200, 210, 220), 1)
    b = textures.generate_texture("noise", (10, 20, 30), (200, 210, 220), 2)
    assert not np.array_equal(a, b)


# ----------------------------------------------------------------------------- routes


def test_vary_revisit_changes_only_the_second_pass_and_stays_drivable():
    from sim.floorplan import validate_floorplan
    from sim.routes import RevisitVariation, vary_revisit

    plan = load_floorplan("office_small")
    base = plan.route("section_1")
    a = vary_revisit(plan, "section_1", seed=1)
    b = vary_revisit(plan, "section_1", seed=1)
    c = vary_revisit(plan, "section_1", seed=2)
    assert a == b and a.waypoints != c.waypoints
    k = base.revisit_from
    assert a.waypoints[:k] == base.waypoints[:k]  # the learning pass is untouched
    moved = [i for i in range(k, len(base.waypoints)) if a.waypoints[i] != base.waypoints[i]]
    assert moved
    for i in moved:  # each moved point stays in its room, within the offset
        assert plan.room_at(*a.waypoints[i]) == plan.room_at(*base.waypoints[i])
        assert math.dist(a.waypoints[i], base.waypoints[i]) <= 1.2 + 1e-9
    # only room_1's waypoints move when asked (the paper's room 1)
    only = vary_revisit(plan, "section_1", seed=3, config=RevisitVariation(rooms=("room_1",)))
    for i in range(k, len(base.waypoints)):
        if only.waypoints[i] != base.waypoints[i]:
            assert plan.room_at(*base.waypoints[i]) == "room_1"
    # the varied plan passes full validation (clearance, reachability, drivable segments)
    routes = tuple(a if r.name == "section_1" else r for r in plan.routes)
    validate_floorplan(plan.with_changes(routes=routes))
    with pytest.raises(FloorPlanError, match="revisit"):
        vary_revisit(plan, "tour", seed=0)


def test_split_revisit_into_learning_and_recognition():
    from sim.routes import split_revisit

    plan = load_floorplan("office_small")
    r = plan.route("section_2")
    learn, recog = split_revisit(r)
    assert learn.waypoints[-1] == recog.waypoints[0] == r.waypoints[r.revisit_from]
    assert len(learn.waypoints) + len(recog.waypoints) == len(r.waypoints) + 1
    assert learn.length + recog.length == pytest.approx(r.length)
    assert learn.length == pytest.approx(recog.length, rel=0.05)  # the same cycle twice
    with pytest.raises(FloorPlanError):
        split_revisit(plan.route("tour"))


def test_room_sequence_of_the_tour():
    from sim.routes import densify, room_sequence

    plan = load_floorplan("office_small")
    seq = room_sequence(plan, plan.route("tour"))
    names = [s[0] for s in seq]
    assert names[0] == "corridor_1" and set(names) == set(plan.room_names)
    assert seq[-1][2] == pytest.approx(plan.route("tour").length, abs=0.06)
    for (_, s0, e0), (_, s1, _) in zip(seq, seq[1:]):
        assert s0 <= e0 <= s1
    d = densify(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.3)
    assert np.allclose(d[0], [0, 0]) and np.allclose(d[-1], [1, 1])
    assert np.linalg.norm(np.diff(d, axis=0), axis=1).max() <= 0.3 + 1e-12


def test_room_contains_rectangles_and_l_shapes():
    from sim.floorplan import Room

    rect = Room("r", "room", ((0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (0.0, 2.0)))
    ell = Room("l", "room", ((0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (2.0, 2.0), (2.0, 4.0), (0.0, 4.0)))
    assert rect.is_rectangle and not ell.is_rectangle
    xs = np.array([1.0, 3.0, 3.0, 4.0, 2.0, -0.1])
    ys = np.array([3.0, 1.0, 3.0, 1.0, 3.0, 1.0])
    assert ell.contains(xs, ys).tolist() == [True, True, False, True, True, False]  # edges count as inside
    assert rect.contains(xs, ys).tolist() == [False, True, False, True, False, False]
    assert ell.area == pytest.approx(12.0)
    assert ell.centroid == pytest.approx((1.6667, 1.6667), abs=1e-3)
    rng = np.random.default_rng(0)
    px, py = rng.uniform(-1, 5, 20000), rng.uniform(-1, 5, 20000)
    inside = ell.contains(px, py)
    expect = ((px >= 0) & (px <= 4) & (py >= 0) & (py <= 2)) | ((px >= 0) & (px <= 2) & (py >= 0) & (py <= 4))
    assert np.array_equal(inside, expect)


def test_doors_crossed_by_routes():
    from sim.routes import doors_crossed

    plan = load_floorplan("office_small")
    crossed = doors_crossed(plan, "tour")
    assert crossed[:2] == ("door_r1_west", "door_r1_east")
    assert "door_r1_r2" not in crossed  # the scheduled door is off the tour
    assert set(crossed) == {d.id for d in plan.doors} - {"door_r1_r2"}
    assert set(doors_crossed(plan, "section_1")) == {"door_r1_west", "door_r1_east", "door_r2_west", "door_r2_east"}
    big = load_floorplan("office_large")
    assert not {d.id for d in big.doors if d.schedule or not d.open} & set(doors_crossed(big, "tour"))
