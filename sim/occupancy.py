"""Occupancy grid of a floor plan: free space, clearance, connectivity, geodesic paths.

The grid covers the plan's bounds at a few centimetres a cell. A cell is an obstacle if
it is outside every room polygon, inside a solid wall piece (door openings cut out for
the doors selected) or inside a furniture footprint. Clearance is the Euclidean distance
to the nearest obstacle (scipy.ndimage EDT); the robot's free space is clearance >=
its radius. Row ``i`` is y = origin_y + (i + 0.5) * resolution (y up), column ``j`` is x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, Sequence

import cv2
import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from sim.errors import FloorPlanError
from sim.geometry import box_corners, points_in_polygon

if TYPE_CHECKING:
    from sim.floorplan import FloorPlan, ValidationConfig

_SHIFT = 4  # cv2.fillPoly sub-pixel bits


@dataclass(frozen=True)
class OccupancyConfig:
    """How a grid is built: cell size, robot radius, which doors are passable, margin."""

    resolution: float = 0.05
    robot_radius: float = 0.25
    doors: str = "ever_open"  # "ever_open", "open" (at time t), "all" (every door passable), "none"
    t: float = 0.0
    include_furniture: bool = True
    margin: float = 0.5  # metres of (obstacle) border around the plan bounds


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Obstacle raster plus derived clearance, robot free space and components."""

    origin: tuple[float, float]
    resolution: float
    obstacles: np.ndarray  # bool (H, W)
    robot_radius: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacles.shape  # type: ignore[return-value]

    @cached_property
    def clearance(self) -> np.ndarray:
        """Metres from each cell centre to the nearest obstacle boundary (0 in obstacles)."""
        edt = ndimage.distance_transform_edt(~self.obstacles)
        return np.clip(edt - 0.5, 0.0, None) * self.resolution

    @cached_property
    def free(self) -> np.ndarray:
        """Cells where the robot's centre can be: clearance >= robot radius."""
        return self.clearance >= self.robot_radius

    @cached_property
    def labels(self) -> np.ndarray:
        """8-connected components of ``free`` (0 = not free, 1.. = component id)."""
        lab, _ = ndimage.label(self.free, structure=np.ones((3, 3), bool))
        return lab

    @cached_property
    def n_components(self) -> int:
        return int(self.labels.max())

    # -- coordinates -----------------------------------------------------------------

    def world_to_cell(self, xs: Any, ys: Any) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of world points, clipped to the grid."""
        h, w = self.shape
        cols = np.floor((np.asarray(xs, float) - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((np.asarray(ys, float) - self.origin[1]) / self.resolution).astype(np.int64)
        return np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)

    def cell_to_world(self, rows: Any, cols: Any) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of cell centres."""
        x = self.origin[0] + (np.asarray(cols, float) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(rows, float) + 0.5) * self.resolution
        return x, y

    def inside(self, xs: Any, ys: Any) -> np.ndarray:
        """Which points lie within the grid's extent."""
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        h, w = self.shape
        return ((xs >= self.origin[0]) & (xs < self.origin[0] + w * self.resolution)
                & (ys >= self.origin[1]) & (ys < self.origin[1] + h * self.resolution))

    # -- queries ---------------------------------------------------------------------

    def clearance_at(self, xs: Any, ys: Any) -> np.ndarray:
        r, c = self.world_to_cell(xs, ys)
        return np.where(self.inside(xs, ys), self.clearance[r, c], 0.0)

    def is_free(self, xs: Any, ys: Any) -> np.ndarray:
        r, c = self.world_to_cell(xs, ys)
        return self.inside(xs, ys) & self.free[r, c]

    def component_at(self, xs: Any, ys: Any) -> np.ndarray:
        """Component id of each point (0 where not free)."""
        r, c = self.world_to_cell(xs, ys)
        return np.where(self.inside(xs, ys), self.labels[r, c], 0)

    def component_near(self, xs: Any, ys: Any, radius: float = 0.1) -> np.ndarray:
        """Component id of the free cell nearest each point within ``radius`` (0 if none)."""
        xs = np.atleast_1d(np.asarray(xs, float))
        ys = np.atleast_1d(np.asarray(ys, float))
        k = max(1, int(math.ceil(radius / self.resolution)))
        off = np.arange(-k, k + 1)
        dr, dc = np.meshgrid(off, off, indexing="ij")
        order = np.argsort((dr * dr + dc * dc).ravel(), kind="stable")
        dr, dc = dr.ravel()[order], dc.ravel()[order]
        r, c = self.world_to_cell(xs, ys)
        h, w = self.shape
        rr = np.clip(r[:, None] + dr[None, :], 0, h - 1)
        cc = np.clip(c[:, None] + dc[None, :], 0, w - 1)
        labs = np.where(self.inside(xs, ys)[:, None], self.labels[rr, cc], 0)
        first = np.argmax(labs > 0, axis=1)
        return labs[np.arange(len(xs)), first]

    def connected(self, a: Sequence[float], b: Sequence[float]) -> bool:
        """True if the robot can drive from a to b (both free, same component)."""
        ca, cb = self.component_at([a[0], b[0]], [a[1], b[1]])
        return bool(ca != 0 and ca == cb)

    def segment_samples(self, a: Sequence[float], b: Sequence[float]) -> np.ndarray:
        """Points along a-b every half cell, (N, 2)."""
        n = max(2, int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / (self.resolution / 2))) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return np.asarray(a, float) * (1 - t) + np.asarray(b, float) * t

    def first_blocked(self, a: Sequence[float], b: Sequence[float]) -> tuple[float, float] | None:
        """The first point on segment a-b where the robot does not fit, or None if clear."""
        p = self.segment_samples(a, b)
        ok = self.is_free(p[:, 0], p[:, 1])
        if ok.all():
            return None
        k = int(np.argmin(ok))
        return float(p[k, 0]), float(p[k, 1])

    def segment_free(self, a: Sequence[float], b: Sequence[float]) -> bool:
        return self.first_blocked(a, b) is None

    # -- geodesic distances ------------------------------------------------------------

    @cached_property
    def _graph(self) -> tuple[Any, np.ndarray]:
        """Sparse 8-connected graph over free cells (no corner cutting) and the cell index map."""
        free = self.free
        h, w = free.shape
        index = np.full((h, w), -1, dtype=np.int64)
        cells = np.flatnonzero(free)
        index.flat[cells] = np.arange(cells.size)
        rows, cols, wts = [], [], []
        res = self.resolution
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r0 = slice(0, h - dr)
            r1 = slice(dr, h)
            c0 = slice(max(0, -dc), w - max(0, dc))
            c1 = slice(max(0, dc), w + min(0, dc) if dc < 0 else w)
            both = free[r0, c0] & free[r1, c1]
            if dr and dc:  # diagonal: both orthogonal neighbours must be free too
                both &= free[r1, c0] & free[r0, c1]
            a = index[r0, c0][both]
            b = index[r1, c1][both]
            rows.append(a)
            cols.append(b)
            wts.append(np.full(a.size, res * (math.sqrt(2.0) if dr and dc else 1.0)))
        n = cells.size
        g = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
        return g, index

    def _source_index(self, p: Sequence[float], what: str) -> int:
        r, c = self.world_to_cell(p[0], p[1])
        idx = int(self._graph[1][r, c]) if bool(self.inside(p[0], p[1])) else -1
        if idx < 0:
            raise FloorPlanError("point is not in the robot's free space", field=what, value=[float(p[0]), float(p[1])])
        return idx

    def geodesic_distance(self, source: Sequence[float]) -> np.ndarray:
        """(H, W) metres of the shortest drivable path from ``source`` to every cell (inf if none)."""
        g, index = self._graph
        d = dijkstra(g, directed=False, indices=self._source_index(source, "source"))
        out = np.full(self.shape, np.inf)
        ok = index >= 0
        out[ok] = d[index[ok]]
        return out

    def shortest_path(self, a: Sequence[float], b: Sequence[float], simplify: bool = True) -> tuple[np.ndarray, float]:
        """Shortest drivable path a->b as (N, 2) world points and its length in metres.

        Raises FloorPlanError if either end is not free or b is unreachable from a. With
        ``simplify`` the cell chain is reduced to the points where line of sight breaks.
        """
        g, index = self._graph
        ia = self._source_index(a, "start")
        ib = self._source_index(b, "goal")
        dist, pred = dijkstra(g, directed=False, indices=ia, return_predecessors=True)
        if not np.isfinite(dist[ib]):
            raise FloorPlanError("goal is unreachable from start", field="goal", value=[float(b[0]), float(b[1])])
        chain = [ib]
        while chain[-1] != ia:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        cells = np.flatnonzero(self.free)[np.asarray(chain)]
        rr, cc = np.unravel_index(cells, self.shape)
        x, y = self.cell_to_world(rr, cc)
        pts = np.column_stack([x, y])
        pts[0] = a
        pts[-1] = b
        if simplify and len(pts) > 2:
            pts = self._simplify(pts)
        return pts, float(dist[ib])

    def _simplify(self, pts: np.ndarray) -> np.ndarray:
        """Greedy line-of-sight shortcutting of a cell chain (keeps the path drivable)."""
        keep = [0]
        i = 0
        n = len(pts)
        while i < n - 1:
            lo, hi = i + 1, n - 1
            # largest j with a clear straight segment i->j (binary search over a monotone-ish test)
            best = lo
            while lo <= hi:
                mid = (lo + hi) // 2
                if self.segment_free(pts[i], pts[mid]):
                    best = mid
                    lo = mid + 1
                else:
                    hi = mid - 1
            keep.append(best)
            i = best
        return pts[keep]


