"""The Delivery task: drive to a named place of an office floor, scored by geodesic distance.

The task composes the simulator: its observation is the robot's own sensors (cameras,
wheel odometry, laser) and the goal place; its reward is progress along the ground-truth
geodesic distance to the goal, minus a time cost and collision penalty, plus a bonus on
a correct declaration. The agent declares arrival itself (Habitat's STOP): the action is a
``Dict`` of ``motion`` (v m/s, omega rad/s) and ``deliver`` (``Discrete(2)``), and the episode
*terminates only on a declaration*, judged then from ground truth: a success when the
geodesic distance to the goal is within ``success_radius_m`` and the robot stands still
(speed within ``stop_speed_mps``, turn rate within ``stop_turn_radps``); otherwise the outcome
is ``declared_elsewhere`` (with its geodesic distance) or ``declared_moving``. An episode with
no declaration is truncated at ``time_limit_s`` (``timed_out``). Geodesic distances come from
the floor's occupancy grid (Dijkstra over free cells, ``scipy.sparse.csgraph``) and give SPL.

What an agent may read is the observation and, in ``info``, only the teacher's words
(:data:`AGENT_INFO_KEYS`); the rest of ``info`` is ground truth for scorers
(:class:`tasks.wrappers.AgentInfo` hands an agent only the allowed keys).

Episodes may *continue* from where the last one ended (the lifelong delivery setting of
the paper: the world's clock keeps running, so doors, people and lighting move on), and a
*tour* episode lets a guide drive the robot past every place: ``info["guide_action"]``
is the guide's command (an action of the env's space; it declares when the tour is over)
and ``info["tour_place"]`` names the place the robot stands at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from numbers import Integral
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from scipy import ndimage

from sim.driving import DriverConfig, PathDriver
from tasks.errors import TaskError, check_config_fields
from tasks.metrics import EpisodeOutcome, episode_metrics
from tasks.task import Task

CAMERAS = ("forward", "panorama", "ptz")

# The keys of ``info`` an agent may read: the teacher's words on a guided tour (the place it
# names, the guide's command, whose ``deliver`` says the tour is over). Everything else in
# ``info`` is ground truth and verdicts, for scorers only (``tour_done`` among them).
AGENT_INFO_KEYS = ("tour_place", "guide_action")

# How an episode ended, judged by the env from ground truth ("" while it runs): the first
# three follow a declaration (and terminate the episode), the last the time limit.
OUTCOMES = ("success", "declared_elsewhere", "declared_moving", "timed_out")
DECLARED = OUTCOMES[:3]

# The top-down render's colours (RGB), drawn on the map and in its legend
COLOURS = {"robot": (0, 90, 255), "goal": (220, 0, 0), "place": (160, 0, 160), "charger": (230, 120, 0),
           "route": (40, 160, 40), "driven": (40, 40, 220)}


@dataclass(frozen=True)
class RewardConfig:
    """Reward: progress along the geodesic distance, a time cost, a collision penalty, a bonus."""

    progress_per_m: float = 1.0
    time_cost_per_s: float = 0.05
    collision_penalty: float = 0.1
    success_bonus: float = 10.0


@dataclass(frozen=True)
class DeliveryConfig:
    """Everything a Delivery episode needs; ``gymnasium.make`` kwargs and reset options override it.

    * ``floor``: a built-in floor name or a JSON path; ``floor_seed`` (not None) generates a
      floor from that seed with :func:`sim.floorgen.generate_floorplan` instead.
    * ``places``: goal places by name (empty: the floor's delivery places and its charger).
    * ``sensors``: sensor names (``forward``, ``panorama``, ``ptz``, ``laser``, ``sonar``) at
      their defaults, or a mapping of sensor configs as in :class:`sim.config.SensorsConfig`.
    * ``doors``, ``people``: the floor's door schedules and walking people on or off;
      ``day_night_period_s`` > 0 runs a lighting cycle; ``door_schedules`` replaces
      door schedules: ``((door_id, (t0, t1, ...), open_at_start), ...)``.
    """

    floor: str = "office_large"
    floor_seed: int | None = None
    places: tuple[str, ...] = ()
    sensors: Any = ("panorama", "laser")
    doors: bool = True
    people: bool = True
    people_yield_s: float = 0.0         # a walker waits up to this long (s) for the robot in its way (0: walks through it)
    people_sidestep_m: float = 0.0      # a walker steps up to this far (m) aside to pass the robot (0: keeps its path)
    day_night_period_s: float = 0.0
    door_schedules: tuple = ()
    extra_people: int = 0               # more people, walking between random places
    dynamics_seed: int = 0              # draws the extra people's paths
    odometry_noise: str = "default"  # or "none"
    frame_dt: float = 0.1
    time_limit_s: float = 300.0
    success_radius_m: float = 1.0
    stop_speed_mps: float = 0.05        # a declaration counts only with the robot this slow (m/s) ...
    stop_turn_radps: float = 0.1        # ... and turning this slowly (rad/s), both measured over the step
    geodesic_resolution_m: float = 0.05
    geodesic_robot_radius_m: float = 0.25
    guide_robot_radius_m: float = 0.4   # the guide plans with this clearance (falls back to the above)
    tour_both_ways: bool = False        # the tour comes back through its places in reverse
    tour_order: str = "nearest"         # "nearest": nearest place next; "cover": the order whose legs drive
                                        # most of the shortest ways between every two places (tour_cover_order);
                                        # "nearest_cover": nearest-first, then out and back from the start along
                                        # the shortest ways it left undriven (tour_nearest_cover_order); "doors":
                                        # nearest-first through every door of every multi-door room holding a
                                        # place, then as nearest_cover (tour_doors_order)
    reward: RewardConfig = field(default_factory=RewardConfig)
    guide: DriverConfig = field(default_factory=DriverConfig)
    sim: Mapping[str, Any] | None = None  # further SimConfig overrides

    def __post_init__(self) -> None:
        check_config_fields(self, "delivery",
                            positive=("frame_dt", "time_limit_s", "success_radius_m", "geodesic_resolution_m",
                                      "geodesic_robot_radius_m", "guide_robot_radius_m", "stop_turn_radps"),
                            choices={"odometry_noise": ("default", "none"), "tour_order": TOUR_ORDERS})
        if self.floor_seed is not None and (isinstance(self.floor_seed, bool) or not isinstance(self.floor_seed, Integral)):
            raise TaskError("must be an integer or None", field="delivery.floor_seed", value=self.floor_seed)


# Option keys that rebuild the world (they may change at reset); the others pick the episode.
WORLD_OPTIONS = ("floor", "floor_seed", "places", "doors", "people", "people_yield_s", "people_sidestep_m",
                 "day_night_period_s", "door_schedules", "extra_people", "dynamics_seed")
EPISODE_OPTIONS = ("goal", "start", "continue", "tour", "time_limit_s")


def config_with(config: DeliveryConfig, overrides: Mapping[str, Any], where: str = "options") -> DeliveryConfig:
    """``config`` with fields replaced from ``overrides`` (unknown keys raise TaskError)."""
    known = {f for f in DeliveryConfig.__dataclass_fields__}
    changes = {}
    for key, value in overrides.items():
        if key not in known:
            raise TaskError(f"unknown option (known: {', '.join(sorted(known))})", field=f"{where}.{key}", value=value)
        if key == "places" and value is not None:
            value = tuple(value)
        if key == "reward" and isinstance(value, Mapping):
            value = replace(config.reward, **dict(value))
        if key == "guide" and isinstance(value, Mapping):
            value = replace(config.guide, **dict(value))
        if key == "door_schedules":
            value = tuple((str(d), tuple(float(t) for t in ts), bool(o)) for d, ts, o in value)
        changes[key] = value
    return replace(config, **changes)


def _sim_config(cfg: DeliveryConfig):
    from sim.config import OdometryNoise, SensorsConfig, SimConfig, from_dict, sensors_from_names

    if isinstance(cfg.sensors, SensorsConfig):
        sensors = cfg.sensors
    elif isinstance(cfg.sensors, Mapping):
        sensors = from_dict(SensorsConfig, {k: cfg.sensors.get(k) for k in ("forward", "panorama", "ptz", "laser", "sonar")},
                            "sensors")
    else:
        sensors = sensors_from_names(list(cfg.sensors))
    data: dict[str, Any] = dict(cfg.sim or {})
    sim = from_dict(SimConfig, data, "sim")
    sim = replace(sim, sensors=sensors, frame_dt=cfg.frame_dt, people=cfg.people, door_schedule=cfg.doors,
                  people_yield_s=float(cfg.people_yield_s), people_sidestep_m=float(cfg.people_sidestep_m),
                  lighting=replace(sim.lighting, day_night_period_s=float(cfg.day_night_period_s)))
    if cfg.odometry_noise == "none":
        sim = replace(sim, odometry=OdometryNoise.none())
    return sim


def _load_plan(cfg: DeliveryConfig):
    if cfg.floor_seed is not None:
        from sim.floorgen import generate_floorplan

        plan = generate_floorplan(int(cfg.floor_seed))
    else:
        from sim.errors import FloorPlanError
        from sim.floorplan import load_floorplan

        try:
            plan = load_floorplan(cfg.floor)
        except FloorPlanError as e:
            raise TaskError(str(e), field="floor", value=cfg.floor) from e
    if cfg.door_schedules:
        doors = {d.id: d for d in plan.doors}
        for door_id, times, open_at_start in cfg.door_schedules:
            if door_id not in doors:
                raise TaskError(f"no door of that name on floor {plan.name!r}", field="door_schedules", value=door_id)
            doors[door_id] = replace(doors[door_id], schedule=tuple(sorted(times)), open=bool(open_at_start))
        plan = plan.with_changes(doors=tuple(doors[d.id] for d in plan.doors))
    return plan


def _free_point(grid, p) -> tuple[float, float]:
    """``p`` or, if the robot cannot stand there, the nearest free cell centre of ``grid``."""
    if bool(grid.is_free(p[0], p[1])):
        return (float(p[0]), float(p[1]))
    rows, cols = np.nonzero(grid.free)
    x, y = grid.cell_to_world(rows, cols)
    k = int(np.argmin((x - p[0]) ** 2 + (y - p[1]) ** 2))
    return (float(x[k]), float(y[k]))


def augment_grid(grid, plan):
    """``grid`` with the furniture outlined as well as filled: polygons thinner than a cell
    (cubicle partitions) can fall between cell centres and vanish from the plan's grid."""
    import cv2

    from sim.occupancy import OccupancyGrid

    obstacles = grid.obstacles.astype(np.uint8)
    res, (ox, oy) = grid.resolution, grid.origin
    pix = [np.round(((f.corners() - (ox, oy)) / res - 0.5) * 16).astype(np.int32).reshape(-1, 1, 2) for f in plan.furniture]
    if pix:
        cv2.fillPoly(obstacles, pix, 1, lineType=cv2.LINE_8, shift=4)
        cv2.polylines(obstacles, pix, True, 1, lineType=cv2.LINE_8, shift=4)
    return OccupancyGrid(origin=grid.origin, resolution=res, obstacles=obstacles.astype(bool), robot_radius=grid.robot_radius)


def walkers(plan, grid, n: int, seed: int, speed: tuple[float, float] = (0.6, 1.0)) -> tuple:
    """``n`` extra people walking back and forth between random pairs of the plan's places."""
    from sim.floorplan import Person

    rng = np.random.default_rng([seed, 7])
    names = [p.name for p in plan.places]
    out = []
    for i in range(n):
        a, b = rng.choice(len(names), 2, replace=False)
        pa, pb = plan.place(names[a]), plan.place(names[b])
        path, _ = grid.shortest_path(_free_point(grid, (pa.x, pa.y)), _free_point(grid, (pb.x, pb.y)))
        out.append(Person(id=f"walker_{i}", path=tuple((float(x), float(y)) for x, y in path), loop=False,
                          speed=float(rng.uniform(*speed)), start_time=float(rng.uniform(0, 60))))
    return tuple(out)


class GeodesicField:
    """Geodesic distance (m) to one goal over the floor, defined everywhere.

    Cells the robot's centre cannot occupy (too near a wall) take the value of the nearest
    free cell plus the straight distance to it, so a robot brushing a wall still has a
    finite, continuous distance.
    """

    def __init__(self, grid, goal_xy: tuple[float, float]) -> None:
        self.grid = grid
        field_ = grid.geodesic_distance(goal_xy)
        finite = np.isfinite(field_)
        dist, (ri, ci) = ndimage.distance_transform_edt(~finite, return_indices=True)
        self.values = np.where(finite, field_, field_[ri, ci] + dist * grid.resolution)

    def __call__(self, x: float, y: float) -> float:
        r, c = self.grid.world_to_cell(x, y)
        return float(self.values[int(r), int(c)])


class DeliveryTask(Task):
    """Drive to a goal place; see the module docstring. Build with a :class:`DeliveryConfig`."""

    def __init__(self, config: DeliveryConfig | None = None) -> None:
        self.config = config or DeliveryConfig()
        self.sim = None
        self._world_key = None
        self._sim_seed = 0
        self._build_world(self.config)
        self._fresh = True

    # -- world -----------------------------------------------------------------------

    def _build_world(self, cfg: DeliveryConfig) -> None:
        from sim.occupancy import OccupancyConfig, build_occupancy
        from sim.sensors import laser_angles

        plan = _load_plan(cfg)
        names = tuple(cfg.places) or tuple(p.name for p in plan.places if p.kind in ("delivery", "charger"))
        if not names:
            raise TaskError("the floor has no delivery places or charger; give places", field="places", value=plan.name)
        known = {p.name for p in plan.places}
        for n in names:
            if n not in known:
                raise TaskError(f"no place of that name on floor {plan.name!r} (known: {', '.join(sorted(known))})",
                                field="places", value=n)
        self.plan = plan
        self.place_names = names
        self.grid = augment_grid(build_occupancy(plan, OccupancyConfig(
            resolution=cfg.geodesic_resolution_m, robot_radius=cfg.geodesic_robot_radius_m)), plan)
        self._guide_grids: dict[tuple[str, ...], Any] = {}
        self._guide_paths: dict[tuple, np.ndarray] = {}  # guide_path's, by ends and shut doors
        self.episode_config = cfg
        if cfg.extra_people > 0 and cfg.people:
            self.plan = plan = plan.with_changes(people=plan.people + walkers(plan, self.guide_grid(), cfg.extra_people,
                                                                             cfg.dynamics_seed))
        self.sim_config = _sim_config(cfg)
        self._new_simulator()
        self._fields: dict[str, GeodesicField] = {}
        laser = self.sim_config.sensors.laser
        self.laser_angles = laser_angles(laser.beams, laser.fov_deg) if laser is not None else None
        self._world_key = tuple(getattr(cfg, k) for k in WORLD_OPTIONS)
        self._spaces()
        self._base_image = None

    def _new_simulator(self) -> None:
        """A fresh simulator for the current seed: a seeded reset must give the same episode
        every time, and ``Simulator.reset`` draws new noise streams on each call."""
        from sim.simulator import Simulator

        if self.sim is not None:
            self.sim.close()
        self.sim = Simulator(self.plan, self.sim_config, seed=self._sim_seed)

    def _spaces(self) -> None:
        s = self.sim_config.sensors
        r = self.sim_config.robot
        obs: dict[str, gym.spaces.Space] = {}
        for name in self.sim.camera_names:
            shape = self.sim.sensors.image_shape(name)
            shape = tuple(shape) if len(shape) == 3 else (*shape, 1)
            obs[name] = gym.spaces.Box(0, 255, shape, np.uint8)
        self._odo_limit = np.array([2.0 * r.max_speed, 2.0 * r.max_omega], np.float32)
        obs["odometry"] = gym.spaces.Box(-self._odo_limit, self._odo_limit, (2,), np.float32)
        if s.laser is not None:
            obs["laser"] = gym.spaces.Box(0.0, float(s.laser.max_range), (s.laser.beams,), np.float32)
        if s.sonar is not None:
            obs["sonar"] = gym.spaces.Box(0.0, float(s.sonar.max_range), (len(s.sonar.angles_deg),), np.float32)
        obs["goal"] = gym.spaces.Box(0.0, 1.0, (len(self.place_names),), np.float32)
        self.observation_space = gym.spaces.Dict(obs)
        self.motion_space = gym.spaces.Box(np.array([-r.max_speed, -r.max_omega], np.float32),
                                           np.array([r.max_speed, r.max_omega], np.float32), (2,), np.float32)
        self.action_space = gym.spaces.Dict({"motion": self.motion_space, "deliver": gym.spaces.Discrete(2)})

    def geodesic(self, place: str) -> GeodesicField:
        """The (cached) geodesic distance field to a place."""
        f = self._fields.get(place)
        if f is None:
            p = self.plan.place(place)
            f = self._fields[place] = GeodesicField(self.grid, (p.x, p.y))
        return f

    def shortest_path(self, a, b) -> tuple[np.ndarray, float]:
        """Shortest drivable path (N, 2) and its length between two points of the floor."""
        return self.grid.shortest_path(self._free_point(a), self._free_point(b))

    def _free_point(self, p) -> tuple[float, float]:
        return _free_point(self.grid, p)

    # -- episode ---------------------------------------------------------------------

    def initialize_episode(self, rng: np.random.Generator, options: Mapping[str, Any], seeded: bool) -> None:
        opts = dict(options)
        episode = {k: opts.pop(k) for k in list(opts) if k in EPISODE_OPTIONS}
        cfg = config_with(self.config, opts) if opts else self.config
        if "time_limit_s" in episode:
            cfg = replace(cfg, time_limit_s=float(episode["time_limit_s"]))
        self.episode_config = cfg
        rebuild = tuple(getattr(cfg, k) for k in WORLD_OPTIONS) != self._world_key
        if seeded:
            self._sim_seed = int(rng.integers(0, 2**31 - 1))
        if rebuild:
            old_n = len(self.place_names)
            self._build_world(cfg)
            if len(self.place_names) != old_n:
                raise TaskError("options may not change the number of places (the goal space)", field="options.places",
                                value=self.place_names)
        cont = bool(episode.get("continue", False)) and not self._fresh and not rebuild and not seeded
        tour = bool(episode.get("tour", False))
        goal = episode.get("goal")
        if goal is not None and goal not in self.place_names:
            raise TaskError(f"unknown goal place (known: {', '.join(self.place_names)})", field="options.goal", value=goal)
        if seeded and not rebuild:
            self._new_simulator()
        if cont:
            frame = self._frame
        else:
            start = episode.get("start")
            if start is None:
                choices = [n for n in self.place_names if n != goal]
                start = choices[int(rng.integers(len(choices)))]
            pose = self._start_pose(start)
            frame = self.sim.reset(pose=pose)
        self._fresh = False
        self._frame = frame
        self.t0 = frame.t
        self.tour_plan = None
        if tour:
            self._init_tour(frame, goal)
            goal = self.tour_plan.stops[-1]
        if goal is None:
            here = self._nearest_place(frame.x, frame.y)
            choices = [n for n in self.place_names if n != here]
            goal = choices[int(rng.integers(len(choices)))]
        self.goal = goal
        self.goal_index = self.place_names.index(goal)
        self._goal_field = self.geodesic(goal)
        self.start_pose = frame.pose
        self.start_distance = self._goal_field(frame.x, frame.y)
        self.distance = self.start_distance
        self.path_length = 0.0
        self.collisions = 0
        self.collision_frames = 0
        self._was_colliding = False
        self.person_collisions = 0  # of the collisions, walkers passing through the robot
        self._was_person = False
        self.steps = 0
        self.trajectory = [frame.pose[:2]]
        self._reward = 0.0
        self.outcome = ""
        self.declared_distance: float | None = None  # geodesic distance (m) at the declaration; None before one
        self._speed = 0.0
        self._turn = 0.0
        self._route = None

    def _start_pose(self, start) -> tuple[float, float, float]:
        if isinstance(start, str):
            if start not in self.place_names and start not in {p.name for p in self.plan.places}:
                raise TaskError("unknown start place", field="options.start", value=start)
            p = self.plan.place(start)
            return (p.x, p.y, p.theta)
        try:
            x, y, th = (float(v) for v in start)
        except (TypeError, ValueError):
            raise TaskError("start must be a place name or (x, y, theta)", field="options.start", value=start) from None
        if not bool(self.grid.is_free(x, y)):
            raise TaskError("start pose is not in the robot's free space", field="options.start", value=[x, y, th])
        return (x, y, th)

    def _nearest_place(self, x: float, y: float) -> str:
        d = [math.hypot(self.plan.place(n).x - x, self.plan.place(n).y - y) for n in self.place_names]
        return self.place_names[int(np.argmin(d))]

    def _parse_action(self, action: Any) -> tuple[float, float, bool]:
        """(v, omega, deliver) of an action of the env's space; anything else is a TaskError naming it."""
        if not isinstance(action, Mapping) or set(action) != {"motion", "deliver"}:
            raise TaskError("action must be a dict {'motion': (v m/s, omega rad/s), 'deliver': 0 or 1}",
                            field="action", value=sorted(action) if isinstance(action, Mapping) else type(action).__name__)
        try:
            a = np.asarray(action["motion"], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TaskError("must be two finite numbers (v m/s, omega rad/s)", field="action.motion",
                            value=repr(action["motion"])) from None
        if a.shape != (2,) or not np.isfinite(a).all():
            raise TaskError("must be two finite numbers (v m/s, omega rad/s)", field="action.motion",
                            value=np.asarray(action["motion"]).tolist())
        d = action["deliver"]
        d_arr = np.asarray(d)
        if d_arr.shape != () or d_arr.dtype.kind not in "biu" or int(d_arr) not in (0, 1):
            raise TaskError("must be 0 or 1 (1: the agent declares it has arrived)", field="action.deliver",
                            value=d_arr.tolist() if d_arr.dtype.kind in "biufc" else repr(d))
        lo, hi = self.motion_space.low, self.motion_space.high
        v, w = np.clip(a, lo, hi)
        return float(v), float(w), bool(int(d_arr))

    def before_step(self, action: Any) -> None:
        v, w, declared = self._parse_action(action)
        prev = self._frame
        frame = self.sim.step(v, w)
        self._frame = frame
        self.steps += 1
        step_len = math.hypot(frame.x - prev.x, frame.y - prev.y)
        self.path_length += step_len
        self._speed = step_len / max(frame.dt, 1e-9)
        self._turn = abs(math.remainder(frame.pose[2] - prev.pose[2], 2 * math.pi)) / max(frame.dt, 1e-9)
        self.trajectory.append(frame.pose[:2])
        if frame.collision:
            self.collision_frames += 1
            if not self._was_colliding:
                self.collisions += 1
        self._was_colliding = frame.collision
        if frame.person_contact and not self._was_person:
            self.person_collisions += 1
        self._was_person = frame.person_contact
        d = self._goal_field(frame.x, frame.y)
        rc = self.episode_config.reward
        reward = rc.progress_per_m * (self.distance - d) - rc.time_cost_per_s * frame.dt
        if frame.collision:
            reward -= rc.collision_penalty
        self.distance = d
        if declared:
            self._judge()
            if self.success:
                reward += rc.success_bonus
        elif self.elapsed_s >= self.episode_config.time_limit_s - 1e-9:
            self.outcome = "timed_out"
        self._reward = float(reward)
        if self.tour_plan is not None:
            self.tour_plan.advance(frame)

    def _judge(self) -> None:
        """The agent declared arrival: judge it from ground truth (geodesic distance, standing still)."""
        cfg = self.episode_config
        near = self.distance <= cfg.success_radius_m
        still = self._speed <= cfg.stop_speed_mps and self._turn <= cfg.stop_turn_radps
        self.declared_distance = float(self.distance)
        self.outcome = "success" if near and still else ("declared_moving" if near else "declared_elsewhere")

    @property
    def success(self) -> bool:
        """The agent declared arrival and the env judged it right."""
        return self.outcome == "success"

    def get_observation(self) -> dict[str, np.ndarray]:
        f = self._frame
        obs: dict[str, np.ndarray] = {}
        for name in self.sim.camera_names:
            img = f.images[name]
            obs[name] = img[..., None] if img.ndim == 2 else img
        obs["odometry"] = np.clip(np.array([f.v, f.omega], np.float32), -self._odo_limit, self._odo_limit)
        s = self.sim_config.sensors
        if s.laser is not None:
            obs["laser"] = np.clip(f.laser, 0.0, s.laser.max_range).astype(np.float32)
        if s.sonar is not None:
            obs["sonar"] = np.clip(f.sonar, 0.0, s.sonar.max_range).astype(np.float32)
        goal = np.zeros(len(self.place_names), np.float32)
        goal[self.goal_index] = 1.0
        obs["goal"] = goal
        return obs

    def get_reward(self) -> float:
        return self._reward

    @property
    def elapsed_s(self) -> float:
        return self._frame.t - self.t0

    def get_termination(self) -> tuple[bool, bool]:
        terminated = self.outcome in DECLARED
        truncated = (not terminated) and self.elapsed_s >= self.episode_config.time_limit_s - 1e-9
        return terminated, truncated

    def get_info(self) -> dict[str, Any]:
        f = self._frame
        g = self.plan.place(self.goal)
        info: dict[str, Any] = {
            "goal": self.goal,
            "goal_index": self.goal_index,
            "pose": np.array(f.pose),
            "t": f.t,
            "elapsed_s": self.elapsed_s,
            "geodesic_distance": self.distance,
            "euclidean_distance": math.hypot(f.x - g.x, f.y - g.y),
            "shortest_path": self.start_distance,
            "path_length": self.path_length,
            "collision": bool(f.collision),
            "collisions": self.collisions,
            "person_collisions": self.person_collisions,
            "success": self.success,
            "outcome": self.outcome,
            "declared_distance_m": self.declared_distance,
        }
        if self.tour_plan is not None:
            info["guide_action"] = {"motion": np.array(self.tour_plan.command(f), np.float32),
                                    "deliver": int(self.tour_plan.done)}
            info["tour_place"] = self.tour_plan.place_here
            info["tour_done"] = self.tour_plan.done
        return info

    def get_metrics(self) -> dict[str, float]:
        out = episode_metrics(EpisodeOutcome(self.success, float(self.start_distance), float(self.path_length),
                                             float(self.distance)))
        out.update({"time_s": self.elapsed_s, "collisions": float(self.collisions),
                    "declared": float(self.outcome in DECLARED),
                    "declared_elsewhere": float(self.outcome == "declared_elsewhere"),
                    "declared_moving": float(self.outcome == "declared_moving"),
                    "timed_out": float(self.outcome == "timed_out"),
                    "person_collisions": float(self.person_collisions),
                    "collision_frames": float(self.collision_frames), "steps": float(self.steps)})
        return out

    # -- the guided tour ---------------------------------------------------------------

    def guide_grid(self, closed: tuple[str, ...] = ()):
        """A grid with extra clearance for the guide's paths (keeps it mid-corridor), with the
        doors named in ``closed`` shut (cached per set of shut doors)."""
        key = tuple(sorted(closed))
        grid = self._guide_grids.get(key)
        if grid is None:
            from sim.occupancy import OccupancyConfig, build_occupancy

            plan = self.plan if not key else self.plan.with_changes(doors=tuple(
                replace(d, open=False, schedule=()) if d.id in key else d for d in self.plan.doors))
            grid = self._guide_grids[key] = augment_grid(build_occupancy(plan, OccupancyConfig(
                resolution=self.episode_config.geodesic_resolution_m,
                robot_radius=self.episode_config.guide_robot_radius_m)), self.plan)
        return grid

    def closed_doors(self, t: float) -> tuple[str, ...]:
        """The doors shut at world time ``t`` (ground truth: the guide's, never the agent's)."""
        return tuple(d.id for d in self.plan.doors if not d.is_open_at(t))

    def guide_path(self, a, b, closed: tuple[str, ...] = ()) -> np.ndarray:
        """The guide's path between two points: with extra clearance when possible, round the
        doors in ``closed`` (cached: the tour orders ask for the same legs many times)."""
        from sim.errors import FloorPlanError

        key = (tuple(np.asarray(a, float)[:2]), tuple(np.asarray(b, float)[:2]), tuple(sorted(closed)))
        if key not in self._guide_paths:
            g = self.guide_grid(closed)
            try:
                pts = g.shortest_path(_free_point(g, a), _free_point(g, b))[0]
                pts = np.vstack([np.asarray(a, float)[None, :2], pts, np.asarray(b, float)[None, :2]])
            except FloorPlanError:
                pts, _ = self.shortest_path(a, b)
            self._guide_paths[key] = pts
        return self._guide_paths[key].copy()

    def _init_tour(self, frame, goal: str | None) -> None:
        here = self._nearest_place(frame.x, frame.y)
        cfg = self.episode_config
        order = {"nearest": tour_order, "cover": tour_cover_order, "nearest_cover": tour_nearest_cover_order,
                 "doors": tour_doors_order}
        stops = order[cfg.tour_order](self, here, cfg.tour_both_ways)
        self.tour_plan = TourPlan(self, stops, frame)

    # -- rendering -----------------------------------------------------------------------

    def render(self, scale: int = 2) -> np.ndarray:
        """Top-down RGB map: free space, walls, doors now, places, goal, planned route, robot; a
        band below it labels them, with the episode's time, the goal's name and a scale bar."""
        import cv2

        g = self.grid
        if self._base_image is None:
            img = np.full((*g.shape, 3), 255, np.uint8)
            img[~g.free] = (225, 225, 225)
            img[g.obstacles] = (60, 60, 60)
            self._base_image = img
            sp = self.shortest_path(self.start_pose[:2], (self.plan.place(self.goal).x, self.plan.place(self.goal).y))[0]
            self._route = (self.goal, self.start_pose, sp)
        if self._route is None or self._route[0] != self.goal or self._route[1] != self.start_pose:
            g_xy = (self.plan.place(self.goal).x, self.plan.place(self.goal).y)
            self._route = (self.goal, self.start_pose, self.shortest_path(self.start_pose[:2], g_xy)[0])
        img = self._base_image.copy()

        def px(xy):
            xy = np.asarray(xy, float).reshape(-1, 2)
            r, c = g.world_to_cell(xy[:, 0], xy[:, 1])
            return np.stack([c, r], axis=1).astype(np.int32)

        cv2.polylines(img, [px(self._route[2]).reshape(-1, 1, 2)], False, COLOURS["route"], 2)
        traj = np.asarray(self.trajectory, float)
        if len(traj) > 1:
            cv2.polylines(img, [px(traj).reshape(-1, 1, 2)], False, COLOURS["driven"], 1)
        for n in self.place_names:
            p = self.plan.place(n)
            colour = COLOURS["charger"] if p.kind == "charger" else COLOURS["place"]
            cv2.circle(img, tuple(int(v) for v in px((p.x, p.y))[0]), 4, colour, -1)
        gp = self.plan.place(self.goal)
        rad = max(2, int(round(self.episode_config.success_radius_m / g.resolution)))
        cv2.circle(img, tuple(int(v) for v in px((gp.x, gp.y))[0]), rad, COLOURS["goal"], 1)
        x, y, th = self._frame.pose
        c0 = tuple(int(v) for v in px((x, y))[0])
        tip = tuple(int(v) for v in px((x + 0.5 * math.cos(th), y + 0.5 * math.sin(th)))[0])
        cv2.circle(img, c0, max(2, int(0.25 / g.resolution)), COLOURS["robot"], -1)
        cv2.line(img, c0, tip, (0, 0, 0), 1)
        img = img[::-1]  # y up
        factor = 1.0
        if scale != 1:
            factor = 1.0 / max(1, int(0.1 / g.resolution)) * scale / 2
            img = cv2.resize(img, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(self._legend(img, g.resolution / factor))

    # the legend's entries: (label, RGB colour, "dot" | "ring" | "line")
    LEGEND = (("robot", COLOURS["robot"], "dot"), ("goal (success radius)", COLOURS["goal"], "ring"),
              ("place", COLOURS["place"], "dot"), ("charger", COLOURS["charger"], "dot"),
              ("shortest route", COLOURS["route"], "line"), ("driven", COLOURS["driven"], "line"))

    def _legend(self, img: np.ndarray, m_per_px: float) -> np.ndarray:
        """``img`` with a band beneath: the legend, the time into the episode, the goal, a scale bar."""
        import cv2

        w = img.shape[1]
        font, fs = cv2.FONT_HERSHEY_SIMPLEX, 0.35
        rows = [list(self.LEGEND[i:i + 3]) for i in range(0, len(self.LEGEND), 3)]
        band = np.full((14 * (len(rows) + 1) + 6, w, 3), 255, np.uint8)
        for r, row in enumerate(rows):
            y = 12 + 14 * r
            for k, (label, colour, mark) in enumerate(row):
                x = 6 + k * max(1, w // 3)
                if mark == "dot":
                    cv2.circle(band, (x + 4, y - 4), 4, colour, -1)
                elif mark == "ring":
                    cv2.circle(band, (x + 4, y - 4), 4, colour, 1)
                else:
                    cv2.line(band, (x, y - 4), (x + 9, y - 4), colour, 2)
                cv2.putText(band, label, (x + 13, y), font, fs, (0, 0, 0), 1, cv2.LINE_AA)
        y = 12 + 14 * len(rows)
        cv2.putText(band, f"t = {self.elapsed_s:.1f} s   goal: {self.goal}", (6, y), font, fs, (0, 0, 0), 1, cv2.LINE_AA)
        metres = next((m for m in (1, 2, 5, 10, 20, 50) if m / m_per_px >= 40), 50)
        bar = int(round(metres / m_per_px))
        x1 = w - 8
        x0 = max(0, x1 - bar)
        cv2.line(band, (x0, y - 3), (x1, y - 3), (0, 0, 0), 2)
        cv2.putText(band, f"{metres} m", (max(0, x0 - 34), y), font, fs, (0, 0, 0), 1, cv2.LINE_AA)
        return np.vstack([img, band])

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()


def tour_order(task: DeliveryTask, start: str, both_ways: bool = True) -> tuple[str, ...]:
    """Greedy nearest-neighbour order over the places (geodesic) from ``start``; ``both_ways``
    comes back through them in reverse (every leg driven in both directions, so a forward
    camera has seen each stretch both ways), else returns straight to ``start``."""
    left = [n for n in task.place_names if n != start]
    order = [start]
    while left:
        p = task.plan.place(order[-1])
        d = [task.geodesic(n)(p.x, p.y) for n in left]
        order.append(left.pop(int(np.argmin(d))))
    if both_ways:
        return tuple(order + order[-2::-1])
    return tuple(order + [start])


TOUR_COVER_M = 1.0  # a shortest way counts as driven where the guide's path passes this near
TOUR_COVER_STEP_M = 0.2  # paths are sampled this finely to measure what they cover
TOUR_COVER_MAX_PLACES = 8  # beyond this many places tour_cover_order falls back to nearest-first
TOUR_UNDRIVEN_GAIN_M = 20.0  # tour_nearest_cover_order adds an out-and-back leg only if it drives this many undriven metres


def _undriven_m(driven: list[np.ndarray], ways: list[np.ndarray]) -> np.ndarray:
    """Metres of each of ``ways`` (densified paths) further than TOUR_COVER_M from all of ``driven``."""
    from scipy.spatial import cKDTree

    tree = cKDTree(np.vstack(driven))
    return np.array([float((tree.query(w, distance_upper_bound=TOUR_COVER_M)[0] > TOUR_COVER_M).sum())
                     * TOUR_COVER_STEP_M for w in ways])


def _place_xy(task: DeliveryTask, name: str) -> tuple[float, float]:
    p = task.plan.place(name)
    return (p.x, p.y)


def tour_cover_order(task: DeliveryTask, start: str, both_ways: bool = True) -> tuple[str, ...]:
    """The tour stops (from and back to ``start``) whose guide's legs drive the most of the
    shortest ways between every two places, for the least driving.

    Deliveries go between any two places, and the navigator can only plan over what the tour
    drove; a nearest-first tour can skip a main corridor altogether (office_large's: every
    route from the charger then went round through two rooms, 1.4 times the shortest).
    Every order of the places is scored by the metres of the pairwise shortest paths further
    than TOUR_COVER_M from the tour's legs plus the tour's length; the lowest wins (ties: the
    first in lexicographic order). ``both_ways`` as in :func:`tour_order`.
    """
    import itertools

    from sim.routes import densify

    rest = [n for n in task.place_names if n != start]
    if len(rest) > TOUR_COVER_MAX_PLACES:
        return tour_order(task, start, both_ways)
    xy = {n: _place_xy(task, n) for n in task.place_names}
    legs: dict[tuple[str, str], np.ndarray] = {}
    for a, b in itertools.combinations(task.place_names, 2):
        legs[a, b] = legs[b, a] = densify(task.guide_path(xy[a], xy[b]), TOUR_COVER_STEP_M)
    length = {k: float(np.linalg.norm(np.diff(v, axis=0), axis=1).sum()) for k, v in legs.items()}
    shortest = [densify(task.shortest_path(xy[a], xy[b])[0], TOUR_COVER_STEP_M)
                for a, b in itertools.combinations(task.place_names, 2)]
    best, best_stops = math.inf, None
    for perm in itertools.permutations(rest):
        stops = (start, *perm, *(perm[-2::-1] if both_ways else ()), start)
        pairs = list(zip(stops, stops[1:]))
        score = float(_undriven_m([legs[p] for p in pairs], shortest).sum()) + sum(length[p] for p in pairs)
        if score < best - 1e-9:
            best, best_stops = score, stops
    return best_stops


def tour_nearest_cover_order(task: DeliveryTask, start: str, both_ways: bool = True) -> tuple[str, ...]:
    """The nearest-first tour (:func:`tour_order`), then out-and-back legs from ``start``
    that drive the shortest ways from it which the tour left undriven.

    The nearest-first tour maps the rooms in short legs, but its map can be a tree (on
    office_large the main corridor is never driven, and a door shut on the one way round
    made every failure of the full runs). Afterwards the guide drives from ``start`` to the
    place whose out-and-back legs would drive the most undriven metres of ``start``'s
    shortest ways to the places, and back, while that gain is at least TOUR_UNDRIVEN_GAIN_M.
    These legs come last, when both their ends are mapped, so the laser closes them onto the
    rooms at either end (the covering order drove the corridor first, with nothing to close
    onto, and its map bent)."""
    return _cover_legs(task, start, tour_order(task, start, both_ways))


def _cover_legs(task: DeliveryTask, start: str, stops: tuple) -> tuple:
    """``stops`` (places and door passes), back at ``start``, then the out-and-back legs of
    :func:`tour_nearest_cover_order`."""
    from sim.routes import densify

    stops = list(stops)
    if stops[-1] != start:
        stops.append(start)
    xy = {n: _place_xy(task, n) for n in task.place_names}
    driven = [densify(leg, TOUR_COVER_STEP_M) for leg in tour_legs(task, tuple(stops))]
    rest = [n for n in task.place_names if n != start]
    ways = [densify(task.shortest_path(xy[start], xy[n])[0], TOUR_COVER_STEP_M) for n in rest]
    legs = {n: [densify(task.guide_path(xy[start], xy[n]), TOUR_COVER_STEP_M),
                densify(task.guide_path(xy[n], xy[start]), TOUR_COVER_STEP_M)] for n in rest}
    left = float(_undriven_m(driven, ways).sum())
    while True:
        after = {n: float(_undriven_m(driven + legs[n], ways).sum()) for n in rest}
        best = min(rest, key=lambda n: (after[n], rest.index(n)))
        if left - after[best] < TOUR_UNDRIVEN_GAIN_M:
            return tuple(stops)
        stops += [best, start]
        driven += legs[best]
        left = after[best]


def tour_doors_order(task: DeliveryTask, start: str, both_ways: bool = True) -> tuple:
    """The nearest-first tour with door passes (:func:`tour_door_passes`: through every door of
    every room with two or more that holds a place), then the out-and-back legs of
    :func:`tour_nearest_cover_order` along the ways from ``start`` still undriven. The passes
    go in first, so the corridor legs measure what they left undriven (a pass inserted into
    a corridor leg would take it through a room instead)."""
    return _cover_legs(task, start, tour_door_passes(task, tour_order(task, start, both_ways), both_ways))


TOUR_ORDERS = ("nearest", "cover", "nearest_cover", "doors")


TOUR_DOOR_SIDE_M = 1.0  # a door pass runs from this far before a door to this far beyond it


@dataclass(frozen=True)
class DoorPass:
    """A tour's drive through a door, from ``entry`` (TOUR_DOOR_SIDE_M before it) to ``exit``
    (as far beyond). Not a place: the guide drives through it without stopping and names nothing."""

    door: str
    entry: tuple[float, float]
    exit: tuple[float, float]

    def reversed(self) -> "DoorPass":
        return DoorPass(self.door, self.exit, self.entry)


def _door_frame(door) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A door's centre, its wall's unit direction and the unit normal (the wall's left)."""
    c, s = math.cos(door.yaw), math.sin(door.yaw)
    return np.asarray(door.center, float), np.array([c, s]), np.array([-s, c])


def door_crossings(path: np.ndarray, door, margin: float = 0.0) -> np.ndarray:
    """The polyline ``path`` (N, 2)'s crossings of ``door``'s opening (widened by ``margin``
    each side), in order: +1 where it crosses towards the door's normal (its wall's left),
    -1 the other way."""
    centre, along, normal = _door_frame(door)
    p = np.asarray(path, float).reshape(-1, 2) - centre
    s = p @ normal
    a, b = s[:-1], s[1:]
    cross = ((a < 0) & (b >= 0)) | ((a >= 0) & (b < 0))
    t = np.where(cross, a / np.where(cross, a - b, 1.0), 0.0)
    u = (p[:-1] + t[:, None] * (p[1:] - p[:-1])) @ along
    hit = cross & (np.abs(u) <= 0.5 * door.width + margin)
    return np.where(b[hit] >= 0, 1, -1)


def door_rooms(plan, door) -> tuple[str | None, str | None]:
    """The rooms on a door's two sides: (its normal's side, the other)."""
    centre, _, normal = _door_frame(door)
    ahead, behind = centre + 0.5 * TOUR_DOOR_SIDE_M * normal, centre - 0.5 * TOUR_DOOR_SIDE_M * normal
    return plan.room_at(*ahead), plan.room_at(*behind)


def tour_doors(task: DeliveryTask) -> tuple[str, ...]:
    """The doors a tour drives through to leave no room a dead end on its map: every door
    that ever opens of every room (not a corridor) that holds one of the task's places and
    has two or more such doors. A door shut on the one way the map knows into such a room
    sends the robot round through other rooms; with a link through each door there is
    always a known way round."""
    plan = task.plan
    doors = [d for d in plan.doors if d.ever_open]
    sides = {d.id: door_rooms(plan, d) for d in doors}
    held = {plan.room_at(*_place_xy(task, n)) for n in task.place_names}
    count: dict[str, int] = {}
    for rooms in sides.values():
        for r in set(rooms) - {None}:
            count[r] = count.get(r, 0) + 1
    multi = {r for r, k in count.items() if k >= 2 and r in held and plan.room(r).kind != "corridor"}
    return tuple(d.id for d in doors if multi & set(sides[d.id]))


def _waypoints(stop, task: DeliveryTask) -> list[tuple[float, float]]:
    if isinstance(stop, DoorPass):
        return [stop.entry, stop.exit]
    return [_place_xy(task, stop)]


def tour_legs(task: DeliveryTask, stops: tuple) -> list[np.ndarray]:
    """The guide's paths between consecutive stops with every door open, as :class:`TourPlan`
    plans them: to a door pass's entry and on from its exit round the pass's door."""
    out = []
    for prev, stop in zip(stops, stops[1:]):
        a = _waypoints(prev, task)[-1]
        if isinstance(stop, DoorPass):
            out += [task.guide_path(a, stop.entry, (stop.door,)), task.guide_path(stop.entry, stop.exit)]
        else:
            out.append(task.guide_path(a, _place_xy(task, stop), (prev.door,) if isinstance(prev, DoorPass) else ()))
    return out


def tour_door_passes(task: DeliveryTask, stops: tuple, both_ways: bool = True) -> tuple:
    """``stops`` with door loops added so the guide drives through every door of
    :func:`tour_doors`, each way when ``both_ways`` (a forward camera sees it both ways), else once.

    A door loop leaves a place of the tour, drives through the door (a :class:`DoorPass`)
    and comes back to the place another way, never through that door (``p, pass, p``: the
    guide names the place again, closing the loop on the teacher's word). The tour's own
    legs stay as they were (a pass inserted into a leg took the lab_1 bench's way east
    away). Per door, in order, the place with the shortest loop (the guide's geodesic
    distances with the door shut, out to the pass's entry and back from its exit; ties: the
    earliest stop) gets it at its first visit, and with ``both_ways`` the loop reversed at
    its last visit (the same visit when there is one). A door the legs already drive (both
    ways, with ``both_ways``) gets none; one with no way round gets none."""
    plan = task.plan
    stops = list(stops)
    for d in tour_doors(task):
        door = plan.door(d)
        ways = {int(k) for leg in tour_legs(task, tuple(stops)) for k in door_crossings(leg, door)}
        if ways >= {1, -1} or (ways and not both_ways):
            continue
        grid = task.guide_grid((d,))
        centre, _, normal = _door_frame(door)
        a, b = (_free_point(task.guide_grid(), centre + s * TOUR_DOOR_SIDE_M * normal) for s in (-1.0, 1.0))
        visits = [i for i, s in enumerate(stops) if isinstance(s, str)]
        rows, cols = grid.world_to_cell(*np.array([_free_point(grid, _place_xy(task, stops[i])) for i in visits]).T)
        cost = sum(grid.geodesic_distance(_free_point(grid, p))[rows, cols] for p in (a, b))
        best = int(np.argmin(cost))
        if not np.isfinite(cost[best]):
            continue
        place = stops[visits[best]]
        last = max(i for i in visits if stops[i] == place)
        loop = DoorPass(d, a, b)
        if both_ways:
            stops[last + 1:last + 1] = [loop.reversed(), place]
        stops[visits[best] + 1:visits[best] + 1] = [loop, place]
    return tuple(stops)


class TourPlan:
    """The guide of a tour: drives to each place in turn (through the door passes before it,
    without stopping, and on from a pass not back through its door), pauses there and names
    the place. A door pass is never named."""

    PAUSE_S = 1.0
    PASS_MARGIN_M = 0.5  # a pass is driven once the robot crosses its door's line this near the opening, or its exit
    STUCK_S = 15.0       # the guide, driving, has not moved the robot STUCK_M in this long: it backs off and
    STUCK_M = 0.3        # plans the leg again (office_small, day 0: the driver's turn-in-place and its avoidance
    BACKOFF_S = 2.0      # of a door frame took turns for 1,100 s; the map bent 2-3.5 m meanwhile)
    BACKOFF_MPS = 0.15

    def __init__(self, task: DeliveryTask, stops: tuple, frame) -> None:
        self.task = task
        self.stops = tuple(stops)
        self.index = 0  # the place being driven to is stops[index] (stop 0 is where the tour starts)
        self.driver = PathDriver(task.laser_angles, task.episode_config.guide)
        self.place_here = stops[0]
        self._pause = self.PAUSE_S
        self.done = False
        self.passed: list[DoorPass] = []   # the door passes driven through, in order
        self.skipped: list[DoorPass] = []  # those left out: their door was shut when the guide came to it
        self._xy = (frame.x, frame.y)
        self._since = (frame.t, frame.x, frame.y)  # when and where the robot last moved STUCK_M
        self._backoff_until = -math.inf
        self.unstuck = 0                           # how often the guide backed off a stall
        self._next_place(frame)

    def _next_place(self, frame) -> None:
        """Head for the next place, through the door passes before it."""
        self.index += 1
        self._passes: list[DoorPass] = []
        self._after: DoorPass | None = None  # the last pass driven on this leg: the way on avoids its door
        while isinstance(self.stops[self.index], DoorPass):
            self._passes.append(self.stops[self.index])
            self.index += 1
        self._set_leg(frame)

    def _set_leg(self, frame) -> None:
        """Plan the way to the next pending pass whose door is open now, through it to its
        exit, or else to the place. One pass at a time: a leg through a door and back along
        the same corridor would let the driver's projection skip the pass."""
        self._closed = self.task.closed_doors(frame.t)
        self.skipped += [d for d in self._passes if d.door in self._closed]
        self._passes = [d for d in self._passes if d.door not in self._closed]
        if self._passes:
            d = self._passes[0]
            path = np.vstack([self.task.guide_path((frame.x, frame.y), d.entry, self._closed + (d.door,)), [d.exit]])
        else:
            p = self.task.plan.place(self.stops[self.index])
            avoid = (self._after.door,) if self._after is not None else ()
            path = self.task.guide_path((frame.x, frame.y), (p.x, p.y), self._closed + avoid)
            path[-1] = (p.x, p.y)
        self.driver.set_path(path)

    def _path_shut(self, frame) -> bool:
        """A door has shut since the leg was planned, and the path ahead runs through it."""
        closed = self.task.closed_doors(frame.t)
        newly = not set(closed) <= set(self._closed)
        before, self._closed = self._closed, closed
        if not newly:
            return False
        ahead = self.driver.ahead(frame.x, frame.y, 0.0, math.inf, 0.05)
        if not len(ahead):
            return False
        was = self.task.guide_grid(before).is_free(ahead[:, 0], ahead[:, 1])
        now = self.task.guide_grid(closed).is_free(ahead[:, 0], ahead[:, 1])
        return bool(np.any(was & ~now))

    def advance(self, frame) -> None:
        """Update after a step: cross the next door pass's door, arrive at a place, pause, name
        it, then head for the next. A door that shuts across the way ahead sends the guide
        round it (a teacher would not push the robot at a closed door for minutes), leaving
        out a pass through it."""
        self.place_here = ""
        if self.done:
            return
        step = np.array([self._xy, (frame.x, frame.y)])
        self._xy = (frame.x, frame.y)
        if self._passes:
            d = self._passes[0]
            door = self.task.plan.door(d.door)
            want = door_crossings(np.array([d.entry, d.exit]), door)
            crossed = np.array_equal(door_crossings(step, door, self.PASS_MARGIN_M), want)
            if crossed or math.hypot(frame.x - d.exit[0], frame.y - d.exit[1]) < self.PASS_MARGIN_M:
                self._after = self._passes.pop(0)
                self.passed.append(self._after)
                self._set_leg(frame)
        if self._pause >= self.PAUSE_S and self._path_shut(frame):
            self._set_leg(frame)
        self._watch_progress(frame)
        p = self.task.plan.place(self.stops[self.index])
        if not self._passes and math.hypot(frame.x - p.x, frame.y - p.y) < max(0.3, self.driver.cfg.goal_tolerance * 2):
            self._pause -= frame.dt
            if self._pause <= 0:
                self.place_here = self.stops[self.index]
                self._pause = self.PAUSE_S
                if self.index + 1 >= len(self.stops):
                    self.done = True
                else:
                    self._next_place(frame)

    def _watch_progress(self, frame) -> None:
        """A stall while driving (no STUCK_M of progress in STUCK_S): back off, then plan the leg
        again from where the robot stands (the driver's own rules can take turns for ever)."""
        t0, x0, y0 = self._since
        if self._pause < self.PAUSE_S or frame.t < self._backoff_until or math.hypot(frame.x - x0, frame.y - y0) >= self.STUCK_M:
            self._since = (frame.t, frame.x, frame.y)
            return
        if frame.t - t0 >= self.STUCK_S:
            self._backoff_until = frame.t + self.BACKOFF_S
            self._since = (frame.t + self.BACKOFF_S, frame.x, frame.y)
            self.unstuck += 1

    def command(self, frame) -> tuple[float, float]:
        if self.done or self._pause < self.PAUSE_S:
            return (0.0, 0.0)
        if frame.t < self._backoff_until:
            if frame.t + frame.dt >= self._backoff_until:
                self._set_leg(frame)  # backed off: the leg again from here
            return (-self.BACKOFF_MPS, 0.0)
        return self.driver.command(frame.pose, frame.laser, frame.collision, frame.dt)
