"""Evaluation helpers against closed-form cases: Umeyama recovers a known similarity, ATE,
dead reckoning of a circle, TUM round trip, false loop closures."""

import math

import numpy as np
import pytest

from ratslam.errors import InputError
from ratslam.evaluation import (associate, ate_rmse, dead_reckoning, false_loop_closures, revisits,
                                umeyama)
from ratslam.tum import read_tum_planar, write_tum


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(50, 2))
    a = 0.7
    r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    dst = 2.5 * src @ r.T + np.array([3.0, -1.0])
    s, rot, t = umeyama(src, dst)
    assert s == pytest.approx(2.5) and np.allclose(rot, r) and np.allclose(t, [3.0, -1.0])
    assert ate_rmse(src, dst) == pytest.approx(0.0, abs=1e-9)
    assert ate_rmse(src, dst, with_scale=False) > 0.5
    # a reflection is not a rotation
    s2, rot2, _ = umeyama(src, src * np.array([1.0, -1.0]))
    assert np.linalg.det(rot2) == pytest.approx(1.0)


def test_ate_of_a_known_offset_pattern():
    gt = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    est = gt.copy()
    est[:, 1] = np.where(np.arange(101) % 2 == 0, 0.1, -0.1)   # +-0.1 m zig-zag, zero mean
    assert ate_rmse(est, gt, with_scale=False) == pytest.approx(0.1, rel=1e-3)


def test_dead_reckoning_of_a_circle_closes():
    t = np.arange(0, 20.0001, 0.01)
    pose = dead_reckoning(t, np.full(t.size, 2 * math.pi / 20), np.full(t.size, 2 * math.pi / 20))
    assert np.allclose(pose[-1, :2], [0.0, 0.0], atol=1e-4)          # radius 1, one full turn
    assert np.max(np.hypot(pose[:, 0], pose[:, 1] - 1.0)) == pytest.approx(1.0, abs=1e-4)


def test_tum_round_trip(tmp_path):
    t = np.array([0.0, 0.1, 0.2])
    pose = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [-1.0, 0.5, -2.5]])
    write_tum(tmp_path / "a.tum", t, pose)
    t2, pose2 = read_tum_planar(tmp_path / "a.tum")
    assert np.allclose(t2, t) and np.allclose(pose2, pose, atol=1e-6)
    (tmp_path / "bad.tum").write_text("0 1 2\n")
    with pytest.raises(InputError, match="bad.tum"):
        read_tum_planar(tmp_path / "bad.tum")


def test_associate_and_false_closures_and_revisits():
    assert list(associate(np.array([0.04, 0.06, 0.5]), np.array([0.0, 0.1, 0.2]))) == [0, 1, 2]
    a = np.array([[0.0, 0.0], [5.0, 5.0]])
    b = np.array([[1.0, 1.0], [5.0, 8.0]])
    assert false_loop_closures(a, b, 2.0) == 1
    t = np.arange(0, 100.0, 1.0)
    xy = np.column_stack([np.cos(2 * np.pi * t / 50) * 5, np.sin(2 * np.pi * t / 50) * 5])
    spans = revisits(xy, t, radius=0.5, min_gap_s=30)
    assert spans and spans[0][0] == 50


def test_local_map_error_sees_a_bend_not_a_global_drift():
    """A map that is the ground truth turned and moved has no local error anywhere; bend its
    east half by 0.5 m and the error shows around the bend and not far from it."""
    from ratslam.evaluation import local_map_error

    gx, gy = np.meshgrid(np.arange(0.0, 30.0, 0.5), np.arange(0.0, 4.0, 0.5))
    gt = np.column_stack([gx.ravel(), gy.ravel()])
    th = 0.4
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    moved = gt @ rot.T + np.array([12.0, -3.0])
    centres = np.array([[3.0, 2.0], [15.0, 2.0], [27.0, 2.0], [80.0, 2.0]])
    err = local_map_error(moved, gt, centres)
    assert np.all(err[:3] < 1e-9) and np.isnan(err[3])  # nothing lies near the last centre
    bent = moved.copy()
    bent[gt[:, 0] >= 15.0] += 0.5 * rot[:, 1]  # the east half slides 0.5 m sideways
    err = local_map_error(bent, gt, centres)
    assert err[0] < 1e-9 and err[2] < 1e-9  # 6 m from the bend on either side: still straight
    # across the bend half the points are 0.5 m off the other half: a fit that moves only
    # leaves each 0.25 m off (RMS); turning as well does a little better, but not to zero
    assert 0.05 < err[1] < 0.3
    with pytest.raises(InputError):
        local_map_error(moved[:5], gt, centres)
    with pytest.raises(InputError):
        local_map_error(moved, gt, centres, radius=0.0)