def _fill(mask: np.ndarray, polys: list[np.ndarray], origin: tuple[float, float], res: float) -> None:
    """Rasterise world polygons into ``mask`` (cell centres inside are set)."""
    if not polys:
        return
    scale = float(1 << _SHIFT)
    pix = [np.round(((p - np.asarray(origin)) / res - 0.5) * scale).astype(np.int32).reshape(-1, 1, 2) for p in polys]
    img = mask.view(np.uint8)
    cv2.fillPoly(img, pix, 1, lineType=cv2.LINE_8, shift=_SHIFT)


def _fill_rects(mask: np.ndarray, rects: np.ndarray, origin: tuple[float, float], res: float) -> None:
    """Set the cells whose centres lie inside rotated rectangles (x, y, yaw, half_x, half_y)."""
    h, w = mask.shape
    for x, y, yaw, hx, hy in rects:
        c, s = math.cos(yaw), math.sin(yaw)
        ex, ey = abs(c) * hx + abs(s) * hy, abs(s) * hx + abs(c) * hy  # bounding half extents
        c0 = max(0, int(math.floor((x - ex - origin[0]) / res - 0.5)))
        c1 = min(w - 1, int(math.ceil((x + ex - origin[0]) / res - 0.5)))
        r0 = max(0, int(math.floor((y - ey - origin[1]) / res - 0.5)))
        r1 = min(h - 1, int(math.ceil((y + ey - origin[1]) / res - 0.5)))
        if c1 < c0 or r1 < r0:
            continue
        cx = origin[0] + (np.arange(c0, c1 + 1) + 0.5) * res - x
        cy = origin[1] + (np.arange(r0, r1 + 1) + 0.5) * res - y
        lx = np.abs(c * cx[None, :] + s * cy[:, None])
        ly = np.abs(-s * cx[None, :] + c * cy[:, None])
        mask[r0:r1 + 1, c0:c1 + 1] |= (lx <= hx + 1e-9) & (ly <= hy + 1e-9)


