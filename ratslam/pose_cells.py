"""Pose cells: the 3-D continuous attractor network of RatSLAM (paper 001, eqs. 1-3).

Activity ``P[x', y', theta']`` wraps on all six faces. Each step: view injection (eq. 3),
excitation and inhibition by separable Gaussian kernels (eq. 1), global inhibition, clamp at
zero, normalise to sum 1, then path integration (translation per theta layer along that
layer's heading, by any fractional number of cells, then rotation in theta).

Only the active region is computed: per axis we keep the set of indices that carry activity;
each operation gathers the cartesian product of those sets, dilated by how far the operation
can spread activity, works on that block and scatters it back. Outside the block the network
is exactly zero, so this is exact, and its cost follows the packet, not the network size.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sp_fft

from ratslam.config import PoseCellConfig
from ratslam.errors import InputError

_DECAY_CUTOFF = 30.0  # injection = energy * (30 - exp(1.2 * decay)) / 30 (OpenRatSLAM's law)
_DECAY_GAIN = 1.2
_RING_MARGIN = 1      # extra cells around a shifted packet for the spectral shift's tails
_RINGING_FLOOR = 1.0   # a shift alone zeroes values below floor * global inhibition
_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])   # a cell's 8 trilinear corners


def gaussian_kernel(size: int, var: float) -> np.ndarray:
    """1-D normalised Gaussian of odd ``size``; the 3-D kernel is its outer cube (separable)."""
    half = size // 2
    k = np.exp(-(np.arange(-half, half + 1, dtype=float) ** 2) / (2.0 * var))
    return k / k.sum()


def _direct_transforms():
    """scipy.fft's pocketfft entry points, called without the scipy.fft wrappers (whose argument
    handling costs more than the transforms themselves at packet sizes): (r2c, c2r, c2c), or
    None when this scipy lacks them or they do not give scipy.fft's results bit for bit."""
    try:
        from scipy.fft._pocketfft import pypocketfft as pf

        x = np.random.default_rng(0).random((7, 6, 5)).astype(np.float32)
        a = pf.r2c(x, (1, 0), True, 0, None, 1)
        b = pf.c2c(a, (2,), True, 0, None, 1)
        c = pf.c2c(b, (2,), False, 2, None, 1)
        y = pf.c2r(c, (1, 0), 7, False, 2, None, 1)
        want_a = sp_fft.rfft2(x, axes=(1, 0))
        want_b = sp_fft.fft(want_a, axis=2)
        want_c = sp_fft.ifft(want_b, axis=2)
        want_y = sp_fft.irfft2(want_c, s=(6, 7), axes=(1, 0))
        if all(u.dtype == v.dtype and np.array_equal(u, v)
               for u, v in ((a, want_a), (b, want_b), (c, want_c), (y, want_y))):
            return pf.r2c, pf.c2r, pf.c2c
    except Exception:   # noqa: BLE001 - any failure means: use the public wrappers
        pass
    return None


_DIRECT = _direct_transforms()


def _rfft_yx(block: np.ndarray) -> np.ndarray:
    """Real FFT along x' (axis 0), full along y' (axis 1): ``rfft2(block, axes=(1, 0))``."""
    return _DIRECT[0](block, (1, 0), True, 0, None, 1) if _DIRECT else sp_fft.rfft2(block, axes=(1, 0))


def _irfft_yx(a: np.ndarray, ny: int, nx: int) -> np.ndarray:
    """``irfft2(a, s=(ny, nx), axes=(1, 0))``."""
    return _DIRECT[1](a, (1, 0), nx, False, 2, None, 1) if _DIRECT else sp_fft.irfft2(a, s=(ny, nx), axes=(1, 0))


def _fft_th(a: np.ndarray, forward: bool) -> np.ndarray:
    """``fft`` / ``ifft`` along theta' (axis 2)."""
    if _DIRECT:
        return _DIRECT[2](a, (2,), forward, 0 if forward else 2, None, 1)
    return sp_fft.fft(a, axis=2) if forward else sp_fft.ifft(a, axis=2)


