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
from ratslam.planning import Route, segments_through
from tasks.agents.scan_tracking import ScanTracker, ScanTrackerConfig, relative
from tasks.driving import DriverConfig, LocalMapConfig, LocalPlanner, PathDriver
from tasks.errors import TaskError


TRACK_JUMP_M = 1.0   # the laser track moving this far in one step jumped (a step drives 0.24 m at most)


@dataclass(frozen=True)
class NavigatorConfig:
    """The navigator's behaviour: RatSLAM preset, planning rate, arrival, failure handling."""

    preset: str = "indoor"            # ratslam preset: 24x18 SAD on the forward camera (relocalises best on revisits)
    camera: str = "forward"           # observation key of the camera fed to RatSLAM
    inject_energy: float = 0.05       # pose-cell view injection while delivering (the preset's; the laser track keeps the pose, and 0.2 closed false loops)
    tour_inject_energy: float = 0.05  # ... and on the tour (0.2 closed false loops in the cubicle aisle, bending the taught map)
    plan_on_tour_links: bool = False  # plan only over the links the tour made (measured 15/20 against 17/20 over all links, seeds 0-1)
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
    blame_off_route: bool = False     # a stall with no route experience within failure_reach_m blames the route's
                                      # stretch nearest the robot (off: nothing is blamed; the local planner had held a
                                      # robot 3 m off its route beside a shut door for 9 stalls, 110 s, seed 0 delivery 12)
    yield_to_movers: bool = False     # a stall while something near the robot moves (a person walking past, seen as
                                      # beams that reach past where it stood or stop short of where was free: movers.py)
                                      # blames nothing and blocks nothing; the stall clock starts again (off: a person
                                      # pacing the main corridor read as a shut way, its zones sent the robot round the
                                      # floor into lab_2 and the delivery timed out, seed 1 delivery 14 of a
                                      # nearest_cover run)
    mover_window_s: float = 10.0      # ... comparing every two scans of this long (odometry carries them; stall_s: a
                                      # robot spinning on the spot had the walker in view only 10 s before its stall)
    mover_reach_m: float = 3.0        # ... hits within this of the laser only
    mover_change_m: float = 0.4       # ... a hit counts when the other scan sees past it by this much
    mover_beams: int = 4              # ... and this many hits must count
    mover_heading_deg: float = 8.0    # ... whatever correction of the later scan's heading, in whole degrees up to
                                      # this either way, is tried (odometry's drift while turning; 0: none tried. Not
                                      # trying any, three stalls at a shut door with nobody within 7 m were excused,
                                      # seed 0 delivery 10 of a nearest_cover run: turning among cubicle desks, edges
                                      # looked moved)
    mover_yields: int = 2             # ... at most this many stalls in one delivery are so excused (a shut door with
                                      # people about still gets blamed)
    mover_hold_s: float = 0.0         # ... and after each, the robot stands still this long before it drives on, so
                                      # the person walks clear and the laser grid sees the way free again (0: off, it
                                      # drives on at once; a walker pacing the gap between lab_2's tables met the
                                      # robot six times in 230 s there, seed 1 delivery 29 of a nearest_cover run)
    drop_failed_links: bool = True    # ... down to removal for links made after the tour (tour links keep a floor:
                                      # doors reopen; off, a false closure through office_1's wall kept the robot
                                      # pushing at the wall for whole deliveries)
    block_radius_m: float = 0.6       # ... and the route points just ahead become blocked zones of this radius, which
    block_s: float = 180.0            # ... every link through them avoids (planner.blocked_cost_s) for this long
                                      # (a closed door: the map has many parallel links through it; 0: off)
    block_at: str = "route"           # "route": the route points 0.6-2.5 m ahead; "obstacle": one zone where the route
                                      # ahead meets an obstacle in the local laser grid (route points also block the
                                      # far side of a door, where a detour comes back in). Full run, seed 0, with freezing
                                      # and drop_failed_links: "route" 197/200, "obstacle" 192/200 (lost 141-147);
                                      # "crossings": a zone wherever a map link near the robot passes through an obstacle
                                      # the local laser grid holds now (every link through a shut door's leaf, none
                                      # beside it), the route points when none does. Full runs stopped at 142, 94, 139
                                      # and 118 deliveries at seeds 0-3: 2, 0, 0, 3 failures, against 2, 1, 0, 1 by then
                                      # with "route"; so off
    crossing_reach_m: float = 4.0     # "crossings": links passing this near the robot are checked ...
    crossing_radius_m: float = 0.3    # ... and each crossing becomes a zone of this radius (links along a corridor keep
                                      # clear of a door leaf's zones; through the doorway they cannot)
    start_radius_m: float = 0.0       # plan from the experience this near that is quickest to the goal, counting the
                                      # straight way to it, if that way is clear of the local laser grid (0: from the
                                      # laser track's anchor, which can lie behind a wall). 2.0 with join_clear_m 0.1
                                      # and "obstacle": quick seeds 0-3 10/10, but the seed-0 full run lost its place
                                      # at delivery 170 (168/180) and seed 1 at delivery 11; with "route", seed 0 lost
                                      # it at delivery 24 (31/50). So off
    join_window: int = 300            # route experiences searched for the point to join the route at
    keep_route: bool = False          # plan also from the route being driven where it passes the robot in sight
                                      # (_route_starts: the anchor can flip to a parallel pass whose links lead elsewhere;
                                      # with tour_order="nearest_cover" it turned seed 1's delivery 8 from a timeout to
                                      # 85 s. Off by default: not measured with the nearest-first tour's tree map)
    join_radius_m: float = 1.5        # ... within this of the robot's map pose
    route_margin_s: float = 0.0       # keep driving the route being driven unless a fresh plan is quicker by more than
                                      # this (its own links' cost now; 0: off, every plan may take another way: seed 0
                                      # delivery 98's route switched way 129 times in 290 s, and seed 0's delivery 53,
                                      # with slam_follows_track_m, 69 times)
    insist_after_stalls: int = 2      # from this many stalls in one delivery on (0: off), after each stall ...
    insist_weight: float = 12.0       # ... the local planner costs each metre it misses the route's carrot by this much
                                      # (LocalMapConfig.target_weight, 3: a robot in a room beside the corridor the route
                                      # runs along settles at the wall nearest the carrot rather than go round through
                                      # the door; seeds 0 and 1 sat so in lab_2 and office_1 for whole deliveries) ...
    insist_s: float = 30.0            # ... for this long
    stall_target_m: float = 0.0       # after a stall, aim the local planner this far along the route (0: off; 8 m measured 7/10 at seed 0, 5/10 at seed 1, so off)
    stall_target_s: float = 15.0      # ... for this long (a map route cutting a wall: the far point lies past it)
    driver: DriverConfig = field(default_factory=DriverConfig)
    local_planner: str = "grid"       # "grid": laser evidence grid + Dijkstra (LocalPlanner); "pursuit": PathDriver
    local_map: LocalMapConfig = field(default_factory=LocalMapConfig)
    scan_tracker: ScanTrackerConfig = field(default_factory=ScanTrackerConfig)  # laser fixes of the map pose
    join_in_sight: bool = True        # join the route only at points the laser map shows in sight: a robot the
                                      # local planner had turned along a wall (a person in the doorway) joined the
                                      # route in the corridor behind the wall, 1.3 m away, and drove into the corner
                                      # (off, with pairwise tour closures: the full runs failed from delivery 7 at
                                      # seed 0 and from delivery 1 at seed 1; on, both replays delivered)
    join_clear_m: float = 0.0         # join only at route points the straight way to keeps this clear of the local laser
                                      # grid's obstacles, where there are any (0: off; see start_radius_m: measured
                                      # with it). It targets a robot that joined a route point past a wall and pushed at
                                      # the wall while the door beside it was shut. 0.1 alone (route zones, before
                                      # join_in_sight): seed-0 full run 195/200 against 197/200 off, so off
    slam_follows_track_m: float = 0.0  # after the tour, while the laser track holds: when RatSLAM's own pose strays
                                      # this far from it (a look-alike view recognised elsewhere: the parallel cubicle
                                      # aisles), the loop closures just made are dropped and RatSLAM continues from the
                                      # track (RatSLAM.relocalise). 0: off; its map then grows a copy of the robot's
                                      # drive in the wrong aisle, and routes over it run through the desks (seed 0
                                      # delivery 98: a closure 7.5 m long in 0.2 s, on the route for 182 of 1,450 steps)
    slam_follow_hold_s: float = 30.0  # ... but not for this long after the track itself jumped (over 1 m in one step):
                                      # with no hold, a track that jumped 2.4 m the wrong way took RatSLAM with it, and
                                      # the relocalisation after the failed delivery, from RatSLAM's pose, went 23 m
                                      # wrong (seed 0 deliveries 73 and 74)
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
                      "still_speed_mps", "still_turn_radps", "block_radius_m", "crossing_reach_m", "crossing_radius_m",
                      "join_radius_m", "stall_target_s", "tour_closure_every_s", "tour_closure_m",
                      "tour_closure_turn_rad", "mover_window_s", "mover_reach_m", "mover_change_m",
                      "tour_closure_pair_radius_m", "tour_closure_pair_m"),
            fractions=("inject_energy", "tour_inject_energy", "tour_closure_inliers", "tour_closure_margin",
                       "tour_closure_pair_inliers", "tour_closure_pair_pinned"),
            at_least_one=("join_window", "tour_closure_pair_tries", "mover_beams", "declare_still_steps"),
            choices={"block_at": ("route", "obstacle", "crossings"), "local_planner": ("grid", "pursuit")})
        if not self.camera:
            raise TaskError("must name a camera", field="navigator.camera", value=self.camera)