def build_occupancy(plan: FloorPlan, config: OccupancyConfig | None = None) -> OccupancyGrid:
    """Rasterise a plan into an OccupancyGrid."""
    cfg = config or OccupancyConfig()
    res = cfg.resolution
    xmin, ymin, xmax, ymax = plan.bounds
    ox, oy = xmin - cfg.margin, ymin - cfg.margin
    w = int(math.ceil((xmax + cfg.margin - ox) / res))
    h = int(math.ceil((ymax + cfg.margin - oy) / res))
    inside = np.zeros((h, w), np.uint8)
    _fill(inside, [r.vertices for r in plan.rooms], (ox, oy), res)
    blocked = np.zeros((h, w), bool)
    if cfg.doors == "none":
        boxes = plan.wall_segments_with_gaps(which="ever_open")
        boxes = [b for b in boxes if b.center[2] - b.half_size[2] <= 1e-9]
        boxes += [b for _, b in plan.door_gaps()]
    else:
        boxes = plan.wall_segments_with_gaps(which=cfg.doors, t=cfg.t)
        boxes = [b for b in boxes if b.center[2] - b.half_size[2] <= 1e-9]  # lintels do not block
    rects = [(b.center[0], b.center[1], b.yaw, b.half_size[0], b.half_size[1]) for b in boxes]
    if cfg.include_furniture:
        rects += [(f.x, f.y, f.theta, f.size[0] / 2, f.size[1] / 2) for f in plan.furniture]
    _fill_rects(blocked, np.asarray(rects, float).reshape(-1, 5), (ox, oy), res)
    obstacles = (inside == 0) | blocked
    return OccupancyGrid(origin=(ox, oy), resolution=res, obstacles=obstacles, robot_radius=cfg.robot_radius)


