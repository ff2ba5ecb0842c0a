"""The route driver: pure pursuit along a path with laser obstacle avoidance and corridor centring.

The Delivery task's guide (who knows the true pose) drives by it, and the RatSLAM navigator
holds its route in one (the carrot its local planner aims at; pure pursuit of the route when
it has no laser). Each gives a pose in the frame the path is in and the current laser scan,
and gets (v, omega). Avoidance works in the robot frame on the laser alone, so it is the same
whatever frame the path is in. It lives in the simulator layer so that the recorder's route
follower (:mod:`sim.follower`) and the local planner's own pursuit (:mod:`tasks.driving`) can
move onto it: docs/delivery-history.md, "One driver", says what that did when tried. Everything
per scan is vectorised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from sim.errors import ConfigError


@dataclass(frozen=True)
class DriverConfig:
    """Pure-pursuit, avoidance and centring gains of :class:`PathDriver`."""

    speed: float = 0.45              # m/s cruise (the paper's robot drove 0.3-0.5 m/s)
    lookahead: float = 0.8           # m, carrot distance along the path
    max_omega: float = 1.2           # rad/s
    turn_in_place_deg: float = 70.0  # heading error above which the robot turns on the spot
    body_front: float = 0.07         # m from the laser to the front of the body
    half_width: float = 0.2          # m, half the body width
    stop_clearance: float = 0.15     # m free ahead below which it does not drive forward
    slow_clearance: float = 0.8      # m free ahead below which it slows down
    avoid_distance: float = 0.55     # m, obstacles nearer than this (sideways) push it away
    avoid_gain: float = 1.2
    centre_gain: float = 0.6         # corridor centring: steer toward the middle of the free width
    centre_span: float = 1.6         # m, side ranges beyond this do not count as a corridor wall
    goal_tolerance: float = 0.15     # m: within this of the last waypoint the driver stops
    backoff_s: float = 0.8           # after a collision, reverse this long

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            positive = f.name in ("speed", "lookahead", "max_omega", "half_width")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0 or (positive and value == 0):
                raise ConfigError("must be a finite number " + ("> 0" if positive else ">= 0"),
                                  field=f"driver.{f.name}", value=value)


class PathDriver:
    """Drives along an (N, 2) path; ``command(pose, laser)`` -> (v, omega)."""

    def __init__(self, laser_angles: np.ndarray | None, config: DriverConfig | None = None) -> None:
        self.cfg = config or DriverConfig()
        self.angles = None if laser_angles is None else np.asarray(laser_angles, float)
        if self.angles is not None:
            self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self.path = np.zeros((0, 2))
        self._seg = 0
        self._backoff = 0.0

    def set_path(self, path: np.ndarray) -> None:
        """A new path to follow (replanning); progress restarts at the segment nearest the robot."""
        self.path = np.asarray(path, float).reshape(-1, 2)
        self._seg = 0

    def remaining(self, x: float, y: float) -> float:
        """Path length left from the robot's projection to the end."""
        if len(self.path) == 0:
            return 0.0
        if len(self.path) == 1:
            return math.hypot(self.path[0, 0] - x, self.path[0, 1] - y)
        proj, seg = self._project(x, y)
        rest = np.linalg.norm(np.diff(self.path[seg + 1:], axis=0), axis=1).sum() if seg + 1 < len(self.path) else 0.0
        return float(np.hypot(*(self.path[seg + 1] - proj)) + rest)

    def _project(self, x: float, y: float) -> tuple[np.ndarray, int]:
        """Nearest point on the path at or after the current segment (monotone progress)."""
        p = self.path
        a, b = p[self._seg:-1], p[self._seg + 1:]
        ab = b - a
        L2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
        s = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / L2, 0.0, 1.0)
        q = a + s[:, None] * ab
        d = np.hypot(q[:, 0] - x, q[:, 1] - y)
        k = int(np.argmin(d))
        self._seg += k
        return q[k], self._seg

    def carrot(self, x: float, y: float, lookahead: float | None = None) -> np.ndarray:
        """The point ``lookahead`` metres along the path past the robot's projection."""
        p = self.path
        if len(p) == 1:
            return p[0]
        proj, seg = self._project(x, y)
        remaining = self.cfg.lookahead if lookahead is None else lookahead
        point = proj
        i = seg + 1
        while i < len(p):
            d = float(np.hypot(*(p[i] - point)))
            if d >= remaining:
                return point + (p[i] - point) * (remaining / max(d, 1e-9))
            remaining -= d
            point = p[i]
            i += 1
        return p[-1]

    def ahead(self, x: float, y: float, start: float, reach: float, step: float = 0.1) -> np.ndarray:
        """Points every ``step`` m along the path from ``start`` to ``reach`` metres past the
        robot's projection (fewer where the path ends first); (k, 2)."""
        if len(self.path) < 2:
            return self.path[:, :2].copy()
        proj, seg = self._project(x, y)
        pts = np.vstack([proj, self.path[seg + 1:]])
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        s = np.arange(start, min(reach, along[-1]) + 1e-9, step)
        return np.column_stack([np.interp(s, along, pts[:, 0]), np.interp(s, along, pts[:, 1])])

    def at_end(self, x: float, y: float) -> bool:
        return len(self.path) > 0 and math.hypot(self.path[-1, 0] - x, self.path[-1, 1] - y) < self.cfg.goal_tolerance

    def command(self, pose, laser: np.ndarray | None, collision: bool = False, dt: float = 0.1) -> tuple[float, float]:
        """(v, omega) toward the carrot, away from obstacles, centred in corridors."""
        c = self.cfg
        x, y, th = (float(v) for v in pose)
        if len(self.path) == 0 or self.at_end(x, y):
            return 0.0, 0.0
        goal = self.path[-1]
        carrot = self._visible_carrot(x, y, th, laser)
        err = _wrap(math.atan2(carrot[1] - y, carrot[0] - x) - th)
        dist_goal = math.hypot(goal[0] - x, goal[1] - y)
        if collision and self._backoff <= 0:
            self._backoff = c.backoff_s
        if self._backoff > 0:
            self._backoff -= dt
            return -0.12, float(np.clip(-1.0 * err, -c.max_omega, c.max_omega))
        speed = min(c.speed, 0.25 + 0.8 * dist_goal)  # ease into the goal
        omega = 2.2 * speed * math.sin(err) / max(math.hypot(carrot[0] - x, carrot[1] - y), 0.3)
        v = speed * max(0.0, math.cos(err)) ** 2
        if abs(err) > math.radians(c.turn_in_place_deg):
            v = 0.0
            omega = math.copysign(min(c.max_omega, 0.4 + abs(err)), err)
        if laser is not None and self.angles is not None:
            v, omega = self._avoid(np.asarray(laser, float), v, omega, err, dist_goal)
        return float(v), float(np.clip(omega, -c.max_omega, c.max_omega))

    def _visible_carrot(self, x: float, y: float, th: float, laser: np.ndarray | None) -> np.ndarray:
        """The carrot, pulled in along the path while the laser shows something in front of it
        (so the robot does not cut a corner into the end of a partition)."""
        look = self.cfg.lookahead
        carrot = self.carrot(x, y, look)
        if laser is None or self.angles is None:
            return carrot
        r = np.asarray(laser, float)
        for _ in range(4):
            bearing = _wrap(math.atan2(carrot[1] - y, carrot[0] - x) - th)
            dist = math.hypot(carrot[0] - x, carrot[1] - y)
            if abs(bearing) > self.angles.max() or dist < 0.25:
                return carrot
            near = np.abs(self.angles - bearing) < 0.12
            if not near.any() or float(r[near].min()) > dist + 0.1:
                return carrot
            look *= 0.5
            carrot = self.carrot(x, y, look)
        return carrot

    def _avoid(self, r: np.ndarray, v: float, omega: float, err: float, dist_goal: float) -> tuple[float, float]:
        c = self.cfg
        if v <= 0.0:  # turning on the spot: a near-round body can always do that
            return v, omega
        px, py = r * self._cos, r * self._sin  # hits in the robot frame (x forward, y left)
        ahead = (px > 0) & (np.abs(py) < c.half_width + 0.05)
        front = float(px[ahead].min()) - c.body_front if ahead.any() else np.inf
        # lateral repulsion from near points beside and ahead of the body
        side = (px > -0.1) & (px < 1.0) & (np.abs(py) < c.avoid_distance + c.half_width)
        if side.any():
            gap = np.clip(np.abs(py[side]) - c.half_width, 0.02, None)
            push = np.clip((c.avoid_distance - gap) / c.avoid_distance, 0.0, 1.0) ** 2
            omega -= c.avoid_gain * float(np.sum(push * np.sign(py[side]) * (1.0 - np.clip(px[side], 0, 1) * 0.5))) \
                / max(1.0, side.sum() / 8.0)
        # corridor centring: side walls within the span on both sides, a little ahead
        band = (px > 0.0) & (px < 1.2)
        left = band & (py > 0) & (py < c.centre_span)
        right = band & (py < 0) & (py > -c.centre_span)
        if left.any() and right.any() and abs(err) < 0.5:
            offset = 0.5 * (float(py[left].min()) + float(py[right].max()))  # >0: the middle is to the left
            omega += c.centre_gain * offset
        if front < dist_goal:  # something nearer than the goal straight ahead
            if front < c.stop_clearance:
                v = 0.0
                if abs(omega) < 0.3:
                    lf = float(np.mean(r[self.angles > 0.2])) if (self.angles > 0.2).any() else 0.0
                    rt = float(np.mean(r[self.angles < -0.2])) if (self.angles < -0.2).any() else 0.0
                    omega = 0.6 if lf >= rt else -0.6
            elif front < c.slow_clearance:
                v *= 0.3 + 0.7 * (front - c.stop_clearance) / (c.slow_clearance - c.stop_clearance)
        return v, omega


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
