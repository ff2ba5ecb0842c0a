"""Scenario `object-recognition`: the active recognition stack on rendered PTZ images.

Every target object stands where the built-in office places it (on a desk or bench). The
robot is put at 1-6 m from it with a clear line of sight, and the pan-tilt-zoom camera
(640x480 renders; RFCH runs on a 320x240 copy) looks its way. The object is turned in place
so that the camera sees it within ``view_spread_deg`` of the view SIFT was taught from (the
desks leave few free places near a face's normal: at 3 m office_small offered the cup only
50-70 deg and the soda can 50-110 deg off any face that could be taught, where one close-up
of a curved label gets 0-4 matches). Per view the pipeline is the
paper's: RFCH vote matrices of all taught objects at 1x -> hypotheses -> zoom views planned
by the greedy cover from the laser range (intermediate level, RFCH again, far level) ->
SIFT verification of the objects whose hypotheses a view covers; where SIFT fails in a 1x
view that a near laser reading kept from zooming, or at the far level, the search zooms on
once (the low laser often measures a chair or the desk front, nearer than the object). (At the far level RFCH is
not repeated: taught from the small view, its votes on 4-16x close-ups fell below T.) The same views are
rendered with the object hidden to count false recognitions. Objects are taught from
rendered empty / with-object pairs (a close-up at 1 m zoomed until the object fills 70 %
of the image height for SIFT, a 2 m 1x view for RFCH). Recognised bearings from several viewpoints are triangulated.

Measured: hypothesis recall and false hypotheses per image, zoom views of the greedy
against the exact (milp) cover, SIFT true/false positive rates, recognition rate by
distance with and without zoom, false recognitions, triangulation error by number of views.

``run_object_recognition(world, seed, out_dir, params)`` returns a flat metrics dict;
``object_recognition(ctx)`` is the episode-kind adapter for the harness.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

OBJECT_RECOGNITION_PARAMS: dict[str, Any] = {
    "objects": ["rice", "book", "cup", "zip_disks", "soda_can"],
    "distances_m": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
    "viewpoints": 2,  # viewpoints per object and distance
    "view_spread_deg": 45.0,  # test views look within this angle of the taught view
    # Turn each object in place so the camera sees it within view_spread_deg of the taught
    # view, from any free place at the distance. Off: the places themselves lie around the
    # taught direction, and where the furniture leaves none within the spread (office_small
    # at 3 m: cup 50-70 deg, soda can 50-110 deg off any face reachable for teaching) the
    # sector widens to 72 then 108 deg, beyond what one SIFT view of a curved label covers.
    "turn_to_camera": True,
    "viewpoint_samples": 240,  # directions tried per distance when placing all around
    # where SIFT fails in a 1x view that the laser's near reading (<= 1 m: a chair or desk
    # in front at the laser's height, 0.6 m for the cup at 3 m) kept from zooming, zoom on as
    # if the object were at least this far (0 = off)
    "occluded_range_m": 2.5,
    "far_retry": True,  # where SIFT fails at the far level, zoom one ladder step further once
    "far_skip_m": 1.0,  # within this range the far zoom level is skipped (the low laser often
    # measures the desk front, closer than the object: skipping the far level undershot the zoom)
    "ptz_height_m": 1.0,  # camera height above the floor (the robot's head)
    "teach_sift": [1.0, 0.7],  # distance (m), fraction of the image height the close-up fills
    "teach_rfch": [2.0, 1.0],  # distance (m), zoom of the RFCH view
    "triangulation_views": 4,
    "max_views_per_level": 10,
    "max_views_per_search": 30,
    "rfch_study": True,  # colour on/off comparison of the RFCH descriptors
    "rfch_threshold": "calibrated",  # or "paper": T = 0.2 small / 0.25 large only
    "plots": True,
}
QUICK_PARAMS: dict[str, Any] = {"distances_m": [3.0], "viewpoints": 1, "triangulation_views": 3}


@dataclass
class Sighting:
    """A recognition: which object, where the camera was, the bearing, whether it is right."""

    name: str
    camera_xy: tuple[float, float]
    bearing: float
    correct: bool


@dataclass
class ViewLog:
    """What happened in one viewpoint's search."""

    hypotheses: dict[str, int] = field(default_factory=dict)
    true_hypotheses: dict[str, int] = field(default_factory=dict)
    greedy_views: int = 0
    exact_views: int = 0
    sightings: list[Sighting] = field(default_factory=list)
    sift_attempts: list[tuple[str, bool, bool]] = field(default_factory=list)  # (name, present, fired)
    views_rendered: int = 0
    trace: list = field(default_factory=list)  # (depth, zoom, {object: hypotheses})
    sift_detail: list = field(default_factory=list)  # (name, present, matches, threshold, zoom)


