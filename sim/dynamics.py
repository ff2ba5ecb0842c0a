"""The world's own motion: doors on their schedules, people on their paths, lighting, furniture.

Everything here is a pure function of time (and of the episode seed for furniture), so a
replay with the same seed reproduces the same world. Doors and people are mocap bodies
posed once per frame; furniture is displaced before the world is compiled.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np

from sim.config import LightingConfig
from sim.floorplan import FloorPlan, Furniture
from sim.sensors import apply_lighting, light_level
from sim.world import WorldIndex

DOOR_SWING_S = 1.5  # seconds for a door to slide fully open or shut
# Doors slide along their wall: an open leaf lies at angle 0 from DoorBody.yaw, starting at
# DoorBody.hinge (kept so code written for swinging doors still finds the open leaf).
DOOR_OPEN_ANGLE = 0.0


def displace_furniture(plan: FloorPlan, rng: np.random.Generator, jitter_m: float) -> tuple[Furniture, ...]:
    """The plan's furniture with every ``movable`` piece shifted by up to ``jitter_m`` and turned a little."""
    out = []
    for f in plan.furniture:
        if f.movable and jitter_m > 0:
            dx, dy = rng.uniform(-jitter_m, jitter_m, 2)
            dth = rng.uniform(-0.15, 0.15)
            f = replace(f, x=f.x + float(dx), y=f.y + float(dy), theta=f.theta + float(dth))
        out.append(f)
    return tuple(out)


def door_opening(schedule: tuple[float, ...], open_at_start: bool, t: float) -> float:
    """Fraction open (0 shut .. 1 open) at ``t``, moving over DOOR_SWING_S after each toggle."""
    times = np.asarray(schedule, float)
    k = int(np.searchsorted(times, t, side="right"))
    is_open = open_at_start ^ (k % 2 == 1)
    if k == 0:
        return 1.0 if is_open else 0.0
    progress = min(1.0, (t - times[k - 1]) / DOOR_SWING_S)
    return progress if is_open else 1.0 - progress


class WorldDynamics:
    """Poses doors and people and sets the lighting for a time ``t``."""

    def __init__(self, plan: FloorPlan, index: WorldIndex, lighting: LightingConfig,
                 doors_move: bool = True, people_move: bool = True) -> None:
        self.plan = plan
        self.index = index
        self.lighting = lighting
        self.doors_move = doors_move
        self.people_move = people_move
        self._doors = {d.id: d for d in plan.doors}
        self._people = {p.id: p for p in plan.people}

    def door_states(self, t: float) -> dict[str, float]:
        """Opening fraction of every door at ``t``."""
        out = {}
        for body in self.index.doors:
            d = self._doors[body.name]
            out[body.name] = door_opening(d.schedule if self.doors_move else (), d.open, t)
        return out

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, t: float) -> None:
        """Move every mocap body and set the light level for time ``t``."""
        for body, frac in zip(self.index.doors, self.door_states(t).values()):
            shift = frac * body.width
            data.mocap_pos[body.mocap, :2] = (body.closed[0] + shift * body.slide[0], body.closed[1] + shift * body.slide[1])
        for body in self.index.people:
            p = self._people[body.name]
            tt = t if self.people_move else 0.0
            x, y = p.position_at(tt)
            data.mocap_pos[body.mocap, :2] = (x, y)
            if self.people_move:
                nx, ny = p.position_at(tt + 0.1)
                if abs(nx - x) + abs(ny - y) > 1e-9:
                    yaw = math.atan2(ny - y, nx - x)
                    data.mocap_quat[body.mocap] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        for obj in self.index.objects:
            x, y, z, yaw = obj.pose
            data.mocap_pos[obj.mocap] = (x, y, z)
            data.mocap_quat[obj.mocap] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        apply_lighting(model, self.lighting, light_level(self.lighting, t))
