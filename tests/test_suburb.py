"""Suburbs (``ratsim-suburb/1``): the generator, the built-in suburb, the covering route and
the validation of malformed files, against closed-form counts and networkx."""

import copy
import json
import math

import numpy as np
import pytest

from sim.suburb import (SuburbError, SuburbGenConfig, covering_route, generate_suburb, load_suburb, route_length_m,
                        save_suburb, suburb_from_dict, suburb_to_dict)


@pytest.fixture(scope="module")
def town():
    return generate_suburb(0)


def test_a_generated_suburb_is_a_town_with_many_loops_and_every_kind_of_street(town):
    kinds = {j.kind for j in town.junctions}
    assert town.length_m >= 20_000 and town.inner_loops >= 30
    assert {"intersection", "roundabout", "dead_end"} <= kinds
    assert {s.kind for s in town.streets} == {"main", "boulevard", "back", "shops", "houses", "lane"}
    # the same seed is the same suburb, another seed another
    assert suburb_to_dict(generate_suburb(0)) == suburb_to_dict(town)
    assert suburb_to_dict(generate_suburb(1))["junctions"] != suburb_to_dict(town)["junctions"]
    # degrees agree with networkx's view of the same graph, and it is one piece
    import networkx as nx

    g = nx.MultiGraph()
    g.add_edges_from((s.a, s.b) for s in town.streets)
    assert nx.is_connected(g) and dict(g.degree()) == town.degree()
    assert town.inner_loops == g.number_of_edges() - g.number_of_nodes() + 1


def test_the_built_in_suburb_loads_and_round_trips(tmp_path, town):
    s = load_suburb("suburb")
    assert s.name == "suburb" and s.length_m >= 20_000
    out = save_suburb(s, tmp_path / "copy.json")
    again = load_suburb(out)
    assert suburb_to_dict(again) == suburb_to_dict(s)
    assert not list(tmp_path.glob("*.tmp*"))


def test_the_covering_route_drives_every_street_and_comes_back(town):
    route = covering_route(town)
    assert route[0] == route[-1] == town.junctions[0].id
    pairs = {frozenset(p) for p in zip(route, route[1:])}
    assert all(frozenset((s.a, s.b)) in pairs for s in town.streets)
    length = route_length_m(town, route)
    # at least every street once; the repeats are the shortest ways between paired odd junctions
    assert town.length_m - 1e-6 <= length <= 1.5 * town.length_m


def _base(town):
    return copy.deepcopy(suburb_to_dict(town))


def _kinds_by_degree(data):
    """Junction kinds that fit the streets now (after an edit added or removed some)."""
    for j in data["junctions"]:
        deg = sum(s["from"] == j["id"] or s["to"] == j["id"] for s in data["streets"])
        if j["kind"] != "roundabout" or deg < 3:
            j["kind"] = "dead_end" if deg == 1 else "bend" if deg == 2 else "intersection"


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.update(format="ratsim-suburb/0"), "format"),
    (lambda d: d["junctions"][3].update(xy=[math.nan, 1.0]), "junctions[3].xy"),
    (lambda d: d["junctions"][4].update(id=d["junctions"][2]["id"]), "junctions[4].id"),
    (lambda d: d["junctions"][0].update(kind="plaza"), "junctions[0].kind"),
    (lambda d: d["streets"][5].update(to="nowhere"), "streets[5].to"),
    (lambda d: d["streets"][6].update(kind="motorway"), "streets[6].kind"),
    (lambda d: d["streets"][7].update(points=[d["streets"][7]["points"][0]]), "streets[7].points"),
    (lambda d: d["streets"][8]["points"].__setitem__(-1, [1e5, 1e5]), "streets[8].points"),
])
def test_a_malformed_suburb_is_refused_naming_the_field(town, edit, field):
    data = _base(town)
    edit(data)
    with pytest.raises(SuburbError) as e:
        suburb_from_dict(data, "bad.json")
    assert e.value.field == field and "bad.json" in str(e.value)


