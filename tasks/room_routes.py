"""The RatChat protocol's route: two sections, each a first visit then a revisit.

The floor is split into two halves: the rooms the floor's own ``section_1`` route passes
through and the rest when the plan has such a route (``office_small``: north and south),
otherwise the rooms west and east of the middle of its longer side. Section ``s`` drives
to points in every room of its half in turn and back to its first point (the learning
phase, labelled by the teacher), then repeats the tour in the same order (the
recognition phase; the paper's robot was driven along a repeated path) through points
jittered by the seed (0.3 m),
except in one room per section, drawn by the seed, where the second pass strays up to
1.5 m from the first: a different path, as in the paper's room 1. Legs are
clearance-weighted shortest paths on the floor's occupancy grid (doors open at t = 0
passable), so the robot keeps to the middle of corridors and doorways. The revisit's legs
keep within ``detour_jitter_m`` of the first pass (``revisit_band``): a revisit, never
ground the learning phase did not see (unbanded, a detour room's shortest path could
leave the room by another door and drive 12 m of corridor that was never taught).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from sim.floorplan import FloorPlan
from sim.occupancy import OccupancyConfig, OccupancyGrid, build_occupancy
from tasks.errors import TaskError

LEARNING = "learning"
RECOGNITION = "recognition"
PHASES = ("learning_1", "recognition_1", "learning_2", "recognition_2")


@dataclass(frozen=True)
class RouteConfig:
    """How the protocol route is drawn."""

    planning_radius_m: float = 0.3      # robot radius of the planning grid (hard limit)
    preferred_clearance_m: float = 0.9  # legs pay extra for passing closer than this
    clearance_cost: float = 4.0         # extra cost factor at zero slack
    point_clearance_m: float = 0.7      # visit points at least this far from obstacles
    points_per_room: int = 2            # visit points per room on the first pass
    points_per_corridor: int = 1        # visit points per corridor (passing through covers it)
    revisit_jitter_m: float = 0.3       # second-pass points within this of the first-pass ones
    detour_rooms: int = 1               # rooms per section whose second pass strays further
    detour_jitter_m: float = 1.5        # ... with points within this of the first-pass ones
    waypoint_spacing_m: float = 0.5     # legs are resampled to about this spacing
    grid_resolution_m: float = 0.1
    split: str = "auto"                 # "auto", "x" or "y": how the floor is halved
    revisit_band: bool = True           # revisit legs stay within detour_jitter_m of the first pass

    def __post_init__(self) -> None:
        if self.split not in ("auto", "x", "y"):
            raise TaskError("must be 'auto', 'x' or 'y'", field="route.split", value=self.split)
        if int(self.points_per_room) < 1:
            raise TaskError("must be at least 1", field="route.points_per_room",
                            value=self.points_per_room)
        if int(self.detour_rooms) < 0:
            raise TaskError("must be at least 0", field="route.detour_rooms", value=self.detour_rooms)


@dataclass(frozen=True)
class PhaseRoute:
    """One phase's waypoints (metres) and the rooms it drives to."""

    name: str                  # one of PHASES
    section: int               # 1 or 2
    kind: str                  # LEARNING or RECOGNITION
    waypoints: np.ndarray      # (N, 2), starting where the previous phase ended
    rooms: tuple[str, ...]     # rooms whose visit points it drives to, in order
    detours: tuple[str, ...] = ()  # recognition: rooms visited through new points

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())


@dataclass(frozen=True)
class ProtocolRoute:
    phases: tuple[PhaseRoute, ...]
    start: tuple[float, float, float]   # x, y, yaw of the robot at the start
    halves: tuple[tuple[str, ...], tuple[str, ...]]

    @property
    def length(self) -> float:
        return float(sum(p.length for p in self.phases))


# ------------------------------------------------------------------------------ halves

def split_halves(plan: FloorPlan, split: str = "auto") -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The two halves of the floor as room names (see the module docstring)."""
    names = [r.name for r in plan.rooms]
    if split == "auto" and "section_1" in {r.name for r in plan.routes}:
        pts = np.asarray(plan.route("section_1").waypoints, float)
        first = tuple(n for n in dict.fromkeys(plan.rooms_at(pts[:, 0], pts[:, 1]).tolist())
                      if n is not None)
        second = tuple(n for n in names if n not in first)
    else:
        xmin, ymin, xmax, ymax = plan.bounds
        axis = (0 if xmax - xmin >= ymax - ymin else 1) if split == "auto" else "xy".index(split)
        middle = 0.5 * ((xmin, ymin)[axis] + (xmax, ymax)[axis])
        ordered = sorted(plan.rooms, key=lambda r: r.centroid[axis])
        first = tuple(r.name for r in ordered if r.centroid[axis] < middle)
        second = tuple(r.name for r in ordered if r.centroid[axis] >= middle)
    if not first or not second:
        raise TaskError("the floor needs rooms in both halves", file=plan.file, field="rooms",
                        value=names)
    return first, second


# ------------------------------------------------------------------------------- grids

def planning_grid(plan: FloorPlan, config: RouteConfig,
                  obstacles: Sequence[np.ndarray] = ()) -> OccupancyGrid:
    """The floor's occupancy (doors open at t = 0 passable) plus extra obstacle polygons."""
    grid = build_occupancy(plan, OccupancyConfig(resolution=config.grid_resolution_m,
                                                 robot_radius=config.planning_radius_m,
                                                 doors="open", t=0.0))
    if not obstacles:
        return grid
    mask = np.zeros(grid.shape, np.uint8)
    origin = np.asarray(grid.origin)
    pix = [np.round((np.asarray(p) - origin) / grid.resolution - 0.5).astype(np.int32).reshape(-1, 1, 2)
           for p in obstacles]
    cv2.fillPoly(mask, pix, 1)
    return OccupancyGrid(origin=grid.origin, resolution=grid.resolution,
                         obstacles=grid.obstacles | (mask != 0), robot_radius=grid.robot_radius)


