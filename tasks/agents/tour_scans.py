"""The tour's laser map: scans kept along the guide's tour, laser odometry against them while
the tour goes on, and a laser track against them afterwards.

Wheels drift (their heading most, on turns); the tour's kept scans, each at the estimate it was
taken at, are the robot's own metric map of where it has been. On the tour the live scan is
registered to the scans kept so far (ICP from the estimate: a small fix corrects the estimate,
laser odometry); after it the estimate follows a :class:`tasks.agents.scan_tracking.ScanTracker`
against the frozen tour scans (the delivery navigator's track: small fixes all the time, a jump
only when a later search from another viewpoint confirms it). Where the live scan fits scans
kept long before (a place driven again), the loop is closed: the kept scans' poses are solved as
a pose graph over their odometry and these closures, and the estimate and the navigation graph's
nodes move with them. The fetch agent and the object searcher both use it; neither reads ground
truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tasks.agents.scan_tracking import ScanTracker, ScanTrackerConfig, relative
from tasks.errors import check_config_fields


@dataclass(frozen=True)
class TourScansConfig:
    """When a scan is kept, and when the tour's laser odometry takes a fix."""

    reference_every_m: float = 0.5   # a scan is kept each time the estimate has moved this far (or turned 0.5 rad)
    fix_inliers: float = 0.6         # a laser-odometry fix needs this fraction of the scan explained ...
    track_jump_m: float = 0.3        # ... and to lie this near the estimate ...
    track_turn_rad: float = 0.1      # ... turning it at most this much
    closure_age_s: float = 60.0      # a loop closure fits the live scan to scans kept at least this long ago ...
    closure_inliers: float = 0.85    # ... explaining this fraction of the scan ...
    closure_margin: float = 0.02     # ... this much more than the best fit elsewhere ...
    closure_m: float = 2.0           # ... within this of the estimate ...
    closure_turn_rad: float = 0.5    # ... turning it at most this much; the scan closed to is one in sight of the fix
    laser_fov_deg: float = 180.0
    laser_forward_m: float = 0.16
    laser_max_m: float = 8.0

    def __post_init__(self) -> None:
        check_config_fields(self, "tour_scans", positive=("reference_every_m", "track_jump_m", "track_turn_rad",
                                                          "closure_m", "closure_turn_rad", "laser_fov_deg",
                                                          "laser_max_m"),
                            fractions=("fix_inliers", "closure_inliers", "closure_margin"))


