"""Laser scan tracking against the tour's experiences: a metric fix for the navigator's map pose.

RatSLAM's map pose is good to a metre or so between view recognitions, and a wrong
recognition in a row of look-alike cubicles moves it by the row's period. Arrival needs
better than the 1 m success radius, so the navigator also tracks its pose with the laser:
every tour experience keeps the scan taken when it was made (the robot stood at the
experience's origin), the scans of the experiences near the pose estimate are composed
into a local point map with the experiences' current (relaxing) map poses, and the live
scan is registered to that map by ICP (point to point, closed-form 2-D Procrustes), from
the tracked pose and, every few seconds, from a spread of starts at the nearby
experiences. The fix is kept relative to the nearest tour experience, so it moves with
the map as the map relaxes, and is carried between fixes by odometry.

Pure numpy/scipy; the experience poses are passed in, so this knows nothing of RatSLAM's
state (it borrows only its angle wrap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from ratslam.experience_map import wrap_angle
from tasks.errors import TaskError, check_config_fields


@dataclass(frozen=True)
class ScanTrackerConfig:
    """Laser tracking: reference scans, the local map, ICP and when a fix is accepted."""

    enabled: bool = True
    forward_m: float = 0.16          # the laser ahead of the wheel axle (sim LaserConfig.forward_m)
    max_range: float = 8.0           # readings at or beyond this are no-hits
    voxel_m: float = 0.05            # reference points are thinned to one per voxel
    submap_radius_m: float = 7.0     # tour experiences this near the estimate build the local map
    track_every_s: float = 0.6       # ICP from the tracked pose this often
    search_every_s: float = 3.0      # ... and from starts at the nearby experiences this often
    search_radius_m: float = 3.0     # experiences this near the estimate are starts of the search
    max_starts: int = 24             # at most this many search starts (nearest first)
    iterations: int = 14             # ICP iterations
    corr_start_m: float = 1.0        # correspondence gate at the first iteration ...
    corr_end_m: float = 0.2          # ... shrinking to this at the last
    inlier_m: float = 0.12           # a live point this near the map counts as explained
    accept_inliers: float = 0.6      # a fix needs this fraction of the live points explained
    min_points: int = 30             # live hits needed to try a fix
    jump_margin: float = 0.1         # a jump must explain this much more of the scan than the best local fix
    jump_inliers: float = 0.8        # ... and at least this fraction of it (a marginal fit elsewhere is no evidence)
    local_m: float = 0.3             # a fix this near the estimate is local (taken at once) ...
    local_per_m: float = 0.05        # ... plus this per metre driven since the last fix ...
    jump_m: float = 1.0              # ... up to this; farther fixes are jumps, taken when the next search confirms them
    jump_needs_search: bool = True   # ... and only a search may confirm one: the tracking steps between (ICP from the
                                     # estimate, which falls into the same wrong fit again) neither take nor confirm it.
                                     # Off, a tracking step 0.6 s after a search's proposal confirmed a fit 25 degrees
                                     # off on waking (docs/delivery-history.md, "One driver"). On, full delivery: seeds
                                     # 0, 1 and 3 200 / 200 (SPL 0.94, 0.93, 0.93), seed 2 130 / 130 when stopped
    confirm_moved_m: float = 0.5     # ... and from another viewpoint: the robot moved this far (net) since the proposal
    confirm_turned_rad: float = 1.57  # ... or turned this far (the laser sees 180 degrees: half its view new). A robot
                                     # standing still sees the same scan at every search and ICP falls into the same
                                     # fit, so a second search is no evidence: stalled against lab_1's east wall
                                     # (office_large days, day 0, delivery 150) two searches 3 s apart confirmed a fit
                                     # 3 m off, and RatSLAM, following the track, linked across the wall (two 4 h days:
                                     # 327 / 332 with it, docs/lifelong.md; full delivery with it: seeds 0-3 200 / 200,
                                     # seed 0's run identical to the one without). Either 0: off
    confirm_within_m: float = 0.0    # > 0: a proposal not confirmed within this much driving is dropped (0: kept until
                                     # another replaces it). Kept, a proposal 327 s and some 100 m old confirmed a fit
                                     # 2.7 m off among cubicles_1's look-alike desks (8-day run, day 2, delivery 466:
                                     # declared 2.5 m off); a proposal was pending on 69 % of that day's steps. Not yet
                                     # measured in a run, so off
    local_turn_rad: float = 0.1      # a fix turning the heading more than this is a jump too: odometry's heading drifts
                                     # a few degrees a minute, and the 10-17 degree turns fits gave in doorways while the
                                     # robot turned were mostly wrong (0.3 took one at lab_2's door, the track was lost and
                                     # seed 0's full run failed from delivery 46)
    local_pinned: float = 0.01       # a local fix moves the estimate only along directions its walls pin this well
                                     # (normal_information's eigenvalue; along the others odometry's estimate stands:
                                     # a run of fits sliding along lab_2's benches moved the track 3 m in an earlier run;
                                     # 0: off. Not measured alone: with it alone seed 0 still lost its place at delivery
                                     # 46, to a wrong turn, see local_turn_rad; with both, 198/200)
    history_m: float = 0.0           # a jump of a valid track is taken only if the obstacles seen in the last minutes
                                     # within this of the robot (the navigator's laser grid, all round it) fit the
                                     # jump's place at least as well as the place it leaves (0: off; facing the wall
                                     # between cubicles_1 and the corridor, the two doors' 1.6 m gaps 2.5 m apart look
                                     # alike, and a fit there moved the track across the wall. Not measured alone; 4.0
                                     # with local_map.detour_m and block_at="crossings": seed 0 lost its track in the
                                     # main corridor at delivery 49 and did not get it back (likely, not checked: along a
                                     # corridor both places fit the history alike, and a tie keeps the track), so off)
    history_inlier_m: float = 0.2    # ... a grid cell this near the local map counts as fitting
    plane_iterations: int = 0        # > 0: scan-to-map odometry (track_step) by this many point-to-plane steps from the
                                     # estimate instead of point-to-point ICP. Point-to-point pairs a live point with the
                                     # nearest of a wall's thinned hits, not with the wall: from the true pose, against
                                     # scans kept at true poses along office_small's aisles (317 fits, starts 3 cm and
                                     # 0.5 degrees off), its heading erred by 0.42 degrees (sd), 8 point-to-plane steps'
                                     # by 0.11. Off: with 8, fetch quick seeds 0-3 gave 7 of 8 (seed 2's book declared
                                     # 0.65 m off; 8 of 8 without), and the search world's tours mapped better on the
                                     # wheels held to the walls (docs/object-search.md)
    lost_after_m: float = 20.0       # driven this far without a fix, the track is lost (use RatSLAM's pose)
    relocalise_turn_rad: float = 0.8  # a global relocalisation keeps to fits turned at most this from the prior's
                                      # heading where any ties for best (ScanTracker.relocalise)
    sight_gap_m: float = 0.15        # a line passing this near a local map point is blocked (0.08 let lines through
                                     # the gaps between a wall's hits seen from afar, 1 degree apart)
    anchor_candidates: int = 32      # the nearest experiences tried for the one in sight the fix is kept relative to
                                     # (8: in office_1 beside its wall the 8 nearest all lay in the corridor behind
                                     # it, the route was planned from there and the robot drove into the corner) ...
    anchor_search_m: float = 4.0     # ... then, if none of them is in sight, all the others this near (32: in office_1
                                     # 1.3 m from its south wall the corridor's many passes held the 32 nearest, and
                                     # seed 1's full run was trapped there from delivery 98)

    def __post_init__(self) -> None:
        fractions = ("accept_inliers", "jump_margin", "jump_inliers", "local_pinned")
        check_config_fields(
            self, "scan_tracker", signed=("forward_m",), fractions=fractions,
            positive=tuple(n for n, f in self.__dataclass_fields__.items()
                           if f.type == "float" and n not in fractions + ("forward_m", "history_m", "confirm_moved_m",
                                                                             "confirm_turned_rad", "confirm_within_m")),
            at_least_one=("max_starts", "iterations", "min_points", "anchor_candidates"))
        if not isinstance(self.plane_iterations, int) or self.plane_iterations < 0:
            raise TaskError("must be an integer >= 0", field="scan_tracker.plane_iterations", value=self.plane_iterations)


def scan_points(ranges: np.ndarray, angles: np.ndarray, forward_m: float, max_range: float) -> np.ndarray:
    """(N, 2) laser hits in the robot frame (x forward, y left); no-hits and non-finite readings dropped."""
    r = np.asarray(ranges, np.float64)
    ok = np.isfinite(r) & (r < max_range - 0.05) & (r > 0)
    a = np.asarray(angles, np.float64)[ok]
    return np.column_stack([forward_m + r[ok] * np.cos(a), r[ok] * np.sin(a)])


def voxel_thin(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the first) per ``voxel``-sized square cell."""
    if len(points) == 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    flat = (keys[:, 0] - keys[:, 0].min()) * (int(keys[:, 1].max() - keys[:, 1].min()) + 1) + (keys[:, 1] - keys[:, 1].min())
    _, first = np.unique(flat, return_index=True)
    return points[np.sort(first)]