class ClearancePlanner:
    """Shortest paths over free cells, each step costing more the closer it is to obstacles."""

    def __init__(self, grid: OccupancyGrid, config: RouteConfig) -> None:
        self.grid = grid
        self.config = config
        free = grid.free
        h, w = free.shape
        self.index = np.full((h, w), -1, dtype=np.int64)
        cells = np.flatnonzero(free)
        self.index.flat[cells] = np.arange(cells.size)
        self.cells = cells
        slack = np.clip(1.0 - grid.clearance / config.preferred_clearance_m, 0.0, 1.0)
        penalty = 1.0 + config.clearance_cost * slack
        rows, cols, weights = [], [], []
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a_r, b_r = slice(0, h - dr), slice(dr, h)
            a_c = slice(max(0, -dc), w - max(0, dc))
            b_c = slice(max(0, dc), w + min(0, dc))
            both = free[a_r, a_c] & free[b_r, b_c]
            if dr and dc:
                both &= free[b_r, a_c] & free[a_r, b_c]
            step = grid.resolution * (math.sqrt(2.0) if dr and dc else 1.0)
            cost = 0.5 * (penalty[a_r, a_c] + penalty[b_r, b_c]) * step
            rows.append(self.index[a_r, a_c][both])
            cols.append(self.index[b_r, b_c][both])
            weights.append(cost[both])
        n = cells.size
        self.graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(n, n)).tocsr()

    def _node(self, p: np.ndarray, what: str) -> int:
        r, c = self.grid.world_to_cell(p[0], p[1])
        node = int(self.index[r, c])
        if node < 0:
            raise TaskError("point is not in the robot's free space", field=what,
                            value=[float(p[0]), float(p[1])])
        return node

    def path(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Cell-centre polyline from a to b (ends replaced by a and b), resampled."""
        ia, ib = self._node(a, "start"), self._node(b, "goal")
        dist, pred = dijkstra(self.graph, directed=False, indices=ia, return_predecessors=True)
        if not np.isfinite(dist[ib]):
            raise TaskError("goal is unreachable from start", field="goal",
                            value=[float(b[0]), float(b[1])])
        chain = [ib]
        while chain[-1] != ia:
            chain.append(int(pred[chain[-1]]))
        rr, cc = np.unravel_index(self.cells[np.asarray(chain[::-1])], self.grid.shape)
        x, y = self.grid.cell_to_world(rr, cc)
        pts = np.column_stack([x, y])
        pts[0], pts[-1] = a, b
        return _resample(pts, self.config.waypoint_spacing_m)


def _resample(pts: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline about ``spacing`` apart, both ends kept."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-9:
        return pts[[0, -1]]
    n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])


# ------------------------------------------------------------------------------ points

def _room_cells(plan: FloorPlan, grid: OccupancyGrid, clearance: float) -> dict[str, np.ndarray]:
    """World points of cells inside each room, on the main drivable floor, with clearance."""
    rows, cols = np.nonzero(grid.free & (grid.clearance >= clearance))
    main = grid.labels[rows, cols]
    if main.size:
        keep = main == np.bincount(main).argmax()
        rows, cols = rows[keep], cols[keep]
    x, y = grid.cell_to_world(rows, cols)
    room_idx = plan.room_index_at(x, y)
    return {room.name: np.column_stack([x[room_idx == i], y[room_idx == i]])
            for i, room in enumerate(plan.rooms)}


def _spread_points(cells: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points among ``cells``: the first at random, then (noisy) farthest-point picks."""
    chosen = [cells[rng.integers(len(cells))]]
    dist = np.linalg.norm(cells - chosen[0], axis=1)
    for _ in range(n - 1):
        nxt = cells[int(np.argmax(dist * rng.uniform(0.7, 1.0, len(dist))))]
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(cells - nxt, axis=1))
    return np.array(chosen)


