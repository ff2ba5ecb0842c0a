"""The RatSLAM navigator: the paper's delivery robot as an agent of ``ratsim/Delivery-v0``.

It builds its map on a guided tour (the guide names the place it stands at, and the
navigator labels its active experience with it, as the paper's robot was taught), then for
each delivery plans on the temporal map to the goal's experience, follows the route's
waypoints in its own map frame with the laser path driver (obstacle avoidance, corridor
centring), keeps mapping and relaxing as it drives, replans as the map changes, lowers a
link's confidence when it cannot get through (a closed door, a blocked passage) and plans
around it, and gives up after a time-out and reports why. Everything it uses comes from
its observation (camera, odometry, laser) and the goal; ground truth in ``info`` is only
read by the scorer, never here (the tour's place names are the teacher's words).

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
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ratslam.experience_map import wrap_angle
from tasks.agents.scan_tracking import ScanTracker, ScanTrackerConfig, relative
from tasks.driving import DriverConfig, LocalMapConfig, LocalPlanner, PathDriver
from tasks.errors import TaskError


@dataclass(frozen=True)
class NavigatorConfig:
    """The navigator's behaviour: RatSLAM preset, planning rate, arrival, failure handling."""

    preset: str = "indoor"            # ratslam preset: 24x18 SAD on the forward camera (relocalises best on revisits)
    camera: str = "forward"           # observation key of the camera fed to RatSLAM
    inject_energy: float = 0.05       # pose-cell view injection while delivering (the preset's; the laser track keeps the pose, and 0.2 closed false loops)
    tour_inject_energy: float = 0.05  # ... and on the tour (0.2 closed false loops in the cubicle aisle, bending the taught map)
    replan_s: float = 1.0             # plan again this often (the map moves as it relaxes)
    arrive_m: float = 0.25            # stop when the map pose is this near the taught place
    arrive_stuck_m: float = 1.0       # ... or this near when the local planner can get no nearer
    declare_still_steps: int = 2      # then declare arrival once its odometry has read still for this many steps
    still_speed_mps: float = 0.02     # ... speed (m/s) that reads as still
    still_turn_radps: float = 0.05    # ... turn rate (rad/s) that reads as still (the encoders' noise is 0.002)
    stall_s: float = 10.0             # no progress for this long: the link ahead failed
    stall_progress_m: float = 0.3     # progress that counts (path length to the goal)
    failure_reach_m: float = 2.5      # links starting this near ahead take the blame for a stall
    timeout_s: float = 290.0          # give up on a delivery after this long
    recover_s: float = 3.0            # after a stall: back off and turn for this long
    links_blamed: int = 3             # route links just ahead whose confidence a stall lowers
    drop_failed_links: bool = True    # ... down to removal for links made after the tour (tour links keep a floor:
                                      # doors reopen; off, a false closure through office_1's wall kept the robot
                                      # pushing at the wall for whole deliveries)
    block_radius_m: float = 0.6       # ... and the route points just ahead become blocked zones of this radius, which
    block_s: float = 180.0            # ... every link through them avoids (planner.blocked_cost_s) for this long
                                      # (a closed door: the map has many parallel links through it; 0: off)
    join_window: int = 300            # route experiences searched for the point to join the route at
    join_radius_m: float = 1.5        # ... within this of the robot's map pose
    insist_after_stalls: int = 2      # from this many stalls in one delivery on (0: off), after each stall ...
    insist_weight: float = 12.0       # ... the local planner costs each metre it misses the route's carrot by this much
                                      # (LocalMapConfig.target_weight, 3: a robot in a room beside the corridor the route
                                      # runs along settles at the wall nearest the carrot rather than go round through
                                      # the door; seeds 0 and 1 sat so in lab_2 and office_1 for whole deliveries) ...
    insist_s: float = 30.0            # ... for this long
    driver: DriverConfig = field(default_factory=DriverConfig)
    local_map: LocalMapConfig = field(default_factory=LocalMapConfig)
    scan_tracker: ScanTrackerConfig = field(default_factory=ScanTrackerConfig)  # laser fixes of the map pose
    join_in_sight: bool = True        # join the route only at points the laser map shows in sight: a robot the
                                      # local planner had turned along a wall (a person in the doorway) joined the
                                      # route in the corridor behind the wall, 1.3 m away, and drove into the corner
                                      # (off, with pairwise tour closures: the full runs failed from delivery 7 at
                                      # seed 0 and from delivery 1 at seed 1; on, both replays delivered)
    freeze_tour_map: bool = True      # after the tour its experiences keep their (laser-closed) poses; later ones
                                      # relax against them (off, delivery-time view closures bent the meeting
                                      # room 0.8 m over 150 deliveries and it was refused from then on)
    retaught_closures: bool = True    # on the tour, a place the guide names again closes the loop to its first lesson
    tour_laser_closures: bool = True  # on the tour, a laser match to an experience made long before closes a loop
    tour_closure_every_s: float = 1.0
    tour_closure_age_s: float = 60.0  # ... only experiences at least this old (not the robot's fresh trail)
    tour_closure_inliers: float = 0.85  # ... explaining this fraction of the scan
    tour_closure_m: float = 2.0       # ... at most this far from RatSLAM's pose
    tour_closure_turn_rad: float = 0.5  # ... and turning its heading by at most this (turning on the spot at the
                                      # charger, the corridor's dead end, a fit turned the map 70 degrees and the
                                      # next leg, 41 m along the main corridor, came out 20 m wrong)
    tour_closure_margin: float = 0.02  # ... explaining this much more than the best other fit within tour_closure_m (look-alike rooms; 0: off)
    tour_closure_pair_inliers: float = 0.5  # ... and then registered to one nearby old experience's own scan alone, which
                                      # must explain this fraction; the loop closes to the best of them with that
                                      # pairwise offset (0: off, close to the nearest in sight with the local map's fit)
    tour_closure_pair_radius_m: float = 2.0  # ... experiences this near the fit are tried ...
    tour_closure_pair_tries: int = 16  # ... at most this many, nearest first
    tour_closure_pair_m: float = 0.3  # ... and the pairwise fit must lie this near the local map's
    tour_closure_pair_pinned: float = 0.01  # ... and pin the translation at least this well in its weakest direction
                                      # (scan_tracking.translation_constraint: two scans of a corridor slide along it)

    def __post_init__(self) -> None:
        from tasks.errors import check_config_fields

        check_config_fields(
            self, "navigator",
            positive=("replan_s", "arrive_m", "arrive_stuck_m", "stall_s", "failure_reach_m", "timeout_s",
                      "still_speed_mps", "still_turn_radps", "block_radius_m", "join_radius_m", "tour_closure_every_s",
                      "tour_closure_m", "tour_closure_turn_rad", "tour_closure_pair_radius_m", "tour_closure_pair_m"),
            fractions=("inject_energy", "tour_inject_energy", "tour_closure_inliers", "tour_closure_margin",
                       "tour_closure_pair_inliers", "tour_closure_pair_pinned"),
            at_least_one=("join_window", "tour_closure_pair_tries", "declare_still_steps"))
        if not self.camera:
            raise TaskError("must name a camera", field="navigator.camera", value=self.camera)


