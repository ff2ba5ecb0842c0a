"""Heading from the walls: directions of ray-cast scans in a known room, closed form."""

import math

import numpy as np
import pytest

from tasks.agents.scan_tracking import scan_points
from tasks.agents.wall_heading import WallHeading, WallHeadingConfig, wall_direction
from tasks.errors import TaskError
from tests.test_scan_tracking import ANGLES, FORWARD, cast


def _points(pose, noise=0.0, rng=None):
    r = cast(np.asarray(pose, float))
    if noise:
        r = r + rng.normal(0.0, noise, r.shape)
    return scan_points(r, ANGLES, FORWARD, 8.0)


def test_the_walls_direction_is_the_robots_heading_against_the_room_modulo_a_quarter_turn():
    """The L-shaped room's walls run along x and y: seen from heading h they lie at -h modulo
    90 degrees in the robot's frame: within 0.3 degrees without range noise (a window across a
    corner bends its line), 0.24 degrees (sd) a scan with 1 cm of it, unbiased, over 75 poses."""
    rng = np.random.default_rng(0)
    exact, noisy, strengths = [], [], []
    for heading in np.linspace(-3.0, 3.0, 25):
        for x in (2.5, 4.0, 8.0):
            for out, noise in ((exact, 0.0), (noisy, 0.01)):
                direction, strength, metres = wall_direction(_points((x, 3.0, heading), noise, rng))
                assert metres > 0.5 and -math.pi / 4 <= direction <= math.pi / 4
                strengths.append(strength)
                out.append(math.degrees(math.remainder(direction + heading, math.pi / 2)))
    assert np.abs(exact).max() < 0.3 and np.median(strengths) > 0.8
    assert abs(np.mean(noisy)) < 0.1 and np.std(noisy) < 0.35 and np.abs(noisy).max() < 1.5


def test_no_direction_without_straight_walls():
    """Hits on a circle (a round room) and too few hits: nothing to measure."""
    a = np.linspace(-math.pi / 2, math.pi / 2, 181)
    circle = np.column_stack([3 * np.cos(a), 3 * np.sin(a)])
    direction, strength, metres = wall_direction(circle)
    assert strength < 0.5
    assert wall_direction(circle[:3]) == (0.0, 0.0, 0.0)
    assert wall_direction(np.zeros((0, 2))) == (0.0, 0.0, 0.0)


def test_a_drifted_heading_is_pulled_back_to_the_axes_learnt_at_the_start():
    """The axes from the first scans (true heading); then scans taken with the heading 2 degrees
    off bring it back within 0.1 degree, each moving it ``gain`` of the way; a heading 10 degrees
    off (beyond ``max_correction_deg``) is left alone."""
    rng = np.random.default_rng(1)
    walls = WallHeading(WallHeadingConfig(frame_scans=5))
    for k in range(5):
        pose = (3.0 + 0.3 * k, 3.0, 0.2)
        assert walls.correct(0.2, _points(pose, 0.01, rng)) == 0.2  # learning the axes: no change
    assert abs(math.remainder(walls.axes, math.pi / 2)) < math.radians(0.1)
    true, est = 0.2, 0.2 + math.radians(2.0)
    for k in range(30):
        est = walls.correct(est, _points((4.0, 3.0 + 0.05 * k, true), 0.01, rng))
    assert abs(est - true) < math.radians(0.1) and walls.corrections == 30
    far = 0.2 + math.radians(10.0)
    assert walls.correct(far, _points((4.0, 3.0, true), 0.01, rng)) == far


def test_the_axes_are_learnt_only_before_the_first_turn():
    """A scan taken after the heading has turned more than ``frame_turn_deg`` from the first one's
    (a turn's wheel slip may already be in it) does not go into the axes: it is corrected."""
    rng = np.random.default_rng(2)
    walls = WallHeading(WallHeadingConfig(frame_scans=5))
    assert walls.correct(0.2, _points((4.0, 3.0, 0.2), 0.01, rng)) == 0.2
    axes = walls.axes
    true, est = 0.2 + 0.5, 0.2 + 0.5 + math.radians(3.0)  # turned 29 degrees, 3 of them wrong
    out = walls.correct(est, _points((4.0, 3.0, true), 0.01, rng))
    assert walls.axes == axes and walls.corrections == 1
    assert abs(out - true) < abs(est - true) - math.radians(0.4)


def test_config_errors():
    with pytest.raises(TaskError, match="wall_heading.gain"):
        WallHeadingConfig(gain=1.5)
    with pytest.raises(TaskError, match="window_hits"):
        WallHeadingConfig(window_hits=2)
    with pytest.raises(TaskError, match="frame_scans"):
        WallHeadingConfig(frame_scans=0)
    with pytest.raises(TaskError, match="frame_turn_deg"):
        WallHeadingConfig(frame_turn_deg=-1.0)