def _jittered(cells: np.ndarray, anchors: np.ndarray, radius: float,
              rng: np.random.Generator) -> np.ndarray:
    """For each anchor a random cell within ``radius`` of it (the nearest cell if none)."""
    out = []
    for anchor in anchors:
        d = np.linalg.norm(cells - anchor, axis=1)
        near = np.flatnonzero(d <= radius)
        out.append(cells[rng.choice(near)] if near.size else cells[int(np.argmin(d))])
    return np.array(out)


def _order_from(start: np.ndarray, names: Sequence[str], centroids: dict) -> list[str]:
    """Greedy nearest-room order starting from ``start``."""
    left, order, here = list(names), [], np.asarray(start, float)
    while left:
        nxt = min(left, key=lambda n: float(np.hypot(*(np.asarray(centroids[n]) - here))))
        order.append(nxt)
        left.remove(nxt)
        here = np.asarray(centroids[nxt])
    return order


def plan_protocol_route(plan: FloorPlan, rng: np.random.Generator, config: RouteConfig | None = None,
                        obstacles: Sequence[np.ndarray] = ()) -> ProtocolRoute:
    """Draw the two-section learning / recognition route for ``plan`` from ``rng``.

    ``obstacles``: extra footprints (polygons) the route must avoid, e.g. open door leaves.
    """
    cfg = config or RouteConfig()
    grid = planning_grid(plan, cfg, obstacles)
    planner = ClearancePlanner(grid, cfg)
    cells = _room_cells(plan, grid, cfg.point_clearance_m)
    halves = split_halves(plan, cfg.split)
    for half in halves:
        for name in half:
            if len(cells[name]) == 0:
                raise TaskError("room has no drivable point with the required clearance",
                                file=plan.file, field="rooms", value=name)
    centroids = {r.name: r.centroid for r in plan.rooms}
    counts = {r.name: max(1, cfg.points_per_corridor if r.kind == "corridor" else cfg.points_per_room)
              for r in plan.rooms}
    first_room = cells[halves[0][0]]
    here = first_room[rng.integers(len(first_room))]
    phases = []
    for section, half in enumerate(halves, start=1):
        order = _order_from(here, half, centroids)
        visits = {n: _spread_points(cells[n], counts[n], rng) for n in order}
        first_pass = [p for n in order for p in visits[n]]
        # the first visit closes its loop, so the revisit's way back is not new ground
        learn = _chain(planner, [here] + first_pass + [first_pass[0]])
        here = learn[-1]
        detours = set(rng.permutation(order)[:cfg.detour_rooms].tolist())
        revisits = [p for n in order for p in
                    _jittered(cells[n], visits[n],
                              cfg.detour_jitter_m if n in detours else cfg.revisit_jitter_m, rng)]
        revisit_planner = ClearancePlanner(near_path_grid(grid, learn, cfg), cfg) if cfg.revisit_band else planner
        recog = _chain(revisit_planner, [here] + revisits)
        here = recog[-1]
        phases.append(PhaseRoute(f"learning_{section}", section, LEARNING, learn, tuple(order)))
        phases.append(PhaseRoute(f"recognition_{section}", section, RECOGNITION, recog, tuple(order),
                                 detours=tuple(n for n in order if n in detours)))
    first_leg = phases[0].waypoints
    heading = math.atan2(*(first_leg[1] - first_leg[0])[::-1]) if len(first_leg) > 1 else 0.0
    start = (float(first_leg[0][0]), float(first_leg[0][1]), float(heading))
    return ProtocolRoute(phases=tuple(phases), start=start, halves=halves)


def near_path_grid(grid: OccupancyGrid, path: np.ndarray, config: RouteConfig) -> OccupancyGrid:
    """``grid`` with every cell farther than ``detour_jitter_m`` (robot centre) from ``path`` blocked."""
    mask = np.zeros(grid.shape, np.uint8)
    pix = np.round((np.asarray(path, float) - np.asarray(grid.origin)) / grid.resolution - 0.5)
    cv2.polylines(mask, [pix.astype(np.int32).reshape(-1, 1, 2)], False, 1)
    dist = cv2.distanceTransform((mask == 0).astype(np.uint8), cv2.DIST_L2, 5) * grid.resolution
    # blocked cells count as obstacles, so the centre's limit is the band less the robot radius
    band = config.detour_jitter_m + grid.robot_radius + 2.0 * grid.resolution
    return OccupancyGrid(origin=grid.origin, resolution=grid.resolution,
                         obstacles=grid.obstacles | (dist > band), robot_radius=grid.robot_radius)


def _chain(planner: ClearancePlanner, points: list[np.ndarray]) -> np.ndarray:
    """Legs through ``points`` in order, joined into one polyline."""
    legs = [np.asarray(points[0], float)[None]]
    for a, b in zip(points[:-1], points[1:]):
        legs.append(planner.path(np.asarray(a, float), np.asarray(b, float))[1:])
    return np.vstack(legs)
