"""Plane geometry shared by the floor plan, its occupancy grid and its plots (numpy, no MuJoCo)."""

from __future__ import annotations

import math

import numpy as np


def box_corners(x: float, y: float, yaw: float, sx: float, sy: float) -> np.ndarray:
    """Corners (4, 2) of an ``sx`` by ``sy`` box centred at (x, y) and turned by ``yaw``, counter-clockwise."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-sx / 2, -sy / 2], [sx / 2, -sy / 2], [sx / 2, sy / 2], [-sx / 2, sy / 2]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x, y])


def points_in_polygon(xs: np.ndarray, ys: np.ndarray, poly: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Even-odd crossing test vectorised over points; points on an edge count as inside."""
    xs, ys = np.broadcast_arrays(xs, ys)
    px = xs[..., None]
    py = ys[..., None]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    cond = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    inside = (np.count_nonzero(cond & (px < xint), axis=-1) % 2) == 1
    # on-edge points
    ex, ey = x1 - x0, y1 - y0
    l2 = ex * ex + ey * ey
    tpar = np.clip(((px - x0) * ex + (py - y0) * ey) / np.where(l2 > 0, l2, 1), 0, 1)
    dx = x0 + tpar * ex - px
    dy = y0 + tpar * ey - py
    on_edge = np.any(dx * dx + dy * dy <= eps * eps, axis=-1)
    return inside | on_edge


__all__ = ["box_corners", "points_in_polygon"]
