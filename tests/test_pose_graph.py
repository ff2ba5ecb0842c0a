"""The pose-graph solve against closed-form answers: a loop of consistent links comes out exact."""

import math

import numpy as np
import pytest

from ratslam.errors import InputError
from ratslam.pose_graph import solve_links


def test_a_square_with_drifted_poses_and_a_closing_link_comes_out_square():
    """Four corners 2 m apart, each link 2 m ahead and a left turn; the poses start out as
    odometry with a 5 degree heading error per corner left them, the first held. Solved, every
    pose is the exact square's to 1e-4 (the links agree with each other)."""
    true = np.array([[0, 0, 0], [2, 0, math.pi / 2], [2, 2, math.pi], [0, 2, -math.pi / 2]], float)
    src, dst = np.array([0, 1, 2, 3]), np.array([1, 2, 3, 0])
    d, heading, facing = np.full(4, 2.0), np.zeros(4), np.full(4, math.pi / 2)
    pose = np.zeros((4, 3))
    for k in range(1, 4):  # dead reckoning with a heading error of 5 degrees a corner
        x, y, th = pose[k - 1]
        pose[k] = (x + 2 * math.cos(th), y + 2 * math.sin(th), th + math.pi / 2 + math.radians(5))
    assert np.abs(pose[:, :2] - true[:, :2]).max() > 0.3
    solve_links(pose, src, dst, d, heading, facing, fixed=1)
    np.testing.assert_allclose(pose[:, :2], true[:, :2], atol=1e-4)
    np.testing.assert_allclose(np.cos(pose[:, 2] - true[:, 2]), 1.0, atol=1e-8)


def test_held_poses_stay_and_bad_links_are_refused():
    pose = np.array([[1.0, 1.0, 0.3], [5.0, 5.0, 0.0]])
    solve_links(pose, [0], [1], [1.0], [0.0], [0.0], fixed=1)
    np.testing.assert_allclose(pose[0], [1.0, 1.0, 0.3])
    np.testing.assert_allclose(pose[1], [1 + math.cos(0.3), 1 + math.sin(0.3), 0.3], atol=1e-5)
    with pytest.raises(InputError, match="links"):
        solve_links(pose, [0], [2], [1.0], [0.0], [0.0])
    with pytest.raises(InputError, match="fixed"):
        solve_links(pose, [0], [1], [1.0], [0.0], [0.0], fixed=3)
