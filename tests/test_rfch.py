"""RFCH: co-occurrence histograms against hand and brute-force counts, scanning, detection."""

import itertools

import cv2
import numpy as np
import pytest

from ratslam.errors import ConfigError, InputError
from ratslam.objects import rfch
from ratslam.objects.teaching import build_model


def brute_histogram(labels, k, d_max):
    """Unordered pairs of distinct pixels closer than d_max, by a double loop."""
    h, w = labels.shape
    hist = np.zeros((k, k))
    pixels = list(itertools.product(range(h), range(w)))
    for i, (y0, x0) in enumerate(pixels):
        for y1, x1 in pixels[i + 1 :]:
            if (y1 - y0) ** 2 + (x1 - x0) ** 2 < d_max**2:
                a, b = labels[y0, x0], labels[y1, x1]
                if 0 <= a < k and 0 <= b < k:
                    hist[min(a, b), max(a, b)] += 1
    return hist


def test_hand_counted_histogram():
    labels = np.array([[0, 1], [1, 0]])
    # d_max 1.5: 2 horizontal + 2 vertical {0,1} pairs, diagonal {0,0}, anti-diagonal {1,1}
    counts = rfch.cooccurrence_histogram(labels, 2, 1.5, normalise=False)
    np.testing.assert_array_equal(counts, [[1, 4], [0, 1]])
    hist = rfch.cooccurrence_histogram(labels, 2, 1.5)
    np.testing.assert_allclose(hist, np.array([[1, 4], [0, 1]]) / 6.0)


def test_histogram_equals_brute_force_and_ignores_unlabelled():
    rng = np.random.default_rng(3)
    labels = rng.integers(-1, 5, (9, 11))  # -1 = outside the mask
    for d_max in (1.5, 2.0, 3.0):
        got = rfch.cooccurrence_histogram(labels, 5, d_max, normalise=False)
        np.testing.assert_array_equal(got, brute_histogram(labels, 5, d_max))


def test_intersection_with_itself_is_one():
    rng = np.random.default_rng(0)
    hist = rfch.cooccurrence_histogram(rng.integers(0, 8, (30, 30)), 8, 3.0)
    assert rfch.histogram_intersection(hist, hist) == pytest.approx(1.0)
    other = rfch.cooccurrence_histogram(rng.integers(0, 4, (30, 30)), 8, 3.0)
    assert rfch.histogram_intersection(hist, other) < 0.6


