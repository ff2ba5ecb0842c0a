"""SIFT verification of a zoomed-in hypothesis (paper 004, III-C).

The close-up training view's SIFT descriptors are matched to the scene's with Lowe's ratio
test; the object is recognised when the number of matches exceeds an object-dependent
threshold, by default 1/20 of its training features (never fewer than ``min_matches``).
Matches are cross-checked, counted once per location, and (by default, switchable) must
agree on a RANSAC homography.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ratslam.errors import ConfigError, InputError


@dataclass(frozen=True)
class VerifyConfig:
    """Defaults of SIFT verification.

    ``ratio``: Lowe's ratio test (best / second best distance).
    ``mutual``: keep a match only if the model feature is also the scene feature's nearest
    model feature (cross-check; removes many-to-one matches on generic corners).
    ``dedupe_px``: count one match per location (grid of this size) in scene and model.
    ``match_fraction``: recognised when matches > this fraction of training features.
    ``min_matches``: floor on that threshold (an object with few features is not
    recognised from a handful of chance matches).
    ``use_homography``: count only RANSAC homography inliers (on by default: in synthetic
    clutter made of the labels' own primitives, ratio-test matches alone reached 10-23
    on scenes without the object, above 1/20 of 182 training features; inliers stayed <= 6).
    ``ransac_px``: RANSAC inlier distance (px). A label on a cylinder is no plane: turned
    20-40 deg from the close-up, the cup and soda can at 3 m (12x) kept 12-22 ratio-test
    matches but 5-14 inliers at 5 px; 10 px kept 1-4 more but left the 3 m recognition
    rates of seeds 0-2 unchanged (SIFT true positives +0.03), so the stricter 5 px stays.
    ``curved_samples``: RANSAC samples of the cylinder model (objects whose model says
    ``surface == "cylinder"``): a label wrapped on an upright cylinder maps to the scene by
    x' = a0 + a1 x + a2 y + a3 x^2, y' = b0 + b1 x + b2 y + b3 x y (4-point minimal sample, as
    a homography), inliers within ``curved_ransac_px``; the fit must keep orientation and its
    inliers must span ``min_spread`` of the model features' extent in x and in y. Measured on
    office_small seeds 0-2 (8 px vs the 5 px of the plane model): 3 m zoom rates unchanged
    (0.9/0.8/0.8), SIFT true positives +0.003/+0.018, false positives 0: in most failing
    views the cup has fewer than 9 ratio-test matches before any geometric check.
    ``max_features``: cap on SIFT features per image (0 = no cap).
    ``contrast_threshold`` / ``octave_layers`` / ``sigma``: OpenCV's SIFT detector settings
    (its defaults; 0.02 added ~10 % features on the labels, not more matches).
    """

    ratio: float = 0.8
    mutual: bool = True
    dedupe_px: float = 3.0
    match_fraction: float = 1.0 / 20.0
    min_matches: int = 8
    use_homography: bool = True
    ransac_px: float = 5.0
    curved_samples: int = 400
    curved_ransac_px: float = 8.0
    min_spread: float = 0.3
    max_features: int = 0
    flann_trees: int = 4
    flann_checks: int = 64
    contrast_threshold: float = 0.04
    octave_layers: int = 3
    sigma: float = 1.6

    def __post_init__(self) -> None:
        if not (0.0 < self.ratio < 1.0):
            raise ConfigError("must be in (0, 1)", field="VerifyConfig.ratio", value=self.ratio)
        if not (0.0 < self.match_fraction <= 1.0):
            raise ConfigError("must be in (0, 1]", field="VerifyConfig.match_fraction", value=self.match_fraction)
        if self.min_matches < 0 or self.max_features < 0:
            raise ConfigError("must be >= 0", field="VerifyConfig.min_matches/max_features", value=(self.min_matches, self.max_features))


@dataclass(frozen=True)
class Verification:
    """Outcome of matching one object against one image."""

    name: str
    recognised: bool
    n_matches: int  # ratio-test matches (homography inliers if enabled)
    threshold: float
    n_training_features: int
    scene_points: np.ndarray  # (n, 2) matched (x, y) in the scene
    homography: np.ndarray | None  # 3x3 model->scene when estimated

    def centre_px(self) -> np.ndarray | None:
        """Median matched scene position (x, y): where the object is, if recognised."""
        return None if self.scene_points.size == 0 else np.median(self.scene_points, axis=0)


def _gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise InputError("expected a uint8 image", field="image", value=(image.shape, str(image.dtype)))
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image


def extract_sift(image: np.ndarray, mask: np.ndarray | None = None, config: VerifyConfig = VerifyConfig()) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoint positions (n, 2) float32 (x, y) and descriptors (n, 128) float32."""
    gray = _gray(image)
    sift = cv2.SIFT_create(nfeatures=config.max_features, nOctaveLayers=config.octave_layers,
                           contrastThreshold=config.contrast_threshold, sigma=config.sigma)
    m = None if mask is None else np.asarray(mask, dtype=np.uint8) * 255
    keypoints, desc = sift.detectAndCompute(gray, m)
    if desc is None or len(keypoints) == 0:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    xy = np.array([kp.pt for kp in keypoints], dtype=np.float32)
    return xy, desc.astype(np.float32)


