"""Visual odometry from scanline intensity profiles (overview paper, suburb experiment).

Two image regions give two column-mean profiles per frame. Rotation is the shift that
best aligns the rotation-region profile with the previous frame's
(``omega = shift * radians_per_column / dt``). Translation, with ``translation="residual"``,
is the residual mean absolute difference of the translation-region profile once its best
shift is removed, scaled and clipped (``v = min(residual * vtrans_scaling / dt, vtrans_max)``),
as OpenRatSLAM does. That residual measures how much the view changed, not how far the
robot moved (on the simulator's images it was anti-correlated with speed), so
``translation="floor_flow"`` measures the vertical flow of the floor instead: for a level
pinhole camera at height h with focal length f (pixels), a floor point u rows below the
horizon moves to ``u + u^2 * D / (f h)`` when the robot advances D (exactly: a floor point
now at row u was at ``u / (1 + k u)``, k = D / (f h); ``floor_warp`` chooses). The row-mean
profile of the region below the horizon (``floor_columns`` of it) is warped by
``u -> u - k u^2`` (or the exact form) for a range of k, the best k
(sub-step by a parabola) gives ``v = k * floor_scale / dt`` with ``floor_scale = f h``.
Row means cover the whole width, so a turn (a horizontal shift) barely changes them.

Unlike OpenRatSLAM, every shift is scored on the same number of columns (its
variable-overlap mean favours large shifts), shifts are refined to sub-pixel, and the real
``dt`` is used instead of a fixed camera rate. Sign convention as in
:mod:`ratslam.local_view`: a counter-clockwise turn moves the scene right and gives
positive ``omega``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ratslam import image_ops
from ratslam.errors import ConfigError, InputError, StateFileError

STATE_VERSION = 1


@dataclass(frozen=True)
class VisualOdometryConfig:
    """Every visual-odometry parameter and its default (presets override these)."""

    #: horizontal field of view of the full image (OpenRatSLAM St Lucia: 53)
    fov_deg: float = 60.0
    #: region (left, right, top, bottom fractions) whose profile gives rotation
    rotation_region: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.5)
    #: region whose profile gives translation
    translation_region: tuple[float, float, float, float] = (0.0, 1.0, 0.5, 1.0)
    #: profile columns (area-averaged, so any camera of at least this width gives the same
    #: resolution); None keeps one value per image column
    profile_width: int | None = 64
    #: largest shift tried per frame, in profile columns (16 of 64 is a quarter of the view;
    #: OpenRatSLAM: 40 of 640 image columns)
    max_shift: int = 16
    #: metres per frame per unit of residual profile difference (OpenRatSLAM's
    #: vtrans_scaling 1000 at 10 Hz is 100 here, since v is divided by dt)
    vtrans_scaling: float = 100.0
    #: largest speed reported, m/s
    vtrans_max: float = 20.0
    #: refine the best shift to sub-pixel with a V fit of the SAD curve
    subpixel: bool = True
    #: resample pinhole-camera profiles (columns equally spaced on the image plane) to equal
    #: angles before matching; off by default: OpenRatSLAM's linear shift * fov / width
    #: measured as well on the simulator's 58-degree camera
    pinhole: bool = False
    #: how translation is measured: "residual" (OpenRatSLAM) or "floor_flow" (see the module doc)
    translation: str = "residual"
    #: floor_flow: the horizon's row as a fraction of the image height (0.5: a level camera)
    horizon: float = 0.5
    #: floor_flow: top of the floor region (fraction of the image height, below the horizon)
    floor_top: float = 0.55
    #: floor_flow: metres advanced per frame per unit of the warp k (focal length in pixels
    #: times camera height in metres; calibrated, see the camera_only preset)
    floor_scale: float = 26.0
    #: floor_flow: the warps tried, k in [floor_k_min, floor_k_max] (1/pixel) in floor_k_steps
    floor_k_min: float = -0.004
    floor_k_max: float = 0.008
    floor_k_steps: int = 41
    #: floor_flow: the warp's form, "quadratic" (``u -> u - k u^2``, first order in the
    #: distance) or "exact" (``u -> u / (1 + k u)``, the pinhole's own: a car covers so much
    #: road per frame that the first-order form reads high speeds short)
    floor_warp: str = "quadratic"
    #: floor_flow: the columns (left, right fractions) whose row means are compared: the road
    #: ahead, not the verges and the kerbside trees beside it
    floor_columns: tuple[float, float] = (0.0, 1.0)

    def __post_init__(self) -> None:
        fov = self.fov_deg
        if isinstance(fov, bool) or not isinstance(fov, (int, float)) or not (0.0 < float(fov) <= 360.0):
            raise ConfigError("must be in (0, 360]", field="fov_deg", value=fov)
        object.__setattr__(self, "fov_deg", float(fov))
        for name in ("rotation_region", "translation_region"):
            object.__setattr__(self, name, image_ops.validate_crop(getattr(self, name), name))
        width = self.profile_width
        if width is not None and (isinstance(width, bool) or not isinstance(width, int) or width < 3):
            raise ConfigError("must be None or an integer >= 3", field="profile_width", value=width)
        shift = self.max_shift
        if isinstance(shift, bool) or not isinstance(shift, int) or shift < 1:
            raise ConfigError("must be an integer >= 1", field="max_shift", value=shift)
        if width is not None and 2 * shift >= width:
            raise ConfigError(f"2 * max_shift must be below profile_width={width}",
                              field="max_shift", value=shift)
        for name in ("vtrans_scaling", "vtrans_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ConfigError("must be a finite number >= 0", field=name, value=value)
            object.__setattr__(self, name, float(value))
        for name in ("subpixel", "pinhole"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError("must be true or false", field=name, value=getattr(self, name))
        if self.translation not in ("residual", "floor_flow"):
            raise ConfigError("must be 'residual' or 'floor_flow'", field="translation", value=self.translation)
        for name, low, high in (("horizon", 0.0, 1.0), ("floor_top", 0.0, 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value < high:
                raise ConfigError(f"must be in [{low}, {high})", field=name, value=value)
            object.__setattr__(self, name, float(value))
        if self.floor_top <= self.horizon:
            raise ConfigError(f"must be below the horizon ({self.horizon})", field="floor_top", value=self.floor_top)
        for name in ("floor_scale", "floor_k_min", "floor_k_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError("must be a finite number", field=name, value=value)
            object.__setattr__(self, name, float(value))
        if not self.floor_k_min < self.floor_k_max:
            raise ConfigError(f"must exceed floor_k_min={self.floor_k_min}", field="floor_k_max", value=self.floor_k_max)
        if isinstance(self.floor_k_steps, bool) or not isinstance(self.floor_k_steps, int) or self.floor_k_steps < 3:
            raise ConfigError("must be an integer >= 3", field="floor_k_steps", value=self.floor_k_steps)
        if self.floor_warp not in ("quadratic", "exact"):
            raise ConfigError("must be 'quadratic' or 'exact'", field="floor_warp", value=self.floor_warp)
        cols = self.floor_columns
        if not (isinstance(cols, (tuple, list)) and len(cols) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in cols)
                and 0.0 <= cols[0] < cols[1] <= 1.0):
            raise ConfigError("must be [left, right] fractions with 0 <= left < right <= 1", field="floor_columns",
                              value=cols)
        object.__setattr__(self, "floor_columns", (float(cols[0]), float(cols[1])))
        if self.pinhole and self.fov_deg >= 180.0:
            raise ConfigError("a pinhole camera needs fov_deg < 180", field="fov_deg", value=self.fov_deg)

    def view_angles(self, region: tuple[float, float, float, float]) -> tuple[float, float]:
        """Angles (radians, positive to the right of the optical axis) of ``region``'s left and right edges."""
        half = math.radians(self.fov_deg) / 2.0
        left, right = 2.0 * region[0] - 1.0, 2.0 * region[1] - 1.0
        if self.pinhole:
            return math.atan(left * math.tan(half)), math.atan(right * math.tan(half))
        return left * half, right * half


