"""The object-search world (paper 004, experiments 1 and 2): a robot with a laser and a
pan-tilt-zoom camera in a floor plan whose objects were left by the seed.

The search agent drives it through its public methods only: base motions (``turn``,
``forward``, one slice at a commanded ``velocity`` for a local planner; or following the
guide's ``tour``), PTZ commands, ``wait`` and ``grab`` (the PTZ
frame as the camera gives it now: blurred until the head has settled, see
:class:`sim.sensors.PTZTiming`), and ``charge`` (processing time). It is given noisy
odometry increments and laser scans, never the true pose. Time is simulated: every motion,
slew, settle, and processing pass advances :attr:`SearchWorld.clock`, so search times
compare with the paper's minutes.

The base moves kinematically (no wheel physics): straight at ``speed_m_s`` and turning in
place at ``turn_rad_s``, each 0.1 s slice with its odometry error, the laser read at the true
pose; a motion stops where the footprint would leave free floor (a bumper). Rendering and the
laser are the simulator's own (:func:`sim.world.build_spec`, :class:`sim.sensors.SensorSuite`).

Ground truth (object poses, the true camera pose of every grabbed frame) is kept for
scorers in :attr:`frames` and :meth:`object_xy`; agents never read it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from tasks.errors import TaskError, check_config_fields


@dataclass(frozen=True)
class SearchWorldConfig:
    """The robot of the search: camera size and mount, base rates, odometry errors."""

    ptz_width: int = 640
    ptz_height: int = 480
    ptz_height_m: float = 1.0        # the camera's height (on a mast: it sees onto tables)
    speed_m_s: float = 0.4           # straight driving speed
    turn_rad_s: float = 0.8          # turning in place
    slice_s: float = 0.1             # odometry and laser every this often
    odo_scale_sigma: float = 0.01    # relative distance error per slice (std)
    odo_turn_sigma: float = 0.01     # relative turn error per slice (std)
    odo_drift_rad_per_m: float = 0.002  # heading error per metre driven (std)
    laser_noise_m: float = 0.01
    guide_leg_m: float = 1.0         # on the guide's tour the robot is re-aimed at the next waypoint this often (it
                                     # follows the person: its heading error does not build up over a long leg; one
                                     # 37 m leg turned straight and driven blind hit a door jamb 0.35 m off its line)

    def __post_init__(self) -> None:
        check_config_fields(self, "search_world", positive=("ptz_height_m", "speed_m_s", "turn_rad_s", "slice_s",
                                                                   "guide_leg_m"),
                            at_least_one=("ptz_width", "ptz_height"))


@dataclass(frozen=True)
class Odometry:
    """What the wheels say a slice moved: forward distance (m) and turn (rad), robot frame."""

    forward_m: float
    turn_rad: float


@dataclass
class MotionResult:
    """A motion's slices (odometry and the laser at the end of each) and whether it was stopped."""

    odometry: list[Odometry] = field(default_factory=list)
    scans: list[np.ndarray] = field(default_factory=list)
    blocked: bool = False

    def extend(self, part: "MotionResult") -> None:
        """Append ``part``'s slices (its ``blocked`` is the caller's to judge)."""
        self.odometry += part.odometry
        self.scans += part.scans


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one grabbed frame (for scorers): when, the true camera position and
    its pan / tilt / zoom, the blur it was grabbed with."""

    t: float
    camera_xyz: tuple[float, float, float]
    robot_pose: tuple[float, float, float]
    pan_deg: float
    tilt_deg: float
    zoom: float
    blur_sigma_px: float


class SearchWorld:
    """A floor plan with objects, a robot and its PTZ camera, stepped by the agent's actions."""

    def __init__(self, plan, pose: tuple[float, float, float], config: SearchWorldConfig | None = None,
                 seed: int = 0, timing=None) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        from sim.config import LaserConfig, PTZConfig, SensorsConfig, SimConfig
        from sim.dynamics import WorldDynamics
        from sim.occupancy import OccupancyConfig, build_occupancy
        from sim.robot import RobotIds
        from sim.sensors import PTZ, SensorSuite, laser_angles
        from sim.world import build_spec, index_world

        self.config = c = config or SearchWorldConfig()
        self._mj = mujoco
        self.plan = plan
        ptz = PTZConfig(width=c.ptz_width, height=c.ptz_height, height_m=c.ptz_height_m)
        self.sim_config = SimConfig(sensors=SensorsConfig(forward=None, ptz=ptz, laser=LaserConfig(noise_sigma=c.laser_noise_m)),
                                    people=False, door_schedule=False, displace_furniture=False)
        spec, tags = build_spec(plan, self.sim_config)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._objects = {info[0]: info[1] for kind, info in tags if kind == "object"}
        self.ids = RobotIds.from_model(self.model)
        self.sensors = SensorSuite(self.model, self.sim_config.sensors)
        if timing is not None:
            self.sensors.ptz.timing = timing
        # the doors as the plan has them (open or shut), still: the laser and the cameras see them so
        WorldDynamics(plan, index_world(self.model, tags), self.sim_config.lighting, False, False).apply(
            self.model, self.data, 0.0)
        for kind, info in tags:
            if kind == "object":
                name, (x, y, z, yaw) = info
                mocap = int(self.model.body_mocapid[self.model.body(f"object:{name}").id])
                self.data.mocap_pos[mocap] = (x, y, z)
                self.data.mocap_quat[mocap] = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))
        self._cam = self.model.camera(PTZ).id
        self.grid = build_occupancy(plan, OccupancyConfig(doors="open", t=0.0))  # the bumper: shut doors stop it
        las = self.sim_config.sensors.laser
        self.laser_angles = laser_angles(las.beams, las.fov_deg)
        self.laser_forward_m = las.forward_m
        self.ptz_forward_m = ptz.forward_m
        self.ptz_config = ptz
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 25]))
        self.clock = 0.0
        self.frames: list[FrameTruth] = []
        self.path_m = 0.0
        self._set_pose(*pose)

    # -- the robot -------------------------------------------------------------------
    def _set_pose(self, x: float, y: float, th: float) -> None:
        q = self.ids.free_qpos
        self.data.qpos[q : q + 3] = (x, y, self.sim_config.robot.wheel_radius)
        self.data.qpos[q + 3 : q + 7] = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
        self._pose = (float(x), float(y), float(math.remainder(th, 2 * math.pi)))
        self._mj.mj_forward(self.model, self.data)

    def _advance(self, dt: float) -> None:
        self.clock += dt
        self.sensors.ptz.advance(dt)

    def laser(self) -> np.ndarray:
        """The laser scan now (m, right to left over 180 degrees)."""
        return self.sensors.read(self.data, self._rng, render=False).laser

    def _slice(self, df: float, dth: float, dt: float, out: MotionResult) -> bool:
        """One slice: the wheels' ``df`` / ``dth`` with their error; False where the bumper stops it."""
        c = self.config
        true_f = df * (1.0 + c.odo_scale_sigma * self._rng.standard_normal())
        true_th = dth * (1.0 + c.odo_turn_sigma * self._rng.standard_normal()) \
            + c.odo_drift_rad_per_m * math.sqrt(abs(df)) * self._rng.standard_normal()
        x, y, th = self._pose
        mid = th + true_th / 2
        nx, ny = x + true_f * math.cos(mid), y + true_f * math.sin(mid)
        if abs(true_f) > 0 and not self.grid.is_free(np.array([nx]), np.array([ny]))[0]:
            out.blocked = True
            return False
        self._set_pose(nx, ny, th + true_th)
        self.path_m += abs(true_f)
        self._advance(dt)
        out.odometry.append(Odometry(df, dth))
        out.scans.append(self.laser())
        return True

    def _move(self, forward_m: float, turn_rad: float) -> MotionResult:
        c = self.config
        out = MotionResult()
        t_need = max(abs(forward_m) / c.speed_m_s, abs(turn_rad) / c.turn_rad_s)
        n = max(1, int(math.ceil(t_need / c.slice_s - 1e-9)))
        for _ in range(n):
            if not self._slice(forward_m / n, turn_rad / n, t_need / n, out):
                break
        return out

    def velocity(self, v: float, omega: float) -> MotionResult:
        """One slice (``slice_s``) at forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s),
        each clipped to the base's rates (a velocity-commanded base, for a local planner)."""
        c = self.config
        if not (math.isfinite(float(v)) and math.isfinite(float(omega))):
            raise TaskError("velocity must be finite", field="search.velocity", value=(v, omega))
        v = float(np.clip(v, -c.speed_m_s, c.speed_m_s))
        omega = float(np.clip(omega, -c.turn_rad_s, c.turn_rad_s))
        out = MotionResult()
        if not self._slice(v * c.slice_s, omega * c.slice_s, c.slice_s, out):
            self._advance(c.slice_s)  # pressed against it for the slice: time passes, the wheels say nothing moved
            out.odometry.append(Odometry(0.0, 0.0))
            out.scans.append(self.laser())
        return out

    def turn(self, angle_rad: float) -> MotionResult:
        """Turn in place by ``angle_rad`` (CCW)."""
        a = float(angle_rad)
        if not math.isfinite(a):
            raise TaskError("turn must be finite", field="search.turn", value=angle_rad)
        return self._move(0.0, a)

    def forward(self, distance_m: float) -> MotionResult:
        """Drive straight ``distance_m`` (>= 0)."""
        d = float(distance_m)
        if not math.isfinite(d) or d < 0:
            raise TaskError("distance must be finite and >= 0", field="search.forward", value=distance_m)
        return self._move(d, 0.0)

    def tour(self, waypoints) -> MotionResult:
        """The guide leads along ``waypoints`` (world frame, the guide's route): the robot turns
        toward the next and drives at most ``guide_leg_m`` toward it, again and again (the guide
        steers it from its true pose, as a person led would be); the agent gets the odometry and
        laser of every slice."""
        c = self.config
        out = MotionResult()
        for wx, wy in np.asarray(waypoints, float):
            stopped = False
            while not stopped:   # a leg the bumper stopped: on to the next waypoint (as a guide would go round)
                x, y, th = self._pose
                d = math.hypot(wx - x, wy - y)
                if d < 0.02:
                    break
                turn = math.remainder(math.atan2(wy - y, wx - x) - th, 2 * math.pi)
                parts = [self._move(0.0, turn)] if abs(turn) > 1e-3 else []
                parts.append(self._move(min(d, c.guide_leg_m), 0.0))
                for part in parts:
                    out.extend(part)
                    stopped |= part.blocked
            out.blocked |= stopped
        return out

    # -- the camera ------------------------------------------------------------------
    def ptz(self, pan_deg: float | None = None, tilt_deg: float | None = None, zoom: float | None = None) -> bool:
        """Aim the head (degrees, zoom factor); NaN raises, out of range is clipped (True)."""
        return self.sensors.ptz.command(pan_deg, tilt_deg, zoom)

    def ptz_reading(self) -> np.ndarray:
        """(pan_deg, tilt_deg, zoom, moving): what the head reports."""
        return self.sensors.ptz.state.as_array()

    def wait(self, seconds: float) -> None:
        """Stand still for ``seconds`` (the head goes on slewing and settling)."""
        s = float(seconds)
        if not math.isfinite(s) or s < 0:
            raise TaskError("wait must be finite and >= 0", field="search.wait", value=seconds)
        self._advance(s)

    def wait_stopped(self, step_s: float = 0.05) -> None:
        """Wait until the head reports it has stopped moving (not until it has settled)."""
        while self.sensors.ptz.state.moving:
            self._advance(step_s)

    charge = wait  # processing time: the robot stands still while it computes

    def grab(self) -> tuple[np.ndarray, int]:
        """The PTZ frame now (RGB; blurred while the head moves or settles) and its id."""
        sensors = self.sensors
        sigma = sensors.ptz.blur_sigma(self.config.ptz_width)
        image = sensors.render_images(self.data)["ptz"]
        cam = self.data.cam_xpos[self._cam]
        s = sensors.ptz.state
        self.frames.append(FrameTruth(self.clock, (float(cam[0]), float(cam[1]), float(cam[2])), self._pose,
                                      s.pan, s.tilt, s.zoom, sigma))
        return image, len(self.frames) - 1

    # -- ground truth (scorers only) ---------------------------------------------------
    def object_xy(self) -> dict[str, np.ndarray]:
        """True (x, y) of each object's centre."""
        return {n: np.array(p[:2], float) for n, p in self._objects.items()}

    def object_centres(self) -> dict[str, np.ndarray]:
        """True (x, y, z) of each object's base centre."""
        return {n: np.array(p[:3], float) for n, p in self._objects.items()}

    @property
    def true_pose(self) -> tuple[float, float, float]:
        return self._pose

    def close(self) -> None:
        self.sensors.close()
