"""Recognitions stored at navigation nodes and triangulated, against closed-form rays."""

import math

import numpy as np
import pytest

from ratslam.errors import InputError
from ratslam.objects.object_map import ObjectMap, Recognition
from ratslam.objects.triangulate import BearingObservation, Triangulation


def _seen(name, node, cam, target, t=0.0):
    b = math.atan2(target[1] - cam[1], target[0] - cam[0])
    return Recognition(name, node, cam[0], cam[1], b, b, t)


def test_an_object_seen_from_two_nodes_is_placed_where_the_rays_cross():
    target = (3.0, 2.0)
    m = ObjectMap()
    m.add(_seen("rice", 0, (0.0, 0.0), target))
    m.add(_seen("rice", 0, (0.05, 0.0), (3.5, 2.5)))  # a second sighting from node 0: not a second ray
    m.add(_seen("rice", 1, (4.0, -1.0), target))
    assert m.nodes_seeing("rice") == [0, 1] and len(m.rays("rice")) == 2
    est = m.position("rice")
    assert isinstance(est, Triangulation) and np.allclose(est.position, target, atol=1e-9)
    assert np.allclose(m.estimate_xy("rice"), target, atol=1e-9)
    assert [r.node for r in m.at_node(0)] == [0, 0]


def test_one_node_keeps_a_ray_and_nothing_seen_is_none():
    m = ObjectMap()
    m.add(_seen("cup", 2, (1.0, 1.0), (1.0, 4.0)))
    ray = m.position("cup")
    assert isinstance(ray, BearingObservation) and ray.bearing == pytest.approx(math.pi / 2)
    assert np.allclose(m.estimate_xy("cup", fallback_range_m=2.0), (1.0, 3.0))
    assert m.position("book") is None and m.estimate_xy("book") is None
    assert m.names() == ["cup"]


def test_a_non_finite_recognition_is_refused():
    with pytest.raises(InputError, match="recognition"):
        ObjectMap().add(Recognition("cup", 0, math.nan, 0.0, 0.0, 0.0, 0.0))
