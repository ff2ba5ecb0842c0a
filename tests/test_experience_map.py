"""Experience map: creation and activation zones, links with the odometric transition, loop
closure, relaxation of a consistent loop to ~zero error, adaptation of failing links."""

import math

import numpy as np
import pytest

from ratslam.config import ExperienceMapConfig
from ratslam.errors import InputError
from ratslam.experience_map import ExperienceMap


def _drive(em: ExperienceMap, v: float, omega: float, dt: float, steps: int) -> None:
    for _ in range(steps):
        em.integrate(v, omega, dt)


def _three_places(shape: tuple[int, int, int] = (30, 30, 36)) -> ExperienceMap:
    """Three views 1 m apart along x, driven in order: experiences 0, 1, 2 and links 0-1, 1-2."""
    em = ExperienceMap(ExperienceMapConfig(), shape)
    em.update((5.0, 5.0, 0.0), 0, 0.0)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((9.0, 5.0, 0.0), 1, 1.0)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((13.0, 5.0, 0.0), 2, 2.0)
    return em


def test_new_experience_per_view_with_odometric_links():
    em = ExperienceMap(ExperienceMapConfig(), (30, 30, 36))
    assert em.update((5.0, 5.0, 0.0), 0, 0.0) == 0
    _drive(em, 0.5, 0.0, 0.1, 20)                # 1 m straight ahead
    assert em.update((9.0, 5.0, 0.0), 1, 2.0) == 1
    _drive(em, 0.5, math.pi / 4, 0.1, 20)        # 1 m while turning 90 deg left
    assert em.update((11.0, 8.0, 9.0), 2, 4.0) == 2
    links = em.links()
    assert list(links["src"]) == [0, 1] and list(links["dst"]) == [1, 2]
    assert links["d"][0] == pytest.approx(1.0) and links["dt"][0] == pytest.approx(2.0)
    assert links["facing"][1] == pytest.approx(math.pi / 2)
    chord = 2 * (2 / math.pi) * math.sin(math.pi / 4)          # arc of length 1, 90 degrees
    assert links["d"][1] == pytest.approx(chord, rel=1e-3)
    assert links["heading"][1] == pytest.approx(math.pi / 4, abs=1e-3)
    assert np.allclose(em.poses[1], [1.0, 0.0, 0.0])
    assert em.poses[2, 2] == pytest.approx(math.pi / 2)
    assert em.loop_closures == []


def test_activation_zone_keeps_the_experience_until_the_peak_leaves_it():
    cfg = ExperienceMapConfig(zone_radius_cells=2.0, zone_theta_cells=3.0)
    em = ExperienceMap(cfg, (30, 30, 36))
    em.update((29.5, 5.0, 35.0), 7, 0.0)
    # inside the zone across the wrap in x and theta: same experience
    assert em.update((0.8, 5.5, 1.0), 7, 0.1) == 0
    ids, e = em.activation((0.8, 5.5, 1.0), 7)
    r = math.hypot(1.3, 0.5) / 2.0
    assert e[0] == pytest.approx(2 - r - 2.0 / 3.0)
    # outside it: a new experience of the same view
    assert em.update((2.0, 5.0, 1.0), 7, 0.2) == 1
    # another view at the same cells is another experience
    assert em.update((2.0, 5.0, 1.0), 8, 0.3) == 2


def test_revisit_closes_a_loop_to_the_old_experience():
    em = _three_places()
    _drive(em, -1.0, 0.0, 0.1, 20)
    assert em.update((5.2, 5.1, 0.0), 0, 4.0) == 0             # back at the first place
    assert len(em.loop_closures) == 1
    lc = em.loop_closures[0]
    assert (lc.source, lc.target) == (2, 0)
    assert em.n_links == 3
    # traversing an existing link again is no new closure and no new link
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((9.0, 5.0, 0.0), 1, 5.0)
    assert len(em.loop_closures) == 1 and em.n_links == 3


