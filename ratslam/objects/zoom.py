"""Choosing where and how far to zoom (paper 004, III-C, Fig. 5).

The view is quantised into the vote matrix's cells. Zooming by a factor ``z`` on a cell keeps
in view the cells within ``rows / (2 z)`` by ``cols / (2 z)`` of it; the greedy cover picks
the location that keeps most of the remaining hypotheses in view, removes them and repeats
until every hypothesis is covered (a ln(n)+1 approximation of the minimum set cover, which
:func:`exact_cover` solves with ``scipy.optimize.milp`` for comparison).

The zoom comes from the laser range in the hypothesis' direction (paper: "if the distance is
small, the far zoom level is skipped ... about 1 m or less, the intermediate level is also
skipped"): within ``near_m`` no zoom; within ``far_skip_m`` only the intermediate level;
beyond, the intermediate level first and then the far level, whose zoom makes the object
look as from ``reference_range_m`` at 1x (the close-up the SIFT features were taught from),
snapped up the camera's ladder of levels (the paper found objects that look larger than in
training still recognised). Hypotheses of several objects that need the same next level
are covered together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp

from ratslam.errors import ConfigError, InputError


@dataclass(frozen=True)
class ZoomConfig:
    """Defaults of zoom planning.

    ``reference_range_m``: 1x-equivalent range of the SIFT close-up (taught at 1 m with
    2.5x zoom: 0.4 m); the far level's zoom is ``range / reference_range_m``.
    ``near_m``: within this range no zoom; ``far_skip_m``: within it, no far level.
    ``intermediate_zoom``: the intermediate level's absolute zoom factor.
    ``zoom_ladder``: the absolute zoom factors the camera is driven to (16x Canon VC-C4).
    ``margin_cells``: a hypothesis must lie this far inside the zoomed view's border.
    """

    reference_range_m: float = 0.4
    near_m: float = 1.0
    far_skip_m: float = 2.5
    intermediate_zoom: float = 2.5
    zoom_ladder: tuple[float, ...] = (1.0, 2.5, 4.0, 6.0, 8.0, 12.0, 16.0)
    margin_cells: float = 0.5

    def __post_init__(self) -> None:
        ladder = np.asarray(self.zoom_ladder, dtype=float)
        if ladder.size == 0 or ladder[0] != 1.0 or np.any(np.diff(ladder) <= 0):
            raise ConfigError("must start at 1.0 and increase", field="ZoomConfig.zoom_ladder", value=self.zoom_ladder)
        if self.intermediate_zoom not in self.zoom_ladder:
            raise ConfigError("must be one of zoom_ladder", field="ZoomConfig.intermediate_zoom", value=self.intermediate_zoom)
        if self.reference_range_m <= 0 or self.margin_cells < 0:
            raise ConfigError("must be positive", field="ZoomConfig.reference_range_m/margin_cells", value=(self.reference_range_m, self.margin_cells))
        if not (0 <= self.near_m <= self.far_skip_m):
            raise ConfigError("need 0 <= near_m <= far_skip_m", field="ZoomConfig.near_m/far_skip_m", value=(self.near_m, self.far_skip_m))


@dataclass(frozen=True)
class ZoomView:
    """One planned view: absolute ``zoom``, its centre in the current view's cells.

    ``level`` is 'none' (verify in the current view), 'intermediate' or 'far';
    ``hypotheses`` indexes the input hypotheses it covers, ``objects`` the objects that
    generated them (only those are looked for in this view).
    """

    level: str
    zoom: float
    relative_zoom: float
    centre_cell: tuple[float, float]
    hypotheses: np.ndarray
    objects: tuple[str, ...]


def final_zoom(range_m: float, config: ZoomConfig = ZoomConfig(), reference_range_m: float | None = None) -> float:
    """Absolute zoom that shows an object at ``range_m`` as in the SIFT close-up (snapped up).

    ``reference_range_m`` overrides the config's for one object (its close-up's 1x range).
    """
    if not np.isfinite(range_m) or range_m <= 0:
        return float(config.zoom_ladder[-1])
    ref = config.reference_range_m if reference_range_m is None or not np.isfinite(reference_range_m) else reference_range_m
    wanted = max(range_m / ref, config.intermediate_zoom)
    ladder = np.asarray(config.zoom_ladder)
    return float(ladder[min(int(np.searchsorted(ladder, wanted - 1e-9, side="left")), ladder.size - 1)])


def next_zoom(range_m: float, current_zoom: float = 1.0, config: ZoomConfig = ZoomConfig(),
              reference_range_m: float | None = None) -> tuple[str, float]:
    """(level, absolute zoom) of the next step for a hypothesis at ``range_m``.

    'none' means: verify in the current view.
    """
    if np.isfinite(range_m) and range_m <= config.near_m:
        return "none", float(current_zoom)
    if current_zoom < config.intermediate_zoom:
        return "intermediate", float(config.intermediate_zoom)
    if np.isfinite(range_m) and range_m <= config.far_skip_m:
        return "none", float(current_zoom)
    target = final_zoom(range_m, config, reference_range_m)
    return ("far", target) if target > current_zoom * (1 + 1e-9) else ("none", float(current_zoom))


def coverage(cells: np.ndarray, grid_shape: tuple[int, int], relative_zoom: float, margin_cells: float = 0.5) -> np.ndarray:
    """(n_locations, n_hypotheses) bool: hypothesis j stays in view zooming on cell i.

    Locations are all grid cells in row-major order.
    """
    cells = np.asarray(cells, dtype=float).reshape(-1, 2)
    rows, cols = grid_shape
    half = np.array([rows, cols], dtype=float) / (2.0 * max(relative_zoom, 1.0))
    reach = np.maximum(half - margin_cells, 0.5)
    ly, lx = np.mgrid[0:rows, 0:cols]
    locs = np.stack([ly.ravel(), lx.ravel()], axis=1).astype(float)
    diff = np.abs(locs[:, None, :] - cells[None, :, :])
    return np.all(diff <= reach[None, None, :], axis=2)


def greedy_cover(cover: np.ndarray) -> list[int]:
    """Locations chosen greedily (most remaining hypotheses first, lowest index on ties)."""
    cover = np.asarray(cover, dtype=bool)
    remaining = np.ones(cover.shape[1], dtype=bool)
    if not cover.any(axis=0).all():
        raise InputError("some hypothesis is covered by no location", field="cover", value=int((~cover.any(axis=0)).sum()))
    chosen: list[int] = []
    while remaining.any():
        gains = cover[:, remaining].sum(axis=1)
        best = int(np.argmax(gains))
        chosen.append(best)
        remaining &= ~cover[best]
    return chosen


def exact_cover(cover: np.ndarray) -> list[int]:
    """A minimum set of locations covering every hypothesis (integer program, scipy milp)."""
    cover = np.asarray(cover, dtype=bool)
    n_loc, n_hyp = cover.shape
    if n_hyp == 0:
        return []
    useful = np.flatnonzero(cover.any(axis=1))
    a = cover[useful].T.astype(float)
    result = milp(
        c=np.ones(useful.size),
        constraints=LinearConstraint(a, lb=np.ones(n_hyp), ub=np.full(n_hyp, np.inf)),
        integrality=np.ones(useful.size),
        bounds=Bounds(0, 1),
    )
    if not result.success:
        raise InputError(f"exact cover failed: {result.message}", field="cover", value=cover.shape)
    return sorted(int(useful[i]) for i in np.flatnonzero(result.x > 0.5))


def plan_zoom_views(
    cells: np.ndarray,
    objects: list[str] | tuple[str, ...],
    ranges_m: np.ndarray,
    grid_shape: tuple[int, int],
    current_zoom: float = 1.0,
    config: ZoomConfig = ZoomConfig(),
    method: str = "greedy",
    reference_ranges_m: np.ndarray | None = None,
) -> list[ZoomView]:
    """Views that cover all hypotheses (cells (n, 2), their object names, laser ranges).

    ``reference_ranges_m`` (per hypothesis, optional): its object's close-up 1x range.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    ranges_m = np.asarray(ranges_m, dtype=float).reshape(-1)
    if len(objects) != cells.shape[0] or ranges_m.size != cells.shape[0]:
        raise InputError("cells, objects and ranges differ in length", field="hypotheses", value=(cells.shape[0], len(objects), ranges_m.size))
    if method not in ("greedy", "exact"):
        raise ConfigError("must be 'greedy' or 'exact'", field="method", value=method)
    refs = np.full(cells.shape[0], np.nan) if reference_ranges_m is None else np.asarray(reference_ranges_m, float).reshape(-1)
    steps = [next_zoom(float(r), current_zoom, config, float(ref)) for r, ref in zip(ranges_m, refs)]
    views: list[ZoomView] = []
    names = np.asarray(objects, dtype=object)
    for level, zoom in sorted(set(steps), key=lambda s: (s[1], s[0])):
        members = np.array([i for i, s in enumerate(steps) if s == (level, zoom)], dtype=np.int64)
        if level == "none":
            centre = ((grid_shape[0] - 1) / 2.0, (grid_shape[1] - 1) / 2.0)
            views.append(ZoomView(level, zoom, 1.0, centre, members, tuple(sorted(set(names[members])))))
            continue
        rel = zoom / current_zoom
        cov = coverage(cells[members], grid_shape, rel, config.margin_cells)
        chosen = greedy_cover(cov) if method == "greedy" else exact_cover(cov)
        left = np.ones(members.size, dtype=bool)
        for loc in chosen:
            hit = cov[loc] & left  # each hypothesis is assigned to the first view covering it
            left &= ~cov[loc]
            covered = members[hit]
            # centre on the middle of the covered hypotheses (they all stay in view: they lie
            # within reach of the chosen cell, so within reach of their bounding box's middle)
            lo, hi = cells[covered].min(axis=0), cells[covered].max(axis=0)
            centre = (float(lo[0] + hi[0]) / 2.0, float(lo[1] + hi[1]) / 2.0)
            views.append(ZoomView(level, zoom, rel, centre, covered, tuple(sorted(set(names[covered])))))
    return views


