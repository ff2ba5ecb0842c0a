"""The navigator's local planner: a rolling laser grid and a path on it, followed by pure pursuit.

The RatSLAM navigator (who only knows its odometry and map pose) plans a few metres ahead on
what its laser has seen. The guide's and the navigator's route driver, :class:`sim.driving.PathDriver`,
lives in the simulator layer. Everything per scan is vectorised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.driving import _wrap  # the driver's angle wrap, one copy


@dataclass(frozen=True)
class LocalMapConfig:
    """The local planner's rolling laser grid (odometry frame) and its path search."""

    resolution: float = 0.1          # m per cell
    size_m: float = 16.0             # grid side, centred on the robot (recentred as it drives)
    robot_radius: float = 0.27       # m: cells nearer an obstacle than this are not entered
    comfort_m: float = 0.7           # m: cells nearer than this cost more (corridor centring)
    clearance_cost: float = 4.0      # extra cost per cell at the obstacle's edge (falls to 0 at comfort_m)
    hit: float = 1.0                 # evidence a laser hit adds to its cell
    miss: float = 0.5                # evidence a beam passing through removes
    occupied: float = 0.6            # evidence above which a cell is an obstacle
    max_evidence: float = 2.0        # a cell's evidence saturates here (so it fades within seconds)
    forget_per_s: float = 0.99       # evidence decays by this factor per second (people move, doors open)
    laser_forward_m: float = 0.16    # laser ahead of the wheel axle
    max_range: float = 8.0
    target_m: float = 4.0            # the map route this far ahead is the local goal
    target_weight: float = 3.0       # cost per metre the local path's end misses the local goal by
    detour_m: float = 2.0            # the miss is measured through the grid's free space (from the free cells near the
                                     # local goal), up to this much over the straight line: a goal just past a wall is
                                     # reached through the door a few metres along instead of missed at the wall (the
                                     # straight miss prefers the wall); a longer way round counts as that much (0: off,
                                     # the straight miss). Full runs without the doors' safety hold, 2.0 against 0: seed 0
                                     # 199/200 vs 197, seed 2 197 vs 196; with the hold, seeds 0-3: see the README
    plan_every_s: float = 0.6
    lookahead_m: float = 0.6         # pure pursuit on the local path
    speed: float = 0.45
    max_omega: float = 1.2
    turn_in_place_deg: float = 60.0
    stop_clearance: float = 0.12     # m free ahead of the body below which it does not drive forward
    body_front: float = 0.07
    half_width: float = 0.2

    def __post_init__(self) -> None:
        from tasks.errors import TaskError, check_config_fields

        zero_ok = {"clearance_cost", "detour_m", "stop_clearance", "body_front", "laser_forward_m"}
        check_config_fields(self, "local_map", positive=tuple(sorted(set(self.__dataclass_fields__) - zero_ok)))
        if self.forget_per_s > 1:
            raise TaskError("must be in (0, 1]", field="local_map.forget_per_s", value=self.forget_per_s)


