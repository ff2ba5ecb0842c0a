"""Local view cells: recognise the current camera view among stored templates.

Three matchers, chosen by :attr:`LocalViewConfig.matcher`:

``"sad"``
    Low-resolution (24x18 by default), patch-normalised grayscale templates compared by
    the mean absolute difference over a range of horizontal shifts (RatChat paper,
    OpenRatSLAM's ``local_view_match``). Activation follows the RatChat inverse-distance
    rule. All templates are matched at once: a BLAS prefilter ranks every template and
    shift by squared distance, then the exact SAD decides among the best
    ``prefilter_candidates`` (``0`` = exhaustive exact search).
``"fft"``
    Panoramic row-wise cross-correlation in the Fourier domain (overview paper eqs. 9-11)
    against the stored spectra of all templates at once; the peak gives the match quality
    ``m`` and the relative rotation (sub-pixel). Activation ``max(m, 0)`` (eq. 11). With
    many templates, the lowest ``fft_prefilter_frequencies`` rank them all first and the
    best ``prefilter_candidates`` are correlated at full resolution.
``"scanline"``
    Scanline intensity profiles (column means, normalised) compared by mean absolute
    difference over shifts: the camera-only outdoor matcher of the suburb experiment.

A new template (and cell) is learnt whenever nothing matches within the threshold.

Templates can be *retired* (:meth:`LocalViewCells.retire`; :meth:`ratslam.system.RatSLAM.prune_map`
retires those no experience refers to after a prune): a retired template keeps its id (the saved
state carries a mask over the ids), but its pixels and its rows in the matcher's arrays are
released, so it is never matched again and the memory and the cost per frame follow the live
templates only.

Angle convention: image column ``x`` grows to the right and, for panoramas, column 0 is
the most counter-clockwise azimuth. If the robot has turned counter-clockwise by ``a``
since the template was stored, the scene appears shifted right, and
``relative_angle = +a`` (radians, in (-pi, pi]); so current heading = template heading +
relative_angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ratslam import image_ops
from ratslam.errors import ConfigError, InputError, StateFileError

MATCHERS = ("sad", "fft", "scanline")
STATE_VERSION = 1
_CHUNK_ELEMENTS = 1 << 21  # bound on temporaries in exhaustive exact matching
_EXACT_FIRST = 8           # templates with the lowest error bounds matched exactly first
_BOUND_MIN_ELEMENTS = 300_000  # below this much exact work the bounds cost more than they save


@dataclass(frozen=True)
class LocalViewConfig:
    """Every local-view parameter and its default (presets override these, nothing else does).

    Sizes and shifts are in template pixels (for ``scanline``: profile columns).
    """

    matcher: str = "sad"
    #: template size after crop and box-average downsampling (RatChat: 24x18)
    template_width: int = 24
    template_height: int = 18  # unused by "scanline" (a profile has one row)
    #: image region used, as fractions (left, right, top, bottom)
    crop: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)
    #: horizontal field of view of the full (uncropped) image; panoramas are 360
    fov_deg: float = 60.0
    #: sad/scanline: compare circularly over the full width (panoramic images); fft always is
    panoramic: bool = False
    #: largest horizontal shift tried, and its step (non-panoramic); panoramic tries 0..W-1 by step
    shift_max: int = 4
    shift_step: int = 1
    #: global normalisation target mean (clip(v * N / mean, 0, 1)); 0 turns it off
    global_normalisation: float = 0.0
    #: patch normalisation window radius k ((2k+1)^2 window); 0 turns it off (sad, fft)
    patch_radius: int = 2
    #: sad: new template when the best mean absolute difference exceeds this
    sad_threshold: float = 0.05
    #: scanline: new template when the best mean absolute profile difference exceeds this
    scanline_threshold: float = 0.02
    #: fft: new template when the best correlation m (eq. 10) is below this (m_min)
    fft_threshold: float = 0.6
    #: sad/scanline inverse-distance activation a = s / (s + error); s is this scale
    activation_scale: float = 0.05
    #: exact SAD (sad/scanline) or full correlation (fft) on this many best-ranked
    #: templates; 0 = exhaustive
    prefilter_candidates: int = 256
    #: sad/scanline: the prefilter ranks on pool x pool block means (1 = full resolution)
    prefilter_pool: int = 2
    #: fft: the prefilter ranks on this many lowest row frequencies; 0 = exhaustive
    fft_prefilter_frequencies: int = 8
    #: refine the best shift to sub-pixel (V fit for SAD, parabola for correlation)
    subpixel: bool = True
    #: template slots allocated up front (the store doubles when full)
    initial_capacity: int = 1024
    #: most matching cells reported in ViewMatch.active_ids (strongest first)
    max_active: int = 8
    #: fft: report ViewMatch.margin, the best m minus the best m among templates learnt more
    #: than this many templates away from the best (another stretch of the route); 0 = off
    margin_window: int = 0
    #: scanline: a view whose profile varies less than this (standard deviation over mean) is
    #: featureless (open grass and sky, a blank wall filling the view): it is neither matched
    #: nor learnt (template_id -1), since every such view matches every other; 0 = off
    min_contrast: float = 0.0

    def __post_init__(self) -> None:
        if self.matcher not in MATCHERS:
            raise ConfigError(f"must be one of {MATCHERS}", field="matcher", value=self.matcher)
        for name, low in (("template_width", 2), ("template_height", 1), ("shift_step", 1),
                          ("initial_capacity", 1), ("max_active", 1), ("prefilter_pool", 1)):
            _check_int(self, name, low)
        for name in ("shift_max", "patch_radius", "prefilter_candidates", "fft_prefilter_frequencies",
                     "margin_window"):
            _check_int(self, name, 0)
        object.__setattr__(self, "crop", image_ops.validate_crop(self.crop, "crop"))
        _check_float(self, "fov_deg", 0.0, 360.0, low_open=True)
        _check_float(self, "global_normalisation", 0.0, 1.0)
        _check_float(self, "sad_threshold", 0.0, 1.0, low_open=True)
        _check_float(self, "scanline_threshold", 0.0, math.inf, low_open=True)
        _check_float(self, "fft_threshold", -1.0, 1.0)
        _check_float(self, "activation_scale", 0.0, math.inf, low_open=True)
        _check_float(self, "min_contrast", 0.0, math.inf)
        if self.min_contrast > 0.0 and self.matcher != "scanline":
            raise ConfigError("only the scanline matcher measures a view's contrast (its profile)",
                              field="min_contrast", value=self.min_contrast)
        if not isinstance(self.panoramic, bool):
            raise ConfigError("must be true or false", field="panoramic", value=self.panoramic)
        if not isinstance(self.subpixel, bool):
            raise ConfigError("must be true or false", field="subpixel", value=self.subpixel)
        if self.matcher != "fft" and not self.panoramic and 2 * self.shift_max >= self.template_width:
            raise ConfigError(f"2 * shift_max must be below template_width={self.template_width}",
                              field="shift_max", value=self.shift_max)
        compared = self.template_width if self.panoramic else self.template_width - 2 * self.shift_max
        if self.matcher != "fft" and self.prefilter_pool > compared:
            raise ConfigError(f"must not exceed the {compared} compared columns",
                              field="prefilter_pool", value=self.prefilter_pool)
        if (self.matcher == "fft" or self.panoramic) and self.crop[:2] != (0.0, 1.0):
            raise ConfigError("a panorama must keep its full width (left 0, right 1)",
                              field="crop", value=self.crop)

    @property
    def is_panoramic(self) -> bool:
        """Whether views wrap horizontally (fft always, sad/scanline when ``panoramic``)."""
        return self.matcher == "fft" or self.panoramic

    @property
    def template_shape(self) -> tuple[int, int]:
        """(rows, columns) of a stored template."""
        rows = 1 if self.matcher == "scanline" else self.template_height
        return rows, self.template_width

    @property
    def radians_per_column(self) -> float:
        """Rotation that moves the view by one template column."""
        if self.is_panoramic:
            return 2.0 * math.pi / self.template_width
        span = self.crop[1] - self.crop[0]
        return math.radians(self.fov_deg) * span / self.template_width


def _check_int(cfg: object, name: str, low: int) -> None:
    value = getattr(cfg, name)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ConfigError(f"must be an integer >= {low}", field=name, value=value)
    object.__setattr__(cfg, name, int(value))


def _check_float(cfg: object, name: str, low: float, high: float, low_open: bool = False) -> None:
    value = getattr(cfg, name)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError("must be a number", field=name, value=value)
    value = float(value)
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ConfigError(f"must be in {bracket}{low}, {high}]", field=name, value=value)
    object.__setattr__(cfg, name, value)


@dataclass(frozen=True)
class ViewMatch:
    """What the local view cells report for one image.

    ``template_id``: the active template (a new one when ``is_new``; -1 when nothing
    matched and learning was off).
    ``relative_angle``: radians the robot has turned counter-clockwise since the
    template was seen (0 for a new template).
    ``error``: distance to the best previously stored template, before any learning
    (sad/scanline: mean absolute difference at the sub-pixel shift, i.e. the floor of the
    V fitted to the integer shifts; fft: ``1 - m`` at the interpolated peak; ``inf`` when
    no template existed; for a new template after the sad/scanline prefilter, the nearest
    among the compared candidates). ``activation``: the active cell's level in [0, 1] (1 for a new one).
    ``shift``: the best column shift in template pixels (sub-pixel), ``score``: the
    matcher's raw quality (m for fft, the error for sad/scanline), ``n_compared``: how
    many templates were compared exactly. ``active_ids`` / ``active_levels``: every
    matching cell (at most ``max_active``, strongest first, ``template_id`` among them),
    as the papers activate all templates within the threshold. ``margin``: with
    ``margin_window`` (fft), ``score`` minus the best score among the compared templates
    more than ``margin_window`` templates from the best (nan when off; ``score`` when there
    is none): how unambiguous the match is.
    """

    template_id: int
    is_new: bool
    relative_angle: float
    error: float
    activation: float
    shift: float = 0.0
    score: float = math.nan
    n_compared: int = 0
    active_ids: tuple[int, ...] = ()
    active_levels: tuple[float, ...] = ()
    margin: float = math.nan


@dataclass(frozen=True)
class _EngineResult:
    """A matcher's answer: best template, its shift and score, and the scores of all compared."""

    index: int
    shift: float
    score: float
    compared_ids: np.ndarray
    compared_scores: np.ndarray


