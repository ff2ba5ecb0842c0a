"""The simulator facade: a floor plan, a robot, its sensors, stepped at a fixed frame rate.

Typical use::

    sim = Simulator("office_small", SimConfig(), seed=0)
    frame = sim.reset()
    while frame.t < 60:
        frame = sim.step(0.4, 0.0)          # (v m/s, omega rad/s) held for config.frame_dt
        frame.images["forward"], frame.v, frame.omega, frame.laser, frame.pose

Each ``step`` runs ``config.substeps`` physics steps, samples the wheel encoders,
moves doors and people, renders every camera in one pass and casts the laser.
All randomness comes from ``seed``: the same seed gives the same frames.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from sim.config import SimConfig
from sim.dynamics import WorldDynamics, displace_furniture
from sim.errors import SimError
from sim.floorplan import FloorPlan
from sim.frame import SensorFrame
from sim.odometry import WheelOdometry
from sim.robot import DiffDrive, RobotIds, quat_yaw
from sim.sensors import SensorSuite
from sim.world import compile_world, start_pose

__all__ = ["Simulator", "SensorFrame", "SimConfig"]


def _load_plan(floorplan: FloorPlan | str | os.PathLike) -> FloorPlan:
    if isinstance(floorplan, FloorPlan):
        return floorplan
    from sim.floorplan import load_floorplan

    return load_floorplan(floorplan)


class Simulator:
    """One robot in one floor plan.

    ``floorplan``: a :class:`FloorPlan` or a built-in name / JSON path. ``seed`` fixes
    the odometry errors, sensor noise and the furniture displacement of this episode.
    """

    def __init__(self, floorplan: FloorPlan | str | os.PathLike, config: SimConfig | None = None, seed: int = 0) -> None:
        self.plan = _load_plan(floorplan)
        self.config = config or SimConfig()
        self.seed = int(seed)
        self._built_seed: int | None = None
        self.sensors: SensorSuite | None = None
        self._build(self.seed)
        self._reset_state(None, None)
        # the t = 0 frame's laser / sonar noise is drawn as reset draws it (so stepping on
        # from here repeats), but no image: no GL context exists until the first reset or
        # step, so a process forked after construction (AsyncVectorEnv) renders safely
        self._frame(0.0, [], False, False, False, render=False)

    # -- construction --------------------------------------------------------------

    def _build(self, seed: int) -> None:
        cfg = self.config
        if self.sensors is not None:
            self.sensors.close()
        furniture_rng, self._noise_seed = self._seed_sequences(seed)
        furniture = (
            displace_furniture(self.plan, np.random.default_rng(furniture_rng), cfg.furniture_jitter_m)
            if cfg.displace_furniture else self.plan.furniture
        )
        self.furniture = furniture
        self.model, self.index = compile_world(self.plan, cfg, furniture=furniture)
        self.data = mujoco.MjData(self.model)
        self.ids = RobotIds.from_model(self.model)
        self.sensors = SensorSuite(self.model, cfg.sensors)
        self.dynamics = WorldDynamics(self.plan, self.index, cfg.lighting, cfg.door_schedule, cfg.people,
                                      cfg.door_safety, cfg.people_yield_s, cfg.people_sidestep_m)
        self.drive = DiffDrive(cfg.robot)
        robot_geoms = np.zeros(self.model.ngeom, bool)
        robot_geoms[self.ids.geoms] = True
        self._robot_geom = robot_geoms
        self._floor = self.index.floor_geom
        r = cfg.robot
        self._robot_radius = 0.5 * float(np.hypot(r.body_length, r.track + r.wheel_width))
        self._built_seed = seed

    @staticmethod
    def _seed_sequences(seed: int) -> list[np.random.SeedSequence]:
        """(furniture, noise) seed sequences of a world seed."""
        return np.random.SeedSequence([seed, 1]).spawn(2)

    def reset(self, seed: int | None = None, pose: tuple[float, float, float] | None = None) -> SensorFrame:
        """Start an episode (a new ``seed`` rebuilds the world); returns the frame at t = 0."""
        self._reset_state(seed, pose)
        return self._frame(0.0, [], False, False, False)

    def _reset_state(self, seed: int | None, pose: tuple[float, float, float] | None) -> None:
        """Everything ``reset`` does but the frame (its sensors read nothing)."""
        if seed is not None and int(seed) != self._built_seed:
            self.seed = int(seed)
            self._build(self.seed)
        elif seed is not None:
            # Same seed again: restart the noise streams so the episode repeats exactly.
            self._noise_seed = self._seed_sequences(self.seed)[1]
        cfg = self.config
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        x, y, th = pose if pose is not None else start_pose(self.plan, cfg.start_place)
        self._place_robot(x, y, th)
        odo_rng, sensor_rng = (np.random.default_rng(s) for s in self._noise_seed.spawn(2))
        self._sensor_rng = sensor_rng
        self.odometry = WheelOdometry(cfg.robot, cfg.odometry, odo_rng)
        self.odometry.reset(*self._wheel_angles())
        self.drive.reset()
        if self.sensors.ptz is not None:
            self.sensors.ptz.reset()
        self.dynamics.reset()
        self.dynamics.apply(m, d, 0.0)
        mujoco.mj_forward(m, d)
        self.t = 0.0
        self._steps = 0
        self._frame_index = 0
        self._odo_every = max(1, int(round((cfg.odometry_dt or cfg.frame_dt) / cfg.timestep)))
        self._odo_counter = 0

    def _place_robot(self, x: float, y: float, theta: float) -> None:
        q = self.ids.free_qpos
        self.data.qpos[q : q + 3] = (x, y, self.config.robot.wheel_radius)
        self.data.qpos[q + 3 : q + 7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        self.data.qvel[self.ids.free_qvel : self.ids.free_qvel + 6] = 0.0

    def set_pose(self, x: float, y: float, theta: float) -> SensorFrame:
        """Teleport the robot (at rest) and return a fresh frame at the current time (tests, tasks)."""
        self._place_robot(x, y, theta)
        self.drive.reset()
        mujoco.mj_forward(self.model, self.data)
        self.odometry.reset(*self._wheel_angles())
        return self._frame(0.0, [], False, False, False)

    # -- stepping ------------------------------------------------------------------

    def step(self, v: float, omega: float) -> SensorFrame:
        """Drive with (v m/s, omega rad/s) for one frame and return what the sensors saw.

        Commands beyond the speed limits are clipped (``frame.clipped``); NaN or inf
        raise :class:`sim.errors.CommandError`.
        """
        cfg = self.config
        m, d = self.model, self.data
        clipped = self.drive.command(v, omega)
        ids = self.ids
        dt = cfg.timestep
        samples: list[tuple[float, float, float]] = []
        collision = False
        for k in range(cfg.substeps):
            wl, wr = self.drive.advance(dt)
            d.ctrl[ids.left_act] = wl
            d.ctrl[ids.right_act] = wr
            mujoco.mj_step(m, d)
            if not collision and k % 4 == 3 and d.ncon:  # contacts last longer than 20 ms
                collision = self._touching()
            self._odo_counter += 1
            if self._odo_counter >= self._odo_every:
                self._odo_counter = 0
                t_s = (self._steps + k + 1) * dt
                ov, ow = self.odometry.sample(*self._wheel_angles(), self._odo_every * dt)
                samples.append((t_s, ov, ow))
        if not np.isfinite(d.qpos).all():
            raise SimError("physics diverged (NaN state)", field="qpos", value=d.qpos[:7].tolist())
        self._steps += cfg.substeps
        self.t = self._steps * dt  # integer step count: no drift from summing floats
        self._frame_index += 1
        # the world as it is at the end of the step: doors (their safety sensors see the
        # robot where it stands now), people, light
        q = ids.free_qpos
        self.dynamics.sense(self.t, (float(d.qpos[q]), float(d.qpos[q + 1])), self._robot_radius, cfg.substeps * dt)
        self.dynamics.apply(m, d, self.t)
        if self.index.doors or self.index.people:
            mujoco.mj_kinematics(m, d)
        person = self._near_person()
        if self.sensors.ptz is not None:
            self.sensors.ptz.advance(cfg.substeps * dt)
        return self._frame(cfg.substeps * dt, samples, collision or person, person, clipped)

    def ptz_command(self, pan: float | None = None, tilt: float | None = None, zoom: float | None = None) -> bool:
        """Aim the pan-tilt-zoom camera (degrees, zoom factor); it slews at finite rates. Returns True if clipped."""
        if self.sensors.ptz is None:
            raise SimError("this configuration has no PTZ camera", field="sensors.ptz", value=None)
        return self.sensors.ptz.command(pan, tilt, zoom)

    def _touching(self) -> bool:
        """Any contact between the robot and something other than the floor (the chassis on the floor: tipped)."""
        d = self.data
        g = d.contact.geom[: d.ncon]
        robot = self._robot_geom[g]
        other = np.where(robot[:, 0], g[:, 1], g[:, 0])
        mine = np.where(robot[:, 0], g[:, 0], g[:, 1])
        mask = (robot[:, 0] ^ robot[:, 1]) & ((other != self._floor) | (mine == self.ids.chassis_geom))
        return bool(mask.any())

    def _near_person(self) -> bool:
        """The robot's footprint overlaps a walking person (people do not push it physically)."""
        if not self.index.people:
            return False
        x, y, _ = self.pose
        centres = self.data.mocap_pos[[p.mocap for p in self.index.people], :2]
        reach = np.array([p.radius for p in self.index.people]) + self._robot_radius
        return bool(np.any(np.hypot(centres[:, 0] - x, centres[:, 1] - y) < reach))

    def _wheel_angles(self) -> tuple[float, float]:
        return float(self.data.qpos[self.ids.left_qpos]), float(self.data.qpos[self.ids.right_qpos])

    def _frame(self, dt: float, samples: list, collision: bool, person_contact: bool, clipped: bool,
               render: bool = True) -> SensorFrame:
        readings = self.sensors.read(self.data, self._sensor_rng, render=render)
        odo = np.asarray(samples, float).reshape(-1, 3)
        if len(odo):
            v, w = float(odo[:, 1].mean()), float(odo[:, 2].mean())
        else:
            v = w = 0.0
        x, y, th = self.pose
        ptz = self.sensors.ptz.state.as_array() if self.sensors.ptz is not None else None
        return SensorFrame(
            t=self.t, dt=dt, v=v, omega=w, images=readings.images, laser=readings.laser, sonar=readings.sonar,
            ptz=ptz, x=x, y=y, theta=th, collision=collision, person_contact=person_contact, clipped=clipped,
            v_cmd=self.drive._target[0], omega_cmd=self.drive._target[1], odometry=odo,
        )

    # -- ground truth --------------------------------------------------------------

    @property
    def pose(self) -> tuple[float, float, float]:
        """Ground-truth (x, y, theta) of the axle midpoint."""
        q = self.ids.free_qpos
        qp = self.data.qpos
        return float(qp[q]), float(qp[q + 1]), quat_yaw(qp[q + 3 : q + 7])

    def room(self) -> str | None:
        """Name of the room or corridor the robot is in (None between polygons)."""
        x, y, _ = self.pose
        return self.plan.room_at(x, y)

    def object_poses(self) -> dict[str, tuple[float, float, float, float]]:
        """Ground-truth (x, y, z, yaw) of every searchable object present in the world."""
        return {o.name: o.pose for o in self.index.objects}

    def door_states(self) -> dict[str, float]:
        """How far open each door is now (0 shut .. 1 open)."""
        return self.dynamics.door_states(self.t)

    @property
    def camera_names(self) -> list[str]:
        return self.sensors.camera_names

    def close(self) -> None:
        """Release the renderer (also happens at garbage collection)."""
        if self.sensors is not None:
            self.sensors.close()

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
