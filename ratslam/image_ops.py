"""Small, vectorised image operations for the vision front end.

Everything works on float32 grayscale arrays with values in [0, 1]: conversion from
camera images (uint8/uint16/float, gray or RGB/RGBA), cropping by image fractions,
exact box-average downsampling to template size, OpenRatSLAM-style global
normalisation and local (patch) normalisation, and column-mean scanline profiles.
Malformed images raise :class:`ratslam.errors.InputError` naming the field and value.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from ratslam.errors import ConfigError, InputError

#: ITU-R BT.601 luma weights (what OpenCV's RGB2GRAY uses).
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)
_FLOAT_SLACK = 0.01  # float images may overshoot [0, 1] this much (filtering); then clipped
_INT_SCALE = {np.dtype(np.uint8): 1.0 / 255.0, np.dtype(np.uint16): 1.0 / 65535.0}


def to_gray(image: np.ndarray, field: str = "image") -> np.ndarray:
    """Return ``image`` as a float32 (H, W) array in [0, 1].

    Accepts (H, W), (H, W, 1), (H, W, 3) RGB or (H, W, 4) RGBA arrays of dtype uint8,
    uint16 or float (floats must be intensities in [0, 1]; a slight overshoot is clipped).
    Raises :class:`InputError` for other shapes or dtypes, NaN/inf values, or floats far
    outside [0, 1] (such as 8-bit values stored as float).
    """
    if not isinstance(image, np.ndarray):
        raise InputError("must be a numpy array", field=f"{field}.type", value=type(image).__name__)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3, 4)):
        raise InputError("must have shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4)",
                         field=f"{field}.shape", value=tuple(image.shape))
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise InputError("must not be empty", field=f"{field}.shape", value=tuple(image.shape))
    dtype = image.dtype
    if dtype in _INT_SCALE:
        scale = _INT_SCALE[dtype]
        data = image
    elif np.issubdtype(dtype, np.floating):
        scale = None
        if not np.isfinite(image).all():
            raise InputError("contains NaN or inf", field=field, value="non-finite")
        low, high = float(image.min()), float(image.max())
        if low < -_FLOAT_SLACK or high > 1.0 + _FLOAT_SLACK:
            raise InputError("float images must hold intensities in [0, 1] (divide 8-bit data by 255)",
                             field=f"{field}.range", value=(low, high))
        data = image
    else:
        raise InputError("dtype must be uint8, uint16 or float", field=f"{field}.dtype", value=str(dtype))
    if data.ndim == 3:
        if data.shape[2] == 1:
            gray = data[:, :, 0].astype(np.float32)
        else:
            gray = data[:, :, :3].astype(np.float32) @ _LUMA
    else:
        gray = data.astype(np.float32, copy=True)
    if scale is not None:
        gray *= np.float32(scale)
    else:
        np.clip(gray, 0.0, 1.0, out=gray)
    return gray


def crop_fraction(image: np.ndarray, crop: tuple[float, float, float, float],
                  field: str = "image") -> np.ndarray:
    """Crop ``image`` to ``crop = (left, right, top, bottom)`` given as fractions of width/height.

    Pixel bounds are ``round(fraction * size)``; an empty result is an :class:`InputError`.
    Returns a view (no copy).
    """
    h, w = image.shape[:2]
    left, right, top, bottom = crop
    x0, x1 = int(round(left * w)), int(round(right * w))
    y0, y1 = int(round(top * h)), int(round(bottom * h))
    if x1 <= x0 or y1 <= y0:
        raise InputError(f"crop {crop} leaves no pixels", field=f"{field}.shape", value=(h, w))
    return image[y0:y1, x0:x1]


@lru_cache(maxsize=64)
def _area_weights(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) matrix averaging input cells over each output cell's exact footprint."""
    edges = np.arange(n_out + 1, dtype=np.float64) * (n_in / n_out)
    lo = np.arange(n_in, dtype=np.float64)
    overlap = np.clip(np.minimum(edges[1:, None], lo[None, :] + 1.0)
                      - np.maximum(edges[:-1, None], lo[None, :]), 0.0, None)
    weights = overlap / overlap.sum(axis=1, keepdims=True)
    weights = weights.astype(np.float32)
    weights.setflags(write=False)
    return weights


