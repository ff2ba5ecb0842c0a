"""Temporal-map planning over the experience map (paper 001, "Experience Mapping for Path Planning").

The temporal map holds the travel time from the robot's experience to every other one, from
the link times (Dijkstra, ``scipy.sparse.csgraph``); the route to a goal follows the steepest
descent of that map from the goal back to the start and is returned as map-coordinate
waypoints. Links are traversable both ways; a link's cost is its time divided by its
confidence, plus (``failure_cost_s``) what the expected failed tries cost, so links that failed
to be traversed are avoided before they are removed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ratslam.config import PlanningConfig
from ratslam.errors import InputError
from ratslam.experience_map import ExperienceMap

_MIN_COST = 1e-6  # a zero-time link still counts as an edge


@dataclass(frozen=True)
class Route:
    """A planned route: experiences from start to goal, their map poses, the predicted time."""

    experiences: np.ndarray     # (K,) experience ids, start first
    waypoints: np.ndarray       # (K, 2) map x, y (m)
    headings: np.ndarray        # (K,) map theta (rad)
    travel_time: float          # seconds predicted by the temporal map


def link_graph(src: np.ndarray, dst: np.ndarray, cost: np.ndarray, n: int) -> csr_matrix:
    """Symmetric sparse graph with the cheapest cost per node pair (duplicates and both
    directions collapse to one edge). Built as CSR arrays directly (no COO conversion and
    duplicate summing), with sorted column indices, so Dijkstra can run on it as directed."""
    a = np.minimum(src, dst)
    b = np.maximum(src, dst)
    keep = a != b
    a, b, w = a[keep], b[keep], np.maximum(cost[keep], _MIN_COST)
    key = a * n + b
    order = np.argsort(key, kind="stable")
    key, w = key[order], w[order]
    first = np.ones(key.size, dtype=bool)
    first[1:] = key[1:] != key[:-1]
    if not first.all():                  # several links join one pair: the cheapest counts
        w = np.minimum.reduceat(w, np.flatnonzero(first))
        key = key[first]
    a, b = np.divmod(key, n)
    rows, cols = np.concatenate([a, b]), np.concatenate([b, a])
    order = np.argsort(rows * n + cols, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    g = csr_matrix((np.concatenate([w, w])[order], cols[order].astype(np.int32), indptr), shape=(n, n))
    g.has_sorted_indices = True
    return g


def _zones(blocked: np.ndarray | None) -> np.ndarray:
    """Blocked zones as a (K, 3) float array (map x, y, radius); empty for None."""
    if blocked is None:
        return np.zeros((0, 3))
    z = np.asarray(blocked, dtype=np.float64)
    if z.size == 0:
        return np.zeros((0, 3))
    if z.ndim != 2 or z.shape[1] != 3 or not np.all(np.isfinite(z)) or np.any(z[:, 2] < 0):
        raise InputError("must be (K, 3) finite rows of map x, y and a radius >= 0", field="blocked",
                         value=getattr(blocked, "shape", blocked))
    return z


def segments_through(a: np.ndarray, b: np.ndarray, zones: np.ndarray) -> np.ndarray:
    """For segments a->b (L, 2): 1.0 where the segment passes within a zone's radius (zones:
    (K, 3) x, y, radius), else 0.0."""
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)[:, None]
    rel = zones[None, :, :2] - a[:, None, :]                       # (L, K, 2)
    t = np.clip((rel * ab[:, None, :]).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a[:, None, :] + t[..., None] * ab[:, None, :]
    d = np.hypot(*(nearest - zones[None, :, :2]).transpose(2, 0, 1))
    return (d <= zones[None, :, 2]).any(axis=1).astype(np.float64)


def _check_made_until(made_until: float | None) -> None:
    if made_until is not None and not np.isfinite(made_until):
        raise InputError("must be a finite map time", field="made_until", value=made_until)


def _walk(pred: np.ndarray, node: int, root: int) -> list[int]:
    """Experiences from ``node`` to ``root`` along a Dijkstra predecessor tree rooted at ``root``."""
    path = [node]
    while path[-1] != root:
        path.append(int(pred[path[-1]]))
    return path


class Planner:
    """Temporal map and routes over an :class:`ExperienceMap`; the graph is cached per map version."""

    def __init__(self, experience_map: ExperienceMap, config: PlanningConfig | None = None):
        self.map = experience_map
        self.config = config or PlanningConfig()
        self._graph: csr_matrix | None = None
        self._graph_key: tuple | None = None
        self._cache_key: tuple | None = None
        self._times: np.ndarray | None = None
        self._pred: np.ndarray | None = None

    def graph(self, made_until: float | None = None, blocked: np.ndarray | None = None) -> csr_matrix:
        """The traversable link graph (links below ``min_confidence`` are left out; with
        ``made_until``, so are links made after that map time: a core map, e.g. a guided tour's).
        ``blocked``: (K, 3) zones (map x, y, radius m); a link whose segment passes through one
        costs ``blocked_cost_s`` more (a closed door: every link through it, not just the one tried)."""
        blocked = _zones(blocked)
        key = (self.map.version, self.map.n_experiences, made_until, blocked.tobytes())
        if self._graph is None or self._graph_key != key:
            links = self.map.link_columns("src", "dst", "dt", "confidence", "time")
            ok = links["confidence"] >= self.config.min_confidence
            if made_until is not None:
                ok &= links["time"] <= made_until
            src, dst = links["src"][ok], links["dst"][ok]
            cost = links["dt"][ok]
            if self.config.confidence_weighting:
                # time / c + failure_cost_s * (1 - c) / c: the expected time across (time / c when 0)
                conf = np.maximum(links["confidence"][ok], 1e-9)
                cost = (cost + self.config.failure_cost_s * (1.0 - conf)) / conf
            if len(blocked) and len(src):
                poses = self.map.poses
                cost = cost + self.config.blocked_cost_s * segments_through(poses[src, :2], poses[dst, :2], blocked)
            self._graph = link_graph(src, dst, cost, self.map.n_experiences)
            self._graph_key = key
        return self._graph

    def temporal_map(self, start: int | None = None) -> np.ndarray:
        """Travel time (s) from ``start`` (default: the active experience) to every experience;
        ``inf`` where unreachable."""
        return self._solve(self._start(start))[0].copy()

    def _start(self, start: int | None) -> int:
        s = self.map.current if start is None else int(start)
        if not 0 <= s < self.map.n_experiences:
            raise InputError("no such experience", field="start", value=s)
        return s

    def _solve(self, start: int, made_until: float | None = None,
               blocked: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        blocked = _zones(blocked)
        key = (self.map.version, self.map.n_experiences, start, self.map.n_links, made_until, blocked.tobytes())
        if self._cache_key != key:
            # the graph is symmetric (link_graph), so the directed search gives the undirected answer
            # without scipy symmetrising the matrix again (half the time)
            times, pred = dijkstra(self.graph(made_until, blocked), directed=True, indices=start,
                                   return_predecessors=True)
            self._times, self._pred, self._cache_key = times, pred, key
        return self._times, self._pred

    def route(self, goal: int, start: int | None = None, made_until: float | None = None,
              blocked: np.ndarray | None = None) -> Route | None:
        """Route from ``start`` to ``goal`` by steepest descent of the temporal map from the goal
        (each step goes to the neighbour the goal's travel time came through); None if unreachable.
        ``made_until``: plan only over links made up to that map time; ``blocked``: zones that
        links pass through at a cost (see :meth:`graph`)."""
        s = self._start(start)
        if not 0 <= int(goal) < self.map.n_experiences:
            raise InputError("no such experience", field="goal", value=goal)
        _check_made_until(made_until)
        times, pred = self._solve(s, made_until, blocked)
        if not np.isfinite(times[goal]):
            return None
        return self._route(_walk(pred, int(goal), s)[::-1], float(times[goal]))

    def _route(self, ids: list[int], travel_time: float) -> Route:
        """A :class:`Route` over experiences ``ids`` (start first) at their current map poses."""
        ids = np.array(ids, dtype=np.int64)
        poses = self.map.poses[ids]
        return Route(experiences=ids, waypoints=poses[:, :2].copy(), headings=poses[:, 2].copy(),
                     travel_time=travel_time)

    def route_from_best(self, goal: int, starts, start_costs, made_until: float | None = None,
                        blocked: np.ndarray | None = None) -> Route | None:
        """The quickest route to ``goal`` from any of ``starts``, each costing ``start_costs``
        (s) more (the time to reach it from where the robot stands): one temporal map from
        the goal (links run both ways) serves every start. None if none reaches the goal."""
        starts = np.asarray(starts, dtype=np.int64).reshape(-1)
        extra = np.asarray(start_costs, dtype=np.float64).reshape(-1)
        if starts.size == 0 or extra.shape != starts.shape or not np.all(np.isfinite(extra)):
            raise InputError("starts and start_costs must be non-empty, of one length, finite",
                             field="starts", value=(starts.size, extra.size))
        g = self._start(goal)
        if np.any((starts < 0) | (starts >= self.map.n_experiences)):
            raise InputError("no such experience", field="starts", value=starts.tolist())
        _check_made_until(made_until)
        times, pred = self._solve(g, made_until, blocked)
        total = times[starts] + extra
        k = int(np.argmin(total))
        if not np.isfinite(total[k]):
            return None
        return self._route(_walk(pred, int(starts[k]), g), float(times[starts[k]]))

    def path_cost(self, experiences, made_until: float | None = None, blocked: np.ndarray | None = None) -> float:
        """The cost (s) of driving ``experiences`` in order over the graph's links (as
        :meth:`graph` weighs them, blocked zones included); inf where two in a row are not
        linked (a link dropped since), 0 for fewer than two. For comparing a route being
        driven with a fresh plan."""
        ids = np.asarray(experiences, dtype=np.int64).reshape(-1)
        if np.any((ids < 0) | (ids >= self.map.n_experiences)):
            raise InputError("no such experience", field="experiences", value=ids.tolist())
        if ids.size < 2:
            return 0.0
        _check_made_until(made_until)
        a, b = ids[:-1], ids[1:]
        keep = a != b
        w = np.asarray(self.graph(made_until, blocked)[a[keep], b[keep]]).ravel()
        return float(w.sum()) if np.all(w > 0) else math.inf
