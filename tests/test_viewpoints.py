"""Free places from the tour's own scans (closed form), and the searcher's cover places in a known room."""

import math

import numpy as np

from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig
from tasks.agents.scan_tracking import scan_points
from tasks.agents.tour_scans import TourScans, TourScansConfig
from tasks.agents.viewpoints import bearing_ranges, clear_of, seen_free
from tests.test_scan_tracking import ANGLES, FORWARD, SEGMENTS, cast


def test_a_place_is_free_where_a_scan_saw_past_it_and_unknown_where_it_saw_nothing():
    """A robot at the origin facing east sees a wall at x = 5 over bearings -40..40 degrees only
    (the rest: no hit). (3, 0) lies before the wall: free; (6, 0) behind it and (-2, 0) behind the
    robot: not; (1, 3) lies on a bearing with no hit: unknown, not free; a second scan, turned
    away, adds nothing; a scan not usable is not asked."""
    a = ANGLES
    r = np.where(np.abs(a) <= math.radians(40), (5.0 - FORWARD) / np.cos(a), np.inf)
    pts = scan_points(r, a, FORWARD, 8.0)
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi]])
    ranges = bearing_ranges(np.vstack([pts, np.zeros((0, 2))]), np.zeros(len(pts), np.int64), 2, FORWARD)
    assert np.isinf(ranges[1]).all() and np.isfinite(ranges[0, 90])
    assert ranges[0, 90] == np.float64(5.0 - FORWARD)
    cand = np.array([[3.0, 0.0], [6.0, 0.0], [-2.0, 0.0], [1.0, 3.0], [4.8, 0.0]])
    assert seen_free(cand, poses, ranges, FORWARD).tolist() == [True, False, False, False, False]  # 4.8: within the margin
    assert not seen_free(cand, poses, ranges, FORWARD, usable=np.array([False, True])).any()
    assert seen_free(np.zeros((0, 2)), poses, ranges, FORWARD).shape == (0,)
    assert clear_of(cand, pts, 0.5).tolist() == [True, True, True, True, False]  # (6, 0) is 1 m behind the wall
    assert clear_of(cand, np.zeros((0, 2)), 0.5).all()


def test_cover_places_reach_the_open_floor_far_from_every_node_and_nothing_outside_the_walls():
    """The guide drives along the L-shaped room's long arm (y = 2.4, x 1 to 11): nodes every
    2 m there. The short arm (x 0-6, y 5-9) lies over 3 m from them; its open floor gets cover
    places, each inside the room, 0.5 m clear of every wall hit, and none in the empty square
    east of the short arm or outside the walls; every open point the scans saw ends up within
    3 m of a node or a place."""
    s = ObjectSearcher({}, (1.0, 2.4, 0.0), SearcherConfig(laser_track=True, cover_m=3.0))
    s.scans = TourScans(TourScansConfig(laser_forward_m=FORWARD), laser_angles=ANGLES)
    t = 0.0
    for x in np.arange(1.0, 11.01, 0.25):
        for th in (0.0, math.pi / 2):  # looking along the arm and up into the short one
            pose = np.array([x, 2.4, th])
            s.graph.update(pose)
            s.scans.keep(cast(pose), pose, t)
            t += 1.0
    places = np.array(s.cover_places())
    assert len(places) >= 1
    inside_long = (places[:, 0] > 0) & (places[:, 0] < 12) & (places[:, 1] > 0) & (places[:, 1] < 5)
    inside_short = (places[:, 0] > 0) & (places[:, 0] < 6) & (places[:, 1] >= 5) & (places[:, 1] < 9)
    assert (inside_long | inside_short).all()
    assert inside_short.any()
    walls = np.concatenate([np.linspace(seg[:2], seg[2:], 200) for seg in SEGMENTS])
    assert np.hypot(*(places[:, None, :] - walls[None]).transpose(2, 0, 1)).min() >= 0.45
    nodes = s.graph.positions
    assert np.hypot(*(places[:, None, :] - nodes[None]).transpose(2, 0, 1)).min() > 3.0
    # the short arm's open floor, 0.6 m or more from its walls: all within 3 m of a node or a place
    gx, gy = np.meshgrid(np.arange(0.6, 5.41, 0.2), np.arange(5.6, 8.41, 0.2))
    floor = np.column_stack([gx.ravel(), gy.ravel()])
    floor = floor[np.hypot(*(floor[:, None, :] - walls[None]).transpose(2, 0, 1)).min(axis=1) > 0.6]
    covered = np.vstack([nodes, places])
    assert np.hypot(*(floor[:, None, :] - covered[None]).transpose(2, 0, 1)).min(axis=1).max() <= 3.0 + 0.36