@dataclass
class DeliveryReport:
    """What the navigator says about one delivery."""

    goal: str
    success: bool
    reason: str                       # "arrived", "timeout", "no route", "unknown place", "episode ended"
    time_s: float
    replans: int
    link_failures: int
    stalls_yielded: int = 0           # stalls excused because something near moved (yield_to_movers)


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
        self.local = LocalPlanner(laser_angles, self.config.local_map) if self.config.local_planner == "grid" else None
        self.odom = np.zeros(3)  # dead-reckoned pose (the local planner's frame)
        self.places: dict[str, tuple[int, np.ndarray]] = {}  # name -> (experience, offset x, y in its frame)
        self.time = 0.0
        self.reports: list[DeliveryReport] = []
        self.goal: str | None = None
        self._recover = 0.0
        self._hold_until = -math.inf     # an excused stall's hold (mover_hold_s) lasts until then
        self._far_until = -math.inf
        self._insist_until = -math.inf
        self._stalls = 0
        self._taught_experiences = 0
        self._tour_end_time: float | None = None
        self._history: list[tuple[float, float, float]] = []
        self._last_laser: np.ndarray | None = None
        self._scans: list[tuple[float, np.ndarray, np.ndarray]] = []  # (time, odometry pose, laser) every 0.5 s
        self.stalls_yielded = 0          # stalls excused because something near moved (all deliveries)
        self._yields = 0                 # ... in this delivery
        self._last_odometry = (0.0, 0.0)  # (v, omega) its encoders read over the last step
        self.declared = False            # it declared arrival in the current delivery
        self._still_steps = 0
        # laser tracking against the tour's experiences (each keeps the scan taken where it was made)
        self.tracker = ScanTracker(laser_angles, self.config.scan_tracker) if self.config.scan_tracker.enabled else None
        self._touring = False
        self._next_closure = 0.0
        self.tour_laser_closures = 0
        self.retaught = 0                # teacher's-word loop closures on the tour
        self.slam_relocalisations = 0    # RatSLAM put back on the laser track (slam_follows_track_m)
        self.closures_dropped = 0        # ... and the loop closures dropped then
        self.routes_kept = 0             # plans that kept the route being driven (route_margin_s)
        self._last_track: np.ndarray | None = None   # the track's map position at the last step
        self._track_jumped_at = -math.inf            # ... and when it last jumped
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
            if self.config.yield_to_movers and (not self._scans or self.time - self._scans[-1][0] >= 0.5 - 1e-9):
                self._scans.append((self.time, self.odom.copy(), self._last_laser.copy()))
                while self._scans and self._scans[0][0] < self.time - self.config.mover_window_s - 1e-9:
                    self._scans.pop(0)
        if self.local is not None and obs.get("laser") is not None:
            self.local.integrate(self.odom, obs["laser"], self.frame_dt)
        img = obs[self.config.camera]
        closures = len(self.slam.experience_map.loop_closures)
        self.slam.on_image(img[..., 0] if img.ndim == 3 and img.shape[2] == 1 else img, self.time)
        self._track(v, w)
        self._follow_track(closures)

    def _follow_track(self, closures_before: int) -> None:
        """With ``slam_follows_track_m``, after the tour: where RatSLAM's pose has strayed that far
        from the laser track, drop the loop closures made since ``closures_before`` (this
        step's: the false recognition) and relocalise RatSLAM at the track; not within
        ``slam_follow_hold_s`` of the track's own jump, when the track may be the one wrong."""
        limit = self.config.slam_follows_track_m
        tr = self.tracker
        if limit <= 0 or self._touring or self._tour_end_time is None or tr is None or not tr.valid or tr.anchor < 0:
            return
        em = self.slam.experience_map
        track = tr.pose(em.poses[: tr.n_refs])
        if track is None:
            return
        last, self._last_track = self._last_track, track[:2].copy()
        if last is not None and math.hypot(track[0] - last[0], track[1] - last[1]) > TRACK_JUMP_M:
            self._track_jumped_at = self.time
        if self.time - self._track_jumped_at < self.config.slam_follow_hold_s:
            return  # the track itself just jumped (a fix elsewhere, a relocalisation): it may be the one wrong
        own = self.slam.robot_map_pose
        if math.hypot(own[0] - track[0], own[1] - track[1]) <= limit:
            return
        for lc in em.loop_closures[closures_before:]:
            self.closures_dropped += em.drop_link(lc.source, lc.target)
        self.slam.relocalise(tr.anchor, tr.rel)
        self.slam_relocalisations += 1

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
                            history=self._seen_around if self.local is not None else None)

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
        self._far_until = -math.inf
        self._insist_until = -math.inf
        self._stalls = 0
        self._yields = 0
        self._hold_until = -math.inf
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
        if self.local is not None and self.local.stuck and to_goal < self.config.arrive_stuck_m:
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
        if self.time < self._hold_until:
            # an excused stall: stand still while the person walks clear (no stall is counted)
            self._history.clear()
            self._best_remaining, self._best_time = math.inf, self.time
            return self._action(0.0, 0.0)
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
        if self.local is not None and laser is not None:
            reach = self.local.cfg.target_m
            if self.config.stall_target_m > 0 and self.time < self._far_until:
                reach = self.config.stall_target_m
            weight = self.config.insist_weight if self.time < self._insist_until else None
            v, w = self.local.command(self.odom, laser, self._to_odom(self.driver.carrot(x, y, reach)), self.time,
                                      target_weight=weight)
        else:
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
        core = self._tour_end_time if (self.config.plan_on_tour_links and self._tour_end_time is not None) else None
        start = self._start_experience(x, y)
        blocked = self._blocked_zones()
        route = self.slam.planner.route(exp, start=start, made_until=core, blocked=blocked) \
            if core is not None and start < self._taught_experiences else None
        if route is None:
            route = self._route_from_near(exp, start, x, y, blocked)
            if route is not None:
                route = self._keep_driven(route, exp, x, y, blocked)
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
            if self.config.join_clear_m > 0 and near.size > 1 and self.local is not None:
                # never join behind what the laser grid holds (the wall between the robot and a
                # route point past a door): keep the points the straight way to is clear
                clear = near[self._clear_way((x, y), head[near])]
                if clear.size:
                    near = clear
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

    def _route_from_near(self, goal: int, start: int, x: float, y: float, blocked: np.ndarray | None):
        """The route from the experience within ``start_radius_m`` that is quickest to the goal,
        counting the straight way to it, among those that way is clear of the local laser
        grid's obstacles; from ``start`` (the laser track's anchor) when none is, or when off.
        The anchor can lie behind a wall (the corridor beside the room), and a route from
        there pushes the robot at that wall. With ``keep_route``, the current route's
        experiences near the robot and in sight are starts too (see :meth:`_route_starts`)."""
        planner = self.slam.planner
        if self.config.start_radius_m <= 0 or self.local is None:
            starts, costs = self._route_starts(start, x, y)
            if len(starts) == 1:
                return planner.route(goal, start=start, blocked=blocked)
            return planner.route_from_best(goal, starts, costs, blocked=blocked)
        p = self.slam.experience_map.poses
        d = np.hypot(p[:, 0] - x, p[:, 1] - y)
        near = np.flatnonzero(d < self.config.start_radius_m)
        near = near[self._clear_way((x, y), p[near, :2])] if near.size else near
        if not near.size:
            return planner.route(goal, start=start, blocked=blocked)
        return planner.route_from_best(goal, near, d[near] / self.local.cfg.speed, blocked=blocked)

    def _route_starts(self, start: int, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """Starts to plan from and what reaching each costs (s): ``start``, and with ``keep_route``
        and a laser track that holds, the current route's experiences within ``join_radius_m``
        of the robot and in sight, at their straight-line distance over the driving speed.

        The anchor is the nearest experience in sight, and where two passes of the tour run
        side by side it can flip to the other pass, whose links lead elsewhere: in a corridor
        with a second way round, the plan from there turned the robot back halfway to a door
        and sent it round the floor (a timeout). The route being driven is still drivable
        from where the robot stands, so it stays a choice; a stall's blocked zones and failed
        links make it cost more when it is shut."""
        one = (np.array([start], np.int64), np.zeros(1))
        if not self.config.keep_route:
            return one
        near, d = self._driven_near(x, y)
        if not near.size:
            return one
        exps = self._route_exps
        return np.r_[start, exps[near]].astype(np.int64), np.r_[0.0, d[near] / self._speed()]

    def _speed(self) -> float:
        return max(self.local.cfg.speed if self.local is not None else self.config.driver.speed, 1e-6)

    def _driven_near(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """The indices of the route being driven (its first ``join_window`` experiences) within
        ``join_radius_m`` of the robot and in sight of the laser track, and every one's
        distance; none when the track does not hold."""
        exps = self._route_exps[: self.config.join_window]
        if not len(exps) or self.tracker is None or not self.tracker.valid:
            return np.zeros(0, np.int64), np.zeros(0)
        p = self.slam.experience_map.poses[exps]
        d = np.hypot(p[:, 0] - x, p[:, 1] - y)
        near = np.flatnonzero(d < self.config.join_radius_m)
        if near.size:
            near = near[self.tracker.in_sight((x, y), p[near, :2])]
        return near, d

    def _keep_driven(self, fresh: Route, goal: int, x: float, y: float, blocked: np.ndarray | None) -> Route:
        """With ``route_margin_s``: the route being driven, from its farthest point near the robot
        and in sight, unless the fresh plan is quicker by more than that margin (the driven one's
        cost over its own links now, blocked zones and dropped links counted). Near-equal ways
        (two passes of an aisle, a map relaxing) otherwise trade places plan after plan and the
        robot turns between them."""
        exps = self._route_exps
        if self.config.route_margin_s <= 0 or len(exps) < 2 or int(exps[-1]) != int(goal):
            return fresh
        near, d = self._driven_near(x, y)
        if not near.size:
            return fresh
        j = int(near.max())
        planner = self.slam.planner
        kept = d[j] / self._speed() + planner.path_cost(exps[j:], blocked=blocked)
        w0 = fresh.waypoints[0]
        if kept > fresh.travel_time + math.hypot(w0[0] - x, w0[1] - y) / self._speed() + self.config.route_margin_s:
            return fresh
        poses = self.slam.experience_map.poses[exps[j:]]
        self.routes_kept += 1
        return Route(experiences=exps[j:].copy(), waypoints=poses[:, :2].copy(), headings=poses[:, 2].copy(),
                     travel_time=float(kept))

    def _clear_way(self, start, points: np.ndarray, step: float = 0.1, skip: float = 0.3) -> np.ndarray:
        """For each map-frame point: is the straight way from ``start`` to it (past the first
        ``skip`` m, where the robot itself stands) at least ``join_clear_m`` from every
        obstacle the local laser grid holds? (The one threshold of both the join and the
        choice of start; at 0 every way counts as clear.)"""
        p0 = np.asarray(start, float)[:2]
        d = points - p0
        length = np.hypot(d[:, 0], d[:, 1])
        s = np.arange(skip, max(float(length.max()), skip) + step, step)
        frac = np.clip(s[None, :] / np.maximum(length[:, None], 1e-9), 0.0, 1.0)   # (K, S)
        samples = p0 + frac[..., None] * d[:, None, :]
        clear = self.local.clearance(self._to_odom(samples.reshape(-1, 2))).reshape(frac.shape)
        return np.all((clear >= self.config.join_clear_m) | (s[None, :] > length[:, None]), axis=1)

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

    def _block_the_obstacle(self, exps: np.ndarray) -> None:
        """Where the route just ahead runs into an obstacle the local laser grid holds (a closed
        door), a blocked zone, kept in the frame of the route experience nearest it (the map
        relaxes), and replacing the zones it overlaps."""
        if self.local is None or not len(exps):
            return
        x, y, _ = self.pose
        pts = self.driver.ahead(x, y, 0.3, self.config.failure_reach_m)
        if not len(pts):
            return
        clear = self.local.clearance(self._to_odom(pts))
        hit = np.flatnonzero(clear < self.local.cfg.robot_radius)
        if not hit.size:
            return
        cx, cy = pts[hit[0]]
        p = self.slam.experience_map.poses[exps]
        k = int(np.argmin(np.hypot(p[:, 0] - cx, p[:, 1] - cy)))
        ox, oy, _ = relative(p[k], np.array([cx, cy, p[k, 2]]))
        zones = self._blocked_zones()
        if zones is not None:
            apart = np.hypot(zones[:, 0] - cx, zones[:, 1] - cy) >= self.config.block_radius_m
            self._blocked = [z for z, keep in zip(self._blocked, apart) if keep]
        self._blocked.append((int(exps[k]), float(ox), float(oy), self.time + self.config.block_s,
                              self.config.block_radius_m))

    def _block_crossings(self) -> bool:
        """A zone (``crossing_radius_m``) wherever a map link passing within ``crossing_reach_m``
        of the robot runs into an obstacle the local laser grid holds now from free space (a
        shut door's leaf, a wall a false link cuts through; the links of a pass through a
        doorway mostly end in the doorway itself, on the leaf; a link with both ends inside an
        obstacle is a misplaced pass, not evidence). Each zone is kept in the frame of its
        link's nearer end, and replaces the zones it overlaps; none is placed over the goal.
        False when no link runs into an obstacle."""
        if self.local is None:
            return False
        em = self.slam.experience_map
        links = em.links()
        if not len(links["src"]):
            return False
        x, y, _ = self.pose
        poses = em.poses
        a, b = poses[links["src"], :2], poses[links["dst"], :2]
        ab = b - a
        length = np.hypot(ab[:, 0], ab[:, 1])
        near = np.flatnonzero(segments_through(a, b, np.array([[x, y, self.config.crossing_reach_m]])) > 0)
        near = near[length[near] > 1e-6]
        if not near.size:
            return False
        step = 0.5 * self.local.cfg.resolution
        s = np.arange(0.0, float(length[near].max()) + step, step)
        on = s[None, :] <= length[near, None]                                    # (K, S) samples on each link
        f = np.clip(s[None, :] / length[near, None], 0.0, 1.0)
        pts = a[near, None, :] + f[..., None] * ab[near, None, :]
        # one clearance query (one distance transform of the grid) for the samples and the ends
        clear = self.local.clearance(self._to_odom(np.vstack([pts.reshape(-1, 2), a[near], b[near]])))
        inside = (clear[: f.size].reshape(f.shape) < step) & on
        ends = clear[f.size:].reshape(2, -1)
        cross = np.flatnonzero(inside.any(axis=1) & (ends >= step).any(axis=0))
        if not cross.size:
            return False
        first = np.argmax(inside[cross], axis=1)
        hits = pts[cross, first]
        target = self.place_position(self.goal) if self.goal in self.places else None
        r = self.config.crossing_radius_m
        added: list[tuple[int, float, float, float, float]] = []
        at: list[tuple[float, float]] = []
        for (hx, hy), j in zip(hits, near[cross]):
            if any(math.hypot(hx - q[0], hy - q[1]) < 0.5 * r for q in at):
                continue
            if target is not None and math.hypot(hx - target[0], hy - target[1]) < r:
                continue  # a zone over the goal would make every route pay, and steer none
            end = int(links["src"][j]) if math.hypot(hx - a[j, 0], hy - a[j, 1]) <= math.hypot(hx - b[j, 0], hy - b[j, 1]) \
                else int(links["dst"][j])
            ox, oy, _ = relative(poses[end], np.array([hx, hy, poses[end, 2]]))
            added.append((end, float(ox), float(oy), self.time + self.config.block_s, r))
            at.append((float(hx), float(hy)))
        if not added:
            return False
        zones = self._blocked_zones()
        if zones is not None:
            # the fresh zones replace the older ones they overlap (one expiry per place)
            q = np.array(at)
            apart = (np.hypot(zones[:, None, 0] - q[None, :, 0], zones[:, None, 1] - q[None, :, 1])
                     >= zones[:, None, 2] + r).all(axis=1)
            self._blocked = [z for z, keep in zip(self._blocked, apart) if keep]
        self._blocked += added
        return True

    def _start_experience(self, x: float, y: float) -> int:
        """Where to plan from: the laser track's tour experience while it holds, else RatSLAM's
        active experience (its own localisation)."""
        if self.tracker is not None and self.tracker.valid and self.tracker.anchor >= 0:
            return self.tracker.anchor
        return self.slam.experience_map.current

    def _stalled(self) -> None:
        """No progress: the links just ahead on the route are reported as failed, then replan
        (with ``yield_to_movers``, unless something near the robot is moving)."""
        if self.config.yield_to_movers and self._yields < self.config.mover_yields and self._mover_near():
            self._yields += 1
            self.stalls_yielded += 1
            self._hold_until = self.time + self.config.mover_hold_s
            self._history.clear()
            self._best_remaining, self._best_time = math.inf, self.time
            self._next_plan = self.time
            return
        em = self.slam.experience_map
        x, y, _ = self.pose
        exps = self._route_exps
        if len(exps) >= 2:
            p = em.poses[exps]
            d_route = np.hypot(p[:, 0] - x, p[:, 1] - y)
            ahead = np.flatnonzero(d_route < self.config.failure_reach_m)
            if not ahead.size and self.config.blame_off_route:
                # the local planner has taken the robot off the route (round a shut door, say):
                # the route's stretch nearest the robot, where it was trying to get, takes the blame
                k0 = int(np.argmin(d_route))
                ahead = k0 + np.flatnonzero(np.hypot(p[k0:, 0] - p[k0, 0], p[k0:, 1] - p[k0, 1])
                                            < self.config.failure_reach_m)
            links = em.links()
            floor = 1.5 * em.config.link_min_confidence / max(em.config.link_failure_factor, 1e-9)
            if self.config.block_s > 0 and self.config.block_at == "obstacle":
                # the way just ahead is shut (a closed door, a blocked passage): every link through
                # it costs more for a while, not only the few the route took
                self._block_the_obstacle(exps[ahead] if ahead.size else exps[:1])
            elif self.config.block_s > 0 and not (self.config.block_at == "crossings" and self._block_crossings()):
                d = np.hypot(p[ahead, 0] - x, p[ahead, 1] - y)
                keep = d >= self.config.block_radius_m
                if self.config.block_at == "crossings" and self.goal in self.places:
                    # a zone over the goal would make every route pay, and steer none
                    g = self.place_position(self.goal)
                    keep &= np.hypot(p[ahead, 0] - g[0], p[ahead, 1] - g[1]) >= self.config.block_radius_m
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
        self._far_until = self.time + self.config.stall_target_s
        self._stalls += 1
        if 0 < self.config.insist_after_stalls <= self._stalls:
            self._insist_until = self.time + self.config.insist_s
        self._history.clear()
        self._best_remaining, self._best_time = math.inf, self.time
        self._next_plan = self.time  # replan now

    def _mover_near(self) -> bool:
        """Whether any two scans of the last ``mover_window_s`` (the present one included)
        differ near the robot by at least ``mover_beams`` hits, whatever correction of up to
        ``mover_heading_deg`` the later one's heading gets (movers.any_pair_moved). Every pair,
        not only against the present scan: a robot turning on the spot has the walker that
        held it up in view in some scans only."""
        if self._last_laser is None or not self._scans:
            return False
        from tasks.agents.movers import any_pair_moved

        c, lm = self.config, self.config.local_map
        scans = [(pose, laser) for t, pose, laser in self._scans if t < self.time - 0.25] + \
            [(self.odom.copy(), self._last_laser)]
        steps = np.arange(1.0, math.floor(c.mover_heading_deg) + 1.0)
        headings = np.deg2rad(np.r_[0.0, np.ravel(np.column_stack([steps, -steps]))])
        return any_pair_moved(scans, self._laser_angles, forward_m=lm.laser_forward_m, max_range=lm.max_range,
                              reach_m=c.mover_reach_m, change_m=c.mover_change_m, beams=c.mover_beams,
                              headings=headings)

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
        track, this delivery's stalls, excused stalls, link failures and replans, the blocked
        zones in force, whether it holds for a mover, the nearest laser range, and the route:
        its travel time and its point 3 m ahead (a route flipping between two ways shows as
        that point jumping back and forth)."""
        x, y, th = (float(v) for v in self.pose)
        tr = self.tracker
        laser = self._last_laser
        ahead = self.driver.carrot(x, y, 3.0) if len(self.driver.path) else (math.nan, math.nan)
        return {"map_x": x, "map_y": y, "map_th": th,
                "track_valid": float(tr is not None and tr.valid), "track_anchor": float(tr.anchor if tr else -1),
                "stalls": float(self._stalls), "yields": float(self._yields),
                "link_failures": float(getattr(self, "link_failures", 0)), "replans": float(getattr(self, "replans", 0)),
                "blocked_zones": float(sum(1 for z in self._blocked if z[3] > self.time)),
                "holding": float(self.time < self._hold_until),
                "laser_min": float(np.nanmin(laser)) if laser is not None and len(laser) else math.nan,
                "route_s": float(getattr(self, "_route_s", math.nan)),
                "slam_x": float(self.slam.robot_map_pose[0]), "slam_y": float(self.slam.robot_map_pose[1]),
                "slam_relocalisations": float(self.slam_relocalisations), "routes_kept": float(self.routes_kept),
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
                           self.link_failures, self._yields)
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