class PTZWorld:
    """A built-in office with textured objects and a robot whose PTZ camera can be aimed.

    Built from :func:`sim.world.build_spec`, the simulator's own world (which puts the
    label textures of ``assets/objects/`` on the objects); only the sensors are driven here
    directly, so that the head can be set exactly instead of slewing.
    """

    def __init__(self, plan, ptz_height_m: float, width: int = 640, height: int = 480) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mujoco loads
        import mujoco

        import assets
        from sim.config import LaserConfig, PTZConfig, SensorsConfig, SimConfig
        from sim.dynamics import WorldDynamics
        from sim.occupancy import build_occupancy
        from sim.robot import RobotIds
        from sim.sensors import PTZ, SensorSuite
        from sim.world import WorldIndex, build_spec

        self.mujoco = mujoco
        self.plan = plan
        ptz = PTZConfig(width=width, height=height, height_m=ptz_height_m)
        self.config = SimConfig(sensors=SensorsConfig(forward=None, ptz=ptz, laser=LaserConfig(noise_sigma=0.0)),
                                people=False, door_schedule=False, displace_furniture=False)
        spec, tags = build_spec(plan, self.config)
        catalogue = {e["name"]: e for e in json.loads(assets.path("objects", "objects.json").read_text())["objects"]}
        self.catalogue = catalogue
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.objects = {info[0]: info[1] for kind, info in tags if kind == "object"}
        self.object_mocap = {n: int(self.model.body_mocapid[self.model.body(f"object:{n}").id]) for n in self.objects}
        self.object_body = {n: self.model.body(f"object:{n}").id for n in self.objects}
        self.ids = RobotIds.from_model(self.model)
        self.sensors = SensorSuite(self.model, self.config.sensors)
        WorldDynamics(plan, WorldIndex(), self.config.lighting, False, False).apply(self.model, self.data, 0.0)
        for n, (x, y, z, yaw) in self.objects.items():
            self.data.mocap_pos[self.object_mocap[n]] = (x, y, z)
            self.data.mocap_quat[self.object_mocap[n]] = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))
        self.cam = self.model.camera(PTZ).id
        self.grid = build_occupancy(plan)
        self.width, self.height = width, height
        self.fovy_wide = math.radians(ptz.fovy_wide_deg)
        self.laser_angles = np.linspace(-math.pi / 2, math.pi / 2, self.config.sensors.laser.beams)
        self.robot_xy = (0.0, 0.0)
        self.robot_theta = 0.0

    # -- scene control -----------------------------------------------------------------
    def centre(self, name: str) -> np.ndarray:
        x, y, z, _ = self.objects[name]
        return np.array([x, y, z + self.catalogue[name]["size_m"][2] / 2])

    def hide(self, name: str, hidden: bool = True) -> None:
        x, y, z, _ = self.objects[name]
        self.data.mocap_pos[self.object_mocap[name]] = (x, y, z - 100.0 if hidden else z)

    def turn(self, name: str, yaw: float) -> None:
        """Turn the object in place about its vertical axis (the origin is its base centre)."""
        x, y, z, _ = self.objects[name]
        self.objects[name] = (x, y, z, float(yaw))
        self.data.mocap_quat[self.object_mocap[name]] = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))

    def place_robot(self, x: float, y: float, theta: float) -> None:
        q = self.ids.free_qpos
        self.data.qpos[q : q + 3] = (x, y, self.config.robot.wheel_radius)
        self.data.qpos[q + 3 : q + 7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        self.robot_xy, self.robot_theta = (x, y), theta

    def look(self, pan_deg: float, tilt_deg: float, zoom: float) -> tuple[np.ndarray, np.ndarray]:
        """Render the PTZ image (RGB) and the laser scan with the head set exactly."""
        s = self.sensors.ptz.state
        s.pan = s.target_pan = float(np.clip(pan_deg, -170, 170))
        s.tilt = s.target_tilt = float(np.clip(tilt_deg, -30, 90))
        s.zoom = s.target_zoom = float(np.clip(zoom, 1.0, 16.0))
        self.mujoco.mj_forward(self.model, self.data)
        readings = self.sensors.read(self.data, None)
        return readings.images["ptz"], readings.laser

    # -- camera geometry (valid after look) -------------------------------------------
    def focal_px(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.model.cam_fovy[self.cam]) / 2)

    def project(self, point: np.ndarray) -> tuple[float, float, float]:
        """(u, v, depth) of a world point in the current PTZ image."""
        pos, rot = self.data.cam_xpos[self.cam], self.data.cam_xmat[self.cam].reshape(3, 3)
        x, y, z = rot.T @ (np.asarray(point) - pos)
        f = self.focal_px()
        depth = -z
        if depth <= 1e-6:
            return float("nan"), float("nan"), float(depth)
        return self.width / 2 + f * x / depth, self.height / 2 - f * y / depth, float(depth)

    def pixel_bearing(self, u: float, v: float) -> float:
        """World bearing (rad) of the ray through pixel (u, v)."""
        f = self.focal_px()
        rot = self.data.cam_xmat[self.cam].reshape(3, 3)
        ray = rot @ np.array([(u - self.width / 2) / f, -(v - self.height / 2) / f, -1.0])
        return math.atan2(ray[1], ray[0])

    def camera_xy(self) -> tuple[float, float]:
        p = self.data.cam_xpos[self.cam]
        return float(p[0]), float(p[1])

    def object_box_px(self, name: str) -> tuple[float, float, float, float] | None:
        """Projected (u0, v0, u1, v1) of the object's bounding box, None if behind."""
        x, y, z, yaw = self.objects[name]
        sx, sy, sz = self.catalogue[name]["size_m"]
        c, s = math.cos(yaw), math.sin(yaw)
        pts = []
        for dx in (-sx / 2, sx / 2):
            for dy in (-sy / 2, sy / 2):
                for dz in (0.0, sz):
                    pts.append(self.project((x + c * dx - s * dy, y + s * dx + c * dy, z + dz)))
        pts = np.array(pts)
        if np.any(pts[:, 2] <= 0):
            return None
        return float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max())

    def visible(self, name: str, camera_pos: np.ndarray) -> bool:
        """Clear line of sight from ``camera_pos`` to the object's centre, top and sides."""
        mj = self.mujoco
        x, y, z, _ = self.objects[name]
        h = self.catalogue[name]["size_m"][2]
        geomid = np.zeros(1, np.int32)
        groups = np.array([1, 1, 1, 1, 1, 0], np.uint8)
        for dz in (0.3 * h, 0.6 * h, 0.9 * h):
            target = np.array([x, y, z + dz])
            vec = target - camera_pos
            dist = mj.mj_ray(self.model, self.data, camera_pos, vec / np.linalg.norm(vec), groups, 1, self.ids.body, geomid)
            if dist < 0 or self.model.geom_bodyid[geomid[0]] != self.object_body[name]:
                return False
        return True

    def laser_range(self, laser: np.ndarray, bearing: float) -> float:
        rel = math.atan2(math.sin(bearing - self.robot_theta), math.cos(bearing - self.robot_theta))
        if abs(rel) > math.pi / 2:
            return float("inf")
        return float(laser[int(np.argmin(np.abs(self.laser_angles - rel)))])

    def close(self) -> None:
        self.sensors.close()