def test_crossing_streets_wrong_degrees_and_a_broken_network_are_refused(town):
    data = _base(town)
    # a street from one corner junction straight across the town crosses others with no junction
    js = data["junctions"]
    a, b = js[0], max(js, key=lambda j: j["xy"][0] + j["xy"][1])
    data["streets"].append({"id": "x", "from": a["id"], "to": b["id"], "kind": "main", "points": [a["xy"], b["xy"]]})
    _kinds_by_degree(data)
    with pytest.raises(SuburbError, match="cross"):
        suburb_from_dict(data, "bad.json")
    data = _base(town)
    end = next(j for j in data["junctions"] if j["kind"] == "dead_end")
    end["kind"] = "bend"
    with pytest.raises(SuburbError, match="streets"):
        suburb_from_dict(data, "bad.json")
    data = _base(town)
    spur = next(s for s in data["streets"] if any(j["id"] == s["to"] and j["kind"] == "dead_end"
                                                   for j in data["junctions"]) and s["to"].startswith("end"))
    data["streets"].remove(spur)
    far = next(j for j in data["junctions"] if j["id"] == spur["to"])
    data["junctions"].remove(far)
    data["junctions"].append({"id": "island_a", "xy": [-500.0, -500.0], "kind": "dead_end"})
    data["junctions"].append({"id": "island_b", "xy": [-500.0, -400.0], "kind": "dead_end"})
    data["streets"].append({"id": "island", "from": "island_a", "to": "island_b", "kind": "lane",
                            "points": [[-500.0, -500.0], [-500.0, -400.0]]})
    _kinds_by_degree(data)
    with pytest.raises(SuburbError, match="pieces"):
        suburb_from_dict(data, "bad.json")


def test_bad_generator_settings_and_unknown_suburbs_are_refused():
    for field, bad in (("cols", 1), ("block_m", math.inf), ("remove_fraction", 0.7), ("jitter_m", 90.0)):
        with pytest.raises(SuburbError) as e:
            SuburbGenConfig(**{field: bad})
        assert field in str(e.value)
    with pytest.raises(SuburbError, match="seed"):
        generate_suburb(-1)
    with pytest.raises(SuburbError, match="unknown suburb"):
        load_suburb("atlantis")
    with pytest.raises(SuburbError, match="start"):
        covering_route(generate_suburb(0, SuburbGenConfig(cols=3, rows=3, dead_ends=0)), start="nowhere")
    with pytest.raises(SuburbError) as e:
        suburb_from_dict(json.loads('{"format": "ratsim-suburb/1", "name": "x"}'), "x.json")
    assert e.value.field == "junctions"


def _street_town(points_ab, points_bc=None):
    """A tiny suburb: one or two houses streets (50 km/h), dead ends at the far ends."""
    js = [{"id": "a", "xy": points_ab[0], "kind": "dead_end"}]
    streets = [{"id": "ab", "from": "a", "to": "b", "kind": "houses", "points": points_ab}]
    if points_bc is None:
        js.append({"id": "b", "xy": points_ab[-1], "kind": "dead_end"})
    else:
        js += [{"id": "b", "xy": points_ab[-1], "kind": "bend"}, {"id": "c", "xy": points_bc[-1], "kind": "dead_end"}]
        streets.append({"id": "bc", "from": "b", "to": "c", "kind": "houses", "points": points_bc})
    return suburb_from_dict({"format": "ratsim-suburb/1", "name": "t", "junctions": js, "streets": streets})


