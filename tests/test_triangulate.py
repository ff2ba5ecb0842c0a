"""Triangulation of object positions from bearings."""

import math

import numpy as np
import pytest

from ratslam.errors import InputError
from ratslam.objects.triangulate import BearingObservation, Triangulation, triangulate, world_bearing


def bearings_to(point, cameras, noise=0.0, rng=None):
    out = []
    for x, y in cameras:
        b = math.atan2(point[1] - y, point[0] - x)
        if noise:
            b += rng.normal(0, noise)
        out.append(BearingObservation(x, y, b))
    return out


def test_noise_free_bearings_recover_the_point_exactly():
    point = np.array([3.2, -1.7])
    for cameras in ([(0, 0), (1, 2)], [(0, 0), (1, 2), (5, 1), (-1, -3)]):
        est = triangulate(bearings_to(point, cameras))
        assert isinstance(est, Triangulation)
        np.testing.assert_allclose(est.position, point, atol=1e-9)
        assert est.residual_rms_m < 1e-9 and est.n_views == len(cameras)
        np.testing.assert_allclose(est.ranges_m, [np.hypot(*(point - c)) for c in np.array(cameras, float)])


def test_noisy_bearings_error_matches_covariance():
    rng = np.random.default_rng(0)
    point = np.array([2.0, 4.0])
    cameras = [(0, 0), (2, 0), (4, 1)]
    sigma = math.radians(1.0)
    errors, mahal = [], []
    for _ in range(300):
        est = triangulate(bearings_to(point, cameras, sigma, rng), bearing_sigma_rad=sigma)
        e = est.position - point
        errors.append(np.linalg.norm(e))
        mahal.append(e @ np.linalg.solve(est.covariance, e))
    assert np.median(errors) < 0.15
    assert 1.5 < np.mean(mahal) < 2.6  # chi-square with 2 dof has mean 2


def test_single_or_parallel_views_keep_pose_and_bearing():
    one = [BearingObservation(1.0, 2.0, 0.3, heading=0.1)]
    assert triangulate(one) == one[0]
    parallel = [BearingObservation(0, 0, 0.5), BearingObservation(1.0, 0.0, 0.5 + 1e-4)]
    assert isinstance(triangulate(parallel), BearingObservation)
    with pytest.raises(InputError):
        triangulate([])
    with pytest.raises(InputError):
        triangulate([BearingObservation(0, 0, float("nan")), BearingObservation(1, 1, 0)])


def test_world_bearing_composes_heading_pan_and_pixel_angle():
    assert world_bearing(math.pi, math.pi / 2, 0.1) == pytest.approx(-math.pi / 2 + 0.1)
