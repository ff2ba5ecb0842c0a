"""Reading a traced delivery run: the map pose put into world coordinates, one delivery summarised,
bad files refused by name."""

import json
import math

import numpy as np
import pytest

from benchmarks.cli import main
from benchmarks.diagnostics.delivery_trace import TRACE_COLUMNS, load_run, map_to_world, summarise, track_error
from benchmarks.harness.errors import UsageError


def _run(tmp_path, lost_from: float | None = None):
    """Two 20 s deliveries along a known path; the map frame is the world turned 30 degrees and
    shifted by (5, -2). ``lost_from``: from this time on in the second delivery the map pose
    runs off by 0.5 m/s (a lost track)."""
    t = np.arange(0.0, 40.0, 0.2)
    x, y = 10.0 + 0.5 * t, 3.0 + np.sin(0.2 * t)
    a = math.radians(30.0)
    # world = R map + (5, -2) with R a 30-degree turn: map = R^T (world - (5, -2))
    wx, wy = x - 5.0, y + 2.0
    mx, my = math.cos(a) * wx + math.sin(a) * wy, -math.sin(a) * wx + math.cos(a) * wy
    if lost_from is not None:
        mx = mx + np.where(t >= lost_from, 0.5 * (t - lost_from), 0.0)
    n = len(t)
    cols = {c: np.zeros(n) for c in TRACE_COLUMNS}
    cols.update(delivery=(t >= 20.0).astype(float), t=t, x=x, y=y, map_x=mx, map_y=my, track_valid=np.ones(n),
                walker_m=np.full(n, 4.0), laser_min=np.full(n, 1.0), geodesic_m=40.0 - t,
                stalls=(t >= 30.0).astype(float), collisions=(t >= 35.0).astype(float))
    np.savez(tmp_path / "trace.npz", **cols)
    record = {"floor": None, "floor_seed": None, "deliveries": [
        {"index": 0, "goal": "a", "success": True, "reason": "arrived", "time_s": 20.0, "final_distance_m": 0.2,
         "doors_shut": []},
        {"index": 1, "goal": "b", "success": lost_from is None, "reason": "arrived" if lost_from is None else "timeout",
         "time_s": 20.0, "final_distance_m": 0.3, "doors_shut": ["door_x"]}]}
    (tmp_path / "deliveries.json").write_text(json.dumps(record))
    return tmp_path


def test_the_map_frame_is_found_and_a_lost_track_shows_as_growing_error(tmp_path):
    trace, record = load_run(_run(tmp_path, lost_from=30.0))
    rot, trans = map_to_world(trace, record)       # fitted on the delivered delivery only
    assert np.allclose(trans, (5.0, -2.0), atol=1e-6)
    assert math.isclose(math.degrees(math.atan2(rot[1, 0], rot[0, 0])), 30.0, abs_tol=1e-6)
    _, err = track_error(trace, rot, trans)
    assert np.all(err[trace["t"] < 30.0] < 1e-6)
    assert math.isclose(err[-1], 0.5 * (trace["t"][-1] - 30.0), rel_tol=1e-6)
    rows = summarise(trace, record, 1, every_s=5.0)
    assert [r["t_s"] for r in rows] == [4.8, 9.8, 14.8, 19.8]
    assert rows[0]["track_err_m"] == 0.0 and rows[-1]["track_err_m"] == pytest.approx(0.5 * 9.8, abs=0.01)
    assert [r["stalls"] for r in rows] == [0, 0, 1, 1] and [r["collisions"] for r in rows] == [0, 0, 0, 1]


def test_a_route_flipping_between_two_ways_shows_as_route_jumps(tmp_path):
    """Traces that hold the route's point 3 m ahead: in the second delivery the route flips
    between a way north and a way south every 2 s from t = 30 s; each flip is one jump. Traces
    without those columns (older runs) summarise as before, without them."""
    trace, record = load_run(_run(tmp_path))
    assert "route_jumps" not in summarise(trace, record, 1)[0]
    t = trace["t"]
    north = (np.floor((t - 30.0) / 2.0) % 2 == 0) | (t < 30.0)
    trace = dict(trace, route_ahead_x=trace["x"] + 3.0, route_ahead_y=np.where(north, trace["y"] + 2.0, trace["y"] - 2.0),
                 route_s=np.where(north, 60.0, 61.0))
    rows = summarise(trace, record, 1, every_s=5.0)
    assert [r["route_jumps"] for r in rows] == [0, 0, 2, 2]   # flips at 32, 34 s | 36, 38 s
    assert rows[0]["route_s"] == 60.0


def test_the_laser_tracks_jumps_and_proposals_show_per_stretch(tmp_path):
    """Traces that hold the track's counts: jumps taken at 33 s and 37 s of the run, a jump
    proposed from 31 s until the first is taken and another from 39 s; each 5 s stretch of the
    second delivery (from 20 s) counts its own jumps and says whether a proposal waits at its
    end. Older traces summarise without them."""
    trace, record = load_run(_run(tmp_path))
    assert "track_jumps" not in summarise(trace, record, 1)[0]
    t = trace["t"]
    trace = dict(trace, track_jumps=(t >= 33.0).astype(float) + (t >= 37.0),
                 track_proposal=(((t >= 31.0) & (t < 33.0)) | (t >= 39.0)).astype(float))
    rows = summarise(trace, record, 1, every_s=5.0)
    assert [r["track_jumps"] for r in rows] == [0, 0, 1, 1]
    assert [r["proposal"] for r in rows] == [0, 0, 0, 1]