def _square_loop(em: ExperienceMap, side_steps: int, noise_rad: float = 0.0):
    """Drive a square with a heading error per corner; return when back at the start."""
    tid = 0
    em.update((0.0, 0.0, 0.0), tid, 0.0)
    t = 0.0
    for side in range(4):
        for k in range(side_steps):
            _drive(em, 1.0, 0.0, 0.1, 10)
            t += 1.0
            if side == 3 and k == side_steps - 1:
                break
            tid += 1
            em.update((10.0 + 3 * tid, 0.0, 0.0), tid, t)
        _drive(em, 0.0, (math.pi / 2 + noise_rad) / 1.0, 0.1, 10)
        t += 1.0
    return em.update((0.0, 0.0, 0.0), 0, t)


def test_relaxation_drives_a_consistent_loops_error_to_near_zero():
    cfg = ExperienceMapConfig(relax_iterations=0, relax_tolerance_m=1e-9, solve_on_closure=False)
    em = ExperienceMap(cfg, (200, 100, 36))
    assert _square_loop(em, 5) == 0
    assert len(em.loop_closures) == 1
    # odometry was exact: perturb every pose, then relax back to a consistent map
    rng = np.random.default_rng(3)
    em.poses[:, :2] += rng.normal(0, 0.5, em.poses[:, :2].shape)
    em.poses[:, 2] += rng.normal(0, 0.2, em.poses.shape[0])
    before = em.link_errors()[0].max()
    em.relax(2000)
    pos_err, th_err = em.link_errors()
    assert before > 0.3
    assert pos_err.max() < 1e-3 and th_err.max() < 1e-3
    # the relaxed map is the square, up to a rigid motion
    side = np.hypot(*(em.poses[5, :2] - em.poses[0, :2]))
    assert side == pytest.approx(5.0, abs=1e-2)


def test_relaxation_spreads_the_odometric_error_of_a_loop():
    cfg = ExperienceMapConfig(relax_iterations=0, solve_on_closure=False)
    em = ExperienceMap(cfg, (200, 100, 36))
    _square_loop(em, 5, noise_rad=0.1)             # heading error at each corner
    closing_before = em.link_errors()[0].max()
    em.relax(3000)
    after = em.link_errors()[0]
    assert after.max() < 0.5 * closing_before
    assert np.all(np.isfinite(em.poses))


def test_failed_traversals_lower_confidence_until_the_link_is_removed():
    cfg = ExperienceMapConfig(link_failure_factor=0.5, link_min_confidence=0.1)
    em = ExperienceMap(cfg, (30, 30, 36))
    em.update((0.0, 0.0, 0.0), 0, 0.0)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((4.0, 0.0, 0.0), 1, 1.0)
    assert em.report_traversal(0, 1, False) == pytest.approx(0.5)
    assert em.report_traversal(1, 0, True) > 0.5       # either direction names the link
    confidences = []
    while em.find_link(0, 1) >= 0:
        confidences.append(em.report_traversal(0, 1, False))
    assert len(confidences) == 3 and confidences == sorted(confidences, reverse=True)
    assert confidences[-1] < 0.1
    assert em.n_links == 0 and em.find_link(0, 1) == -1
    with pytest.raises(InputError):
        em.report_traversal(0, 1, False)


def test_state_round_trip_is_exact():
    em = ExperienceMap(ExperienceMapConfig(), (30, 30, 36))
    _square_loop(em, 3, noise_rad=0.05)
    other = ExperienceMap(ExperienceMapConfig(), (30, 30, 36))
    other.load_state_dict(em.state_dict())
    for a, b in ((em, other),):
        _drive(a, 1.0, 0.1, 0.1, 10)
        _drive(b, 1.0, 0.1, 0.1, 10)
        assert a.update((3.0, 3.0, 3.0), 1, 99.0) == b.update((3.0, 3.0, 3.0), 1, 99.0)
    assert np.array_equal(em.poses, other.poses)
    assert em.loop_closures == other.loop_closures


