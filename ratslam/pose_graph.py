"""Poses from relative measurements: the least-squares fixed point of a pose graph.

The experience map's relaxation (paper 001, eq. 8) converges to the poses that best agree with
its links; :func:`solve_links` jumps there directly by sparse least squares (headings first,
Gauss-Newton on the wrapped residuals, then positions for those headings), holding the first
``fixed`` poses where they are. The experience map uses it on loop closures, and a mapper that
keeps its own graph of laser scans (the fetch agent's tour) uses it to close its loops.
"""

from __future__ import annotations

import numpy as np

from ratslam.errors import InputError
from ratslam.experience_map import wrap_angle as _wrap


def solve_links(pose: np.ndarray, src: np.ndarray, dst: np.ndarray, d: np.ndarray, heading: np.ndarray,
                facing: np.ndarray, fixed: int = 0, heading_iterations: int = 3) -> None:
    """Move ``pose`` (N, 3: x, y, theta; in place) to the least-squares fit of the links
    ``src`` -> ``dst``: each puts ``dst`` at distance ``d`` in direction ``heading`` (relative to
    ``src``'s theta) from ``src``, facing ``facing`` relative to it. Poses [0, ``fixed``) stay
    put; a tiny pull to the current poses fixes the free gauge."""
    from scipy.sparse import coo_matrix, identity
    from scipy.sparse.linalg import splu

    a, b = np.asarray(src, np.int64), np.asarray(dst, np.int64)
    n, m, f = len(pose), a.size, int(fixed)
    if not 0 <= f <= n:
        raise InputError("must be in [0, number of poses]", field="fixed", value=f)
    if m and (min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= n):
        raise InputError("a link names a pose that does not exist", field="links", value=n)
    if m == 0 or f >= n:
        return
    rows = np.r_[np.arange(m), np.arange(m)]
    inc = coo_matrix((np.r_[-np.ones(m), np.ones(m)], (rows, np.r_[a, b])), shape=(m, n)).tocsc()
    free, held = inc[:, f:], inc[:, :f]
    lu = splu((free.T @ free + 1e-6 * identity(n - f)).tocsc())
    for _ in range(heading_iterations):
        r = _wrap(pose[b, 2] - pose[a, 2] - facing)
        pose[f:, 2] = _wrap(pose[f:, 2] + lu.solve(-(free.T @ r)))
    ang = pose[a, 2] + heading
    # the held poses are constants: their share of each link moves to the right-hand side
    target = np.column_stack([d * np.cos(ang), d * np.sin(ang)]) - held @ pose[:f, :2]
    pose[f:, :2] = lu.solve(free.T @ target + 1e-6 * pose[f:, :2])