def _viewpoints(world: PTZWorld, name: str, distance: float, count: int, rng: np.random.Generator,
                around: float | None = None, spread_deg: float = 60.0, widen: bool = True,
                nearest_first: bool = False, samples: int = 60) -> list[tuple[float, float, float, float]]:
    """(x, y, theta, tilt_deg) robot poses with the camera ``distance`` (+-10 %) from the
    object, free floor under the robot and a clear line of sight, within ``spread_deg`` of
    the direction ``around`` (from the object; default: its front, -y in the object frame),
    widened 1.6x then 2.4x where too few are found (unless ``widen`` is off).
    ``nearest_first`` tries the sampled directions closest to ``around`` first."""
    cx, cy, cz = world.centre(name)
    _, _, _, yaw = world.objects[name]
    if around is None:
        around = yaw - math.pi / 2
    cam_fwd = world.config.sensors.ptz.forward_m
    out = []
    # widen the sector if the floor offers too few places (desks against walls)
    sectors = [spread_deg] + ([w for w in (1.6 * spread_deg, 2.4 * spread_deg) if w <= 180.0] if widen else [])
    angles = np.concatenate([rng.uniform(-w, w, samples) for w in sectors])
    if nearest_first:
        angles = angles[np.argsort(np.abs(angles), kind="stable")]
    for a in around + np.radians(angles):
        r = distance + cam_fwd + float(rng.uniform(-0.1, 0.1)) * distance
        rx, ry = cx + r * math.cos(a), cy + r * math.sin(a)
        if not world.grid.is_free(np.array([rx]), np.array([ry]))[0]:
            continue
        if any(math.hypot(rx - q[0], ry - q[1]) < 0.3 for q in out):
            continue
        theta = math.atan2(cy - ry, cx - rx)
        world.place_robot(rx, ry, theta)
        world.mujoco.mj_forward(world.model, world.data)
        camera = world.data.cam_xpos[world.cam].copy()
        if not world.visible(name, camera):
            continue
        tilt = math.degrees(math.atan2(cz - camera[2], math.hypot(cx - camera[0], cy - camera[1])))
        out.append((rx, ry, theta, tilt))
        if len(out) == count:
            break
    return out


def _small(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)