def test_ratsim_trace_lists_failures_and_prints_a_delivery(tmp_path, capsys):
    run = _run(tmp_path, lost_from=30.0)
    assert main(["trace", str(run)]) == 0
    assert "1 / 2 delivered; failed:" in capsys.readouterr().out
    assert main(["trace", str(run), "--delivery", "1", "--plot", str(tmp_path / "d1.png")]) == 0
    out = capsys.readouterr().out
    assert "delivery 1 to b: failed: timeout" in out and "door_x" in out and "track_err_m" in out
    assert (tmp_path / "d1.png").stat().st_size > 0
    assert main(["trace", str(run), "--delivery", "5"]) == 1
    assert "delivery=5" in capsys.readouterr().err


def test_bad_trace_files_are_refused_by_name(tmp_path):
    run = _run(tmp_path)
    (run / "trace.npz").write_bytes(b"not a zip")
    with pytest.raises(UsageError, match="trace.npz"):
        load_run(run)
    np.savez(run / "trace.npz", t=np.zeros(3))
    with pytest.raises(UsageError, match="lacks columns"):
        load_run(run)
    (run / "deliveries.json").write_text("{")
    with pytest.raises(UsageError, match="deliveries.json"):
        load_run(run)
    with pytest.raises(UsageError, match="every_s"):
        _run(tmp_path)
        trace, record = load_run(tmp_path)
        summarise(trace, record, 0, every_s=0.0)


def test_local_views_are_drawn_at_the_asked_times_and_bad_inspections_are_refused(tmp_path):
    """An inspection's snapshots are picked nearest each time asked; a time outside the
    delivery, a missing or corrupt file are refused by name."""
    from benchmarks.diagnostics.delivery_inspect import load_inspection, plot_local_views, steps_at

    k, n = 20, 40
    ev = np.zeros((k, n, n), np.int8)
    ev[:, 30, :] = 100   # a wall along the grid's top
    t = 100.0 + 0.2 * np.arange(k)
    pose = np.c_[1.0 + 0.1 * np.arange(k), np.full(k, 1.5), np.zeros(k)]
    route = np.full((k, 120, 2), np.nan)
    route[:, :2] = [[1.0, 1.5], [3.5, 1.5]]
    np.savez(tmp_path / "inspect_3.npz", delivery=np.array(3), resolution=np.array(0.1), occupied=np.array(0.6),
             t=t, truth=pose, pose=pose, origin=np.zeros((k, 2)), evidence=ev, local_path=route[:, :100],
             route=route, zones=np.full((k, 96, 3), np.nan))
    data = load_inspection(tmp_path / "inspect_3.npz")
    assert steps_at(data, [0.0, 1.0, 3.8]).tolist() == [0, 5, 19]
    with pytest.raises(UsageError, match="at=4.5"):
        steps_at(data, [4.5])
    assert plot_local_views(data, [0.0, 2.0], tmp_path / "local.png", half_m=2.0).stat().st_size > 0
    with pytest.raises(UsageError, match="inspect_4.npz"):
        load_inspection(tmp_path / "inspect_4.npz")
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(UsageError, match="bad.npz"):
        load_inspection(tmp_path / "bad.npz")
    np.savez(tmp_path / "short.npz", t=t)
    with pytest.raises(UsageError, match="lacks arrays"):
        load_inspection(tmp_path / "short.npz")


def test_the_odometry_frame_is_carried_onto_the_floor_through_the_map_pose():
    """Odometry frame = the map turned 90 degrees and shifted, the map = the world shifted by
    (1, 2): each snapshot's frame takes the robot's odometry pose, and any point with it, to
    its world pose."""
    from benchmarks.diagnostics.delivery_inspect import _moved, odometry_to_world

    t = np.array([0.0, 0.2, 0.4])
    odom = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.3], [2.0, 1.0, 0.6]])
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    mapped = np.column_stack([3.0 + c * odom[:, 0] - s * odom[:, 1], -1.0 + s * odom[:, 0] + c * odom[:, 1],
                              odom[:, 2] + math.pi / 2])
    trace = {"t": np.r_[-0.2, t], "map_x": np.r_[9.0, mapped[:, 0]], "map_y": np.r_[9.0, mapped[:, 1]],
             "map_th": np.r_[0.0, mapped[:, 2]]}
    frames = odometry_to_world({"t": t, "pose": odom}, trace, np.eye(2), np.array([1.0, 2.0]))
    for k in range(3):
        assert np.allclose(_moved(odom[k:k + 1, :2], frames[k])[0], mapped[k, :2] + (1.0, 2.0))
        assert math.isclose(frames[k][2], math.pi / 2)
    with pytest.raises(UsageError, match="not in the trace"):
        odometry_to_world({"t": t + 0.1, "pose": odom}, trace, np.eye(2), np.zeros(2))
