"""Teaching an object by background differencing (paper 004, III-A).

The robot images the empty scene, the operator puts the object in, and the per-pixel
difference is thresholded. The threshold is chosen automatically from 1..150: every
candidate is scored by the spatial variance of the remaining pixels plus a penalty
proportional to their number, and the lowest score wins. The variance is divided by that of
a disk of as many pixels (``n / 2 pi``), so it measures scatter, not size: about 1 for one
compact blob, large when pixels are scattered over the image (noise, a too-low threshold)
or thinly spread over the object. The penalty ``penalty_weight * n / n_image`` rules out the
threshold that keeps nearly everything (whose scatter also looks like one image-sized
blob). For the paper's other case, "very few remaining pixels that have a low variance",
a term ``- few_pixel_weight * ln(n / n_image)`` makes a compact sub-blob (a bright label)
lose against the whole object. (Measured on planted objects, noisy and noise-free: a plain
variance with a linear penalty cannot separate a whole-image blob, the object and a
compact part of it for any weight; without the log term a 190-pixel label won over a
54,000-pixel rendered box.)
All 150 candidates are scored at once from
per-difference-level moment sums. Then erode-dilate-erode cleans the mask; the appearance
is taken from the original image under the grown mask, so growing restores object pixels
rather than adding black ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ratslam.errors import ConfigError, InputError
from ratslam.objects.models import ObjectModel
from ratslam.objects.rfch import (
    RFCHConfig,
    object_histogram,
    pixel_descriptors,
    train_codebook,
)
from ratslam.objects.verify import VerifyConfig, extract_sift


@dataclass(frozen=True)
class TeachingConfig:
    """Defaults of background-differencing segmentation.

    ``thresholds``: inclusive range of candidate thresholds (grey levels).
    ``penalty_weight``: weight of the remaining-pixel fraction against the normalised variance.
    ``few_pixel_weight``: weight of ``-ln(remaining fraction)`` (too few pixels).
    ``blur_sigma``: Gaussian smoothing of both images before differencing (0 = none).
    ``erode1`` / ``dilate`` / ``erode2``: iterations of 3x3 morphology, in that order.
    ``min_pixels``: thresholds leaving fewer pixels score infinity.
    ``keep_largest_component``: optionally keep only the largest blob (not in the paper).
    ``crop_margin_px``: margin kept around the mask when storing a view.
    """

    thresholds: tuple[int, int] = (1, 150)
    penalty_weight: float = 1.0
    few_pixel_weight: float = 0.1
    blur_sigma: float = 1.0
    erode1: int = 1
    dilate: int = 3
    erode2: int = 2
    min_pixels: int = 20
    keep_largest_component: bool = False
    crop_margin_px: int = 4

    def __post_init__(self) -> None:
        lo, hi = self.thresholds
        if not (0 <= lo <= hi <= 254):
            raise ConfigError("need 0 <= lo <= hi <= 254", field="TeachingConfig.thresholds", value=self.thresholds)
        for name in ("erode1", "dilate", "erode2", "min_pixels", "crop_margin_px"):
            if getattr(self, name) < 0:
                raise ConfigError("must be >= 0", field=f"TeachingConfig.{name}", value=getattr(self, name))
        if self.penalty_weight < 0 or self.blur_sigma < 0 or self.few_pixel_weight < 0:
            raise ConfigError("must be >= 0", field="TeachingConfig.penalty_weight/blur_sigma", value=(self.penalty_weight, self.blur_sigma))


@dataclass(frozen=True)
class Segmentation:
    """Result of differencing: final mask, the chosen threshold and every candidate's score."""

    mask: np.ndarray  # (H, W) bool after erode-dilate-erode
    raw_mask: np.ndarray  # (H, W) bool, difference > threshold
    threshold: int
    thresholds: np.ndarray  # candidates
    scores: np.ndarray  # score of each candidate (inf where too few pixels)
    appearance: np.ndarray  # (H, W, 3) uint8: the original pixels under ``mask``, else 0


