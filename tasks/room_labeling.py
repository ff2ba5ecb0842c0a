"""The RoomLabeling task: name the room or corridor the robot is in (the RatChat protocol).

A guide drives the robot along the protocol route of :mod:`tasks.room_routes` (the agent
does not steer): two sections, each a learning phase (first visit) then a recognition
phase (revisit). Every step the agent sees its forward camera image, its wheel odometry,
the phase and, during learning phases, the teacher's label for the current place (the
ground-truth room from the floor plan's polygons). Its action labels the current place:
a concept index, or ``n_concepts`` for 'uncertain'. In recognition phases the reward is
+1 for the correct room, 0 for uncertain and -1 for a wrong one; learning phases give 0.

The action of step ``t`` labels observation ``t``; ``info`` of observation ``t`` carries
its ground truth (``room``, ``phase``, ``pose``), so scoring never reaches into the
simulator. Metrics (per recognition phase: accuracy, uncertain and wrong rates) come with
the last ``info``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

import gymnasium as gym
import numpy as np

from tasks.errors import TaskError
from tasks.room_routes import PHASES, RECOGNITION, ProtocolRoute, RouteConfig, plan_protocol_route
from tasks.room_scoring import UNCERTAIN, outcome_rates
from tasks.task import Task

NO_LABEL_NAME = "none"


@dataclass(frozen=True)
class RoomLabelingConfig:
    """Everything a RoomLabeling episode needs; ``gymnasium.make`` kwargs override it.

    ``floor``: built-in floor name or JSON path; ``floor_seed`` (not None) generates a floor
    with :func:`sim.floorgen.generate_floorplan` instead. ``sim``: further
    :class:`sim.config.SimConfig` overrides (nested dicts). ``route``, ``follower``:
    overrides of :class:`RouteConfig` and :class:`sim.follower.FollowerConfig`.
    """

    floor: str = "office_small"
    floor_seed: int | None = None
    frame_dt: float = 0.2             # one step: camera and odometry at 5 Hz (paper: 7 Hz images)
    speed_mps: float = 0.4            # the guide's cruise speed
    odometry_noise: str = "default"   # or "none"
    doors: bool = False               # door schedules on (the route is planned for t = 0)
    route: RouteConfig = field(default_factory=RouteConfig)
    follower: Mapping[str, Any] | None = None
    sim: Mapping[str, Any] | None = None
    max_steps: int = 30000
    render_px_per_m: float = 12.0

    def __post_init__(self) -> None:
        for name in ("frame_dt", "speed_mps", "render_px_per_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise TaskError("must be a positive number", field=name, value=v)
        if self.odometry_noise not in ("default", "none"):
            raise TaskError("must be 'default' or 'none'", field="odometry_noise", value=self.odometry_noise)
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise TaskError("must be a positive integer", field="max_steps", value=self.max_steps)


def config_with(config: RoomLabelingConfig, overrides: Mapping[str, Any],
                where: str = "kwargs") -> RoomLabelingConfig:
    """``config`` with fields replaced from ``overrides`` (unknown keys raise TaskError)."""
    known = {f.name for f in fields(RoomLabelingConfig)}
    changes = {}
    for key, value in overrides.items():
        if key not in known:
            raise TaskError(f"unknown option (known: {', '.join(sorted(known))})", field=f"{where}.{key}",
                            value=value)
        if key == "route" and isinstance(value, Mapping):
            route_known = {f.name for f in fields(RouteConfig)}
            for k in value:
                if k not in route_known:
                    raise TaskError(f"unknown route option (known: {', '.join(sorted(route_known))})",
                                    field=f"{where}.route.{k}", value=value[k])
            value = replace(config.route, **dict(value))
        changes[key] = value
    return replace(config, **changes)


def _sim_config(cfg: RoomLabelingConfig):
    from sim.config import OdometryNoise, SimConfig, from_dict

    sim = from_dict(SimConfig, dict(cfg.sim or {}), "sim")
    sim = replace(sim, frame_dt=cfg.frame_dt, door_schedule=cfg.doors,
                  robot=replace(sim.robot, cruise_speed=cfg.speed_mps))
    if sim.sensors.forward is None or sim.sensors.laser is None:
        raise TaskError("RoomLabeling needs the forward camera and the laser", field="sim.sensors",
                        value=sim.sensors)
    if cfg.odometry_noise == "none":
        sim = replace(sim, odometry=OdometryNoise.none())
    return sim


def load_plan(cfg: RoomLabelingConfig):
    """The floor plan of ``cfg``: built-in / file, or generated from ``floor_seed``."""
    if cfg.floor_seed is not None:
        from sim.floorgen import generate_floorplan

        return generate_floorplan(int(cfg.floor_seed))
    from sim.floorplan import load_floorplan

    return load_floorplan(cfg.floor)


class RoomLabelingTask(Task):
    """See the module docstring. Build with a :class:`RoomLabelingConfig`."""

    def __init__(self, config: RoomLabelingConfig | None = None) -> None:
        from sim.follower import FollowerConfig
        from sim.config import from_dict
        from sim.sensors import laser_angles
        from sim.simulator import Simulator

        self.config = cfg = config or RoomLabelingConfig()
        self.plan = load_plan(cfg)
        self.concepts: tuple[str, ...] = tuple(r.name for r in self.plan.rooms)
        self.sim_config = _sim_config(cfg)
        self.follower_config = from_dict(FollowerConfig, dict(cfg.follower or {}), "follower")
        self.sim = Simulator(self.plan, self.sim_config, seed=0)
        laser = self.sim_config.sensors.laser
        self.laser_angles = laser_angles(laser.beams, laser.fov_deg)
        self.uncertain_action = len(self.concepts)
        self.no_label = len(self.concepts)
        self._room_index = {name: k for k, name in enumerate(self.concepts)}
        self._spaces()
        self._base_image = None
        self._frame = None
        self.route: ProtocolRoute | None = None

    # -- spaces ----------------------------------------------------------------------

    def _spaces(self) -> None:
        r = self.sim_config.robot
        shape = tuple(self.sim.sensors.image_shape("forward"))
        shape = shape if len(shape) == 3 else (*shape, 1)
        self._odo_high = np.array([2.0 * r.max_speed, 2.0 * r.max_omega, 10.0], np.float32)
        self._odo_low = np.array([-2.0 * r.max_speed, -2.0 * r.max_omega, 0.0], np.float32)
        self.observation_space = gym.spaces.Dict({
            "image": gym.spaces.Box(0, 255, shape, np.uint8),
            "odometry": gym.spaces.Box(self._odo_low, self._odo_high, (3,), np.float32),
            "label": gym.spaces.Discrete(len(self.concepts) + 1),
            "phase": gym.spaces.Discrete(len(PHASES)),
        })
        self.action_space = gym.spaces.Discrete(len(self.concepts) + 1)

    # -- episode ---------------------------------------------------------------------

    def initialize_episode(self, rng: np.random.Generator, options: Mapping[str, Any], seeded: bool) -> None:
        if options:
            raise TaskError("RoomLabeling takes no reset options", field="options", value=dict(options))
        from sim.simulator import Simulator

        sim_seed = int(rng.integers(0, 2**31 - 1))
        self.route = plan_protocol_route(self.plan, rng, self.config.route)
        # A fresh simulator per episode: Simulator.reset(seed=s) twice with the same s
        # does not repeat the odometry and laser noise (its SeedSequence spawns anew).
        self.sim.close()
        self.sim = Simulator(self.plan, self.sim_config, seed=sim_seed)
        self._frame = self.sim.reset(pose=self.route.start)
        self.phase_index = 0
        self._start_follower()
        self.steps = 0
        self.done = False
        self._reward = 0.0
        self._last_outcome: str | None = None
        self._room = self._truth(self._frame, None)
        self.trajectory: list[tuple[float, float]] = [(self._frame.x, self._frame.y)]
        self.actions: list[int] = []
        self._scored: dict[str, tuple[list, list]] = {p: ([], []) for p in PHASES}
        self.collisions = 0

    def _start_follower(self) -> None:
        from sim.follower import RouteFollower

        phase = self.route.phases[self.phase_index]
        self.follower = RouteFollower(phase.waypoints, False, self.sim_config.robot, self.laser_angles,
                                      self.follower_config, speed=self.config.speed_mps)

    def _truth(self, frame, previous: str | None) -> str | None:
        """Ground-truth room of a frame (the previous one where no polygon holds the robot)."""
        room = self.plan.room_at(frame.x, frame.y)
        return previous if room is None else room

    @property
    def phase(self) -> str:
        return PHASES[self.phase_index]

    def parse_action(self, action: Any) -> int:
        """An action as an index: a concept index, ``n_concepts`` / 'uncertain', or a name."""
        if isinstance(action, str):
            if action == UNCERTAIN:
                return self.uncertain_action
            if action in self._room_index:
                return self._room_index[action]
            raise TaskError("unknown label", field="action", value=action)
        a = np.asarray(action)
        if a.size != 1 or not np.issubdtype(a.dtype, np.integer):
            raise TaskError("must be an integer label index", field="action", value=action)
        k = int(a.reshape(()))
        if not 0 <= k <= self.uncertain_action:
            raise TaskError(f"must be in [0, {self.uncertain_action}]", field="action", value=k)
        return k

    def before_step(self, action: Any) -> None:
        if self.done:
            raise TaskError("the episode is over; call reset()", field="action", value=action)
        k = self.parse_action(action)
        label = None if k == self.uncertain_action else self.concepts[k]
        truth = self._room
        if truth is None:
            self._last_outcome = None
        elif label is None:
            self._last_outcome = "uncertain"
        else:
            self._last_outcome = "correct" if label == truth else "wrong"
        recognition = self.route.phases[self.phase_index].kind == RECOGNITION
        self._reward = {"correct": 1.0, "wrong": -1.0}.get(self._last_outcome, 0.0) if recognition else 0.0
        truths, labels = self._scored[self.phase]
        truths.append(truth)
        labels.append(label)
        self.actions.append(k)
        # drive one frame
        frame = self._frame
        v, w = self.follower.command(frame.pose, frame.laser, frame.collision, self.sim_config.frame_dt)
        frame = self.sim.step(v, w)
        self.collisions += int(frame.collision)
        self._frame = frame
        self.steps += 1
        if self.follower.laps > 0:
            if self.phase_index + 1 < len(self.route.phases):
                self.phase_index += 1
                self._start_follower()
            else:
                self.done = True
        self._room = self._truth(frame, self._room)
        self.trajectory.append((frame.x, frame.y))

    def get_observation(self) -> dict[str, np.ndarray]:
        frame = self._frame
        image = frame.images["forward"]
        if image.ndim == 2:
            image = image[:, :, None]
        odo = np.clip(np.array([frame.v, frame.omega, frame.dt], np.float32), self._odo_low, self._odo_high)
        learning = self.route.phases[self.phase_index].kind != RECOGNITION
        label = self._room_index.get(self._room, self.no_label) if learning else self.no_label
        return {"image": np.ascontiguousarray(image, dtype=np.uint8), "odometry": odo,
                "label": int(label), "phase": int(self.phase_index)}

    def get_reward(self) -> float:
        return self._reward

    def get_termination(self) -> tuple[bool, bool]:
        return self.done, (not self.done) and self.steps >= self.config.max_steps

    def get_info(self) -> dict[str, Any]:
        frame = self._frame
        return {
            "room": self._room,
            "room_index": self._room_index.get(self._room, -1),
            "phase": self.phase,
            "section": self.route.phases[self.phase_index].section,
            "pose": (float(frame.x), float(frame.y), float(frame.theta)),
            "t": float(frame.t),
            "step": self.steps,
            "collision": bool(frame.collision),
            "last_outcome": self._last_outcome,
            "concepts": self.concepts,
        }

    def get_metrics(self) -> dict[str, float]:
        out: dict[str, float] = {"steps": float(self.steps), "collisions": float(self.collisions),
                                 "route_length_m": self.route.length}
        for phase in PHASES:
            truths, labels = self._scored[phase]
            rates = outcome_rates(truths, labels)
            out[f"{phase}_steps"] = float(rates["steps"])
            if phase.startswith("recognition"):
                n = phase.split("_")[1]
                out[f"recognition_accuracy_{n}"] = rates["accuracy"]
                out[f"recognition_uncertain_{n}"] = rates["uncertain_rate"]
                out[f"recognition_wrong_{n}"] = rates["wrong_rate"]
        return out

    # -- rendering ---------------------------------------------------------------------

    def render(self) -> np.ndarray:
        """Top-down floor with the path coloured by the agent's labels and the robot."""
        import cv2

        from sim.floorplot import draw_robot, render_topdown

        if self._base_image is None:
            self._base_image, self._tf = render_topdown(self.plan, self.config.render_px_per_m,
                                                        show_places=False)
        img = self._base_image.copy()
        if self._frame is None:
            return img
        colours = label_colours(len(self.concepts))
        pts = self._tf.points(np.asarray(self.trajectory[:len(self.actions)], float).reshape(-1, 2))
        for (u, v), k in zip(pts, self.actions):
            cv2.circle(img, (int(u), int(v)), 2, colours[k], -1, cv2.LINE_8)
        draw_robot(img, self._tf, self._frame.pose)
        text = f"{self.phase}  {self._room or '-'}"
        cv2.putText(img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        return img

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()


def label_colours(n: int) -> list[tuple[int, int, int]]:
    """RGB colour per concept index (tab10-like), then black for 'uncertain' (index n)."""
    base = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
    return [base[k % len(base)] for k in range(n)] + [(0, 0, 0)]