def room_raster(plan: FloorPlan, grid: OccupancyGrid) -> np.ndarray:
    """(H, W) int16: index into ``plan.rooms`` of each cell's room (-1 outside), earlier rooms
    winning where polygons share an edge, like ``FloorPlan.room_index_at``."""
    out = np.full(grid.shape, -1, np.int16)
    layer = np.zeros(grid.shape, np.uint8)
    for i in range(len(plan.rooms) - 1, -1, -1):
        layer[:] = 0
        _fill(layer, [plan.rooms[i].vertices], grid.origin, grid.resolution)
        out[layer != 0] = i
    return out


def rooms_overlap(plan: FloorPlan, grid: OccupancyGrid) -> tuple[int, int] | None:
    """The first pair of rooms whose polygons overlap by more than a shared edge, or None."""
    count = np.zeros(grid.shape, np.uint8)
    masks = []
    for r in plan.rooms:
        layer = np.zeros(grid.shape, np.uint8)
        _fill(layer, [r.vertices], grid.origin, grid.resolution)
        masks.append(layer.astype(bool))
        count += layer
    both = ndimage.binary_erosion(count > 1, structure=np.ones((3, 3), bool))
    if not both.any():
        return None
    for i in range(len(masks)):
        for j in range(i + 1, len(masks)):
            if (ndimage.binary_erosion(masks[i] & masks[j], structure=np.ones((3, 3), bool))).any():
                return i, j
    return None


def _obstacle_rects(plan: FloorPlan, doors: str = "ever_open") -> tuple[list[str], np.ndarray]:
    """Names and (x, y, yaw, half_x, half_y) of every solid wall piece and furniture box."""
    names, rects = [], []
    for bx in plan.wall_segments_with_gaps(which=doors):
        if bx.center[2] - bx.half_size[2] <= 1e-9:
            names.append(f"wall {bx.wall!r}")
            rects.append((bx.center[0], bx.center[1], bx.yaw, bx.half_size[0], bx.half_size[1]))
    for f in plan.furniture:
        names.append(f"furniture {f.id!r}")
        rects.append((f.x, f.y, f.theta, f.size[0] / 2, f.size[1] / 2))
    return names, np.asarray(rects, float).reshape(-1, 5)