def _check_pair(empty: np.ndarray, with_object: np.ndarray) -> None:
    for name, img in (("empty", empty), ("with_object", with_object)):
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise InputError("expected uint8 RGB array (H, W, 3)", field=name, value=(img.shape, str(img.dtype)))
    if empty.shape != with_object.shape:
        raise InputError("images differ in shape", field="with_object", value=(empty.shape, with_object.shape))


def difference_image(empty: np.ndarray, with_object: np.ndarray, blur_sigma: float = 1.0) -> np.ndarray:
    """(H, W) uint8 largest per-channel absolute difference of the (smoothed) images."""
    _check_pair(empty, with_object)
    a, b = empty, with_object
    if blur_sigma > 0:
        a = cv2.GaussianBlur(a, (0, 0), blur_sigma)
        b = cv2.GaussianBlur(b, (0, 0), blur_sigma)
    return cv2.absdiff(a, b).max(axis=2)


def threshold_scores(diff: np.ndarray, config: TeachingConfig = TeachingConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Scores of every candidate threshold (pixels with ``diff > theta`` remain)."""
    h, w = diff.shape
    yy, xx = np.mgrid[0:h, 0:w]
    levels = diff.ravel().astype(np.intp)
    moments = [np.bincount(levels, weights=v.ravel().astype(np.float64), minlength=256) for v in (np.ones_like(xx), xx, yy, xx * xx, yy * yy)]
    # above[t] = sum over levels > t
    above = [np.concatenate([np.cumsum(m[::-1])[::-1][1:], [0.0]]) for m in moments]
    lo, hi = config.thresholds
    thetas = np.arange(lo, hi + 1)
    n, sx, sy, sxx, syy = (a[thetas] for a in above)
    safe = np.maximum(n, 1.0)
    variance = (sxx / safe - (sx / safe) ** 2) + (syy / safe - (sy / safe) ** 2)
    disk = safe / (2.0 * np.pi)  # variance of a disk of n pixels: r^2 / 2 with pi r^2 = n
    fraction = np.maximum(n, 1.0) / float(h * w)
    scores = variance / disk + config.penalty_weight * fraction - config.few_pixel_weight * np.log(fraction)
    scores = np.where(n >= max(config.min_pixels, 1), scores, np.inf)
    return thetas, scores


def clean_mask(mask: np.ndarray, config: TeachingConfig = TeachingConfig()) -> np.ndarray:
    """Erode-dilate-erode (3x3), optionally keeping only the largest component."""
    kernel = np.ones((3, 3), np.uint8)
    m = mask.astype(np.uint8)
    if config.erode1:
        m = cv2.erode(m, kernel, iterations=config.erode1)
    if config.dilate:
        m = cv2.dilate(m, kernel, iterations=config.dilate)
    if config.erode2:
        m = cv2.erode(m, kernel, iterations=config.erode2)
    if config.keep_largest_component and m.any():
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        if n > 2:
            m = (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    return m.astype(bool)


def segment_object(empty: np.ndarray, with_object: np.ndarray, config: TeachingConfig = TeachingConfig()) -> Segmentation:
    """Segment the object that appears in ``with_object`` but not in ``empty``."""
    diff = difference_image(empty, with_object, config.blur_sigma)
    thetas, scores = threshold_scores(diff, config)
    if not np.isfinite(scores).any():
        raise InputError("no threshold leaves enough differing pixels: is the object in view?", field="with_object", value=int(diff.max()))
    best = int(thetas[int(np.argmin(scores))])
    raw = diff > best
    mask = clean_mask(raw, config)
    if not mask.any():
        raise InputError("segmentation empty after erode-dilate-erode", field="with_object", value=best)
    appearance = np.where(mask[..., None], with_object, 0).astype(np.uint8)
    return Segmentation(mask=mask, raw_mask=raw, threshold=best, thresholds=thetas, scores=scores, appearance=appearance)


def _crop(image: np.ndarray, mask: np.ndarray, margin: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    rows, cols = np.nonzero(mask)
    y0, y1 = max(0, rows.min() - margin), min(mask.shape[0], rows.max() + 1 + margin)
    x0, x1 = max(0, cols.min() - margin), min(mask.shape[1], cols.max() + 1 + margin)
    return image[y0:y1, x0:x1].copy(), mask[y0:y1, x0:x1].copy(), (y0, x0)


def build_model(
    name: str,
    size_class: str,
    rfch_image: np.ndarray,
    rfch_mask: np.ndarray,
    sift_image: np.ndarray,
    sift_mask: np.ndarray,
    rfch_config: RFCHConfig = RFCHConfig(),
    verify_config: VerifyConfig = VerifyConfig(),
    seed: int = 0,
    crop_margin_px: int = 4,
    sift_reference_range_m: float = float("nan"),
) -> ObjectModel:
    """An :class:`ObjectModel` from two segmented views (full images plus masks)."""
    rfch_mask = np.asarray(rfch_mask, dtype=bool)
    sift_mask = np.asarray(sift_mask, dtype=bool)
    if not rfch_mask.any() or not sift_mask.any():
        raise InputError("empty object mask", field="rfch_mask/sift_mask", value=(int(rfch_mask.sum()), int(sift_mask.sum())))
    descriptors = pixel_descriptors(rfch_image, rfch_config)
    codebook = train_codebook(descriptors, rfch_mask, rfch_config, seed=seed)
    labels = codebook.label(descriptors)
    histogram = object_histogram(labels, rfch_mask, codebook.n_clusters, rfch_config.d_max)
    rows, cols = np.nonzero(rfch_mask)
    window_px = (int(rows.max() - rows.min() + 1), int(cols.max() - cols.min() + 1))
    keypoints, sift_desc = extract_sift(sift_image, sift_mask, verify_config)
    rfch_crop, rfch_mask_crop, _ = _crop(rfch_image, rfch_mask, crop_margin_px)
    sift_crop, sift_mask_crop, (y0, x0) = _crop(sift_image, sift_mask, crop_margin_px)
    keypoints = (keypoints - np.array([x0, y0], dtype=np.float32)).astype(np.float32)
    return ObjectModel(
        name=name,
        size_class=size_class,
        rfch_threshold=rfch_config.threshold(size_class),
        rfch_image=rfch_crop,
        rfch_mask=rfch_mask_crop,
        sift_image=sift_crop,
        sift_mask=sift_mask_crop,
        codebook=codebook,
        histogram=histogram,
        window_px=window_px,
        d_max=rfch_config.d_max,
        sift_keypoints=keypoints,
        sift_descriptors=sift_desc,
        sift_fraction=verify_config.match_fraction,
        sift_reference_range_m=sift_reference_range_m,
    )


def teach_object(
    name: str,
    size_class: str,
    sift_views: tuple[np.ndarray, np.ndarray],
    rfch_views: tuple[np.ndarray, np.ndarray],
    teaching_config: TeachingConfig = TeachingConfig(),
    rfch_config: RFCHConfig = RFCHConfig(),
    verify_config: VerifyConfig = VerifyConfig(),
    seed: int = 0,
) -> ObjectModel:
    """Teach from two (empty, with-object) image pairs: a close-up and a smaller view."""
    close = segment_object(*sift_views, config=teaching_config)
    small = segment_object(*rfch_views, config=teaching_config)
    return build_model(
        name,
        size_class,
        rfch_views[1],
        small.mask,
        sift_views[1],
        close.mask,
        rfch_config=rfch_config,
        verify_config=verify_config,
        seed=seed,
        crop_margin_px=teaching_config.crop_margin_px,
    )
