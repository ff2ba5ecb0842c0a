"""Configuration dataclasses of the simulator: the one home of every default.

Each component reads one frozen dataclass. Scenario files override fields through
:func:`from_dict`, which rejects unknown fields with a :class:`ConfigError` naming them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from sim.errors import ConfigError


@dataclass(frozen=True)
class RobotConfig:
    """A Pioneer-3DX-like differential-drive base (dimensions in metres, mass in kg)."""

    mass: float = 9.0  # P3-DX chassis without payload
    body_length: float = 0.455
    body_width: float = 0.381
    body_height: float = 0.237
    wheel_radius: float = 0.0975  # 195 mm wheels
    wheel_width: float = 0.047
    wheel_mass: float = 0.5
    track: float = 0.33  # distance between wheel contact points
    caster_radius: float = 0.03
    caster_offset: float = 0.17  # front and rear casters, from the axle
    cruise_speed: float = 0.4  # m/s, what the route follower drives at
    max_speed: float = 1.2  # m/s
    max_omega: float = 2.5  # rad/s (~140 deg/s)
    max_accel: float = 0.8  # m/s^2
    max_alpha: float = 4.0  # rad/s^2
    wheel_kv: float = 4.0  # velocity servo gain, N*m per (rad/s)
    wheel_torque: float = 6.0  # motor torque limit, N*m
    wheel_armature: float = 0.01
    wheel_damping: float = 0.0
    wheel_friction: float = 1.0


@dataclass(frozen=True)
class OdometryNoise:
    """Wheel-encoder noise model, drawn per episode from the scenario seed.

    * ``distance_scale_error``: systematic relative distance error (wheel-diameter
      calibration), both wheels alike; its sign is drawn from the seed.
    * ``wheel_scale_sigma``: extra independent scale error per wheel (std, relative).
    * ``slip_sigma``: random slip per odometry sample, std in m per sqrt(m) travelled
      by each wheel.
    * ``heading_bias_deg_per_min``: constant heading drift (gyro-free Pioneer on
      office floors drifts a few degrees per minute); sign drawn from the seed.
    * ``omega_sigma``: white noise on the reported turn rate (rad/s).
    """

    distance_scale_error: float = 0.02
    wheel_scale_sigma: float = 0.0005
    slip_sigma: float = 0.002
    heading_bias_deg_per_min: float = 3.0
    omega_sigma: float = 0.002

    @staticmethod
    def none() -> "OdometryNoise":
        """Perfect encoders (for tests)."""
        return OdometryNoise(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CameraConfig:
    """A forward-looking pinhole camera on the robot."""

    width: int = 64
    height: int = 48
    fovy_deg: float = 45.0
    grayscale: bool = True
    height_m: float = 0.45  # above the floor
    forward_m: float = 0.15  # ahead of the axle
    pitch_deg: float = 0.0  # positive looks up


@dataclass(frozen=True)
class PanoramaConfig:
    """A 360 degree unwrapped strip: columns equiangular in azimuth, rows in elevation.

    Column 0 looks straight back and azimuth increases to the right (clockwise seen
    from above), so the forward view is the centre column; a left turn by 90 degrees
    shifts the content right by exactly ``width / 4`` columns.
    """

    width: int = 128
    height: int = 32
    elevation_min_deg: float = -35.0
    elevation_max_deg: float = 35.0
    grayscale: bool = True
    height_m: float = 0.55
    # source-view pixel density at each view's centre relative to the strip (view edges get
    # twice as many): < 1 keeps the four renders near the strip's pixel count
    oversample: float = 0.8


@dataclass(frozen=True)
class PTZConfig:
    """A pan-tilt-zoom camera like the Canon VC-C4."""

    width: int = 160
    height: int = 120
    grayscale: bool = False
    fovy_wide_deg: float = 36.0  # vertical field of view at 1x
    pan_min_deg: float = -170.0
    pan_max_deg: float = 170.0
    tilt_min_deg: float = -30.0
    tilt_max_deg: float = 90.0
    zoom_min: float = 1.0
    zoom_max: float = 16.0
    pan_rate_deg: float = 90.0  # deg/s
    tilt_rate_deg: float = 70.0
    zoom_time_s: float = 2.0  # 1x to 16x
    height_m: float = 1.0  # on a mast: it must see onto tables
    forward_m: float = 0.1


@dataclass(frozen=True)
class LaserConfig:
    """A planar laser range finder like a SICK LMS200 (180 degrees, 8 m)."""

    beams: int = 181
    fov_deg: float = 180.0
    max_range: float = 8.0
    min_range: float = 0.02
    noise_sigma: float = 0.01  # m
    height_m: float = 0.25
    forward_m: float = 0.16


@dataclass(frozen=True)
class SonarConfig:
    """A ring of sonars (Pioneer front ring: 8 transducers, -90..+90 deg)."""

    angles_deg: tuple[float, ...] = (-90.0, -50.0, -30.0, -10.0, 10.0, 30.0, 50.0, 90.0)
    cone_deg: float = 15.0  # rays spread over the cone; the minimum range is reported
    rays_per_sonar: int = 5
    max_range: float = 5.0
    noise_sigma: float = 0.02
    height_m: float = 0.2


@dataclass(frozen=True)
class LightingConfig:
    """Scene lighting; ``day_night_period_s`` > 0 darkens from day to night over that time.

    With ``day_night_cycle`` the light follows a repeating day -> night -> day cosine
    whose full cycle lasts ``day_night_period_s`` (night at half the period).
    """

    day_ambient: float = 0.35
    day_diffuse: float = 0.6
    night_ambient: float = 0.08
    night_diffuse: float = 0.15
    headlight: float = 0.25
    day_night_period_s: float = 0.0  # 0: always day
    day_night_cycle: bool = False  # False: one ramp from day to night, then night


@dataclass(frozen=True)
class SensorsConfig:
    """Which sensors exist. ``None`` switches one off."""

    forward: CameraConfig | None = field(default_factory=CameraConfig)
    panorama: PanoramaConfig | None = None
    ptz: PTZConfig | None = None
    laser: LaserConfig | None = field(default_factory=LaserConfig)
    sonar: SonarConfig | None = None


@dataclass(frozen=True)
class SimConfig:
    """Everything the :class:`sim.simulator.Simulator` needs besides the floor plan."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    lighting: LightingConfig = field(default_factory=LightingConfig)
    timestep: float = 0.005  # physics step (s): 20 per 0.1 s frame (0.01 lets wheel contacts wind up ~2 deg in hard turns)
    frame_dt: float = 0.1  # one Simulator.step (control and sensor rate, s)
    odometry_dt: float = 0.0  # 0: one odometry sample per frame
    people: bool = True  # people walking the floor's people paths (False: no people at all)
    door_schedule: bool = True  # doors opening/closing on the floor's schedule
    door_safety: bool = True  # a closing door holds open while the robot is in its doorway (False: it shuts on it)
    people_yield_s: float = 0.0  # a walker waits up to this long (s) while the robot is in its way, then walks
                                 # on through it (0: it never waits; people do not push the robot)
    people_sidestep_m: float = 0.0  # a walker steps up to this far (m) off its path to pass the robot in its way,
                                    # where walls and furniture leave room (0: it keeps to its path)
    displace_furniture: bool = True  # movable furniture jittered per seed
    furniture_jitter_m: float = 0.1
    objects: bool = True  # searchable objects from assets/objects
    start_place: str | None = None  # named place to start at; None: first tour waypoint

    @property
    def substeps(self) -> int:
        """Physics steps per frame."""
        return max(1, int(round(self.frame_dt / self.timestep)))


