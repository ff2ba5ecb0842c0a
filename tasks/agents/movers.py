"""Moving obstacles from two laser scans: did something near the robot move between them?

A stall behind a person who walks on is not a shut way. Comparing the scan of a few seconds
ago (carried into the robot's present frame by odometry) with the present one tells the
two apart: a static scene reprojects onto itself, a walker leaves beams that now reach
past where it stood, or cut short where there was free space. Odometry's heading drifts
while the robot turns (up to 4 degrees in 10 s at the 95th percentile, 7.6 at worst, on
the spot before a shut door), and among desks and chair legs that alone makes dozens of
edge hits look moved; so a pair of scans counts as changed only if no small correction of
the later one's heading explains the change away. No I/O.
"""

from __future__ import annotations

import math

import numpy as np

from tasks.agents.scan_tracking import scan_points, transform


def near_hits(ranges: np.ndarray, angles: np.ndarray, pose, forward_m: float, max_range: float,
              reach_m: float) -> np.ndarray:
    """The scan's hits within ``reach_m`` of the laser, (M, 2) in the frame ``pose`` =
    (x, y, theta) is given in (scan_tracking.scan_points, carried by scan_tracking.transform)."""
    pts = scan_points(ranges, angles, forward_m, max_range)
    pts = pts[np.hypot(pts[:, 0] - forward_m, pts[:, 1]) < reach_m]
    return transform(np.asarray(pose, np.float64)[None, :], pts)[0]


def vanished_points(points: np.ndarray, ranges: np.ndarray, angles: np.ndarray, pose, forward_m: float,
                    change_m: float) -> int:
    """How many of ``points`` (hits of an earlier scan, in the odometry frame) the scan
    ``ranges`` taken at ``pose`` now sees through by more than ``change_m`` on its beam and
    on both neighbours (an edge seen from a slightly other pose does not count). Points
    outside the field of view are not counted."""
    if len(points) == 0:
        return 0
    ang = np.asarray(angles, np.float64)
    r = np.asarray(ranges, np.float64)
    r = np.where(np.isfinite(r), r, np.inf)
    x, y, th = (float(v) for v in pose)
    lx, ly = x + forward_m * math.cos(th), y + forward_m * math.sin(th)
    d = points - (lx, ly)
    dist = np.hypot(d[:, 0], d[:, 1])
    bearing = (np.arctan2(d[:, 1], d[:, 0]) - th + math.pi) % (2 * math.pi) - math.pi
    step = (ang[-1] - ang[0]) / max(len(ang) - 1, 1)
    k = np.rint((bearing - ang[0]) / step).astype(np.int64)
    inside = (k >= 1) & (k <= len(ang) - 2)
    k, dist = k[inside], dist[inside]
    near = np.minimum(np.minimum(r[k - 1], r[k]), r[k + 1])
    return int(np.count_nonzero(near > dist + change_m))


def _two_way(a, b, angles: np.ndarray, forward_m: float, change_m: float) -> int:
    """Change between scans ``a`` and ``b``, each (pose, ranges, near hits): hits of each
    the other sees through."""
    return (vanished_points(a[2], b[1], angles, b[0], forward_m, change_m)
            + vanished_points(b[2], a[1], angles, a[0], forward_m, change_m))


def moved_near(old_ranges: np.ndarray, old_pose, ranges: np.ndarray, pose, angles: np.ndarray, *,
               forward_m: float, max_range: float, reach_m: float, change_m: float) -> int:
    """Beams' worth of change near the robot between an earlier scan and this one, both
    ways: hits of the old scan the new one sees through (something left) plus hits of the
    new one the old saw through (something came). Poses are odometry poses."""
    old = (old_pose, old_ranges, near_hits(old_ranges, angles, old_pose, forward_m, max_range, reach_m))
    new = (pose, ranges, near_hits(ranges, angles, pose, forward_m, max_range, reach_m))
    return _two_way(old, new, angles, forward_m, change_m)


def changed_whatever_the_heading(a, b, angles: np.ndarray, *, forward_m: float, max_range: float, reach_m: float,
                                 change_m: float, beams: int, headings: np.ndarray) -> bool:
    """Whether scans ``a`` and ``b`` ((odometry pose, ranges, near hits)) differ by at least
    ``beams`` (:func:`moved_near`'s count) with ``b``'s heading as odometry has it and with
    every correction in ``headings`` (rad) added to it: a change some correction explains
    away is odometry's drift, not a mover."""
    if _two_way(a, b, angles, forward_m, change_m) < beams:
        return False
    for d in headings:
        if d == 0.0:
            continue
        pose = np.array(b[0], np.float64)
        pose[2] += d
        turned = (pose, b[1], near_hits(b[1], angles, pose, forward_m, max_range, reach_m))
        if _two_way(a, turned, angles, forward_m, change_m) < beams:
            return False
    return True


def any_pair_moved(scans, angles: np.ndarray, *, forward_m: float, max_range: float, reach_m: float,
                   change_m: float, beams: int, headings=(0.0,)) -> bool:
    """Whether any two of ``scans`` ((odometry pose, ranges), ...) differ near the robot by
    at least ``beams`` (moved_near) whatever correction in ``headings`` (rad) the later one's
    heading gets (:func:`changed_whatever_the_heading`); each scan's hits are found once."""
    seen = [(pose, ranges, near_hits(ranges, angles, pose, forward_m, max_range, reach_m)) for pose, ranges in scans]
    turns = np.asarray(headings, np.float64)
    return any(changed_whatever_the_heading(seen[i], seen[j], angles, forward_m=forward_m, max_range=max_range,
                                            reach_m=reach_m, change_m=change_m, beams=beams, headings=turns)
               for i in range(len(seen)) for j in range(i + 1, len(seen)))