class LocalPlanner:
    """Laser local planner: a rolling evidence grid in the odometry frame (so obstacles behind
    the 180-degree laser are remembered), and a Dijkstra path on it from the robot to the cell
    that best trades path cost against missing the local goal (the map route a few metres
    ahead). Unknown space counts as free; cost rises near obstacles, so paths keep to the middle
    of corridors and doorways. A doorway the map puts 0.7 m off is found because the search,
    not the map, decides where to pass."""

    def __init__(self, laser_angles: np.ndarray, config: LocalMapConfig | None = None) -> None:
        self.cfg = config or LocalMapConfig()
        c = self.cfg
        self.angles = np.asarray(laser_angles, float)
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self.n = int(round(c.size_m / c.resolution))
        self.ev = np.zeros((self.n, self.n), np.float32)
        self.origin = None  # odometry-frame position of cell (0, 0)'s corner
        self._samples = np.arange(0.0, c.max_range, c.resolution)
        self.path = np.zeros((0, 2))
        self._next_plan = -math.inf
        self._goal = None
        self.stuck = False
        k = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])
        self._nbr = k
        self._nbr_len = np.hypot(k[:, 0], k[:, 1]) * c.resolution

    # -- the grid --------------------------------------------------------------------------

    def _recentre(self, x: float, y: float) -> None:
        c = self.cfg
        half = 0.5 * self.n * c.resolution
        if self.origin is None:
            self.origin = np.array([x - half, y - half])
            return
        shift = np.floor((np.array([x, y]) - self.origin - half) / c.resolution).astype(int)
        if np.all(np.abs(shift) < self.n // 5):
            return
        sx, sy = int(shift[0]), int(shift[1])
        new = np.zeros_like(self.ev)
        src = self.ev[max(sy, 0): self.n + min(sy, 0), max(sx, 0): self.n + min(sx, 0)]
        new[max(-sy, 0): max(-sy, 0) + src.shape[0], max(-sx, 0): max(-sx, 0) + src.shape[1]] = src
        self.ev = new
        self.origin = self.origin + shift * c.resolution

    def _cells(self, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.cfg
        ix = np.floor((px - self.origin[0]) / c.resolution).astype(int)
        iy = np.floor((py - self.origin[1]) / c.resolution).astype(int)
        ok = (ix >= 0) & (ix < self.n) & (iy >= 0) & (iy < self.n)
        return ix, iy, ok

    def integrate(self, pose, laser: np.ndarray, dt: float) -> None:
        """Add one scan taken at odometry pose ``pose``: hits gain evidence, cells beams pass lose it."""
        c = self.cfg
        x, y, th = (float(v) for v in pose)
        self._recentre(x, y)
        self.ev *= c.forget_per_s ** dt
        r = np.asarray(laser, float)
        lx, ly = x + c.laser_forward_m * math.cos(th), y + c.laser_forward_m * math.sin(th)
        ca, sa = np.cos(th + self.angles), np.sin(th + self.angles)
        through = self._samples[None, :] < (r[:, None] - 1.5 * c.resolution)
        sx = (lx + self._samples[None, :] * ca[:, None])[through]
        sy = (ly + self._samples[None, :] * sa[:, None])[through]
        ix, iy, ok = self._cells(sx, sy)
        free = np.zeros(self.n * self.n, bool)
        free[iy[ok] * self.n + ix[ok]] = True
        self.ev.reshape(-1)[free] -= c.miss
        hit = r < c.max_range - 0.05
        hx, hy, ok = self._cells(lx + r[hit] * ca[hit], ly + r[hit] * sa[hit])
        cells = np.unique(hy[ok] * self.n + hx[ok])
        self.ev.reshape(-1)[cells] += c.hit
        np.clip(self.ev, -2.0, c.max_evidence, out=self.ev)

    def _obstacle_distance(self) -> np.ndarray:
        """Each cell's distance (m) to the nearest cell whose evidence makes it an obstacle."""
        import cv2

        occ = (self.ev > self.cfg.occupied).astype(np.uint8)
        return cv2.distanceTransform(1 - occ, cv2.DIST_L2, 5) * self.cfg.resolution

    def obstacles(self) -> np.ndarray:
        """Centres (odometry frame) of the cells the grid holds occupied, (M, 2)."""
        if self.origin is None:
            return np.zeros((0, 2))
        iy, ix = np.nonzero(self.ev > self.cfg.occupied)
        return self.origin + (np.column_stack([ix, iy]) + 0.5) * self.cfg.resolution

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) from each odometry-frame point to the nearest cell the grid holds
        occupied; inf off the grid or while it is empty."""
        pts = np.asarray(points, float).reshape(-1, 2)
        out = np.full(len(pts), np.inf)
        if self.origin is None or not pts.size or not (self.ev > self.cfg.occupied).any():
            return out
        dist = self._obstacle_distance()
        ix, iy, ok = self._cells(pts[:, 0], pts[:, 1])
        out[ok] = dist[iy[ok], ix[ok]]
        return out

    # -- planning --------------------------------------------------------------------------

    def plan(self, pose, target: np.ndarray, target_weight: float | None = None) -> bool:
        """A path (odometry frame) from the robot toward ``target``; False when none exists.
        ``target_weight`` overrides the config's cost per metre of missing the target; with
        ``detour_m`` the miss is the way through free space (see :meth:`_miss`)."""
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        c = self.cfg
        n = self.n
        x, y, _ = (float(v) for v in pose)
        dist = self._obstacle_distance()
        rx, ry, ok = self._cells(np.array([x]), np.array([y]))
        if not ok[0]:
            return False
        rx, ry = int(rx[0]), int(ry[0])
        yy, xx = np.mgrid[0:n, 0:n]
        near_robot = (xx - rx) ** 2 + (yy - ry) ** 2 <= (c.robot_radius / c.resolution) ** 2
        passable = (dist >= c.robot_radius) | near_robot  # the robot stands there, so it can leave
        cost = 1.0 + c.clearance_cost * np.clip((c.comfort_m - dist) / c.comfort_m, 0.0, 1.0)
        idx = np.arange(n * n).reshape(n, n)
        rows, cols, w, lens = [], [], [], []
        for (dy, dx), length in zip(self._nbr, self._nbr_len):
            a = idx[max(-dy, 0): n - max(dy, 0), max(-dx, 0): n - max(dx, 0)]
            b = idx[max(dy, 0): n + min(dy, 0) or None, max(dx, 0): n + min(dx, 0) or None]
            m = passable.reshape(-1)[a.reshape(-1)] & passable.reshape(-1)[b.reshape(-1)]
            ar, br = a.reshape(-1)[m], b.reshape(-1)[m]
            rows.append(ar)
            cols.append(br)
            w.append(length * 0.5 * (cost.reshape(-1)[ar] + cost.reshape(-1)[br]))
            if c.detour_m > 0:
                lens.append(np.full(ar.size, length))
        rows, cols, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        g = csr_matrix((w, (rows, cols)), shape=(n * n, n * n))
        d, pred = dijkstra(g, directed=True, indices=ry * n + rx, return_predecessors=True)
        cx = self.origin[0] + (xx.reshape(-1) + 0.5) * c.resolution
        cy = self.origin[1] + (yy.reshape(-1) + 0.5) * c.resolution
        weight = c.target_weight if target_weight is None else float(target_weight)
        miss = np.hypot(cx - target[0], cy - target[1])
        if c.detour_m > 0:
            miss = self._miss(miss, passable.reshape(-1), rows, cols, np.concatenate(lens))
        score = np.where(np.isfinite(d), d + weight * miss, np.inf)
        goal = int(np.argmin(score))
        if not np.isfinite(score[goal]):
            return False
        cells = [goal]
        while cells[-1] != ry * n + rx and pred[cells[-1]] >= 0:
            cells.append(int(pred[cells[-1]]))
        cells = np.array(cells[::-1])
        self.path = np.column_stack([cx[cells], cy[cells]])
        self.path[0] = (x, y)
        self._goal = target
        return True

    def _miss(self, straight: np.ndarray, passable: np.ndarray, rows: np.ndarray, cols: np.ndarray,
              length: np.ndarray) -> np.ndarray:
        """Per cell (flat), how far the local goal is: the shortest way through passable cells
        (the grid's edges ``rows`` -> ``cols``, ``length`` m each) from the passable cells
        within 0.5 m of it (plus their straight distance to it), but at most ``detour_m`` more
        than the straight line ``straight``, which stands where no way leads (the goal inside
        an obstacle, or shut off)."""
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        c = self.cfg
        m = len(straight)
        seeds = np.flatnonzero(passable & (straight <= 0.5))
        if not seeds.size:
            return straight
        # one more node, the goal, joined to each seed by the seed's straight distance to it
        g = csr_matrix((np.concatenate([length, straight[seeds]]),
                        (np.concatenate([rows, np.full(seeds.size, m)]), np.concatenate([cols, seeds]))),
                       shape=(m + 1, m + 1))
        way = dijkstra(g, directed=True, indices=m)[:m]
        return np.minimum(way, straight + c.detour_m)

    def _forget_near(self, x: float, y: float, radius: float) -> None:
        c = self.cfg
        yy, xx = np.mgrid[0:self.n, 0:self.n]
        cx = self.origin[0] + (xx + 0.5) * c.resolution
        cy = self.origin[1] + (yy + 0.5) * c.resolution
        self.ev[np.hypot(cx - x, cy - y) < radius] = 0.0

    def remaining_m(self, pose, target) -> float:
        """How far the drive to ``target`` (odometry frame) has left: the local path's length
        from its point nearest the robot, plus its end's miss of the target; the straight
        distance while there is no path (a detour round a desk shortens this, not the line)."""
        x, y = float(pose[0]), float(pose[1])
        straight = math.hypot(float(target[0]) - x, float(target[1]) - y)
        if len(self.path) < 2:
            return straight
        i = int(np.argmin(np.hypot(self.path[:, 0] - x, self.path[:, 1] - y)))
        rest = self.path[i:]
        along = float(np.hypot(*np.diff(rest, axis=0).T).sum()) + math.hypot(rest[0, 0] - x, rest[0, 1] - y)
        return along + math.hypot(float(target[0]) - rest[-1, 0], float(target[1]) - rest[-1, 1])

    def forget_path(self) -> None:
        """Drop the local path: the next :meth:`command` plans anew (a path to the last target is
        no path to a new one)."""
        self.path = np.zeros((0, 2))

    def command(self, pose, laser: np.ndarray, target: np.ndarray, t: float, collision: bool = False,
                target_weight: float | None = None) -> tuple[float, float]:
        """(v, omega) along the local path to ``target`` (odometry frame), replanning periodically
        (``target_weight``: see :meth:`plan`)."""
        c = self.cfg
        x, y, th = (float(v) for v in pose)
        if t >= self._next_plan or len(self.path) < 2:
            self._next_plan = t + c.plan_every_s
            if not self.plan(pose, target, target_weight):
                self.path = np.zeros((0, 2))
        self.stuck = len(self.path) < 2
        if self.stuck:
            # no cell nearer the local goal is reachable (the goal is inside an obstacle, or it is
            # boxed in, or a ghost of a passer-by is around it): forget the evidence near it, look around
            self._forget_near(x, y, 0.8)
            self._next_plan = t
            return 0.0, 0.6
        d = np.hypot(self.path[:, 0] - x, self.path[:, 1] - y)
        i = int(np.argmin(d))
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.path[i:], axis=0).T))])
        j = i + int(np.searchsorted(along, c.lookahead_m))
        carrot = self.path[min(j, len(self.path) - 1)]
        dist = math.hypot(carrot[0] - x, carrot[1] - y)
        if dist < 0.05:
            return 0.0, 0.0
        err = _wrap(math.atan2(carrot[1] - y, carrot[0] - x) - th)
        if abs(err) > math.radians(c.turn_in_place_deg):
            return 0.0, float(math.copysign(min(c.max_omega, 0.4 + abs(err)), err))
        end_dist = math.hypot(self.path[-1, 0] - x, self.path[-1, 1] - y)
        v = min(c.speed, 0.15 + 0.8 * end_dist) * math.cos(err) ** 2
        omega = 2.0 * v * math.sin(err) / max(dist, 0.3) + 0.8 * err
        r = np.asarray(laser, float)
        px, py = r * self._cos, r * self._sin
        ahead = (px > 0) & (np.abs(py) < c.half_width + 0.03)
        front = float(px[ahead].min()) - c.body_front - (c.laser_forward_m - 0.16) if ahead.any() else np.inf
        if front < c.stop_clearance:
            v = 0.0
            self._next_plan = t  # the path runs into something new: replan now
        elif front < 0.5:
            v *= 0.4 + 0.6 * (front - c.stop_clearance) / (0.5 - c.stop_clearance)
        return float(v), float(np.clip(omega, -c.max_omega, c.max_omega))