def ratio_matches(model_desc: np.ndarray, scene_desc: np.ndarray, config: VerifyConfig = VerifyConfig()) -> np.ndarray:
    """(n, 2) index pairs (model, scene) passing the ratio test (FLANN kd-trees)."""
    if model_desc.shape[0] == 0 or scene_desc.shape[0] < 2:
        return np.zeros((0, 2), np.int64)
    matcher = cv2.FlannBasedMatcher({"algorithm": 1, "trees": config.flann_trees}, {"checks": config.flann_checks})
    pairs = matcher.knnMatch(model_desc, scene_desc, k=2)
    good = [(m.queryIdx, m.trainIdx) for m, n in (p for p in pairs if len(p) == 2) if m.distance < config.ratio * n.distance]
    good = np.array(good, dtype=np.int64).reshape(-1, 2)
    if config.mutual and good.size:
        back = cv2.FlannBasedMatcher({"algorithm": 1, "trees": config.flann_trees}, {"checks": config.flann_checks})
        reverse = back.knnMatch(scene_desc[good[:, 1]], model_desc, k=1)
        nearest = np.array([r[0].trainIdx if r else -1 for r in reverse], dtype=np.int64)
        good = good[nearest == good[:, 0]]
    return good


def _distinct(matches: np.ndarray, scene_xy: np.ndarray, model_xy: np.ndarray, px: float) -> np.ndarray:
    """One match per scene location and per model location (SIFT puts several keypoints,
    one per orientation, on one blob; a cluster of those is not independent evidence)."""
    keep = np.ones(matches.shape[0], dtype=bool)
    for points in (scene_xy[matches[:, 1]], model_xy[matches[:, 0]]):
        cells = np.floor(points / px).astype(np.int64)
        _, first = np.unique(cells[:, 0] * 1_000_003 + cells[:, 1], return_index=True)
        unique = np.zeros_like(keep)
        unique[first] = True
        keep &= unique
    return matches[keep]