def test_closure_solve_reaches_the_fixed_point_of_the_sweeps():
    swept = ExperienceMap(ExperienceMapConfig(relax_iterations=0, solve_on_closure=False, relax_tolerance_m=1e-9),
                          (200, 100, 36))
    solved = ExperienceMap(ExperienceMapConfig(relax_iterations=0, solve_min_error_m=0.01), (200, 100, 36))
    _square_loop(swept, 6, noise_rad=0.08)
    _square_loop(solved, 6, noise_rad=0.08)
    assert solved.solves == 1
    swept.relax(20000)
    # the same map up to the free gauge: compare link errors and shape
    assert np.allclose(np.sort(swept.link_errors()[0]), np.sort(solved.link_errors()[0]), atol=2e-3)
    d_swept = np.hypot(*(swept.poses[:, None, :2] - swept.poses[None, :, :2]).T)
    d_solved = np.hypot(*(solved.poses[:, None, :2] - solved.poses[None, :, :2]).T)
    assert np.max(np.abs(d_swept - d_solved)) < 5e-3
    # and it is a fixed point of eq. 8: further sweeps hardly move it
    before = solved.poses.copy()
    solved.relax(50)
    assert np.max(np.abs(solved.poses[:, :2] - before[:, :2])) < 5e-3


def test_zone_view_rotation_recognises_a_place_passed_facing_the_other_way():
    # experience made facing theta' = 0 (view angle 0); back at the place facing theta' = 18
    # (180 degrees), the panorama matches the same template rotated by pi
    for rotate, expected in ((False, 2), (True, 0)):
        em = ExperienceMap(ExperienceMapConfig(zone_view_rotation=rotate), (30, 30, 36))
        em.update((5.0, 5.0, 0.0), 3, 0.0)
        _drive(em, 1.0, 0.0, 0.1, 10)
        em.update((9.0, 5.0, 0.0), 4, 1.0)
        _drive(em, 0.0, math.pi, 0.1, 10)       # turn round
        _drive(em, 1.0, 0.0, 0.1, 10)           # and drive back
        assert em.update((5.0, 5.0, 18.0), 3, 3.0, view_angle=math.pi) == expected
        if rotate:   # back over the existing link, the robot now facing the other way
            assert em.n_experiences == 2 and em.n_links == 1
            assert abs(abs(em.robot_pose()[2] - em.poses[0, 2]) - math.pi) < 1e-6
            # an experience made at a rotated view stores that angle: seen again at the same
            # rotation it is active, seen unrotated (facing the other way again) it is not
            em.update((20.0, 5.0, 9.0), 5, 4.0, view_angle=-0.5)
            ids, e = em.activation((20.0, 5.0, 9.0), 5, view_angle=-0.5)
            assert e[0] == pytest.approx(2.0)
            _, e = em.activation((20.0, 5.0, 9.0), 5, view_angle=-0.5 + math.pi)
            assert e[0] == 0.0


def test_view_heading_takes_the_entered_experiences_heading_from_the_views_rotation():
    """Back at a place with the packet's theta' 2 cells (20 deg) off the heading the view
    measures (a rotation of 0.3 rad since the experience was made at view angle 0.1): the robot's
    heading in the experience is 0.2 rad with view_heading, the packet's 20 deg without."""
    th = 2 * math.pi / 36
    for view_heading, want in ((False, 2 * th), (True, 0.2)):
        em = ExperienceMap(ExperienceMapConfig(zone_view_rotation=True, view_heading=view_heading), (30, 30, 36))
        em.update((5.0, 5.0, 0.0), 3, 0.0, view_angle=0.1)
        _drive(em, 1.0, 0.0, 0.1, 10)
        em.update((9.0, 5.0, 0.0), 4, 1.0)
        _drive(em, -1.0, 0.0, 0.1, 10)          # back to the first place
        assert em.update((5.0, 5.0, 2.0), 3, 2.0, view_angle=0.3) == 0
        assert em.rel[2] == pytest.approx(want, abs=1e-12)
    with pytest.raises(Exception, match="view_heading"):
        ExperienceMapConfig(view_heading=True)