class VisualOdometry:
    """Speed and turn rate from consecutive camera images (no wheel odometry needed)."""

    def __init__(self, config: VisualOdometryConfig) -> None:
        if not isinstance(config, VisualOdometryConfig):
            raise ConfigError("must be a VisualOdometryConfig", field="config", value=type(config).__name__)
        self.config = config
        self._prev_rotation: np.ndarray | None = None
        self._prev_translation: np.ndarray | None = None
        self._prev_floor: np.ndarray | None = None
        self._prev_shape: tuple[int, int] = (0, 0)
        self.last_shift = 0.0  # rotation-profile shift of the latest frame, in profile columns
        self.last_residual = 0.0  # translation residual of the latest frame
        self.last_floor_k = 0.0  # floor_flow: the latest frame's warp k

    def profiles(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rotation, translation) column-mean profiles of one image (intensities in [0, 1])."""
        gray = image_ops.to_gray(image)
        out = []
        for region in (self.config.rotation_region, self.config.translation_region):
            profile = image_ops.column_profile(image_ops.crop_fraction(gray, region),
                                               self.config.profile_width, normalise=False)
            if self.config.pinhole:
                profile = self._equiangular(profile, region)
            if 2 * self.config.max_shift >= profile.size:
                raise InputError(f"too narrow for max_shift={self.config.max_shift} "
                                 f"({profile.size} profile columns)", field="image.shape", value=image.shape)
            out.append(profile)
        return out[0], out[1]

    def _equiangular(self, profile: np.ndarray, region: tuple[float, float, float, float]) -> np.ndarray:
        """Resample a pinhole profile (equal image-plane steps) to equal angle steps."""
        n = profile.size
        half_tan = math.tan(math.radians(self.config.fov_deg) / 2.0)
        u = region[0] + (np.arange(n) + 0.5) / n * (region[1] - region[0])
        source = np.arctan((2.0 * u - 1.0) * half_tan)
        left, right = self.config.view_angles(region)
        target = left + (np.arange(n) + 0.5) / n * (right - left)
        return np.interp(target, source, profile).astype(np.float32)

    def on_image(self, image: np.ndarray, dt: float) -> tuple[float, float]:
        """Return ``(v, omega)`` (m/s, rad/s) since the previous image; (0, 0) for the first."""
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(dt)) or float(dt) <= 0.0:
            raise InputError("must be a finite number > 0", field="dt", value=dt)
        rotation, translation = self.profiles(image)
        prev_rotation, prev_translation = self._prev_rotation, self._prev_translation
        shape = (int(image.shape[0]), int(image.shape[1]))
        if prev_rotation is not None and shape != self._prev_shape:
            raise InputError(f"changed size between frames (was {self._prev_shape})",
                             field="image.shape", value=tuple(image.shape))
        floor = self.floor_profile(image) if self.config.translation == "floor_flow" else None
        prev_floor = self._prev_floor
        self._prev_rotation, self._prev_translation, self._prev_floor = rotation, translation, floor
        self._prev_shape = shape
        if prev_rotation is None:
            self.last_shift, self.last_residual, self.last_floor_k = 0.0, 0.0, 0.0
            return 0.0, 0.0
        shift, _ = best_shift(prev_rotation, rotation, self.config.max_shift, self.config.subpixel)
        _, residual = best_shift(prev_translation, translation, self.config.max_shift, self.config.subpixel)
        self.last_shift, self.last_residual = shift, residual
        dt = float(dt)
        left, right = self.config.view_angles(self.config.rotation_region)
        radians_per_column = (right - left) / rotation.size
        omega = shift * radians_per_column / dt
        if floor is not None and prev_floor is not None:
            self.last_floor_k = self._floor_warp(prev_floor, floor, image.shape[0])
            v = self.last_floor_k * self.config.floor_scale / dt
            v = float(np.clip(v, -self.config.vtrans_max, self.config.vtrans_max))
        else:
            v = min(residual * self.config.vtrans_scaling / dt, self.config.vtrans_max)
        return float(v), float(omega)

    def _floor_rows(self, height: int) -> tuple[int, np.ndarray]:
        """First row of the floor region and each region row's distance below the horizon (px)."""
        y0 = min(int(round(self.config.floor_top * height)), height - 2)
        return y0, np.arange(y0, height) + 0.5 - self.config.horizon * height

    def floor_profile(self, image: np.ndarray) -> np.ndarray:
        """Row means of the floor region (float64, one per image row below ``floor_top``)."""
        gray = image_ops.to_gray(image)
        y0, _ = self._floor_rows(gray.shape[0])
        left, right = self.config.floor_columns
        width = gray.shape[1]
        x0 = min(int(round(left * width)), width - 1)
        x1 = max(int(round(right * width)), x0 + 1)
        return gray[y0:, x0:x1].mean(axis=1, dtype=np.float64)

    def _floor_warp(self, previous: np.ndarray, current: np.ndarray, height: int) -> float:
        """The k (1/px) whose warp u -> u - k u^2 of ``previous`` best matches ``current``."""
        c = self.config
        _, u = self._floor_rows(height)
        ks = np.linspace(c.floor_k_min, c.floor_k_max, c.floor_k_steps)
        if c.floor_warp == "exact":    # where the floor now at row u was a frame ago
            source = u[None, :] / np.maximum(1.0 + ks[:, None] * u[None, :], 1e-6)
        else:
            source = u[None, :] - ks[:, None] * (u * u)[None, :]
        source = np.clip(source - u[0], 0.0, u.size - 1.0)
        i0 = np.minimum(source.astype(np.int64), u.size - 2)
        frac = source - i0
        predicted = previous[i0] * (1.0 - frac) + previous[i0 + 1] * frac          # (K, rows)
        predicted /= np.maximum(predicted.mean(axis=1, keepdims=True), 1e-12)
        target = current / max(float(current.mean()), 1e-12)
        errors = np.abs(predicted - target[None, :]).mean(axis=1)
        j = int(np.argmin(errors))
        k = float(ks[j])
        if 0 < j < ks.size - 1:
            left, centre, right = errors[j - 1], errors[j], errors[j + 1]
            denom = left - 2.0 * centre + right
            if denom > 1e-12:
                k += float(np.clip(0.5 * (left - right) / denom, -0.5, 0.5)) * (ks[1] - ks[0])
        return k

    def state_dict(self) -> dict:
        """The previous frame's profiles: numpy arrays and scalars only."""
        has = self._prev_rotation is not None
        empty = np.zeros(0, dtype=np.float32)
        return {
            "version": np.int64(STATE_VERSION),
            "has_previous": np.bool_(has),
            "prev_rotation": self._prev_rotation.copy() if has else empty,
            "prev_translation": self._prev_translation.copy() if has else empty,
            "prev_shape": np.array(self._prev_shape, dtype=np.int64),
            "prev_floor": self._prev_floor.copy() if has and self._prev_floor is not None
            else np.zeros(0),
        }

    def load_state_dict(self, d: dict) -> None:
        """Restore a :meth:`state_dict`."""
        for key in ("version", "has_previous", "prev_rotation", "prev_translation", "prev_shape"):
            if key not in d:
                raise StateFileError("missing from the visual odometry state", field=f"visual_odometry.{key}")
        version = int(np.asarray(d["version"]))
        if version != STATE_VERSION:
            raise StateFileError(f"unsupported version (this code reads {STATE_VERSION})",
                                 field="visual_odometry.version", value=version)
        if not bool(np.asarray(d["has_previous"])):
            self._prev_rotation = self._prev_translation = self._prev_floor = None
            self._prev_shape = (0, 0)
            return
        arrays = []
        for key in ("prev_rotation", "prev_translation"):
            a = np.asarray(d[key])
            if a.ndim != 1 or a.size <= 2 * self.config.max_shift or not np.isfinite(a).all():
                raise StateFileError("must be a finite 1-D profile wider than 2 * max_shift",
                                     field=f"visual_odometry.{key}", value=tuple(a.shape))
            arrays.append(a.astype(np.float32))
        shape = np.asarray(d["prev_shape"]).reshape(-1)
        if shape.size != 2 or (shape < 1).any():
            raise StateFileError("must be the previous image's (rows, columns)",
                                 field="visual_odometry.prev_shape", value=shape.tolist())
        self._prev_rotation, self._prev_translation = arrays
        self._prev_shape = (int(shape[0]), int(shape[1]))
        floor = np.asarray(d.get("prev_floor", np.zeros(0)), dtype=np.float64).reshape(-1)
        if self.config.translation == "floor_flow" and (floor.size < 2 or not np.isfinite(floor).all()):
            raise StateFileError("floor_flow needs the previous floor profile",
                                 field="visual_odometry.prev_floor", value=tuple(floor.shape))
        self._prev_floor = floor.copy() if floor.size else None


