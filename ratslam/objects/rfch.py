"""Receptive field co-occurrence histograms (RFCH) for object hypotheses (paper 004, III-B).

Each pixel gets a descriptor (gradient magnitude and Laplacian of the intensity at a few
scales, optionally normalised colour). The descriptors of an object's training pixels are
clustered by k-means; a pixel's label is its nearest cluster centre, or ``K`` ("no cluster")
when it is farther than the codebook's reject radius from every centre. An RFCH is the
normalised histogram of unordered label pairs ``{a, b}`` over all pixel pairs closer than
``d_max``; two RFCHs are compared by histogram intersection.

Scanning a scene is vectorised: the image is labelled once per codebook, every pixel pair
whose first pixel is labelled (one gather per neighbour offset) is binned into the
vote-matrix cell of its first pixel with one ``np.bincount``, and per-window histograms for
all windows at once come from an un-normalised separable box filter over the cell grid. A
window's histogram is normalised by *all* its pixel pairs (a geometric count), so pairs
touching unlabelled (rejected) pixels lower the vote. Five objects on a 320x240 image:
about 31 ms (``benchmarks/speed/rfch_speed.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ratslam.errors import ConfigError, InputError


@dataclass(frozen=True)
class RFCHConfig:
    """Defaults of the RFCH hypothesis generator.

    ``scales``: Gaussian sigmas (px) of the gradient-magnitude and Laplacian responses.
    ``use_colour``: append normalised chromaticity (r, g) to each descriptor (on: measured on
    rendered office views, the best window on the object beat the best one elsewhere in
    76 % of views with colour, 45 % without, with 124 against 217 false hypotheses per image
    at equal rejection; see benchmarks/kinds/object_recognition.py ``rfch_study``).
    ``n_clusters``: k-means codebook size per object.
    ``d_max``: pixel pairs strictly closer than this (px) are counted.
    ``cell_px``: vote-matrix cell size (px); windows move one cell at a time.
    ``reject_quantile`` / ``reject_factor``: a pixel farther from every centre than
    ``reject_factor`` times this quantile of the training distances is unlabelled
    (``reject_factor=0`` labels every pixel); the quantile is taken per centre over the
    training pixels nearest to it, floored at ``min_reject_radius`` (standardised units).
    Measured on 33 rendered 1x office views (2-5 m), hypothesis recall / false hypotheses
    per 320x240 image: per-centre radius x1.5: 0.91 / 16.5 (x1.3: 0.76 / 8.2, x2: 0.97 /
    124); one global radius x1.3: 0.94 / 72 (x1.2: 0.85 / 32); no rejection: 0.97 / 167. 1.3: recall 0.94 at 72 false hypotheses per
    320x240 image on rendered offices (1.0: 0.67 / 2.6; 1.5: 0.94 / 112; none: 0.97 / 167).
    ``threshold_small`` / ``threshold_large``: vote thresholds of the paper (T = 0.2 / 0.25).
    """

    scales: tuple[float, ...] = (1.0, 2.0, 4.0)
    use_colour: bool = True
    n_clusters: int = 24
    d_max: float = 3.0
    cell_px: int = 8
    kmeans_iterations: int = 25
    max_training_pixels: int = 20000
    reject_quantile: float = 0.95
    reject_factor: float = 1.5
    min_feature_std: float = 0.02
    min_reject_radius: float = 0.5
    threshold_small: float = 0.2
    threshold_large: float = 0.25

    def __post_init__(self) -> None:
        checks = {
            "scales": len(self.scales) > 0 and all(s > 0 for s in self.scales),
            "n_clusters": 2 <= self.n_clusters <= 255,
            "d_max": 1.0 < self.d_max <= 16.0,
            "cell_px": 1 <= self.cell_px <= 128,
            "kmeans_iterations": self.kmeans_iterations >= 1,
            "max_training_pixels": self.max_training_pixels >= self.n_clusters,
            "reject_quantile": 0.0 < self.reject_quantile <= 1.0,
            "reject_factor": self.reject_factor >= 0.0,
            "min_feature_std": self.min_feature_std > 0.0,
            "min_reject_radius": self.min_reject_radius > 0.0,
            "threshold_small": 0.0 <= self.threshold_small <= 1.0,
            "threshold_large": 0.0 <= self.threshold_large <= 1.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError("out of range", field=f"RFCHConfig.{name}", value=getattr(self, name))

    def threshold(self, size_class: str) -> float:
        """The paper's vote threshold for a 'small' (8-10 cm) or 'large' object."""
        if size_class == "small":
            return self.threshold_small
        if size_class == "large":
            return self.threshold_large
        raise ConfigError("must be 'small' or 'large'", field="size_class", value=size_class)