class _GrowingStore:
    """A preallocated float array whose first axis grows by doubling (amortised O(1) append)."""

    def __init__(self, item_shape: tuple[int, ...], capacity: int, dtype: type = np.float32,
                 axis: int = 0) -> None:
        self.axis = axis
        self.min_capacity = capacity
        shape = list(item_shape)
        shape.insert(axis, capacity)
        self.buffer = np.zeros(shape, dtype=dtype)
        self.size = 0

    def append(self, item: np.ndarray) -> None:
        if self.size == self.buffer.shape[self.axis]:
            pad = [(0, 0)] * self.buffer.ndim
            pad[self.axis] = (0, self.buffer.shape[self.axis])
            self.buffer = np.pad(self.buffer, pad)
        index = [slice(None)] * self.buffer.ndim
        index[self.axis] = self.size
        self.buffer[tuple(index)] = item
        self.size += 1

    def view(self) -> np.ndarray:
        index = [slice(None)] * self.buffer.ndim
        index[self.axis] = slice(0, self.size)
        return self.buffer[tuple(index)]

    def keep(self, rows: np.ndarray) -> None:
        """Keep only items ``rows`` (ascending), in order, in a buffer sized to them (the rest
        of the memory is released)."""
        self.fill(np.take(self.view(), rows, axis=self.axis))

    def fill(self, items: np.ndarray) -> None:
        """Hold exactly ``items`` (stacked along the store's axis), in a buffer sized to them."""
        kept = np.asarray(items, dtype=self.buffer.dtype)
        shape = list(self.buffer.shape)
        shape[self.axis] = max(self.min_capacity, kept.shape[self.axis])
        self.buffer = np.zeros(shape, dtype=self.buffer.dtype)
        index = [slice(None)] * self.buffer.ndim
        index[self.axis] = slice(0, kept.shape[self.axis])
        self.buffer[tuple(index)] = kept
        self.size = kept.shape[self.axis]


