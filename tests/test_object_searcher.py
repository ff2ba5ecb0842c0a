"""The object searcher's choice of headings at a node, in closed form."""

import math

import pytest

from tasks.agents.object_searcher import ObjectSearcher, SearcherConfig


def _searcher_on(points):
    s = ObjectSearcher({}, (0.0, 0.0, 0.0), SearcherConfig(headings_across_path=True))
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