@dataclass(frozen=True)
class Codebook:
    """k-means centres in standardised descriptor space plus the standardisation."""

    centers: np.ndarray  # (K, D) float32, standardised units
    mean: np.ndarray  # (D,) float32
    scale: np.ndarray  # (D,) float32
    reject_radius: np.ndarray  # (K,) standardised distance per centre; inf = never reject

    @property
    def n_clusters(self) -> int:
        return int(self.centers.shape[0])

    def label(self, descriptors: np.ndarray) -> np.ndarray:
        """Nearest-centre label of every descriptor (H, W, D); ``K`` where rejected."""
        return self.label_prepared(prepare_descriptors(descriptors), descriptors.shape[:-1])

    def _weights(self) -> np.ndarray:
        """(K + 1, 2D + 1) rows: squared distance minus |x|^2 per centre, then |x|^2.

        With x = (d - mean) / scale: |x - c|^2 = |x|^2 - 2 d.(c/s) + 2 mean.(c/s) + |c|^2,
        and |x|^2 = d^2.(1/s^2) - 2 d.(mean/s^2) + |mean/s|^2, all linear in [d, d^2, 1].
        """
        c, mu, s = self.centers.astype(np.float64), self.mean.astype(np.float64), self.scale.astype(np.float64)
        k, d = c.shape
        w = np.zeros((k + 1, 2 * d + 1))
        w[:k, :d] = -2.0 * c / s
        w[:k, 2 * d] = 2.0 * (c / s) @ mu + (c * c).sum(1)
        w[k, :d] = -2.0 * mu / s**2
        w[k, d : 2 * d] = 1.0 / s**2
        w[k, 2 * d] = ((mu / s) ** 2).sum()
        return w.astype(np.float32)

    def label_prepared(self, prepared: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """Labels from :func:`prepare_descriptors` output (shared by all codebooks)."""
        k = self.n_clusters
        scores = _small_matmul(self._weights(), prepared)  # (K + 1, N)
        best = scores[:k].min(axis=0)
        labels = np.full(best.shape, k, dtype=np.int32)
        for i in range(k - 1, -1, -1):  # lowest index wins ties, like argmin
            np.copyto(labels, np.int32(i), where=scores[i] == best)
        radius = np.asarray(self.reject_radius, dtype=np.float32).reshape(-1)
        if np.isfinite(radius).any():
            limit = (radius * radius)[labels] if radius.size == k else np.full(labels.shape, radius[0] ** 2, np.float32)
            labels[best + scores[k] > limit] = k
        return labels.reshape(shape)


def _small_matmul(a: np.ndarray, b: np.ndarray, step: int = 512) -> np.ndarray:
    """``a @ b`` in column blocks small enough that OpenBLAS stays single-threaded.

    On a loaded 2-core machine one threaded product of this size took 20+ ms (median)
    against 1 ms for the blocked one.
    """
    out = np.empty((a.shape[0], b.shape[1]), dtype=np.float32)
    for start in range(0, b.shape[1], step):
        np.matmul(a, b[:, start : start + step], out=out[:, start : start + step])
    return out


def prepare_descriptors(descriptors) -> np.ndarray:
    """(2D + 1, N) float32 rows [d; d^2; 1] so labelling is one matrix product per codebook.

    ``descriptors``: an (H, W, D) array or a list of D (H, W) channels.
    """
    channels = [descriptors[..., j] for j in range(descriptors.shape[-1])] if isinstance(descriptors, np.ndarray) else list(descriptors)
    d = len(channels)
    n = channels[0].size
    out = np.empty((2 * d + 1, n), dtype=np.float32)
    for j, ch in enumerate(channels):
        out[j] = ch.ravel()
        np.multiply(out[j], out[j], out=out[d + j])
    out[2 * d] = 1.0
    return out


@dataclass(frozen=True)
class VoteMatrix:
    """Histogram-intersection votes of one object over the scene's cell grid."""

    name: str
    votes: np.ndarray  # (rows, cols) float32 in [0, 1]
    threshold: float
    cell_px: int
    image_shape: tuple[int, int]
    window_cells: tuple[int, int]

    def hypotheses(self) -> np.ndarray:
        """(n, 2) int (row, col) cells whose vote exceeds the threshold, best first."""
        rows, cols = np.nonzero(self.votes > self.threshold)
        order = np.lexsort((cols, rows, -self.votes[rows, cols]))
        return np.stack([rows[order], cols[order]], axis=1).astype(np.int64)

    def cell_centres_px(self, cells: np.ndarray) -> np.ndarray:
        """(n, 2) pixel (x, y) centres of (row, col) cells, clipped to the image."""
        cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        x = np.minimum((cells[:, 1] + 0.5) * self.cell_px, self.image_shape[1] - 0.5)
        y = np.minimum((cells[:, 0] + 0.5) * self.cell_px, self.image_shape[0] - 0.5)
        return np.stack([x, y], axis=1)


def merge_votes(a: dict, b: dict) -> dict:
    """Two scans of the same image (other window scales) as one: each cell keeps its higher vote."""
    return {n: replace(vm, votes=np.maximum(vm.votes, b[n].votes)) for n, vm in a.items()}


def pooled_hypotheses(votes: dict) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Every object's hypotheses in one list: cells (n, 2) (row, col), the object each is of, and
    by how much its vote exceeds that object's threshold."""
    cells, objs, strength = [], [], []
    for n, vm in votes.items():
        hyps = vm.hypotheses()
        cells.append(hyps)
        objs += [n] * len(hyps)
        strength.append(vm.votes[hyps[:, 0], hyps[:, 1]] - vm.threshold if len(hyps) else np.zeros(0))
    return (np.concatenate(cells) if cells else np.zeros((0, 2), np.int64), objs,
            np.concatenate(strength) if strength else np.zeros(0))


def _check_image(image: np.ndarray, name: str = "image") -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputError("expected uint8 RGB array (H, W, 3)", field=name, value=(image.shape, str(image.dtype)))
    if image.shape[0] < 4 or image.shape[1] < 4:
        raise InputError("image too small", field=name, value=image.shape)
    return image


def pixel_descriptors(image: np.ndarray, config: RFCHConfig = RFCHConfig()) -> np.ndarray:
    """(H, W, D) float32 receptive-field responses of an RGB uint8 image.

    Per scale sigma: sigma * |grad G_sigma * I| and sigma^2 * Laplacian(G_sigma * I) of the
    intensity in [0, 1] (scale-normalised); then, if enabled, chromaticity r/(r+g+b),
    g/(r+g+b). (Codebooks standardise every channel, so no channel weights are needed.)
    """
    return np.stack(_descriptor_channels(_check_image(image), config), axis=2)


_MEAN_OF_CHANNELS = np.full((1, 3), 1.0 / 3.0, dtype=np.float32)
_SUM_OF_CHANNELS = np.ones((1, 3), dtype=np.float32)


def _descriptor_channels(image: np.ndarray, config: RFCHConfig) -> list[np.ndarray]:
    rgb = image.astype(np.float32) * np.float32(1.0 / 255.0)
    gray = cv2.transform(rgb, _MEAN_OF_CHANNELS)  # the channel mean (numpy's mean is ~80x slower here)
    channels = []
    for sigma in config.scales:
        g = cv2.GaussianBlur(gray, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
        gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
        gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
        channels.append(sigma * cv2.magnitude(gx, gy))
        channels.append(sigma * sigma * cv2.Laplacian(g, cv2.CV_32F, ksize=1))
    if config.use_colour:
        smooth = cv2.GaussianBlur(rgb, (0, 0), sigmaX=1.0, sigmaY=1.0)
        r, g, _ = cv2.split(smooth)
        total = cv2.transform(smooth, _SUM_OF_CHANNELS) + np.float32(1e-3)
        channels.append(cv2.divide(r, total))
        channels.append(cv2.divide(g, total))
    return [c.astype(np.float32, copy=False) for c in channels]


def kmeans(
    points: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 25
) -> np.ndarray:
    """Seeded k-means (k-means++ initialisation, Lloyd iterations): (k, D) centres."""
    points = np.asarray(points, dtype=np.float32)
    n = points.shape[0]
    if n < k:
        raise InputError("fewer training pixels than clusters", field="n_pixels", value=n)
    centers = np.empty((k, points.shape[1]), dtype=np.float32)
    centers[0] = points[rng.integers(n)]
    closest = ((points - centers[0]) ** 2).sum(1)
    for i in range(1, k):
        total = float(closest.sum())
        idx = int(rng.integers(n)) if total <= 0 else int(rng.choice(n, p=closest / total))
        centers[i] = points[idx]
        closest = np.minimum(closest, ((points - centers[i]) ** 2).sum(1))
    sq = (points * points).sum(1, keepdims=True)
    for _ in range(iterations):
        d2 = sq - 2.0 * points @ centers.T + (centers * centers).sum(1)[None, :]
        labels = np.argmin(d2, axis=1)
        counts = np.bincount(labels, minlength=k).astype(np.float32)
        sums = np.zeros_like(centers)
        np.add.at(sums, labels, points)
        moved = centers.copy()
        filled = counts > 0
        moved[filled] = sums[filled] / counts[filled, None]
        if np.allclose(moved, centers, atol=1e-6):
            centers = moved
            break
        centers = moved
    return centers


def train_codebook(
    descriptors: np.ndarray, mask: np.ndarray, config: RFCHConfig = RFCHConfig(), seed: int = 0
) -> Codebook:
    """Cluster the masked pixels' descriptors into ``config.n_clusters`` centres."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != descriptors.shape[:2]:
        raise InputError("mask shape differs from the image", field="mask", value=mask.shape)
    rng = np.random.default_rng(seed)
    pixels = descriptors[mask]
    if pixels.shape[0] > config.max_training_pixels:
        pixels = pixels[np.sort(rng.choice(pixels.shape[0], config.max_training_pixels, replace=False))]
    mean = pixels.mean(axis=0).astype(np.float32)
    scale = np.maximum(pixels.std(axis=0), config.min_feature_std).astype(np.float32)
    standard = (pixels - mean) / scale
    centers = kmeans(standard, config.n_clusters, rng, config.kmeans_iterations)
    d2all = ((standard[:, None, :] - centers[None, :, :]) ** 2).sum(-1)
    nearest, d2 = d2all.argmin(axis=1), d2all.min(axis=1)
    k = config.n_clusters
    if config.reject_factor > 0:
        # each centre's own spread: a tight cluster (a flat label colour) rejects look-alikes
        spread = np.array([np.quantile(d2[nearest == i], config.reject_quantile) if np.any(nearest == i) else 0.0 for i in range(k)])
        radius = config.reject_factor * np.sqrt(np.maximum(spread, config.min_reject_radius**2))
    else:
        radius = np.full(k, np.inf)
    radius = radius.astype(np.float32)
    return Codebook(centers=centers, mean=mean, scale=scale, reject_radius=radius)


def pair_offsets(d_max: float) -> np.ndarray:
    """(n, 2) (dy, dx) offsets of a half disk: each unordered pair at distance < d_max once."""
    r = int(np.ceil(d_max))
    dy, dx = np.mgrid[0 : r + 1, -r : r + 1]
    dy, dx = dy.ravel(), dx.ravel()
    d2 = dy * dy + dx * dx
    keep = (d2 > 0) & (d2 < d_max * d_max) & ((dy > 0) | (dx > 0))
    return np.stack([dy[keep], dx[keep]], axis=1)


def _pair_slices(shape: tuple[int, int], dy: int, dx: int):
    """Slices (p, q) of the first and second pixel of every in-image pair at offset (dy, dx)."""
    h, w = shape
    x0, x1 = max(0, -dx), w - max(0, dx)
    return (slice(0, h - dy), slice(x0, x1)), (slice(dy, h), slice(x0 + dx, x1 + dx))


def cooccurrence_histogram(
    labels: np.ndarray, n_labels: int, d_max: float, normalise: bool = True
) -> np.ndarray:
    """(K, K) upper-triangular histogram of unordered label pairs {a <= b}.

    Counts every unordered pair of distinct pixels closer than ``d_max`` whose labels are
    both in ``[0, n_labels)``; other labels (e.g. outside a mask, rejected) are ignored.
    Normalised to sum 1 unless ``normalise=False`` (then raw counts).
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise InputError("label image must be 2-D", field="labels", value=labels.shape)
    k = int(n_labels)
    lab = np.where((labels >= 0) & (labels < k), labels, k).astype(np.int64)
    codes = []
    for dy, dx in pair_offsets(d_max):
        p, q = _pair_slices(lab.shape, int(dy), int(dx))
        a, b = lab[p], lab[q]
        codes.append((np.minimum(a, b) * (k + 1) + np.maximum(a, b)).ravel())
    counts = np.bincount(np.concatenate(codes), minlength=(k + 1) ** 2).reshape(k + 1, k + 1)
    hist = counts[:k, :k].astype(np.float64)
    if normalise:
        total = hist.sum()
        if total > 0:
            hist /= total
    return hist


def histogram_intersection(h1: np.ndarray, h2: np.ndarray) -> float:
    """Sum of bin-wise minima (1 for identical normalised histograms)."""
    return float(np.minimum(np.asarray(h1), np.asarray(h2)).sum())


def object_histogram(labels: np.ndarray, mask: np.ndarray, n_labels: int, d_max: float) -> np.ndarray:
    """Normalised RFCH of the pixels inside ``mask`` (pairs with both ends in the mask)."""
    return cooccurrence_histogram(np.where(mask, labels, -1), n_labels, d_max)


class PairGrid:
    """Per-image-shape bookkeeping of the scan, built once and shared by all objects.

    Pixel pairs closer than ``d_max`` are one half-disk of offsets from their first pixel.
    The label image is copied into a frame padded with the "unlabelled" label so that
    every offset of every pixel is a valid flat index (pairs leaving the image then land
    in the discarded bin). ``pairs_per_cell`` counts the in-image pairs whose first pixel
    lies in each cell: a window's total number of pairs is geometry, not labels.
    """

    def __init__(self, shape: tuple[int, int], cell_px: int, d_max: float) -> None:
        h, w = int(shape[0]), int(shape[1])
        self.shape = (h, w)
        self.cell_px = int(cell_px)
        self.d_max = float(d_max)
        self.rows, self.cols = -(-h // cell_px), -(-w // cell_px)
        offsets = pair_offsets(d_max)
        self.pad = int(np.abs(offsets).max()) if offsets.size else 0
        self.padded_width = w + 2 * self.pad
        self.offsets_flat = (offsets[:, 0] * self.padded_width + offsets[:, 1]).astype(np.intp)
        yy, xx = np.mgrid[0:h, 0:w]
        cell = (yy // cell_px) * self.cols + xx // cell_px
        self.cell = cell.astype(np.intp).ravel()
        self.padded_index = (yy * self.padded_width + xx + self.pad).astype(np.intp).ravel()
        partners = np.zeros((h, w), dtype=np.float64)  # in-image second pixels per first pixel
        for dy, dx in offsets:
            p, _ = _pair_slices((h, w), int(dy), int(dx))
            partners[p] += 1.0
        in_cell = np.bincount(self.cell, weights=partners.ravel(), minlength=self.rows * self.cols)
        self.pairs_per_cell = in_cell.astype(np.float32).reshape(self.rows, self.cols, 1)
        self._totals: dict[tuple[int, int], np.ndarray] = {}
        self._frame = np.empty((h + self.pad, self.padded_width), dtype=np.int32)

    def window_totals(self, window_cells: tuple[int, int]) -> np.ndarray:
        """(rows, cols) float32 number of pairs whose first pixel lies in each window."""
        key = (int(window_cells[0]), int(window_cells[1]))
        if key not in self._totals:
            self._totals[key] = window_sums(self.pairs_per_cell, key)[:, :, 0]
        return self._totals[key]

    def padded_labels(self, labels: np.ndarray, unlabelled: int) -> np.ndarray:
        """Flat ``labels`` in the padded frame (border = ``unlabelled``); a reused buffer."""
        h, w = self.shape
        frame = self._frame
        frame.fill(unlabelled)
        frame[:h, self.pad : self.pad + w] = labels
        return frame.reshape(-1)


def scan_labels(
    labels: np.ndarray,
    model_hist: np.ndarray,
    window_cells: tuple[int, int],
    cell_px: int,
    d_max: float,
    grid: PairGrid | None = None,
) -> np.ndarray:
    """Vote matrix (rows, cols) of a labelled scene against one object's RFCH.

    ``labels`` in ``[0, K]`` (``K`` = unlabelled). The window centred on cell (i, j) spans
    ``window_cells`` cells (clipped at the border); its vote is the intersection of
    ``model_hist`` with the histogram of the pixel pairs whose first pixel lies in the
    window, normalised by all such pairs.

    Only a pair whose first pixel is labelled can fall into a model bin, so only those
    pairs are binned (one gather per offset from the padded label frame: 9-52 % of the
    pairs on the speed benchmark's scene); the normaliser is the window's geometric pair
    count, which is what all its pairs, binned or not, add up to.
    """
    k = model_hist.shape[0]
    labels = np.asarray(labels)
    if grid is None or grid.shape != labels.shape or grid.cell_px != cell_px or grid.d_max != float(d_max):
        grid = PairGrid(labels.shape, cell_px, d_max)
    rows, cols = grid.rows, grid.cols
    flat_model = model_hist.ravel()
    nonzero = np.flatnonzero(flat_model)
    n_bins = nonzero.size
    stride = n_bins + 1  # the last bin gathers pairs the model never has (discarded)
    a, b = np.divmod(nonzero, k)
    lut = np.full((k + 1) * (k + 1), n_bins, dtype=np.intp)
    lut[a * (k + 1) + b] = np.arange(n_bins)
    lut[b * (k + 1) + a] = np.arange(n_bins)  # ordered codes of either orientation hit the same bin
    flat = labels.reshape(-1)
    first = np.flatnonzero(flat < k)
    padded = grid.padded_labels(labels, k)
    first_code = flat[first].astype(np.intp) * (k + 1)
    first_bin = grid.cell[first] * stride
    at = grid.padded_index[first]
    n = first.size
    index = np.empty(n * grid.offsets_flat.size, dtype=np.intp)
    for i, off in enumerate(grid.offsets_flat):
        seg = index[i * n : (i + 1) * n]
        np.add(first_code, padded[at + off], out=seg)
        np.take(lut, seg, out=seg)
        seg += first_bin
    counts = np.bincount(index, minlength=rows * cols * stride).reshape(rows, cols, stride)
    counts = counts[:, :, :n_bins].astype(np.float32)
    sums = window_sums(counts, window_cells)
    total = grid.window_totals(window_cells)
    model = flat_model[nonzero].astype(np.float32)
    inter = np.minimum(sums, model[None, None, :] * total[:, :, None]).sum(axis=2)
    return np.divide(inter, total, out=np.zeros_like(inter), where=total > 0)


def window_sums(counts: np.ndarray, window_cells: tuple[int, int]) -> np.ndarray:
    """Per-channel sums of ``counts`` (rows, cols, C) float32 over the window centred on each
    cell, clipped at the border: an un-normalised box filter with zero padding.

    The window centred on cell i spans cells [i - h // 2, i - h // 2 + h). Exact in float32
    while counts stay below 2^24.
    """
    hc, wc = int(window_cells[0]), int(window_cells[1])
    rows, cols, channels = counts.shape

    def along_rows(a: np.ndarray, size: int) -> np.ndarray:  # box sum over axis 0 of (n, m, C)
        flat = np.ascontiguousarray(a).reshape(a.shape[0], -1)
        out = cv2.boxFilter(flat, -1, (1, size), anchor=(0, size // 2), normalize=False, borderType=cv2.BORDER_CONSTANT)
        return out.reshape(a.shape)

    vertical = along_rows(counts.astype(np.float32, copy=False), hc)
    return along_rows(vertical.transpose(1, 0, 2), wc).transpose(1, 0, 2)


def window_cells_for(window_px: tuple[int, int], cell_px: int) -> tuple[int, int]:
    """Window size in cells (at least 1) for a window of ``window_px`` (h, w) pixels."""
    return (max(1, int(round(window_px[0] / cell_px))), max(1, int(round(window_px[1] / cell_px))))


def scan(image: np.ndarray, models, config: RFCHConfig = RFCHConfig(), window_scale: float = 1.0) -> dict:
    """Vote matrices ``{name: VoteMatrix}`` of one RGB image for several ``ObjectModel``s.

    The descriptors are computed once; each model's codebook labels the image once.
    ``window_scale`` resizes every object's training window (e.g. for a zoomed view).
    """
    image = _check_image(image)
    prepared = prepare_descriptors(_descriptor_channels(image, config))
    grid = PairGrid(image.shape[:2], config.cell_px, config.d_max)
    out = {}
    for model in models:
        labels = model.codebook.label_prepared(prepared, image.shape[:2])
        window_px = (model.window_px[0] * window_scale, model.window_px[1] * window_scale)
        cells = window_cells_for(window_px, config.cell_px)
        votes = scan_labels(labels, model.histogram, cells, config.cell_px, model.d_max, grid)
        out[model.name] = VoteMatrix(
            name=model.name,
            votes=votes,
            threshold=model.rfch_threshold,
            cell_px=config.cell_px,
            image_shape=image.shape[:2],
            window_cells=cells,
        )
    return out


def background_threshold(model, images, config: RFCHConfig = RFCHConfig(), quantile: float = 0.999,
                         margin: float = 0.02, window_scale: float = 1.0) -> float:
    """An object-dependent vote threshold: the paper's T for its size class, raised above
    the ``quantile`` of the votes the object gets on images without it (e.g. the empty
    teaching view) plus ``margin``. Fewer false hypotheses, at some cost in recall."""
    votes = [scan(img, [model], config, window_scale)[model.name].votes.ravel() for img in images]
    background = float(np.quantile(np.concatenate(votes), quantile)) if votes else 0.0
    return max(config.threshold(model.size_class), background + margin)