def _curved_inliers(src: np.ndarray, dst: np.ndarray, extent: np.ndarray, config: VerifyConfig,
                    rng: np.random.Generator) -> np.ndarray:
    """Inlier mask of the best cylinder-label model (see ``VerifyConfig.curved_samples``)."""
    n = src.shape[0]
    best = np.zeros(n, dtype=bool)
    if n < 5:
        return best
    centre = src.mean(axis=0)
    scale = max(float(np.abs(src - centre).max()), 1e-6)
    u, v = ((src - centre) / scale).T

    def design(uu, vv):
        one = np.ones_like(uu)
        return np.stack([one, uu, vv, uu * uu], -1), np.stack([one, uu, vv, uu * vv], -1)

    ax, ay = design(u, v)  # (n, 4) each
    samples = np.argsort(rng.random((config.curved_samples, n)), axis=1)[:, :4]
    sx, sy = ax[samples], ay[samples]  # (k, 4, 4)
    ok = (np.abs(np.linalg.det(sx)) > 1e-9) & (np.abs(np.linalg.det(sy)) > 1e-9)
    if not ok.any():
        return best
    px = np.linalg.solve(sx[ok], dst[samples[ok], 0][..., None])[..., 0]  # (k, 4)
    py = np.linalg.solve(sy[ok], dst[samples[ok], 1][..., None])[..., 0]
    err = np.hypot(px @ ax.T - dst[:, 0], py @ ay.T - dst[:, 1])  # (k, n)
    inl = err < config.curved_ransac_px
    for _ in range(2):  # refit on the best sample's inliers, then recount
        pick = inl[int(np.argmax(inl.sum(axis=1)))]
        if pick.sum() < 5:
            return best
        cx = np.linalg.lstsq(ax[pick], dst[pick, 0], rcond=None)[0]
        cy = np.linalg.lstsq(ay[pick], dst[pick, 1], rcond=None)[0]
        inl = (np.hypot(ax @ cx - dst[:, 0], ay @ cy - dst[:, 1]) < config.curved_ransac_px)[None]
    keep = inl[0]
    if keep.sum() < 5:
        return best
    uk = u[keep]
    # orientation kept over the inliers' span: dx'/dx > 0 and dy'/dy > 0 (no mirror / fold)
    if (cx[1] + 2 * cx[3] * uk).min() <= 0 or (cy[2] + cy[3] * uk).min() <= 0:
        return best
    spread = (src[keep].max(axis=0) - src[keep].min(axis=0)) / np.maximum(extent, 1e-6)
    if (spread < config.min_spread).any():
        return best
    return keep


def verify(model, image: np.ndarray, config: VerifyConfig = VerifyConfig(), scene_features=None) -> Verification:
    """Match ``model`` (an ObjectModel) against ``image``; ``scene_features`` may be reused."""
    scene_xy, scene_desc = scene_features if scene_features is not None else extract_sift(image, None, config)
    matches = ratio_matches(model.sift_descriptors, scene_desc, config)
    if matches.size and config.dedupe_px > 0:
        matches = _distinct(matches, scene_xy, model.sift_keypoints, config.dedupe_px)
    n_train = model.n_training_features
    threshold = max(float(config.min_matches), config.match_fraction * n_train)
    points = scene_xy[matches[:, 1]] if matches.size else np.zeros((0, 2), np.float32)
    homography = None
    count = int(matches.shape[0])
    if config.use_homography and count >= 4:
        src = model.sift_keypoints[matches[:, 0]].reshape(-1, 1, 2)
        dst = points.reshape(-1, 1, 2)
        homography, inliers = cv2.findHomography(src, dst, cv2.RANSAC, config.ransac_px)
        if homography is None or inliers is None:
            count, points = 0, np.zeros((0, 2), np.float32)
        else:
            keep = inliers.ravel().astype(bool)
            count, points = int(keep.sum()), points[keep]
        if getattr(model, "surface", "plane") == "cylinder":
            kp = model.sift_keypoints
            extent = kp.max(axis=0) - kp.min(axis=0) if kp.shape[0] else np.ones(2, np.float32)
            rng = np.random.default_rng(matches.shape[0])  # deterministic per call
            curved = _curved_inliers(src.reshape(-1, 2).astype(np.float64), dst.reshape(-1, 2).astype(np.float64),
                                     extent.astype(np.float64), config, rng)
            if curved.sum() > count:
                count, points, homography = int(curved.sum()), scene_xy[matches[curved, 1]], None
    elif config.use_homography:
        count, points = 0, np.zeros((0, 2), np.float32)
    return Verification(
        name=model.name,
        recognised=count > threshold,
        n_matches=count,
        threshold=threshold,
        n_training_features=n_train,
        scene_points=np.asarray(points, np.float32),
        homography=homography,
    )
