"""The robot's exteroceptive sensors: forward, panoramic and pan-tilt-zoom cameras, laser, sonar.

All cameras of one frame are drawn into viewports of ONE offscreen buffer and read back
with one ``mjr_readPixels`` (software EGL pays per pass and per read-back). The panorama
comes from four 90 degree cameras, unwrapped by a precomputed ``cv2.remap`` into columns
equiangular in azimuth and rows equiangular in elevation, so rotating the robot by 90
degrees shifts the strip by exactly ``width / 4`` columns. Laser and sonar cast all their
rays with one ``mj_multiRay`` each. The pan-tilt-zoom head slews at finite rates and then
needs a settle and focus time (:class:`PTZTiming`); its frames are blurred until then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import mujoco
import numpy as np

from sim.config import LightingConfig, PanoramaConfig, PTZConfig, SensorsConfig
from sim.errors import ConfigError
from sim.rendering import MultiViewRenderer, View, apply_render_settings
from sim.robot import ROBOT_GROUP

FORWARD = "forward"
PANORAMA = "panorama"
PTZ = "ptz"
LASER_SITE = "laser"
SONAR_SITE = "sonar"
RAY_GROUPS = np.array([0, 1, 0, 1, 0, 0], np.uint8)  # dynamic bodies and static colliders


def _look_quat(yaw: float, pitch: float) -> np.ndarray:
    """Quaternion of a MuJoCo camera (looks along -z, y up) aimed at yaw, pitch in the parent frame."""
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    forward = np.array([cp * cy, cp * sy, sp])
    right = np.array([sy, -cy, 0.0])
    up = np.cross(right, forward)
    mat = np.column_stack([right, up, -forward])  # camera x, y, z axes in the parent frame
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.reshape(-1))
    return quat


@dataclass(frozen=True)
class PanoramaGeometry:
    """Source-camera size and field of view of a panorama, derived from its config."""

    cam_width: int
    cam_height: int
    fovy_deg: float

    @staticmethod
    def of(cfg: PanoramaConfig) -> "PanoramaGeometry":
        if cfg.width % 8 or cfg.width <= 0 or cfg.height <= 0:
            raise ConfigError("panorama width must be a positive multiple of 8", field="panorama.width", value=cfg.width)
        e_lo, e_hi = math.radians(cfg.elevation_min_deg), math.radians(cfg.elevation_max_deg)
        if not (-math.pi / 2 < e_lo < e_hi < math.pi / 2) or max(abs(e_lo), abs(e_hi)) > math.radians(60):
            raise ConfigError("elevation range must lie within -60..60 deg", field="panorama.elevation_max_deg", value=(cfg.elevation_min_deg, cfg.elevation_max_deg))
        # pixels per radian at the image centre: enough for both strip directions
        focal = cfg.oversample * max(cfg.width / (2 * math.pi), cfg.height / (e_hi - e_lo))
        cam_w = max(8, int(math.ceil(2 * focal)))
        need = math.sqrt(2.0) * max(math.tan(abs(e_lo)), math.tan(abs(e_hi)))  # at +-45 deg azimuth
        cam_h = int(math.ceil(cam_w * need)) + 2
        return PanoramaGeometry(cam_w, cam_h, math.degrees(2 * math.atan(cam_h / cam_w)))


def panorama_maps(cfg: PanoramaConfig, geo: PanoramaGeometry, x_offsets: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps from the buffer (four cameras side by side) to the equiangular strip."""
    w, h = cfg.width, cfg.height
    u = np.arange(w) + 0.5
    bearing = math.pi - 2 * math.pi * u / w  # CCW from forward; column 0 looks back
    cam = np.round(bearing / (math.pi / 2)).astype(int) % 4
    local = bearing - cam * (math.pi / 2)
    local = (local + math.pi) % (2 * math.pi) - math.pi  # within +-45 deg
    e_hi, e_lo = math.radians(cfg.elevation_max_deg), math.radians(cfg.elevation_min_deg)
    elev = e_hi - (e_hi - e_lo) * (np.arange(h) + 0.5) / h
    f = geo.cam_width / 2.0  # horizontal fov is exactly 90 deg
    col = geo.cam_width / 2.0 - 0.5 - f * np.tan(local)
    col = np.clip(col, 0.0, geo.cam_width - 1.0)
    row = geo.cam_height / 2.0 - 0.5 - f * np.tan(elev)[:, None] / np.cos(local)[None, :]
    offsets = np.asarray(x_offsets, float)[cam]
    map_x = np.broadcast_to(offsets + col, (h, w)).astype(np.float32)
    map_y = np.clip(row, 0.0, geo.cam_height - 1.0).astype(np.float32)
    return np.ascontiguousarray(map_x), np.ascontiguousarray(map_y)


