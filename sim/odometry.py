"""Wheel-encoder odometry: (v, omega) from wheel rotation through a per-scenario noise model.

Encoders count wheel rotation, so slip, wheel-diameter calibration error and a heading
drift enter exactly where they do on a real Pioneer. The systematic errors (distance
scale sign, per-wheel scale, heading-bias sign) are drawn once per episode from the
generator; slip and rate noise are drawn per sample.
"""

from __future__ import annotations

import math

import numpy as np

from sim.config import OdometryNoise, RobotConfig


class WheelOdometry:
    """Turns wheel-angle increments over ``dt`` into noisy (v, omega)."""

    def __init__(self, robot: RobotConfig, noise: OdometryNoise, rng: np.random.Generator) -> None:
        self.robot = robot
        self.noise = noise
        self.rng = rng
        sign = 1.0 if rng.random() < 0.5 else -1.0
        common = 1.0 + sign * noise.distance_scale_error
        self.scale_left = common * (1.0 + rng.normal(0.0, noise.wheel_scale_sigma)) if noise.wheel_scale_sigma > 0 else common
        self.scale_right = common * (1.0 + rng.normal(0.0, noise.wheel_scale_sigma)) if noise.wheel_scale_sigma > 0 else common
        bias_sign = 1.0 if rng.random() < 0.5 else -1.0
        self.heading_bias = bias_sign * math.radians(noise.heading_bias_deg_per_min) / 60.0  # rad/s
        self._last: tuple[float, float] | None = None

    def reset(self, left_angle: float, right_angle: float) -> None:
        """Start counting from the current wheel angles."""
        self._last = (left_angle, right_angle)

    def sample(self, left_angle: float, right_angle: float, dt: float) -> tuple[float, float]:
        """(v, omega) measured over the last ``dt`` seconds ending at these wheel angles."""
        if self._last is None:
            self._last = (left_angle, right_angle)
        r = self.robot.wheel_radius
        dl = (left_angle - self._last[0]) * r * self.scale_left
        dr = (right_angle - self._last[1]) * r * self.scale_right
        self._last = (left_angle, right_angle)
        n = self.noise
        if n.slip_sigma > 0:
            dl += self.rng.normal(0.0, n.slip_sigma * math.sqrt(abs(dl)))
            dr += self.rng.normal(0.0, n.slip_sigma * math.sqrt(abs(dr)))
        v = (dl + dr) / 2.0 / dt
        omega = (dr - dl) / self.robot.track / dt
        if self.heading_bias and (dl or dr):
            omega += self.heading_bias
        if n.omega_sigma > 0:
            omega += self.rng.normal(0.0, n.omega_sigma)
        return v, omega


def integrate(v: np.ndarray, omega: np.ndarray, dt: np.ndarray | float, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Dead reckoning: poses (N+1, 3) from (v, omega) held for ``dt`` each (exact arcs)."""
    v = np.asarray(v, float)
    omega = np.asarray(omega, float)
    dt = np.broadcast_to(np.asarray(dt, float), v.shape)
    dth = omega * dt
    theta = start[2] + np.concatenate([[0.0], np.cumsum(dth)])
    small = np.abs(dth) < 1e-9
    # chord length of the arc, along the mid heading
    chord = np.where(small, v * dt, 2 * v / np.where(small, 1.0, omega) * np.sin(dth / 2))
    mid = theta[:-1] + dth / 2
    x = start[0] + np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    y = start[1] + np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    return np.column_stack([x, y, theta])
