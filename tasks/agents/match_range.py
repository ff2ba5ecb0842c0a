"""How far a verified object is, from how large its match is against the taught close-up.

The close-up was taught at a known range (``ObjectModel.sift_reference_range_m``); a match at
scale ``s`` (scene pixels per close-up pixel) at zoom ``z`` puts the object ``z * range / s``
away. A plane's homography gives the scale at the close-up's centre (along its vertical:
objects stand at any yaw, which foreshortens faces across, not up); a cylinder's label, the
matches' own spread.
"""

from __future__ import annotations

import numpy as np


def homography_scale(h: np.ndarray, centre) -> float:
    """Scale (scene px per close-up px) of a homography at a close-up point, along the close-up's
    vertical: objects stand at any yaw, which foreshortens their faces across, not up."""
    u, v = (float(c) for c in centre)
    p = h @ np.array([u, v, 1.0])
    jac = (h[:2, :2] * p[2] - np.outer(p[:2], h[2, :2])) / p[2] ** 2
    return float(np.hypot(*jac[:, 1]))


def match_scale(model, image: np.ndarray, points: np.ndarray, features=None) -> float | None:
    """Scale (scene px per close-up px) of a verified match: the median ratio of distances
    between matched points (scene / close-up) among the verification's inliers ``points``
    (``features``: the image's SIFT features, extracted once, else extracted here)."""
    from ratslam.objects.verify import extract_sift, ratio_matches

    scene_xy, scene_desc = features if features is not None else extract_sift(image)
    m = ratio_matches(model.sift_descriptors, scene_desc)
    if m.size == 0 or len(points) < 4:
        return None
    src, dst = model.sift_keypoints[m[:, 0]].astype(float), scene_xy[m[:, 1]].astype(float)
    near = np.min(np.hypot(*(dst[:, None, :] - np.asarray(points, float)[None]).transpose(2, 0, 1)), axis=1) < 2.0
    src, dst = src[near], dst[near]
    if len(src) < 4:
        return None
    i, j = np.triu_indices(len(src), 1)
    dm = np.hypot(*(src[i] - src[j]).T)
    ok = dm > 15.0
    if ok.sum() < 3:
        return None
    return float(np.median(np.hypot(*(dst[i] - dst[j]).T)[ok] / dm[ok]))


def verified_scale(result, model, image: np.ndarray, features=None) -> tuple[float | None, str]:
    """(scale, how) of a verification ``result`` against its taught ``model``: a plane's
    homography at the close-up's centre ("homography"), else a cylinder's label by the
    matches' own spread ("scale"; ``features`` as :func:`match_scale`'s). None when there is none."""
    if result.homography is not None:
        ch, cw = model.sift_image.shape[:2]
        return homography_scale(result.homography, (cw / 2, ch / 2)), "homography"
    return match_scale(model, image, result.scene_points, features), "scale"