def add_sensor_mounts(spec: mujoco.MjSpec, body: mujoco.MjsBody, sensors: SensorsConfig, wheel_radius: float) -> None:
    """Add the cameras and ray sites of ``sensors`` to the robot body, and size the buffer."""
    z0 = -wheel_radius  # body frame sits at axle height
    if sensors.forward is not None:
        c = sensors.forward
        body.add_camera(name=FORWARD, pos=[c.forward_m, 0, z0 + c.height_m], quat=_look_quat(0.0, math.radians(c.pitch_deg)), fovy=c.fovy_deg)
    if sensors.panorama is not None:
        p = sensors.panorama
        geo = PanoramaGeometry.of(p)
        for k in range(4):
            body.add_camera(name=f"{PANORAMA}_{k}", pos=[0, 0, z0 + p.height_m], quat=_look_quat(k * math.pi / 2, 0.0), fovy=geo.fovy_deg)
    if sensors.ptz is not None:
        z = sensors.ptz
        body.add_camera(name=PTZ, pos=[z.forward_m, 0, z0 + z.height_m], quat=_look_quat(0.0, 0.0), fovy=z.fovy_wide_deg)
    if sensors.laser is not None:
        body.add_site(name=LASER_SITE, pos=[sensors.laser.forward_m, 0, z0 + sensors.laser.height_m], group=ROBOT_GROUP)
    if sensors.sonar is not None:
        body.add_site(name=SONAR_SITE, pos=[0.1, 0, z0 + sensors.sonar.height_m], group=ROBOT_GROUP)
    width, height = buffer_layout(sensors)[1:]
    apply_render_settings(spec, width, height)


def buffer_layout(sensors: SensorsConfig) -> tuple[list[tuple[str, int, int, int]], int, int]:
    """Viewports (camera name, x offset, width, height) side by side, and the buffer size."""
    items: list[tuple[str, int, int]] = []
    if sensors.forward is not None:
        items.append((FORWARD, sensors.forward.width, sensors.forward.height))
    if sensors.panorama is not None:
        geo = PanoramaGeometry.of(sensors.panorama)
        items += [(f"{PANORAMA}_{k}", geo.cam_width, geo.cam_height) for k in range(4)]
    if sensors.ptz is not None:
        items.append((PTZ, sensors.ptz.width, sensors.ptz.height))
    layout, x = [], 0
    for name, w, h in items:
        layout.append((name, x, w, h))
        x += w
    return layout, max(x, 1), max([h for _, _, h in items], default=1)


@dataclass
class PTZState:
    """Where the pan-tilt-zoom head points now and where it was told to go (degrees, zoom factor)."""

    pan: float = 0.0
    tilt: float = 0.0
    zoom: float = 1.0
    target_pan: float = 0.0
    target_tilt: float = 0.0
    target_zoom: float = 1.0

    @property
    def moving(self) -> bool:
        return not (
            math.isclose(self.pan, self.target_pan, abs_tol=1e-6)
            and math.isclose(self.tilt, self.target_tilt, abs_tol=1e-6)
            and math.isclose(self.zoom, self.target_zoom, rel_tol=1e-6)
        )

    def as_array(self) -> np.ndarray:
        """(pan_deg, tilt_deg, zoom, moving) as float64, the form logs keep."""
        return np.array([self.pan, self.tilt, self.zoom, float(self.moving)])


