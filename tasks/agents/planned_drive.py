"""Drives to a point along the local planner's path round what the laser sees.

The object searcher and the fetch agent go from node to node of their navigation graph. Turned
toward the next node and driven straight on a drifting estimate, the base stops at the first
desk or door jamb in the way; on the local planner's path (:class:`tasks.driving.LocalPlanner`,
the delivery navigator's, on a rolling laser grid in the odometry frame) it goes round them and
through a doorway where the laser shows it. Only odometry and the laser are used.

:func:`drive_planned` is the loop both use; :class:`PlannedDriving` gives it to a world that
takes velocity slices (:class:`tasks.object_search.SearchWorld`), wrapping that world so the
searcher's ``go_to`` drives by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tasks.agents.scan_tracking import advance, compose
from tasks.errors import check_config_fields


@dataclass(frozen=True)
class PlannedDriveConfig:
    """When a planned drive ends: arrived by odometry, or stalled (counted as blocked)."""

    arrive_m: float = 0.15           # the drive ends this near its target (by odometry) ...
    stall_s: float = 12.0            # ... or when it has not come stall_m nearer in this long
    stall_m: float = 0.2
    cruise_mps: float = 0.4          # for the drive's time limit: 3x the straight line's time + 30 s
    laser_max_m: float = 8.0

    def __post_init__(self) -> None:
        check_config_fields(self, "planned_drive", positive=("arrive_m", "stall_s", "stall_m", "cruise_mps",
                                                             "laser_max_m"))


def drive_planned(local, odom: np.ndarray, laser: Callable[[], np.ndarray], clock: Callable[[], float],
                  step: Callable[[float, float], float], dx: float, dy: float,
                  config: PlannedDriveConfig) -> bool:
    """Drive to (``dx``, ``dy``) of the robot's frame now (x ahead, y left) on ``local``'s path.

    ``odom`` is the live odometry pose (``step`` moves it and feeds ``local`` the slice's scan);
    ``step(v, omega)`` commands one slice and returns its length (s). True when it ended blocked
    (no ``stall_m`` nearer along the planner's path for ``stall_s``, or past its time limit),
    False on arrival (by odometry, ``arrive_m``)."""
    c = config
    target = compose(odom, (dx, dy, 0.0))[:2]
    local.forget_path()
    best, best_t, t = math.inf, 0.0, 0.0
    limit_s = 3.0 * math.hypot(dx, dy) / c.cruise_mps + 30.0
    while t < limit_s:
        if float(np.hypot(*(target - odom[:2]))) < c.arrive_m:
            return False
        v, w = local.command(odom, laser(), target, clock())
        # progress is along the planner's path (a detour round a desk is progress); a new plan
        # a metre longer than the best so far starts the count afresh
        left = local.remaining_m(odom, target)
        if left < best - c.stall_m or left > best + 1.0:
            best, best_t = left, t
        elif t - best_t > c.stall_s:
            return True
        t += step(v, w)
    return True


class PlannedDriving:
    """A world that takes velocity slices, wrapped so that drives follow the local planner.

    Everything the wrapped world has passes through; its motions (``turn``, ``forward``,
    ``tour``, ``velocity``) also feed the dead-reckoned odometry and the planner's laser grid,
    and :meth:`drive` (with :attr:`local` set, the object searcher's ``go_to`` uses it) drives
    along the planner's path."""

    def __init__(self, world, config: PlannedDriveConfig | None = None) -> None:
        from tasks.driving import LocalMapConfig, LocalPlanner

        self.world = world
        self.drive_config = config or PlannedDriveConfig()
        self.odom = np.zeros(3)
        self.local = LocalPlanner(world.laser_angles, LocalMapConfig(laser_forward_m=world.laser_forward_m,
                                                                     max_range=self.drive_config.laser_max_m))
        self.drives = 0
        self.blocked = 0

    def __getattr__(self, name: str):
        return getattr(self.world, name)

    def _absorb(self, motion):
        dt = self.world.config.slice_s
        for odo, scan in zip(motion.odometry, motion.scans):
            advance(self.odom, odo.forward_m, odo.turn_rad, 1.0)
            self.local.integrate(self.odom, scan, dt)
        return motion

    def turn(self, angle_rad: float):
        return self._absorb(self.world.turn(angle_rad))

    def forward(self, distance_m: float):
        return self._absorb(self.world.forward(distance_m))

    def tour(self, waypoints):
        return self._absorb(self.world.tour(waypoints))

    def velocity(self, v: float, omega: float):
        return self._absorb(self.world.velocity(v, omega))

    def drive(self, dx: float, dy: float):
        """Drive to (``dx``, ``dy``) of the robot's frame (see :func:`drive_planned`); the
        motion's slices, ``blocked`` when it stalled."""
        from tasks.object_search import MotionResult

        out = MotionResult()
        if self.local.origin is None:  # nothing driven yet: the grid starts from the scan now
            self.local.integrate(self.odom, self.world.laser(), 0.0)

        def step(v: float, w: float) -> float:
            out.extend(self.velocity(v, w))
            return self.world.config.slice_s

        out.blocked = drive_planned(self.local, self.odom, self.world.laser, lambda: self.world.clock, step,
                                    dx, dy, self.drive_config)
        self.drives += 1
        self.blocked += int(out.blocked)
        return out
