"""The RatSLAM navigator's settings (one frozen dataclass) and its report of a delivery."""

from __future__ import annotations

from dataclasses import dataclass, field

from sim.driving import DriverConfig
from tasks.agents.scan_tracking import ScanTrackerConfig
from tasks.driving import LocalMapConfig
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
    slam_follows_track_m: float = 0.0  # after the tour, when a laser fix puts the robot this far (m) from where
                                      # RatSLAM's map has it, RatSLAM is moved to the fix (RatSLAM.relocalise onto the
                                      # fix's tour experience): its map then re-enters the tour's experiences instead
                                      # of growing a parallel, drifting copy of them (lifelong runs; 0: off)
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
    tour_closure_in_sight: bool = False  # ... only among those in sight of the fix (the straight line passes no wall of
                                      # the local map: a closure is a link the planner drives; one from cubicles_1 to the
                                      # corridor 1.8 m away through the wall beside door_cub1_west made delivery 49 of the
                                      # door tour's days run push at that wall). Off: full delivery with it, seed 0 200 /
                                      # 200, but seed 1 lost its place at deliveries 80-85 (docs/lifelong.md)
    tour_closure_pair_m: float = 0.3  # ... and the pairwise fit must lie this near the local map's
    tour_closure_pair_pinned: float = 0.01  # ... and pin the translation at least this well in its weakest direction
                                      # (scan_tracking.translation_constraint: two scans of a corridor slide along it)
    tour_closure_drift: float = 0.0   # ... and lie at most tour_closure_drift_floor_m plus this fraction of the way
                                      # driven since the last closure from where odometry carried that closure's fix
                                      # (odometry drifts with the way driven: the seed's 2 % scale and 3 degrees a
                                      # minute). Office_small's door tour, turning round in room_1, took a fit one
                                      # desk along the row, 1.65 m wrong, 3 s after a closure 3 cm off; the map bent
                                      # 2-3.5 m (docs/lifelong.md). 0: off
    tour_closure_drift_floor_m: float = 0.3  # ... (what a scan fit may move a pose that odometry just carried)

    def __post_init__(self) -> None:
        from tasks.errors import check_config_fields

        check_config_fields(
            self, "navigator",
            positive=("replan_s", "arrive_m", "arrive_stuck_m", "stall_s", "failure_reach_m", "timeout_s",
                      "still_speed_mps", "still_turn_radps", "block_radius_m", "join_radius_m", "tour_closure_every_s",
                      "tour_closure_m", "tour_closure_turn_rad", "tour_closure_pair_radius_m", "tour_closure_pair_m",
                      "tour_closure_drift_floor_m"),
            fractions=("inject_energy", "tour_inject_energy", "tour_closure_inliers", "tour_closure_margin",
                       "tour_closure_pair_inliers", "tour_closure_pair_pinned", "tour_closure_drift"),
            at_least_one=("join_window", "tour_closure_pair_tries", "declare_still_steps"))
        if not self.camera:
            raise TaskError("must name a camera", field="navigator.camera", value=self.camera)


@dataclass
class DeliveryReport:
    """What the navigator says about one delivery."""

    goal: str
    declared: bool                    # it declared arrival (whether rightly is the env's verdict, not known here)
    reason: str                       # "declared", "timeout", "no route", "unknown place", "episode ended"
    time_s: float
    replans: int
    link_failures: int