def box_downsample(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Area-average a (H, W) float image to (height, width), exactly, for any ratio.

    Each output pixel is the mean of the input area it covers (fractional pixels
    weighted by overlap). Upsampling (output larger than
    input) is refused: it would invent detail the camera did not see.
    """
    h, w = image.shape
    if width > w or height > h:
        raise InputError(f"smaller than the {width}x{height} template after cropping",
                         field="image.shape", value=(h, w))
    if width == w and height == h:
        return np.ascontiguousarray(image, dtype=np.float32)
    # OpenCV's INTER_AREA is exactly this area average (equal to the overlap-weight matrices
    # of _area_weights within float32 rounding) and, unlike a BLAS product of a large
    # camera frame, never stalls on busy worker threads
    return cv2.resize(np.ascontiguousarray(image, dtype=np.float32), (width, height),
                      interpolation=cv2.INTER_AREA)


def global_normalise(image: np.ndarray, target_mean: float) -> np.ndarray:
    """OpenRatSLAM global normalisation: ``clip(v * target_mean / mean(v), 0, 1)``.

    A black image (mean 0) is returned unchanged rather than divided by zero.
    """
    mean = float(image.mean())
    if mean <= 1e-12:
        return image.astype(np.float32, copy=True)
    return np.clip(image * np.float32(target_mean / mean), 0.0, 1.0).astype(np.float32)


@lru_cache(maxsize=64)
def _window_geometry(h: int, w: int, radius: int, wrap_columns: bool) -> tuple[np.ndarray, ...]:
    """Integral-image corner indices of each pixel's (2r+1)^2 window, and its pixel count.

    Rows are clipped at the border; columns either clipped or wrapped (panoramas, whose
    padded copy has ``radius`` extra columns on each side).
    """
    ys = np.arange(h)
    y0 = np.clip(ys - radius, 0, h)[:, None]
    y1 = np.clip(ys + radius + 1, 0, h)[:, None]
    if wrap_columns:
        xs = np.arange(w) + radius
        x0, x1 = (xs - radius)[None, :], (xs + radius + 1)[None, :]
    else:
        xs = np.arange(w)
        x0, x1 = np.clip(xs - radius, 0, w)[None, :], np.clip(xs + radius + 1, 0, w)[None, :]
    count = ((y1 - y0) * (x1 - x0)).astype(np.float64)
    for a in (y0, y1, x0, x1, count):
        a.setflags(write=False)
    return y0, y1, x0, x1, count


def _window_stats(image: np.ndarray, radius: int, wrap_columns: bool) -> tuple[np.ndarray, np.ndarray]:
    """Mean and mean square of ``image`` over each pixel's window (one integral-image pass)."""
    h, w = image.shape
    v = np.asarray(image, dtype=np.float64)
    if wrap_columns:
        v = np.pad(v, ((0, 0), (radius, radius)), mode="wrap") if radius > w else \
            np.concatenate([v[:, w - radius:], v, v[:, :radius]], axis=1)
    total, squares = cv2.integral2(v, sdepth=cv2.CV_64F, sqdepth=cv2.CV_64F)
    y0, y1, x0, x1, count = _window_geometry(h, w, radius, wrap_columns)

    def window(ii: np.ndarray) -> np.ndarray:
        return ii[y1, x1] - ii[y0, x1] - ii[y1, x0] + ii[y0, x0]

    return window(total) / count, window(squares) / count


def patch_normalise(image: np.ndarray, radius: int, wrap_columns: bool = False,
                    min_std: float = 1e-3) -> np.ndarray:
    """Local z-score over a (2r+1)^2 window, mapped to [0, 1] by ``clip((z + 3) / 6, 0, 1)``.

    This removes local illumination and contrast changes (the papers' patch
    normalisation). Windows are clipped at the image border (only real pixels are
    averaged); with ``wrap_columns`` they wrap horizontally, as a panorama does.
    Pixels whose local standard deviation is below ``min_std`` map to 0.5.
    """
    if radius <= 0:
        return image.astype(np.float32, copy=True)
    mean, mean_sq = _window_stats(image, radius, wrap_columns)
    std = np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    flat = std < min_std
    z = (image - mean) / np.where(flat, 1.0, std)
    out = np.clip((z + 3.0) / 6.0, 0.0, 1.0)
    out[flat] = 0.5
    return out.astype(np.float32)


def column_profile(image: np.ndarray, width: int | None = None, normalise: bool = True) -> np.ndarray:
    """Scanline intensity profile: mean of each pixel column, optionally area-averaged to ``width``.

    With ``normalise`` the result is scaled to mean 1 (the paper's "normalizing the
    vector"), which cancels global gain changes; an all-black image then gives ones.
    """
    profile = image.mean(axis=0, dtype=np.float64)
    if width is not None and width != profile.shape[0]:
        if width > profile.shape[0]:
            raise InputError(f"narrower than the {width}-column profile", field="image.shape",
                             value=image.shape)
        profile = _area_weights(profile.shape[0], width).astype(np.float64) @ profile
    if not normalise:
        return profile.astype(np.float32)
    mean = profile.mean()
    if mean <= 1e-12:
        return np.ones(profile.shape[0], dtype=np.float32)
    return (profile / mean).astype(np.float32)


def validate_crop(crop: object, field: str) -> tuple[float, float, float, float]:
    """Check a ``(left, right, top, bottom)`` fraction tuple; raise :class:`ConfigError` if bad."""
    try:
        values = tuple(float(c) for c in crop)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError("must be four numbers (left, right, top, bottom)", field=field, value=crop) from None
    if len(values) != 4 or not all(np.isfinite(values)):
        raise ConfigError("must be four finite numbers (left, right, top, bottom)", field=field, value=crop)
    left, right, top, bottom = values
    if not (0.0 <= left < right <= 1.0 and 0.0 <= top < bottom <= 1.0):
        raise ConfigError("needs 0 <= left < right <= 1 and 0 <= top < bottom <= 1", field=field, value=crop)
    return values
