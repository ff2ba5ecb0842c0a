"""Route utilities: densifying, the rooms a route passes through, and seeded variation of
an explore-then-revisit route's second pass (the RatChat paper's room 1, where the
second pass took a different path)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sim.errors import FloorPlanError
from sim.floorplan import FloorPlan, Route, ValidationConfig
from sim.occupancy import OccupancyConfig, OccupancyGrid, build_occupancy


@dataclass(frozen=True)
class RevisitVariation:
    """How far a revisit waypoint may move and which ones may."""

    max_offset: float = 1.2  # metres
    tries: int = 40  # random offsets tried per waypoint before it stays put
    rooms: tuple[str, ...] | None = None  # rooms whose waypoints move (None: every non-corridor room)
    door_margin: float = 1.2  # waypoints this close to a door centre stay put (they line up a doorway)


def densify(points: np.ndarray, step: float = 0.05) -> np.ndarray:
    """Points along a polyline every ``step`` metres or less, ends included, (N, 2)."""
    points = np.asarray(points, float)
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a * (1 - t) + b * t)
    return np.vstack(out)


def room_sequence(plan: FloorPlan, route: Route, step: float = 0.05) -> list[tuple[str | None, float, float]]:
    """(room, start distance, end distance) for each stretch of the route in one room."""
    pts = densify(route.points, step)
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    idx = plan.room_index_at(pts[:, 0], pts[:, 1])
    change = np.flatnonzero(np.diff(idx)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(idx)]])
    names = [r.name for r in plan.rooms]
    return [(names[idx[s]] if idx[s] >= 0 else None, float(dist[s]), float(dist[e - 1])) for s, e in zip(starts, ends)]


def doors_crossed(plan: FloorPlan, route: Route | str) -> tuple[str, ...]:
    """Ids of the doors the route passes through, in the order first crossed."""
    if isinstance(route, str):
        route = plan.route(route)
    seg = route.segments  # (M, 2, 2)
    p, r = seg[:, 0], seg[:, 1] - seg[:, 0]
    hits: list[tuple[float, str]] = []
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(r, axis=1))])
    for d in plan.doors:
        u = np.array([math.cos(d.yaw), math.sin(d.yaw)])
        q = np.asarray(d.center) - u * d.width / 2
        s = u * d.width
        denom = r[:, 0] * s[1] - r[:, 1] * s[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((q[0] - p[:, 0]) * s[1] - (q[1] - p[:, 1]) * s[0]) / denom
            v = ((q[0] - p[:, 0]) * r[:, 1] - (q[1] - p[:, 1]) * r[:, 0]) / denom
        ok = (np.abs(denom) > 1e-12) & (t >= 0) & (t <= 1) & (v >= 0) & (v <= 1)
        if ok.any():
            k = int(np.flatnonzero(ok)[0])
            hits.append((float(cum[k] + t[k] * np.linalg.norm(r[k])), d.id))
    return tuple(name for _, name in sorted(hits))


def split_revisit(route: Route) -> tuple[Route, Route]:
    """The first pass (learning phase) and the revisit (recognition phase) of a route as two
    routes; they share the waypoint at ``revisit_from``."""
    k = route.revisit_from
    if k is None:
        raise FloorPlanError("route has no revisit part (revisit_from is not set)",
                             field=f"routes.{route.name}.revisit_from", value=None)
    first = replace(route, name=f"{route.name}:learning", waypoints=route.waypoints[: k + 1], loop=False,
                    revisit_from=None)
    second = replace(route, name=f"{route.name}:recognition", waypoints=route.waypoints[k:], loop=False,
                     revisit_from=None)
    return first, second


def vary_revisit(plan: FloorPlan, route: Route | str, seed: int, config: RevisitVariation | None = None,
                 grid: OccupancyGrid | None = None, validation: ValidationConfig | None = None) -> Route:
    """A copy of ``route`` whose waypoints from ``revisit_from`` on are moved by up to
    ``max_offset`` (seeded), each staying in its room, clear of obstacles and with both
    segments next to it drivable, so the second pass takes a different path."""
    cfg = config or RevisitVariation()
    val = validation or ValidationConfig()
    if isinstance(route, str):
        route = plan.route(route)
    if route.revisit_from is None:
        raise FloorPlanError("route has no revisit part (revisit_from is not set)", file=plan.file,
                             field=f"routes.{route.name}.revisit_from", value=None)
    grid = grid or build_occupancy(plan, OccupancyConfig(resolution=val.resolution, robot_radius=val.robot_radius))
    rng = np.random.default_rng(seed)
    wps = np.asarray(route.waypoints, float).copy()
    n = len(wps)
    door_xy = np.array([d.center for d in plan.doors], float).reshape(-1, 2)
    movable_rooms = set(cfg.rooms) if cfg.rooms is not None else {r.name for r in plan.rooms if r.kind != "corridor"}
    original = wps.copy()

    def neighbours(k: int) -> list[np.ndarray]:
        out = []
        if k > 0 or route.loop:
            out.append(wps[k - 1])
        if k < n - 1 or route.loop:
            out.append(wps[(k + 1) % n])
        return out

    for k in range(route.revisit_from, n):
        home = plan.room_at(*wps[k])
        if home not in movable_rooms:
            continue
        if door_xy.size and np.hypot(*(door_xy - wps[k]).T).min() < cfg.door_margin:
            continue
        if route.loop and k == n - 1 and tuple(wps[k]) == tuple(wps[0]):
            continue
        for _ in range(cfg.tries):
            r = cfg.max_offset * math.sqrt(rng.random())
            a = rng.uniform(0, 2 * math.pi)
            cand = wps[k] + r * np.array([math.cos(a), math.sin(a)])
            if plan.room_at(*cand) != home or float(grid.clearance_at(cand[0], cand[1])) < val.waypoint_clearance:
                continue
            if all(grid.segment_free(q, cand) for q in neighbours(k)):
                wps[k] = cand
                break
    moved = int(np.any(wps != original, axis=1).sum())
    return replace(route, waypoints=tuple((float(x), float(y)) for x, y in np.round(wps, 4)),
                   description=(route.description + f" [revisit varied with seed {seed}: {moved} waypoints moved]").strip())


__all__ = ["RevisitVariation", "densify", "doors_crossed", "room_sequence", "split_revisit", "vary_revisit"]