#: Products are computed in blocks of templates that stay in cache and are small enough for
#: OpenBLAS to run them on the calling thread: its worker threads, on a machine whose cores
#: are all busy (simulator, other workers), made the single large product 5-8x slower.
_BLOCK_MACS = 200_000
#: per-frequency complex matrix-vector products of the fft matcher: OpenBLAS threads a
#: complex gemv from 4096 elements, and its spinning threads stalled frames by up to a
#: second on a loaded machine (mean 16-22 ms per frame instead of 0.9 ms)
_GEMV_ELEMENTS = 4000


def _blocked_cross(regions: np.ndarray, variants: np.ndarray) -> np.ndarray:
    """``regions @ variants.T`` computed in row blocks (float32, same result every call)."""
    n = regions.shape[0]
    block = max(16, _BLOCK_MACS // max(1, variants.size))
    out = np.empty((n, variants.shape[0]), dtype=np.float32)
    vt = variants.T
    for start in range(0, n, block):
        np.matmul(regions[start:start + block], vt, out=out[start:start + block])
    return out


class _ShiftSADEngine:
    """Mean absolute difference over horizontal shifts against all templates at once.

    Templates are compared on columns ``[S, W - S)`` (all columns when panoramic) with the
    view's columns shifted by ``d``: ``template[:, x]`` against ``view[:, x + d]``, so a
    view that is the template moved right by ``d`` pixels matches at shift ``d``.
    """

    def __init__(self, config: LocalViewConfig) -> None:
        rows, width = config.template_shape
        self.config = config
        if config.is_panoramic:
            shifts = np.arange(0, width, config.shift_step)
            shifts = np.where(shifts > width // 2, shifts - width, shifts)
            self.shifts = np.sort(shifts)
            cols = np.arange(width)
        else:
            s = config.shift_max
            self.shifts = np.arange(-s, s + 1, config.shift_step)
            cols = np.arange(s, width - s)
        self.region_cols = cols
        self.view_cols = (cols[None, :] + self.shifts[:, None]) % width  # (D, Wc)
        self.region_size = rows * cols.size
        # scanline profiles are compared at mean 1 over the compared columns, so that a pure
        # shift (content entering and leaving the window) leaves no residual
        self.normalise = config.matcher == "scanline"
        self.regions = _GrowingStore((self.region_size,), config.initial_capacity)
        # the prefilter ranks on pool x pool block means of the compared region: a quarter
        # of the memory traffic per template at pool 2
        pool = config.prefilter_pool
        self.pool = pool
        self.pooled_shape = (rows // pool, cols.size // pool) if rows >= pool else (rows, cols.size // pool)
        pooled_size = self.pooled_shape[0] * self.pooled_shape[1]
        self.pooled = _GrowingStore((pooled_size,), config.initial_capacity)
        self.norms = _GrowingStore((), config.initial_capacity, dtype=np.float64)
        self._diff: np.ndarray | None = None   # the bounds' scratch (pooled pixel, shift, candidate)

    def add(self, template: np.ndarray) -> None:
        region = np.ascontiguousarray(template[:, self.region_cols], dtype=np.float32).reshape(-1)
        if self.normalise:
            region = region / np.float32(max(float(region.mean()), 1e-12))
        self.regions.append(region)
        pooled = self._pool(region[None, :])[0]
        self.pooled.append(pooled)
        self.norms.append(float(np.dot(pooled.astype(np.float64), pooled)))

    def keep(self, rows: np.ndarray) -> None:
        """Keep only the matcher rows ``rows`` (the other templates are retired)."""
        for store in (self.regions, self.pooled, self.norms):
            store.keep(rows)

    def _pool(self, flat: np.ndarray) -> np.ndarray:
        """Block means of (k, region_size) regions: (k, pooled_size) float32."""
        if self.pool == 1:
            return flat
        rows = self.region_size // self.region_cols.size
        hp, wp = self.pooled_shape
        ph = self.pool if rows >= self.pool else 1
        if self.pool == 2 and ph == 2:
            # four strided slices, added in the order numpy's mean over the block axes adds
            # them (the same float32 values; a fifth of the cost at template sizes)
            im = flat.reshape(-1, rows, self.region_cols.size)
            top, bottom = im[:, 0:2 * hp:2], im[:, 1:2 * hp:2]
            total = (top[:, :, 0:2 * wp:2] + top[:, :, 1:2 * wp:2]) + (bottom[:, :, 0:2 * wp:2] + bottom[:, :, 1:2 * wp:2])
            total *= np.float32(0.25)
            return total.reshape(flat.shape[0], -1)
        blocks = flat.reshape(-1, rows, self.region_cols.size)[:, :hp * ph, :wp * self.pool]
        blocks = blocks.reshape(-1, hp, ph, wp, self.pool)
        return np.ascontiguousarray(blocks.mean(axis=(2, 4), dtype=np.float32)).reshape(flat.shape[0], -1)

    def match(self, view: np.ndarray) -> "_EngineResult":
        """The best template, its sub-pixel shift and mean abs error, and every compared template's."""
        variants = view[:, self.view_cols]  # (rows, D, Wc)
        variants = np.ascontiguousarray(variants.transpose(1, 0, 2)).reshape(len(self.shifts), -1)
        if self.normalise:
            variants /= np.maximum(variants.mean(axis=1, keepdims=True), np.float32(1e-12))
        regions = self.regions.view()
        n = regions.shape[0]
        k = self.config.prefilter_candidates
        pooled_variants = self._pool(variants)
        if 0 < k < n:
            cross = _blocked_cross(self.pooled.view(), pooled_variants)  # (N, D)
            dist2 = self.norms.view()[:, None] - 2.0 * cross  # + |v|^2, constant per shift
            dist2 += (pooled_variants.astype(np.float64) ** 2).sum(axis=1)[None, :]
            candidates = np.sort(np.argpartition(dist2.min(axis=1), k - 1)[:k])
        else:
            candidates = np.arange(n)
        errors = self._bounded_exact(regions, candidates, variants, pooled_variants)  # (C, D)
        best_per_template = errors.min(axis=1)
        row = int(np.argmin(best_per_template))  # first minimum: lowest template id
        curve = errors[row]
        ties = np.flatnonzero(curve == curve[np.argmin(curve)])
        j = int(ties[np.argmin(np.abs(self.shifts[ties]))])  # ties favour the smallest turn
        shift = float(self.shifts[j])
        error = float(curve[j])
        if self.config.subpixel:
            offset, slope = self._v_fit(curve, j)
            shift += offset
            # the V's floor: a turn between two columns is not mistaken for a new place
            error = max(0.0, error - slope * abs(offset))
            best_per_template[row] = error
        return _EngineResult(int(candidates[row]), shift, error, candidates, best_per_template)

    def _bounded_exact(self, regions: np.ndarray, candidates: np.ndarray, variants: np.ndarray,
                       pooled_variants: np.ndarray) -> np.ndarray:
        """Exact errors (C, D) of the candidates that can matter; a lower bound for the rest.

        The mean absolute difference of pool x pool block means never exceeds the pixels'
        (|mean of a difference| <= mean of its |.|), so a template whose pooled error at every
        shift is above both the best exact error found so far and the match threshold can
        neither be the best match nor an active cell: its exact error is not computed and
        its bound stands in. The best template, its curve and every matching cell's error are
        the exact values, bit for bit; only far templates' errors are left approximate.
        """
        if self.pool == 1 or candidates.size <= _EXACT_FIRST or candidates.size * variants.size < _BOUND_MIN_ELEMENTS:
            return self._exact(regions, candidates, variants)
        rows = self.region_size // self.region_cols.size
        block_pixels = self.pool * (self.pool if rows >= self.pool else 1)
        n_shifts, pooled_size = pooled_variants.shape
        if self._diff is None or self._diff.shape[2] < candidates.size:
            self._diff = np.empty((pooled_size, n_shifts, max(candidates.size, 256)), dtype=np.float32)
        # laid out (pooled pixel, shift, candidate): the subtraction runs along candidates and
        # the sum over pixels adds whole rows (a pairwise sum along 72 pixels costs twice that);
        # other float32 roundings than a pairwise sum's, far inside the cut's allowance below,
        # and a bound only decides which rows are computed exactly
        diff = self._diff[:, :, :candidates.size]
        gathered = np.ascontiguousarray(self.pooled.view()[candidates].T)
        np.subtract(pooled_variants.T[:, :, None], gathered[:, None, :], out=diff)
        np.abs(diff, out=diff)
        bound = diff.sum(axis=0).T
        bound = bound.astype(np.float64) * (block_pixels / self.region_size)  # (C, D)
        lowest = bound.min(axis=1)
        first = np.argpartition(lowest, _EXACT_FIRST - 1)[:_EXACT_FIRST]
        first_errors = self._exact(regions, candidates[first], variants)
        threshold = self.config.sad_threshold if self.config.matcher == "sad" else self.config.scanline_threshold
        cut = max(float(first_errors.min()), threshold)
        cut += 1e-4 * cut + 1e-6                      # float32 rounding of the bound, with room
        errors = bound
        errors[first] = first_errors
        open_rows = lowest <= cut
        open_rows[first] = False
        rest = np.flatnonzero(open_rows)
        if rest.size:
            errors[rest] = self._exact(regions, candidates[rest], variants)
        return errors

    def _exact(self, regions: np.ndarray, candidates: np.ndarray, variants: np.ndarray) -> np.ndarray:
        per = max(1, _CHUNK_ELEMENTS // (variants.size or 1))
        out = np.empty((candidates.size, variants.shape[0]), dtype=np.float64)
        for start in range(0, candidates.size, per):
            chunk = regions[candidates[start:start + per]]
            diff = chunk[:, None, :] - variants[None, :, :]
            np.abs(diff, out=diff)  # in place: one temporary instead of two
            out[start:start + per] = diff.sum(axis=2)  # float32 pairwise sums
        out /= self.region_size
        return out

    def _v_fit(self, curve: np.ndarray, j: int) -> float:
        """Sub-pixel offset of a V-shaped (absolute-difference) minimum from its neighbours."""
        step = self.config.shift_step
        d = len(self.shifts)
        if self.config.is_panoramic and d * step == self.config.template_width:
            left, right = curve[(j - 1) % d], curve[(j + 1) % d]
        elif 0 < j < d - 1:
            left, right = curve[j - 1], curve[j + 1]
        else:
            return 0.0, 0.0
        centre = curve[j]
        rise = max(left - centre, right - centre)
        if rise <= 1e-12 or centre <= 1e-9 * rise:  # an exact match needs no refinement
            return 0.0, 0.0
        return float(np.clip(0.5 * (left - right) / rise, -0.5, 0.5)) * step, rise / step


class _FFTEngine:
    """Row-wise circular cross-correlation of panoramas via stored spectra (eqs. 9-10).

    Each template is made zero-mean per row and unit-norm overall, so the correlation
    ``c(s) = sum_y sum_x t_y[x] i_y[x + s]`` is a correlation coefficient in [-1, 1] and
    peaks at ``s = d`` for a view that is the template rolled right by ``d`` columns.
    The conjugate spectra are stored as (frequency, template, row) so that one batched
    matrix-vector product per frequency sums the rows for all templates at once.
    """

    def __init__(self, config: LocalViewConfig) -> None:
        rows, width = config.template_shape
        self.config = config
        self.width = width
        self.spectra = _GrowingStore((width // 2 + 1, rows), config.initial_capacity,
                                     dtype=np.complex64, axis=1)

    def _spectrum(self, image: np.ndarray) -> np.ndarray:
        centred = image.astype(np.float64) - image.mean(axis=1, keepdims=True)
        norm = math.sqrt(float((centred * centred).sum()))
        if norm > 1e-12:
            centred /= norm
        return np.fft.rfft(centred, axis=1).T  # (K, rows)

    def add(self, template: np.ndarray) -> None:
        self.spectra.append(np.conj(self._spectrum(template)).astype(np.complex64))

    def keep(self, rows: np.ndarray) -> None:
        """Keep only the matcher rows ``rows`` (the other templates are retired)."""
        self.spectra.keep(rows)

    def match(self, view: np.ndarray) -> "_EngineResult":
        """The best template, its sub-pixel shift and match quality m, and every template's m."""
        spectrum = self._spectrum(view).astype(np.complex64)[:, :, None]  # (K, rows, 1)
        stored = self.spectra.view()  # (K, N, rows)
        n = stored.shape[1]
        k = self.config.prefilter_candidates
        low = self.config.fft_prefilter_frequencies
        if 0 < k < n and 0 < low < stored.shape[0] - 1:
            # rank every template on the lowest frequencies only (a fraction of the memory
            # traffic), then correlate the best k at full resolution
            coarse = self._peaks(stored[:low + 1], spectrum[:low + 1], 2 * low)
            ids = np.sort(np.argpartition(coarse, n - k)[n - k:])
            peaks = self._peaks(stored[:, ids], spectrum, self.width)
        else:
            ids = np.arange(n)
            peaks = self._peaks(stored, spectrum, self.width)
        row = int(np.argmax(peaks))
        best = int(ids[row])
        products = np.matmul(stored[:, best:best + 1], spectrum)[:, :, 0]
        curve = np.fft.irfft(products, n=self.width, axis=0)[:, 0]
        j = int(np.argmax(curve))
        shift = float(j if j <= self.width // 2 else j - self.width)
        if self.config.subpixel:
            left, centre, right = curve[(j - 1) % self.width], curve[j], curve[(j + 1) % self.width]
            denom = left - 2.0 * centre + right
            if denom < -1e-12:
                offset = float(np.clip(0.5 * (left - right) / denom, -0.5, 0.5))
                shift += offset
                # the parabola's vertex: a rotation between two columns keeps its quality
                peaks[row] = min(1.0, centre - 0.25 * (left - right) * offset)
        return _EngineResult(best, shift, float(peaks[row]), ids, peaks)

    @staticmethod
    def _peaks(stored: np.ndarray, spectrum: np.ndarray, width: int) -> np.ndarray:
        """Peak of the circular row cross-correlation with each stored template (eq. 10)."""
        n = stored.shape[1]
        peaks = np.empty(n)
        block = max(1, _GEMV_ELEMENTS // stored.shape[2])
        for start in range(0, n, block):
            products = np.matmul(stored[:, start:start + block], spectrum)[:, :, 0]  # (K, b)
            peaks[start:start + block] = np.fft.irfft(products, n=width, axis=0).max(axis=0)
        return peaks


class LocalViewCells:
    """The growing set of view templates and the cell each one drives.

    Feed every camera image to :meth:`on_image`; it returns the active template (learning
    a new one when nothing matches). State can be saved with :meth:`state_dict` and
    restored with :meth:`load_state_dict`; a restored instance gives exactly the outputs
    the original would have given.
    """

    def __init__(self, config: LocalViewConfig) -> None:
        if not isinstance(config, LocalViewConfig):
            raise ConfigError("must be a LocalViewConfig", field="config", value=type(config).__name__)
        self.config = config
        self._reset()

    def _reset(self) -> None:
        config = self.config
        self._templates = _GrowingStore(config.template_shape, config.initial_capacity)
        self._engine = _FFTEngine(config) if config.matcher == "fft" else _ShiftSADEngine(config)
        self._retired = _GrowingStore((), config.initial_capacity, dtype=bool)
        # the template id of each matcher row; None while no template was ever retired (then
        # row = id, and matching takes exactly the path it took before retirement existed)
        self._live_ids: _GrowingStore | None = None

    @property
    def n_templates(self) -> int:
        """Number of templates ever learnt (and local view cells), retired ones included: ids
        run 0 .. n_templates - 1 and are never reused."""
        return self._retired.size

    @property
    def n_live_templates(self) -> int:
        """Templates still matched (not retired): the ones whose pixels are kept."""
        return self._templates.size

    @property
    def n_retired_templates(self) -> int:
        return self.n_templates - self.n_live_templates

    @property
    def retired(self) -> np.ndarray:
        """(n_templates,) bool: which templates are retired (a copy)."""
        return self._retired.view().copy()

    @property
    def live_ids(self) -> np.ndarray:
        """Ids of the templates still matched, ascending (a copy)."""
        if self._live_ids is None:
            return np.arange(self.n_templates, dtype=np.int64)
        return self._live_ids.view().copy()

    def retire(self, template_ids) -> np.ndarray:
        """Retire templates: they keep their ids but are never matched again, and their pixels
        and matcher rows are released (a robot that runs for days learns thousands it retires). Returns the ids newly retired (ascending; ids retired
        already are ignored). An id outside ``0 .. n_templates - 1`` raises :class:`InputError`."""
        ids = np.asarray(template_ids)
        if ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.ndim > 1):
            raise InputError("must be a 1-D sequence of integer template ids", field="template_ids",
                             value=ids.tolist() if ids.size < 10 else f"{ids.dtype} array {ids.shape}")
        ids = np.unique(ids.astype(np.int64).reshape(-1))
        bad = ids[(ids < 0) | (ids >= self.n_templates)]
        if bad.size:
            raise InputError(f"not a template id (0 .. {self.n_templates - 1})", field="template_ids",
                             value=int(bad[0]))
        mask = self._retired.view()
        new = ids[~mask[ids]]
        if new.size == 0:
            return new
        live = self.live_ids
        rows = np.flatnonzero(~np.isin(live, new))
        self._engine.keep(rows)
        self._templates.keep(rows)
        mask[new] = True
        if self._live_ids is None:
            self._live_ids = _GrowingStore((), self.config.initial_capacity, dtype=np.int64)
        self._live_ids.fill(live[rows])
        return new

    def retire_unreferenced(self, referenced) -> np.ndarray:
        """Retire every live template whose id is not in ``referenced`` (the templates the
        experience map's experiences and further views refer to); returns the ids retired."""
        referenced = np.asarray(referenced, dtype=np.int64).reshape(-1)
        live = self.live_ids
        return self.retire(live[~np.isin(live, referenced)])

    @property
    def templates(self) -> np.ndarray:
        """Read-only (n_live_templates, rows, columns) view of the live templates, in
        :attr:`live_ids` order (row k is template ``live_ids[k]``; row = id while none is retired)."""
        view = self._templates.view()
        view.flags.writeable = False
        return view

    def bytes_per_template(self) -> int:
        """Memory one template occupies in all stores (template, matcher arrays)."""
        rows, width = self.config.template_shape
        size = rows * width * 4
        if self.config.matcher == "fft":
            size += (width // 2 + 1) * rows * 8
        else:
            engine = self._engine
            size += (engine.region_size + engine.pooled_shape[0] * engine.pooled_shape[1]) * 4 + 8
        return size

    def preprocess(self, image: np.ndarray) -> np.ndarray:
        """Turn a camera image into a template-shaped float32 array (see the module doc)."""
        cfg = self.config
        gray = image_ops.crop_fraction(image_ops.to_gray(image), cfg.crop)
        if cfg.matcher == "scanline":
            return image_ops.column_profile(gray, cfg.template_width, normalise=False)[None, :]
        small = image_ops.box_downsample(gray, cfg.template_width, cfg.template_height)
        if cfg.global_normalisation > 0.0:
            small = image_ops.global_normalise(small, cfg.global_normalisation)
        if cfg.patch_radius > 0:
            small = image_ops.patch_normalise(small, cfg.patch_radius, wrap_columns=cfg.is_panoramic)
        return np.ascontiguousarray(small, dtype=np.float32)

    def on_image(self, image: np.ndarray, learn: bool = True) -> ViewMatch:
        """Match one camera image (uint8/uint16/float, gray or RGB) and learn it if novel.

        With ``learn=False`` (localising in a saved map) nothing is stored: a view that
        matches nothing gives ``template_id == -1`` and activation 0. A featureless view
        (``min_contrast``) gives the same, learning or not.
        """
        view = self.preprocess(image)
        if self.config.min_contrast > 0.0 and self.featureless(view):
            return _no_match(math.nan, math.nan, 0)
        if self.n_live_templates == 0:
            if not learn:
                return _no_match(math.inf, math.nan, 0)
            return self._learn(view, error=math.inf, score=math.nan, n_compared=0)
        result = self._engine.match(view)
        if self._live_ids is not None:   # matcher rows -> template ids (ascending, so ties keep their order)
            ids = self._live_ids.view()
            result = _EngineResult(int(ids[result.index]), result.shift, result.score, ids[result.compared_ids],
                                   result.compared_scores)
        cfg = self.config
        score = result.score
        n_compared = int(result.compared_ids.size)
        error = 1.0 - score if cfg.matcher == "fft" else score
        levels = self._activations(result.compared_scores)
        chosen = levels[int(np.flatnonzero(result.compared_ids == result.index)[0])]
        if chosen <= 0.0:
            if not learn:
                return _no_match(error, score, n_compared)
            return self._learn(view, error=error, score=score, n_compared=n_compared)
        matching = np.flatnonzero(levels > 0.0)  # few, even among 10,000 fft templates
        order = matching[np.lexsort((result.compared_ids[matching], -levels[matching]))][:cfg.max_active]
        angle = _wrap_angle(result.shift * cfg.radians_per_column)
        return ViewMatch(template_id=result.index, is_new=False, relative_angle=angle, error=error,
                         activation=float(chosen), shift=result.shift, score=score,
                         n_compared=n_compared,
                         active_ids=tuple(int(i) for i in result.compared_ids[order]),
                         active_levels=tuple(float(a) for a in levels[order]),
                         margin=self._margin(result))

    def featureless(self, view: np.ndarray) -> bool:
        """Whether a preprocessed view varies too little to tell one place from another
        (``min_contrast``: its profile's standard deviation over its mean)."""
        mean = float(view.mean())
        return not mean > 0.0 or float(view.std()) < self.config.min_contrast * mean

    def _margin(self, result: _EngineResult) -> float:
        """The best score over the best among templates of another stretch (see ViewMatch)."""
        w = self.config.margin_window
        if w <= 0 or self.config.matcher != "fft":
            return math.nan
        far = np.abs(result.compared_ids - result.index) > w
        return float(result.score - (result.compared_scores[far].max() if far.any() else 0.0))

    def _activations(self, scores: np.ndarray) -> np.ndarray:
        """Cell activations from matcher scores; 0 where the template does not match.

        fft: eq. 11, ``max(m, 0)`` for m at or above the threshold. sad/scanline: the RatChat
        rule, inverse to the distance, ``s / (s + error)`` within the threshold.
        """
        cfg = self.config
        if cfg.matcher == "fft":
            return np.where(scores >= cfg.fft_threshold, np.clip(scores, 0.0, 1.0), 0.0)
        threshold = cfg.sad_threshold if cfg.matcher == "sad" else cfg.scanline_threshold
        return np.where(scores <= threshold, cfg.activation_scale / (cfg.activation_scale + scores), 0.0)

    def _learn(self, view: np.ndarray, error: float, score: float, n_compared: int) -> ViewMatch:
        self._templates.append(view)
        self._engine.add(view)
        self._retired.append(False)
        new_id = self._retired.size - 1
        if self._live_ids is not None:
            self._live_ids.append(new_id)
        return ViewMatch(template_id=new_id, is_new=True, relative_angle=0.0,
                         error=float(error), activation=1.0, shift=0.0, score=float(score),
                         n_compared=n_compared, active_ids=(new_id,), active_levels=(1.0,))

    def state_dict(self) -> dict:
        """Everything needed to resume: numpy arrays and scalars only."""
        rows, width = self.config.template_shape
        d = {
            "version": np.int64(STATE_VERSION),
            "matcher": np.array(self.config.matcher),
            "template_shape": np.array([rows, width], dtype=np.int64),
            "templates": self._templates.view().copy(),   # the live ones, in live_ids order
        }
        if self._live_ids is not None:   # only a local view that retired templates carries the mask
            d["retired"] = self.retired
        return d

    def load_state_dict(self, d: dict) -> None:
        """Restore a :meth:`state_dict`; derived arrays (regions, spectra) are rebuilt exactly."""
        for key in ("version", "matcher", "template_shape", "templates"):
            if key not in d:
                raise StateFileError("missing from the local view state", field=f"local_view.{key}")
        version = int(np.asarray(d["version"]))
        if version != STATE_VERSION:
            raise StateFileError(f"unsupported version (this code reads {STATE_VERSION})",
                                 field="local_view.version", value=version)
        matcher = str(np.asarray(d["matcher"]))
        if matcher != self.config.matcher:
            raise StateFileError(f"saved with another matcher than the configured {self.config.matcher!r}",
                                 field="local_view.matcher", value=matcher)
        shape = tuple(int(v) for v in np.asarray(d["template_shape"]).reshape(-1))
        templates = np.asarray(d["templates"])
        if shape != self.config.template_shape or templates.ndim != 3 or templates.shape[1:] != shape:
            raise StateFileError(f"templates do not have the configured shape {self.config.template_shape}",
                                 field="local_view.templates.shape", value=tuple(templates.shape))
        if not np.issubdtype(templates.dtype, np.floating) or not np.isfinite(templates).all():
            raise StateFileError("templates must be finite floats", field="local_view.templates",
                                 value=str(templates.dtype))
        retired = np.zeros(templates.shape[0], dtype=bool)
        if "retired" in d:
            saved = np.asarray(d["retired"])
            if saved.dtype != np.bool_ or saved.ndim != 1:
                raise StateFileError("must be booleans, one per template id", field="local_view.retired",
                                     value=f"{saved.dtype} {tuple(saved.shape)}")
            live = int(np.count_nonzero(~saved))
            if templates.shape[0] == saved.size:
                templates = templates[~saved]      # saved with the retired templates' pixels (before they were dropped)
            elif templates.shape[0] != live:
                raise StateFileError(f"must be {templates.shape[0]} booleans, one per template, or hold "
                                     f"{templates.shape[0]} live ones", field="local_view.retired",
                                     value=f"{saved.dtype} {tuple(saved.shape)}, {live} live")
            retired = saved
        self._reset()
        for template in templates.astype(np.float32):
            self._templates.append(template)
            self._engine.add(template)
        for gone in retired.tolist():
            self._retired.append(gone)
        if "retired" in d:
            self._live_ids = _GrowingStore((), self.config.initial_capacity, dtype=np.int64)
            self._live_ids.fill(np.flatnonzero(~retired))


def _no_match(error: float, score: float, n_compared: int) -> ViewMatch:
    """What a non-learning matcher reports when no template matches."""
    return ViewMatch(template_id=-1, is_new=False, relative_angle=0.0, error=float(error),
                     activation=0.0, score=float(score), n_compared=n_compared)


def _wrap_angle(angle: float) -> float:
    """Wrap to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped
