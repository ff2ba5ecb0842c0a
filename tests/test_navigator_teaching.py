"""The navigator's lessons: a place the guide names again closes the loop to its first lesson."""

import math

import numpy as np

from tasks.agents.ratslam_navigator import NavigatorConfig, RatSLAMNavigator
from tasks.agents.scan_tracking import ScanTrackerConfig

ANGLES = np.deg2rad(np.linspace(-90.0, 90.0, 61))


def _drive_a_square(retaught: bool) -> RatSLAMNavigator:
    """Teach 'start', drive a 3 m square whose turns odometry over-reads by 4 %, and be told
    'start' again. Every camera frame is fresh noise, so views never close the loop."""
    cfg = NavigatorConfig(retaught_closures=retaught, scan_tracker=ScanTrackerConfig(enabled=False),
                          tour_laser_closures=False)
    nav = RatSLAMNavigator(("start",), ANGLES, 0.2, cfg)
    rng = np.random.default_rng(7)

    def frame(v, w):
        img = rng.integers(0, 256, (48, 64), dtype=np.uint8)
        return {"odometry": np.array([v, w]), "forward": img, "laser": np.full(len(ANGLES), 5.0)}

    nav._first_view(frame(0.0, 0.0))
    nav.teach("start")
    for _ in range(4):
        for _ in range(25):                      # 3 m at 0.6 m/s
            nav.observe(frame(0.6, 0.0))
        for _ in range(10):                      # a right angle, read 4 % long
            nav.observe(frame(0.0, 1.04 * math.pi / 4))
    nav.teach("start")
    return nav


def test_a_place_named_again_closes_the_loop_to_its_first_lesson():
    nav = _drive_a_square(True)
    em = nav.slam.experience_map
    assert nav.retaught == 1
    assert em.current == nav.places["start"][0]
    assert math.hypot(*(nav.pose[:2] - nav.place_position("start"))) < 0.05


def test_without_retaught_closures_the_odometry_error_stays():
    nav = _drive_a_square(False)
    assert nav.retaught == 0
    assert math.hypot(*(nav.pose[:2] - nav.place_position("start"))) > 0.2
