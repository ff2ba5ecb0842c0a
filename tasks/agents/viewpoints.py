"""Free places to look from, off the navigation graph, from the tour's own laser scans.

A second view of an object needs a line of sight that crosses the first; where every node of a
room lies on the one line the guide drove, no node gives one. The tour's kept scans say where the
floor is open: a place is free when the scan from some kept pose saw past it (its beam toward
the place ended beyond it) and no laser hit of the map lies near it. Everything here is the
robot's own map; nothing reads the plan.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree


def bearing_ranges(points: np.ndarray, owner: np.ndarray, n_poses: int, forward_m: float,
                   bins: int = 181, fov_rad: float = math.pi) -> np.ndarray:
    """(n_poses, bins): per kept scan, the nearest hit's range from the laser in each bearing
    bin over ``fov_rad`` (inf where the scan has none); ``points`` (M, 2) in their scan's robot
    frame, ``owner`` (M,) the scan each belongs to."""
    out = np.full((n_poses, bins), np.inf)
    if len(points) == 0:
        return out
    x, y = points[:, 0] - forward_m, points[:, 1]
    b = np.clip(((np.arctan2(y, x) + fov_rad / 2) / fov_rad * (bins - 1)).round().astype(np.int64), 0, bins - 1)
    np.minimum.at(out, (np.asarray(owner, np.int64), b), np.hypot(x, y))
    return out


def seen_free(candidates: np.ndarray, poses: np.ndarray, ranges: np.ndarray, forward_m: float,
              margin_m: float = 0.3, fov_rad: float = math.pi,
              usable: np.ndarray | None = None) -> np.ndarray:
    """(K,) per candidate point (K, 2, map frame): some ``usable`` kept scan (``poses`` (S, 3),
    ``ranges`` (S, B) from :func:`bearing_ranges`) saw past it: the nearest hit of its beams
    toward the point (the bin and either beside it) ``margin_m`` or more beyond it. A bearing
    with no hit is unknown, not free: the kept scans are thinned (one hit per 5 cm square), and a
    wall seen at a grazing angle leaves bins empty (a place 1.4 m outside room_2's north wall
    had passed as free)."""
    cand = np.asarray(candidates, np.float64).reshape(-1, 2)
    poses = np.asarray(poses, np.float64).reshape(-1, 3)
    if len(cand) == 0 or len(poses) == 0:
        return np.zeros(len(cand), bool)
    bins = ranges.shape[1]
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    ox, oy = poses[:, 0:1] + forward_m * c, poses[:, 1:2] + forward_m * s   # the laser, per pose
    dx, dy = cand[None, :, 0] - ox, cand[None, :, 1] - oy
    dist = np.hypot(dx, dy)
    bearing = np.arctan2(-s * dx + c * dy, c * dx + s * dy)                # in the pose's frame, (S, K)
    ahead = np.abs(bearing) <= fov_rad / 2
    b = np.clip(((bearing + fov_rad / 2) / fov_rad * (bins - 1)).round().astype(np.int64), 0, bins - 1)
    rows = np.arange(len(poses))[:, None]
    nearest = np.minimum.reduce([ranges[rows, np.clip(b + k, 0, bins - 1)] for k in (-1, 0, 1)])
    free = ahead & np.isfinite(nearest) & (nearest >= dist + margin_m)  # no hit near the bearing: unknown, not free
    if usable is not None:
        free &= np.asarray(usable, bool)[:, None]
    return free.any(axis=0)


def clear_of(candidates: np.ndarray, cloud: np.ndarray, clearance_m: float) -> np.ndarray:
    """(K,) per candidate: no point of ``cloud`` (the map's laser hits, map frame) within ``clearance_m``."""
    cand = np.asarray(candidates, np.float64).reshape(-1, 2)
    if len(cloud) == 0:
        return np.ones(len(cand), bool)
    dist, _ = cKDTree(cloud).query(cand, distance_upper_bound=clearance_m)
    return ~np.isfinite(dist)