def test_scan_votes_equal_brute_force_window_histograms():
    """Every window's vote = intersection of the model with pairs whose first pixel is inside."""
    rng = np.random.default_rng(1)
    k, cell, d_max = 4, 4, 2.0
    labels = rng.integers(0, k + 1, (16, 20))  # label k = unlabelled
    model = rfch.cooccurrence_histogram(rng.integers(0, k, (12, 12)), k, d_max)
    win = (2, 3)
    votes = rfch.scan_labels(labels, model, win, cell, d_max)
    assert votes.shape == (4, 5)
    h, w = labels.shape
    offsets = rfch.pair_offsets(d_max)
    for i, j in itertools.product(range(4), range(5)):
        r0, c0 = max(0, i - win[0] // 2), max(0, j - win[1] // 2)
        r1, c1 = min(4, i - win[0] // 2 + win[0]), min(5, j - win[1] // 2 + win[1])
        hist, total = np.zeros((k, k)), 0
        for y in range(r0 * cell, r1 * cell):
            for x in range(c0 * cell, c1 * cell):
                for dy, dx in offsets:
                    if 0 <= y + dy < h and 0 <= x + dx < w:
                        total += 1
                        a, b = labels[y, x], labels[y + dy, x + dx]
                        if a < k and b < k:
                            hist[min(a, b), max(a, b)] += 1
        expected = np.minimum(hist / total, model).sum()
        assert votes[i, j] == pytest.approx(expected, abs=1e-5)


def _object_scene(seed):
    rng = np.random.default_rng(seed)
    scene = cv2.resize(rng.integers(0, 255, (30, 40, 3)).astype(np.uint8), (320, 240), interpolation=cv2.INTER_NEAREST)
    scene = cv2.GaussianBlur(scene, (0, 0), 2)
    obj = np.zeros((40, 30, 3), np.uint8)
    obj[:] = (200, 40, 40)
    obj[12:22] = (240, 230, 60)
    cv2.putText(obj, "R", (6, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (20, 20, 200), 2)
    return scene, obj


def _trained_red_model():
    """The red test object taught from scene 0 (placed at rows 100-140, columns 200-230)."""
    scene, obj = _object_scene(0)
    train = scene.copy()
    train[100:140, 200:230] = obj
    mask = np.zeros((240, 320), bool)
    mask[100:140, 200:230] = True
    return build_model("red", "small", train, mask, train, mask), obj


def test_scan_finds_the_object_where_it_is():
    model, obj = _trained_red_model()
    test_scene, _ = _object_scene(1)  # another background, object elsewhere
    test_scene[40:80, 60:90] = obj
    votes = rfch.scan(test_scene, [model])["red"]
    assert votes.votes.shape == (30, 40)
    row, col = np.unravel_index(np.argmax(votes.votes), votes.votes.shape)
    assert abs(row - 7.5) <= 2 and abs(col - 9.5) <= 2
    hyps = votes.hypotheses()
    assert len(hyps) > 0 and votes.votes[tuple(hyps[0])] == votes.votes.max()
    centres = votes.cell_centres_px(hyps)
    assert np.all(np.hypot(centres[:, 0] - 75, centres[:, 1] - 60) < 40)  # all hypotheses near the object
    empty, _ = _object_scene(2)
    assert rfch.scan(empty, [model])["red"].votes.max() < votes.votes.max() / 2


def test_codebook_deterministic_and_labels_nearest_centre():
    rng = np.random.default_rng(5)
    img = rng.integers(0, 255, (40, 50, 3)).astype(np.uint8)
    desc = rfch.pixel_descriptors(img)
    mask = np.ones((40, 50), bool)
    a = rfch.train_codebook(desc, mask, seed=3)
    b = rfch.train_codebook(desc, mask, seed=3)
    np.testing.assert_array_equal(a.centers, b.centers)
    cfg = rfch.RFCHConfig(reject_factor=0.0)
    cb = rfch.train_codebook(desc, mask, cfg, seed=3)
    labels = cb.label(desc)
    x = (desc.reshape(-1, desc.shape[2]) - cb.mean) / cb.scale
    ref = np.argmin(((x[:, None, :] - cb.centers[None]) ** 2).sum(-1), axis=1)
    assert np.mean(labels.ravel() == ref) > 0.999  # float32 ties aside


def test_bad_inputs_raise_project_errors():
    with pytest.raises(ConfigError):
        rfch.RFCHConfig(n_clusters=1)
    with pytest.raises(InputError):
        rfch.pixel_descriptors(np.zeros((10, 10), np.uint8))
    with pytest.raises(ConfigError):
        rfch.RFCHConfig().threshold("medium")


def test_background_threshold_rises_above_background_votes():
    model, obj = _trained_red_model()
    empty, _ = _object_scene(3)
    t = rfch.background_threshold(model, [empty], quantile=1.0, margin=0.01)
    assert t >= 0.2
    assert rfch.scan(empty, [model])["red"].votes.max() < t


def test_shared_pair_grid_gives_the_same_votes_and_unlabelled_scene_votes_zero():
    """One PairGrid reused across label images (its padded frame is a buffer) changes nothing."""
    rng = np.random.default_rng(7)
    k, cell, d_max = 5, 4, 3.0
    model = rfch.cooccurrence_histogram(rng.integers(0, k, (10, 10)), k, d_max)
    grid = rfch.PairGrid((18, 22), cell, d_max)
    for _ in range(3):
        labels = rng.integers(0, k + 1, (18, 22))
        shared = rfch.scan_labels(labels, model, (2, 2), cell, d_max, grid)
        fresh = rfch.scan_labels(labels, model, (2, 2), cell, d_max)
        np.testing.assert_array_equal(shared, fresh)
    blank = rfch.scan_labels(np.full((18, 22), k), model, (2, 2), cell, d_max, grid)
    assert blank.shape == (5, 6) and not blank.any()