def transform(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) in the frames of ``poses`` (S, 3) -> (S, N, 2) in the outer frame."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x, y = points[None, :, 0], points[None, :, 1]
    return np.stack([poses[:, 0:1] + c * x - s * y, poses[:, 1:2] + s * x + c * y], axis=-1)


def icp(points: np.ndarray, tree: cKDTree, ref: np.ndarray, starts: np.ndarray, iterations: int,
        corr_start_m: float, corr_end_m: float, inlier_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Register ``points`` (robot frame) to the reference cloud from every start pose at once.

    Point-to-point ICP; each iteration pairs every transformed point with its nearest
    reference point within a gate that shrinks from ``corr_start_m`` to ``corr_end_m`` and
    applies the closed-form rigid 2-D alignment of the pairs. Returns the final poses (S, 3)
    and the fraction of points within ``inlier_m`` of the reference at each.
    """
    poses = np.array(starts, np.float64, copy=True).reshape(-1, 3)
    n_s, n_p = len(poses), len(points)
    gates = np.geomspace(corr_start_m, corr_end_m, max(iterations, 1))
    m = len(ref)
    for gate in gates:
        p = transform(poses, points)
        dist, idx = tree.query(p.reshape(-1, 2), distance_upper_bound=float(gate))
        w = np.isfinite(dist).reshape(n_s, n_p).astype(np.float64)
        q = ref[np.minimum(idx, m - 1)].reshape(n_s, n_p, 2)
        wsum = w.sum(axis=1)
        good = wsum >= 3
        ws = np.maximum(wsum, 1.0)[:, None]
        mp = (w[..., None] * p).sum(axis=1) / ws
        mq = (w[..., None] * q).sum(axis=1) / ws
        pc, qc = p - mp[:, None], q - mq[:, None]
        sxx = (w * (pc[..., 0] * qc[..., 0] + pc[..., 1] * qc[..., 1])).sum(axis=1)
        sxy = (w * (pc[..., 0] * qc[..., 1] - pc[..., 1] * qc[..., 0])).sum(axis=1)
        ang = np.where(good, np.arctan2(sxy, sxx), 0.0)
        c, s = np.cos(ang), np.sin(ang)
        tx = mq[:, 0] - (c * mp[:, 0] - s * mp[:, 1])
        ty = mq[:, 1] - (s * mp[:, 0] + c * mp[:, 1])
        tx, ty = np.where(good, tx, 0.0), np.where(good, ty, 0.0)
        x, y = poses[:, 0].copy(), poses[:, 1].copy()
        poses[:, 0] = c * x - s * y + tx
        poses[:, 1] = s * x + c * y + ty
        poses[:, 2] = np.angle(np.exp(1j * (poses[:, 2] + ang)))
    p = transform(poses, points)
    dist, _ = tree.query(p.reshape(-1, 2), distance_upper_bound=inlier_m)
    frac = np.isfinite(dist).reshape(n_s, n_p).mean(axis=1) if n_p else np.zeros(n_s)
    return poses, frac


def plane_icp(points: np.ndarray, tree: cKDTree, cloud: np.ndarray, normals: np.ndarray, start: np.ndarray,
              iterations: int, gate_m: float, damping: float = 1e-3) -> np.ndarray:
    """Refine a fit of ``points`` (robot frame) to ``cloud`` from ``start`` by point-to-plane
    Gauss-Newton steps: each pairs every point with its nearest cloud point within ``gate_m``
    whose normal is known and moves the pose to minimise the squared distances along those
    normals (the pose's heading and position, linearised about the present fit). ``damping``
    (per pair, Levenberg) keeps a direction no wall pins where it was. Returns the pose."""
    pose = np.array(start, np.float64, copy=True).reshape(3)
    m = len(cloud)
    if m == 0 or len(points) == 0:
        return pose
    eye = np.eye(3)
    for _ in range(max(int(iterations), 0)):
        p = transform(pose[None], points)[0]
        dist, idx = tree.query(p, distance_upper_bound=gate_m)
        idx = np.minimum(idx, m - 1)
        n = normals[idx]
        ok = np.isfinite(dist) & np.isfinite(n[:, 0])
        if ok.sum() < 3:
            break
        p, n = p[ok], n[ok]
        r = np.einsum("ij,ij->i", n, p - cloud[idx[ok]])
        d = p - pose[:2]
        jac = np.column_stack([n[:, 1] * d[:, 0] - n[:, 0] * d[:, 1], n[:, 0], n[:, 1]])  # d r / d (theta, x, y)
        step = -np.linalg.solve(jac.T @ jac + damping * len(r) * eye, jac.T @ r)
        pose[2] += step[0]
        pose[:2] += step[1:]
        if abs(step[0]) < 1e-7 and math.hypot(step[1], step[2]) < 1e-6:
            break
    pose[2] = wrap_angle(pose[2])
    return pose


def cloud_normals(cloud: np.ndarray, tree: cKDTree, k: int = 8, radius: float = 0.25) -> np.ndarray:
    """Unit normals (M, 2) of a 2-D point cloud: the least-spread direction of each point's
    neighbours within ``radius`` (principal axes of their scatter); NaN where fewer than three
    neighbours lie that near."""
    m = len(cloud)
    if m == 0:
        return np.zeros((0, 2))
    dist, idx = tree.query(cloud, k=min(k, m), distance_upper_bound=radius)
    dist, idx = dist.reshape(m, -1), idx.reshape(m, -1)
    w = np.isfinite(dist).astype(np.float64)
    nb = cloud[np.minimum(idx, m - 1)]
    cnt = w.sum(axis=1)
    mean = (w[..., None] * nb).sum(axis=1) / np.maximum(cnt, 1.0)[:, None]
    c = nb - mean[:, None]
    cxx = (w * c[..., 0] ** 2).sum(axis=1)
    cyy = (w * c[..., 1] ** 2).sum(axis=1)
    cxy = (w * c[..., 0] * c[..., 1]).sum(axis=1)
    major = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)  # the direction of greatest spread
    normals = np.column_stack([-np.sin(major), np.cos(major)])
    normals[cnt < 3] = np.nan
    return normals


def normal_information(points: np.ndarray, pose: np.ndarray, tree: cKDTree, normals: np.ndarray,
                       inlier_m: float) -> np.ndarray:
    """The 2x2 information a fit at ``pose`` has about the translation: the sum of n n^T over
    the surface normals at the points' matches (within ``inlier_m``), per live point (point-to-
    plane ICP's Hessian in translation). Its eigenvectors are the directions the walls in view
    pin, their eigenvalues how well."""
    if len(points) == 0:
        return np.zeros((2, 2))
    p = transform(np.asarray(pose, np.float64).reshape(1, 3), points)[0]
    dist, idx = tree.query(p, distance_upper_bound=inlier_m)
    n = normals[idx[np.isfinite(dist)]]
    n = n[np.isfinite(n[:, 0])]
    return n.T @ n / len(points) if len(n) else np.zeros((2, 2))


def translation_constraint(points: np.ndarray, pose: np.ndarray, tree: cKDTree, normals: np.ndarray,
                           inlier_m: float) -> float:
    """How well a fit at ``pose`` pins the translation in its weakest direction: the smaller
    eigenvalue of :func:`normal_information`. About 0.5 in a square room with every point
    matched; near 0 in a long corridor, whose walls say nothing about the position along it
    (ICP then slides)."""
    return float(np.linalg.eigvalsh(normal_information(points, pose, tree, normals, inlier_m))[0])


def pinned_correction(estimate: np.ndarray, fix: np.ndarray, information: np.ndarray, floor: float) -> np.ndarray:
    """``fix`` with its translation from ``estimate`` kept only along the directions the fit
    pins (eigenvalue of ``information`` at least ``floor``); along the others the estimate
    stands (solution remapping for degenerate registration, Zhang, Kaess & Singh 2016: a
    corridor's walls say nothing about the position along it, and an unpinned fit slides)."""
    w, v = np.linalg.eigh(np.asarray(information, np.float64))
    delta = np.asarray(fix[:2], np.float64) - np.asarray(estimate[:2], np.float64)
    keep = v[:, w >= floor]
    out = np.array(fix, np.float64, copy=True)
    out[:2] = np.asarray(estimate[:2], np.float64) + keep @ (keep.T @ delta)
    return out


def advance(rel: np.ndarray, v: float, omega: float, dt: float) -> None:
    """Carry a pose (in place) by one odometry step (midpoint heading)."""
    mid = rel[2] + 0.5 * omega * dt
    rel[0] += v * dt * math.cos(mid)
    rel[1] += v * dt * math.sin(mid)
    rel[2] += omega * dt


def agrees(a: np.ndarray, b: np.ndarray, metres: float = 0.5, radians: float = 0.3) -> bool:
    """Two planar poses the same place within ``metres`` and ``radians``: a jump proposal and the
    fix that would confirm it."""
    return math.hypot(a[0] - b[0], a[1] - b[1]) < metres and abs(wrap_angle(a[2] - b[2])) < radians


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar pose a (+) b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     wrap_angle(a[2] + b[2])])


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose b in the frame of pose a (inverse(a) (+) b)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


class ScanTracker:
    """Tracks the robot's pose relative to the tour's experiences with the laser."""

    def __init__(self, laser_angles: np.ndarray, config: ScanTrackerConfig | None = None) -> None:
        self.cfg = config or ScanTrackerConfig()
        self.angles = np.asarray(laser_angles, np.float64)
        self._ref_chunks: list[np.ndarray] = []
        self._ref_owner_chunks: list[np.ndarray] = []
        self._ref: np.ndarray | None = None
        self._owner: np.ndarray | None = None
        self.n_refs = 0
        self.anchor = -1                 # the tour experience the estimate is kept relative to
        self.rel = np.zeros(3)           # the estimate in the anchor's frame
        self.valid = False
        self.since_fix_m = math.inf
        self._next_track = -math.inf
        self._next_search = -math.inf
        self.fixes = 0
        self.jumps = 0
        self.last_inliers = 0.0
        self.last_runner_up = 0.0        # locate: the best fit found over 0.75 m from the returned one
        self.last_local: cKDTree | None = None  # locate: the index of the local map it registered to
        self.relocalisations = 0
        self.last_history = (math.nan, math.nan)  # the last jump's history fit: (there, where it was)
        self._cloud = np.zeros((0, 2))
        self._tree: cKDTree | None = None
        self._normals = np.zeros((0, 2))
        self._cloud_at = np.zeros(2)
        # a proposed jump awaiting confirmation: the experience it is kept relative to, the
        # robot's pose there (carried by odometry since) and that pose at the proposal
        self._pending: tuple[int, np.ndarray, np.ndarray] | None = None
        self._pending_driven = 0.0       # metres driven since the proposal (confirm_within_m)

    # -- references ------------------------------------------------------------------------

    def add_reference(self, experience: int, ranges: np.ndarray) -> None:
        """The scan taken where ``experience`` was made (experiences are numbered 0, 1, ... in order)."""
        if experience != self.n_refs:
            raise TaskError("reference scans must be added in experience order", field="experience",
                            value={"got": int(experience), "expected": self.n_refs})
        pts = voxel_thin(scan_points(ranges, self.angles, self.cfg.forward_m, self.cfg.max_range), self.cfg.voxel_m)
        self._ref_chunks.append(pts)
        self._ref_owner_chunks.append(np.full(len(pts), experience, np.int64))
        self.n_refs += 1
        self._ref = None
        self._tree = None

    def reference_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Every reference scan's points (M, 2, in its experience's frame) and their experiences (M,): what a
        saved state keeps (:mod:`tasks.agents.navigator_state`)."""
        ref, owner = self._flat()
        return ref.copy(), owner.copy()

    def load_references(self, points: np.ndarray, owners: np.ndarray, n_refs: int) -> None:
        """Replace the reference scans with saved ones (:meth:`reference_arrays`) of ``n_refs`` experiences."""
        points = np.asarray(points, np.float64).reshape(-1, 2)
        owners = np.asarray(owners, np.int64).reshape(-1)
        if len(points) != len(owners) or (len(owners) and (owners.min() < 0 or owners.max() >= n_refs)
                                          or np.any(np.diff(owners) < 0)):
            raise TaskError("reference scans do not fit their experiences", field="tracker_owners",
                            value={"points": len(points), "owners": len(owners), "n_refs": int(n_refs)})
        cuts = np.searchsorted(owners, np.arange(1, n_refs))
        self._ref_chunks = list(np.split(points, cuts))
        self._ref_owner_chunks = list(np.split(owners, cuts))
        self.n_refs = int(n_refs)
        self._ref = None
        self._tree = None

    def _submap(self, poses: np.ndarray, near: np.ndarray) -> tuple[np.ndarray, cKDTree] | None:
        """The scans of the ``near`` experiences composed into one cloud (map frame) and its
        index; None when they hold too few points."""
        ref, owner = self._flat()
        sel = near[np.minimum(owner, len(near) - 1)] & (owner < len(near))
        if sel.sum() < self.cfg.min_points:
            return None
        base = poses[owner[sel]]
        loc = ref[sel]
        cs, sn = np.cos(base[:, 2]), np.sin(base[:, 2])
        cloud = np.column_stack([base[:, 0] + cs * loc[:, 0] - sn * loc[:, 1],
                                 base[:, 1] + sn * loc[:, 0] + cs * loc[:, 1]])
        cloud = voxel_thin(cloud, self.cfg.voxel_m)
        return cloud, cKDTree(cloud)

    def _icp(self, points: np.ndarray, cloud: np.ndarray, tree: cKDTree,
             starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`icp` with this tracker's iterations, gates and inlier distance."""
        c = self.cfg
        return icp(points, tree, cloud, starts, c.iterations, c.corr_start_m, c.corr_end_m, c.inlier_m)

    def _local_map(self, ranges: np.ndarray, poses: np.ndarray, estimate: np.ndarray, usable: np.ndarray):
        """(live points, estimate, usable mask over the references, their distances from the
        estimate, local cloud, its index) for a registration of ``ranges`` near ``estimate``
        against the ``usable`` references within ``submap_radius_m``; None with too little to match."""
        c = self.cfg
        points = scan_points(ranges, self.angles, c.forward_m, c.max_range)
        n = min(len(poses), self.n_refs)
        usable = np.asarray(usable, bool)[:n]
        if len(points) < c.min_points or not usable.any():
            return None
        est = np.asarray(estimate, np.float64)
        d = np.hypot(poses[:n, 0] - est[0], poses[:n, 1] - est[1])
        built = self._submap(poses[:n], usable & (d < c.submap_radius_m))
        if built is None:
            return None
        return (points, est, usable, d) + built

    def locate(self, ranges: np.ndarray, poses: np.ndarray, estimate: np.ndarray,
               usable: np.ndarray, runner_up_within: float | None = None) -> tuple[np.ndarray, float, int] | None:
        """One registration, no tracking state: the scan against the local map of the ``usable``
        experiences (a mask over ``poses``) near ``estimate``, from the estimate and from starts
        at those experiences. Returns (map pose, fraction explained, the experience in sight
        nearest the pose) for the start that explains most, preferring the one nearest the
        estimate among near-ties; None when there is too little to match. ``last_runner_up`` is
        the best fit over 0.75 m from it (within ``runner_up_within`` of the estimate, if
        given)."""
        c = self.cfg
        local = self._local_map(ranges, poses, estimate, usable)
        if local is None:
            return None
        points, est, usable, d, cloud, tree = local
        n = len(usable)
        cand = np.flatnonzero(usable & (d < c.search_radius_m))
        cand = cand[np.argsort(d[cand])][: c.max_starts]
        starts = np.vstack([est[None], np.column_stack([poses[cand, :2], np.full(len(cand), est[2])])])
        out, frac = self._icp(points, cloud, tree, starts)
        jump = np.hypot(out[:, 0] - est[0], out[:, 1] - est[1])
        ties = np.flatnonzero(frac >= frac.max() - 0.02)
        k = int(ties[np.argmin(jump[ties])])
        # how well the best explanation elsewhere (over 0.75 m away) fits: a scan that two
        # places explain about as well is ambiguous (look-alike rooms)
        apart = np.hypot(out[:, 0] - out[k, 0], out[:, 1] - out[k, 1]) > 0.75
        if runner_up_within is not None:
            apart &= jump <= runner_up_within  # only rivals the caller's prior also allows
        self.last_runner_up = float(frac[apart].max()) if apart.any() else 0.0
        self.last_local = tree
        anchor = self._visible_anchor(np.where(usable[:, None], poses[:n], np.inf), out[k], tree)
        return out[k], float(frac[k]), anchor

    def track_step(self, ranges: np.ndarray, poses: np.ndarray, estimate: np.ndarray) -> tuple[np.ndarray, float] | None:
        """Scan-to-map odometry, no tracking state: the scan registered from ``estimate`` alone
        to the local map of the references near it (``plane_iterations`` point-to-plane steps; 0:
        point-to-point ICP), the fix's translation kept only along the
        directions the walls in view pin (:func:`pinned_correction`; a corridor says nothing of
        the position along it). Returns (pose, fraction explained); None with too little to match."""
        c = self.cfg
        local = self._local_map(ranges, poses, estimate, np.ones(len(poses), bool))
        if local is None:
            return None
        points, est, _, _, cloud, tree = local
        normals = cloud_normals(cloud, tree)
        if c.plane_iterations:   # point-to-plane from the estimate (a point-to-point pass first slid and turned it)
            fit = plane_icp(points, tree, cloud, normals, est, c.plane_iterations, c.corr_end_m)
            dist, _ = tree.query(transform(fit[None], points)[0], distance_upper_bound=c.inlier_m)
            frac = np.array([np.isfinite(dist).mean()])
        else:
            out, frac = self._icp(points, cloud, tree, est[None])
            fit = out[0]
        fix = pinned_correction(est, fit, normal_information(points, fit, tree, normals, c.inlier_m),
                                max(c.local_pinned, 1e-9))
        return fix, float(frac[0])

    def relocalise(self, ranges: np.ndarray, poses: np.ndarray, prior: np.ndarray | None = None,
                   headings: int = 4) -> bool:
        """Global recovery (after a failed delivery, the track may be lost): register the scan to
        the map of every reference experience from starts at all of them, in ``headings``
        directions each; among the fits within 0.03 of the best, the one nearest ``prior`` (if
        given; else the best) wins, among those turned at most ``relocalise_turn_rad`` from the
        prior's heading where any is (a corridor's scan fits as well turned round: the fit
        facing back, at the prior's very place, had put the robot's heading 180 degrees off,
        and every route after it was driven backwards, seed 0 deliveries 54-58). A valid track
        whose own place (refined from the present estimate) fits as well as that keeps it: the
        failure need not have been the track's, and the tie nearest RatSLAM's pose had moved a
        right track 7 m, to a look-alike spot among lab_1's tables (seed 0, deliveries 123-129).
        Seeds the track there; False when the scan fits nowhere well enough."""
        c = self.cfg
        points = scan_points(ranges, self.angles, c.forward_m, c.max_range)
        n = min(len(poses), self.n_refs)
        if len(points) < c.min_points or n == 0:
            return False
        built = self._submap(poses[:n], np.ones(n, bool))
        if built is None:
            return False
        cloud, tree = built
        turns = 2 * math.pi * np.arange(headings) / headings
        starts = np.column_stack([np.repeat(poses[:n, :2], headings, axis=0),
                                  (np.repeat(poses[:n, 2], headings) + np.tile(turns, n))])
        own = self.pose(poses) if self.valid else None
        if own is not None:
            starts = np.vstack([starts, own])  # the last start: the track's own estimate
        out, frac = self._icp(points, cloud, tree, starts)
        best = float(frac.max())
        if best < c.accept_inliers:
            return False
        ties = np.flatnonzero(frac >= best - 0.03)
        if own is not None and ties[-1] == len(starts) - 1:
            k = len(starts) - 1  # the track's own place fits as well as any: keep it
        elif prior is not None:
            p = np.asarray(prior, np.float64)
            agree = ties[np.abs(wrap_angle(out[ties, 2] - p[2])) <= c.relocalise_turn_rad]
            if len(agree):
                ties = agree
            k = int(ties[np.argmin(np.hypot(out[ties, 0] - p[0], out[ties, 1] - p[1]))])
        else:
            k = int(ties[np.argmax(frac[ties])])
        anchor = self._visible_anchor(poses[:n], out[k], tree)
        self.seed(anchor, relative(poses[anchor], out[k]))
        self._pending = None
        self.relocalisations += 1
        return True

    def match_each(self, ranges: np.ndarray, poses: np.ndarray, candidates: np.ndarray,
                   start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Register the scan to each ``candidates`` experience's own scan alone, from ``start``
        (a map pose): a pairwise constraint between the two scans, which a local map composed
        from many experiences cannot give where their poses disagree (a bent map's corridor
        holds two copies of each wall). Returns the map poses (K, 3), the fractions explained
        (K,) and each fit's :func:`translation_constraint` (K,) (two scans of a corridor slide
        along it); 0 where an experience's scan holds too few points."""
        c = self.cfg
        points = scan_points(ranges, self.angles, c.forward_m, c.max_range)
        cand = np.asarray(candidates, np.int64).reshape(-1)
        out = np.tile(np.asarray(start, np.float64), (len(cand), 1))
        frac = np.zeros(len(cand))
        pinned = np.zeros(len(cand))
        if len(points) < c.min_points:
            return out, frac, pinned
        ref, owner = self._flat()
        start_at = np.searchsorted(owner, cand)
        stop_at = np.searchsorted(owner, cand, side="right")
        for j, (e, a, b) in enumerate(zip(cand, start_at, stop_at)):
            if b - a < c.min_points or e >= len(poses):
                continue
            cloud = transform(poses[e][None], ref[a:b])[0]
            tree = cKDTree(cloud)
            out[j:j + 1], frac[j:j + 1] = self._icp(points, cloud, tree, out[j:j + 1])
            pinned[j] = translation_constraint(points, out[j], tree, cloud_normals(cloud, tree), c.inlier_m)
        return out, frac, pinned

    def _fit_fraction(self, points: np.ndarray, pose: np.ndarray, tree: cKDTree) -> float:
        """The fraction of ``points`` (robot frame) within ``history_inlier_m`` of the local map
        with the robot at ``pose``."""
        p = transform(np.asarray(pose, np.float64).reshape(1, 3), points)[0]
        dist, _ = tree.query(p, distance_upper_bound=self.cfg.history_inlier_m)
        return float(np.isfinite(dist).mean())

    @property
    def proposal_pending(self) -> bool:
        """Whether a search has proposed a jump that no later search has yet confirmed."""
        return self._pending is not None

    def _confirmed(self, poses: np.ndarray, fix: np.ndarray) -> bool:
        """True when ``fix`` agrees (within 0.5 m and 0.3 rad) with the jump proposed at an earlier
        search, carried by odometry since, and the robot has moved ``confirm_moved_m`` or turned
        ``confirm_turned_rad`` since that proposal (the same view again is no new evidence: the
        proposal is kept until the robot has); otherwise ``fix`` becomes the proposal."""
        c = self.cfg
        if self._pending is not None:
            a, rel, rel0 = self._pending
            if agrees(compose(poses[a], rel), fix):
                moved = math.hypot(rel[0] - rel0[0], rel[1] - rel0[1])
                turned = abs(wrap_angle(rel[2] - rel0[2]))
                return moved >= c.confirm_moved_m or turned >= c.confirm_turned_rad
        a = int(np.argmin(np.hypot(poses[:, 0] - fix[0], poses[:, 1] - fix[1])))
        rel = relative(poses[a], fix)
        self._pending = (a, rel, rel.copy())
        self._pending_driven = 0.0
        return False

    def in_sight(self, origin: np.ndarray, targets: np.ndarray, tree: cKDTree | None = None) -> np.ndarray:
        """For each target point (K, 2): whether the straight line from ``origin`` passes no point
        of a local map (``tree``, default the tracking one; True for all when there is none).
        The line is sampled every 5 cm from 0.15 m out to 0.1 m short of the target, and a sample
        within ``sight_gap_m`` of a map point blocks it; targets nearer than 0.3 m are in sight,
        non-finite ones are not."""
        targets = np.asarray(targets, np.float64).reshape(-1, 2)
        tree = self._tree if tree is None else tree
        if tree is None or len(targets) == 0:
            return np.ones(len(targets), bool)
        o = np.asarray(origin, np.float64)[:2]
        length = np.hypot(targets[:, 0] - o[0], targets[:, 1] - o[1])
        finite = np.isfinite(length)
        length = np.where(finite, length, 0.0)
        steps = np.arange(0.15, max(float(length.max()) - 0.1, 0.15), 0.05)
        used = steps[None, :] < (length - 0.1)[:, None]          # (K, S) samples on each line
        f = steps[None, :] / np.maximum(length, 1e-9)[:, None]
        seg = o[None, None, :] + f[..., None] * (targets - o)[:, None, :]
        dist, _ = tree.query(seg[used], distance_upper_bound=self.cfg.sight_gap_m)
        hit = np.zeros(used.shape, bool)
        hit[used] = np.isfinite(dist)
        return finite & ((length < 0.3) | ~hit.any(axis=1))

    def _visible_anchor(self, poses: np.ndarray, fix: np.ndarray, tree: cKDTree | None = None) -> int:
        """The nearest experience in sight of ``fix``: the straight line to it passes no point of
        the local map (the nearest one may be behind a wall, in the corridor beside a room).
        The ``anchor_candidates`` nearest are tried first, then every other one within
        ``anchor_search_m``; the nearest of all if none is in sight."""
        d = np.hypot(poses[:, 0] - fix[0], poses[:, 1] - fix[1])
        order = np.argsort(d)
        order = order[np.isfinite(d[order])]
        if len(order) == 0:
            return int(np.argmin(d))
        first = order[: self.cfg.anchor_candidates]
        rest = order[self.cfg.anchor_candidates:]
        for batch in (first, rest[d[rest] < self.cfg.anchor_search_m]):
            if len(batch):
                seen = self.in_sight(fix, poses[batch, :2], tree)
                if seen.any():
                    return int(batch[int(np.argmax(seen))])
        return int(order[0])

    def _flat(self) -> tuple[np.ndarray, np.ndarray]:
        if self._ref is None:
            self._ref = np.concatenate(self._ref_chunks) if self._ref_chunks else np.zeros((0, 2))
            self._owner = np.concatenate(self._ref_owner_chunks) if self._ref_owner_chunks else np.zeros(0, np.int64)
        return self._ref, self._owner

    # -- the estimate ------------------------------------------------------------------------

    def seed(self, anchor: int, rel: np.ndarray) -> None:
        """Set the estimate (e.g. from RatSLAM's pose, or at a place the env accepted)."""
        self.anchor = int(anchor)
        self.rel = np.asarray(rel, np.float64).copy()
        self.valid = True
        self.since_fix_m = 0.0

    def integrate(self, v: float, omega: float, dt: float) -> None:
        """Carry the estimate by odometry between fixes."""
        if self.anchor < 0:
            return
        advance(self.rel, v, omega, dt)
        self.since_fix_m += abs(v) * dt
        if self._pending is not None:
            advance(self._pending[1], v, omega, dt)
            self._pending_driven += abs(v) * dt
            if 0 < self.cfg.confirm_within_m < self._pending_driven:
                self._pending = None  # too old to be evidence: the same look-alike fits again far on
        if self.since_fix_m > self.cfg.lost_after_m:
            self.valid = False

    def pose(self, poses: np.ndarray) -> np.ndarray | None:
        """The estimate in the map (``poses``: the experiences' current map poses), None before a seed."""
        if self.anchor < 0 or self.anchor >= len(poses):
            return None
        return compose(poses[self.anchor], self.rel)

    def update(self, t: float, ranges: np.ndarray | None, poses: np.ndarray,
               fallback: np.ndarray | None = None,
               history: Callable[[float], np.ndarray] | None = None) -> bool:
        """Try a fix now if one is due; True when the estimate was corrected.

        ``poses``: the map poses of the experiences that have reference scans; ``fallback``:
        another map pose estimate (RatSLAM's) whose neighbourhood the search also tries
        while the track is lost; ``history(radius)``: the obstacles seen lately within
        ``radius`` of the robot, (M, 2) in its frame, which a jump must fit (``history_m``).
        """
        c = self.cfg
        if ranges is None or self.n_refs == 0 or t < self._next_track:
            return False
        est = self.pose(poses)
        if est is None:
            if fallback is None:
                return False
            est = np.asarray(fallback, np.float64)
        self._next_track = t + c.track_every_s
        search = t >= self._next_search or not self.valid
        if search:
            self._next_search = t + c.search_every_s
        points = scan_points(ranges, self.angles, c.forward_m, c.max_range)
        if len(points) < c.min_points:
            return False
        n = min(len(poses), self.n_refs)
        centres = [est[:2]] + ([np.asarray(fallback[:2], np.float64)] if (fallback is not None and not self.valid) else [])
        d_all = np.min([np.hypot(poses[:n, 0] - q[0], poses[:n, 1] - q[1]) for q in centres], axis=0)
        if search or self._tree is None or math.hypot(est[0] - self._cloud_at[0], est[1] - self._cloud_at[1]) > 1.5:
            # the local map is rebuilt at each search and when the robot has moved on (the map
            # relaxes slowly, so a few seconds' old composition is still right)
            built = self._submap(poses[:n], d_all < c.submap_radius_m)
            if built is None:
                self._tree = None
                return False
            self._cloud, self._tree = built
            self._normals = cloud_normals(self._cloud, self._tree) if c.local_pinned > 0 else np.zeros((0, 2))
            self._cloud_at = est[:2].copy()
        cloud, tree = self._cloud, self._tree
        starts = [est]
        if search:
            cand = np.flatnonzero(d_all < c.search_radius_m)
            cand = cand[np.argsort(d_all[cand])][: c.max_starts]
            if len(cand):
                s = np.column_stack([poses[cand, 0], poses[cand, 1], np.full(len(cand), est[2])])
                starts.append(s)
            if fallback is not None and not self.valid:
                starts.append(np.asarray(fallback, np.float64)[None])
        starts = np.vstack([np.atleast_2d(s) for s in starts])
        out, frac = self._icp(points, cloud, tree, starts)
        jump = np.hypot(out[:, 0] - est[0], out[:, 1] - est[1])
        # odometry drifts a few centimetres between fixes, so a larger correction is a jump to
        # confirm (the periodic desks of a cubicle aisle fit half a period off as well)
        reach = min(c.jump_m, c.local_m + c.local_per_m * (self.since_fix_m if self.valid else math.inf))
        turn = np.abs(wrap_angle(out[:, 2] - est[2]))
        local = (jump <= reach) & (turn <= c.local_turn_rad)
        k_local = int(np.flatnonzero(local)[np.argmax(frac[local])]) if local.any() else -1
        k = int(np.argmax(frac))
        if k_local >= 0 and frac[k] < frac[k_local] + c.jump_margin:
            k = k_local
        if k != k_local and (frac[k] < c.jump_inliers or (c.jump_needs_search and not search)
                             or not self._confirmed(poses[:n], out[k])):
            # a jump is taken only when the next search finds the same place again (look-alike
            # rooms, the other cubicle farm, can explain one scan as well as the right one)
            k = k_local
        elif k != k_local and self.valid and c.history_m > 0 and history is not None:
            # ... and, for a track that holds, when what the robot saw all round it lately fits
            # there at least as well as where the track has it (one scan of a wall with a gap
            # cannot tell one door from its twin 2.5 m away; the room behind the robot can)
            seen = np.asarray(history(c.history_m), np.float64).reshape(-1, 2)
            if len(seen) >= c.min_points:
                stay = out[k_local] if k_local >= 0 else est
                there, here = (self._fit_fraction(seen, q, tree) for q in (out[k], stay))
                self.last_history = (there, here)
                if there < here:
                    self._pending = None
                    k = k_local
        self.last_inliers = float(frac[k]) if k >= 0 else 0.0
        if k < 0 or frac[k] < c.accept_inliers:
            return False
        jumped = not local[k]
        fix = out[k]
        if not jumped and c.local_pinned > 0:
            fix = pinned_correction(est, fix, normal_information(points, fix, tree, self._normals, c.inlier_m),
                                    c.local_pinned)
        anchor = self._visible_anchor(poses[:n], fix)
        self.jumps += int(jumped)
        if jumped:
            self._pending = None
        self.anchor = anchor
        self.rel = relative(poses[anchor], fix)
        self.valid = True
        self.since_fix_m = 0.0
        self.fixes += 1
        return True