def cell_to_angles(
    centre_cell: tuple[float, float], grid_shape: tuple[int, int], hfov_rad: float, vfov_rad: float
) -> tuple[float, float]:
    """(pan, tilt) offsets (rad) that centre a pinhole camera on a cell.

    Pan is positive to the left (counter-clockwise seen from above), tilt positive upwards.
    """
    rows, cols = grid_shape
    u = (centre_cell[1] + 0.5) / cols * 2.0 - 1.0
    v = (centre_cell[0] + 0.5) / rows * 2.0 - 1.0
    pan = -np.arctan(u * np.tan(hfov_rad / 2.0))
    tilt = -np.arctan(v * np.tan(vfov_rad / 2.0))
    return float(pan), float(tilt)


def round_robin_views(items: list, limit: int) -> list:
    """At most ``limit`` of the planned views ``items`` (tuples: priority first, the objects they
    look for fifth), round robin over the objects, each object's views by priority: one
    object's look-alikes (a package the colour of the desks) cannot use up the views."""
    per_object: dict[str, list] = {}
    for it in sorted(items, key=lambda q: -q[0]):
        for o in it[4]:
            per_object.setdefault(o, []).append(it)
    order: list = []
    rank = 0
    while len(order) < limit and any(rank < len(v) for v in per_object.values()):
        for o in sorted(per_object):
            if rank < len(per_object[o]) and not any(per_object[o][rank] is x for x in order):
                order.append(per_object[o][rank])
        rank += 1
    return order[:limit]

