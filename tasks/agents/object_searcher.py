"""The object-search behaviour of paper 004, acting only on its own observations and map.

During the guide's tour the robot integrates its odometry into a pose estimate and builds a
:class:`ratslam.navgraph.NavigationGraph` from the estimate and the laser. Then, at every
search node (not a door, not next to one), it turns to two headings 180 degrees apart and
looks at four pan angles each; per view: RFCH vote matrices of all taught objects at 1x ->
hypotheses -> the greedy zoom cover with levels from the laser range in each hypothesis'
direction (intermediate level, RFCH again, far level) -> SIFT verification with the 1/20
rule. Every recognition is stored at its node (:class:`ratslam.objects.object_map.ObjectMap`)
with the camera pose from the estimate and the bearing; objects seen from several nodes are
triangulated from those estimated poses.

Time: the world's clock runs through every motion and slew; after the head reports it has
stopped the searcher waits its camera's data-sheet settle time (``settle_wait_s``) or, after a
zoom, focus time (``focus_wait_*``) before grabbing, and each RFCH scan and each SIFT pass is
charged at the documented constants ``rfch_pass_s`` and ``sift_pass_s`` (measured on this
machine: see docs/object-search.md).

Options for a world without its own navigation (the search world): drives along the local
planner's path (``tasks.agents.planned_drive.PlannedDriving`` wrapped round the world),
the estimate held to the tour's laser map (``laser_track``, ``tour_closures``:
:mod:`tasks.agents.tour_scans`), and a second view of an object one node saw (``second_view``).

It never reads ground truth: only ``SearchWorld``'s motions, laser, PTZ reading and frames.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ratslam.navgraph import NavGraphConfig, NavigationGraph
from ratslam.objects.object_map import ObjectMap, Recognition
from tasks.agents.scan_tracking import advance, scan_points
from tasks.agents.tour_scans import TourScans, TourScansConfig
from tasks.agents.wall_heading import WallHeading, WallHeadingConfig
from tasks.errors import check_config_fields


@dataclass(frozen=True)
class SearcherConfig:
    """How the searcher looks: views per node, waits, processing charges, zoom search caps."""

    pan_angles_deg: tuple[float, ...] = (-67.5, -22.5, 22.5, 67.5)  # 4 x 52 deg of 1x view: 180 deg
    tilt_deg: float = -8.0           # onto table and counter tops from the 1 m camera
    headings: int = 2                # robot headings per node, 360 / headings apart
    headings_across_path: bool = False  # the first heading across the graph's way through the node (its edges'
                                     # mean axis + 90 degrees), so the seams between the headings' views look along
                                     # the aisle the robot drove, not at the furniture beside it (False: east, in the
                                     # map frame); the paper does not say
    settle_wait_s: float = 0.3       # after the head stops (pan / tilt only)
    focus_wait_base_s: float = 0.6   # after a zoom change: base + per_zoom * zoom
    focus_wait_per_zoom_s: float = 0.1
    rfch_pass_s: float = 0.1         # charged per RFCH scan of one 320x240 image (four objects; 0.07 s measured)
    sift_pass_s: float = 0.35        # charged per SIFT extraction and verification of one frame (0.32 s measured)
    rfch_reference_m: float = 2.0    # range of the RFCH teaching view
    scales_1x: tuple[float, ...] = (1.0, 0.7, 0.5)  # RFCH window scales at 1x (objects up to 2x the taught range)
    scales_zoomed: tuple[float, ...] = (1.0, 0.7, 0.5)  # and in zoomed views (the laser range is a hint)
    far_skip_m: float = 1.0
    occluded_range_m: float = 2.5    # a near laser reading that yields nothing: zoom as if this far
    far_retry: bool = True
    verify_intermediate: bool = True   # SIFT at the intermediate level too, before zooming further
    max_views_per_level: int = 4
    max_views_per_search: int = 8    # frames per pan view, all levels
    camera_forward_m: float = 0.1    # the PTZ mount ahead of the axle
    max_nodes: int = 0               # search at most this many nodes (0: all search nodes)
    laser_track: bool = False        # the estimate from the laser, not the wheels alone (tasks.agents.tour_scans): on
                                     # the tour scans are kept and the live scan registered to them (laser odometry),
                                     # during the search a laser track against them. For a world without its own
                                     # (the search world); the fetch agent runs its own and hands the searcher its pose
    laser_track_every: int = 5       # slices between the tour's laser-odometry fits
    tour_laser_odometry: bool = True  # on the tour, register the live scan to the scans kept so far (off: the scans are
                                     # kept at the wheels' estimate and only loop closures move them)
    tour_closures: bool = False      # with laser_track: on the tour, close loops where the live scan fits scans kept a
                                     # minute or more before, moving the kept scans, the estimate and the graph's nodes
                                     # (TourScans.close_loop, the fetch agent's tour closures)
    tour_closure_every: int = 10     # slices between tries
    wall_heading: bool = False       # on the tour, the heading held to the building's walls (tasks.agents.wall_heading:
                                     # offices are built at right angles; ours). The search world's wheels drifted 1.4
                                     # degrees on multiroom seed 2's tour, leaving its east rooms' map 0.46 m off
    walls: WallHeadingConfig = field(default_factory=WallHeadingConfig)
    second_view: bool = False        # after the search, an object recognised from one node only is looked for again from
                                     # another node, across its ray (ours: the paper triangulates what it happened to see
                                     # twice); see ObjectSearcher._second_view
    second_view_angle_deg: float = 15.0  # ... from a node whose line of sight crosses the ray at this much or more
    second_view_max_m: float = 4.0   # ... and this near the guessed place (1 m at least)
    second_view_ranges: tuple[float, ...] = (1.0, 0.8, 1.25)  # the guessed range times these, in turn, until a node
                                     # qualifies (the match's range errs: 5.5 m for seed 0's can at 4.9)
    fovy_wide_deg: float = 36.0      # the camera's 1x vertical field of view (its data sheet)

    def __post_init__(self) -> None:
        check_config_fields(self, "searcher", positive=("rfch_reference_m", "second_view_angle_deg", "second_view_max_m"),
                            signed=("tilt_deg",), at_least_one=("headings", "max_views_per_level", "max_views_per_search",
                                          "laser_track_every", "tour_closure_every"))


@dataclass
class SearchLog:
    """What the searcher did: views, frames, processing charged, wall time per pass."""

    views: int = 0
    frames: int = 0
    rfch_passes: int = 0
    sift_passes: int = 0
    rfch_wall_s: float = 0.0
    sift_wall_s: float = 0.0
    search_start_t: float = 0.0
    search_end_t: float = 0.0
    nodes_searched: list[int] = field(default_factory=list)
    blocked: int = 0                 # drives to a node the bumper stopped
    second_views: list = field(default_factory=list)  # (object, node looked from or -1 for none, recognised there)
    verifications: list = field(default_factory=list)  # (frame id, object, best matches, needed)
    hypotheses: list = field(default_factory=list)     # (frame id, depth, {object: hypotheses})


def best_verification(views, image: np.ndarray, features) -> tuple[tuple | None, tuple[int, float]]:
    """SIFT verification of one object's taught ``views`` in ``image`` (its ``features``
    extracted once): the recognised (result, view) with the most matches, or None; and the
    most matches any view got with its threshold (for the log)."""
    from ratslam.objects.verify import verify

    best, most = None, (0, 0.0)
    for m in views:
        r = verify(m, image, scene_features=features)
        most = max(most, (r.n_matches, round(r.threshold, 1)))
        if r.recognised and (best is None or r.n_matches > best[0].n_matches):
            best = (r, m)
    return best, most


def _small(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)


class ObjectSearcher:
    """Builds its map on the guide's tour, then searches; see the module docstring.

    ``models``: object name -> list of taught :class:`ObjectModel` views (the first one's RFCH
    model gives hypotheses; a hypothesis is verified against every view's SIFT features).
    ``start_pose``: where the robot is told it starts (its map frame's anchor)."""

    def __init__(self, models: dict, start_pose, config: SearcherConfig | None = None,
                 graph_config: NavGraphConfig | None = None) -> None:
        self.config = config or SearcherConfig()
        self.models = {n: list(v) for n, v in models.items()}
        self.estimate = np.array(start_pose, float)
        self.graph = NavigationGraph(graph_config or NavGraphConfig())
        self.map = ObjectMap()
        self.log = SearchLog()
        self.debug_frames: dict | None = None  # frame id -> image, when a caller wants them
        self.scans = None                      # laser_track: the tour's scans (made at the first motion)
        self.walls = WallHeading(self.config.walls) if self.config.wall_heading else None
        self._touring = False
        self._slices = 0
        self._last_clock = 0.0

    # -- pose and map ----------------------------------------------------------------
    def _integrate(self, motion, world) -> None:
        c = self.config
        if c.laser_track and self.scans is None:
            self.scans = TourScans(TourScansConfig(laser_forward_m=self.graph.config.laser_forward_m),
                                   laser_angles=world.laser_angles)
        n = len(motion.odometry)
        now = float(world.clock)
        for k, (odo, scan) in enumerate(zip(motion.odometry, motion.scans)):
            est = np.array(self.estimate, np.float64)
            advance(est, odo.forward_m, odo.turn_rad, 1.0)  # one reading: its distance and turn (midpoint heading)
            if self.walls is not None and self._touring:
                g = self.graph.config
                est[2] = self.walls.correct(est[2], scan_points(scan, world.laser_angles, g.laser_forward_m, g.max_range_m))
            est[2] = math.remainder(est[2], 2 * math.pi)
            self.estimate = est
            self.graph.update(self.estimate, scan, world.laser_angles)
            if self.scans is not None:
                self._laser_slice(odo, scan, self._last_clock + (k + 1) * (now - self._last_clock) / max(n, 1))
        self._last_clock = now
        tracked = getattr(world, "tracked_pose", None)
        tracked = tracked() if tracked is not None else None
        if tracked is not None:  # a world that tracks the pose by laser (the fetch agent's track_fetch): take it
            self.estimate = np.asarray(tracked, np.float64)

    def _laser_slice(self, odo, scan: np.ndarray, t: float) -> None:
        """``laser_track``: one slice's laser work (the slice's time ``t`` spread over its motion)."""
        c = self.config
        if self._touring:
            self._slices += 1
            if c.tour_laser_odometry and self._slices % c.laser_track_every == 0:
                fix = self.scans.laser_odometry(scan, self.estimate)
                if fix is not None:
                    self.estimate = fix
            self.scans.keep(scan, self.estimate, t)
            if c.tour_closures:
                self.scans.anchor_nodes(self.graph.positions)
                if self._slices % c.tour_closure_every == 0:
                    got = self.scans.close_loop(scan, self.estimate, t)
                    if got is not None:
                        self.estimate, moved = got
                        if moved is not None:
                            self.graph.move_nodes(np.vstack([moved, self.graph.positions[len(moved):]]))
            return
        if self.scans.frozen is None:
            self.scans.start_tracking(self.estimate)
        self.scans.track(odo.forward_m, odo.turn_rad, 1.0, scan, t)
        pose = self.scans.pose()
        if pose is not None:
            self.estimate = pose

    def follow_tour(self, world, waypoints, room_name: str | None = None) -> None:
        """Follow the guide along the tour, building the graph; the guide names the room."""
        self._touring = True
        try:
            self._integrate(world.tour(waypoints), world)
        finally:
            self._touring = False
        if room_name:
            self.graph.name_room(room_name)

    def go_to(self, world, xy) -> bool:
        """Drive to ``xy`` (map frame): along a planned path where the world drives that way
        (``world.drive``, the Fetch env's laser planner), else turn toward it and go straight;
        False when it was stopped short."""
        x, y, th = self.estimate
        dx, dy = xy[0] - x, xy[1] - y
        d = math.hypot(dx, dy)
        if d < 0.05:
            return True
        if getattr(world, "local", None) is not None:
            motion = world.drive(dx * math.cos(th) + dy * math.sin(th), -dx * math.sin(th) + dy * math.cos(th))
            self._integrate(motion, world)
            return not motion.blocked
        self._integrate(world.turn(math.remainder(math.atan2(dy, dx) - th, 2 * math.pi)), world)
        motion = world.forward(d)
        self._integrate(motion, world)
        return not motion.blocked

    def turn_to(self, world, heading: float) -> None:
        """Turn on the spot to ``heading`` (map frame), integrating the turn."""
        self._integrate(world.turn(math.remainder(heading - self.estimate[2], 2 * math.pi)), world)

    def search_nodes(self) -> list[int]:
        """The graph's search nodes; with ``max_nodes``, that many spread over the map (the
        first, then each time the one farthest from those chosen: the paper's four nodes)."""
        nodes = [int(k) for k in self.graph.search_nodes()]
        k_max = self.config.max_nodes
        if not k_max or len(nodes) <= k_max:
            return nodes
        xy = self.graph.positions[nodes]
        chosen = [0]
        gap = np.hypot(*(xy - xy[0]).T)
        while len(chosen) < k_max:
            nxt = int(np.argmax(gap))
            chosen.append(nxt)
            gap = np.minimum(gap, np.hypot(*(xy - xy[nxt]).T))
        return sorted(nodes[i] for i in chosen)

    # -- the search ---------------------------------------------------------------------
    def observe(self, motion, world) -> None:
        """Integrate a motion's odometry into the estimate and feed its scans to the graph
        (for a caller that drives the robot itself)."""
        self._integrate(motion, world)

    def search(self, world, names: list[str] | None = None, nodes=None, until_found: bool = False,
               park: bool = True) -> ObjectMap:
        """Visit every search node (nearest next over the graph) and look around at each.

        Optional: ``nodes`` searches those instead of :meth:`search_nodes`; ``until_found``
        stops once every one of ``names`` has been recognised in this search; ``park=False``
        leaves the head where it last looked (default: back to 0, 0, 1x)."""
        c = self.config
        names = sorted(names or self.models)
        self.log.search_start_t = world.clock
        todo = self.search_nodes() if nodes is None else [int(k) for k in nodes]
        current = self.graph.current
        first = len(self.map.recognitions)
        while todo:
            if until_found and set(names) <= {r.name for r in self.map.recognitions[first:]}:
                break
            lengths = [self.graph.path_length(self.graph.plan(current, k)) if current >= 0 else 0.0 for k in todo]
            node = todo.pop(int(np.argmin(lengths)))
            path = self.graph.plan(current, node) if current >= 0 else np.array([node])
            blocked = False
            for k in path[1:] if len(path) > 1 else path:
                if not self.go_to(world, self.graph.positions[int(k)]):
                    blocked = True
                    break
            if blocked:  # stopped short: search from where it stands, counted in the log
                self.log.blocked += 1
            current = node
            self.log.nodes_searched.append(node)
            found_here: set[str] = set()
            heading0 = self._across_path(node) if c.headings_across_path else 0.0
            for h in range(c.headings):
                self.turn_to(world, heading0 + 2 * math.pi * h / c.headings)
                laser = world.laser()
                for pan in c.pan_angles_deg:
                    left = [n for n in names if n not in found_here]
                    if not left:
                        break
                    found_here |= self.search_view(world, node, pan, laser, left)
                if until_found and set(names) <= found_here:
                    break
        if c.second_view:
            for n in names:
                mine = [r for r in self.map.recognitions[first:] if r.name == n]
                if mine and len({r.node for r in mine}) == 1:
                    self._second_view(world, mine[-1])
        if park:
            world.ptz(0.0, 0.0, 1.0)
        self.log.search_end_t = world.clock
        return self.map

    def second_view_node(self, seen: Recognition, rng: float | None = None) -> tuple[int, np.ndarray] | None:
        """Where to look again at an object recognised once (``seen``), and at what: the object
        is guessed on the ray at the range its match's scale gives (``range_m``), or without one
        ``zoom`` x its close-up's range (the zoom cover zooms until it looks as taught: the can
        seen at 4.9 m at zoom 8 was guessed 2.5 m off; the laser's first hit on the ray, 2.1 m,
        was a nearer desk the camera saw over); of the graph's nodes 1 m to
        ``second_view_max_m`` from that point whose line of sight to it crosses the ray at
        ``second_view_angle_deg`` or more, the nearest along the graph from the current node;
        none for the guess: the same for it times each of ``second_view_ranges`` in turn.
        ``rng`` overrides the guess. (node, point), or None when there is none."""
        g = self.graph
        c = self.config
        if rng is None:
            rng = seen.range_m if math.isfinite(seen.range_m) else self._zoom_range(seen)
        if g.current < 0:
            return None
        along = g.distances_from([g.current])
        ray = np.array([math.cos(seen.bearing), math.sin(seen.bearing)])
        for factor in c.second_view_ranges:   # the guess, then nearer and farther along the ray
            point = np.array([seen.camera_x, seen.camera_y]) + float(np.clip(rng * factor, 0.5, 8.0)) * ray
            d = point - g.positions
            dist = np.hypot(d[:, 0], d[:, 1])
            crossing = np.abs(d[:, 0] * ray[1] - d[:, 1] * ray[0]) / np.maximum(dist, 1e-6)  # sin of the angle
            ok = (dist >= 1.0) & (dist <= c.second_view_max_m) & \
                (crossing >= math.sin(math.radians(c.second_view_angle_deg))) & np.isfinite(along)
            if 0 <= seen.node < len(ok):
                ok[seen.node] = False
            candidates = np.flatnonzero(ok)
            if candidates.size:
                return int(candidates[np.argmin(along[candidates])]), point
        return None

    def _zoom_range(self, seen: Recognition) -> float:
        """``zoom`` x the close-up's range: where the zoom cover put the object (2 m without one)."""
        ref = self.models[seen.name][0].sift_reference_range_m
        return seen.zoom * ref if math.isfinite(ref) else 2.0

    def _second_view(self, world, seen: Recognition) -> bool:
        """``second_view``: for the zoom's guess of the range and then the match's (each
        :meth:`second_view_node`), drive to the node, face the point and search that view
        (RFCH, zoom cover, SIFT), until the object is recognised; True when it was."""
        tried: list[int] = []
        for rng in (self._zoom_range(seen), seen.range_m):
            chosen = self.second_view_node(seen, rng) if math.isfinite(rng) else None
            if chosen is None or chosen[0] in tried:
                continue
            node, point = chosen
            tried.append(node)
            for k in self.graph.plan(self.graph.current, node)[1:]:
                if not self.go_to(world, self.graph.positions[int(k)]):
                    self.log.blocked += 1
                    break
            x, y, _ = self.estimate
            self.turn_to(world, math.atan2(point[1] - y, point[0] - x))
            found = seen.name in self.search_view(world, node, 0.0, world.laser(), [seen.name])
            self.log.second_views.append((seen.name, node, found))
            if found:
                return True
        if not tried:
            self.log.second_views.append((seen.name, -1, False))
        return False

    def _across_path(self, node: int) -> float:
        """The heading across the graph's way through ``node`` (map frame): the mean axis of its
        edges (directions taken modulo 180 degrees) plus 90 degrees; 0 for a node without edges."""
        xy = self.graph.positions
        others = [b if a == node else a for a, b in self.graph.edges if node in (a, b)]
        if not others:
            return 0.0
        d = xy[others] - xy[node]
        angle = np.arctan2(d[:, 1], d[:, 0])
        axis = 0.5 * math.atan2(float(np.sin(2 * angle).sum()), float(np.cos(2 * angle).sum()))
        return axis + math.pi / 2

    # -- one view -----------------------------------------------------------------------
    def _look(self, world, pan: float, tilt: float, zoom: float) -> tuple[np.ndarray, int, np.ndarray]:
        """Aim, wait until stopped and settled (by the data sheet), grab."""
        c = self.config
        before = world.ptz_reading()
        world.ptz(pan, tilt, zoom)
        target_zoom = float(np.clip(zoom, 1.0, 16.0))
        world.wait_stopped()
        wait = c.settle_wait_s
        if not math.isclose(before[2], target_zoom, rel_tol=1e-6):
            wait = max(wait, c.focus_wait_base_s + c.focus_wait_per_zoom_s * target_zoom)
        world.wait(wait)
        image, frame_id = world.grab()
        self.log.frames += 1
        return image, frame_id, world.ptz_reading()

    def _focal_px(self, height: int, zoom: float) -> float:
        half = math.atan(math.tan(math.radians(self.config.fovy_wide_deg) / 2) / zoom)
        return (height / 2) / math.tan(half)

    def _relative_bearing(self, u: float, v: float, shape, reading) -> float:
        """Bearing (rad, robot frame) of the ray through pixel (u, v) at the head's reading."""
        h, w = shape[:2]
        pan, tilt, zoom = (math.radians(reading[0]), math.radians(reading[1]), reading[2])
        f = self._focal_px(h, zoom)
        xr, yu = (u - w / 2) / f, -(v - h / 2) / f
        forward = math.cos(tilt) - yu * math.sin(tilt)
        return pan + math.atan2(-xr, forward)

    def _laser_range(self, world, laser: np.ndarray, rel_bearing: float) -> float:
        if abs(math.remainder(rel_bearing, 2 * math.pi)) > math.pi / 2:
            return float("inf")
        return float(laser[int(np.argmin(np.abs(world.laser_angles - rel_bearing)))])

    def _rfch(self, world, image, names, scale, factors):
        from ratslam.objects import rfch

        small = _small(image)
        chosen = [self.models[n][0] for n in names]
        votes = None
        for f in factors:
            t0 = time.perf_counter()
            more = rfch.scan(small, chosen, window_scale=max(scale * f, 0.5))
            self.log.rfch_wall_s += time.perf_counter() - t0
            self.log.rfch_passes += 1
            world.charge(self.config.rfch_pass_s)
            votes = more if votes is None else rfch.merge_votes(votes, more)
        return (votes, *rfch.pooled_hypotheses(votes))

    def _verify(self, world, image, names, node, reading, frame_id) -> set[str]:
        import cv2

        from ratslam.objects.verify import extract_sift

        t0 = time.perf_counter()
        features = extract_sift(image)
        results = {}
        for n in names:
            results[n], most = best_verification(self.models[n], image, features)
            self.log.verifications.append((frame_id, n, *most))
        self.log.sift_wall_s += time.perf_counter() - t0
        self.log.sift_passes += 1
        world.charge(self.config.sift_pass_s)
        found = set()
        x, y, th = self.estimate
        fwd = self.config.camera_forward_m
        cam_x, cam_y = x + fwd * math.cos(th), y + fwd * math.sin(th)
        for n, best in results.items():
            if best is None:
                continue
            r, m = best
            centre = r.centre_px()
            if r.homography is not None:
                h, w = m.sift_image.shape[:2]
                centre = cv2.perspectiveTransform(np.array([[[w / 2, h / 2]]], np.float64), r.homography)[0, 0]
            rel = self._relative_bearing(float(centre[0]), float(centre[1]), image.shape, reading)
            self.map.add(Recognition(n, node, cam_x, cam_y, math.remainder(th + math.radians(reading[0]), 2 * math.pi),
                                     math.remainder(th + rel, 2 * math.pi), world.clock, int(r.n_matches),
                                     float(reading[2]), frame_id, self._match_range(r, m, image, features, reading)))
            found.add(n)
        return found

    def _match_range(self, result, model, image, features, reading) -> float:
        """The verified object's range from its match's scale (tasks.agents.match_range: the
        homography's at the close-up's centre, or the matches' spread); nan when there is none."""
        from tasks.agents.match_range import verified_scale

        ref = model.sift_reference_range_m
        scale, _ = verified_scale(result, model, image, features)
        if not scale or scale <= 0 or not math.isfinite(ref):
            return math.nan
        return float(reading[2]) * ref / scale * math.cos(math.radians(float(reading[1])))

    def search_view(self, world, node: int, pan0: float, laser: np.ndarray, names: list[str]) -> set[str]:
        """The paper's search from one pan angle: RFCH at 1x, zoom cover by level, SIFT."""
        from ratslam.objects.zoom import ZoomConfig, cell_to_angles, plan_zoom_views, round_robin_views

        c = self.config
        zoom_cfg = ZoomConfig(far_skip_m=c.far_skip_m)
        self.log.views += 1
        found: set[str] = set()
        frames = [0]

        def explore(pan, tilt, zoom, names, depth, range_m, range_floor_m=0.0) -> list:
            image, frame_id, reading = self._look(world, pan, tilt, zoom)
            frames[0] += 1
            if self.debug_frames is not None:
                self.debug_frames[frame_id] = image
            names = [n for n in names if n not in found]
            if not names:
                return []
            if depth >= 2:
                got = self._verify(world, image, names, node, reading, frame_id)
                found.update(got)
                missed = [n for n in names if n not in got]
                ladder = [z for z in zoom_cfg.zoom_ladder if z > zoom * (1 + 1e-9)]
                if depth == 2 and missed and ladder and c.far_retry:
                    return [(0.0, pan, tilt, ladder[0], missed, range_m, range_floor_m)]
                return []
            scale = zoom * c.rfch_reference_m / float(np.clip(range_m, 1.0, 8.0))
            votes, cells, objs, strength = self._rfch(world, image, names, scale, c.scales_zoomed if depth else c.scales_1x)
            self.log.hypotheses.append((frame_id, depth, {n: int(objs.count(n)) for n in names}))
            if len(cells) == 0:
                return []
            first = next(iter(votes.values()))
            grid, cell_px = first.votes.shape, 2.0 * first.cell_px
            rel = [self._relative_bearing((cc[1] + 0.5) * cell_px, (cc[0] + 0.5) * cell_px, image.shape, reading) for cc in cells]
            ranges = np.maximum([self._laser_range(world, laser, b) for b in rel], range_floor_m)
            refs = np.array([self.models[o][0].sift_reference_range_m for o in objs])
            views = plan_zoom_views(cells, objs, ranges, grid, current_zoom=zoom, config=zoom_cfg, reference_ranges_m=refs)
            here = sorted({n for v in views if v.level == "none" for n in v.objects})
            if depth == 1 and c.verify_intermediate:  # large objects often verify here: no far zoom
                here = sorted(set(objs))
            got = self._verify(world, image, here, node, reading, frame_id) if here else set()
            found.update(got)
            vfov = 2 * math.atan(math.tan(math.radians(c.fovy_wide_deg) / 2) / reading[2])
            hfov = 2 * math.atan(math.tan(vfov / 2) * image.shape[1] / image.shape[0])
            out = []
            for v in views:
                missed = [n for n in v.objects if n not in found]
                if not missed:
                    continue
                if v.level == "none" and not (zoom < zoom_cfg.intermediate_zoom and c.occluded_range_m > 0):
                    continue
                dpan, dtilt = cell_to_angles(v.centre_cell, grid, hfov, vfov)
                priority = float(strength[v.hypotheses].max())
                target = (reading[0] + math.degrees(dpan), reading[1] + math.degrees(dtilt))
                if v.level == "none":
                    out.append((priority, *target, zoom_cfg.intermediate_zoom, missed, c.occluded_range_m, c.occluded_range_m))
                    continue
                out.append((priority, *target, v.zoom, missed, float(np.median(ranges[v.hypotheses])), range_floor_m))
            return out

        queue = [(1.0, pan0, c.tilt_deg, 1.0, list(names), c.rfch_reference_m)]
        for depth in range(4):
            upcoming = []
            for item in round_robin_views(queue, c.max_views_per_level if depth else 1):
                if frames[0] >= c.max_views_per_search:
                    break
                upcoming += explore(*item[1:5], depth, *item[5:])
            queue = upcoming
            if not queue:
                break
        return found
