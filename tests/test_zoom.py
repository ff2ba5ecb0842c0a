"""Zoom planning: greedy cover against the exact (milp) cover, levels from the laser range."""

import itertools
import math

import numpy as np
import pytest

from ratslam.errors import ConfigError, InputError
from ratslam.objects.zoom import (
    ZoomConfig,
    cell_to_angles,
    coverage,
    exact_cover,
    final_zoom,
    greedy_cover,
    next_zoom,
    plan_zoom_views,
)


def brute_force_optimum(cover):
    n_loc = cover.shape[0]
    useful = [i for i in range(n_loc) if cover[i].any()]
    for k in range(1, len(useful) + 1):
        for combo in itertools.combinations(useful, k):
            if cover[list(combo)].any(axis=0).all():
                return k
    raise AssertionError("no cover")


def test_greedy_covers_all_and_is_within_ln_n_plus_one_of_exact():
    rng = np.random.default_rng(0)
    grid = (12, 16)
    worst = 0.0
    for trial in range(60):
        n = int(rng.integers(1, 30))
        cells = np.stack([rng.integers(0, grid[0], n), rng.integers(0, grid[1], n)], axis=1)
        z = float(rng.choice([2.0, 3.0, 4.0, 6.0]))
        cov = coverage(cells, grid, z)
        greedy = greedy_cover(cov)
        exact = exact_cover(cov)
        assert cov[greedy].any(axis=0).all() and cov[exact].any(axis=0).all()
        assert len(exact) <= len(greedy) <= (math.log(n) + 1) * len(exact)
        worst = max(worst, len(greedy) / len(exact))
    assert worst >= 1.0


def test_greedy_bound_on_random_set_systems_and_exact_is_optimal():
    rng = np.random.default_rng(1)
    for trial in range(40):
        n_hyp, n_loc = int(rng.integers(2, 9)), int(rng.integers(3, 9))
        cov = rng.random((n_loc, n_hyp)) < 0.35
        cov[rng.integers(0, n_loc, n_hyp), np.arange(n_hyp)] = True  # every hypothesis coverable
        g, e = greedy_cover(cov), exact_cover(cov)
        assert cov[g].any(axis=0).all()
        assert len(e) == brute_force_optimum(cov)
        assert len(g) <= (math.log(n_hyp) + 1) * len(e)


def test_greedy_takes_the_location_covering_most_first():
    cov = np.array([[1, 1, 0, 0, 0], [0, 1, 1, 1, 0], [0, 0, 0, 1, 1], [1, 0, 0, 0, 0]], bool)
    assert greedy_cover(cov) == [1, 0, 2]
    with pytest.raises(InputError):
        greedy_cover(np.zeros((2, 2), bool))


def test_coverage_keeps_hypotheses_in_the_zoomed_view():
    grid = (30, 40)
    cells = np.array([[15, 20], [15, 24], [15, 30], [2, 20]])
    cov = coverage(cells, grid, relative_zoom=4.0, margin_cells=0.5)  # view 7.5 x 10 cells
    loc = 15 * 40 + 22
    assert cov[loc].tolist() == [True, True, False, False]
    assert cov.shape == (1200, 4)


def test_zoom_levels_follow_the_laser_range():
    cfg = ZoomConfig()  # near 1 m, far level skipped within 2.5 m, close-up equivalent 0.4 m
    assert next_zoom(0.8, 1.0, cfg) == ("none", 1.0)  # within ~1 m: no zoom at all
    assert next_zoom(1.0, 1.0, cfg) == ("none", 1.0)
    assert next_zoom(2.0, 1.0, cfg) == ("intermediate", 2.5)
    assert next_zoom(2.0, 2.5, cfg) == ("none", 2.5)  # close: the far level is skipped
    assert next_zoom(5.0, 1.0, cfg) == ("intermediate", 2.5)  # far: the intermediate level first
    assert next_zoom(3.0, 2.5, cfg) == ("far", 8.0)  # 3 / 0.4 = 7.5, snapped up the ladder
    assert next_zoom(5.0, 2.5, cfg) == ("far", 16.0)
    assert next_zoom(5.0, 16.0, cfg) == ("none", 16.0)
    assert final_zoom(100.0, cfg) == 16.0 and final_zoom(float("inf"), cfg) == 16.0
    assert next_zoom(float("inf"), 1.0, cfg) == ("intermediate", 2.5)  # no laser return: search on
    with pytest.raises(ConfigError):
        ZoomConfig(intermediate_zoom=3.0)
    with pytest.raises(ConfigError):
        ZoomConfig(near_m=3.0, far_skip_m=2.0)


def test_plan_combines_objects_and_covers_everything():
    rng = np.random.default_rng(2)
    grid = (30, 40)
    n = 40
    cells = np.stack([rng.integers(0, 30, n), rng.integers(0, 40, n)], axis=1)
    objects = [("cup", "rice", "soda_can")[i % 3] for i in range(n)]
    ranges = rng.choice([0.7, 2.0, 5.0], n)
    greedy = plan_zoom_views(cells, objects, ranges, grid)
    exact = plan_zoom_views(cells, objects, ranges, grid, method="exact")
    for views in (greedy, exact):
        covered = np.concatenate([v.hypotheses for v in views])
        assert sorted(covered.tolist()) == list(range(n))  # every hypothesis exactly once
        for v in views:
            assert set(v.objects) == {objects[i] for i in v.hypotheses}
            if v.level != "none":
                assert np.all(np.abs(cells[v.hypotheses] - np.array(v.centre_cell)) <= np.array(grid) / (2 * v.relative_zoom))
    assert len(exact) <= len(greedy)
    assert any(len(v.objects) > 1 for v in greedy)  # hypotheses of several objects share a view
    assert {v.level for v in greedy} == {"none", "intermediate"}
    far = plan_zoom_views(cells, objects, np.full(n, 3.0), grid, current_zoom=2.5)
    assert {v.level for v in far} == {"far"} and all(v.relative_zoom == pytest.approx(8.0 / 2.5) for v in far)


def test_cell_to_angles_centre_and_sign():
    assert cell_to_angles((14.5, 19.5), (30, 40), 1.0, 0.8) == pytest.approx((0.0, 0.0))
    pan, tilt = cell_to_angles((0, 39), (30, 40), math.radians(60), math.radians(45))
    assert pan < 0 and tilt > 0  # right of centre pans clockwise, top tilts up
    assert abs(pan) < math.radians(30) and abs(tilt) < math.radians(22.5)


def test_round_robin_views_share_the_views_out_among_objects_by_priority():
    from ratslam.objects.zoom import round_robin_views

    cup = [(0.9, 0, 0, 1, ["cup"]), (0.8, 1, 0, 1, ["cup"]), (0.7, 2, 0, 1, ["cup"])]
    book = [(0.3, 3, 0, 1, ["book"])]
    both = (0.5, 4, 0, 1, ["book", "cup"])
    # each object's best view first (objects in name order: the view of both is the book's
    # best), then each one's second best
    assert round_robin_views(cup + book + [both], 3) == [both, cup[0], book[0]]
    assert round_robin_views(cup + book, 10) == [book[0], cup[0], cup[1], cup[2]]
    assert round_robin_views([], 4) == []
