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
    """Pure-pursuit and avoidance parameters."""

    lookahead: float = 0.7  # m, carrot distance along the path
    waypoint_radius: float = 0.35  # m, a waypoint counts as reached within this
    turn_in_place_deg: float = 60.0  # heading error above which the robot turns on the spot
    max_omega: float = 1.2  # rad/s
    avoid_distance: float = 0.7  # m, obstacles nearer than this push the heading away
    avoid_gain: float = 0.8
    stop_distance: float = 0.32  # m, front range (from the laser) below which it stops
    slow_distance: float = 0.9  # m, front range below which it slows down
    front_half_angle_deg: float = 25.0
    backoff_s: float = 1.0  # after a collision, reverse this long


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
        """(v, omega) toward the route, away from obstacles; reverses briefly after a collision."""
        c = self.cfg
        x, y, th = pose
        if collision and self._backoff <= 0:
            self.collisions += 1
            self._backoff = c.backoff_s
        carrot = self._carrot(x, y)
        err = _wrap(math.atan2(carrot[1] - y, carrot[0] - x) - th)
        if self._backoff > 0:
            self._backoff -= dt
            return -0.15, float(np.clip(-1.5 * err, -c.max_omega, c.max_omega))
        dist = math.hypot(carrot[0] - x, carrot[1] - y)
        omega = 2.0 * self.speed * math.sin(err) / max(dist, 0.2)  # pure-pursuit curvature times speed
        v = self.speed * max(0.0, math.cos(err))
        if abs(err) > math.radians(c.turn_in_place_deg):
            v = 0.0
            omega = math.copysign(c.max_omega * min(1.0, abs(err)), err)
        if laser is not None and self.angles is not None:
            r = np.asarray(laser, float)
            near = np.clip((c.avoid_distance - r) / c.avoid_distance, 0.0, 1.0)
            # obstacles on the left (positive angle) turn the robot right and vice versa
            omega -= c.avoid_gain * float(np.sum(near**2 * np.sin(self.angles) * np.cos(self.angles).clip(0.2))) / max(1.0, len(r) / 60)
            front = np.abs(self.angles) < math.radians(c.front_half_angle_deg)
            front_min = float(r[front].min()) if front.any() else np.inf
            body_half = self.robot.body_length / 2 - 0.16  # laser sits near the front
            clearance = front_min - max(body_half, 0.0)
            if clearance < c.stop_distance:
                v = 0.0
                if abs(omega) < 0.3:  # blocked straight ahead: turn toward the freer side
                    left = float(np.mean(r[self.angles > 0])) if (self.angles > 0).any() else 0.0
                    right = float(np.mean(r[self.angles < 0])) if (self.angles < 0).any() else 0.0
                    omega = 0.6 if left >= right else -0.6
            elif clearance < c.slow_distance:
                v *= (clearance - c.stop_distance) / (c.slow_distance - c.stop_distance)
        return float(v), float(np.clip(omega, -c.max_omega, c.max_omega))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