def test_a_straight_drive_takes_the_closed_form_time_and_keeps_its_lane():
    """500 m at 50 km/h from rest to rest at 1.5 m/s^2 up and 2.5 down: 9.26 s accelerating
    (64.3 m), 5.56 s braking (38.6 m), the rest cruising: 43.4 s; 2 m left of the centre."""
    from sim.car import CarConfig, drive, drive_path

    town = _street_town([[0.0, 0.0], [500.0, 0.0]])
    cfg = CarConfig()
    path = drive_path(town, ("a", "b"), cfg)
    t, poses, speed = drive(path, cfg, dt=0.1)
    v = 50 / 3.6
    expected = v / 1.5 + v / 2.5 + (500 - v * v / 3.0 - v * v / 5.0) / v
    assert t[-1] == pytest.approx(expected, rel=0.02)
    assert np.allclose(poses[len(t) // 2, 1:], [2.0, 0.0], atol=1e-6) and speed.max() <= v + 1e-9
    accel = np.diff(speed) / 0.1
    assert accel.max() <= 1.5 + 1e-6 and accel.min() >= -2.5 - 1e-6


def test_the_car_slows_for_a_corner_and_drives_the_whole_covering_route(town):
    from sim.car import CarConfig, curvature, drive, drive_path, speed_profile

    corner = _street_town([[0.0, 0.0], [300.0, 0.0]], [[300.0, 0.0], [300.0, 300.0]])
    path = drive_path(corner, ("a", "b", "c"))
    v = speed_profile(path)
    at = int(np.argmin(np.hypot(*(path.points - (300.0, 0.0)).T)))
    assert v[at] < 6.0 and v.max() == pytest.approx(50 / 3.6)
    # around town: every street driven, at most the streets' limits, turning circles at dead ends
    cfg = CarConfig()
    whole = drive_path(town, covering_route(town), cfg)
    assert set(whole.street[whole.street >= 0].tolist()) == set(range(len(town.streets)))
    assert whole.length_m >= town.length_m
    t, poses, speed = drive(whole, cfg, dt=0.1)
    assert np.all(np.isfinite(poses)) and speed.max() <= 60 / 3.6 + 1e-9
    assert 20.0 < whole.length_m / t[-1] * 3.6 < 60.0  # km/h on average
    assert np.all(curvature(whole.points) >= 0)


def test_the_roof_camera_sees_the_street_and_draws_only_what_is_near():
    """A small generated town in MuJoCo, the car on a street: the grayscale image has the sky
    above the road; culling by frustum and distance draws a small part of the town's geoms and
    the image is the same but for what lies past the draw distance."""
    from sim.suburb_world import RoofCameraConfig, SuburbCamera

    small = generate_suburb(3, SuburbGenConfig(cols=4, rows=3, dead_ends=1))
    st = max(small.streets, key=lambda s: s.length_m)
    a, b = np.asarray(st.points[0]), np.asarray(st.points[-1])
    pose = (*(a + 0.3 * (b - a)), math.atan2(*(b - a)[::-1]))
    cfg = RoofCameraConfig(width=64, height=48)
    with SuburbCamera(small, cfg, seed=3, cull=True) as culled, SuburbCamera(small, cfg, seed=3, cull=False) as full:
        img = culled.image(pose).copy()
        ref = full.image(pose).copy()
        assert img.shape == (48, 64) and img.dtype == np.uint8
        assert img[:8].mean() > img[-8:].mean() + 20          # bright sky over the darker road
        assert culled.renderer.drawn_geoms < 0.5 * full.renderer.drawn_geoms
        assert np.abs(img.astype(int) - ref).mean() < 3.0
        with pytest.raises(Exception, match="pose"):
            culled.image((math.nan, 0.0, 0.0))


def test_a_suburb_drive_is_recorded_camera_only_and_mapped_from_its_images(tmp_path, capsys):
    """20 s of a small town's drive: a ratsim-log/1 log with the roof camera and ground truth
    and no odometry.csv (nothing faked: v and omega are NaN); ``ratsim slam`` on it refuses a
    wheel-odometry preset in one line and maps it with camera_only (visual odometry)."""
    import os

    from benchmarks.cli import main
    from sim.logs import LogReader
    from sim.suburb_recorder import record_suburb

    small = generate_suburb(3, SuburbGenConfig(cols=4, rows=3, dead_ends=1))
    log = record_suburb(small, tmp_path, duration_s=20.0, seed=3)
    assert "odometry.csv" not in os.listdir(log)
    reader = LogReader(log)
    assert len(reader) == 200 and not reader.has_odometry and reader.odometry().shape == (0, 3)
    assert reader.images("forward").shape == (200, 48, 64)
    gt = reader.groundtruth()
    assert np.hypot(*np.diff(gt[:, 1:3], axis=0).T).sum() > 100.0  # the car drove more than 100 m
    assert main(["slam", str(log), "--out", str(tmp_path / "wheel")]) == 1
    assert "--preset" in capsys.readouterr().err
    assert main(["slam", str(log), "--out", str(tmp_path / "cam"), "--preset", "camera_only", "--no-progress"]) == 0
    metrics = json.loads((tmp_path / "cam" / "metrics.json").read_text())
    assert metrics["frames"] == 200 and metrics["experiences"] > 0
    assert main(["record", "suburb", "--out", str(tmp_path / "rec"), "--duration", "1", "--no-progress"]) == 0


def test_the_car_turns_no_faster_than_its_turning_circle_allows_and_turns_back_smoothly(town):
    """Pure pursuit with a 5 m turning circle: the heading changes at most v / 5 m per second
    everywhere on the built-in-sized town's covering route, turnarounds included."""
    from sim.car import CarConfig, drive, drive_path, frame_points

    cfg = CarConfig()
    path = drive_path(town, covering_route(town), cfg)
    t, poses, speed = drive(path, cfg, dt=0.1)
    rate = np.abs(np.diff(np.unwrap(poses[:, 2]))) / 0.1
    assert np.all(rate <= 1.1 * np.maximum(speed[1:], speed[:-1]) / cfg.min_turn_radius_m + 0.05)
    # every frame knows its route step, and the steps come in order
    legs = path.leg[frame_points(path, cfg, 0.1)]
    assert len(legs) == len(t) and legs[0] == 0 and np.all(np.diff(legs) >= 0)


def test_textured_roads_let_visual_odometry_read_the_distance_driven():
    """400 m along a houses street at 50 km/h: the roof camera sees asphalt texture and dashed
    lines, and the suburb preset's visual odometry reads the distance within 10% (a plain
    grey road gives it nothing that moves: it reads far less)."""
    from ratslam.config import load_config
    from ratslam.visual_odometry import VisualOdometry
    from sim.car import CarConfig, drive, drive_path
    from sim.suburb_world import RoadConfig, SuburbCamera

    street = _street_town([[0.0, 0.0], [450.0, 0.0]])
    cfg = CarConfig()
    t, poses, _ = drive(drive_path(street, ("a", "b"), cfg), cfg, dt=0.1)
    truth = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
    read = {}
    for textured in (True, False):
        vo = VisualOdometry(load_config("suburb").visual_odometry)
        with SuburbCamera(street, seed=1, roads=RoadConfig(textured=textured, give_way_lines=textured)) as cam:
            images = [cam.image(p).copy() for p in poses[::1]]
        read[textured] = sum(abs(vo.on_image(im, 0.1)[0]) * 0.1 for im in images)
        if textured:
            with SuburbCamera(street, seed=1) as again:   # the same seed draws the same road
                assert np.array_equal(again.image(poses[200]), images[200])
    assert read[True] == pytest.approx(truth, rel=0.1), (read, truth)
    assert read[False] < read[True]


def test_a_dashcam_like_video_maps_with_the_suburb_preset(tmp_path):
    """A colour 160x120 mp4 at 15 frames/s of 300 m of street (no odometry CSV) runs through
    ``ratsim slam VIDEO --preset suburb``: frames are scaled to the preset's 48 rows and the
    visual odometry reads the distance within 10%."""
    import cv2

    from benchmarks.cli import main
    from sim.car import CarConfig, drive, drive_path
    from sim.suburb_world import RoofCameraConfig, SuburbCamera

    street = _street_town([[0.0, 0.0], [330.0, 0.0]])
    cfg = CarConfig()
    fps = 15.0
    _, poses, _ = drive(drive_path(street, ("a", "b"), cfg), cfg, dt=1.0 / fps)
    truth = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
    video = tmp_path / "dashcam.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), fps, (160, 120), True)
    with SuburbCamera(street, RoofCameraConfig(width=160, height=120, grayscale=False), seed=2) as cam:
        for pose in poses:
            writer.write(cv2.cvtColor(cam.image(pose), cv2.COLOR_RGB2BGR))
    writer.release()
    assert main(["slam", str(video), "--preset", "suburb", "--out", str(tmp_path / "map"), "--no-progress"]) == 0
    metrics = json.loads((tmp_path / "map" / "metrics.json").read_text())
    assert metrics["frames"] == len(poses) and metrics["experiences"] > 0
    assert metrics["vo_distance_m"] == pytest.approx(truth, rel=0.1), (metrics["vo_distance_m"], truth)


def test_ground_truth_loops_and_their_scoring_in_closed_form():
    """Route a-b-c-a-b: the second drive of a->b is a loop when at least 200 m were driven
    since the first ended; a closure onto an experience made then, within 10 m, closes it; VO
    error over a loop is frame-independent and grows with a wrong scale."""
    from benchmarks.kinds.suburb import gt_loops, loop_vo_error, loops_closed

    route = ("a", "b", "c", "a", "b")
    leg = np.repeat([0, 1, 2, 3], 10)
    for step, expected in ((10.0, 1), (5.0, 0)):       # 21 frames x step between the drives
        along = np.arange(leg.size) * step
        assert len(gt_loops(leg, route, along)) == expected
    along = np.arange(leg.size) * 10.0
    (a, b), = gt_loops(leg, route, along)
    assert (a, b) == (30, 39)
    xy = np.zeros((leg.size, 2))
    xy[:, 0] = np.r_[np.arange(10), np.arange(10) + 100, np.arange(10) + 200, np.arange(10)] * 10.0
    made = np.arange(leg.size)                           # experience k made at frame k
    active = np.arange(leg.size)                         # ... and never recognised again
    assert not loops_closed([(a, b)], active, made, xy, along)[0]
    active[33] = 3                                       # back on the experience of frame 3: 0 m away
    assert loops_closed([(a, b)], active, made, xy, along)[0]
    active[33] = 33
    assert loops_closed([(a, b)], active, made, xy, along, (np.array([34]), np.array([4])))[0]
    assert not loops_closed([(a, b)], active, made, xy, along, (np.array([34]), np.array([8])))[0]  # 40 m off
    gt = np.column_stack([np.cos(np.linspace(0, 6, 50)) * 100, np.sin(np.linspace(0, 6, 50)) * 100,
                          np.linspace(0, 6, 50) + math.pi / 2])
    c, s = math.cos(0.7), math.sin(0.7)
    moved = np.column_stack([gt[:, :2] @ np.array([[c, s], [-s, c]]) + [30.0, -5.0], gt[:, 2] + 0.7])
    assert loop_vo_error(49, 0, moved, gt) == pytest.approx(0.0, abs=1e-9)
    half = moved.copy()
    half[:, :2] *= 0.5
    gap = float(np.hypot(*(gt[49, :2] - gt[0, :2])))
    assert loop_vo_error(49, 0, half, gt) == pytest.approx(0.5 * gap, rel=1e-6)


def test_stretches_of_a_street_15_m_apart_look_different_to_the_suburb_local_view():
    """Along the boulevard, a houses street and a lane of a generated town, the roof camera's
    view every 15 m is a new template for the suburb preset's local view: no stretch of the
    street looks like another (an avenue of cloned trees every 15 m did, and made most of the
    built-in suburb's false loop closures)."""
    from ratslam.config import load_config
    from ratslam.local_view import LocalViewCells
    from sim.suburb_world import SuburbCamera

    town = generate_suburb(2, SuburbGenConfig(cols=3, rows=4))
    with SuburbCamera(town, seed=2) as cam:
        for kind in ("boulevard", "houses", "lane"):
            st = max((s for s in town.streets if s.kind == kind), key=lambda s: s.length_m)
            p = np.asarray(st.points, float)
            seg = np.diff(p, axis=0)
            length = np.hypot(*seg.T)
            k = int(np.argmax(length))
            u = seg[k] / length[k]
            lv = LocalViewCells(load_config("suburb").local_view)
            stations = np.arange(20.0, length[k] - 40.0, 15.0)
            assert len(stations) >= 4, (kind, length[k])
            for s in stations:
                q = p[k] + s * u + 2.0 * np.array([u[1], -u[0]])   # in the left lane
                assert lv.on_image(cam.image((q[0], q[1], math.atan2(u[1], u[0])))).is_new, (kind, s)