@dataclass
class DeliveryReport:
    """What the navigator says about one delivery."""

    goal: str
    success: bool
    reason: str                       # "declared", "timeout", "no route", "unknown place", "episode ended"
    time_s: float
    replans: int
    link_failures: int


class RatSLAMNavigator:
    """The baseline agent. ``laser_angles``: bearings of the laser beams (rad, right to left)."""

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
        self._laser_angles = np.asarray(laser_angles, np.float64)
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
        if obs.get("laser") is not None:
            self.local.integrate(self.odom, obs["laser"], self.frame_dt)
        img = obs[self.config.camera]
        self.slam.on_image(img[..., 0] if img.ndim == 3 and img.shape[2] == 1 else img, self.time)
        self._track(v, w)

    def _track(self, v: float, w: float) -> None:
        """Tour: new experiences keep the scan taken where they were made. After it: carry the
        laser track by odometry and fix it against those scans."""
        if self.tracker is None or self._last_laser is None:
            return
        if self._touring:
            while self.tracker.n_refs < self.slam.n_experiences:
                self.tracker.add_reference(self.tracker.n_refs, self._last_laser)
            if self.config.tour_laser_closures and self.time >= self._next_closure:
                self._next_closure = self.time + self.config.tour_closure_every_s
                self._tour_closure()
            return
        if self.tracker.n_refs == 0:
            return
        self.tracker.integrate(v, w, self.frame_dt)
        self.tracker.update(self.time, self._last_laser, self.slam.experience_map.poses[: self.tracker.n_refs],
                            fallback=self.slam.robot_map_pose,
                            history=self._seen_around)

    def _seen_around(self, radius: float) -> np.ndarray:
        """The obstacles the local laser grid holds within ``radius`` of the robot, (M, 2) in
        the robot's frame (odometry carries them: what it saw behind it a minute ago)."""
        pts = self.local.obstacles()
        ox, oy, oth = self.odom
        d = pts - (ox, oy)
        d = d[np.hypot(d[:, 0], d[:, 1]) < radius]
        c, s = math.cos(oth), math.sin(oth)
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])

    def _tour_closure(self) -> None:
        """A second pass of the tour: where the laser matches the scans of experiences made long
        before, close the loop with the measured offset (the passes of a look-alike aisle,
        which views alone leave apart, are pulled together)."""
        em = self.slam.experience_map
        n = self.tracker.n_refs
        usable = em.experience_times[:n] < self.slam.time - self.config.tour_closure_age_s
        if not usable.any() or em.current < 0:
            return
        est = self.slam.robot_map_pose
        found = self.tracker.locate(self._last_laser, em.poses[:n], est, usable, runner_up_within=self.config.tour_closure_m)
        if found is None:
            return
        fix, frac, target = found
        margin = self.config.tour_closure_margin
        unique = margin <= 0 or frac - self.tracker.last_runner_up >= margin
        if not (unique and frac >= self.config.tour_closure_inliers
                and math.hypot(fix[0] - est[0], fix[1] - est[1]) <= self.config.tour_closure_m):
            return
        if self.config.tour_closure_pair_inliers > 0:
            paired = self._pair_closure(usable, fix)
            if paired is None:
                return
            target, fix = paired
        if abs(float(wrap_angle(fix[2] - est[2]))) > self.config.tour_closure_turn_rad:
            return
        em.close_loop(target, relative(em.poses[target], fix), self.slam.time)
        self.tour_laser_closures += 1

    def _pair_closure(self, usable: np.ndarray, fix: np.ndarray) -> tuple[int, np.ndarray] | None:
        """The old experience near ``fix`` whose own scan the live one matches best, and the
        pairwise fit; None when none explains ``tour_closure_pair_inliers`` of the scan, the
        fit leaves the translation unpinned (a corridor) or it strays from ``fix``. Where the
        map is bent, the local map holds two copies of a wall, and its fit can be a metre off
        as seen from every single experience: on the full tours of seeds 0-4, most closures
        over 0.5 m wrong matched their target's own scan with under 10% of the scan, and the
        wrong pairwise fits left pinned under 0.002 (correct ones: a median of 0.2)."""
        cfg = self.config
        poses = self.slam.experience_map.poses[: self.tracker.n_refs]
        d = np.hypot(poses[:, 0] - fix[0], poses[:, 1] - fix[1])
        cand = np.flatnonzero(usable & (d < cfg.tour_closure_pair_radius_m))
        if len(cand) == 0:
            return None
        cand = cand[np.argsort(d[cand])][: cfg.tour_closure_pair_tries]
        out, frac, pinned = self.tracker.match_each(self._last_laser, poses, cand, fix)
        j = int(np.argmax(frac))
        if frac[j] < cfg.tour_closure_pair_inliers or pinned[j] < cfg.tour_closure_pair_pinned \
                or math.hypot(out[j, 0] - fix[0], out[j, 1] - fix[1]) > cfg.tour_closure_pair_m:
            return None
        return int(cand[j]), out[j]

    def _first_view(self, obs: Mapping[str, np.ndarray]) -> None:
        if obs.get("laser") is not None:
            self._last_laser = np.asarray(obs["laser"], np.float64)
        img = obs[self.config.camera]
        self.slam.on_image(img[..., 0] if img.ndim == 3 and img.shape[2] == 1 else img, self.time)
        self._track(0.0, 0.0)

    @property
    def pose(self) -> np.ndarray:
        """The robot's pose in its own map frame: the laser track while it holds, else RatSLAM's."""
        if self.tracker is not None and self.tracker.valid:
            p = self.tracker.pose(self.slam.experience_map.poses[: self.tracker.n_refs])
            if p is not None:
                return p
        return self.slam.robot_map_pose

    def place_position(self, name: str) -> np.ndarray:
        """Where a taught place is now in the (relaxing) map: its experience composed with the offset."""
        exp, off = self.places[name]
        x, y, th = self.slam.experience_map.poses[exp]
        c, s = math.cos(th), math.sin(th)
        return np.array([x + c * off[0] - s * off[1], y + s * off[0] + c * off[1]])

    def teach(self, name: str) -> None:
        """The guide says the robot stands at ``name``: remember the active experience and the offset.
        A place named again (the tour comes back through its places and ends where it began)
        is a loop closure on the teacher's word, with ``retaught_closures``."""
        em = self.slam.experience_map
        if em.current < 0:
            return
        if name in self.places:
            # the first lesson stands; the robot is back at it, so the map continues from there
            if self.config.retaught_closures:
                exp, off = self.places[name]
                dth = wrap_angle(float(self.pose[2]) - float(em.poses[exp, 2]))
                if em.close_loop(exp, np.array([off[0], off[1], dth]), self.slam.time) == exp:
                    self.retaught += 1
            return
        self.places[name] = (int(em.current), em.rel[:2].copy())

    # -- the guided tour ---------------------------------------------------------------

    def run_tour(self, env, start: str | None = None, time_limit_s: float = 3600.0, seed: int | None = None,
                 on_step: Callable[[Mapping[str, Any]], None] | None = None) -> dict:
        """Drive the guided tour through ``env`` (the guide's command is the teacher's joystick).
        ``on_step`` is handed each step's ``info`` after the navigator has seen the step (a
        scorer's hook, e.g. to record the ground truth where each experience was made)."""
        opts: dict[str, Any] = {"tour": True, "time_limit_s": time_limit_s}
        if start is not None:
            opts["start"] = start
        obs, info = env.reset(seed=seed, options=opts)
        self._touring = True
        self._first_view(obs)
        if info.get("tour_place"):
            self.teach(info["tour_place"])
        if on_step is not None:
            on_step(scorer_info(env, info))
        steps = 0
        while True:
            obs, _, terminated, truncated, info = env.step(info["guide_action"])
            self.observe(obs)
            steps += 1
            if info.get("tour_place"):
                self.teach(info["tour_place"])
            if on_step is not None:
                on_step(scorer_info(env, info))
            if terminated or truncated:  # the guide declared the tour over, or its time ran out
                break
        completed = bool(info.get("tour_done"))  # the teacher's word, not the env's verdict
        self._taught_experiences = self.slam.n_experiences
        self._tour_end_time = float(self.slam.time)
        self._touring = False
        pc = self.slam.pose_cells
        if pc.config.inject_energy != self.config.inject_energy:
            from dataclasses import replace

            pc.config = replace(pc.config, inject_energy=self.config.inject_energy)
        em = self.slam.experience_map
        if self.config.freeze_tour_map:
            em.freeze()
        if self.tracker is not None and 0 <= em.current < self.tracker.n_refs:
            self.tracker.seed(em.current, em.rel)
        missing = [n for n in self.place_names if n not in self.places]
        return {"steps": steps, "taught": sorted(self.places), "missing": missing,
                "experiences": self.slam.n_experiences, "templates": self.slam.n_templates,
                "completed": completed}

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

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """One control step of the current delivery; the observation is that of the last step."""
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

    def _to_odom(self, p: np.ndarray) -> np.ndarray:
        """Map-frame point(s) (2,) or (k, 2) in the dead-reckoned frame, through the robot's pose in both."""
        mx, my, mth = self.pose
        ox, oy, oth = self.odom
        d = oth - mth
        c, s = math.cos(d), math.sin(d)
        q = np.asarray(p, float)
        dx, dy = q[..., 0] - mx, q[..., 1] - my
        return np.stack([ox + c * dx - s * dy, oy + s * dx + c * dy], axis=-1)

    def _plan(self, target: np.ndarray) -> None:
        """Plan on the temporal map to the goal's experience; the route's map poses become the path."""
        self._next_plan = self.time + self.config.replan_s
        exp, _ = self.places[self.goal]
        x, y, _ = self.pose
        route = self.slam.planner.route(exp, start=self._start_experience(), blocked=self._blocked_zones())
        if route is None:
            path = np.array([[x, y], target])
            self._route_exps = np.zeros(0, np.int64)
            self._route_s = math.nan
            self.reason = "no route"
        else:
            wp = route.waypoints
            # Join the route at its last experience near the robot among the first ones: a route
            # from a freshly made experience runs back along the robot's own trail to the last
            # place it recognised and then forward past the robot again; driving that loop would
            # make it turn back.
            # So the leading run of experiences made since the tour (that trail) is skipped, and
            # the route is joined at its last point near the robot within the window after it.
            taught = route.experiences < self._taught_experiences
            i0 = int(np.argmax(taught)) if self._taught_experiences and taught.any() and not taught[0] else 0
            head = wp[i0: i0 + self.config.join_window]
            d = np.hypot(head[:, 0] - x, head[:, 1] - y)
            near = np.flatnonzero(d < self.config.join_radius_m)
            if self.config.join_in_sight and near.size and self.tracker is not None and self.tracker.valid:
                # never join the route behind a wall (the corridor beside the room being left);
                # with nothing near in sight, start at the route's start (the experience in sight)
                near = near[self.tracker.in_sight((x, y), head[near])]
                if not near.size:
                    near = np.array([0])
            k = i0 + (int(near.max()) if near.size else int(np.argmin(d)))
            path = np.vstack([[x, y], wp[k:], target[None]])
            self._route_exps = route.experiences[k:]
            self._route_s = float(route.travel_time)
            if self.reason == "no route":
                self.reason = ""
        old = self.driver.remaining(x, y) if len(self.driver.path) else math.inf
        self.driver.set_path(path)
        new = self.driver.remaining(x, y)
        if new > old + 1.0:  # the route changed: progress is measured afresh
            self._best_remaining, self._best_time = new, self.time
        self.replans += 1

    def _blocked_zones(self) -> np.ndarray | None:
        """The zones stalls found shut and not yet expired, (k, 3) map x, y, radius, placed by
        their experiences' current map poses."""
        self._blocked = [z for z in self._blocked if z[3] > self.time]
        if not self._blocked:
            return None
        z = np.array(self._blocked)
        p = self.slam.experience_map.poses[z[:, 0].astype(np.int64)]
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        return np.column_stack([p[:, 0] + c * z[:, 1] - s * z[:, 2], p[:, 1] + s * z[:, 1] + c * z[:, 2], z[:, 4]])

    def _start_experience(self) -> int:
        """Where to plan from: the laser track's tour experience while it holds, else RatSLAM's
        active experience (its own localisation)."""
        if self.tracker is not None and self.tracker.valid and self.tracker.anchor >= 0:
            return self.tracker.anchor
        return self.slam.experience_map.current

    def _stalled(self) -> None:
        """No progress: the links just ahead on the route are reported as failed, the route points
        just ahead become blocked zones for ``block_s``, then replan."""
        em = self.slam.experience_map
        x, y, _ = self.pose
        exps = self._route_exps
        if len(exps) >= 2:
            p = em.poses[exps]
            d_route = np.hypot(p[:, 0] - x, p[:, 1] - y)
            ahead = np.flatnonzero(d_route < self.config.failure_reach_m)
            links = em.links()
            floor = 1.5 * em.config.link_min_confidence / max(em.config.link_failure_factor, 1e-9)
            if self.config.block_s > 0:
                # the way just ahead is shut (a closed door, a blocked passage): every link through
                # the route points 0.6-2.5 m ahead costs more for a while (the map has many
                # parallel links through a door), not only the few the route took
                keep = d_route[ahead] >= self.config.block_radius_m
                fresh = {int(exps[i]) for i in ahead[keep]}
                # one zone per experience, with the latest expiry (a zone counts once per link)
                self._blocked = [z for z in self._blocked if z[0] not in fresh] + \
                    [(e, 0.0, 0.0, self.time + self.config.block_s, self.config.block_radius_m) for e in sorted(fresh)]
            for i in ahead[:-1][: self.config.links_blamed]:
                a, b = int(exps[i]), int(exps[i + 1])
                sel = ((links["src"] == a) & (links["dst"] == b)) | ((links["src"] == b) & (links["dst"] == a))
                # lower the confidence; a tour link never so far that it is dropped (a closed door
                # opens again, and a link that is gone could never be planned over again), while a
                # link made since (a false view closure through a wall, say) goes as the paper's do
                if not sel.any():
                    continue
                kept = not self.config.drop_failed_links or (
                    self._tour_end_time is not None and float(links["time"][sel].min()) <= self._tour_end_time)
                if not kept or float(links["confidence"][sel].max()) > floor:
                    em.report_traversal(a, b, False)
                    self.link_failures += 1
        self._recover = self.config.recover_s
        self._stalls += 1
        if 0 < self.config.insist_after_stalls <= self._stalls:
            self._insist_until = self.time + self.config.insist_s
        self._history.clear()
        self._best_remaining, self._best_time = math.inf, self.time
        self._next_plan = self.time  # replan now

    def local_view(self) -> dict[str, np.ndarray] | None:
        """What the local planner works on now, all in the odometry frame (for inspecting a
        delivery step by step): the robot's pose, the laser evidence grid and its corner, the
        local path, the map route and the blocked zones carried into that frame. None before
        the grid has its first scan (or with no grid planner). ``route_experiences``: the
        experiences of the route's points after the first (the robot) and before the last (the goal)."""
        lp = self.local
        if lp is None or lp.origin is None:
            return None
        route = np.asarray(self.driver.path, float).reshape(-1, 2)
        zones = self._blocked_zones()
        zones = np.zeros((0, 3)) if zones is None else np.column_stack([self._to_odom(zones[:, :2]), zones[:, 2]])
        # copies: the pose and the grid change in place as the robot drives
        return {"pose": np.array(self.odom, float), "evidence": lp.ev.copy(), "origin": np.array(lp.origin, float),
                "resolution": float(lp.cfg.resolution), "occupied": float(lp.cfg.occupied),
                "local_path": np.asarray(lp.path, float).reshape(-1, 2),
                "route": self._to_odom(route) if len(route) else route,
                "route_experiences": np.asarray(self._route_exps, np.int64).copy(), "zones": zones}

    def diagnostics(self) -> dict[str, float]:
        """The navigator's state now, as numbers (a trace's columns): its map pose, the laser
        track, this delivery's stalls, link failures and replans, the blocked zones in force,
        whether it has declared arrival, the nearest laser range, and the route:
        its travel time and its point 3 m ahead (a route flipping between two ways shows as
        that point jumping back and forth)."""
        x, y, th = (float(v) for v in self.pose)
        tr = self.tracker
        laser = self._last_laser
        ahead = self.driver.carrot(x, y, 3.0) if len(self.driver.path) else (math.nan, math.nan)
        return {"map_x": x, "map_y": y, "map_th": th,
                "track_valid": float(tr is not None and tr.valid), "track_anchor": float(tr.anchor if tr else -1),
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

    def gave_up(self) -> bool:
        return self.reason in ("timeout", "unknown place")

    def end(self) -> DeliveryReport:
        """Close the current delivery and report it as the robot saw it: it declared arrival,
        or it gave up (timeout, unknown place), or the episode ended first. Nothing of the
        env's verdict reaches it; the scorer compares the report with ground truth."""
        reason = "declared" if self.declared else (self.reason or "episode ended")
        r = DeliveryReport(self.goal or "", bool(self.declared), reason, self.time - self.started, self.replans,
                           self.link_failures)
        self.reports.append(r)
        self.goal = None
        return r


def deliver(env, navigator: RatSLAMNavigator, goal: str, obs, *, continue_episode: bool = True,
            time_limit_s: float | None = None,
            on_step: Callable[[Mapping[str, Any]], None] | None = None) -> tuple[Any, dict, DeliveryReport]:
    """One delivery through the public env API: reset (continuing), drive until done or given up.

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


def scorer_info(env, info: Mapping[str, Any]) -> Mapping[str, Any]:
    """The whole ``info`` of the last step for the scorer: the wrapper's copy where the env
    hands the agent only its allowed keys (:class:`tasks.wrappers.AgentInfo`)."""
    truth = getattr(env, "truth", None)
    return truth if isinstance(truth, Mapping) and truth else info
