"""The object searcher's choice of headings at a node, in closed form."""

import math

import pytest

from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig


def _searcher_on(points):
    s = ObjectSearcher({}, (0.0, 0.0, 0.0), SearcherConfig(headings_across_path=True, second_view_angle_deg=25.0))
    for x, y in points:
        s.graph.update((x, y, 0.0))
    return s


@pytest.mark.parametrize("way, across", [([(0, 0), (1, 0), (2, 0)], math.pi / 2),       # east-west aisle: look north
                                         ([(0, 0), (0, 1), (0, 2)], math.pi),           # north-south: look west
                                         ([(0, 0), (1, 1), (2, 2)], 3 * math.pi / 4)])  # diagonal
def test_the_first_heading_is_across_the_way_driven_through_the_node(way, across):
    s = _searcher_on(way)
    middle = 1
    got = s._across_path(middle)
    # an axis: the heading and its opposite are the same pair of views
    assert math.remainder(got - across, math.pi) == pytest.approx(0.0, abs=1e-9)


def test_a_node_without_edges_keeps_the_map_frames_east():
    s = _searcher_on([(0, 0)])
    assert s._across_path(0) == 0.0


def test_a_second_view_is_taken_across_the_ray_from_the_nearest_node_that_crosses_it():
    from types import SimpleNamespace

    from ratslam.objects.object_map import Recognition

    s = _searcher_on([(x, 0.0) for x in range(9)])  # an east-west aisle, nodes 1 m apart; the robot at its east end
    s.models = {"can": [SimpleNamespace(sift_reference_range_m=1.0)]}
    at = int(np_argmin_x(s, 2.0))
    # seen looking north from x = 2, verified at zoom 2: the can guessed 2 m along the ray, at (2, 2)
    seen = Recognition("can", at, 2.0, 0.0, math.pi / 2, math.pi / 2, 0.0, 20, 2.0, 0)
    node, point = s.second_view_node(seen)
    assert point == pytest.approx((2.0, 2.0))
    # x = 1 and 3 see (2, 2) at 26.6 degrees to the ray, 0 and 4 at 45, 5 at 56 (3.6 m off); x = 6 is 4.5 m off, x = 2
    # is the node it was seen from: of those left, x = 5 is the nearest the robot along the aisle
    assert s.graph.positions[node][0] == pytest.approx(5.0, abs=0.05)
    far = Recognition("can", at, 2.0, 0.0, math.pi / 2, math.pi / 2, 0.0, 20, 8.0, 0)  # guessed 8 m away: no node within 4 m
    assert s.second_view_node(far) is None
    # the match's range, 2 m, wins over the zoom's guess: the can at (2, 2) again
    ranged = Recognition("can", at, 2.0, 0.0, math.pi / 2, math.pi / 2, 0.0, 20, 8.0, 0, 2.0)
    assert s.second_view_node(ranged)[1] == pytest.approx((2.0, 2.0))
    # 4.6 m out no node is within 4 m (x = 2 is where it was seen); 0.8 x nearer, at (2, 3.68), x = 1 and 3 are
    # (3.8 m, 15.2 degrees across, with the default 15): x = 3, the nearer the robot
    from dataclasses import replace

    s.config = replace(s.config, second_view_angle_deg=15.0)
    node, point = s.second_view_node(Recognition("can", at, 2.0, 0.0, math.pi / 2, math.pi / 2, 0.0, 20, 8.0, 0, 4.6))
    assert point == pytest.approx((2.0, 3.68)) and s.graph.positions[node][0] == pytest.approx(3.0, abs=0.05)


def np_argmin_x(s, x):
    import numpy as np

    return np.argmin(np.abs(s.graph.positions[:, 0] - x))