def teach(world: PTZWorld, name: str, params: dict, seed: int):
    """(ObjectModel, taught direction) from rendered empty / with-object views.

    The close-up is taken at ``teach_sift`` = (distance, fill): zoomed so the object spans
    ``fill`` of the image height; the RFCH view at ``teach_rfch`` = (distance, zoom); where
    the floor does not allow that distance, a farther one with the zoom scaled to keep the
    object's apparent size. The object's faces are tried front, back, then sides, each from
    the free place nearest its normal; the direction from the object to the close-up's
    camera is returned so that test views are placed around the view that was taught (a
    label on a cylinder has no face: 25 deg off the normal in teaching plus 45 deg in the
    test put the cup and the soda can 60-70 deg from what SIFT had learnt).
    """
    from ratslam.objects.rfch import RFCHConfig
    from ratslam.objects.teaching import build_model, segment_object

    rng = np.random.default_rng(seed)
    yaw = world.objects[name][3]
    views, direction = {}, None
    height_m = world.catalogue[name]["size_m"][2]
    f1 = (world.height / 2) / math.tan(world.fovy_wide / 2)
    reference = float("nan")
    for key, small in (("teach_sift", False), ("teach_rfch", True)):
        distance0, zoom0 = params[key]
        if not small:  # zoom that makes the object span the wanted fraction of the image
            zoom0 = float(np.clip(zoom0 * world.height * distance0 / (f1 * height_m), 1.0, 16.0))
        found = None
        faces = [direction] if direction is not None else [yaw - math.pi / 2 + k * math.pi / 2 for k in (0, 2, 1, 3)]
        for distance in (distance0, 1.25 * distance0, 1.5 * distance0, 2.0 * distance0):
            for face in faces:
                poses = _viewpoints(world, name, distance, 1, rng, around=face, spread_deg=25.0, nearest_first=bool(params.get("teach_nearest_normal", False)))
                if poses:
                    found = (poses[0], face, zoom0 * distance / distance0)
                    break
            if found:
                break
        if found is None:
            return None, None
        (x, y, th, tilt), direction, zoom = found
        if direction is not None and not small:  # centre the test views on the taught view itself
            cx, cy, _ = world.centre(name)
            direction = math.atan2(y - cy, x - cx)
        if not small:
            reference = math.hypot(x - world.centre(name)[0], y - world.centre(name)[1]) / zoom
        world.place_robot(x, y, th)
        with_obj, _ = world.look(0.0, tilt, zoom)
        world.hide(name)
        empty, _ = world.look(0.0, tilt, zoom)
        world.hide(name, False)
        if small:
            with_obj, empty = _small(with_obj), _small(empty)
        seg = segment_object(empty, with_obj)
        views[key] = (with_obj, seg.mask)
        views["empty_rfch" if small else "empty_sift"] = empty
    if int(views["teach_rfch"][1].sum()) < RFCHConfig().n_clusters:
        return None, None  # the object shows too few pixels in the small view (a book's spine) to learn its colours
    size_class = world.catalogue[name]["rfch_class"]
    model = build_model(name, size_class, views["teach_rfch"][0], views["teach_rfch"][1],
                        views["teach_sift"][0], views["teach_sift"][1], seed=seed,
                        sift_reference_range_m=reference)
    if world.catalogue[name].get("shape") == "cylinder":  # curved label: cylinder verification model
        from dataclasses import replace as _replace_surface

        model = _replace_surface(model, surface="cylinder")
    if params.get("rfch_threshold", "calibrated") == "calibrated":  # above the empty view's votes
        from dataclasses import replace as _replace

        from ratslam.objects.rfch import background_threshold

        # the 1x empty view at the taught scale, and the zoomed close-up's empty view at its scale
        rows = np.flatnonzero(views["teach_rfch"][1].any(axis=1))
        close_rows = np.flatnonzero(views["teach_sift"][1].any(axis=1))
        close_scale = (close_rows[-1] - close_rows[0] + 1) / 2.0 / (rows[-1] - rows[0] + 1)
        threshold = max(background_threshold(model, [views["empty_rfch"]]),
                        background_threshold(model, [_small(views["empty_sift"])], window_scale=float(close_scale)))
        model = _replace(model, rfch_threshold=threshold)
    return model, direction


def _located(world: PTZWorld, name: str, verification, model, present: bool) -> bool:
    """Whether a verification points at the object's true place in the current view: the
    median of its matched scene points inside the object's projected box (plus a margin)."""
    if not present or verification.scene_points.size == 0:
        return False
    u, v = np.median(verification.scene_points, axis=0)
    box = world.object_box_px(name)
    if box is None:
        return False
    margin = max(20.0, 0.25 * (box[3] - box[1]))
    return box[0] - margin <= u <= box[2] + margin and box[1] - margin <= v <= box[3] + margin


def _present(world: PTZWorld, name: str, hidden: set[str]) -> bool:
    """The object is in the current view: at least 10 % of its projected box is in frame."""
    if name in hidden:
        return False
    box = world.object_box_px(name)
    if box is None:
        return False
    area = max(box[2] - box[0], 1e-6) * max(box[3] - box[1], 1e-6)
    w = max(0.0, min(box[2], world.width) - max(box[0], 0.0))
    h = max(0.0, min(box[3], world.height) - max(box[1], 0.0))
    return w * h >= 0.1 * area