SENSOR_PRESETS: dict[str, Any] = {
    "forward": CameraConfig,
    "panorama": PanoramaConfig,
    "ptz": PTZConfig,
    "laser": LaserConfig,
    "sonar": SonarConfig,
}


def sensors_from_names(names: list[str] | tuple[str, ...]) -> SensorsConfig:
    """A :class:`SensorsConfig` with exactly the named sensors at their defaults."""
    unknown = [n for n in names if n not in SENSOR_PRESETS]
    if unknown:
        raise ConfigError(f"unknown sensor; choose from {sorted(SENSOR_PRESETS)}", field="sensors", value=unknown[0])
    return SensorsConfig(**{n: (SENSOR_PRESETS[n]() if n in names else None) for n in SENSOR_PRESETS})


def from_dict(cls: type, data: Mapping[str, Any] | None, where: str = "") -> Any:
    """Build dataclass ``cls`` from defaults overridden by ``data`` (nested dicts allowed)."""
    if data is None:
        return cls()
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError("expected a mapping", field=where or cls.__name__, value=data)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"unknown field of {cls.__name__}", field=f"{where}{'.' if where else ''}{key}", value=value)
        sub = _nested_type(cls, key)
        if sub is not None and (isinstance(value, Mapping) or value is None and key in _OPTIONAL_SENSORS):
            value = None if value is None else from_dict(sub, value, f"{where}.{key}" if where else key)
        elif isinstance(value, list):
            value = tuple(value)
        if sub is None:
            _check_value(fields[key], value, f"{where}{'.' if where else ''}{key}")
        kwargs[key] = value
    return cls(**kwargs)