def _runs(idx: np.ndarray) -> tuple[tuple[int, int, int], ...]:
    """An index sequence as runs of consecutive indices: (first, end, position in the sequence)."""
    if idx.size == 0:
        return ()
    breaks = (np.flatnonzero(idx[1:] - idx[:-1] != 1) + 1).tolist()
    values = idx.tolist()
    return tuple((values[a], values[b - 1] + 1, a) for a, b in zip([0] + breaks, breaks + [idx.size]))


def _ring_runs(first: int, length: int, n: int) -> tuple[tuple[int, int, int], ...]:
    """:func:`_runs` of ``(first + arange(length)) % n`` for ``0 <= first < n`` (at most two runs
    when ``length <= n``), without building the index array."""
    if length > n:
        return _runs((first + np.arange(length)) % n)
    if first + length <= n:
        return ((first, first + length, 0),)
    return ((first, n, 0), (0, first + length - n, n - first))


_MAX_PIECES = 8   # beyond this many runs' products, broadcast index arrays are quicker


class _Block:
    """The product of three index sequences of the network (each usually one or two runs,
    as the packet wraps round an edge), copied out and in by runs of slices rather than by
    broadcast index arrays (a tenth of the cost); the same values in the same C order."""

    __slots__ = ("idx", "shape", "pieces")

    def __init__(self, xs: np.ndarray, ys: np.ndarray, ts: np.ndarray,
                 runs: tuple | None = None):
        self.idx = (xs, ys, ts)
        self.shape = (xs.size, ys.size, ts.size)
        rx, ry, rt = runs if runs is not None else (_runs(xs), _runs(ys), _runs(ts))
        if len(rx) * len(ry) * len(rt) > _MAX_PIECES:
            self.pieces = None
        else:
            self.pieces = [((slice(x0, x1), slice(y0, y1), slice(t0, t1)),
                            (slice(bx, bx + x1 - x0), slice(by, by + y1 - y0), slice(bt, bt + t1 - t0)))
                           for x0, x1, bx in rx for y0, y1, by in ry for t0, t1, bt in rt]

    def get(self, arr: np.ndarray) -> np.ndarray:
        if self.pieces is None:
            xs, ys, ts = self.idx
            return arr[xs[:, None, None], ys[None, :, None], ts[None, None, :]]
        out = np.empty(self.shape, dtype=arr.dtype)
        for src, dst in self.pieces:
            out[dst] = arr[src]
        return out

    def put(self, arr: np.ndarray, block: np.ndarray) -> None:
        if self.pieces is None:
            xs, ys, ts = self.idx
            arr[xs[:, None, None], ys[None, :, None], ts[None, None, :]] = block
            return
        for src, dst in self.pieces:
            arr[src] = block[dst]


def _dilate(mask: np.ndarray, margin: int) -> np.ndarray:
    """Sorted indices within ``margin`` (circularly) of a True entry of ``mask``."""
    n = mask.size
    idx = np.flatnonzero(mask)
    if margin <= 0 or idx.size == 0:
        return idx
    if 2 * margin + 1 >= n:
        return np.arange(n)
    out = np.zeros(n, dtype=bool)
    out[(idx[:, None] + np.arange(-margin, margin + 1)[None, :]) % n] = True
    return np.flatnonzero(out)


def ring_trig(positions: np.ndarray, period: int) -> tuple[np.ndarray, np.ndarray]:
    """(sin, cos) of ``positions`` as angles on a ring of ``period`` cells."""
    ang = positions * (2.0 * math.pi / period)
    return np.sin(ang), np.cos(ang)