def test_close_loop_from_another_sensor_links_with_the_measured_transition():
    """Out 2 m and back with odometry reading 0.3 m short on the way back: a laser match says
    the robot stands 0.1 m ahead of experience 0, so the closing link carries that offset and
    relaxation spreads the 0.3 m error instead of the map keeping two copies of the start."""
    em = _three_places((60, 60, 36))
    _drive(em, 1.0, math.pi * 10, 0.01, 10)                  # turn round on the spot (0.1 m on)
    _drive(em, 1.0, 0.0, 0.1, 17)                           # 1.7 m back (truly 2.0 m)
    assert em.update((20.0, 20.0, 18.0), 3, 3.0) == 3        # a new experience where it believes it is
    current = em.close_loop(0, (0.1, 0.0, math.pi), 3.1)
    assert current == 0 and np.allclose(em.rel, (0.1, 0.0, math.pi))
    assert em.loop_closures[-1].source == 3 and em.loop_closures[-1].target == 0
    for _ in range(200):
        em.relax()
    # the loop's 0.3 m odometric error is spread over its links: experience 3 sits ~0.1 m from 0
    assert math.hypot(*(em.poses[3, :2] - em.poses[0, :2])) < 0.25
    with pytest.raises(InputError, match="target"):
        em.close_loop(99, (0.0, 0.0, 0.0), 4.0)
    with pytest.raises(InputError, match="offset"):
        em.close_loop(1, (0.0, float("nan"), 0.0), 4.0)


def _out_and_back_frozen(config: ExperienceMapConfig) -> tuple[ExperienceMap, np.ndarray]:
    """Out 2 m over three experiences, which are then frozen; back 1.7 m on odometry (truly
    2.0 m) to a new experience, where another sensor recognises experience 0."""
    em = ExperienceMap(config, (60, 60, 36))
    em.update((5.0, 5.0, 0.0), 0, 0.0)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((9.0, 5.0, 0.0), 1, 1.0)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((13.0, 5.0, 0.0), 2, 2.0)
    em.freeze()
    frozen = em.poses.copy()
    _drive(em, 1.0, math.pi * 10, 0.01, 10)
    _drive(em, 1.0, 0.0, 0.1, 17)
    assert em.update((20.0, 20.0, 18.0), 3, 3.0) == 3
    em.close_loop(0, (0.1, 0.0, math.pi), 3.1)
    return em, frozen


def _closed_form_of_experience_3(em: ExperienceMap) -> np.ndarray:
    """Experience 3's least-squares pose from its two links to fixed neighbours: the heading is
    the mean of the two the links give, then the position the mean of the two they give."""
    links = em.links()
    p = em.poses
    k23 = int(np.flatnonzero((links["src"] == 2) & (links["dst"] == 3))[0])
    k30 = int(np.flatnonzero((links["src"] == 3) & (links["dst"] == 0))[0])
    th_a = p[2, 2] + links["facing"][k23]
    th_b = p[0, 2] - links["facing"][k30]
    th = th_a + 0.5 * math.remainder(th_b - th_a, 2 * math.pi)
    ang = p[2, 2] + links["heading"][k23]
    from_2 = p[2, :2] + links["d"][k23] * np.array([math.cos(ang), math.sin(ang)])
    ang = th + links["heading"][k30]
    from_0 = p[0, :2] - links["d"][k30] * np.array([math.cos(ang), math.sin(ang)])
    return np.r_[0.5 * (from_2 + from_0), th]


