"""Teaching by background differencing, and saving/loading object models."""

import cv2
import numpy as np
import pytest

from ratslam.errors import InputError, StateFileError
from ratslam.objects import load_model, save_model
from ratslam.objects.teaching import TeachingConfig, difference_image, segment_object, teach_object, threshold_scores


def planted(seed, size=30, noise=3.0, shape="ellipse"):
    """Empty/with-object pair over a textured background plus the true object mask.

    The object has a bright label (higher contrast than the rest) and a patch painted in
    the background's own colour, as real objects do.
    """
    rng = np.random.default_rng(seed)
    h, w = 240, 320
    bg = cv2.resize(rng.integers(0, 255, (h // 10, w // 10, 3)).astype(np.uint8), (w, h), interpolation=cv2.INTER_LINEAR)
    obj, truth = bg.copy(), np.zeros((h, w), np.uint8)
    cx, cy = int(rng.integers(size + 10, w - size - 10)), int(rng.integers(size + 10, h - size - 10))
    colour = tuple(int(c) for c in rng.integers(0, 255, 3))
    if shape == "ellipse":
        for img, col in ((obj, colour), (truth, 1)):
            cv2.ellipse(img, (cx, cy), (size, int(size * 1.4)), 20, 0, 360, col, -1)
    else:
        for img, col in ((obj, colour), (truth, 1)):
            cv2.rectangle(img, (cx - size, cy - size), (cx + size, cy + size), col, -1)
        cv2.rectangle(obj, (cx - size // 3, cy - size // 3), (cx + size // 3, cy + size // 3), (255, 255, 255), -1)
    cv2.putText(obj, "AB", (cx - size // 2, cy + 5), cv2.FONT_HERSHEY_SIMPLEX, size / 40, (240, 240, 240), 2)
    hy, hx = cy - size // 2, cx + size // 4  # a small patch the colour of the background: a hole
    obj[hy : hy + 8, hx : hx + 8] = bg[hy : hy + 8, hx : hx + 8]
    e = np.clip(bg + rng.normal(0, noise, bg.shape), 0, 255).astype(np.uint8)
    o = np.clip(obj + rng.normal(0, noise, bg.shape), 0, 255).astype(np.uint8)
    return e, o, truth.astype(bool)


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.mark.parametrize("seed,size,noise,shape", [(0, 30, 3, "ellipse"), (1, 15, 2, "ellipse"), (2, 60, 5, "ellipse"),
                                                   (3, 25, 3, "box"), (4, 45, 4, "box"), (5, 70, 6, "box"),
                                                   (6, 30, 0, "box"), (7, 90, 0, "box"), (8, 60, 1, "box")])
def test_automatic_threshold_recovers_planted_mask(seed, size, noise, shape):
    empty, with_object, truth = planted(seed, size, noise, shape)
    seg = segment_object(empty, with_object)
    assert 1 <= seg.threshold <= 150
    assert iou(seg.mask, truth) >= 0.8
    # the chosen threshold beats a fixed low one, which keeps the noise
    assert iou(seg.raw_mask, truth) > iou(difference_image(empty, with_object) > 1, truth)


def test_score_picks_threshold_above_noise_and_below_object_contrast():
    empty, with_object, truth = planted(7, 35, 4)
    diff = difference_image(empty, with_object)
    thetas, scores = threshold_scores(diff)
    best = thetas[np.argmin(scores)]
    noise_level = np.percentile(diff[~truth], 99.5)
    assert best >= 0.5 * noise_level
    assert np.mean(diff[truth] > best) > 0.8


def test_growing_restores_original_pixels():
    empty, with_object, truth = planted(8, 30, 3)
    seg = segment_object(empty, with_object)
    np.testing.assert_array_equal(seg.appearance[seg.mask], with_object[seg.mask])
    assert not seg.appearance[~seg.mask].any()
    # dilation filled pixels the raw difference had missed (holes)
    assert (seg.mask & ~seg.raw_mask).sum() > 0


def test_no_object_raises():
    empty, _, _ = planted(9)
    with pytest.raises(InputError):
        segment_object(empty, empty.copy(), TeachingConfig(min_pixels=50))
    with pytest.raises(InputError):
        segment_object(empty, empty[:, :100])


@pytest.fixture(scope="module")
def model():
    empty, with_object, _ = planted(10, 40, 2, "box")
    close_e, close_o, _ = planted(11, 80, 2, "box")
    return teach_object("box", "large", (close_e, close_o), (empty, with_object))


def test_teach_object_builds_both_views(model):
    assert model.rfch_threshold == 0.25
    assert model.n_training_features > 20
    assert model.sift_threshold == pytest.approx(model.n_training_features / 20)
    assert model.histogram.sum() == pytest.approx(1.0)
    h, w = model.rfch_mask.shape
    assert abs(model.window_px[0] - 81) <= 6 and abs(model.window_px[1] - 81) <= 6
    assert model.rfch_image.shape[:2] == (h, w)
    assert np.all(model.sift_keypoints >= 0)


def test_model_round_trip_and_corrupt_files(model, tmp_path):
    path = save_model(model, tmp_path / "box.npz")
    back = load_model(path)
    assert back.name == "box" and back.size_class == "large" and back.window_px == model.window_px
    np.testing.assert_array_equal(back.histogram, model.histogram)
    np.testing.assert_array_equal(back.codebook.centers, model.codebook.centers)
    np.testing.assert_array_equal(back.sift_descriptors, model.sift_descriptors)
    np.testing.assert_array_equal(back.codebook.reject_radius, model.codebook.reject_radius)
    assert not list(tmp_path.glob("*.tmp"))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(StateFileError) as err:
        load_model(truncated)
    assert "truncated.npz" in str(err.value)
    np.savez(tmp_path / "partial.npz", version=np.int64(1), name=np.str_("x"))
    with pytest.raises(StateFileError, match="missing field"):
        load_model(tmp_path / "partial.npz")
    with pytest.raises(StateFileError):
        load_model(tmp_path / "absent.npz")
