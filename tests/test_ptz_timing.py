"""The PTZ head's focus and settle time, and the blur of frames grabbed before it settles:
closed-form times and rendered sharpness (variance of the Laplacian) in office_small."""

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from sim.config import OdometryNoise, PTZConfig, SensorsConfig, SimConfig
from sim.errors import ConfigError
from sim.sensors import PTZHead, PTZTiming
from sim.simulator import Simulator


def test_move_times_add_up_in_closed_form():
    """Pan 90 deg at 90 deg/s (1 s) while zooming 1x -> 4x in log time (2 s * ln 4 / ln 16 =
    1 s; the axes move together, the slowest sets the travel), then the focus at 4x (0.6 + 0.1 * 4 = 1.0 s, longer than the 0.3 s settle): 2.0 s in all."""
    cfg, timing = PTZConfig(), PTZTiming()
    head = PTZHead(cfg, timing)
    head.command(pan=90.0, zoom=4.0)
    expected = max(90.0 / cfg.pan_rate_deg, cfg.zoom_time_s * math.log(4.0) / math.log(16.0)) + timing.focus_s(4.0)
    assert expected == pytest.approx(2.0)
    assert head.time_to_settle() == pytest.approx(expected)
    steps = 0
    while not head.settled:
        head.advance(0.1)
        steps += 1
        assert steps < 100
    assert steps == round(expected / 0.1)
    # one long advance lands on the same instant; just short of it the head is still settling
    for dt, settled in ((expected - 0.01, False), (expected + 1e-9, True)):
        h = PTZHead(cfg, timing)
        h.command(pan=90.0, zoom=4.0)
        h.advance(dt)
        assert h.settled is settled
    # a pan-only move: travel then the mechanical settle
    h = PTZHead(cfg, timing)
    h.command(pan=-45.0, tilt=14.0)
    assert h.time_to_settle() == pytest.approx(max(45.0 / cfg.pan_rate_deg, 14.0 / cfg.tilt_rate_deg) + timing.settle_s)


def test_blur_sigma_decays_linearly_over_the_settle_time():
    timing = PTZTiming(settle_s=0.4, blur_sigma_px=4.0)
    head = PTZHead(PTZConfig(), timing)
    assert head.blur_sigma(640) == 0.0  # at rest from the start: sharp
    head.command(pan=9.0)  # 0.1 s of travel
    head.advance(0.05)
    assert head.blur_sigma(640) == pytest.approx(4.0) and head.blur_sigma(320) == pytest.approx(2.0)
    head.advance(0.05 + 0.1)  # arrived, 0.1 of 0.4 s settled
    assert head.blur_sigma(640) == pytest.approx(3.0)
    head.advance(0.2)
    assert head.blur_sigma(640) == pytest.approx(1.0)
    head.advance(0.1)
    assert head.settled and head.blur_sigma(640) == 0.0


def _sharpness(image: np.ndarray) -> float:
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float64)
    return float(cv2.Laplacian(gray, cv2.CV_64F).var())


def test_a_frame_right_after_a_move_is_blurred_and_a_settled_one_is_not():
    """office_small, the PTZ camera looking along a row of desks: the frame the step after the
    head arrives is much less sharp than the settled frame, which equals the frame a head that
    never moved renders at that instant."""
    ptz = PTZConfig(width=320, height=240)
    cfg = SimConfig(odometry=OdometryNoise.none(), sensors=SensorsConfig(forward=None, panorama=None, ptz=ptz, laser=None,
                                                                        sonar=None), people=False, door_schedule=False)
    with Simulator("office_small", cfg, seed=0) as sim:
        sim.reset(pose=(4.0, 10.8, 0.0))
        sim.ptz_command(pan=30.0, zoom=2.5)
        frames = []
        while True:
            frame = sim.step(0.0, 0.0)
            frames.append((sim.sensors.ptz.blur_sigma(ptz.width), frame.images["ptz"]))
            if sim.sensors.ptz.settled:
                break
        arrived = next(img for sigma, img in frames if sigma < 0.99 * sim.sensors.ptz.timing.blur_sigma_px / 2 and sigma > 0)
        settled = frames[-1][1]
        total = len(frames) * cfg.frame_dt
        head = sim.sensors.ptz
        assert total == pytest.approx(max(30.0 / ptz.pan_rate_deg, ptz.zoom_time_s * math.log(2.5) / math.log(16))
                                      + head.timing.focus_s(2.5), abs=0.1)
        assert _sharpness(arrived) < 0.6 * _sharpness(settled)
        # rendered again now by a head put there at rest (never moved): the same image
        fresh = PTZHead(ptz, head.timing)
        fresh.state = replace(head.state)
        sim.sensors.ptz = fresh
        assert np.array_equal(sim.sensors.render_images(sim.data)["ptz"], settled)


def test_bad_timing_is_refused_by_name():
    with pytest.raises(ConfigError, match="settle_s"):
        PTZTiming(settle_s=-1.0)
    with pytest.raises(ConfigError, match="blur_sigma_px"):
        PTZTiming(blur_sigma_px=math.nan)