def _rect_distances(xs: np.ndarray, ys: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(N, M) exact distances from N points to M rotated rectangles (0 inside)."""
    dx = xs[:, None] - r[None, :, 0]
    dy = ys[:, None] - r[None, :, 1]
    c, s = np.cos(r[:, 2]), np.sin(r[:, 2])
    lx = np.abs(c * dx + s * dy) - r[:, 3]
    ly = np.abs(-s * dx + c * dy) - r[:, 4]
    return np.hypot(np.clip(lx, 0, None), np.clip(ly, 0, None))


def obstacle_distance(plan: FloorPlan, xs: Any, ys: Any, doors: str = "ever_open") -> np.ndarray:
    """Exact distance (no grid) from each point to the nearest solid wall piece or furniture box.

    ``doors`` selects which door openings are cut from the walls, as in
    ``FloorPlan.wall_segments_with_gaps``. The outside of the rooms is not an obstacle here.
    """
    xs = np.atleast_1d(np.asarray(xs, float)).ravel()
    ys = np.atleast_1d(np.asarray(ys, float)).ravel()
    _, r = _obstacle_rects(plan, doors)
    if r.shape[0] == 0:
        return np.full(xs.shape, np.inf)
    out = np.empty(xs.shape)
    for k in range(0, xs.size, 4096):  # bounded memory for long point lists
        out[k:k + 4096] = _rect_distances(xs[k:k + 4096], ys[k:k + 4096], r).min(axis=1)
    return out


def nearest_obstacle(plan: FloorPlan, x: float, y: float) -> tuple[str, float]:
    """The wall piece or furniture item nearest to (x, y) and its exact distance (0 inside)."""
    names, r = _obstacle_rects(plan, "all")
    if r.shape[0] == 0:
        return "", math.inf
    d = _rect_distances(np.array([x], float), np.array([y], float), r)[0]
    k = int(np.argmin(d))
    return names[k], float(d[k])


def nearest_wall(plan: FloorPlan, wall_rects: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> str:
    """Name of the wall piece nearest to any of the points (for messages)."""
    names = [f"wall {b.wall!r}" for b in plan.wall_segments_with_gaps(which="all") if b.center[2] - b.half_size[2] <= 1e-9]
    d = _rect_distances(np.asarray(xs, float), np.asarray(ys, float), wall_rects).min(axis=0)
    return names[int(np.argmin(d))]


def _what_is_at(plan: FloorPlan, x: float, y: float) -> str:
    """Describe what solid thing (if any) contains the point, for error messages."""

    for b in plan.wall_segments_with_gaps(which="all"):
        if b.center[2] - b.half_size[2] > 1e-9:
            continue
        poly = box_corners(b.center[0], b.center[1], b.yaw, 2 * b.half_size[0], 2 * b.half_size[1])
        if bool(points_in_polygon(np.array(x), np.array(y), poly)):
            return f"inside wall {b.wall!r}"
    for f in plan.furniture:
        if bool(points_in_polygon(np.array(x), np.array(y), f.corners())):
            return f"inside furniture {f.id!r}"
    if plan.room_at(x, y) is None:
        return "outside every room"
    return ""


def _route_samples(route: Any, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along every segment of a route at most ``step`` apart, and their segment index."""
    seg = route.segments
    lens = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    counts = np.maximum(2, np.ceil(lens / step).astype(int) + 1)
    seg_id = np.repeat(np.arange(len(seg)), counts)
    t = np.concatenate([np.linspace(0.0, 1.0, n) for n in counts])[:, None]
    return seg[seg_id, 0] * (1 - t) + seg[seg_id, 1] * t, seg_id


def check_drivable(plan: FloorPlan, config: ValidationConfig) -> OccupancyGrid:
    """Raise FloorPlanError unless every place and route waypoint is clear and reachable
    and every route segment is drivable by the robot; returns the grid it checked with.

    Doors that are ever open count as passable.
    """
    cfg = config
    grid = build_occupancy(plan, OccupancyConfig(resolution=cfg.resolution, robot_radius=cfg.robot_radius))
    file = plan.file
    pair = rooms_overlap(plan, grid)
    if pair is not None:
        i, j = pair
        raise FloorPlanError(f"room polygon overlaps room {plan.rooms[i].name!r}", file=file,
                             field=f"rooms[{j}].polygon", value=[list(p) for p in plan.rooms[j].polygon])
    points: list[tuple[str, float, float, float]] = []  # field, x, y, required clearance
    for i, p in enumerate(plan.places):
        points.append((f"places[{i}].pose", p.x, p.y, cfg.place_clearance))
    for i, r in enumerate(plan.routes):
        for j, (x, y) in enumerate(r.waypoints):
            points.append((f"routes[{i}].waypoints[{j}]", x, y, cfg.waypoint_clearance))
    if not points:
        return grid
    xs = np.array([p[1] for p in points])
    ys = np.array([p[2] for p in points])
    clear = obstacle_distance(plan, xs, ys)  # exact, not rounded to the grid
    outside = plan.room_index_at(xs, ys) < 0
    for (fld, x, y, need), c, out in zip(points, clear, outside):
        if c <= 0 or out:
            what = _what_is_at(plan, x, y) or "inside an obstacle"
            raise FloorPlanError(f"point is {what}", file=file, field=fld, value=[x, y])
        if c < need - 1e-9:
            name, _ = nearest_obstacle(plan, x, y)
            raise FloorPlanError(f"too close to walls or furniture: clearance {c:.2f} m < {need:.2f} m"
                                 + (f" (nearest: {name})" if name else ""), file=file, field=fld, value=[x, y])
    comp = grid.component_near(xs, ys, radius=2 * grid.resolution)
    ids, counts = np.unique(comp[comp > 0], return_counts=True)
    main = int(ids[np.argmax(counts)]) if ids.size else 0
    for (fld, x, y, _), c in zip(points, comp):
        if c != main:
            raise FloorPlanError("unreachable: not connected to the rest of the plan's places and routes",
                                 file=file, field=fld, value=[x, y])
    # furniture stands inside the rooms and clear of the walls; lights hang inside the rooms
    _, wall_rects = _obstacle_rects(plan.with_changes(furniture=()), "all")
    if plan.furniture and wall_rects.shape[0]:
        min_t = min(w.thickness for w in plan.walls)
        # footprint samples closer together than the thinnest wall, so none slips between them
        def aabb(r: np.ndarray) -> np.ndarray:
            ex = np.abs(np.cos(r[:, 2])) * r[:, 3] + np.abs(np.sin(r[:, 2])) * r[:, 4]
            ey = np.abs(np.sin(r[:, 2])) * r[:, 3] + np.abs(np.cos(r[:, 2])) * r[:, 4]
            return np.column_stack([r[:, 0] - ex, r[:, 1] - ey, r[:, 0] + ex, r[:, 1] + ey])

        fr = np.array([(f.x, f.y, f.theta, f.size[0] / 2, f.size[1] / 2) for f in plan.furniture], float)
        fa, wa = aabb(fr), aabb(wall_rects)
        touching = ((fa[:, None, 0] < wa[None, :, 2]) & (fa[:, None, 2] > wa[None, :, 0])
                    & (fa[:, None, 1] < wa[None, :, 3]) & (fa[:, None, 3] > wa[None, :, 1])).any(axis=1)
        sx, sy, owner = [np.zeros(0)], [np.zeros(0)], [np.zeros(0, int)]
        for k in np.flatnonzero(touching):  # only pieces whose bounding box meets a wall's
            f = plan.furniture[int(k)]
            nu = int(math.ceil(f.size[0] / min_t)) + 1
            nv = int(math.ceil(f.size[1] / min_t)) + 1
            gu, gv = (a.ravel() for a in np.meshgrid(np.linspace(-0.5, 0.5, nu) * (1 - 1e-3),
                                                     np.linspace(-0.5, 0.5, nv) * (1 - 1e-3)))
            c, s_ = math.cos(f.theta), math.sin(f.theta)
            sx.append(f.x + gu * f.size[0] * c - gv * f.size[1] * s_)
            sy.append(f.y + gu * f.size[0] * s_ + gv * f.size[1] * c)
            owner.append(np.full(gu.size, k))
        px, py, own = np.concatenate(sx), np.concatenate(sy), np.concatenate(owner)
        hit = np.zeros(px.size, bool)
        for k0 in range(0, px.size, 4096):
            hit[k0:k0 + 4096] = _rect_distances(px[k0:k0 + 4096], py[k0:k0 + 4096], wall_rects).min(axis=1) <= 0
        outside = plan.room_index_at(np.array([f.x for f in plan.furniture]), np.array([f.y for f in plan.furniture])) < 0
        bad = sorted(set(np.flatnonzero(outside).tolist()) | set(own[hit].tolist()))
        if bad:
            k = bad[0]
            f = plan.furniture[k]
            mine = own == k
            what = "outside every room" if outside[k] else f"overlapping {nearest_wall(plan, wall_rects, px[mine], py[mine])}"
            raise FloorPlanError(f"furniture stands {what}", file=file, field=f"furniture[{k}].pose",
                                 value=[f.x, f.y, f.theta])
    for k, light in enumerate(plan.lights):
        if plan.room_index_at(light.x, light.y) < 0 or not 0 < light.z <= plan.ceiling_height:
            raise FloorPlanError(f"light must hang inside a room below the ceiling ({plan.ceiling_height} m)",
                                 file=file, field=f"lights[{k}].position", value=[light.x, light.y, light.z])

    # people walk their paths without passing through walls or furniture
    for i, person in enumerate(plan.people):
        class _Path:  # the route-sampling helper wants .segments
            segments = np.stack([np.asarray(person.path[:-1] if not person.loop else person.path, float),
                                 np.asarray(person.path[1:] if not person.loop else person.path[1:] + person.path[:1],
                                            float)], axis=1)
        pts, seg_id = _route_samples(_Path, grid.resolution / 2)
        d = obstacle_distance(plan, pts[:, 0], pts[:, 1])
        bad = (d < person.radius) | (plan.room_index_at(pts[:, 0], pts[:, 1]) < 0)
        if bad.any():
            k = int(np.argmax(bad))
            j = int(seg_id[k])
            name, dist = nearest_obstacle(plan, float(pts[k, 0]), float(pts[k, 1]))
            what = _what_is_at(plan, *pts[k]) or f"{dist:.2f} m from {name}, less than the person's radius"
            raise FloorPlanError(f"person's path runs into an obstacle at ({pts[k, 0]:.2f}, {pts[k, 1]:.2f}): {what}",
                                 file=file, field=f"people[{i}].path[{j}]", value=list(person.path[j]))

    # movable furniture may be displaced between episodes: keep it clear of every route
    movable = [(k, f) for k, f in enumerate(plan.furniture) if f.movable]
    if movable and plan.routes:
        mr = np.array([(f.x, f.y, f.theta, f.size[0] / 2, f.size[1] / 2) for _, f in movable], float)
        need = cfg.robot_radius + cfg.movable_margin
        for i, r in enumerate(plan.routes):
            samples = _route_samples(r, grid.resolution)[0]
            # only samples the grid puts near some obstacle can be near a movable piece
            samples = samples[grid.clearance_at(samples[:, 0], samples[:, 1]) < need + 2 * grid.resolution]
            near = np.full(len(movable), np.inf)
            for k in range(0, len(samples), 4096):
                near = np.minimum(near, _rect_distances(samples[k:k + 4096, 0], samples[k:k + 4096, 1], mr).min(axis=0))
            bad = np.flatnonzero(near < need - 1e-9)
            if bad.size:
                k, f = movable[int(bad[0])]
                raise FloorPlanError(f"movable furniture is {near[bad[0]]:.2f} m from route {r.name!r}; it may be "
                                     f"displaced, so keep >= {need:.2f} m (or make it not movable)", file=file,
                                     field=f"furniture[{k}].pose", value=[f.x, f.y, f.theta])

    # segments: dense samples; the grid clears most of them, the rest get the exact test
    step = grid.resolution / 4
    margin = 2 * grid.resolution  # grid clearance error bound (half a cell + point offset, doubled)
    for i, r in enumerate(plan.routes):
        pts, seg_id = _route_samples(r, step)
        bad = np.zeros(len(pts), bool)
        cand = np.flatnonzero(grid.clearance_at(pts[:, 0], pts[:, 1]) < cfg.robot_radius + margin)
        if cand.size:
            d = obstacle_distance(plan, pts[cand, 0], pts[cand, 1])
            out = plan.room_index_at(pts[cand, 0], pts[cand, 1]) < 0
            bad[cand] = (d < cfg.robot_radius) | out
        if bad.any():
            first = int(np.argmax(bad))
            j = int(seg_id[first])
            hx, hy = (float(v) for v in pts[first])
            k = (j + 1) % len(r.waypoints)
            what = _what_is_at(plan, hx, hy)
            if not what:
                name, dist = nearest_obstacle(plan, hx, hy)
                what = f"{dist:.2f} m from {name}" if name else "outside the rooms"
            raise FloorPlanError(
                f"segment to waypoint {k} is not drivable by a robot of radius {cfg.robot_radius} m: "
                f"blocked at ({hx:.2f}, {hy:.2f}), {what}",
                file=file, field=f"routes[{i}].waypoints[{j}]", value=list(r.waypoints[j]))
    return grid


def room_connectivity(plan: FloorPlan, grid: OccupancyGrid | None = None) -> dict[str, int]:
    """Component id (0 = none) of the largest free area in each room: equal ids mean the
    robot can drive between those rooms."""
    grid = grid or build_occupancy(plan)
    room_idx = room_raster(plan, grid)
    out = {}
    for i, r in enumerate(plan.rooms):
        labs = grid.labels[(room_idx == i) & grid.free]
        if labs.size == 0:
            out[r.name] = 0
        else:
            vals, counts = np.unique(labs, return_counts=True)
            out[r.name] = int(vals[np.argmax(counts)])
    return out


__all__ = ["OccupancyConfig", "OccupancyGrid", "build_occupancy", "check_drivable", "room_connectivity", "room_raster",
           "rooms_overlap", "obstacle_distance", "nearest_obstacle"]
