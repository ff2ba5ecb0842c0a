"""A route follower: pure pursuit over waypoints, laser-based obstacle avoidance, collision recovery.

It plays the guide who drives the robot around a floor: it is given the ground-truth
pose (it is not part of the robot's mind) and the laser scan, and returns (v, omega).
Non-loop routes are driven back and forth; loops go round and round.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.config import RobotConfig
from sim.errors import ConfigError


@dataclass(frozen=True)
class FollowerConfig:
    """Pure-pursuit and avoidance parameters.

    Routes are validated to keep clear of walls and furniture, so the laser mainly
    guards against what moves (people, doors): the robot stops for anything inside the
    strip it is about to sweep, steers gently away from near side obstacles, and may
    always turn on the spot (its footprint is nearly round).
    """

    lookahead: float = 0.7  # m, carrot distance along the path
    waypoint_radius: float = 0.35  # m, a waypoint counts as reached within this
    turn_in_place_deg: float = 50.0  # heading error above which the robot turns on the spot
    max_omega: float = 1.2  # rad/s
    side_margin: float = 0.06  # m added to the half width for the swept strip
    stop_gap: float = 0.12  # m between the bumper and an obstacle in the strip: stop
    slow_gap: float = 0.8  # m: slow down below this gap
    avoid_distance: float = 0.35  # m from the body side: steer away from nearer points
    avoid_gain: float = 0.6
    laser_x: float = 0.16  # laser position ahead of the axle
    backoff_s: float = 1.0  # after a collision (or blocked this long), reverse this long
    blocked_s: float = 6.0


class RouteFollower:
    """Follows ``waypoints`` (N, 2) repeatedly; ``command(pose, laser, collision)`` -> (v, omega)."""

    def __init__(self, waypoints, loop: bool, robot: RobotConfig, laser_angles: np.ndarray | None,
                 config: FollowerConfig | None = None, speed: float | None = None) -> None:
        pts = np.asarray(waypoints, float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ConfigError("a route needs at least two (x, y) waypoints", field="waypoints", value=pts.shape)
        self.loop = loop
        self.robot = robot
        self.cfg = config or FollowerConfig()
        self.speed = robot.cruise_speed if speed is None else speed
        self.angles = None if laser_angles is None else np.asarray(laser_angles, float)
        self._forward_path = pts
        self._path = np.vstack([pts, pts[:1]]) if loop else pts
        self.target = 1
        self.laps = 0
        self.collisions = 0
        self._backoff = 0.0
        self._blocked = 0.0

    @property
    def path(self) -> np.ndarray:
        """The waypoints of the current pass."""
        return self._path

    def _advance_pass(self) -> None:
        self.laps += 1
        if not self.loop:
            self._path = self._path[::-1].copy()
        self.target = 1

    def _carrot(self, x: float, y: float) -> np.ndarray:
        """Point ``lookahead`` ahead of the robot's projection on the current segment."""
        p = self._path
        while True:
            a, b = p[self.target - 1], p[self.target]
            if math.hypot(b[0] - x, b[1] - y) < self.cfg.waypoint_radius:
                if self.target + 1 >= len(p):
                    self._advance_pass()
                    p = self._path
                else:
                    self.target += 1
                continue
            break
        seg = b - a
        L = float(np.hypot(*seg))
        s = 0.0 if L < 1e-9 else float(np.clip(np.dot([x - a[0], y - a[1]], seg) / L**2, 0.0, 1.0))
        remaining = self.cfg.lookahead
        point = a + s * seg
        i = self.target
        while remaining > 0 and i < len(p):
            nxt = p[i]
            d = float(np.hypot(*(nxt - point)))
            if d >= remaining:
                return point + (nxt - point) * (remaining / d)
            remaining -= d
            point = nxt
            i += 1
            if i > self.target:  # never look past the segment after the next waypoint
                break
        return point

    def command(self, pose: tuple[float, float, float], laser: np.ndarray | None = None, collision: bool = False,
                dt: float = 0.1) -> tuple[float, float]:
        """(v, omega) toward the route, stopping for obstacles in the way; reverses briefly after a collision."""
        c = self.cfg
        x, y, th = pose
        if collision and self._backoff <= 0:
            self.collisions += 1
            self._backoff = c.backoff_s
        carrot = self._carrot(x, y)
        err = _wrap(math.atan2(carrot[1] - y, carrot[0] - x) - th)
        if self._backoff > 0:
            self._backoff -= dt
            return -0.15, 0.0
        dist = math.hypot(carrot[0] - x, carrot[1] - y)
        omega = 2.0 * self.speed * math.sin(err) / max(dist, 0.2)  # pure-pursuit curvature times speed
        v = self.speed * max(0.0, math.cos(err))
        if abs(err) > math.radians(c.turn_in_place_deg):
            return 0.0, math.copysign(c.max_omega * min(1.0, abs(err)), err)
        if laser is not None and self.angles is not None:
            r = np.asarray(laser, float)
            px = r * np.cos(self.angles) + c.laser_x
            py = r * np.sin(self.angles)
            half = self.robot.body_width / 2 + c.side_margin
            front = self.robot.body_length / 2
            in_strip = (px > 0) & (np.abs(py) < half)
            gap = float(px[in_strip].min() - front) if in_strip.any() else np.inf
            if gap < c.stop_gap:
                v = 0.0
                self._blocked += dt
                if self._blocked > c.blocked_s:  # something will not move: back off and try again
                    self._blocked = 0.0
                    self._backoff = c.backoff_s
            else:
                self._blocked = 0.0
                if gap < c.slow_gap:
                    v *= max(0.25, (gap - c.stop_gap) / (c.slow_gap - c.stop_gap))
            side = (px > -front) & (px < front + 0.3) & (np.abs(py) >= half - c.side_margin)
            near = np.clip((c.avoid_distance - (np.abs(py) - half + c.side_margin)) / c.avoid_distance, 0.0, 1.0) * side
            if near.any():
                omega -= c.avoid_gain * float(np.sum(near**2 * np.sign(py))) / max(1.0, float(np.count_nonzero(near)))
        return float(v), float(np.clip(omega, -c.max_omega, c.max_omega))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
