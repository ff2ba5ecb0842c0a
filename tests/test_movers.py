"""Moving obstacles from two laser scans (tasks.agents.movers) against ray-cast scenes."""

import math

import numpy as np

from tasks.agents.movers import moved_near, near_hits, vanished_points

ANGLES = np.deg2rad(np.linspace(-90.0, 90.0, 181))
FORWARD = 0.16
MAX_RANGE = 8.0


def _cast(pose, segments=(), circles=()) -> np.ndarray:
    """Exact ranges from the laser at ``pose`` to wall segments ((x0, y0, x1, y1), ...) and
    circles ((x, y, r), ...), capped at the laser's range."""
    x, y, th = pose
    o = np.array([x + FORWARD * math.cos(th), y + FORWARD * math.sin(th)])
    d = np.column_stack([np.cos(th + ANGLES), np.sin(th + ANGLES)])
    best = np.full(len(ANGLES), MAX_RANGE)
    for x0, y0, x1, y1 in segments:
        e = np.array([x1 - x0, y1 - y0])
        w = np.array([x0, y0]) - o
        den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[0] * (-e[1]) - w[1] * (-e[0])) / den
            u = (d[:, 0] * w[1] - d[:, 1] * w[0]) / den
        ok = np.isfinite(t) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.where(ok, np.minimum(best, t), best)
    for cx, cy, r in circles:
        w = np.array([cx, cy]) - o
        b = d @ w
        disc = b * b - (w @ w - r * r)
        t = b - np.sqrt(np.maximum(disc, 0.0))
        ok = (disc >= 0) & (t > 0)
        best = np.where(ok, np.minimum(best, t), best)
    return best


ROOM = ((-3.0, -2.0, 4.0, -2.0), (4.0, -2.0, 4.0, 2.0), (4.0, 2.0, -3.0, 2.0), (-3.0, 2.0, -3.0, -2.0),
        (1.5, -0.6, 1.5, 0.6))   # a 7 x 4 m room with a door leaf 1.5 m ahead


def _moved(pose_a, pose_b, circles_a=(), circles_b=()) -> int:
    return moved_near(_cast(pose_a, ROOM, circles_a), pose_a, _cast(pose_b, ROOM, circles_b), pose_b, ANGLES,
                      forward_m=FORWARD, max_range=MAX_RANGE, reach_m=3.0, change_m=0.4)


def test_a_static_scene_seen_from_a_turned_and_shifted_pose_has_not_moved():
    """Turning 1.2 rad on the spot and creeping 0.1 m, the robot sees the same room: the
    reprojected old hits land on the new scan (edges included), nothing counts."""
    assert _moved((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == 0
    assert _moved((0.0, 0.0, 0.0), (0.1, 0.0, 1.2)) <= 1
    assert _moved((0.0, 0.0, 0.6), (0.05, 0.02, -0.6)) <= 1


def test_a_person_walking_across_is_seen_moving_and_one_standing_still_is_not():
    near_a, near_b = ((1.0, 1.2, 0.25),), ((1.0, 0.2, 0.25),)   # 1 m walked, in front of the robot
    assert _moved((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), near_a, near_b) >= 10
    assert _moved((0.0, 0.0, 0.0), (0.0, 0.0, 0.8), near_a, near_b) >= 10     # while the robot turns too
    assert _moved((0.0, 0.0, 0.0), (0.0, 0.0, 0.8), near_a, near_a) <= 1      # standing: a static obstacle
    # far off (past reach_m): a walker at the room's end does not count
    far_a, far_b = ((3.6, 1.0, 0.25),), ((3.6, -1.0, 0.25),)
    assert _moved((-2.5, 0.0, 0.0), (-2.5, 0.0, 0.0), far_a, far_b) == 0


def test_points_outside_the_field_of_view_are_not_counted():
    """Hits behind the robot after it turned round cannot be checked: they do not count."""
    pts = near_hits(_cast((0.0, 0.0, 0.0), ROOM), ANGLES, (0.0, 0.0, 0.0), FORWARD, MAX_RANGE, 3.0)
    assert len(pts) > 50
    behind = np.full(len(ANGLES), MAX_RANGE)   # facing back, sees nothing near
    assert vanished_points(pts, behind, ANGLES, (0.0, 0.0, math.pi), FORWARD, 0.4) <= 2


LEGS = tuple((x, y, 0.03) for x in (0.9, 1.6, 2.3) for y in (-1.2, -0.4, 0.4, 1.2))   # chair legs among desks
HEADINGS = np.deg2rad(np.r_[0.0, [s * d for d in range(1, 9) for s in (1, -1)]])


def _pair_moved(odom_error_deg: float, before=(), after=(), headings=HEADINGS) -> bool:
    """A scan at the origin and one after turning 0.5 rad on the spot, whose odometry heading
    is ``odom_error_deg`` off; people ``before`` and ``after`` among the chair legs."""
    from tasks.agents.movers import any_pair_moved

    true_b = (0.0, 0.0, 0.5)
    odom_b = (0.0, 0.0, 0.5 + math.radians(odom_error_deg))
    scans = [((0.0, 0.0, 0.0), _cast((0.0, 0.0, 0.0), ROOM, LEGS + tuple(before))),
             (odom_b, _cast(true_b, ROOM, LEGS + tuple(after)))]
    return any_pair_moved(scans, ANGLES, forward_m=FORWARD, max_range=MAX_RANGE, reach_m=3.0, change_m=0.4,
                          beams=4, headings=headings)


def test_odometry_heading_drift_among_chair_legs_is_not_a_mover():
    """Turning among chair legs, odometry a few degrees off (4 in 10 s at the 95th percentile
    in the delivery runs) makes the legs' edges look moved; a correction of the heading
    explains that away, and a person who walked 0.8 m is still seen moving."""
    for error in (3.0, 5.0, -6.0):
        assert _pair_moved(error, headings=(0.0,))           # uncorrected: the edges count
        assert not _pair_moved(error)
    person_a, person_b = ((1.2, 0.8, 0.25),), ((1.2, 0.0, 0.25),)
    assert _pair_moved(5.0, person_a, person_b)
    assert not _pair_moved(5.0, person_a, person_a)         # standing among the legs: no mover