def search_view(world: PTZWorld, models: dict, pose, hidden: set[str], params: dict, log: ViewLog,
                record: dict | None = None, names: list[str] | None = None) -> None:
    """The paper's search from one pose: RFCH at 1x, zoom cover by level, SIFT verification
    (for ``names``, default all models; hypotheses of all of them combined)."""
    from ratslam.objects import rfch
    from ratslam.objects.verify import extract_sift, verify
    from ratslam.objects.zoom import ZoomConfig, cell_to_angles, coverage, exact_cover, plan_zoom_views, round_robin_views

    zoom_cfg = ZoomConfig(far_skip_m=float(params["far_skip_m"]))
    x, y, th, tilt = pose
    world.place_robot(x, y, th)
    cap = int(params["max_views_per_level"])
    rfch_distance = params["teach_rfch"][0]

    def rfch_hypotheses(image, names, zoom, multiscale=False):
        small = _small(image)
        chosen = [models[n] for n in names]
        votes = rfch.scan(small, chosen, window_scale=zoom)
        if multiscale:  # the laser range is only a hint of the object's range: try smaller windows too
            for factor in (0.7, 0.5):
                more = rfch.scan(small, chosen, window_scale=max(zoom * factor, 0.5))
                votes = rfch.merge_votes(votes, more)
        return (votes, *rfch.pooled_hypotheses(votes))

    def verify_here(image, names) -> set[str]:
        features = extract_sift(image)
        found = set()
        for n in names:
            result = verify(models[n], image, scene_features=features)
            present = _present(world, n, hidden)
            log.sift_attempts.append((n, present, result.recognised))
            log.sift_detail.append((n, present, result.n_matches, round(result.threshold, 1), round(world.sensors.ptz.state.zoom, 2)))
            if params.get("debug_dir") and params.get("debug_all"):
                import cv2

                tag = f"{n}_{len(log.sift_detail)}_{result.n_matches}"
                cv2.imwrite(str(Path(params["debug_dir"]) / f"sift_{tag}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            if result.recognised:
                found.add(n)
                correct = _located(world, n, result, models[n], present)
                if not correct and params.get("debug_dir"):
                    import cv2

                    canvas = cv2.cvtColor(image, cv2.COLOR_RGB2BGR).copy()
                    box = world.object_box_px(n)
                    if box is not None:
                        cv2.rectangle(canvas, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), (0, 255, 0), 2)
                    for px, py in result.scene_points:
                        cv2.circle(canvas, (int(px), int(py)), 3, (0, 0, 255), -1)
                    cv2.imwrite(str(Path(params["debug_dir"]) / f"false_{n}_{len(log.sift_detail)}.png"), canvas)
                centre = result.centre_px()
                import cv2

                if result.homography is not None:
                    h, w = models[n].sift_image.shape[:2]
                    centre = cv2.perspectiveTransform(np.array([[[w / 2, h / 2]]], np.float64), result.homography)[0, 0]
                log.sightings.append(Sighting(n, world.camera_xy(), world.pixel_bearing(*centre), correct))
        return found

    def explore(pan, tilt_deg, zoom, names, depth, range_m, range_floor_m=0.0) -> list:
        """One view: RFCH, verification of what needs no more zoom, the next views."""
        image, laser = world.look(pan, tilt_deg, zoom)
        log.views_rendered += 1
        if depth >= 2:  # the far level: RFCH confirmed these at the intermediate level; verify
            log.trace.append((depth, round(zoom, 2), None, {n: None for n in names}, {}))
            missed = [n for n in names if n not in verify_here(image, names)]
            ladder = [z for z in zoom_cfg.zoom_ladder if z > zoom * (1 + 1e-9)]
            if depth == 2 and missed and ladder and params["far_retry"]:
                # the laser measured the desk front, nearer than the object: one step closer
                return [(0.0, pan, tilt_deg, ladder[0], missed, range_m, range_floor_m)]
            return []
        # RFCH windows sized for the object at this zoom and (laser) range; 1x scan: taught range
        scale = zoom * rfch_distance / float(np.clip(range_m, 1.0, 8.0))
        votes, cells, objs, strength = rfch_hypotheses(image, names, scale, multiscale=depth > 0)
        log.trace.append((depth, round(zoom, 2), round(scale, 2), {n: int(len(vm.hypotheses())) for n, vm in votes.items()},
                          {n: round(float(vm.votes.max()), 2) for n, vm in votes.items()}))
        if depth == 0:
            for n, vm in votes.items():
                hyps = vm.hypotheses()
                log.hypotheses[n] = len(hyps)
                box = world.object_box_px(n) if n not in hidden else None
                if box is not None and len(hyps):
                    centres = vm.cell_centres_px(hyps) * 2.0  # 320x240 cells -> 640x480 pixels
                    pad = vm.cell_px * 2.0
                    inside = (centres[:, 0] >= box[0] - pad) & (centres[:, 0] <= box[2] + pad) & \
                             (centres[:, 1] >= box[1] - pad) & (centres[:, 1] <= box[3] + pad)
                    log.true_hypotheses[n] = int(inside.sum())
                else:
                    log.true_hypotheses[n] = 0
            if record is not None:
                record.update(image=image, votes={n: vm.votes for n, vm in votes.items()}, cells=cells, objects=objs)
        if len(cells) == 0:
            return []
        first = next(iter(votes.values()))
        grid, cell_px = first.votes.shape, 2.0 * first.cell_px
        bearings = [world.pixel_bearing((c[1] + 0.5) * cell_px, (c[0] + 0.5) * cell_px) for c in cells]
        ranges = np.maximum([world.laser_range(laser, b) for b in bearings], range_floor_m)
        if depth >= 2:  # 1x -> intermediate -> far: verify at the far level
            ranges = np.zeros_like(ranges)
        refs = np.array([models[o].sift_reference_range_m for o in objs])
        views = plan_zoom_views(cells, objs, ranges, grid, current_zoom=zoom, config=zoom_cfg, reference_ranges_m=refs)
        if depth == 0:
            log.greedy_views = sum(v.level != "none" for v in views)
            for level_zoom in sorted({v.zoom for v in views if v.level != "none"}):
                members = np.concatenate([v.hypotheses for v in views if v.zoom == level_zoom])
                cov = coverage(cells[members], grid, level_zoom / zoom, zoom_cfg.margin_cells)
                log.exact_views += len(exact_cover(cov))
            if record is not None:
                record["views"] = views
        here = sorted({n for v in views if v.level == "none" for n in v.objects})
        found = verify_here(image, here) if here else set()
        vfov = math.radians(world.model.cam_fovy[world.cam])
        hfov = 2 * math.atan(math.tan(vfov / 2) * world.width / world.height)
        out = []
        floor = float(params["occluded_range_m"])
        for v in views:
            missed = [n for n in v.objects if n not in found]
            if v.level == "none" and not (zoom < zoom_cfg.intermediate_zoom and missed and floor > 0):
                continue
            dpan, dtilt = cell_to_angles(v.centre_cell, grid, hfov, vfov)
            priority = float(strength[v.hypotheses].max())
            if v.level == "none":  # the laser saw something near at its height, yet SIFT found nothing
                # at 1x: the near reading is taken as an occluder and the next levels assume at least ``floor``
                out.append((priority, pan + math.degrees(dpan), tilt_deg + math.degrees(dtilt), zoom_cfg.intermediate_zoom,
                            missed, floor, floor))
                continue
            out.append((priority, pan + math.degrees(dpan), tilt_deg + math.degrees(dtilt), v.zoom, list(v.objects),
                        float(np.median(ranges[v.hypotheses])), range_floor_m))
        return out

    # breadth first, level by level
    queue = [(1.0, 0.0, tilt, 1.0, sorted(names or models), rfch_distance)]
    for depth in range(4):
        upcoming = []
        for item in round_robin_views(queue, cap if depth else 1):
            if log.views_rendered >= int(params["max_views_per_search"]):
                break
            upcoming += explore(*item[1:5], depth, *item[5:])
        queue = upcoming
        if not queue:
            break


def run_object_recognition(world_name, seed: int, out_dir: str | os.PathLike | None = None,
                           params: dict | None = None) -> dict:
    """Run the measurement; returns a flat metrics dict (see the module docstring)."""
    from ratslam.objects.triangulate import BearingObservation, Triangulation, triangulate
    from ratslam.objects.verify import verify
    from sim.floorplan import FloorPlan, load_floorplan

    p = dict(OBJECT_RECOGNITION_PARAMS)
    p.update(params or {})
    plan = world_name if isinstance(world_name, FloorPlan) else load_floorplan(world_name)
    rng = np.random.default_rng(seed)
    t_start = time.perf_counter()
    world = PTZWorld(plan, float(p["ptz_height_m"]))
    try:
        names = [n for n in p["objects"] if n in world.objects]
        models, faces = {}, {}
        for i, n in enumerate(names):
            m, face = teach(world, n, p, seed * 100 + i)
            if m is not None:
                models[n], faces[n] = m, face
        distances = [float(d) for d in p["distances_m"]]
        per = {}  # (name, distance) -> list of dicts
        false_recognitions = 0
        false_log: list[dict] = []
        sift = {"tp": 0, "pos": 0, "fp": 0, "neg": 0}
        hyp_stats = {"recall": [], "false": []}
        recall_by_distance: dict[float, list[float]] = {}
        zoom_stats = {"greedy": [], "exact": []}
        sightings: dict[str, list[Sighting]] = {n: [] for n in models}
        record: dict = {}
        for n in models:
            for d in distances:
                spread = float(p["view_spread_deg"])
                yaw0 = world.objects[n][3]
                if p["turn_to_camera"]:  # any free place; the object turned to show the taught view
                    poses = _viewpoints(world, n, d, int(p["viewpoints"]), rng, around=faces[n], spread_deg=180.0,
                                        widen=False, samples=int(p["viewpoint_samples"]))
                else:
                    poses = _viewpoints(world, n, d, int(p["viewpoints"]), rng, around=faces[n], spread_deg=spread)
                for k, pose in enumerate(poses):
                    cx, cy, _ = world.centre(n)
                    camera_dir = math.atan2(pose[1] - cy, pose[0] - cx)
                    if p["turn_to_camera"]:
                        offset = math.radians(float(rng.uniform(-spread, spread)))
                        world.turn(n, yaw0 + camera_dir - offset - faces[n])
                    view_angle = abs(math.degrees(math.remainder(camera_dir - (faces[n] + world.objects[n][3] - yaw0), 2 * math.pi)))
                    log = ViewLog()
                    rec = record if (not record and abs(d - 3.0) < 1e-6) else None
                    search_view(world, models, pose, set(), p, log, rec)
                    recognised = any(s.name == n and s.correct for s in log.sightings)
                    false_recognitions += sum(not s.correct for s in log.sightings)
                    false_log += [{"scene": n, "distance": d, "object": s.name, "hidden": False} for s in log.sightings if not s.correct]
                    sightings[n] += [s for s in log.sightings if s.name == n and s.correct and 1.5 <= d <= 4.5]
                    for name_, present, fired in log.sift_attempts:
                        if present:
                            sift["pos"] += 1
                            sift["tp"] += int(fired)
                        else:
                            sift["neg"] += 1
                            sift["fp"] += int(fired)
                    hyp_stats["recall"].append(float(log.true_hypotheses.get(n, 0) > 0))
                    recall_by_distance.setdefault(d, []).append(hyp_stats["recall"][-1])
                    hyp_stats["false"].append(sum(log.hypotheses.get(m, 0) - log.true_hypotheses.get(m, 0) for m in models))
                    zoom_stats["greedy"].append(log.greedy_views)
                    zoom_stats["exact"].append(log.exact_views)
                    # without zoom: SIFT on the 1x view only
                    world.place_robot(*pose[:3])
                    image, _ = world.look(0.0, pose[3], 1.0)
                    direct = verify(models[n], image)
                    nozoom = bool(direct.recognised and _located(world, n, direct, models[n], True))
                    # the same pose with the object hidden
                    world.hide(n)
                    hidden_log = ViewLog()
                    search_view(world, models, pose, {n}, p, hidden_log, names=[n])
                    world.hide(n, False)
                    false_recognitions += sum(s.name == n or not s.correct for s in hidden_log.sightings)
                    false_log += [{"scene": n, "distance": d, "object": s.name, "hidden": True} for s in hidden_log.sightings]
                    for name_, present, fired in hidden_log.sift_attempts:
                        if not present:
                            sift["neg"] += 1
                            sift["fp"] += int(fired)
                    per.setdefault((n, d), []).append({"zoom": recognised, "nozoom": nozoom, "views": log.views_rendered,
                                                       "angle": view_angle})
                    world.turn(n, yaw0)
        metrics: dict[str, float] = {}
        for d in distances:
            rows = [r for n in models for r in per.get((n, d), [])]
            if rows:
                tag = f"{d:g}m"
                metrics[f"recognition_rate_{tag}_zoom"] = float(np.mean([r["zoom"] for r in rows]))
                metrics[f"recognition_rate_{tag}_nozoom"] = float(np.mean([r["nozoom"] for r in rows]))
                metrics[f"hypothesis_recall_{tag}"] = float(np.mean(recall_by_distance[d]))  # an RFCH hypothesis on the object at 1x
        metrics["recognition_rate_3m_zoom"] = metrics.get("recognition_rate_3m_zoom", float("nan"))
        for n in models:
            rows = per.get((n, 3.0), [])
            if rows:
                metrics[f"recognition_rate_3m_zoom_{n}"] = float(np.mean([r["zoom"] for r in rows]))
        angles = [r["angle"] for rows in per.values() for r in rows]
        if angles:  # how far from the taught view the test views looked
            metrics["view_angle_from_taught_deg_mean"] = float(np.mean(angles))
            metrics["view_angle_from_taught_deg_max"] = float(np.max(angles))
        metrics["false_recognitions"] = float(false_recognitions)
        metrics["false_recognitions_hidden"] = float(sum(f["hidden"] for f in false_log))
        metrics["searches"] = float(sum(len(v) for v in per.values()))
        if out_dir is not None:
            from benchmarks.harness.fileio import write_json_atomic

            Path(out_dir).mkdir(parents=True, exist_ok=True)
            write_json_atomic(Path(out_dir) / "false_recognitions.json", false_log)
        metrics["hypothesis_recall"] = float(np.mean(hyp_stats["recall"])) if hyp_stats["recall"] else float("nan")
        metrics["false_hypotheses_per_image"] = float(np.mean(hyp_stats["false"])) if hyp_stats["false"] else float("nan")
        metrics["zoom_views_greedy_mean"] = float(np.mean(zoom_stats["greedy"])) if zoom_stats["greedy"] else float("nan")
        metrics["zoom_views_exact_mean"] = float(np.mean(zoom_stats["exact"])) if zoom_stats["exact"] else float("nan")
        metrics["sift_tp_rate"] = sift["tp"] / sift["pos"] if sift["pos"] else float("nan")
        metrics["sift_fp_rate"] = sift["fp"] / sift["neg"] if sift["neg"] else float("nan")
        metrics["objects_taught"] = float(len(models))
        # triangulation from extra viewpoints at 2-4 m around each object
        errors: dict[int, list[float]] = {}
        max_views = int(p["triangulation_views"])
        for n in models:
            found = list(sightings[n])
            tries = 0
            while len({s.camera_xy for s in found}) < max_views and tries < 3:
                tries += 1
                for pose in _viewpoints(world, n, float(rng.uniform(2.0, 4.0)), max_views, rng, around=faces[n],
                                        spread_deg=float(p["view_spread_deg"])):
                    log = ViewLog()
                    search_view(world, models, pose, set(), p, log)
                    found += [s for s in log.sightings if s.name == n and s.correct]
            by_camera = {}
            for s in found:
                by_camera.setdefault(s.camera_xy, s)
            obs = [BearingObservation(s.camera_xy[0], s.camera_xy[1], s.bearing) for s in by_camera.values()]
            truth = world.centre(n)[:2]
            for k in range(2, min(max_views, len(obs)) + 1):
                est = triangulate(obs[:k])
                if isinstance(est, Triangulation):
                    errors.setdefault(k, []).append(float(np.linalg.norm(est.position - truth)))
        for k, errs in sorted(errors.items()):
            metrics[f"triangulation_error_{k}views_m"] = float(np.median(errs))
        metrics["triangulation_error_m"] = metrics.get("triangulation_error_3views_m", float("nan"))
        if p.get("rfch_study"):
            metrics.update(rfch_study(world, models, faces, rng))
        metrics["runtime_s"] = time.perf_counter() - t_start
        if out_dir is not None and p.get("plots") and record:
            plot_figures(record, models, Path(out_dir))
        return metrics
    finally:
        world.close()


def rfch_study(world: PTZWorld, models: dict, faces: dict, rng: np.random.Generator, distances=(2.0, 3.0, 4.0)) -> dict:
    """RFCH descriptors with and without normalised colour on rendered 1x views.

    Both variants are taught from the same RFCH views; per object and distance one view.
    Reports hypothesis recall, false hypotheses per image and how often the best window on
    the object beats the best window elsewhere.
    """
    from ratslam.objects import rfch
    from ratslam.objects.teaching import build_model

    scenes = []
    for n in models:
        for d in distances:
            for pose in _viewpoints(world, n, d, 1, rng, around=faces[n]):
                world.place_robot(*pose[:3])
                img, _ = world.look(0.0, pose[3], 1.0)
                scenes.append((n, _small(img), np.array(world.object_box_px(n)) / 2))
    out = {}
    for tag, cfg in (("colour", rfch.RFCHConfig()), ("nocolour", rfch.RFCHConfig(use_colour=False))):
        variants = {n: build_model(n, m.size_class, m.rfch_image, m.rfch_mask, m.sift_image, m.sift_mask, rfch_config=cfg)
                    for n, m in models.items()}
        recall, false, beats = [], [], []
        for n, img, box in scenes:
            vm = rfch.scan(img, [variants[n]], cfg)[n]
            rows, cols = np.mgrid[0 : vm.votes.shape[0], 0 : vm.votes.shape[1]]
            cx, cy = (cols + 0.5) * vm.cell_px, (rows + 0.5) * vm.cell_px
            pad = vm.cell_px
            inside = (cx >= box[0] - pad) & (cx <= box[2] + pad) & (cy >= box[1] - pad) & (cy <= box[3] + pad)
            v = vm.votes
            recall.append(float((v[inside] > vm.threshold).any()) if inside.any() else 0.0)
            false.append(float((v[~inside] > vm.threshold).sum()))
            beats.append(float(inside.any() and v[inside].max() > v[~inside].max()))
        out[f"rfch_{tag}_recall"] = float(np.mean(recall)) if recall else float("nan")
        out[f"rfch_{tag}_false_hypotheses"] = float(np.mean(false)) if false else float("nan")
        out[f"rfch_{tag}_true_beats_false"] = float(np.mean(beats)) if beats else float("nan")
    out["rfch_study_views"] = float(len(scenes))
    return out


def plot_figures(record: dict, models: dict, out_dir: Path) -> list[Path]:
    """Fig. 4 (vote matrices over the image) and Fig. 5 (zoom locations over hypotheses)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    image = record["image"]
    names = list(record["votes"])
    paths = []
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    axes = axes.ravel()
    axes[0].imshow(image)
    axes[0].set_title("PTZ view (1x)")
    for ax, n in zip(axes[1:], names[:5]):
        ax.imshow(image, alpha=0.5)
        h, w = image.shape[:2]
        ax.imshow(record["votes"][n], cmap="gray", vmin=0, vmax=max(0.3, float(record["votes"][n].max())),
                  extent=(0, w, h, 0), alpha=0.7)
        ax.set_title(f"{n} (T={models[n].rfch_threshold})")
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    path = out_dir / "vote_matrices.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    paths.append(path)
    if record.get("views") is not None:
        fig, ax = plt.subplots(figsize=(8, 6))
        ax.imshow(image)
        cells = record["cells"]
        h, w = image.shape[:2]
        grid = next(iter(record["votes"].values())).shape
        cw, ch = w / grid[1], h / grid[0]
        for (r, c), n in zip(cells, record["objects"]):
            ax.add_patch(plt.Rectangle((c * cw, r * ch), cw, ch, fill=False, color="yellow", lw=1))
        for v in record["views"]:
            if v.level == "none":
                continue
            r, c = v.centre_cell
            ax.plot((c + 0.5) * cw, (r + 0.5) * ch, "rx", ms=12, mew=2)
            vw, vh = w / v.relative_zoom, h / v.relative_zoom
            ax.add_patch(plt.Rectangle(((c + 0.5) * cw - vw / 2, (r + 0.5) * ch - vh / 2), vw, vh, fill=False, color="red", lw=1, ls="--"))
        ax.set_title(f"{len(cells)} hypotheses, {sum(v.level != 'none' for v in record['views'])} zoom views (greedy)")
        ax.axis("off")
        path = out_dir / "zoom_locations.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        paths.append(path)
    return paths


def object_recognition(ctx) -> dict:
    """Episode-kind adapter: ``ctx.scenario.world``, ``ctx.seed``, ``ctx.out_dir``, ``ctx.params``."""
    return run_object_recognition(ctx.scenario.world, ctx.seed, ctx.out_dir, dict(ctx.params))


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="Measure the object recognition stack on rendered PTZ images.")
    parser.add_argument("--world", default="office_small")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="3 m only, one viewpoint per object")
    parser.add_argument("--out", default=None, help="folder for the plots and metrics.json")
    parser.add_argument("--debug", action="store_true", help="save images of false recognitions into --out")
    args = parser.parse_args(argv)
    params = dict(QUICK_PARAMS) if args.quick else {}
    if args.debug and args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        params["debug_dir"] = args.out
    metrics = run_object_recognition(args.world, args.seed, args.out, params)
    for k, v in metrics.items():
        print(f"{k:40s} {v:.4g}")
    if args.out:
        from benchmarks.harness.fileio import write_json_atomic

        write_json_atomic(Path(args.out) / "metrics.json", metrics)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
