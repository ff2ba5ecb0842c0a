"""The world's own motion: doors on their schedules, people on their paths, lighting, furniture.

Everything here is a function of time (and of the episode seed for furniture), so a replay
with the same seed reproduces the same world. The one exception is a door's safety sensor:
a closing door holds open while the robot is in its doorway, which depends on where the
robot drove (still deterministic); so, with ``people_yield_s``, is a walker's pause for the
robot in its way. Doors and people are mocap bodies posed once per frame;
furniture is displaced before the world is compiled.
"""

from __future__ import annotations

import math
from dataclasses import replace
from numbers import Real

import mujoco
import numpy as np

from sim.config import LightingConfig
from sim.errors import ConfigError
from sim.floorplan import FloorPlan, Furniture
from sim.sensors import apply_lighting, light_level
from sim.world import WorldIndex

DOOR_SWING_S = 1.5  # seconds for a door to slide fully open or shut
# Doors slide along their wall: an open leaf lies at angle 0 from DoorBody.yaw, starting at
# DoorBody.hinge (kept so code written for swinging doors still finds the open leaf).
DOOR_OPEN_ANGLE = 0.0
DOOR_SENSOR_MARGIN_M = 0.05  # a door's safety sensor sees a body this far beyond the leaf's track
PERSON_YIELD_GAP_M = 0.4  # with people_yield_s, a walker stops while the robot's body is this near ahead of its own
PERSON_PASS_GAP_M = 0.15  # with people_sidestep_m, a walker passes the robot's body this far off its own
PERSON_SIDESTEP_LOOK_M = 1.5  # ... and starts stepping aside when the robot is this near ahead (body to body)
PERSON_SIDESTEP_SPEED = 0.5  # ... at this many m/s sideways (and back onto its path once past)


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
                 doors_move: bool = True, people_move: bool = True, door_safety: bool = True,
                 people_yield_s: float = 0.0, people_sidestep_m: float = 0.0) -> None:
        for name, value, unit in (("people_yield_s", people_yield_s, "seconds"),
                                  ("people_sidestep_m", people_sidestep_m, "metres")):
            if isinstance(value, bool) or not (isinstance(value, Real) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be a finite number of {unit} >= 0", field=f"sim.{name}", value=value)
        self.plan = plan
        self.index = index
        self.lighting = lighting
        self.doors_move = doors_move
        self.people_move = people_move
        self.door_safety = door_safety
        self.people_yield_s = float(people_yield_s)
        self.people_sidestep_m = float(people_sidestep_m)
        self._doors = {d.id: d for d in plan.doors}
        self._people = {p.id: p for p in plan.people}
        self._walkers = [self._people[b.name] for b in index.people]
        # time (s) each walker has stood waiting for the robot: it is where its path puts it
        # at t - wait (exactly t while it never waited)
        self._wait = np.zeros(len(self._walkers))
        self._waiting = np.zeros(len(self._walkers))  # how long each has had the robot in its way, this time
        self._side = np.zeros(len(self._walkers))  # how far each walks to the left of its path (m), stepping aside
        self._free_space = None  # the plan's walls and furniture as a clearance grid (built when first needed)
        bodies = index.doors
        self._door_centre = np.array([b.closed for b in bodies], float).reshape(-1, 2)
        self._door_along = np.array([b.slide for b in bodies], float).reshape(-1, 2)
        self._door_half = np.array([(b.width / 2, b.depth / 2) for b in bodies], float).reshape(-1, 2)
        self._hold = np.zeros(len(bodies))
        self._opening = self._scheduled(0.0)  # as the doors stood at the last sense()

    def reset(self) -> None:
        """Forget the doors' safety holds and the walkers' waits (a new episode from t = 0)."""
        self._hold = np.zeros(len(self._hold))
        self._opening = self._scheduled(0.0)
        self._wait = np.zeros(len(self._walkers))
        self._waiting = np.zeros(len(self._walkers))
        self._side = np.zeros(len(self._walkers))

    def person_times(self, t: float) -> np.ndarray:
        """Where along its path each walker (``index.people`` order) is at ``t``: the path's time."""
        if not self.people_move:
            return np.zeros(len(self._walkers))
        return np.maximum(t - self._wait, 0.0)

    def _on_paths(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Where each walker's path puts it at ``t`` (N, 2) and where 0.1 s further on (N, 2)."""
        times = self.person_times(t)
        here = np.array([p.position_at(tt) for p, tt in zip(self._walkers, times)], float).reshape(-1, 2)
        ahead = np.array([p.position_at(tt + 0.1) for p, tt in zip(self._walkers, times)], float).reshape(-1, 2)
        return here, ahead - here

    @staticmethod
    def _unit(step: np.ndarray) -> np.ndarray:
        """Rows of ``step`` scaled to length 1 (zero rows stay zero: a walker standing still)."""
        norm = np.hypot(step[:, 0], step[:, 1])
        return np.where(norm[:, None] > 1e-9, step / np.maximum(norm, 1e-12)[:, None], 0.0)

    def walker_positions(self, t: float) -> np.ndarray:
        """(N, 2) where each walker (``index.people`` order) stands at ``t`` (ground truth): on its
        path, or beside it while it steps round the robot (``people_sidestep_m``)."""
        return self._stepped_aside(*self._on_paths(t))

    def _stepped_aside(self, here: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Path positions ``here`` (with the way on, ``step``) moved by each walker's sideways offset."""
        if not self._side.any():
            return here
        way = self._unit(step)
        return here + self._side[:, None] * np.column_stack([-way[:, 1], way[:, 0]])

    def _clearance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from each point (K, 2) to the nearest wall or piece of furniture."""
        if self._free_space is None:
            from sim.occupancy import OccupancyConfig, build_occupancy

            self._free_space = build_occupancy(self.plan, OccupancyConfig(resolution=0.05, robot_radius=0.0, doors="all"))
        return np.asarray(self._free_space.clearance_at(xy[:, 0], xy[:, 1]), float)

    def _step_aside(self, t: float, xy: tuple[float, float], radius: float, dt: float) -> None:
        """Move each walker's sideways offset toward where it passes the robot's body at ``xy``.

        A walker with the robot ahead (within PERSON_SIDESTEP_LOOK_M, body to body) and in its
        lane steps to the nearer side of it that keeps PERSON_PASS_GAP_M clear of the robot, if
        that is at most ``people_sidestep_m`` off its path and clear of walls and furniture where
        it stands and where it passes; with no such side it keeps its line (and, with
        ``people_yield_s``, waits). Once past it steps back onto its path. Sideways at most
        PERSON_SIDESTEP_SPEED."""
        here, step = self._on_paths(t)
        way = self._unit(step)
        left = np.column_stack([-way[:, 1], way[:, 0]])
        rel = np.asarray(xy, float) - here
        along = np.einsum("ij,ij->i", rel, way)
        lateral = np.einsum("ij,ij->i", rel, left)
        radii = np.array([p.radius for p in self._walkers])
        gap = radii + radius + PERSON_PASS_GAP_M
        moving = np.hypot(way[:, 0], way[:, 1]) > 0
        coming = moving & (along > -gap) & (along < gap + PERSON_SIDESTEP_LOOK_M)
        in_lane = np.abs(lateral - self._side) < gap
        target = np.where(coming, self._side, 0.0)
        for i in np.flatnonzero(coming & in_lane):
            sides = sorted((lateral[i] + gap[i], lateral[i] - gap[i]), key=abs)
            for side in sides:
                if abs(side) > self.people_sidestep_m:
                    continue
                probe = here[i] + side * left[i] + np.outer(np.linspace(0.0, max(along[i], 0.0), 4), way[i])
                if np.all(self._clearance(probe) >= radii[i]):
                    target[i] = side
                    break
        step = PERSON_SIDESTEP_SPEED * dt
        self._side = self._side + np.clip(target - self._side, -step, step)

    def in_walkers_way(self, t: float, xy: tuple[float, float], radius: float) -> np.ndarray:
        """Which walkers have a disc (the robot's body) at ``xy`` in their way at ``t``: within
        PERSON_YIELD_GAP_M of touching, and ahead of the walker (less than 90 degrees off the
        way it walks). A walker standing still (before its start, say) has nothing ahead."""
        if not self._walkers:
            return np.zeros(0, bool)
        on_path, heading = self._on_paths(t)
        here = self._stepped_aside(on_path, heading)
        rel = np.asarray(xy, float) - here
        reach = np.array([p.radius for p in self._walkers]) + radius + PERSON_YIELD_GAP_M
        near = np.hypot(rel[:, 0], rel[:, 1]) < reach
        return near & (np.einsum("ij,ij->i", rel, heading) > 1e-12)

    def _scheduled(self, t: float) -> np.ndarray:
        """Every door's opening by its schedule alone."""
        return np.array([door_opening(self._doors[b.name].schedule if self.doors_move else (),
                                      self._doors[b.name].open, t) for b in self.index.doors], float)

    def _openings(self, t: float) -> np.ndarray:
        """Every door's opening at ``t``: its schedule's, or its safety hold's if more open."""
        return np.maximum(self._scheduled(t), self._hold)

    def door_states(self, t: float) -> dict[str, float]:
        """Opening fraction of every door at ``t`` (0 shut .. 1 open)."""
        return {b.name: float(f) for b, f in zip(self.index.doors, self._openings(t))}

    def in_doorways(self, xy: tuple[float, float], radius: float) -> np.ndarray:
        """Which doorways a disc (the robot's body) at ``xy`` overlaps: the strip the leaf shuts
        across, widened by ``radius`` and the sensor's margin."""
        rel = np.asarray(xy, float) - self._door_centre
        along = np.abs(np.einsum("ij,ij->i", rel, self._door_along))
        across = np.abs(rel[:, 0] * self._door_along[:, 1] - rel[:, 1] * self._door_along[:, 0])
        reach = radius + DOOR_SENSOR_MARGIN_M
        return (along < self._door_half[:, 0] + reach) & (across < self._door_half[:, 1] + reach)

    def sense(self, t: float, xy: tuple[float, float], radius: float, dt: float) -> None:
        """Advance the doors' safety sensors by ``dt`` to time ``t``, the robot's body at ``xy``.

        A door that is not fully shut and has the robot in its doorway stops closing and
        slides open again (at its usual speed); once the doorway is clear it shuts over
        DOOR_SWING_S. A shut door never opens for the robot: it stays a closed door.
        With ``people_yield_s`` > 0, a walker with the robot in its way at the step's start
        waits out the step where it stands (a real occupant does not walk through a robot),
        for up to ``people_yield_s`` at a time: then it walks on through (where a real one
        would step round), so a robot stuck before it cannot hold it, and itself, for ever.
        """
        if self.people_sidestep_m > 0 and self.people_move and self._walkers:
            self._step_aside(t - dt, xy, radius, dt)
        if self.people_yield_s > 0 and self.people_move and self._walkers:
            in_way = self.in_walkers_way(t - dt, xy, radius)
            self._wait += np.where(in_way & (self._waiting < self.people_yield_s - 1e-9), dt, 0.0)
            self._waiting = np.where(in_way, self._waiting + dt, 0.0)
        if not self.door_safety or not len(self._hold):
            return
        held = self.in_doorways(xy, radius) & (self._opening > 0.0)
        step = dt / DOOR_SWING_S
        self._hold = np.where(held, np.minimum(1.0, self._opening + step), np.maximum(0.0, self._hold - step))
        self._opening = self._openings(t)

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, t: float) -> None:
        """Move every mocap body and set the light level for time ``t``."""
        for body, frac in zip(self.index.doors, self._openings(t)):
            shift = frac * body.width
            data.mocap_pos[body.mocap, :2] = (body.closed[0] + shift * body.slide[0], body.closed[1] + shift * body.slide[1])
        if self._walkers:
            on_path, step = self._on_paths(t)
            for body, (x, y), (dx, dy) in zip(self.index.people, self._stepped_aside(on_path, step), step):
                data.mocap_pos[body.mocap, :2] = (x, y)
                if self.people_move and abs(dx) + abs(dy) > 1e-9:
                    yaw = math.atan2(dy, dx)
                    data.mocap_quat[body.mocap] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        for obj in self.index.objects:
            x, y, z, yaw = obj.pose
            data.mocap_pos[obj.mocap] = (x, y, z)
            data.mocap_quat[obj.mocap] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        apply_lighting(model, self.lighting, light_level(self.lighting, t))