@pytest.mark.parametrize("solve", [False, True])
def test_frozen_experiences_hold_and_later_ones_relax_against_them(solve):
    """A frozen map (a laser-closed tour) is not bent by later links: the loop's 0.3 m error
    lands entirely on the new experience, at the least-squares pose its two links give, both
    by the sweeps and by the closure solve."""
    cfg = ExperienceMapConfig(solve_on_closure=solve, solve_min_error_m=0.01, relax_tolerance_m=1e-9)
    em, frozen = _out_and_back_frozen(cfg)
    assert em.solves == int(solve)
    for _ in range(100):
        em.relax()
    assert np.array_equal(em.poses[:3], frozen)
    expected = _closed_form_of_experience_3(em)
    assert np.allclose(em.poses[3, :2], expected[:2], atol=1e-3)
    assert abs(math.remainder(em.poses[3, 2] - expected[2], 2 * math.pi)) < 1e-3
    # unfrozen, the same loop spreads its error over the old experiences too: 0 and 2 close in
    free = ExperienceMap(cfg, (60, 60, 36))
    free.load_state_dict({**em.state_dict(), "frozen": np.array(0)})
    free.relax(200)
    assert math.hypot(*(free.poses[2, :2] - free.poses[0, :2])) < 1.96


def test_freeze_round_trips_and_rejects_a_count_out_of_range():
    em, _ = _out_and_back_frozen(ExperienceMapConfig())
    other = ExperienceMap(ExperienceMapConfig(), (60, 60, 36))
    other.load_state_dict(em.state_dict())
    assert other.frozen == 3
    with pytest.raises(InputError, match="frozen"):
        em.freeze(99)


