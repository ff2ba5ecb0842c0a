"""The data of one simulator step, as the simulator produces it and a log reader gives it back."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SensorFrame:
    """One frame: time, noisy odometry, sensor data and ground truth (for scoring only).

    * ``t``: time at the end of the step (s); ``dt``: step length (s).
    * ``v``, ``omega``: noisy wheel odometry over the step (m/s, rad/s CCW).
    * ``odometry``: every odometry sample of the step, (k, 3) rows ``t, v, omega``
      (one row unless the odometry rate is higher than the frame rate).
    * ``images``: by camera name (``forward``, ``panorama``, ``ptz``): uint8 (H, W)
      grayscale or (H, W, 3) RGB, row 0 at the top.
    * ``laser``: float32 ranges (m), right to left over the laser's field of view; None if absent.
    * ``sonar``: float32 ranges (m) of the sonar ring; None if absent.
    * ``ptz``: (pan_deg, tilt_deg, zoom, moving) or None.
    * ``x``, ``y``, ``theta``: ground-truth pose (m, rad); never give it to the mapper.
    * ``collision``: the robot touched a wall, furniture, a door or a person during the step.
    * ``person_contact``: of those, the robot's footprint overlapped a walking person at the
      end of the step (people are kinematic: they walk through the robot, not into it).
    * ``clipped``: the commanded (v, omega) exceeded the limits and was clipped.
    * ``v_cmd``, ``omega_cmd``: the command after clipping.
    """

    t: float
    dt: float
    v: float
    omega: float
    images: dict[str, np.ndarray] = field(default_factory=dict)
    laser: np.ndarray | None = None
    sonar: np.ndarray | None = None
    ptz: np.ndarray | None = None
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    collision: bool = False
    person_contact: bool = False
    clipped: bool = False
    v_cmd: float = 0.0
    omega_cmd: float = 0.0
    odometry: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def pose(self) -> tuple[float, float, float]:
        """Ground-truth (x, y, theta)."""
        return (self.x, self.y, self.theta)
