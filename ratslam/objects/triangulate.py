"""Placing a recognised object in the map from bearings (paper 004, IV).

Each detection gives the camera's position and the world bearing to the object; the object
lies on that ray. With two or more rays the position is the weighted least-squares point
closest to all rays (perpendicular distances), weighted by each ray's lateral uncertainty
``range * bearing_sigma``; its covariance is ``(A^T W A)^-1``. A single detection (or rays
that are nearly parallel) is kept as a pose and a bearing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ratslam.errors import InputError


@dataclass(frozen=True)
class BearingObservation:
    """One detection: camera position (x, y), world bearing (rad) and robot heading."""

    x: float
    y: float
    bearing: float
    heading: float = 0.0


@dataclass(frozen=True)
class Triangulation:
    """Least-squares object position with its 2x2 covariance (m^2)."""

    position: np.ndarray  # (2,)
    covariance: np.ndarray  # (2, 2)
    residual_rms_m: float
    n_views: int
    ranges_m: np.ndarray  # distance from each camera to the estimate


def world_bearing(heading: float, pan: float, pixel_angle: float = 0.0) -> float:
    """Bearing in the world frame from robot heading, camera pan and in-image angle."""
    return float(np.arctan2(np.sin(heading + pan + pixel_angle), np.cos(heading + pan + pixel_angle)))


def _solve(origins: np.ndarray, normals: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = normals
    b = (normals * origins).sum(1)
    ata = (a * weights[:, None]).T @ a
    atb = (a * weights[:, None]).T @ b
    return np.linalg.solve(ata, atb), ata


def triangulate(
    observations: list[BearingObservation] | tuple[BearingObservation, ...],
    bearing_sigma_rad: float = np.deg2rad(1.0),
    min_angle_rad: float = np.deg2rad(3.0),
) -> Triangulation | BearingObservation:
    """Object position from several bearings, or the single observation if not enough.

    Returns a :class:`BearingObservation` (the most recent) when there is one view or the
    rays span less than ``min_angle_rad``; raises ``InputError`` if no observation is given.
    """
    obs = list(observations)
    if not obs:
        raise InputError("no observations", field="observations", value=0)
    origins = np.array([[o.x, o.y] for o in obs], dtype=float)
    bearings = np.array([o.bearing for o in obs], dtype=float)
    if not (np.all(np.isfinite(origins)) and np.all(np.isfinite(bearings))):
        raise InputError("non-finite observation", field="observations", value=obs)
    if len(obs) < 2:
        return obs[-1]
    directions = np.stack([np.cos(bearings), np.sin(bearings)], axis=1)
    spread = np.abs(np.sin(bearings[:, None] - bearings[None, :])).max()
    if spread < np.sin(min_angle_rad):
        return obs[-1]
    normals = np.stack([-directions[:, 1], directions[:, 0]], axis=1)
    position, _ = _solve(origins, normals, np.ones(len(obs)))
    sigma2 = bearing_sigma_rad**2
    for _ in range(2):  # re-weight by each ray's lateral uncertainty at the current estimate
        ranges = np.maximum(np.linalg.norm(position - origins, axis=1), 1e-3)
        weights = 1.0 / (ranges**2 * sigma2)
        position, information = _solve(origins, normals, weights)
    ranges = np.linalg.norm(position - origins, axis=1)
    residuals = (normals * (position - origins)).sum(1)
    return Triangulation(
        position=position,
        covariance=np.linalg.inv(information),
        residual_rms_m=float(np.sqrt(np.mean(residuals**2))),
        n_views=len(obs),
        ranges_m=ranges,
    )