def test_relocate_continues_from_the_named_experience_without_a_link_and_drop_link_removes_one():
    """Another sensor places the robot: the map continues from that experience (robot pose
    composed with the offset), learns no link from it, and a false link can be dropped."""
    em = _three_places()
    links = em.n_links
    em.relocate(0, (0.5, 0.2, 0.1))
    assert em.current == 0 and em.n_links == links
    assert np.allclose(em.robot_pose(), [0.5, 0.2, 0.1])
    assert em.drop_link(1, 2) and em.find_link(1, 2) < 0 and not em.drop_link(1, 2)
    assert em.n_links == links - 1
    with pytest.raises(InputError, match="target"):
        em.relocate(3, (0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="offset"):
        em.relocate(0, (0.0, math.nan, 0.0))


def _relocated_far(**config) -> ExperienceMap:
    """Three places 1 m apart (experience 2 active), then another sensor places the robot 4 m
    out from experience 0 (relocate), it drives 0.3 m and sees a view no experience has."""
    em = ExperienceMap(ExperienceMapConfig(**config), (30, 30, 36))
    for k in range(3):
        em.update((5.0 + 4 * k, 5.0, 0.0), k, float(k))
        _drive(em, 1.0, 0.0, 0.1, 10 if k < 2 else 0)
    em.relocate(0, (4.0, 0.0, 0.0))
    _drive(em, 1.0, 0.0, 0.1, 3)
    em.update((25.0, 5.0, 0.0), 3, 5.0)
    return em


def test_a_link_longer_than_the_drive_is_not_made():
    """undriven_link_m 0.5: after the relocation the new experience lies 4.3 m from experience 0
    but only 0.3 m was driven from the placement: no link (off, the default, a 4.3 m one is
    made, the way a laser fix anchored across a wall linked two rooms). Links of drives, and a
    loop closure after driving, are made as before; a closure straight from a far placement is
    not, and the robot continues from the recognised experience."""
    off = _relocated_far()
    assert off.n_links == 3 and off.links()["d"][-1] == pytest.approx(4.3)
    em = _relocated_far(undriven_link_m=0.5)
    assert em.n_links == 2 and em.undriven_links == 1 and em.current == 3
    np.testing.assert_allclose(em.poses[3], [4.3, 0.0, 0.0], atol=1e-9)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((29.0, 5.0, 0.0), 4, 6.0)                    # an ordinary drive: 1 m, linked
    assert em.find_link(3, 4) >= 0 and em.links()["d"][-1] == pytest.approx(1.0)
    em.relocate(0, (1.9, 0.0, 0.0))                        # placed 0.1 m short of experience 2
    _drive(em, 1.0, 0.0, 0.1, 1)
    assert em.update((13.0, 5.0, 0.0), 2, 7.0) == 2        # its view: recognised, no 0-2 link
    assert em.find_link(0, 2) < 0 and em.undriven_links == 2 and not em.loop_closures
    np.testing.assert_allclose(em.robot_pose()[:2], [2.0, 0.0], atol=1e-9)
    loop = ExperienceMap(ExperienceMapConfig(undriven_link_m=0.5), (30, 30, 36))
    for k in range(3):
        loop.update((5.0 + 4 * k, 5.0, 0.0), k, float(k))
        _drive(loop, 1.0, 0.0, 0.1, 10)
    loop.update((5.0, 5.0, 0.0), 0, 4.0)                   # back at place 0 after driving 1 m
    assert loop.find_link(2, 0) >= 0 and loop.undriven_links == 0 and len(loop.loop_closures) == 1
    with pytest.raises(Exception, match="undriven_link_m"):
        ExperienceMapConfig(undriven_link_m=-1.0)


def test_cell_near_inverts_the_zone_offset():
    """The pose cell of a robot at an offset in an experience's frame, read back through the
    zone offset, gives that offset (theta cells turned by the experience's own heading)."""
    em = ExperienceMap(ExperienceMapConfig(zone_offset_correction=True), (30, 30, 36), cell_size_m=0.25)
    em.update((29.0, 4.0, 9.0), 0, 0.0)               # facing 90 degrees, near the x wrap
    offset = np.array([0.75, -0.5, 0.35])
    cell = em.cell_near(0, offset)
    assert all(0 <= c < n for c, n in zip(cell, (30, 30, 36)))
    np.testing.assert_allclose(em._zone_offset(cell, 0), offset, atol=1e-9)


def _closure_after(stretch_m: float, anchor_m: float) -> ExperienceMap:
    """Experience 0 at cells (5, 5, 0); ``stretch_m`` of driving through two new places; then the
    view of place 0 again with the pose-cell peak 0.8 cells ahead and 1 cell turned (drift)."""
    em = ExperienceMap(ExperienceMapConfig(closure_anchor_distance_m=anchor_m), (30, 30, 36), cell_size_m=0.25)
    em.update((5.0, 5.0, 0.0), 0, 0.0)
    _drive(em, 1.0, 0.0, 0.1, 10)
    em.update((9.0, 5.0, 0.0), 1, 1.0)
    _drive(em, 1.0, 0.0, 0.1, int(round(stretch_m * 10)) - 12)
    em.update((20.0, 5.0, 0.0), 2, 3.0)
    _drive(em, 1.0, 0.0, 0.1, 2)
    assert em.update((5.8, 5.0, 1.0), 0, 3.2) == 0
    assert [(c.source, c.target) for c in em.loop_closures] == [(2, 0)]
    return em


def test_loop_closure_after_a_long_unrecognised_stretch_is_anchored_on_the_view():
    """After driving further than closure_anchor_distance_m without re-entering a known
    experience, the packet's offset from the recognised one is mostly drift: the robot is
    placed at the experience's own position (its heading still from the pose cells), and the
    packet is asked to move onto the experience's cells; a short stretch keeps the zone offset."""
    th = 2 * math.pi / 36
    em = _closure_after(3.0, anchor_m=2.0)
    assert em.anchored_closures == 1 and em.unrecognised_m == 0.0
    np.testing.assert_allclose(em.rel, [0.0, 0.0, th], atol=1e-12)
    np.testing.assert_allclose(em.take_packet_correction(), (-0.8, 0.0), atol=1e-12)
    assert em.take_packet_correction() is None               # once
    d = em.state_dict()
    assert float(d["unrecognised_m"]) == 0.0 and int(d["anchored_closures"]) == 1

    for anchor_m in (0.0, 5.0):                               # off, or the stretch was too short
        em = _closure_after(3.0, anchor_m=anchor_m)
        assert em.anchored_closures == 0 and em.take_packet_correction() is None
        np.testing.assert_allclose(em.rel, [0.8 * 0.25, 0.0, th], atol=1e-12)
    with pytest.raises(Exception, match="closure_anchor_distance_m"):
        ExperienceMapConfig(closure_anchor_distance_m=-1.0)


def test_solve_every_links_solves_the_fixed_point_as_links_accumulate():
    """solve_every_links=N solves eq. 8's fixed point directly once N links have been made
    since the last solve (the sweeps alone fall short on long maps); off by default."""
    def square(every: int) -> ExperienceMap:
        """A 1 m square whose odometry turns 95 degrees at each corner, closed on place 0."""
        em = ExperienceMap(ExperienceMapConfig(solve_every_links=every, relax_iterations=0), (30, 30, 36))
        cells = [(5.0, 5.0, 0.0), (9.0, 5.0, 9.0), (9.0, 9.0, 18.0), (5.0, 9.0, 27.0), (5.0, 5.0, 0.0)]
        em.update(cells[0], 0, 0.0)
        for k in range(1, 5):
            _drive(em, 1.0, 0.0, 0.1, 10)
            if k < 4:
                _drive(em, 0.0, math.radians(95.0), 0.1, 10)
            em.update(cells[k], k % 4, float(k))
        return em

    off, on = square(0), square(2)
    assert off.n_links == on.n_links == 4 and len(off.loop_closures) == len(on.loop_closures) == 1
    assert off.solves == 0 and on.solves == 2 and int(on.state_dict()["links_since_solve"]) == 0
    assert np.max(np.abs(on.poses - off.poses)) > 0.05        # the loop's error was spread
    off.solve()                                               # the same fixed point
    np.testing.assert_allclose(on.poses, off.poses, atol=1e-9)
    with pytest.raises(Exception, match="solve_every_links"):
        ExperienceMapConfig(solve_every_links=-1)


def _revisit_reversed(margins, templates=(9, 8, 7), **config) -> ExperienceMap:
    """Ten places 0.25 m apart along x (templates 0-9), a long stretch elsewhere, then back
    over them facing the other way while the packet has drifted far off (cells (40, 20, 16)):
    each view matches an old template with the panorama's rotation of pi."""
    em = ExperienceMap(ExperienceMapConfig(**{"zone_view_rotation": True, "reentry_min_age_s": 10.0, **config}),
                       (60, 30, 36))
    for k in range(10):
        em.note_view(k, 0.5 * k, 1.0, 1.0)
        em.update((5.0 + k, 5.0, 0.0), k, 0.5 * k)
        _drive(em, 0.5, 0.0, 0.1, 5)
    for k in range(20):                                        # elsewhere, 20 s
        em.note_view(100 + k, 5.0 + k, 1.0, 1.0)
        em.update((30.0 + k, 20.0, 16.0), 100 + k, 5.0 + k)
        _drive(em, 1.0, 0.0, 0.1, 10)
    for i, (k, margin) in enumerate(zip(templates, margins)):
        _drive(em, 0.5, 0.0, 0.1, 5)                           # 0.25 m between views
        em.note_view(k, 30.0 + i, 0.9, margin, math.pi)
        em.update((40.0 + i, 20.0, 16.0), k, 30.0 + i, view_angle=math.pi)
    return em


def test_view_anchored_reentry_after_consecutive_unambiguous_old_matches():
    """reentry_frames: three strong, unambiguous matches in a row to experiences made long
    before, consistent with the odometry, re-enter the last at once (a loop closure), placed
    on it with the heading from the view's rotation, and move the packet onto its cells,
    turned by that rotation; without the rule the far-off packet makes new experiences."""
    em = _revisit_reversed([0.3, 0.3, 0.3], reentry_frames=3)
    assert em.reentries == 1 and em.current == 7
    assert em.loop_closures[-1].target == 7
    np.testing.assert_allclose(em.rel, [0.0, 0.0, -math.pi], atol=1e-12)
    # packet (42, 20, 16) -> experience 7's cells (12, 5, 0) turned by pi (18 cells): (12, 5, 18)
    np.testing.assert_allclose(em.take_packet_correction(), (-30.0, -15.0, 2.0), atol=1e-9)
    d = em.state_dict()
    assert int(d["reentries"]) == 1 and d["reentry_history"].shape == (0, 2)

    two = _revisit_reversed([0.3, 0.3], templates=(9, 8), reentry_frames=3)   # one frame short
    assert two.reentries == 0 and two.current == two.n_experiences - 1 and two.current >= 30
    for bad in (dict(margins=[0.3, 0.05, 0.3]),                               # an ambiguous match
                dict(margins=[0.3, 0.3, 0.3], templates=(9, 1, 8)),           # 2 m jumps in 0.25 m
                dict(margins=[0.3, 0.3, 0.3], reentry_min_age_s=100.0)):      # not old enough
        config = {"reentry_frames": 3, **{k: v for k, v in bad.items() if k.startswith("reentry")}}
        em = _revisit_reversed(bad["margins"], bad.get("templates", (9, 8, 7)), **config)
        assert em.reentries == 0 and em.current >= 30, bad
    off = _revisit_reversed([0.3, 0.3, 0.3])
    assert off.reentries == 0 and off.current >= 30
    with pytest.raises(Exception, match="reentry_frames"):
        ExperienceMapConfig(reentry_frames=-1)
    with pytest.raises(Exception, match="reentry_min_margin"):
        ExperienceMapConfig(reentry_min_margin=math.nan)


def test_a_closure_beyond_odometrys_drift_is_refused_and_one_within_it_taken():
    """closure_drift_fraction 0.3, floor 20 m. A straight 210 m drive, one experience every 10 m,
    then the view and the pose cells point back at the first experience while the map has the
    robot 210 m from it and the only way there is those 210 m of links: 0.3 x 210 + 20 = 83 m
    of drift at most, so the closure is refused and a new experience made. Driven back to 5 m
    from it (within the floor) the same match is taken."""
    cfg = ExperienceMapConfig(closure_drift_fraction=0.3, closure_drift_floor_m=20.0)
    em = ExperienceMap(cfg, (40, 40, 36), cell_size_m=2.5)
    for k in range(21):
        em.update((float(k % 40), 5.0, 0.0), k, float(k))
        _drive(em, 10.0, 0.0, 0.1, 10)
    far = em.n_experiences
    assert em.update((0.0, 5.0, 0.0), 0, 30.0) == far      # refused: a new experience, no closure
    assert em.refused_closures == 1 and not em.loop_closures and em.n_experiences == far + 1
    _drive(em, -10.0, 0.0, 0.1, 205)                          # back to 5 m from the first experience
    em.update((1.0, 5.0, 0.0), 999, 60.0)
    assert em.update((0.0, 5.0, 0.0), 0, 61.0) == 0          # within the floor: the loop closes
    assert len(em.loop_closures) == 1 and em.loop_closures[0].target == 0
    # off (the default) the first match would have closed at once
    em2 = ExperienceMap(ExperienceMapConfig(), (40, 40, 36), cell_size_m=2.5)
    for k in range(21):
        em2.update((float(k % 40), 5.0, 0.0), k, float(k))
        _drive(em2, 10.0, 0.0, 0.1, 10)
    assert em2.update((0.0, 5.0, 0.0), 0, 30.0) == 0 and len(em2.loop_closures) == 1
    with pytest.raises(Exception, match="closure_drift_fraction"):
        ExperienceMapConfig(closure_drift_fraction=-0.1)