@dataclass(frozen=True)
class PTZTiming:
    """Focus and settle of the pan-tilt-zoom head, and the image blur until it has settled.

    After the head reaches its targets it needs ``settle_s`` (a pan or tilt move: the head
    rings) and, after a zoom change, the autofocus time ``focus_base_s + focus_per_zoom_s *
    zoom`` (longer at long focal lengths; the paper: "the camera sometimes needed several
    seconds to focus"); the longer of the two applies. Blur model: a Gaussian of sigma
    ``blur_sigma_px`` (pixels of a 640-wide image, scaled to the image width) while the head
    moves, decaying linearly to 0 over the settle time, so a frame grabbed right after a
    move is blurred and one grabbed once settled is sharp.
    """

    settle_s: float = 0.3
    focus_base_s: float = 0.6
    focus_per_zoom_s: float = 0.1  # 16x: 2.2 s
    blur_sigma_px: float = 4.0

    def __post_init__(self) -> None:
        for name in ("settle_s", "focus_base_s", "focus_per_zoom_s", "blur_sigma_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError("must be a finite number >= 0", field=f"ptz_timing.{name}", value=v)

    def focus_s(self, zoom: float) -> float:
        """Autofocus time (s) after a zoom change ending at ``zoom``."""
        return self.focus_base_s + self.focus_per_zoom_s * float(zoom)


class PTZHead:
    """Pan-tilt-zoom kinematics with finite slew and zoom rates (Canon VC-C4-like), the settle
    and focus time after a move (:class:`PTZTiming`) and the blur of unsettled frames."""

    def __init__(self, cfg: PTZConfig, timing: PTZTiming | None = None) -> None:
        self.cfg = cfg
        self.timing = timing or PTZTiming()
        self.state = PTZState()
        self._settle_total = 0.0   # settle time the last move needs (s)
        self._settle_left = 0.0    # of it, still to go (s); 0: settled
        self._moved_pt = False     # pan or tilt moved since the head last settled
        self._moved_zoom = False   # zoom moved since the head last settled

    def reset(self) -> None:
        self.state = PTZState()
        self._settle_total = self._settle_left = 0.0
        self._moved_pt = self._moved_zoom = False

    def command(self, pan: float | None = None, tilt: float | None = None, zoom: float | None = None) -> bool:
        """Set targets (degrees; zoom factor); out-of-range values are clipped (returns True)."""
        c, s, clipped = self.cfg, self.state, False
        for name, value, lo, hi in (
            ("pan", pan, c.pan_min_deg, c.pan_max_deg),
            ("tilt", tilt, c.tilt_min_deg, c.tilt_max_deg),
            ("zoom", zoom, c.zoom_min, c.zoom_max),
        ):
            if value is None:
                continue
            value = float(value)
            if not math.isfinite(value):
                from sim.errors import CommandError

                raise CommandError("PTZ command is not finite", field=f"ptz.{name}", value=value)
            v = min(max(value, lo), hi)
            clipped |= v != value
            setattr(s, f"target_{name}", v)
        return clipped

    def _zoom_rate(self) -> float:
        """Log-zoom per second."""
        c = self.cfg
        return math.log(c.zoom_max / c.zoom_min) / c.zoom_time_s

    def travel_s(self) -> float:
        """Time (s) the head needs from where it is to its targets (the slowest axis)."""
        c, s = self.cfg, self.state
        return max(abs(s.target_pan - s.pan) / c.pan_rate_deg, abs(s.target_tilt - s.tilt) / c.tilt_rate_deg,
                   abs(math.log(s.target_zoom) - math.log(s.zoom)) / self._zoom_rate())

    def _settle_need(self) -> float:
        t = self.timing
        need = t.settle_s if self._moved_pt else 0.0
        if self._moved_zoom:
            need = max(need, t.focus_s(self.state.target_zoom))
        return need

    def time_to_settle(self) -> float:
        """Closed form: seconds until the head has reached its targets and settled (travel of
        the slowest axis, then the longer of the settle and the focus time)."""
        s = self.state
        travel = self.travel_s()
        if travel <= 0:
            return self._settle_left
        pt = self._moved_pt or not (math.isclose(s.pan, s.target_pan, abs_tol=1e-6) and math.isclose(s.tilt, s.target_tilt, abs_tol=1e-6))
        zm = self._moved_zoom or not math.isclose(s.zoom, s.target_zoom, rel_tol=1e-6)
        t = self.timing
        return travel + max(t.settle_s if pt else 0.0, t.focus_s(s.target_zoom) if zm else 0.0)

    @property
    def settled(self) -> bool:
        """At its targets with focus and settle time over: frames are sharp."""
        return not self.state.moving and self._settle_left <= 1e-9

    def advance(self, dt: float) -> None:
        """Move toward the targets at the slew and zoom rates for ``dt`` seconds; the part of
        ``dt`` after the targets are reached counts toward the settle time."""
        c, s = self.cfg, self.state
        travel = self.travel_s()
        if travel > 0:
            self._moved_pt |= not (math.isclose(s.pan, s.target_pan, abs_tol=1e-6) and math.isclose(s.tilt, s.target_tilt, abs_tol=1e-6))
            self._moved_zoom |= not math.isclose(s.zoom, s.target_zoom, rel_tol=1e-6)
        s.pan += float(np.clip(s.target_pan - s.pan, -c.pan_rate_deg * dt, c.pan_rate_deg * dt))
        s.tilt += float(np.clip(s.target_tilt - s.tilt, -c.tilt_rate_deg * dt, c.tilt_rate_deg * dt))
        rate = self._zoom_rate() * dt  # log-zoom per step
        lz = math.log(s.zoom) + float(np.clip(math.log(s.target_zoom) - math.log(s.zoom), -rate, rate))
        s.zoom = math.exp(lz)
        if travel > 0:
            if travel > dt:
                self._settle_total = self._settle_left = self._settle_need()
                return
            self._settle_total = self._settle_need()
            self._settle_left = self._settle_total
            dt -= travel
        self._settle_left = max(0.0, self._settle_left - dt)
        if self._settle_left <= 1e-9:
            self._settle_left = 0.0
            self._moved_pt = self._moved_zoom = False

    def blur_sigma(self, width: int) -> float:
        """Gaussian sigma (pixels of an image ``width`` wide) of a frame grabbed now."""
        base = self.timing.blur_sigma_px * width / 640.0
        if self.state.moving:
            return base
        if self._settle_left <= 0 or self._settle_total <= 0:
            return 0.0
        return base * self._settle_left / self._settle_total

    def blur(self, image: np.ndarray) -> np.ndarray:
        """The image as the camera gives it now: blurred while moving or settling, else as is."""
        sigma = self.blur_sigma(image.shape[1])
        if sigma < 0.05:
            return image
        return cv2.GaussianBlur(image, (0, 0), sigma)

    def apply(self, model: mujoco.MjModel, cam_id: int) -> None:
        """Write the head's pose and field of view into the model camera."""
        c, s = self.cfg, self.state
        model.cam_quat[cam_id] = _look_quat(math.radians(s.pan), math.radians(s.tilt))
        half = math.atan(math.tan(math.radians(c.fovy_wide_deg) / 2) / s.zoom)
        model.cam_fovy[cam_id] = math.degrees(2 * half)


@dataclass
class RayFan:
    """A fan of rays from one site, cast with one ``mj_multiRay`` call."""

    site: int
    local_dirs: np.ndarray  # (n, 3) in the robot frame
    max_range: float
    dist: np.ndarray = field(init=False)
    geom: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = len(self.local_dirs)
        self.dist = np.zeros(n)
        self.geom = np.zeros(n, np.int32)

    def cast(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Ranges (m) along every ray; misses and hits beyond max_range read max_range."""
        rot = data.site_xmat[self.site].reshape(3, 3)
        vec = (self.local_dirs @ rot.T).reshape(-1)
        pnt = data.site_xpos[self.site].copy()
        mujoco.mj_multiRay(model, data, pnt, vec, RAY_GROUPS, 1, -1, self.geom, self.dist, None, len(self.local_dirs), self.max_range)
        out = self.dist.copy()
        out[(out < 0) | (out > self.max_range)] = self.max_range
        return out


def laser_angles(beams: int, fov_deg: float) -> np.ndarray:
    """Beam bearings (rad, CCW from forward), right to left like a SICK scan."""
    half = math.radians(fov_deg) / 2
    return np.linspace(-half, half, beams)


def _planar_dirs(angles: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])


@dataclass
class Readings:
    """One frame of exteroception: images by camera name, laser and sonar ranges."""

    images: dict[str, np.ndarray]
    laser: np.ndarray | None
    sonar: np.ndarray | None


class SensorSuite:
    """All configured sensors of one compiled model; ``read`` captures one frame."""

    def __init__(self, model: mujoco.MjModel, sensors: SensorsConfig) -> None:
        self.model = model
        self.config = sensors
        layout, width, height = buffer_layout(sensors)
        self._layout = {name: (x, w, h) for name, x, w, h in layout}
        self._views = [View(model.camera(name).id, x, height - h, w, h) for name, x, w, h in layout]
        self._height = height
        self._renderer = MultiViewRenderer(model, width, height, hidden_groups=(ROBOT_GROUP,), cull_groups=(0, 1)) if layout else None
        self.ptz = PTZHead(sensors.ptz) if sensors.ptz is not None else None
        self._ptz_cam = model.camera(PTZ).id if sensors.ptz is not None else -1
        self._pano_maps = None
        if sensors.panorama is not None:
            geo = PanoramaGeometry.of(sensors.panorama)
            offs = [self._layout[f"{PANORAMA}_{k}"][0] for k in range(4)]
            self._pano_maps = panorama_maps(sensors.panorama, geo, offs)
        self._laser = None
        if sensors.laser is not None:
            angles = laser_angles(sensors.laser.beams, sensors.laser.fov_deg)
            self._laser = RayFan(model.site(LASER_SITE).id, _planar_dirs(angles), sensors.laser.max_range)
        self._sonar = None
        if sensors.sonar is not None:
            s = sensors.sonar
            spread = np.linspace(-s.cone_deg / 2, s.cone_deg / 2, s.rays_per_sonar)
            angles = np.radians(np.add.outer(np.asarray(s.angles_deg), spread)).reshape(-1)
            self._sonar = RayFan(model.site(SONAR_SITE).id, _planar_dirs(angles), s.max_range)

    @property
    def camera_names(self) -> list[str]:
        """Names of the images a frame carries."""
        names = [n for n in (FORWARD, PTZ) if n in self._layout]
        if self._pano_maps is not None:
            names.insert(1 if FORWARD in names else 0, PANORAMA)
        return names

    def image_shape(self, name: str) -> tuple[int, ...]:
        """Shape of the images of camera ``name`` ((H, W) gray or (H, W, 3) RGB)."""
        cfg = {FORWARD: self.config.forward, PANORAMA: self.config.panorama, PTZ: self.config.ptz}[name]
        return (cfg.height, cfg.width) if cfg.grayscale else (cfg.height, cfg.width, 3)

    def prepare(self, data: mujoco.MjData) -> None:
        """Push the PTZ head into the model and refresh camera poses (after physics)."""
        if self.ptz is not None:
            self.ptz.apply(self.model, self._ptz_cam)
            mujoco.mj_camlight(self.model, data)

    def render_images(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Every camera image of this instant, rendered in one pass."""
        if self._renderer is None:
            return {}
        self.prepare(data)
        buf = self._renderer.render(data, self._views)
        images: dict[str, np.ndarray] = {}
        for name, cfg in ((FORWARD, self.config.forward), (PTZ, self.config.ptz)):
            if cfg is None:
                continue
            x, w, h = self._layout[name]
            images[name] = _colour(buf[:h, x : x + w], cfg.grayscale)
            if name == PTZ:  # focus and settle: blurred until the head has settled
                images[name] = self.ptz.blur(images[name])
        if self._pano_maps is not None:
            cfg = self.config.panorama
            src = _colour(buf, cfg.grayscale)
            images[PANORAMA] = cv2.remap(src, self._pano_maps[0], self._pano_maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return images

    def read(self, data: mujoco.MjData, rng: np.random.Generator | None, render: bool = True) -> Readings:
        """Images, laser and sonar of this instant; ``rng`` adds range noise (None: exact).

        ``render=False`` leaves the images out (no GL is touched)."""
        images = self.render_images(data) if render else {}
        laser = sonar = None
        if self._laser is not None:
            cfg = self.config.laser
            laser = self._laser.cast(self.model, data)
            if rng is not None and cfg.noise_sigma > 0:
                laser = laser + rng.normal(0.0, cfg.noise_sigma, laser.shape)
            laser = np.clip(laser, cfg.min_range, cfg.max_range).astype(np.float32)
        if self._sonar is not None:
            cfg = self.config.sonar
            raw = self._sonar.cast(self.model, data).reshape(len(cfg.angles_deg), cfg.rays_per_sonar).min(axis=1)
            if rng is not None and cfg.noise_sigma > 0:
                raw = raw + rng.normal(0.0, cfg.noise_sigma, raw.shape)
            sonar = np.clip(raw, 0.0, cfg.max_range).astype(np.float32)
        return Readings(images, laser, sonar)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()


def _colour(rgb: np.ndarray, grayscale: bool) -> np.ndarray:
    if grayscale:
        return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(rgb)


def light_level(cfg: LightingConfig, t: float) -> float:
    """Daylight fraction at time ``t``: 1 (day) falling linearly to 0 (night) over the period,
    or, with ``cfg.day_night_cycle``, a cosine cycle back to day at each full period."""
    if cfg.day_night_period_s <= 0:
        return 1.0
    if cfg.day_night_cycle:
        return float(0.5 * (1.0 + math.cos(2.0 * math.pi * t / cfg.day_night_period_s)))
    return float(max(0.0, 1.0 - t / cfg.day_night_period_s))


def apply_lighting(model: mujoco.MjModel, cfg: LightingConfig, level: float, base_diffuse: np.ndarray | None = None) -> None:
    """Set ambient, diffuse and headlight for a daylight ``level`` in [0, 1]."""
    ambient = cfg.night_ambient + (cfg.day_ambient - cfg.night_ambient) * level
    diffuse = cfg.night_diffuse + (cfg.day_diffuse - cfg.night_diffuse) * level
    model.vis.headlight.ambient[:] = ambient
    model.vis.headlight.diffuse[:] = cfg.headlight * (0.3 + 0.7 * level)
    if model.nlight:
        scale = 1.0 if base_diffuse is None else base_diffuse
        model.light_diffuse[:] = diffuse * np.broadcast_to(scale, model.light_diffuse.shape)
        model.light_ambient[:] = 0.0