def best_shift(previous: np.ndarray, current: np.ndarray, max_shift: int,
               subpixel: bool = True, normalise: bool = True) -> tuple[float, float]:
    """Shift ``d`` minimising mean |previous[x] - current[x + d]| over columns [S, W - S).

    Returns ``(shift, error)``: ``current`` equal to ``previous`` moved right by ``d``
    columns gives ``shift == d``. Every shift compares the same ``W - 2S`` columns; with
    ``normalise`` each compared window is scaled to mean 1 first (the paper's profile
    normalisation, done on the overlap so a pure shift leaves no residual). Ties favour
    the smallest shift.
    """
    width = previous.size
    shifts = np.arange(-max_shift, max_shift + 1)
    cols = np.arange(max_shift, width - max_shift)
    window = current[cols[None, :] + shifts[:, None]].astype(np.float64)  # (D, W - 2S)
    reference = previous[cols].astype(np.float64)
    if normalise:
        window /= np.maximum(window.mean(axis=1, keepdims=True), 1e-12)
        reference /= max(reference.mean(), 1e-12)
    errors = np.abs(window - reference[None, :]).mean(axis=1)
    lowest = errors.min()
    ties = np.flatnonzero(errors == lowest)
    j = int(ties[np.argmin(np.abs(shifts[ties]))])
    shift = float(shifts[j])
    error = float(errors[j])
    if subpixel and 0 < j < shifts.size - 1:
        left, centre, right = errors[j - 1], errors[j], errors[j + 1]
        rise = max(left - centre, right - centre)
        if rise > 1e-12 and centre > 1e-9 * rise:  # an exact match needs no refinement
            shift += float(np.clip(0.5 * (left - right) / rise, -0.5, 0.5))
            # the residual at the refined shift (linear interpolation), so that a
            # sub-pixel turn is not mistaken for translation
            moved = np.interp(cols + shift, np.arange(width), current.astype(np.float64))
            if normalise:
                moved /= max(moved.mean(), 1e-12)
            error = min(error, float(np.abs(moved - reference).mean()))
    return shift, error
