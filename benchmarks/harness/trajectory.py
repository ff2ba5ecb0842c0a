"""Trajectories for scoring and plots: TUM files, similarity alignment, error over time.

RatSLAM maps are topologically right but not metric, so trajectories are compared after
a least-squares similarity alignment (Umeyama: rotation, translation and scale) in the
floor plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.harness.errors import UsageError


@dataclass(frozen=True)
class Trajectory:
    """Timestamps ``t`` (N,) and planar positions ``xy`` (N, 2) plus headings ``theta`` (N,)."""

    t: np.ndarray
    xy: np.ndarray
    theta: np.ndarray


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM file (``t x y z qx qy qz qw`` a line; ``#`` comments) into a planar trajectory."""
    path = Path(path)
    try:
        rows = np.loadtxt(path, comments="#", ndmin=2)
    except FileNotFoundError:
        raise UsageError("trajectory file not found", file=path) from None
    except ValueError as exc:
        raise UsageError(f"not a TUM trajectory: {exc}", file=path) from None
    if rows.size == 0:
        return Trajectory(np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    if rows.shape[1] != 8:
        raise UsageError("a TUM line has 8 columns: t x y z qx qy qz qw", file=path, field="columns", value=rows.shape[1])
    qx, qy, qz, qw = rows[:, 4], rows[:, 5], rows[:, 6], rows[:, 7]
    theta = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return Trajectory(rows[:, 0].copy(), rows[:, 1:3].copy(), theta)


def tum_text(t: np.ndarray, xy: np.ndarray, theta: np.ndarray) -> str:
    """TUM text of a planar trajectory (z = 0, rotation about z)."""
    half = 0.5 * np.asarray(theta, dtype=float)
    rows = np.column_stack([t, xy[:, 0], xy[:, 1], np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)), np.sin(half), np.cos(half)])
    lines = [" ".join(f"{v:.9g}" for v in row) for row in rows]
    return "# t x y z qx qy qz qw\n" + "\n".join(lines) + ("\n" if lines else "")


def associate(reference: Trajectory, estimate: Trajectory, max_dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i_ref, i_est) matching each estimate time to the nearest reference time."""
    if len(reference.t) == 0 or len(estimate.t) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    idx = np.clip(np.searchsorted(reference.t, estimate.t), 1, len(reference.t) - 1)
    left, right = reference.t[idx - 1], reference.t[idx]
    nearest = np.where(np.abs(estimate.t - left) <= np.abs(right - estimate.t), idx - 1, idx)
    ok = np.abs(reference.t[nearest] - estimate.t) <= max_dt
    return nearest[ok], np.nonzero(ok)[0]


def similarity_align(source: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Scale s, rotation R (2x2), translation t minimising sum |s R source + t - target|^2."""
    if len(source) < 2:
        return 1.0, np.eye(2), (target.mean(0) - source.mean(0)) if len(source) else np.zeros(2)
    mu_s, mu_t = source.mean(0), target.mean(0)
    a, b = source - mu_s, target - mu_t
    cov = b.T @ a / len(source)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(2)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[1, 1] = -1.0
    rotation = u @ sign @ vt
    var_s = (a * a).sum() / len(source)
    scale = float(np.trace(np.diag(d) @ sign) / var_s) if var_s > 0 else 1.0
    return scale, rotation, mu_t - scale * rotation @ mu_s


def apply(scale: float, rotation: np.ndarray, translation: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply a similarity transform to (N, 2) points."""
    return scale * np.asarray(xy) @ rotation.T + translation


def aligned_errors(reference: Trajectory, estimate: Trajectory, max_dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Times and position errors of ``estimate`` against ``reference`` after similarity alignment."""
    i_ref, i_est = associate(reference, estimate, max_dt)
    target, source = reference.xy[i_ref], estimate.xy[i_est]
    scale, rotation, translation = similarity_align(source, target)
    errors = np.linalg.norm(apply(scale, rotation, translation, source) - target, axis=1)
    return estimate.t[i_est], errors