class TourScans:
    """Kept scans (``poses``, ``times``, the odometry ``links`` between consecutive ones) and the
    track against them; see the module docstring."""

    def __init__(self, config: TourScansConfig | None = None, laser_angles: np.ndarray | None = None) -> None:
        self.config = config or TourScansConfig()
        self.laser_angles = None if laser_angles is None else np.asarray(laser_angles, float)  # else from the fov
        self.poses: list[np.ndarray] = []
        self.times: list[float] = []
        self.links: list[tuple[int, int, np.ndarray]] = []  # (i, j, scan j's pose in scan i's frame)
        self.tracker: ScanTracker | None = None
        self.last: np.ndarray | None = None   # the estimate the newest scan was kept at
        self.frozen: np.ndarray | None = None  # the poses, once tracking has started
        self.node_refs: list[tuple[int, np.ndarray]] = []  # per graph node: (scan, its offset in that scan's frame)
        self.fixes = 0                          # laser-odometry fixes taken on the tour
        self.closures = 0                       # loop closures on the tour
        self.relocalisations = 0                # track fixes taken after it

    def keep(self, scan: np.ndarray, estimate: np.ndarray, clock: float) -> bool:
        """Keep ``scan`` at ``estimate`` when the robot has moved ``reference_every_m`` (or turned
        0.5 rad) since the last kept one; True when it was kept."""
        c = self.config
        est = np.asarray(estimate, float)
        if self.last is not None and math.hypot(*(est[:2] - self.last[:2])) < c.reference_every_m \
                and abs(math.remainder(est[2] - self.last[2], 2 * math.pi)) < 0.5:
            return False
        if self.tracker is None:
            angles = self.laser_angles
            if angles is None:
                from sim.sensors import laser_angles

                angles = laser_angles(len(scan), c.laser_fov_deg)
            self.tracker = ScanTracker(angles, ScanTrackerConfig(forward_m=c.laser_forward_m, max_range=c.laser_max_m))
        self.tracker.add_reference(len(self.poses), scan)
        if self.poses:
            self.links.append((len(self.poses) - 1, len(self.poses), relative(self.poses[-1], est)))
        self.poses.append(est.copy())
        self.times.append(float(clock))
        self.last = est.copy()
        return True

    def laser_odometry(self, scan: np.ndarray, estimate: np.ndarray) -> np.ndarray | None:
        """The live scan registered to the kept scans near ``estimate``: the corrected estimate
        (heading wrapped) when the fit explains ``fix_inliers`` of it within ``track_jump_m`` and
        ``track_turn_rad``, else None."""
        c = self.config
        if self.tracker is None or not self.poses:
            return None
        est = np.asarray(estimate, float)
        got = self.tracker.track_step(scan, np.array(self.poses), est)
        if got is None:
            return None
        pose, frac = got
        if frac >= c.fix_inliers and math.hypot(pose[0] - est[0], pose[1] - est[1]) <= c.track_jump_m \
                and abs(math.remainder(pose[2] - est[2], 2 * math.pi)) <= c.track_turn_rad:
            self.fixes += 1
            return np.array([pose[0], pose[1], math.remainder(pose[2], 2 * math.pi)])
        return None

    def anchor_nodes(self, positions: np.ndarray) -> None:
        """Tie each graph node not yet tied (``positions`` (N, 2), the graph's, in order) to the
        newest kept scan (its offset in that scan's frame), so that a closed loop moves it."""
        if not self.poses or len(self.node_refs) >= len(positions):
            return
        i = len(self.poses) - 1
        for xy in np.asarray(positions, float)[len(self.node_refs):]:
            self.node_refs.append((i, relative(self.poses[i], (xy[0], xy[1], 0.0))[:2]))

    def close_loop(self, scan: np.ndarray, estimate: np.ndarray, clock: float):
        """Fit the live scan to the scans kept ``closure_age_s`` ago or more near ``estimate``; a
        good, unique, near fix with a scan in sight of it becomes a link of the pose graph from
        the newest scan, and the graph is solved (:func:`ratslam.pose_graph.solve_links`): the
        kept scans move. Returns (the estimate on the solved map, the anchored nodes' new
        positions (M, 2) or None), or None when no loop was closed."""
        from ratslam.pose_graph import solve_links
        from tasks.agents.scan_tracking import compose

        c = self.config
        if self.tracker is None or len(self.poses) < 2:
            return None
        poses = np.array(self.poses)
        usable = np.array(self.times) <= clock - c.closure_age_s
        if not usable.any():
            return None
        est = np.asarray(estimate, float)
        got = self.tracker.locate(scan, poses, est, usable, runner_up_within=c.closure_m)
        if got is None:
            return None
        fix, frac, j = got
        if frac < c.closure_inliers or frac - self.tracker.last_runner_up < c.closure_margin \
                or math.hypot(fix[0] - est[0], fix[1] - est[1]) > c.closure_m \
                or abs(math.remainder(fix[2] - est[2], 2 * math.pi)) > c.closure_turn_rad \
                or not usable[j] or not self.tracker.in_sight(fix[:2], poses[j:j + 1, :2], self.tracker.last_local)[0]:
            return None
        i = len(poses) - 1
        rel_i = relative(poses[i], est)                    # the robot in the newest scan's frame, by odometry
        rel_j = relative(poses[j], fix)                    # ... and in scan j's, by the fit
        self.links.append((i, j, compose(rel_i, relative(rel_j, np.zeros(3)))))
        a, b, t = (np.array(v) for v in zip(*self.links))
        solve_links(poses, a, b, np.hypot(t[:, 0], t[:, 1]), np.arctan2(t[:, 1], t[:, 0]), t[:, 2], fixed=1)
        self.poses = [p.copy() for p in poses]
        new = compose(poses[j], rel_j)                     # the robot where the fit puts it, on the solved map
        self.last = None if self.last is None else poses[i].copy()
        moved = None
        if self.node_refs:
            k = np.array([r for r, _ in self.node_refs])
            off = np.array([o for _, o in self.node_refs])
            p = poses[k]
            cs, sn = np.cos(p[:, 2]), np.sin(p[:, 2])
            moved = np.column_stack([p[:, 0] + cs * off[:, 0] - sn * off[:, 1], p[:, 1] + sn * off[:, 0] + cs * off[:, 1]])
        self.closures += 1
        return np.array([new[0], new[1], math.remainder(new[2], 2 * math.pi)]), moved

    def start_tracking(self, estimate: np.ndarray) -> bool:
        """Freeze the kept scans and seed the track at ``estimate`` relative to the nearest;
        False when there is nothing to track against (or it has started already)."""
        if self.tracker is None or self.frozen is not None or not self.poses:
            return False
        self.frozen = np.array(self.poses)
        est = np.asarray(estimate, float)
        anchor = int(np.argmin(np.hypot(self.frozen[:, 0] - est[0], self.frozen[:, 1] - est[1])))
        self.tracker.seed(anchor, relative(self.frozen[anchor], est))
        return True

    def track(self, v: float, omega: float, dt: float, scan: np.ndarray, clock: float) -> bool:
        """One step of the track: the wheels' ``v`` / ``omega`` over ``dt``, then a fix when due;
        True when a fix was taken."""
        if self.frozen is None:
            return False
        self.tracker.integrate(v, omega, dt)
        if self.tracker.update(clock, np.asarray(scan, float), self.frozen):
            self.relocalisations += 1
            return True
        return False

    def pose(self) -> np.ndarray | None:
        """The track's pose (heading wrapped); None before it starts."""
        if self.frozen is None:
            return None
        p = self.tracker.pose(self.frozen)
        return None if p is None else np.array([p[0], p[1], math.remainder(p[2], 2 * math.pi)])
