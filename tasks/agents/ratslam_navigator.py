"""The RatSLAM navigator: the paper's delivery robot as an agent of ``ratsim/Delivery-v0``.

It builds its map on a guided tour (the guide names the place it stands at, and the
navigator labels its active experience with it, as the paper's robot was taught), then for
each delivery plans on the temporal map to the goal's experience, follows the route's
waypoints in its own map frame with the laser path driver (obstacle avoidance, corridor
centring), keeps mapping and relaxing as it drives, replans as the map changes, lowers a
link's confidence when it cannot get through (a closed door, a blocked passage) and plans
around it, and gives up after a time-out and reports why. Arrival is its own call: where its
map pose is within ``arrive_m`` of the taught place it stops, and once its own odometry
reads still it declares arrival (the action's ``deliver``); the env judges the declaration
from ground truth, and the navigator never learns the verdict (a wrong belief is a failure
the scorer counts; it carries on with the next delivery). Everything it uses comes from its
observation (camera, odometry, laser) and the goal; ground truth in ``info`` is only read by
the scorer, never here (the tour's place names and the guide's command are the teacher's
words, all an agent may read of ``info``: :class:`tasks.wrappers.AgentInfo`).

Beyond the paper (whose laser served obstacle avoidance and corridor centring only), the
laser also keeps the map pose metric (:mod:`tasks.agents.scan_tracking`): every tour
experience keeps the scan taken where it was made; on the tour's second pass a scan that
matches experiences made long before closes a loop with the measured offset (the passes of
a look-alike cubicle aisle, which views alone left 1.5-2.5 m apart, line up), registered
pairwise to the one old experience whose own scan it matches; while
delivering, the pose is tracked against those scans, and the route is planned from the
experience the track is at. RatSLAM keeps mapping and relaxing throughout; its own pose is
the fall-back when the laser track is lost. ``scan_tracker.enabled`` and
``tour_laser_closures`` switch the two off.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from sim.driving import PathDriver
from tasks.agents.navigator_config import DeliveryReport, NavigatorConfig
from tasks.agents.route_following import RouteFollowing
from tasks.agents.scan_tracking import ScanTracker
from tasks.agents.tour_teaching import TourTeaching
from tasks.driving import LocalPlanner
from tasks.errors import TaskError
from tasks.wrappers import scorer_info

__all__ = ["DeliveryReport", "NavigatorConfig", "RatSLAMNavigator", "deliver", "scorer_info"]


class RatSLAMNavigator(TourTeaching, RouteFollowing):
    """The baseline agent. ``laser_angles``: bearings of the laser beams (rad, right to left).
    Its tour (:mod:`tasks.agents.tour_teaching`) and its way to a goal
    (:mod:`tasks.agents.route_following`) live in their own modules; perception, arrival and
    the delivery's report here."""

    def __init__(self, place_names: tuple[str, ...], laser_angles: np.ndarray, frame_dt: float,
                 config: NavigatorConfig | None = None, overrides: Mapping[str, Any] | None = None) -> None:
        from ratslam.config import load_config
        from ratslam.system import RatSLAM

        self.config = config or NavigatorConfig()
        self.place_names = tuple(place_names)
        self.frame_dt = float(frame_dt)
        merged: dict[str, Any] = {"pose_cells": {"inject_energy": self.config.tour_inject_energy}}
        for section, values in (overrides or {}).items():
            merged[section] = {**merged.get(section, {}), **dict(values)}
        self.slam = RatSLAM(load_config(self.config.preset, overrides=merged))
        self.driver = PathDriver(laser_angles, self.config.driver)  # holds the route in the map frame
        self.local = LocalPlanner(laser_angles, self.config.local_map)  # laser evidence grid: what it drives by
        self.odom = np.zeros(3)  # dead-reckoned pose (the local planner's frame)
        self.places: dict[str, tuple[int, np.ndarray]] = {}  # name -> (experience, offset x, y in its frame)
        self.time = 0.0
        self.reports: list[DeliveryReport] = []
        self.goal: str | None = None
        self._recover = 0.0
        self._insist_until = -math.inf
        self._stalls = 0
        self._taught_experiences = 0
        self._tour_end_time: float | None = None
        self._history: list[tuple[float, float, float]] = []
        self._last_laser: np.ndarray | None = None
        self._last_odometry = (0.0, 0.0)  # (v, omega) its encoders read over the last step
        self.declared = False            # it declared arrival in the current delivery
        self._still_steps = 0
        # laser tracking against the tour's experiences (each keeps the scan taken where it was made)
        self.tracker = ScanTracker(laser_angles, self.config.scan_tracker) if self.config.scan_tracker.enabled else None
        self._touring = False
        self._next_closure = 0.0
        self.tour_laser_closures = 0
        self.tour_closures_drifted = 0   # tour laser fits refused by tour_closure_drift
        self._last_fix: tuple[int, np.ndarray] | None = None  # (experience, robot in its frame): the last closure,
        self._driven_since_fix = 0.0                          # carried by odometry since, and the way driven
        self.retaught = 0                # teacher's-word loop closures on the tour
        self._blocked: list[tuple[int, float, float, float, float]] = []  # (experience, x, y in its frame, until
                                                                         # when, radius) where a stall found the way shut

    # -- perception ------------------------------------------------------------------

    def observe(self, obs: Mapping[str, np.ndarray]) -> None:
        """Feed one observation to RatSLAM: odometry over the frame, then the camera image."""
        v, w = (float(x) for x in obs["odometry"])
        self._last_odometry = (v, w)
        self.slam.on_odometry(v, w, self.frame_dt)
        self.time += self.frame_dt
        th = self.odom[2] + 0.5 * w * self.frame_dt
        self.odom += (v * self.frame_dt * math.cos(th), v * self.frame_dt * math.sin(th), w * self.frame_dt)
        if obs.get("laser") is not None:
            self._last_laser = np.asarray(obs["laser"], np.float64)
            self.local.integrate(self.odom, obs["laser"], self.frame_dt)
        img = obs[self.config.camera]
        self.slam.on_image(img[..., 0] if img.ndim == 3 and img.shape[2] == 1 else img, self.time)
        self._track(v, w)

    def wake(self, obs: Mapping[str, np.ndarray]) -> None:
        """Switched on (a state loaded, :mod:`tasks.agents.navigator_state`): the first scan starts
        the laser evidence grid, which a reboot lost; the map and the map pose are as saved."""
        if obs.get("laser") is not None:
            self._last_laser = np.asarray(obs["laser"], np.float64)
            self.local.integrate(self.odom, obs["laser"], 0.0)
        self._last_odometry = tuple(float(x) for x in obs["odometry"])

    def maintain(self, radius_m: float):
        """Map maintenance while docked: merge the experience map to one experience per
        ``radius_m`` (:meth:`ratslam.system.RatSLAM.prune_map`, the persistent-navigation
        paper's density pruning). The tour's frozen experiences all survive with their ids, so
        the taught places and the laser references (all made on the tour) stand; what goes is
        what delivering added where the map was dense already. Returns the prune's
        :class:`~ratslam.map_maintenance.PruneResult` (``removed``: how many experiences went;
        ``kept``: the survivors' old ids, for whoever holds experience ids)."""
        em = self.slam.experience_map
        held = [e for e, _ in self.places.values()]
        if (held and max(held) >= em.frozen) or (self.tracker is not None and self.tracker.n_refs > em.frozen):
            raise TaskError("maintenance needs the tour map frozen (freeze_tour_map) and every place taught on it",
                            field="navigator.freeze_tour_map", value=self.config.freeze_tour_map)
        result = self.slam.prune_map(radius_m)  # the laser track's anchor is a tour experience: its id stands
        self._blocked = []
        return result

    def _track(self, v: float, w: float) -> None:
        """Tour: new experiences keep the scan taken where they were made. After it: carry the
        laser track by odometry and fix it against those scans."""
        if self.tracker is None or self._last_laser is None:
            return
        if self._touring:
            self._carry_last_fix(v, w)
            while self.tracker.n_refs < self.slam.n_experiences:
                self.tracker.add_reference(self.tracker.n_refs, self._last_laser)
            if self.config.tour_laser_closures and self.time >= self._next_closure:
                self._next_closure = self.time + self.config.tour_closure_every_s
                self._tour_closure()
            return
        if self.tracker.n_refs == 0:
            return
        self.tracker.integrate(v, w, self.frame_dt)
        poses = self.slam.experience_map.poses[: self.tracker.n_refs]
        fixed = self.tracker.update(self.time, self._last_laser, poses, fallback=self.slam.robot_map_pose,
                                    history=self._seen_around)
        follow = self.config.slam_follows_track_m
        if fixed and follow > 0:
            est = self.tracker.pose(poses)
            if est is not None and math.hypot(*(est[:2] - self.slam.robot_map_pose[:2])) > follow:
                self.slam.relocalise(self.tracker.anchor, self.tracker.rel)

    def _seen_around(self, radius: float) -> np.ndarray:
        """The obstacles the local laser grid holds within ``radius`` of the robot, (M, 2) in
        the robot's frame (odometry carries them: what it saw behind it a minute ago)."""
        pts = self.local.obstacles()
        ox, oy, oth = self.odom
        d = pts - (ox, oy)
        d = d[np.hypot(d[:, 0], d[:, 1]) < radius]
        c, s = math.cos(oth), math.sin(oth)
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])

    @property
    def pose(self) -> np.ndarray:
        """The robot's pose in its own map frame: the laser track while it holds, else RatSLAM's."""
        if self.tracker is not None and self.tracker.valid:
            p = self.tracker.pose(self.slam.experience_map.poses[: self.tracker.n_refs])
            if p is not None:
                return p
        return self.slam.robot_map_pose

    # -- delivering ----------------------------------------------------------------------

    def begin(self, goal: str) -> None:
        """Start a delivery to ``goal``."""
        self.goal = goal
        self.started = self.time
        self._next_plan = self.time
        self._best_remaining = math.inf
        self._best_time = self.time
        self._route_exps = np.zeros(0, np.int64)
        self._route_s = math.nan         # the planned route's travel time (s, blocked zones' cost included)
        self.replans = 0
        self.link_failures = 0
        self.reason = ""
        self._holding = False
        self._insist_until = -math.inf
        self._stalls = 0
        self.declared = False
        self._still_steps = 0
        self._history.clear()

    def act(self, obs: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """One control step of the current delivery (an action of ``ratsim/Delivery-v0``: motion
        and the declaration); the observation is that of the last step."""
        if self.goal is None:
            raise TaskError("no delivery started: call begin(goal)", field="goal", value=None)
        if self.goal not in self.places:
            self.reason = "unknown place"
            return self._action(0.0, 0.0)
        if self.time - self.started >= self.config.timeout_s:
            self.reason = "timeout"
            return self._action(0.0, 0.0)
        x, y, th = self.pose
        target = self.place_position(self.goal)
        to_goal = math.hypot(target[0] - x, target[1] - y)
        if self.local.stuck and to_goal < self.config.arrive_stuck_m:
            self._holding = True  # as near as the local planner can get
        if to_goal < self.config.arrive_m or (self._holding and to_goal < self.config.arrive_stuck_m):
            # its own map pose says it is at the taught place: stop, and once its own odometry
            # says it stands still, declare arrival (the env judges the declaration)
            self._still_steps = self._still_steps + 1 if self._standing_still() else 0
            if self._still_steps >= self.config.declare_still_steps:
                self.declared = True
                return self._action(0.0, 0.0, deliver=True)
            return self._action(0.0, 0.0)
        self._still_steps = 0
        if self.time >= self._next_plan:
            self._plan(target)
        laser = obs.get("laser")
        if self._recover > 0:
            self._recover -= self.frame_dt
            turn = 0.8 if self._recover > 0.5 * self.config.recover_s else 0.0
            return self._action(-0.1 if turn else 0.0, turn)
        remaining = self.driver.remaining(x, y)
        self._history.append((self.time, x, y))
        while self._history and self._history[0][0] < self.time - self.config.stall_s:
            self._history.pop(0)
        t_old, x_old, y_old = self._history[0]
        not_moving = self.time - t_old >= self.config.stall_s - 1.5 * self.frame_dt and \
            math.hypot(x - x_old, y - y_old) < self.config.stall_progress_m
        if remaining < self._best_remaining - self.config.stall_progress_m:
            self._best_remaining, self._best_time = remaining, self.time
        if not_moving or self.time - self._best_time > 4 * self.config.stall_s:
            self._stalled()
        if laser is not None:
            reach = self.local.cfg.target_m
            weight = self.config.insist_weight if self.time < self._insist_until else None
            v, w = self.local.command(self.odom, laser, self._to_odom(self.driver.carrot(x, y, reach)), self.time,
                                      target_weight=weight)
        else:  # no laser: pure pursuit of the route
            v, w = self.driver.command((x, y, th), laser, False, self.frame_dt)
        return self._action(v, w)

    @staticmethod
    def _action(v: float, w: float, deliver: bool = False) -> dict[str, Any]:
        """An action of ``ratsim/Delivery-v0``: the motion and whether it declares arrival."""
        return {"motion": np.array([v, w], np.float32), "deliver": int(deliver)}

    def _standing_still(self) -> bool:
        """Its own odometry of the last step reads (near) zero speed and turn rate."""
        v, w = self._last_odometry
        return abs(v) <= self.config.still_speed_mps and abs(w) <= self.config.still_turn_radps

    def diagnostics(self) -> dict[str, float]:
        """The navigator's state now, as numbers (a trace's columns): its map pose, the laser
        track (valid, its anchor, fixes and jumps so far, a jump proposed and not yet
        confirmed), this delivery's stalls, link failures and replans, the blocked zones in
        force, whether it has declared arrival, the nearest laser range, and the route: its
        travel time and its point 3 m ahead (a route flipping between two ways shows as that
        point jumping back and forth)."""
        x, y, th = (float(v) for v in self.pose)
        tr = self.tracker
        laser = self._last_laser
        ahead = self.driver.carrot(x, y, 3.0) if len(self.driver.path) else (math.nan, math.nan)
        return {"map_x": x, "map_y": y, "map_th": th,
                "track_valid": float(tr is not None and tr.valid), "track_anchor": float(tr.anchor if tr else -1),
                "track_fixes": float(tr.fixes if tr else 0), "track_jumps": float(tr.jumps if tr else 0),
                "track_proposal": float(tr is not None and tr.proposal_pending),
                "stalls": float(self._stalls), "declared": float(self.declared),
                "link_failures": float(getattr(self, "link_failures", 0)), "replans": float(getattr(self, "replans", 0)),
                "blocked_zones": float(sum(1 for z in self._blocked if z[3] > self.time)),
                "laser_min": float(np.nanmin(laser)) if laser is not None and len(laser) else math.nan,
                "route_s": float(getattr(self, "_route_s", math.nan)),
                "slam_x": float(self.slam.robot_map_pose[0]), "slam_y": float(self.slam.robot_map_pose[1]),
                "route_ahead_x": float(ahead[0]), "route_ahead_y": float(ahead[1])}

    @property
    def tour_end_time(self) -> float | None:
        """The map time the guided tour ended at (links made later were made while delivering); None before."""
        return self._tour_end_time

    def end(self) -> DeliveryReport:
        """Close the current delivery and report it as the robot saw it: it declared arrival,
        or it gave up (timeout, unknown place), or the episode ended first. Nothing of the
        env's verdict reaches it; the scorer compares the report with ground truth."""
        reason = "declared" if self.declared else (self.reason or "episode ended")
        r = DeliveryReport(self.goal or "", self.declared, reason, self.time - self.started, self.replans,
                           self.link_failures)
        self.reports.append(r)
        self.goal = None
        return r


def deliver(env, navigator: RatSLAMNavigator, goal: str, obs, *, continue_episode: bool = True,
            time_limit_s: float | None = None,
            on_step: Callable[[Mapping[str, Any]], None] | None = None) -> tuple[Any, dict, DeliveryReport]:
    """One delivery through the public env API: reset (continuing), then drive until the env ends
    the episode (the navigator's declaration judged, or the time limit).

    ``on_step`` is handed each step's ``info`` after the navigator has seen the step (a
    scorer's hook, as in :meth:`RatSLAMNavigator.run_tour`). Returns the last observation,
    the last info (ground truth, for the scorer) and the navigator's report.
    """
    opts: dict[str, Any] = {"goal": goal, "continue": continue_episode}
    if time_limit_s is not None:
        opts["time_limit_s"] = time_limit_s
    obs, info = env.reset(options=opts)
    navigator.begin(goal)
    while True:
        # the navigator acts on its observation alone; ``terminated`` / ``truncated`` only end
        # the loop (a declaration judged, the time limit), as the harness that runs it
        action = navigator.act(obs)
        obs, _, terminated, truncated, info = env.step(action)
        navigator.observe(obs)
        if on_step is not None:
            on_step(scorer_info(env, info))
        if terminated or truncated:
            break
    return obs, scorer_info(env, info), navigator.end()


