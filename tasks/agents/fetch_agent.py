"""A baseline fetch agent for ``ratsim/Fetch-v0`` that uses only the public env API.

It sees what the observation gives (PTZ image and state, odometry, laser, the instruction)
and, in ``info``, only the guide's words (:data:`tasks.fetch.AGENT_INFO_KEYS`); it never
reads ``reward``, ``terminated`` or any verdict to choose what to do.

* **Tour** (the first episode): it follows the guide's commands, integrates its odometry
  into a pose estimate, builds the object searcher's navigation graph
  (:class:`tasks.agents.object_searcher.ObjectSearcher`) from the estimate and the laser,
  names rooms as the guide names them, and keeps a laser scan every ``reference_every_m``
  as its map for relocalising (:class:`tasks.agents.scan_tracking.ScanTracker`).
* **Fetch** ("the rice from room_2"): where its object map has the object in that room, it
  drives to the node it saw it from, looks again with the head as it was, and declares if
  SIFT verifies it; else (moved, removed, never seen) it searches the room's search nodes,
  outward from where the guide named the room (``search_ring_m``) and nearest first within
  that, with the searcher's per-view search (RFCH, zoom cover, SIFT 1/20), until
  it recognises the object. Then it aims the head back at the frame it was recognised in,
  verifies again, and declares its position in the robot's frame: the bearing of the match
  centre and the range from the SIFT matches' scale against the taught close-up (the
  close-up's ``sift_reference_range_m``). A room searched through without a recognition
  is declared "absent".

Driving: between graph nodes along a path the delivery navigator's local planner
(:class:`tasks.driving.LocalPlanner`) plans on the laser's rolling grid, so a doorway is
passed where the laser shows it whatever the estimate's error (``local_planner=False``: turn
then straight, stopping when the laser sees something within ``stop_m`` ahead); after every
leg the estimate is registered to the tour's scans (ICP) and corrected when the fit is good
and near, or, farther, when a second fit from another viewpoint agrees with it.
Processing time (RFCH, SIFT passes) is spent standing still, so the env's clock counts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ratslam.navgraph import NavGraphConfig
from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig, best_verification
from tasks.agents.match_range import verified_scale
from tasks.agents.planned_drive import PlannedDriveConfig, drive_planned
from tasks.agents.scan_tracking import compose, scan_points
from tasks.agents.tour_scans import TourScans, TourScansConfig
from tasks.agents.wall_heading import WallHeading
from tasks.errors import TaskError, check_config_fields
from tasks.object_search import MotionResult, Odometry


@dataclass(frozen=True)
class FetchAgentConfig:
    """How the fetch agent drives, relocalises, looks again and declares."""

    frame_dt: float = 0.1            # the env's control step (s): its clock, as the agent counts it
    cruise_mps: float = 0.4          # straight driving speed
    turn_radps: float = 0.8          # turning in place
    gain: float = 2.0                # proportional gain of the closed-loop motions (1/s)
    heading_gain: float = 1.5        # heading hold while driving straight (1/s)
    stop_m: float = 0.35             # a forward drive stops when the laser sees something this near ahead ...
    stop_cone_deg: float = 25.0      # ... within this half-angle
    laser_fov_deg: float = 180.0
    laser_forward_m: float = 0.16
    laser_max_m: float = 8.0
    camera_forward_m: float = 0.1    # the PTZ mount ahead of the axle
    reference_every_m: float = 0.5   # the tour keeps a scan this often for relocalising
    relocalise: bool = True
    relocalise_every_s: float = 2.0  # while standing still (waits), at most this often
    fix_inliers: float = 0.6         # a fix needs this fraction of the scan explained ...
    fix_jump_m: float = 1.0          # ... and to lie this near the estimate ...
    fix_turn_rad: float = 0.3        # ... and turn it at most this much
    confirm_jumps: bool = False      # a farther fix is taken when a second from another viewpoint agrees with it ...
    jump_inliers: float = 0.8        # ... both explaining this much of the scan ...
    jump_margin: float = 0.1         # ... with no fit elsewhere (over 0.75 m away) within this of it ...
    confirm_moved_m: float = 0.5     # ... the robot having moved this far ...
    confirm_turned_rad: float = 1.57  # ... or turned this far between them
    track_every_s: float = 0.5       # during the tour, register the live scan to the scans kept so far this often ...
    track_jump_m: float = 0.3        # ... and take a fix this near the estimate ...
    track_turn_rad: float = 0.1      # ... turning it at most this much (laser odometry: the wheels' heading drifts
                                     # 3 degrees a minute and more on turns; untracked, seed 0's tour on office_small
                                     # ended 50 degrees off and put the corridor into room_2)
    fallback_range_m: float = 2.0    # range along the ray when the matches give no scale and the laser none
    table_depth_m: float = 0.3       # the laser sees the furniture's front: the object stands about this behind it ...
    max_behind_front_m: float = 0.9  # ... and a range from the matches' spread (no homography) at most this far
    approach_beyond_m: float = 3.0   # a sighting estimated farther than this is approached: the robot drives to the
                                     # room's search node farthest along the line of sight (within approach_offset_m
                                     # of it, at least approach_gain_m along it and approach_min_m short of the object)
                                     # and looks again from there; ranges from far views are poor (seed 1 of the quick
                                     # run: 1.7 m short from 8 m, a nearer desk's laser front clipping the match
                                     # scale's range). With the local planner, toward the sighting itself when that
                                     # node would still leave it farther than this (quick seed 2: the rice declared
                                     # 0.85 m off from 4.7 m). 0: off
    approach_min_m: float = 1.2
    approach_gain_m: float = 1.0
    approach_offset_m: float = 0.8
    approach_stand_m: float = 1.5    # with the local planner and no node on the line of sight: drive toward the
                                     # sighting to this short of it (quick seed 0: the rice seen from 8.4 m, no node
                                     # on the ray, declared from there 1.2 m off)
    look_where_declared: bool = True  # an object asked for again in the same room: first go back to where the agent
                                     # stood when it last declared it (its own estimate), aim the head at the declared
                                     # point, zoomed for the distance, and verify (then a search of the view round it),
                                     # before the head readings of the last sighting and the room's search (office-fetch
                                     # seed 0: the cup, found once after 17 min, timed out on each of its next four
                                     # instructions; the same head readings from a pose a few degrees off missed it)
    max_steps_per_motion: int = 600
    local_planner: bool = True       # drives between nodes follow a path planned on the laser's rolling grid
                                     # (tasks.driving.LocalPlanner, the delivery navigator's), not turn-then-straight:
                                     # a door node the estimate puts 1 m off is passed through the opening the laser
                                     # sees (quick seed 0: the book's whole 20 min spent at the wall beside room_2's
                                     # door, every straight leg stopped by it). On by default with tour_closures and
                                     # track_fetch since the graph's rooms came right (heading-free doors): quick seeds
                                     # 0-3 7 / 8 with the three on, 5 / 8 off (alone, before that, the planner took an
                                     # estimate metres off its map to the wrong place); see docs/object-search.md
    arrive_m: float = 0.15           # a planned drive ends this near its target (by odometry) ...
    stall_s: float = 12.0            # ... or when it has not come stall_m nearer in this long (counted as blocked)
    stall_m: float = 0.2
    search_ring_m: float = 3.0       # > 0: the room's nodes are searched outward from where the guide named the room, in
                                     # rings this wide of distance along the graph from the nearest node it was named at
                                     # (nearest the robot first within a ring); 0: nearest the robot first. A door missed
                                     # on the tour joins the room to the corridor in one part of the graph (every quick
                                     # seed's graph counted 35-36 corridor nodes in room_2), and nearest-first from the
                                     # charger searched the corridor first. Quick setting, seeds 0-3: 5 / 8 right against
                                     # 3 / 8 nearest-first (docs/object-search.md)
    search_again_m: float = 0.0      # > 0: a node's search is skipped when the drive there ended this near a spot this
                                     # instruction has searched from already (0.5 on quick seed 0: the book declared
                                     # absent, wrongly, after 4 min instead of timing out; off)
    tour_closures: bool = True       # on the tour, where the live scan fits scans kept long before (a place driven
                                     # again), close the loop: the kept scans' poses are solved as a pose graph
                                     # (ratslam.pose_graph) over their odometry and these closures, and the estimate and
                                     # the graph's nodes move with them (laser odometry alone left office_small's tour
                                     # 3.6 m open at its start on seed 0). Its gates are the delivery navigator's:
    tour_closure_every_s: float = 1.0   # ... tried this often
    tour_closure_age_s: float = 60.0    # ... against scans at least this old
    tour_closure_inliers: float = 0.85  # ... explaining this fraction of the scan
    tour_closure_margin: float = 0.02   # ... this much more than the best fit elsewhere
    tour_closure_m: float = 2.0         # ... within this of the estimate
    tour_closure_turn_rad: float = 0.5  # ... turning it at most this much; the scan closed to is one in sight of the fix
    track_fetch: bool = True         # after the tour the estimate follows a laser track against the tour's scans, fixed
                                     # every step it is due (the delivery navigator's ScanTracker.update: small fixes all
                                     # the time, a jump only when a later search from another viewpoint finds the same
                                     # place) instead of a fix after each leg, which left the estimate 1-5 m off the tour
                                     # map on the quick seeds (docs/object-search.md)
    wall_heading: bool = False       # on the tour, the heading held to the building's walls (tasks.agents.wall_heading,
                                     # with the searcher's walls settings; ours): the fetch test tour's heading ended 0.3
                                     # degrees off the true turn, 3.9 on laser odometry alone, and quick seeds 0-3 gave
                                     # 8 / 8 with it and centre_before_declaring; but the full office-fetch seed 0 with both
                                     # gave 4 of its first 9 (the cup in cubicles_2 never found in 20 min, five times; 9 of 9
                                     # at d7fa80d without them): office_large's first turn slipped 8 degrees, beyond the
                                     # walls' max_correction_deg, after two reference scans, and the corrections the walls
                                     # still made pulled parts of the map off its one rotation (docs/object-search.md)
    centre_before_declaring: bool = True  # before declaring "here", the head centred on the verified matches, the zoom
                                     # halved (FetchAgent._centre_on): the env judges the object's centre in the frame (quick
                                     # seed 1's book, declared 0.07 m off from a close view of its corner: not in view)
    searcher: SearcherConfig = field(default_factory=SearcherConfig)
    graph: NavGraphConfig = field(default_factory=NavGraphConfig)

    def __post_init__(self) -> None:
        check_config_fields(self, "fetch_agent", positive=("frame_dt", "cruise_mps", "turn_radps", "gain",
                                                           "reference_every_m", "fallback_range_m", "laser_max_m",
                                                           "approach_min_m", "approach_gain_m", "approach_offset_m",
                                                           "approach_stand_m", "arrive_m", "stall_s", "stall_m",
                                                           "tour_closure_every_s", "tour_closure_m", "tour_closure_turn_rad"),
                            fractions=("tour_closure_inliers", "tour_closure_margin"),
                            at_least_one=("max_steps_per_motion",))


class EpisodeOver(Exception):
    """The env ended the episode (its time limit) while the agent was acting."""


@dataclass
class FetchLog:
    """What the agent did in its episodes."""

    declarations: list = field(default_factory=list)   # (object, room, "here" | "absent", (x, y) robot frame, how)
    relocalisations: int = 0
    jumps: int = 0                                     # of those, far fixes taken when a second view confirmed them
    tour_fixes: int = 0                                # laser-odometry corrections taken on the tour
    fixes_rejected: dict = field(default_factory=lambda: {"no_fit": 0, "inliers": 0, "jump": 0, "turn": 0})
    blocked: int = 0
    steps: int = 0
    approaches: list = field(default_factory=list)     # (object, range seen from, range looked again from, verified)
    searches_skipped: int = 0                          # nodes not searched: the drive ended where a search had been


class EnvWorld:
    """The object searcher's world (turn, forward, laser, PTZ, wait, grab, charge) over the
    Fetch env's public API: every call steps the env; time is the agent's count of steps."""

    def __init__(self, env, obs, agent: "FetchAgent") -> None:
        from sim.sensors import laser_angles

        self.env = env
        self.obs = obs
        self.agent = agent
        c = agent.config
        self.laser_angles = laser_angles(int(obs["laser"].shape[0]), c.laser_fov_deg)
        self.laser_forward_m = c.laser_forward_m
        space = env.action_space["ptz"]
        self._ptz_low, self._ptz_high = np.asarray(space.low, float), np.asarray(space.high, float)
        self.target = np.asarray(obs["ptz_state"][:3], float).copy()
        self._sent = self.target.copy()
        self.frames = agent.frames  # frame id -> (head reading, pose estimate) when grabbed, over all episodes
        self.ended = False
        self.info: dict = {}
        # with the local planner: dead reckoning in this world's own frame, and the laser's rolling grid in it (for drive)
        self.odom = np.zeros(3)
        self.local = None
        if c.local_planner:
            from tasks.driving import LocalMapConfig, LocalPlanner

            self.local = LocalPlanner(self.laser_angles, LocalMapConfig(laser_forward_m=c.laser_forward_m,
                                                                        max_range=c.laser_max_m))
            self.local.integrate(self.odom, self.laser(), 0.0)

    @property
    def clock(self) -> float:
        """The agent's count of time (s) over all its episodes."""
        return self.agent.clock

    def step(self, v: float = 0.0, w: float = 0.0, declare: int = 0, position=(0.0, 0.0)):
        if self.ended:
            raise EpisodeOver()
        self._sent = self.target.copy()
        act = {"motion": np.array([v, w], np.float32), "ptz": self.target.astype(np.float32), "declare": int(declare),
               "position": np.asarray(position, np.float32)}
        obs, _, terminated, truncated, info = self.env.step(act)
        self.obs, self.info = obs, info
        dt = self.agent.config.frame_dt
        if self.local is not None:  # only the planner's drives use the dead-reckoned frame
            from tasks.agents.scan_tracking import advance

            advance(self.odom, *(float(x) for x in obs["odometry"]), dt)
            self.local.integrate(self.odom, np.asarray(obs["laser"], float), dt)
        self.agent.clock += dt
        self.agent.track_step(obs, dt)
        self.agent.log.steps += 1
        if self.agent.on_step is not None:
            self.agent.on_step()  # a harness's hook, as on_grab
        # the episode is over (declared, or the env's time limit): stop acting, decide nothing from it
        self.ended = bool(terminated or truncated)
        return obs

    def _slice(self, out: MotionResult) -> None:
        dt = self.agent.config.frame_dt
        v, w = (float(x) for x in self.obs["odometry"])
        out.odometry.append(Odometry(v * dt, w * dt))
        out.scans.append(np.asarray(self.obs["laser"], float))

    def _settle_base(self, out: MotionResult) -> None:
        for _ in range(20):
            self.step(0.0, 0.0)
            self._slice(out)
            v, w = self.obs["odometry"]
            if abs(v) < 0.01 and abs(w) < 0.02:
                break

    def turn(self, angle_rad: float) -> MotionResult:
        c = self.agent.config
        out = MotionResult()
        left = float(angle_rad)
        for _ in range(c.max_steps_per_motion):
            if abs(left) < 0.01:
                break
            w = float(np.clip(c.gain * left, -c.turn_radps, c.turn_radps))
            w = math.copysign(max(abs(w), 0.1), w)
            self.step(0.0, w)
            self._slice(out)
            left -= out.odometry[-1].turn_rad
        self._settle_base(out)
        return out

    def _ahead_m(self) -> float:
        c = self.agent.config
        r = np.asarray(self.obs["laser"], float)
        cone = np.abs(self.laser_angles) <= math.radians(c.stop_cone_deg)
        return float(r[cone].min()) if cone.any() else math.inf

    def forward(self, distance_m: float) -> MotionResult:
        c = self.agent.config
        out = MotionResult()
        left, heading = float(distance_m), 0.0
        for _ in range(c.max_steps_per_motion):
            if left < 0.02:
                break
            if self._ahead_m() < c.stop_m:
                out.blocked = True
                break
            v = float(np.clip(c.gain * left, 0.08, c.cruise_mps))
            self.step(v, float(np.clip(-c.heading_gain * heading, -0.5, 0.5)))
            self._slice(out)
            left -= out.odometry[-1].forward_m
            heading += out.odometry[-1].turn_rad
        self._settle_base(out)
        return out

    def drive(self, dx: float, dy: float) -> MotionResult:
        """Drive to the point (``dx``, ``dy``) of the robot's frame now (x ahead, y left) along
        the local planner's path round what the laser sees (a doorway is found where the laser
        shows it, not where the estimate puts it); ends within ``arrive_m`` of it by odometry,
        or blocked when it has not come ``stall_m`` nearer for ``stall_s``
        (:func:`tasks.agents.planned_drive.drive_planned`)."""
        c = self.agent.config
        out = MotionResult()

        def step(v: float, w: float) -> float:
            self.step(v, w)
            self._slice(out)
            return c.frame_dt

        out.blocked = drive_planned(self.local, self.odom, self.laser, lambda: self.agent.clock, step, dx, dy,
                                    PlannedDriveConfig(arrive_m=c.arrive_m, stall_s=c.stall_s, stall_m=c.stall_m,
                                                       cruise_mps=c.cruise_mps, laser_max_m=c.laser_max_m))
        self._settle_base(out)
        return out

    def laser(self) -> np.ndarray:
        return np.asarray(self.obs["laser"], float)

    def tracked_pose(self) -> np.ndarray | None:
        """The laser track's pose in the tour map (``track_fetch``), None while it is not running:
        the searcher takes it as its estimate after each motion."""
        return self.agent.tracked_pose()

    def ptz(self, pan_deg=None, tilt_deg=None, zoom=None) -> bool:
        want = self.target.copy()
        for k, v in enumerate((pan_deg, tilt_deg, zoom)):
            if v is not None:
                if not math.isfinite(float(v)):
                    raise TaskError("PTZ command is not finite", field=f"fetch_agent.ptz[{k}]", value=v)
                want[k] = float(v)
        clipped = np.clip(want, self._ptz_low, self._ptz_high)
        self.target = clipped
        return bool(np.any(clipped != want))

    def ptz_reading(self) -> np.ndarray:
        return np.asarray(self.obs["ptz_state"], float)

    def wait(self, seconds: float) -> None:
        """Stand still (the head goes on slewing and settling); a still robot's scan is a good
        moment to relocalise (the searcher reads the estimate only after such waits)."""
        for _ in range(int(math.ceil(float(seconds) / self.agent.config.frame_dt - 1e-9))):
            self.step(0.0, 0.0)
        if self.agent.clock - self.agent.last_fix_t >= self.agent.config.relocalise_every_s:
            self.agent.relocalise(self)

    charge = wait  # processing time: the robot stands still while it computes

    def wait_stopped(self, step_s: float = 0.05) -> None:
        """Stand still until the head reports it has stopped (new targets go out with the next
        step, so the head's report is read only after one step with them)."""
        if not np.allclose(self.target, self._sent):
            self.step(0.0, 0.0)
        for _ in range(400):
            if not self.obs["ptz_state"][3]:
                return
            self.step(0.0, 0.0)

    def grab(self) -> tuple[np.ndarray, int]:
        k = len(self.frames)
        self.frames[k] = (self.ptz_reading().copy(), self.agent.searcher.estimate.copy())
        if self.agent.on_grab is not None:
            self.agent.on_grab(k)  # a harness's hook (it may read the truth; the agent gets nothing back)
        return np.asarray(self.obs["ptz"]).copy(), k