# fields that must be > 0 (sizes, ranges, rates, steps) and >= 0 (noise levels)
_POSITIVE = ("width", "height", "beams", "rays_per_sonar", "fov_deg", "fovy_deg", "fovy_wide_deg", "max_range",
             "min_range", "cone_deg", "timestep", "frame_dt", "max_speed", "max_omega", "max_accel", "cruise_speed",
             "zoom_min", "zoom_max", "zoom_time_s", "pan_rate_deg", "tilt_rate_deg", "oversample")


def _check_value(f: dataclasses.Field, value: Any, name: str) -> None:
    """A value given for a config field has the default's kind (a bool, an integer, a finite
    number, a tuple of finite numbers) and, for sizes, ranges and rates, is positive."""
    import numbers

    default = f.default if f.default is not dataclasses.MISSING else None
    leaf = name.rsplit(".", 1)[-1]
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError("must be true or false", field=name, value=value)
        return
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError("must be an integer", field=name, value=value)
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
            raise ConfigError("must be a finite number", field=name, value=value)
    elif isinstance(default, tuple) and default and all(isinstance(v, (int, float)) for v in default):
        if not isinstance(value, tuple) or not all(isinstance(v, numbers.Real) and not isinstance(v, bool)
                                                   and math.isfinite(float(v)) for v in value):
            raise ConfigError("must be a list of finite numbers", field=name, value=list(value)
                              if isinstance(value, tuple) else value)
        return
    else:
        return
    if leaf in _POSITIVE and not value > 0:
        raise ConfigError("must be > 0", field=name, value=value)
    if leaf.endswith("_sigma") and not value >= 0:
        raise ConfigError("must be >= 0", field=name, value=value)


_OPTIONAL_SENSORS = set(SENSOR_PRESETS)
_NESTED = {
    (SimConfig, "robot"): RobotConfig,
    (SimConfig, "odometry"): OdometryNoise,
    (SimConfig, "sensors"): SensorsConfig,
    (SimConfig, "lighting"): LightingConfig,
    **{(SensorsConfig, name): c for name, c in SENSOR_PRESETS.items()},
}


def _nested_type(cls: type, key: str) -> type | None:
    return _NESTED.get((cls, key))


def to_dict(config: Any) -> Any:
    """A JSON-ready dict of a (nested) config dataclass."""
    return dataclasses.asdict(config)


def deg(x: float) -> float:
    """Degrees to radians (readability helper)."""
    return math.radians(x)
