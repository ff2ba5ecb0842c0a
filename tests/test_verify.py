"""SIFT verification on synthetic scenes: the object's label pasted with scale and rotation."""

import cv2
import numpy as np
import pytest

import assets
from ratslam.errors import ConfigError
from ratslam.objects.teaching import build_model
from ratslam.objects.verify import VerifyConfig, extract_sift, verify


def front_label(name):
    """The front face of a shipped box texture (RGB)."""
    tex = cv2.cvtColor(cv2.imread(str(assets.path("objects", f"{name}.png"))), cv2.COLOR_BGR2RGB)
    import json

    entry = next(e for e in json.loads(assets.path("objects", "objects.json").read_text())["objects"] if e["name"] == name)
    w, _, h = (int(round(s * 2000)) for s in entry["size_m"])
    return tex[:h, :w].copy()


def clutter(seed, shape=(480, 640)):
    rng = np.random.default_rng(seed)
    img = np.full((*shape, 3), 180, np.uint8)
    img[:] = rng.integers(60, 200, 3)
    for _ in range(60):
        colour = tuple(int(c) for c in rng.integers(0, 255, 3))
        x, y = int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0]))
        kind = rng.integers(3)
        if kind == 0:
            cv2.circle(img, (x, y), int(rng.integers(5, 40)), colour, -1)
        elif kind == 1:
            cv2.rectangle(img, (x, y), (x + int(rng.integers(10, 80)), y + int(rng.integers(10, 80))), colour, -1)
        else:
            word = "".join(chr(c) for c in rng.integers(97, 123, 5))  # handwriting, not the labels' fonts
            cv2.putText(img, word, (x, y), cv2.FONT_HERSHEY_SCRIPT_SIMPLEX, float(rng.uniform(0.5, 1.5)), colour, 2)
    noise = rng.normal(0, 3, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def paste(scene, patch, scale, angle_deg, centre):
    """Warp ``patch`` by scale/rotation about its centre onto ``scene`` at ``centre``."""
    h, w = patch.shape[:2]
    m = cv2.getRotationMatrix2D((w / 2, h / 2), angle_deg, scale)
    m[:, 2] += np.array(centre) - np.array([w / 2, h / 2])
    size = (scene.shape[1], scene.shape[0])
    warped = cv2.warpAffine(patch, m, size, flags=cv2.INTER_AREA)
    mask = cv2.warpAffine(np.full((h, w), 255, np.uint8), m, size) > 127
    out = scene.copy()
    out[mask] = warped[mask]
    return out


@pytest.fixture(scope="module")
def rice():
    label = front_label("rice")
    mask = np.ones(label.shape[:2], bool)
    small = cv2.resize(label, (label.shape[1] // 4, label.shape[0] // 4), interpolation=cv2.INTER_AREA)
    return build_model("rice", "large", small, np.ones(small.shape[:2], bool), label, mask)


@pytest.mark.parametrize("scale,angle,seed", [(0.7, 0, 0), (0.5, 25, 1), (1.0, -40, 2), (0.35, 10, 3)])
def test_accepts_object_pasted_into_clutter(rice, scale, angle, seed):
    scene = paste(clutter(seed), rice.sift_image, scale, angle, (380, 240))
    result = verify(rice, scene)
    assert result.recognised, (result.n_matches, result.threshold)
    assert result.threshold == pytest.approx(max(8, rice.n_training_features / 20))
    assert np.linalg.norm(result.centre_px() - np.array([380, 240])) < 40
    assert result.homography is not None
    h, w = rice.sift_image.shape[:2]
    centre = cv2.perspectiveTransform(np.array([[[w / 2, h / 2]]], np.float64), result.homography)[0, 0]
    assert np.linalg.norm(centre - np.array([380, 240])) < 5
    plain = verify(rice, scene, VerifyConfig(use_homography=False))  # ratio test only
    assert plain.recognised and plain.n_matches >= result.n_matches


@pytest.mark.parametrize("seed", range(4, 10))
def test_rejects_scenes_without_the_object(rice, seed):
    scene = clutter(seed)
    if seed % 2 == 0:  # a distractor sharing the rice package's colours
        scene = paste(scene, front_label("cereal_box"), 0.6, 5 * seed, (300, 240))
    result = verify(rice, scene)
    assert not result.recognised, (result.n_matches, result.threshold)
    assert result.n_matches <= result.threshold


def test_features_respect_the_mask_and_config_checks():
    img = clutter(11)
    mask = np.zeros(img.shape[:2], bool)
    mask[100:300, 100:300] = True
    xy, desc = extract_sift(img, mask)
    assert len(xy) == len(desc) > 10 and desc.shape[1] == 128
    assert np.all((xy >= 95) & (xy <= 305))
    empty_xy, empty_desc = extract_sift(np.zeros((50, 50, 3), np.uint8))
    assert empty_xy.shape == (0, 2) and empty_desc.shape == (0, 128)
    with pytest.raises(ConfigError):
        VerifyConfig(ratio=1.5)


def wrapped_view(label, turn_deg, cover_deg=200.0):
    """Orthographic view of ``label`` wrapped round an upright cylinder (covering ``cover_deg``
    of it), turned by ``turn_deg`` about its axis: each column x sees arc angle asin(x / R)."""
    h, w = label.shape[:2]
    radius = w / np.radians(cover_deg)
    xs = np.arange(-int(radius), int(radius) + 1, dtype=np.float64)
    phi = np.arcsin(np.clip(xs / radius, -1, 1)) + np.radians(turn_deg)
    s = phi * radius + w / 2
    map_x = np.tile(s.astype(np.float32), (h, 1))
    map_y = np.tile(np.arange(h, dtype=np.float32)[:, None], (1, xs.size))
    view = cv2.remap(label, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(128, 128, 128))
    inside = (s >= 0) & (s < w - 1) & (np.abs(xs) < 0.97 * radius)
    return view[:, inside]


@pytest.fixture(scope="module")
def can():
    """A label on a cylinder, taught facing the camera, marked as a cylinder."""
    from dataclasses import replace

    label = front_label("rice")
    taught = wrapped_view(label, 0.0)
    small = cv2.resize(taught, (taught.shape[1] // 4, taught.shape[0] // 4), interpolation=cv2.INTER_AREA)
    model = build_model("can", "small", small, np.ones(small.shape[:2], bool), taught, np.ones(taught.shape[:2], bool))
    return replace(model, surface="cylinder"), label


@pytest.mark.parametrize("turn,scale,seed", [(35.0, 0.6, 20), (-40.0, 0.5, 21), (45.0, 0.7, 22)])
def test_cylinder_model_recognises_a_turned_wrapped_label_at_least_as_well_as_a_homography(can, turn, scale, seed):
    from dataclasses import replace

    model, label = can
    scene = paste(clutter(seed), wrapped_view(label, turn), scale, 0, (330, 240))
    curved = verify(model, scene)
    planar = verify(replace(model, surface="plane"), scene)
    assert curved.n_matches >= planar.n_matches
    assert curved.recognised, (curved.n_matches, curved.threshold, planar.n_matches)
    assert np.linalg.norm(curved.centre_px() - np.array([330, 240])) < 40


@pytest.mark.parametrize("seed", range(30, 36))
def test_cylinder_model_rejects_scenes_without_the_object(can, seed):
    model, _ = can
    scene = clutter(seed)
    if seed % 2 == 0:  # a distractor sharing the colours
        scene = paste(scene, front_label("cereal_box"), 0.6, 5 * seed, (300, 240))
    result = verify(model, scene)
    assert not result.recognised, (result.n_matches, result.threshold)