class FetchAgent:
    """Tour, then fetch: see the module docstring. ``models``: object name -> taught views."""

    def __init__(self, models: dict, config: FetchAgentConfig | None = None) -> None:
        self.config = c = config or FetchAgentConfig()
        self.models = {n: list(v) for n, v in models.items()}
        self.searcher = ObjectSearcher(self.models, (0.0, 0.0, 0.0), c.searcher,
                                       replace(c.graph, laser_forward_m=c.laser_forward_m))
        self.clock = 0.0
        self.last_fix_t = -math.inf
        self._last_track_t = -math.inf
        self.frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.log = FetchLog()
        # the tour's kept scans, its laser odometry and the track against them after it
        self.scans = TourScans(TourScansConfig(reference_every_m=c.reference_every_m, fix_inliers=c.fix_inliers,
                                               track_jump_m=c.track_jump_m, track_turn_rad=c.track_turn_rad,
                                               closure_age_s=c.tour_closure_age_s, closure_inliers=c.tour_closure_inliers,
                                               closure_margin=c.tour_closure_margin, closure_m=c.tour_closure_m,
                                               closure_turn_rad=c.tour_closure_turn_rad, laser_fov_deg=c.laser_fov_deg,
                                               laser_forward_m=c.laser_forward_m, laser_max_m=c.laser_max_m))
        self.walls = WallHeading(c.searcher.walls) if c.wall_heading else None
        self._pending_jump: tuple[np.ndarray, np.ndarray] | None = None  # (fix, estimate then): a far fix to confirm
        self._last_closure_t = -math.inf
        self.tour_closures = 0
        # (object, room) -> (declared point, its height over the camera, where the camera stood), map frame
        self._declared: dict[tuple[str, str], tuple[np.ndarray, float, np.ndarray]] = {}
        self.on_grab = None  # optional callable(frame id), called as each frame is grabbed (diagnostics)
        self.on_step = None  # optional callable(), called after every env step (diagnostics)

    # -- the map -----------------------------------------------------------------------
    def _observe(self, motion: MotionResult, world: EnvWorld) -> None:
        self.searcher.observe(motion, world)

    def _keep_reference(self, scan: np.ndarray) -> None:
        self.scans.keep(scan, self.searcher.estimate, self.clock)

    def _anchor_nodes(self) -> None:
        """Tie each new node of the graph to the newest kept scan, so that a closed loop moves it."""
        self.scans.anchor_nodes(self.searcher.graph.positions)

    def _close_tour_loop(self, world: EnvWorld) -> None:
        """``tour_closures``: a loop closed against the tour's older scans
        (:meth:`tasks.agents.tour_scans.TourScans.close_loop`) moves the estimate and the nodes."""
        self._last_closure_t = self.clock
        got = self.scans.close_loop(world.laser(), self.searcher.estimate, self.clock)
        if got is None:
            return
        self.searcher.estimate, moved = got
        if moved is not None:
            g = self.searcher.graph
            g.move_nodes(np.vstack([moved, g.positions[len(moved):]]))
        self.tour_closures += 1

    def start_tracking(self) -> None:
        """``track_fetch``: seed the laser track at the estimate, kept relative to the nearest of the
        tour's scans (the tour's map is frozen from here on)."""
        if self.config.track_fetch:
            self.scans.start_tracking(self.searcher.estimate)

    def track_step(self, obs, dt: float) -> None:
        """One env step of the laser track (``track_fetch``, after the tour): odometry, then a fix when due."""
        v, w = (float(x) for x in obs["odometry"])
        if self.scans.track(v, w, dt, obs["laser"], self.clock):
            self.log.relocalisations += 1

    def tracked_pose(self) -> np.ndarray | None:
        """The laser track's pose (``track_fetch``), heading wrapped; None before it starts."""
        return self.scans.pose()

    def relocalise(self, world: EnvWorld) -> bool:
        """Register the scan now to the tour's scans near the estimate (ICP from the estimate
        and from it turned by +-``fix_turn_rad`` / 2: turns in place drift the heading most);
        take the best fix when it explains enough of the scan and lies near. With ``track_fetch``
        the estimate is the laser track's pose instead."""
        c = self.config
        tracked = self.tracked_pose()
        if tracked is not None:
            self.searcher.estimate = tracked
            self.last_fix_t = self.clock
            return True
        if not c.relocalise or self.scans.tracker is None:
            return False
        self.last_fix_t = self.clock
        poses = np.array(self.scans.poses)
        est = self.searcher.estimate
        best, runner_up = None, 0.0
        for dth in (0.0, -c.fix_turn_rad / 2, c.fix_turn_rad / 2):
            got = self.scans.tracker.locate(world.laser(), poses, est + (0.0, 0.0, dth), np.ones(len(poses), bool))
            if got is not None and (best is None or got[1] > best[1] + 0.02):
                best, runner_up = got, self.scans.tracker.last_runner_up
        if best is None:
            self.log.fixes_rejected["no_fit"] += 1
            return False
        pose, frac, _ = best
        jump = math.hypot(pose[0] - est[0], pose[1] - est[1])
        turn = abs(math.remainder(pose[2] - est[2], 2 * math.pi))
        reason = "inliers" if frac < c.fix_inliers else "jump" if jump > c.fix_jump_m else "turn" if turn > c.fix_turn_rad else ""
        if reason == "jump" and self._confirm_jump(pose, est, frac, runner_up):
            self.log.jumps += 1
            reason = ""
        if reason:
            self.log.fixes_rejected[reason] += 1
            return False
        self.searcher.estimate = np.array([pose[0], pose[1], math.remainder(pose[2], 2 * math.pi)])
        self.log.relocalisations += 1
        return True

    def _confirm_jump(self, fix: np.ndarray, est: np.ndarray, frac: float, runner_up: float) -> bool:
        """A fix farther than ``fix_jump_m`` is taken only when a second one from another viewpoint
        (the robot moved ``confirm_moved_m`` or turned ``confirm_turned_rad`` since) puts the robot
        where the first did, carried by odometry since, both explaining ``jump_inliers`` of the scan
        with no rival fit elsewhere within ``jump_margin`` of it: the delivery tracker's rule
        (:class:`tasks.agents.scan_tracking.ScanTrackerConfig`). Without it a robot 1.5 m off its
        map stayed off for good (quick seeds 0 and 2: 75 and 155 such fixes refused)."""
        from tasks.agents.scan_tracking import agrees, compose, relative

        c = self.config
        if not c.confirm_jumps or frac < c.jump_inliers or runner_up > frac - c.jump_margin:
            return False
        if self._pending_jump is not None:
            fix0, est0 = self._pending_jump
            if agrees(compose(fix0, relative(est0, est)), fix):
                moved = math.hypot(est[0] - est0[0], est[1] - est0[1])
                turned = abs(math.remainder(est[2] - est0[2], 2 * math.pi))
                if moved >= c.confirm_moved_m or turned >= c.confirm_turned_rad:
                    self._pending_jump = None
                    return True
                return False  # the same view again: no new evidence, the proposal stands
        self._pending_jump = (np.array(fix, float), np.array(est, float))
        return False

    # -- the tour --------------------------------------------------------------------
    def tour(self, env, obs, info) -> None:
        """Follow the guide until it says the tour is over; declare then (ends the tour episode)."""
        world = EnvWorld(env, obs, self)
        self._keep_reference(world.laser())
        while True:
            act = info["guide_action"]
            if int(act["declare"]):
                world.step(0.0, 0.0, declare=1)
                return
            world.target = np.asarray(act["ptz"], float)
            world.step(*np.asarray(act["motion"], float))
            info = world.info
            out = MotionResult()
            world._slice(out)
            self._observe(out, world)
            if self.walls is not None:
                est = self.searcher.estimate.copy()
                est[2] = self.walls.correct(float(est[2]), scan_points(world.laser(), world.laser_angles,
                                                                      self.config.laser_forward_m, self.config.laser_max_m))
                self.searcher.estimate = est
            if self.clock - self._last_track_t >= self.config.track_every_s:
                self._track(world)
            self._keep_reference(world.laser())
            if self.config.tour_closures:
                self._anchor_nodes()
                if self.clock - self._last_closure_t >= self.config.tour_closure_every_s:
                    self._close_tour_loop(world)
            room = info.get("tour_room")
            if room:
                self.searcher.graph.name_room(room)
            if world.ended:
                return

    def _track(self, world: EnvWorld) -> None:
        """Laser odometry on the tour: the live scan registered to the tour's scans near the
        estimate; a fit that explains enough of it and lies near corrects the estimate."""
        self._last_track_t = self.clock
        fix = self.scans.laser_odometry(world.laser(), self.searcher.estimate)
        if fix is not None:
            self.searcher.estimate = fix
            self.log.tour_fixes += 1

    # -- driving ----------------------------------------------------------------------
    def _go_to(self, world: EnvWorld, xy) -> bool:
        """The searcher's drive to ``xy`` (turn, straight, the odometry into the estimate and the
        graph), then a fix against the tour's scans; a drive the laser stopped is counted."""
        x, y, _ = self.searcher.estimate
        if math.hypot(xy[0] - x, xy[1] - y) < 0.05:
            return True
        reached = self.searcher.go_to(world, xy)
        self.relocalise(world)
        if not reached:
            self.log.blocked += 1
        return reached

    def drive_to(self, world: EnvWorld, node: int) -> None:
        g = self.searcher.graph
        path = g.plan(g.current, node) if g.current >= 0 else np.array([node])
        for k in (path[1:] if len(path) > 1 else path):
            if not self._go_to(world, g.positions[int(k)]):
                return

    # -- fetching ----------------------------------------------------------------------
    def _room_nodes(self, room: str) -> list[int]:
        """The search nodes of the room the guide named ``room``. Where a missed door left two
        named rooms in one part of the graph, each of its nodes goes to the nearest node the
        guide named a room at; no such name at all: every search node."""
        g = self.searcher.graph
        comp = g.rooms()
        named = {int(k): n for k, n in g.names.items() if k < len(comp) and comp[k] >= 0}
        mine = [k for k, n in named.items() if n == room]
        if not mine:
            return [int(k) for k in g.search_nodes()]
        xy = g.positions
        inside = []
        for c in sorted({int(comp[k]) for k in mine}):
            marks = [k for k in named if comp[k] == c]
            for k in np.flatnonzero(comp == c):
                near = min(marks, key=lambda m: float(np.hypot(*(xy[m] - xy[k]))))
                if named[near] == room:
                    inside.append(int(k))
        search = set(int(k) for k in g.search_nodes())
        return [k for k in inside if k in search] or inside

    def _rings(self, room: str) -> np.ndarray:
        """(N,) per node of the graph: which ring of ``search_ring_m`` it lies in, by distance along
        the graph from the nearest node the guide named ``room`` at (inf where none reaches it)."""
        g = self.searcher.graph
        named = [k for k, n in g.names.items() if n == room and k < g.n_nodes]
        return np.floor(g.distances_from(named) / self.config.search_ring_m)

    def _look_again(self, world: EnvWorld, name: str, frame_id: int):
        """Aim the head as it was for ``frame_id``, grab and verify ``name``; (verification, view, image, reading)."""
        reading, est = world.frames[frame_id]
        return self._look_as(world, name, est[2], reading)

    def _look_as(self, world: EnvWorld, name: str, heading: float, reading):
        """Turn to ``heading`` (unless within 2 degrees), set the head to ``reading``'s pan, tilt
        and zoom, and verify ``name``."""
        if abs(math.remainder(heading - self.searcher.estimate[2], 2 * math.pi)) > math.radians(2):
            self.searcher.turn_to(world, heading)
        world.ptz(*reading[:3])
        return self._verify_view(world, name, self._settle_s(float(reading[2])))

    def _settle_s(self, zoom: float) -> float:
        """The data sheet's wait after a move to ``zoom``: focus after a zoom, settle at least."""
        s = self.config.searcher
        return max(s.settle_wait_s, s.focus_wait_base_s + s.focus_wait_per_zoom_s * zoom)

    def _sighting(self, world: EnvWorld, seen) -> tuple[float, float, float, str, float]:
        """(bearing, elevation, range, how, laser front) of a verification in the current view, from
        the camera (the front: the laser's first hit on the bearing, inf where it sees none)."""
        r, model, image, reading = seen
        h, w = image.shape[:2]
        u, v = (float(t) for t in r.centre_px())
        fovy = math.radians(self.config.searcher.fovy_wide_deg)
        f = (h / 2) / math.tan(math.atan(math.tan(fovy / 2) / reading[2]))
        pan, tilt = math.radians(reading[0]), math.radians(reading[1])
        xr, yu = (u - w / 2) / f, -(v - h / 2) / f
        rel = pan + math.atan2(-xr, math.cos(tilt) - yu * math.sin(tilt))
        elev = tilt + math.atan2(yu, math.hypot(1.0, xr))
        scale, how = verified_scale(r, model, image)  # a plane's homography, or a cylinder's label's spread
        laser = world.laser()
        k = int(np.argmin(np.abs(world.laser_angles - rel)))
        front = float(laser[k]) + self.config.laser_forward_m - self.config.camera_forward_m \
            if abs(rel) < math.pi / 2 and laser[k] < self.config.laser_max_m - 0.05 else math.inf
        rng = math.nan
        if scale and math.isfinite(model.sift_reference_range_m) and scale > 0:
            rng = float(reading[2]) * model.sift_reference_range_m / scale * math.cos(elev)
        # the laser sees the first furniture front on the bearing: the object stands on it or
        # behind it, never before it. Behind it by any amount where the camera sees over a
        # nearer desk (quick run seed 1: the homography's 5.3 m against a 2.3 m front, the
        # object at 4.9 m), so only the matches' spread, which says too far for a face seen
        # partly or at a slant, is also held to just behind it. No scale: just behind the front
        if math.isfinite(front):
            high = front + self.config.max_behind_front_m if how == "scale" else math.inf
            if not math.isfinite(rng):
                rng, how = front + self.config.table_depth_m, "laser"
            elif not front - 0.15 <= rng <= high:
                how = f"{how} {rng:.2f} m+laser {front:.2f} m"
                rng = float(np.clip(rng, front - 0.15, high))
        elif not math.isfinite(rng):
            rng, how = self.config.fallback_range_m, "fallback"
        return rel, elev, rng, how, front

    def _camera(self) -> np.ndarray:
        """The PTZ mount's (x, y) by the estimate."""
        x, y, th = self.searcher.estimate
        c = self.config.camera_forward_m
        return np.array([x + c * math.cos(th), y + c * math.sin(th)])

    def _in_robot_frame(self, point) -> np.ndarray:
        """An estimate-frame point in the robot's own frame (x ahead, y left)."""
        x, y, th = self.searcher.estimate
        dx, dy = point[0] - x, point[1] - y
        return np.array([dx * math.cos(th) + dy * math.sin(th), -dx * math.sin(th) + dy * math.cos(th)])

    def _position(self, world: EnvWorld, name: str, seen) -> tuple[np.ndarray, str]:
        """The object's (x, y) in the robot frame from a verification in the current view."""
        rel, _, rng, how, _ = self._sighting(world, seen)
        return self._from_camera(rel, rng), how

    def _from_camera(self, bearing: float, rng: float) -> np.ndarray:
        """The robot-frame (x, y) of a point ``rng`` from the PTZ mount at ``bearing``."""
        return np.array([self.config.camera_forward_m + rng * math.cos(bearing), rng * math.sin(bearing)])

    def _verify_view(self, world: EnvWorld, name: str, wait_s: float):
        """Wait ``wait_s`` for the head to settle, grab and verify ``name``; (verification, view, image, reading)."""
        from ratslam.objects.verify import extract_sift

        world.wait_stopped()
        world.wait(wait_s)
        image, _ = world.grab()
        reading = world.ptz_reading()
        features = extract_sift(image)
        world.charge(self.config.searcher.sift_pass_s)
        best, _ = best_verification(self.models[name], image, features)
        return (best[0], best[1], image, reading) if best else None

    def _aim_at(self, world: EnvWorld, point, dz: float, zoom: float) -> float:
        """Face an estimate-frame point with the head straight ahead, tilted ``dz`` up over it,
        at ``zoom``; returns the settle wait the data sheet asks for."""
        cam = self._camera()
        self.searcher.turn_to(world, math.atan2(point[1] - cam[1], point[0] - cam[0]))
        cam = self._camera()
        d = max(float(np.hypot(*(np.asarray(point) - cam))), 0.3)
        bearing = math.remainder(math.atan2(point[1] - cam[1], point[0] - cam[0]) - self.searcher.estimate[2], 2 * math.pi)
        zoom = float(np.clip(zoom, 1.0, 16.0))
        world.ptz(math.degrees(bearing), math.degrees(math.atan2(dz, d)), zoom)
        return self._settle_s(zoom)

    def _conclude(self, world: EnvWorld, name: str, room: str, seen) -> tuple[np.ndarray, str, tuple | None]:
        """Where to declare the object (robot frame) from a verification ``seen`` in the current
        view. A far sighting (ranges from far views are poor) is approached first: the robot
        drives to the room's search node farthest along the line of sight that keeps near it
        (so the head aims true whatever the range error) and verifies again from there with the
        head on the ray; not verified there, it goes back and aims again; not verified either,
        it declares where the far view put the object. Returns (position, how, the verification
        the head is on now, or None where it was aimed at the remembered point)."""
        c = self.config
        rel, elev, rng, how, front = self._sighting(world, seen)
        th = self.searcher.estimate[2]
        cam = self._camera()
        ray = np.array([math.cos(th + rel), math.sin(th + rel)])
        position = self._from_camera(rel, rng)
        g = self.searcher.graph
        nodes = np.array(self._room_nodes(room), int)
        if not (c.approach_beyond_m > 0 and rng > c.approach_beyond_m) or not nodes.size or g.current < 0:
            return position, how, seen
        rel_xy = g.positions[nodes] - cam
        along = rel_xy @ ray
        off = np.abs(rel_xy @ np.array([-ray[1], ray[0]]))
        ok = (along >= c.approach_gain_m) & (rng - along >= c.approach_min_m) & (off <= c.approach_offset_m)
        if not ok.any() and world.local is None:
            return position, how, seen
        point = cam + rng * ray
        dz = rng * math.tan(elev)
        back, heading, reading = g.current, th, seen[3]
        model = seen[1]
        if ok.any() and world.local is not None and rng - float(along[ok].max()) > c.approach_beyond_m:
            ok[:] = False   # the nearest node on the ray still leaves a far view: the planner drives nearer
        if ok.any():
            self.drive_to(world, int(nodes[ok][np.argmax(along[ok])]))
        else:
            # no node of the room on the line of sight: the laser planner drives toward the
            # sighting itself, round what stands between, to approach_stand_m short of it
            self._go_to(world, cam + max(rng - c.approach_stand_m, c.approach_gain_m) * ray)
        d = float(np.hypot(*(point - self._camera())))
        # far views' ranges err both ways (seed 1: 16 m for 8): zoom for where the range puts
        # it and, failing that, for the nearest it can be (just behind the laser's front)
        nearest = max(front - 0.15 - (rng - d), 0.8) if math.isfinite(front) else d
        nearer = None
        for dist in ([d, nearest] if nearest < 0.8 * d else [d]):
            nearer = self._verify_view(world, name, self._aim_at(world, point, dz, dist / model.sift_reference_range_m))
            if nearer is not None:
                break
        if nearer is None and world.local is not None:
            # (with the local planner) the far view's range put the point off (the aim misses it at that zoom): search the
            # view round it from here as a node's view is searched (RFCH, zoom cover, SIFT)
            cam = self._camera()
            self.searcher.turn_to(world, math.atan2(point[1] - cam[1], point[0] - cam[0]))
            nearer = self._search_view_ahead(world, name)
        self.log.approaches.append((name, round(rng, 2), round(d, 2), nearer is not None))
        if nearer is not None:
            xy, how2 = self._position(world, name, nearer)
            return xy, f"{how2}, approached from {rng:.1f} m", nearer
        # not verified from nearer: back, the head as when it was seen
        self.drive_to(world, back)
        again = self._look_as(world, name, heading, reading)
        if again is not None:
            return (*self._position(world, name, again), again)
        wait = self._aim_at(world, point, dz, float(reading[2]))  # the head on it for the env's judgement
        world.wait_stopped()
        world.wait(wait)
        return self._in_robot_frame(point), f"{how}, remembered", None

    def _look_where_declared(self, world: EnvWorld, name: str, room: str):
        """``look_where_declared``: drive back (over the graph, then straight) to where the camera
        stood when ``name`` was last declared in ``room`` (by the estimate: it saw the object
        from there), aim the head at the
        declared point, zoomed for the distance, and verify; failing that, search the view round
        it (RFCH, zoom cover, SIFT). The verification (as :meth:`_verify_view`'s) or None."""
        point, dz, stood = self._declared[(name, room)]
        if float(np.hypot(*(stood - self._camera()))) > 0.3:
            # along the graph to its node nearest that spot (the local planner sees a few metres, not
            # the way through the rooms between), then the last leg to the spot itself
            g = self.searcher.graph
            if g.n_nodes:
                self.drive_to(world, int(np.argmin(np.hypot(*(g.positions - stood).T))))
            th = self.searcher.estimate[2]
            self._go_to(world, stood - self.config.camera_forward_m * np.array([math.cos(th), math.sin(th)]))
        d = float(np.hypot(*(point - self._camera())))
        seen = self._verify_view(world, name, self._aim_at(world, point, dz, d / self.models[name][0].sift_reference_range_m))
        if seen is not None:
            return seen
        return self._search_view_ahead(world, name)  # facing it, from _aim_at

    def _search_view_ahead(self, world: EnvWorld, name: str):
        """Search the view straight ahead for ``name`` as a node's view is searched (RFCH, zoom
        cover, SIFT) and look again at the newest recognition; its verification or None."""
        first = len(self.searcher.map.recognitions)
        self.searcher.search_view(world, self.searcher.graph.current, 0.0, world.laser(), [name])
        new = [r for r in self.searcher.map.recognitions[first:] if r.name == name]
        return self._look_again(world, name, new[-1].frame_id) if new else None

    def _declare_here(self, world: EnvWorld, name: str, room: str, seen) -> None:
        _, elev, rng, _, _ = self._sighting(world, seen)  # the height over the camera, for looking again
        xy, how, final = self._conclude(world, name, room, seen)
        if self.config.centre_before_declaring and final is not None:
            self._centre_on(world, final)
        self.log.declarations.append((name, room, "here", tuple(float(v) for v in xy), how))
        point = compose(self.searcher.estimate, (xy[0], xy[1], 0.0))[:2]   # the robot-frame point in the map frame
        self._declared[(name, room)] = (point, rng * math.tan(elev), self._camera())
        world.step(0.0, 0.0, declare=1, position=xy)

    def _centre_on(self, world: EnvWorld, seen) -> None:
        """``centre_before_declaring``: the head's pan and tilt on the verified matches' centre in
        its view, the zoom halved (1x at least), stopped and settled: the object's centre inside
        the frame the env judges, not at the edge of a close view."""
        rel, elev, _, _, _ = self._sighting(world, seen)
        zoom = max(1.0, float(seen[3][2]) / 2.0)
        world.ptz(math.degrees(rel), math.degrees(elev), zoom)
        world.wait_stopped()
        world.wait(self._settle_s(zoom))

    def _declare_absent(self, world: EnvWorld, name: str, room: str) -> None:
        self.log.declarations.append((name, room, "absent", (0.0, 0.0), "searched"))
        world.step(0.0, 0.0, declare=2)

    def fetch(self, env, obs) -> None:
        """One fetch episode: find the instructed object in the named room and declare."""
        world = EnvWorld(env, obs, self)
        names = env.unwrapped.object_names
        rooms = env.unwrapped.room_names
        name, room = names[int(obs["instruction"]["object"])], rooms[int(obs["instruction"]["room"])]
        try:
            self._fetch(world, name, room)
        except EpisodeOver:
            pass

    def _fetch(self, world: EnvWorld, name: str, room: str) -> None:
        if self.config.track_fetch and self.scans.frozen is None:
            self.relocalise(world)  # the last fix against the tour's scans, then the track from there
            self.start_tracking()
        self.relocalise(world)
        nodes = self._room_nodes(room)
        if name not in self.models:
            self._declare_absent(world, name, room)  # never taught: it cannot recognise it
            return
        if self.config.look_where_declared and (name, room) in self._declared:
            seen = self._look_where_declared(world, name, room)
            if seen is not None:
                self._declare_here(world, name, room, seen)
                return
        # where it was seen before in this room: look again from there, as then
        g = self.searcher.graph
        before = [r for r in self.searcher.map.recognitions if r.name == name and r.node in nodes]
        if before:
            last = before[-1]
            self.drive_to(world, last.node)
            seen = self._look_again(world, name, last.frame_id)
            if seen is not None:
                self._declare_here(world, name, room, seen)
                return
        todo = list(nodes)
        current = g.current
        searched_from: list[np.ndarray] = []
        rings = self._rings(room) if self.config.search_ring_m > 0 else None
        while todo:
            lengths = np.array([g.path_length(g.plan(current, k)) if current >= 0 else 0.0 for k in todo])
            if rings is not None:   # the innermost ring left first
                ring = rings[np.array(todo)]
                lengths = np.where(ring == ring.min(), lengths, np.inf)
            node = todo.pop(int(np.argmin(lengths)))
            self.drive_to(world, node)
            current = node
            here = self.searcher.estimate[:2].copy()
            if self.config.search_again_m > 0 and \
                    any(math.hypot(*(here - p)) < self.config.search_again_m for p in searched_from):
                # stopped short where it has looked round already: the same views again would
                # see nothing new (quick seed 0 searched eleven nodes from one spot by a wall)
                self.log.searches_skipped += 1
                continue
            searched_from.append(here)
            first = len(self.searcher.map.recognitions)
            self.searcher.search(world, [name], nodes=[node], until_found=True, park=False)
            new = [r for r in self.searcher.map.recognitions[first:] if r.name == name]
            if new:
                seen = self._look_again(world, name, new[-1].frame_id)
                if seen is not None:
                    self._declare_here(world, name, room, seen)
                    return
        self._declare_absent(world, name, room)
