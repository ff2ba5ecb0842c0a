"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line (planar: z = 0, yaw only)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ratslam.atomic import write_text_atomic
from ratslam.errors import InputError


def yaw_to_quaternion(theta: np.ndarray) -> np.ndarray:
    """(N,) yaw -> (N, 4) quaternions qx qy qz qw."""
    theta = np.asarray(theta, dtype=float)
    q = np.zeros(theta.shape + (4,))
    q[..., 2] = np.sin(theta / 2.0)
    q[..., 3] = np.cos(theta / 2.0)
    return q


def quaternion_to_yaw(q: np.ndarray) -> np.ndarray:
    """(N, 4) qx qy qz qw -> (N,) yaw."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def read_tum(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), xyz (N, 3), quaternion (N, 4)); comment lines (#) are skipped."""
    path = Path(path)
    rows = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=str(path)) from None
    for n, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise InputError("needs 8 values: t x y z qx qy qz qw", file=str(path), field=f"line {n}", value=s)
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise InputError("not a number", file=str(path), field=f"line {n}", value=s) from None
        if not all(math.isfinite(v) for v in vals):
            raise InputError("not finite", file=str(path), field=f"line {n}", value=s)
        rows.append(vals)
    a = np.asarray(rows, dtype=float).reshape(-1, 8)
    return a[:, 0], a[:, 1:4], a[:, 4:8]


def read_tum_planar(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,), pose (N, 3) x y yaw)."""
    t, xyz, q = read_tum(path)
    return t, np.column_stack([xyz[:, 0], xyz[:, 1], quaternion_to_yaw(q)])


def write_tum(path: str | os.PathLike, t: np.ndarray, pose: np.ndarray) -> Path:
    """Write planar poses (N, 3: x y yaw) at times ``t`` as TUM, atomically."""
    path = Path(path)
    t = np.asarray(t, dtype=float)
    pose = np.asarray(pose, dtype=float).reshape(-1, 3)
    if t.shape != (pose.shape[0],):
        raise InputError("times and poses differ in length", field="t", value=(t.shape, pose.shape))
    q = yaw_to_quaternion(pose[:, 2])
    lines = [f"{ti:.6f} {x:.6f} {y:.6f} 0.000000 {q0:.9f} {q1:.9f} {q2:.9f} {q3:.9f}"
             for ti, (x, y), (q0, q1, q2, q3) in zip(t, pose[:, :2], q)]
    return write_text_atomic(path, "# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + ("\n" if lines else ""))
