"""Trajectory and map evaluation against ground truth (pure numpy).

Umeyama similarity alignment (the experience map is topologically right but not metric, so
scale is estimated too), absolute trajectory error, the local error of a map around given
places, dead reckoning, timestamp association and false loop closures (closures joining
places that are far apart in ground truth).
"""

from __future__ import annotations

import math

import numpy as np

from ratslam.errors import InputError


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares (s, R, t) with dst ~ s R src + t (Umeyama 1991); points are rows (N, d)."""
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[0] < 2:
        raise InputError("need two equal (N >= 2, d) point sets", field="points", value=(src.shape, dst.shape))
    n, d = src.shape
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / n
    u, sig, vt = np.linalg.svd(cov)
    s_fix = np.eye(d)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_fix[-1, -1] = -1.0
    rot = u @ s_fix @ vt
    var_s = (xs ** 2).sum() / n
    scale = float(np.trace(np.diag(sig) @ s_fix) / var_s) if with_scale and var_s > 0 else 1.0
    trans = mu_d - scale * rot @ mu_s
    return scale, rot, trans


def align(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> np.ndarray:
    """``src`` points mapped onto ``dst`` by the best similarity (or rigid) transform."""
    s, r, t = umeyama(src, dst, with_scale)
    return s * np.asarray(src, dtype=float) @ r.T + t


def ate_rmse(est_xy: np.ndarray, gt_xy: np.ndarray, with_scale: bool = True) -> float:
    """Absolute trajectory error (RMSE, m) after similarity (or rigid) alignment."""
    aligned = align(est_xy, gt_xy, with_scale)
    return float(np.sqrt(np.mean(np.sum((aligned - np.asarray(gt_xy, dtype=float)) ** 2, axis=1))))


def local_map_error(map_xy: np.ndarray, gt_xy: np.ndarray, centres: np.ndarray, radius: float = 6.0,
                    min_points: int = 5) -> np.ndarray:
    """Median residual (m) of the map around each centre, after the best rigid fit of the
    ground-truth points within ``radius`` of it (in ground truth) onto their map points: how
    bent the map is there, whatever its global drift (a navigator drives by its local map).
    ``map_xy``, ``gt_xy``: (N, 2) the same points (experiences) in both; ``centres``: (K, 2)
    in ground truth. NaN where fewer than ``min_points`` lie that near."""
    map_xy = np.asarray(map_xy, dtype=float)
    gt_xy = np.asarray(gt_xy, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if map_xy.shape != gt_xy.shape or map_xy.ndim != 2 or map_xy.shape[1] != 2:
        raise InputError("need two equal (N, 2) point sets", field="points", value=(map_xy.shape, gt_xy.shape))
    if not (math.isfinite(radius) and radius > 0):
        raise InputError("must be > 0", field="radius", value=radius)
    out = np.full(len(centres), np.nan)
    for k, c in enumerate(centres):
        near = np.hypot(gt_xy[:, 0] - c[0], gt_xy[:, 1] - c[1]) < radius
        if near.sum() >= max(min_points, 2):
            fitted = align(gt_xy[near], map_xy[near], with_scale=False)
            out[k] = float(np.median(np.hypot(*(fitted - map_xy[near]).T)))
    return out


def dead_reckoning(t: np.ndarray, v: np.ndarray, omega: np.ndarray, start=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Poses (N, 3) integrated from odometry samples: sample i covers (t[i-1], t[i]] (midpoint rule)."""
    t, v, omega = (np.asarray(a, dtype=float) for a in (t, v, omega))
    dt = np.diff(t, prepend=t[:1])
    dth = omega * dt
    th = start[2] + np.cumsum(dth)
    mid = th - 0.5 * dth
    x = start[0] + np.cumsum(v * dt * np.cos(mid))
    y = start[1] + np.cumsum(v * dt * np.sin(mid))
    return np.column_stack([x, y, th])


def associate(t_query: np.ndarray, t_ref: np.ndarray) -> np.ndarray:
    """Index into sorted ``t_ref`` of the nearest time to each query time."""
    t_query, t_ref = np.asarray(t_query, dtype=float), np.asarray(t_ref, dtype=float)
    j = np.clip(np.searchsorted(t_ref, t_query), 1, max(len(t_ref) - 1, 1))
    left = np.abs(t_query - t_ref[j - 1]) <= np.abs(t_ref[np.minimum(j, len(t_ref) - 1)] - t_query)
    return np.where(left, j - 1, np.minimum(j, len(t_ref) - 1))


def false_loop_closures(closure_gt_a: np.ndarray, closure_gt_b: np.ndarray, max_distance: float = 2.0) -> int:
    """How many closures join ground-truth positions more than ``max_distance`` m apart.

    ``closure_gt_a`` (K, 2): where the robot really was when it closed each loop;
    ``closure_gt_b`` (K, 2): where it really was when the target experience was created.
    """
    a = np.asarray(closure_gt_a, dtype=float).reshape(-1, 2)
    b = np.asarray(closure_gt_b, dtype=float).reshape(-1, 2)
    return int(np.count_nonzero(np.hypot(*(a - b).T) > max_distance))


def revisits(gt_xy: np.ndarray, t: np.ndarray, radius: float = 1.0, min_gap_s: float = 30.0) -> list[tuple[int, int]]:
    """Frame spans (start, end) where the robot is back within ``radius`` m of where it was at
    least ``min_gap_s`` earlier: the revisits on which a loop closure is expected."""
    gt_xy = np.asarray(gt_xy, dtype=float)
    t = np.asarray(t, dtype=float)
    revisit = np.zeros(len(t), dtype=bool)
    for i in range(len(t)):
        old = t <= t[i] - min_gap_s
        if old.any():
            d = np.hypot(gt_xy[old, 0] - gt_xy[i, 0], gt_xy[old, 1] - gt_xy[i, 1])
            revisit[i] = bool(np.min(d) <= radius)
    spans, start = [], None
    for i, r in enumerate(revisit):
        if r and start is None:
            start = i
        if not r and start is not None:
            spans.append((start, i - 1))
            start = None
    if start is not None:
        spans.append((start, len(t) - 1))
    return spans
