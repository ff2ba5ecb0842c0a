"""The navigation graph of the object-search paper: free-space nodes, door nodes, rooms.

As the robot drives, a node is placed each time it has moved ``node_spacing_m`` from every
node it has, and two nodes are linked when the robot drives from one to the other, so the
nodes stand for free space and the edges for ways the robot has driven. Door nodes come
from the laser: the free width at the laser (the shortest chord through it, roughly across
the heading, between hits of the scans over the last metre of path, so that a doorway
crossed at a slant is as wide as it is) narrowing below ``door_max_width_m`` for a short
stretch (at most ``door_max_depth_m`` of the path, the depth of a door frame) between wider
space on both sides is a door passed through; a node is put at the middle of the narrowest
chord and marked as a door, and a later link across that chord goes through it. Rooms are
the parts of the graph the door nodes separate. A guide names the room the robot stands in
("this is the kitchen"), and a path is planned over the graph.

Everything is in the frame of the poses it is given (the robot's own map: its experience
map or its laser track); it never sees ground truth. Pure numpy and scipy: fed like the
rest of ``ratslam`` (:meth:`NavigationGraph.update` each laser scan).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ratslam.errors import ConfigError


def _crossing(p: np.ndarray, r: np.ndarray, q: np.ndarray, s: np.ndarray) -> tuple[float, float]:
    """Where segments p + t r and q + u s meet: (t, u); (inf, inf) when parallel."""
    denom = float(r[0] * s[1] - r[1] * s[0])
    if abs(denom) < 1e-12:
        return math.inf, math.inf
    w = q - p
    return float(w[0] * s[1] - w[1] * s[0]) / denom, float(w[0] * r[1] - w[1] * r[0]) / denom


#: direction bins of the chord width (3 degrees each)
_CHORD_BINS = 120


@dataclass(frozen=True)
class NavGraphConfig:
    """How nodes are placed and doors recognised."""

    node_spacing_m: float = 1.0        # a new node when the robot is this far from every node
    revisit_m: float = 0.5             # ... and an old node becomes the current one this near
    door_max_width_m: float = 1.7      # free width across the robot below this is a doorway's (doors of 1.6 m pass) ...
    door_min_width_m: float = 0.5      # ... and above this (narrower: the robot could not pass; a glitch)
    wide_m: float = 1.9                # space on both sides of a doorway is at least this wide (a 2 m corridor) ...
    approach_m: float = 0.2            # ... over at least this much path before and after it
    door_max_depth_m: float = 0.8      # the narrow stretch is at most this long (the wall and the window: not a corridor)
    door_merge_m: float = 0.8          # a door found this near a door node is that door again
    side_window_m: float = 0.15        # hits within this of the laser along the heading measure the width (scan_memory_m 0)
    scan_memory_m: float = 1.0         # hits of the scans over this much path (map frame) measure it: 0 = this scan's only
    chord_spread_deg: float = 45.0     # ... as the narrowest chord through the laser within this of across the heading
    laser_forward_m: float = 0.16      # the laser ahead of the robot's origin
    max_range_m: float = 8.0           # ranges at or beyond this are no hit

    def __post_init__(self) -> None:
        for name in ("node_spacing_m", "revisit_m", "door_max_width_m", "wide_m", "door_max_depth_m",
                     "door_merge_m", "side_window_m", "max_range_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError("must be a finite number > 0", field=f"navgraph.{name}", value=v)
        for name in ("door_min_width_m", "approach_m", "laser_forward_m", "scan_memory_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError("must be a finite number >= 0", field=f"navgraph.{name}", value=v)
        v = self.chord_spread_deg
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 90:
            raise ConfigError("must be a number in [0, 90)", field="navgraph.chord_spread_deg", value=v)
        if self.revisit_m > self.node_spacing_m:
            raise ConfigError("must not exceed node_spacing_m", field="navgraph.revisit_m", value=self.revisit_m)
        if not self.door_min_width_m < self.door_max_width_m < self.wide_m:
            raise ConfigError("needs door_min_width_m < door_max_width_m < wide_m",
                              field="navgraph.door_max_width_m", value=self.door_max_width_m)


class NavigationGraph:
    """Nodes (x, y) with door flags, undirected edges between nodes driven between, room names."""

    def __init__(self, config: NavGraphConfig | None = None) -> None:
        self.config = config or NavGraphConfig()
        self._xy = np.zeros((0, 2))
        self._door = np.zeros(0, bool)
        self.edges: set[tuple[int, int]] = set()
        self.current = -1
        self.names: dict[int, str] = {}       # node -> the room name the guide gave there
        self._s = 0.0                          # path length driven (m)
        self._last_xy: np.ndarray | None = None
        # the doorway being passed: (s at entry, narrowest width, where, narrow path so far), the
        # latest wide stretch (from, to), and the doorway left behind, waiting for wide space
        self._narrow: tuple[float, float, np.ndarray, float] | None = None
        self._wide_run: tuple[float, float] | None = None
        self._prev_s: float | None = None
        self._door_exit: tuple[float, float, np.ndarray, float] | None = None
        self._passage_nodes: list[int] = []
        self._memory: list[tuple[float, np.ndarray]] = []   # (s, hits (K, 2) map frame) of recent scans
        self._door_half: dict[int, np.ndarray] = {}          # door node -> half its jamb-to-jamb chord

    # -- state ---------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """(N, 2) node positions in the map frame."""
        return self._xy.copy()

    @property
    def is_door(self) -> np.ndarray:
        """(N,) which nodes are doors."""
        return self._door.copy()

    @property
    def n_nodes(self) -> int:
        return len(self._xy)

    def doors(self) -> np.ndarray:
        """(D, 2) positions of the door nodes."""
        return self._xy[self._door]

    def move_nodes(self, xy: np.ndarray) -> None:
        """The map moved under the graph (a loop closed): the nodes to ``xy`` (N, 2); edges, doors
        and names stay. The next pose fed starts the path length afresh (the robot's estimate
        moved with the map, not by driving)."""
        xy = np.asarray(xy, np.float64)
        if xy.shape != self._xy.shape or not np.all(np.isfinite(xy)):
            raise ConfigError(f"must be ({len(self._xy)}, 2) finite positions", field="navgraph.positions",
                              value=getattr(xy, "shape", xy))
        self._xy = xy.copy()
        self._last_xy = None
        self._memory.clear()      # the recent scans were placed in the frame before the move

    # -- feeding -------------------------------------------------------------------
    def update(self, pose, ranges: np.ndarray | None = None, angles: np.ndarray | None = None) -> int:
        """The robot is at ``pose`` (x, y, theta, map frame) with this laser scan (ranges, m,
        at bearings ``angles``, rad): place or revisit a node, look for a doorway passed
        through. Returns the current node."""
        x, y, th = (float(v) for v in pose)
        if not all(math.isfinite(v) for v in (x, y, th)):
            raise ConfigError("pose must be finite", field="navgraph.pose", value=[x, y, th])
        here = np.array([x, y])
        if self._last_xy is not None:
            self._s += float(np.hypot(*(here - self._last_xy)))
        self._last_xy = here
        self._place(here)
        if ranges is not None and angles is not None:
            r, a = np.asarray(ranges, float), np.asarray(angles, float)
            if self.config.scan_memory_m > 0:
                width, centre = self._chord_width(here, th, r, a)
            else:
                width, centre = self._width(r, a), None
            self._doorway(here, th, width, centre)
        return self.current

    def _place(self, here: np.ndarray) -> None:
        c = self.config
        if not len(self._xy):
            self._new_node(here)
            return
        d = np.hypot(*(self._xy - here).T)
        k = int(np.argmin(d))
        if d[k] >= c.node_spacing_m:
            self._new_node(here)
        elif d[k] <= c.revisit_m and k != self.current:
            self._move_to(k)

    def _new_node(self, xy: np.ndarray, door: bool = False) -> int:
        self._xy = np.vstack([self._xy, xy[None, :]])
        self._door = np.r_[self._door, door]
        k = len(self._xy) - 1
        if self._narrow is not None or self._door_exit is not None:
            self._passage_nodes.append(k)
        self._move_to(k)
        return k

    def _move_to(self, k: int) -> None:
        """``k`` becomes the current node, linked to the one before; a link that crosses a known
        doorway (between its jambs, as measured when it was found) goes through its door node,
        so that a pass through the door the detector missed does not join the rooms either side."""
        cur = self.current
        if cur >= 0 and cur != k:
            door = self._door_crossed(cur, k)
            if door is None:
                self.edges.add((min(cur, k), max(cur, k)))
            else:
                self.edges.add((min(cur, door), max(cur, door)))
                self.edges.add((min(door, k), max(door, k)))
        self.current = k

    def _door_crossed(self, a: int, b: int) -> int | None:
        """The door node whose jamb-to-jamb chord the straight way from node ``a`` to ``b`` crosses
        (the nearest to ``a`` if several); None if none."""
        if not self._door_half or self._door[a] or self._door[b]:
            return None
        p, q = self._xy[a], self._xy[b]
        best, best_t = None, math.inf
        for d, half in self._door_half.items():
            c = self._xy[d]
            t, u = _crossing(p, q - p, c - half, 2.0 * half)
            if 0.0 < t < 1.0 and 0.0 <= u <= 1.0 and t < best_t:
                best, best_t = d, t
        return best

    def _width(self, r: np.ndarray, a: np.ndarray) -> float:
        """Free width (m) across the robot at the laser: nearest hit to the left plus to the right,
        among hits within ``side_window_m`` of the laser along the heading (inf where a side has none)."""
        c = self.config
        hit = np.isfinite(r) & (r < c.max_range_m * 0.999) & (r > 0)
        px, py = r * np.cos(a), r * np.sin(a)
        near = hit & (np.abs(px) <= c.side_window_m)
        left = py[near & (py > 0)]
        right = -py[near & (py < 0)]
        if not left.size or not right.size:
            return math.inf
        return float(left.min() + right.min())

    def _chord_width(self, here: np.ndarray, th: float, r: np.ndarray, a: np.ndarray) -> tuple[float, np.ndarray | None]:
        """Free width at the laser, whatever the heading: the shortest chord through it between
        two hits of the scans over the last ``scan_memory_m`` of path (map frame), among
        directions within ``chord_spread_deg`` of across the heading; and the chord's middle.

        A doorway crossed at a slant is as wide as it is (the width across the robot is the
        doorway's over the cosine of the slant), and the jamb behind the robot, outside a
        forward laser's view, was seen while it was ahead. Directions are binned by 3 degrees:
        the nearest hit per bin, a chord from a bin to the opposite one or either beside it.
        The middle comes as (x, y, hx, hy): the point and half the chord (to its left end)."""
        c = self.config
        at = here + c.laser_forward_m * np.array([math.cos(th), math.sin(th)])
        hit = np.isfinite(r) & (r < c.max_range_m * 0.999) & (r > 0)
        keep = hit & (r <= c.wide_m + c.scan_memory_m)
        pts = at + np.c_[r[keep] * np.cos(a[keep] + th), r[keep] * np.sin(a[keep] + th)]
        s = self._s
        self._memory = [m for m in self._memory if s - m[0] <= c.scan_memory_m]
        self._memory.append((s, pts))
        v = np.concatenate([m[1] for m in self._memory]) - at
        d = np.hypot(v[:, 0], v[:, 1])
        near = (d < c.wide_m) & (d > 1e-6)
        if not near.any():
            return math.inf, None
        bins = _CHORD_BINS
        k = (np.floor((np.arctan2(v[near, 1], v[near, 0]) - th) / (2 * math.pi) * bins).astype(np.int64)) % bins
        nearest = np.full(bins, np.inf)
        np.minimum.at(nearest, k, d[near])
        quarter, spread = bins // 4, int(round(c.chord_spread_deg / 360.0 * bins))
        left = (quarter + np.arange(-spread, spread + 1)) % bins         # directions round +90 degrees
        opposite = (left[:, None] + bins // 2 + np.arange(-1, 2)[None, :]) % bins
        far = nearest[opposite]
        j = np.argmin(far, axis=1)
        chords = nearest[left] + far[np.arange(left.size), j]
        best = int(np.argmin(chords))
        width = float(chords[best])
        if not math.isfinite(width):
            return math.inf, None
        ang_l = th + (left[best] + 0.5) * 2 * math.pi / bins
        ang_r = th + (opposite[best, j[best]] + 0.5) * 2 * math.pi / bins
        p_l = at + nearest[left[best]] * np.array([math.cos(ang_l), math.sin(ang_l)])
        p_r = at + far[best, j[best]] * np.array([math.cos(ang_r), math.sin(ang_r)])
        return width, np.r_[0.5 * (p_l + p_r), 0.5 * (p_l - p_r)]

    def _doorway(self, here: np.ndarray, th: float, width: float, centre: np.ndarray | None = None) -> None:
        """The state machine over the width along the path: wide (at least ``approach_m`` of
        it), a short narrow stretch (at most ``door_max_depth_m`` below ``door_max_width_m``),
        wide again for ``approach_m``. Widths between the two bounds, where a doorway's frame
        comes into and out of view, neither break nor make a doorway, but the whole passage from
        the last wide reading to the next is at most twice the depth. The door node goes to the
        narrowest point's ``centre`` (the chord's middle) where given, else to the laser there."""
        c = self.config
        at = centre if centre is not None else np.r_[here + c.laser_forward_m * np.array([math.cos(th), math.sin(th)]),
                                                     math.nan, math.nan]
        s = self._s
        wide, narrow = width >= c.wide_m, width < c.door_max_width_m
        prev_s, self._prev_s = self._prev_s, s
        if self._door_exit is not None:
            entry_s, w_min, where, exit_s = self._door_exit
            if narrow:                          # narrowed again before the far side opened out: no door
                self._door_exit = None
                self._passage_nodes.clear()
            elif wide and s - exit_s >= c.approach_m:
                self._door_exit = None
                self._add_door(where)
        elif self._narrow is not None:
            entry_s, w_min, where, depth = self._narrow
            if narrow:
                depth += s - prev_s
                if width < w_min and width >= c.door_min_width_m:
                    w_min, where = width, at
                self._narrow = (entry_s, w_min, where, depth)
            if depth > c.door_max_depth_m or s - entry_s > 2 * c.door_max_depth_m:
                self._narrow = None             # a narrow corridor, not a doorway
                self._passage_nodes.clear()
            elif wide:
                self._narrow = None
                if w_min >= c.door_min_width_m:
                    self._door_exit = (entry_s, w_min, where, s)
                    if c.approach_m <= 0:
                        self._door_exit = None
                        self._add_door(where)
                else:
                    self._passage_nodes.clear()
        elif narrow and self._wide_run is not None:
            run_from, run_to = self._wide_run
            if run_to - run_from >= c.approach_m and s - run_to <= c.door_max_depth_m:
                self._narrow = (run_to, width if width >= c.door_min_width_m else math.inf, at, 0.0)
                self._passage_nodes.clear()
        # the latest stretch of wide readings: (where it began, its last reading)
        if wide:
            self._wide_run = (self._wide_run[0] if self._wide_run is not None and self._wide_run[1] == prev_s
                              else s, s)

    def _add_door(self, found: np.ndarray) -> None:
        """A doorway passed through at ``found`` (x, y, and half its narrowest chord, NaN where
        not measured): its door node (an old one this near, a node placed during the passage
        moved there, or a new one), which every edge of the passage goes through."""
        c = self.config
        where, half = found[:2], found[2:]
        passage = [k for k in self._passage_nodes if k < len(self._xy)]
        self._passage_nodes = []
        doors = np.flatnonzero(self._door)
        if doors.size:
            d = np.hypot(*(self._xy[doors] - where).T)
            j = int(np.argmin(d))
            if d[j] <= c.door_merge_m:
                if int(doors[j]) not in self._door_half and np.all(np.isfinite(half)):
                    self._door_half[int(doors[j])] = half.copy()
                self._route_through(int(doors[j]))
                return
        near = [k for k in passage if float(np.hypot(*(self._xy[k] - where))) <= c.node_spacing_m]
        if near:
            k = min(near, key=lambda n: float(np.hypot(*(self._xy[n] - where))))
            self._xy[k] = where
            self._door[k] = True
        else:
            self._xy = np.vstack([self._xy, where[None, :]])
            self._door = np.r_[self._door, True]
            k = len(self._xy) - 1
        if np.all(np.isfinite(half)):
            self._door_half[k] = half.copy()
        self._route_through(k)

    def _route_through(self, door: int) -> None:
        """The robot just came through ``door``: the edge that jumped over it (from the node before
        the doorway to the current one) is replaced by two edges through the door."""
        cur = self.current
        if cur == door or cur < 0:
            return
        before = self._node_before(door, cur)
        if before is not None:
            self.edges.discard((min(before, cur), max(before, cur)))
            self.edges.add((min(before, door), max(before, door)))
        self.edges.add((min(door, cur), max(door, cur)))

    def _node_before(self, door: int, cur: int) -> int | None:
        """The neighbour of ``cur`` on the door's far side (nearer the door than ``cur`` is, and on
        the other side of it along the way the robot came)."""
        p_door, p_cur = self._xy[door], self._xy[cur]
        way = p_cur - p_door
        best, best_d = None, math.inf
        for a, b in self.edges:
            if cur not in (a, b):
                continue
            o = b if a == cur else a
            if o == door:
                continue
            side = float(np.dot(self._xy[o] - p_door, way))
            if side < 0:
                d = float(np.hypot(*(self._xy[o] - p_door)))
                if d < best_d:
                    best, best_d = o, d
        return best

    # -- the guide's words -----------------------------------------------------------
    def name_room(self, name: str) -> None:
        """The guide says the robot stands in room ``name``: the room of the current node (of its
        nearest non-door neighbour when it stands in a doorway)."""
        if not name or not isinstance(name, str):
            raise ConfigError("must be a non-empty string", field="navgraph.room_name", value=name)
        k = self.current
        if k < 0:
            raise ConfigError("no node yet: update the graph before naming a room", field="navgraph.current", value=k)
        if self._door[k]:
            others = [b if a == k else a for a, b in self.edges if k in (a, b)]
            others = [o for o in others if not self._door[o]]
            if not others:
                return
            k = min(others, key=lambda o: float(np.hypot(*(self._xy[o] - self._xy[k]))))
        self.names[k] = name

    # -- rooms and paths ---------------------------------------------------------------
    def _adjacency(self, without_doors: bool = False):
        from scipy.sparse import csr_matrix

        n = len(self._xy)
        if not self.edges:
            return csr_matrix((n, n))
        e = np.array(sorted(self.edges), dtype=np.int64)
        if without_doors:
            e = e[~self._door[e[:, 0]] & ~self._door[e[:, 1]]]
        w = np.hypot(*(self._xy[e[:, 0]] - self._xy[e[:, 1]]).T) + 1e-9
        return csr_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))

    def rooms(self) -> np.ndarray:
        """(N,) the room index of every node: connected parts of the graph without its door
        nodes, numbered from 0 in order of their first node; -1 for door nodes."""
        from scipy.sparse.csgraph import connected_components

        n = len(self._xy)
        if not n:
            return np.zeros(0, np.int64)
        _, comp = connected_components(self._adjacency(without_doors=True), directed=False)
        out = np.full(n, -1, np.int64)
        order: dict[int, int] = {}
        for k in range(n):
            if not self._door[k]:
                out[k] = order.setdefault(int(comp[k]), len(order))
        return out

    def room_names(self) -> dict[int, str]:
        """Room index -> the name the guide gave in it (the latest given there)."""
        rooms = self.rooms()
        out: dict[int, str] = {}
        for k in sorted(self.names):
            if k < len(rooms) and rooms[k] >= 0:
                out[int(rooms[k])] = self.names[k]
        return out

    def nodes_in(self, name: str) -> np.ndarray:
        """The nodes of the room named ``name`` (ConfigError when no room has that name)."""
        rooms = self.rooms()
        ids = [r for r, n in self.room_names().items() if n == name]
        if not ids:
            raise ConfigError(f"no room of that name (named: {', '.join(sorted(set(self.names.values()))) or 'none'})",
                              field="navgraph.room", value=name)
        return np.flatnonzero(np.isin(rooms, ids))

    def search_nodes(self) -> np.ndarray:
        """Nodes to search from: not doors and not next to a door (the paper's multi-room search)."""
        near_door = np.zeros(len(self._xy), bool)
        for a, b in self.edges:
            if self._door[a]:
                near_door[b] = True
            if self._door[b]:
                near_door[a] = True
        return np.flatnonzero(~self._door & ~near_door)

    def distances_from(self, sources) -> np.ndarray:
        """(N,) the distance (m) along the edges from the nearest of the nodes ``sources`` to every
        node (inf where none reaches it; zeros when ``sources`` is empty)."""
        from scipy.sparse.csgraph import dijkstra

        sources = [int(k) for k in sources]
        if not sources:
            return np.zeros(len(self._xy))
        return dijkstra(self._adjacency(), directed=False, indices=sources, min_only=True)

    def plan(self, start: int, goal: int) -> np.ndarray:
        """The shortest node path from ``start`` to ``goal`` over the edges (Dijkstra, edge
        lengths in metres); empty when the goal cannot be reached."""
        from scipy.sparse.csgraph import dijkstra

        n = len(self._xy)
        for name, v in (("start", start), ("goal", goal)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) < n:
                raise ConfigError(f"must be a node index (0 to {n - 1})", field=f"navgraph.{name}", value=v)
        dist, pred = dijkstra(self._adjacency(), directed=False, indices=int(start), return_predecessors=True)
        if not np.isfinite(dist[int(goal)]):
            return np.zeros(0, np.int64)
        path = [int(goal)]
        while path[-1] != int(start):
            path.append(int(pred[path[-1]]))
        return np.array(path[::-1], np.int64)

    def path_length(self, nodes: np.ndarray) -> float:
        """Length (m) of a node path."""
        p = self._xy[np.asarray(nodes, np.int64)]
        return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