def circular_mean(weights: np.ndarray, positions: np.ndarray, period: int,
                  trig: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """Weighted circular mean of ``positions`` on a ring of ``period`` cells, in [0, period)
    (``trig``: their :func:`ring_trig`, when the caller keeps it)."""
    sin, cos = ring_trig(positions, period) if trig is None else trig
    s = float(np.dot(weights, sin))
    c = float(np.dot(weights, cos))
    m = (math.atan2(s, c) * period / (2.0 * math.pi)) % period
    return 0.0 if m >= period - 1e-6 else m


class PoseCellNetwork:
    """The attractor network plus the view-to-pose associations (eqs. 2-3) and their decay."""

    def __init__(self, config: PoseCellConfig | None = None, start: tuple[float, float, float] | None = None):
        self.config = config or PoseCellConfig()
        c = self.config
        self.shape = (c.dim_x, c.dim_y, c.dim_th)
        self._exc = gaussian_kernel(c.exc_size, c.exc_var)
        self._inh = gaussian_kernel(c.inh_size, c.inh_var)
        self._spread = c.exc_size // 2 + c.inh_size // 2  # how far one attractor step can reach
        self.activity = np.zeros(self.shape)
        self._spectra: dict[tuple, np.ndarray] = {}
        self._support = [np.zeros(n, dtype=bool) for n in self.shape]
        self._dilate_cache: list[tuple | None] = [None, None, None]
        self._block_cache: tuple | None = None   # (the three dilated sets, their _Block)
        self._trig_cache: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}
        # view associations: per template up to A (x', y', theta') poses with strengths
        a = c.max_associations
        self._set_templates(np.zeros((0, a, 3)), np.zeros((0, a)), np.zeros(0))
        self.best = (0.0, 0.0, 0.0)
        self._last_block = None
        r = c.decode_radius
        rt = min(r, (c.dim_th - 1) // 2)
        self._decode_offsets = (np.arange(-r, r + 1), np.arange(-rt, rt + 1))
        x0, y0, t0 = start if start is not None else (c.dim_x // 2, c.dim_y // 2, 0)
        self.reset(x0, y0, t0)

    # ------------------------------------------------------------------ state
    def reset(self, x: float, y: float, th: float) -> None:
        """All activity in one cell (rounded), like a robot that knows where it starts."""
        self.activity[...] = 0.0
        for s in self._support:
            s[:] = False
        self._add(np.array([[x, y, th]]), np.array([1.0]), trilinear=False)
        self.best = (float(x) % self.shape[0], float(y) % self.shape[1], float(th) % self.shape[2])

    def shift(self, dx: float, dy: float, dth: float = 0.0) -> None:
        """Translate all activity by (dx, dy) cells and turn it by dth cells (sub-cell parts by
        linear interpolation, which keeps it non-negative and its sum); the best pose moves
        with it. For a map that has decided where the robot is (a view-anchored loop closure)."""
        if not (math.isfinite(dx) and math.isfinite(dy) and math.isfinite(dth)):
            raise InputError("shift must be finite", field="dx, dy, dth", value=(dx, dy, dth))
        a = self.activity
        moves = ((0, float(dx)), (1, float(dy))) + (((2, float(dth)),) if dth else ())
        for axis, d in moves:
            base = math.floor(d)
            frac = d - base
            if base:
                a = np.roll(a, base, axis=axis)
            if frac > 0.0:
                a = (1.0 - frac) * a + frac * np.roll(a, 1, axis=axis)
        self.activity = np.ascontiguousarray(a)
        nz = self.activity > 0.0
        for axis in range(3):
            others = tuple(i for i in range(3) if i != axis)
            self._support[axis][:] = nz.any(axis=others)
        bx, by, bt = self.best
        self.best = ((bx + dx) % self.shape[0], (by + dy) % self.shape[1], (bt + dth) % self.shape[2] if dth else bt)

    @property
    def n_templates(self) -> int:
        return int(self._decay.size)

    def active_region(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Index sets (x, y, theta) outside whose product the activity is exactly zero."""
        return tuple(np.flatnonzero(s) for s in self._support)

    def n_active_cells(self) -> int:
        xs, ys, ts = self.active_region()
        return int(np.count_nonzero(self.activity[np.ix_(xs, ys, ts)]))

    def _refresh_support(self, block: np.ndarray, xs: np.ndarray, ys: np.ndarray, ts: np.ndarray) -> None:
        nz = block > 0.0
        xy = nz.any(axis=2)
        # theta's marginal as an OR of whole rows (an OR over the two leading axes reads strided)
        th = nz.reshape(-1, nz.shape[2]).any(axis=0)
        for axis, idx, m in ((0, xs, xy.any(axis=1)), (1, ys, xy.any(axis=0)), (2, ts, th)):
            self._support[axis][:] = False
            self._support[axis][idx[m]] = True

    def _add(self, poses: np.ndarray, amounts: np.ndarray, trilinear: bool = True) -> None:
        """Add ``amounts`` at continuous cell ``poses`` (N, 3), split trilinearly over 8 cells."""
        if poses.size == 0:
            return
        n = np.array(self.shape)
        if trilinear:
            base = np.floor(poses)
            frac = poses - base
            corners = _CORNERS
            w = np.prod(np.where(corners[None, :, :] == 1, frac[:, None, :], 1.0 - frac[:, None, :]), axis=2)
            cells = (base[:, None, :].astype(np.int64) + corners[None, :, :]) % n
            cells = cells.reshape(-1, 3)
            vals = (w * amounts[:, None]).reshape(-1)
        else:
            cells = np.round(poses).astype(np.int64) % n
            vals = amounts
        np.add.at(self.activity, (cells[:, 0], cells[:, 1], cells[:, 2]), vals)
        for axis in range(3):
            self._support[axis][cells[vals > 0, axis]] = True

    # ------------------------------------------------------------------ dynamics
    def _spectrum(self, n: int, kernel: np.ndarray) -> np.ndarray:
        """DFT (length n, circular) of a symmetric kernel centred at index 0 (real)."""
        key = (n, kernel.size, float(kernel[0]))
        spec = self._spectra.get(key)
        if spec is None:
            half = kernel.size // 2
            k = np.arange(n)[:, None]
            j = np.arange(-half, half + 1)[None, :]
            spec = (kernel[None, :] * np.cos(2.0 * np.pi * j * k / n)).sum(axis=1)
            self._spectra[key] = spec
        return spec

    def _transfer(self, nx: int, ny: int, nt: int, kx_n: int):
        """Cached float32 spectra of the kernels for a block shape: (E_xy, E_xy*I_xy, E_t, E_t*I_t)."""
        key = ("transfer", nx, ny, nt)
        out = self._spectra.get(key)
        if out is None:
            ex, ey, et = (self._spectrum(n, self._exc) for n in (nx, ny, nt))
            ix, iy, it = (self._spectrum(n, self._inh) for n in (nx, ny, nt))
            exy = np.outer(ex[:kx_n], ey)
            out = (exy.astype(np.float32), (exy * np.outer(ix[:kx_n], iy)).astype(np.float32),
                   et.astype(np.float32), (et * it).astype(np.float32))
            self._spectra[key] = out
        return out

    def _freqs(self, kind: str, n: int) -> np.ndarray:
        """Cached DFT sample frequencies (``rfftfreq`` for "real", ``fftfreq`` for "full")."""
        key = (kind, n)
        f = self._spectra.get(key)
        if f is None:
            f = sp_fft.rfftfreq(n) if kind == "real" else sp_fft.fftfreq(n)
            f.setflags(write=False)
            self._spectra[key] = f
        return f

    def _dilated(self, axis: int, margin: int) -> tuple[np.ndarray, tuple]:
        """:func:`_dilate` of one axis's support and its runs, remembered while the support and
        margin stay the same (the packet changes its support every few steps, not every step)."""
        mask = self._support[axis]
        key = (mask.tobytes(), margin)
        hit = self._dilate_cache[axis]
        if hit is not None and hit[0] == key:
            return hit[1]
        idx = _dilate(mask, margin)
        out = (idx, _runs(idx))
        self._dilate_cache[axis] = (key, out)
        return out

    def _update(self, attract: bool, v: float, omega: float, dt: float) -> None:
        """Fused step on the active block: eq. 1 and path integration.

        Works in the Fourier domain of the block (no BLAS, so no thread contention): the
        layers are rotated by omega*dt (a band-limited shift along theta'), excited and
        inhibited by separable Gaussians (eq. 1), each theta layer is translated by v*dt along
        its own heading as an exact band-limited sub-cell shift (any number of cells, per
        layer, all layers at once), and only then global inhibition, clamping and
        normalisation apply. The block is the product of the per-axis active sets dilated by how far this
        step can move activity, so circular operations inside it equal the network's wrap.
        Linear blending of neighbouring cells (OpenRatSLAM) blurs the packet asymmetrically and
        the attractor then lags the motion by ~12 % at 0.1 cell per step; this lags ~2 %.
        """
        if not (math.isfinite(v) and math.isfinite(omega) and math.isfinite(dt)):
            raise InputError("odometry must be finite", field="v, omega, dt", value=(v, omega, dt))
        c = self.config
        d = v * dt / c.cell_size_m
        r = omega * dt / c.th_size_rad
        if not attract and d == 0.0 and r == 0.0:
            return
        spread = self._spread if attract else 0
        m_xy = spread + (int(math.ceil(abs(d))) + _RING_MARGIN if d != 0.0 else 0)
        m_th = spread + (int(math.ceil(abs(r))) + _RING_MARGIN if r != 0.0 else 0)
        dilated = (self._dilated(0, m_xy), self._dilated(1, m_xy), self._dilated(2, m_th))
        (xs, rx), (ys, ry), (ts, rt) = dilated
        hit = self._block_cache
        if hit is not None and all(a is b for a, b in zip(hit[0], dilated)):
            where = hit[1]     # the same three index sets as the last step: the same slices
        else:
            where = _Block(xs, ys, ts, (rx, ry, rt))
            self._block_cache = (dilated, where)
        block = where.get(self.activity)
        nx, ny, nt = block.shape
        total_in = block.sum()
        a = _rfft_yx(block.astype(np.float32))   # real FFT along x', full along y'
        kx_n = a.shape[0]
        if attract or r != 0.0:                        # theta' operations in its Fourier domain
            a = _fft_th(a, True)
            theta = np.ones(nt, dtype=np.complex64)
            if r != 0.0:
                theta = np.exp(-2j * np.pi * self._freqs("full", nt) * r).astype(np.complex64)
            if attract:
                exy, exy_ixy, et, et_it = self._transfer(nx, ny, nt, kx_n)
                # rotate, then P*E - (P*E)*I, as one transfer function
                a *= exy[:, :, None] * (theta * et)[None, None, :] - exy_ixy[:, :, None] * (theta * et_it)[None, None, :]
            else:
                a *= theta[None, None, :]
            a = _fft_th(a, False)
        a = a.reshape(kx_n * ny, nt)
        if d != 0.0:
            heading = ts * c.th_size_rad
            px = np.exp(-2j * np.pi * np.outer(self._freqs("real", nx), d * np.cos(heading))).astype(np.complex64)
            py = np.exp(-2j * np.pi * np.outer(self._freqs("full", ny), d * np.sin(heading))).astype(np.complex64)
            a = a * (px[:, None, :] * py[None, :, :]).reshape(kx_n * ny, nt)
        block = _irfft_yx(a.reshape(kx_n, ny, nt), ny, nx).astype(np.float64)
        if attract:
            block -= c.global_inhibition
            np.maximum(block, 0.0, out=block)
        else:
            block[block < c.global_inhibition * _RINGING_FLOOR] = 0.0
        total = block.sum()
        if total <= 0.0:  # everything inhibited (only with extreme parameters): restart
            self.reset(*self.best)
            return
        block *= (1.0 if attract else total_in) / total
        where.put(self.activity, block)
        self._refresh_support(block, xs, ys, ts)
        self._last_block = (block, xs, ys, ts)

    def step(self, v: float, omega: float, dt: float) -> tuple[float, float, float]:
        """One network update for an odometry reading; returns the decoded best pose (cells)."""
        self._last_block = None
        self._update(True, v, omega, dt)
        self.best = self.decode(self._last_block)
        self._last_block = None
        return self.best

    # ------------------------------------------------------------------ decoding
    def decode(self, updated: tuple | None = None) -> tuple[float, float, float]:
        """Best pose: the most active cell, refined by circular means of the x', y', theta'
        marginals of its (2r+1)^3 neighbourhood (correct across the wrap).

        ``updated``: the block (and its index sets) the last update wrote, which contains the
        active region and is zero outside it, so its first maximum is the same cell."""
        if updated is not None:
            block, xs, ys, ts = updated
        else:
            xs, ys, ts = self.active_region()
            if xs.size == 0:
                return self.best
            block = self.activity[np.ix_(xs, ys, ts)]
        i, j, k = np.unravel_index(int(np.argmax(block)), block.shape)
        cx, cy, ct = int(xs[i]), int(ys[j]), int(ts[k])
        nx, ny, nt = self.shape
        offs, offt = self._decode_offsets
        gx, gy, gt = (cx + offs) % nx, (cy + offs) % ny, (ct + offt) % nt
        r, rt = int(offs[-1]), int(offt[-1])
        runs = (_ring_runs((cx - r) % nx, offs.size, nx), _ring_runs((cy - r) % ny, offs.size, ny),
                _ring_runs((ct - rt) % nt, offt.size, nt))
        nb = _Block(gx, gy, gt, runs).get(self.activity)
        x = circular_mean(nb.sum(axis=(1, 2)), cx + offs, nx, self._trig(cx, offs, nx))
        y = circular_mean(nb.sum(axis=(0, 2)), cy + offs, ny, self._trig(cy, offs, ny))
        th = circular_mean(nb.sum(axis=(0, 1)), ct + offt, nt, self._trig(ct, offt, nt))
        return (x, y, th)

    def _trig(self, centre: int, offsets: np.ndarray, period: int) -> tuple[np.ndarray, np.ndarray]:
        """:func:`ring_trig` of a decoding neighbourhood, remembered per centre cell (the peak
        stays in a cell for many steps, and there are few cells per axis)."""
        key = (centre, offsets.size, period)
        hit = self._trig_cache.get(key)
        if hit is None:
            hit = self._trig_cache[key] = ring_trig(centre + offsets, period)
        return hit

    # ------------------------------------------------------------------ views (eqs. 2-3)
    def _grow_templates(self, n: int) -> None:
        old = self._decay.size
        if n <= old:
            return
        if n > self._decay_buf.size:     # capacity doubling: a new template costs O(1), not O(templates)
            self._set_templates(self._assoc_pose, self._assoc_strength, self._decay, capacity=max(n, 2 * old))
        self._assoc_pose = self._pose_buf[:n]
        self._assoc_strength = self._strength_buf[:n]
        self._decay = self._decay_buf[:n]

    def _set_templates(self, pose: np.ndarray, strength: np.ndarray, decay: np.ndarray,
                       capacity: int | None = None) -> None:
        """Association arrays for ``len(decay)`` templates, in buffers with room for ``capacity``
        (rows past the templates: no association, decay at its floor). Templates whose decay is
        above its floor are the only ones a view event changes (``_hot``)."""
        n = decay.size
        cap = max(16, n if capacity is None else capacity)
        a = self.config.max_associations
        self._pose_buf = np.zeros((cap, a, 3))
        self._strength_buf = np.zeros((cap, a))
        self._decay_buf = np.full(cap, float(self.config.view_decay_step))
        self._pose_buf[:n], self._strength_buf[:n], self._decay_buf[:n] = pose, strength, decay
        self._assoc_pose, self._assoc_strength, self._decay = self._pose_buf[:n], self._strength_buf[:n], self._decay_buf[:n]
        self._hot = set(np.flatnonzero(self._decay != self.config.view_decay_step).tolist())

    def on_view(self, template_id: int, activation: float = 1.0, relative_angle: float = 0.0,
                learn: bool = True) -> float:
        """Feed the current view: inject its associated poses (eq. 3, decayed) and learn (eq. 2).

        Returns the energy injected. A template that stays the active view decays quickly and
        stops injecting, so one view alone cannot move the packet; a sequence of different
        views that all point at the same place accumulates there and relocalises.
        """
        c = self.config
        if template_id < 0:
            raise InputError("template id must be >= 0", field="template_id", value=template_id)
        if not math.isfinite(activation) or not math.isfinite(relative_angle):
            raise InputError("view activation and angle must be finite", field="activation",
                             value=(activation, relative_angle))
        known = template_id < self._decay.size
        self._grow_templates(template_id + 1)
        activation = max(0.0, float(activation))
        injected = 0.0
        recent_cut = self._decay.size - c.recent_templates_no_inject
        if known and template_id < recent_cut and activation > 0.0:
            # past the cutoff a template injects nothing; capping there keeps its recovery bounded
            self._decay[template_id] = min(self._decay[template_id] + c.view_decay_step,
                                           math.log(_DECAY_CUTOFF) / _DECAY_GAIN + c.view_decay_step)
            self._hot.add(int(template_id))
            gain = (_DECAY_CUTOFF - math.exp(_DECAY_GAIN * self._decay[template_id])) / _DECAY_CUTOFF
            strength = self._assoc_strength[template_id]
            if gain > 0.0 and strength.max() > 0.0:
                poses = self._assoc_pose[template_id].copy()
                poses[:, 2] += relative_angle / c.th_size_rad
                amounts = c.inject_energy * gain * strength * activation
                keep = amounts > 0
                self._add(poses[keep], amounts[keep])
                injected = float(amounts[keep].sum())
        if learn:
            self._associate(template_id, activation)
        # every decay relaxes towards its floor; one at the floor stays there exactly
        # (max(floor - restore, floor) = floor), so only the templates above it are touched
        if self._hot:
            hot = np.fromiter(self._hot, dtype=np.int64, count=len(self._hot))
            d = np.maximum(self._decay[hot] - c.view_decay_restore, c.view_decay_step)
            self._decay[hot] = d
            self._hot = set(hot[d != c.view_decay_step].tolist())
        return injected

    def _associate(self, template_id: int, activation: float) -> None:
        """Eq. 2 on the packet's peak: strength = max(strength, lambda * V) at the best pose."""
        c = self.config
        poses = self._assoc_pose[template_id]
        strength = self._assoc_strength[template_id]
        value = c.association_rate * activation
        if value <= 0.0:
            return
        # a few slots per template: plain floats (the same IEEE operations as numpy's, a tenth of the cost)
        here = self.best
        slot, slot_dist, free = -1, math.inf, -1
        for i, (p, st) in enumerate(zip(poses.tolist(), strength.tolist())):
            if st <= 0:
                free = i if free < 0 else free
                continue
            d2 = 0.0
            for k in range(3):
                d = abs(p[k] - here[k])
                d = min(d, self.shape[k] - d)
                d2 += d * d
            dist = math.sqrt(d2)
            if dist <= c.association_radius and dist < slot_dist:
                slot, slot_dist = i, dist
        if slot >= 0:
            strength[slot] = max(strength[slot], value)
            return
        if free >= 0:  # eq. 2 never forgets: a new association only takes a free slot
            poses[free] = here
            strength[free] = value

    def association(self, template_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(poses (A, 3) in cells, strengths (A,)) stored for a template."""
        return self._assoc_pose[template_id].copy(), self._assoc_strength[template_id].copy()

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        return {
            "activity": self.activity.copy(),
            "support_x": self._support[0].copy(),
            "support_y": self._support[1].copy(),
            "support_th": self._support[2].copy(),
            "assoc_pose": self._assoc_pose.copy(),
            "assoc_strength": self._assoc_strength.copy(),
            "decay": self._decay.copy(),
            "best": np.array(self.best, dtype=float),
        }

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        act = np.asarray(d["activity"], dtype=float)
        if act.shape != self.shape:
            raise ValueError(f"activity shape {act.shape} != network shape {self.shape}")
        a = self.config.max_associations
        pose = np.asarray(d["assoc_pose"], dtype=float)
        strength = np.asarray(d["assoc_strength"], dtype=float)
        decay = np.asarray(d["decay"], dtype=float)
        if pose.ndim != 3 or pose.shape[1:] != (a, 3) or strength.shape != pose.shape[:2] \
                or decay.shape != pose.shape[:1]:
            raise ValueError("association arrays have inconsistent shapes")
        self.activity = act.copy()
        self._support = [np.asarray(d[k], dtype=bool).copy() for k in ("support_x", "support_y", "support_th")]
        if [s.size for s in self._support] != list(self.shape):
            raise ValueError("support masks do not match the network shape")
        self._set_templates(pose, strength, decay)
        self.best = tuple(float(v) for v in np.asarray(d["best"], dtype=float))
