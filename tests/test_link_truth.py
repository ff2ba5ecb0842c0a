"""benchmarks.diagnostics.link_truth: links judged against their ends' true places, closed-form cases."""

import numpy as np

from benchmarks.diagnostics.link_truth import CLAIM_SLACK_M, link_summary, link_truth


def _room_with_wall():
    """A 10 m x 10 m grid at 0.1 m with a wall 0.2 m thick along x = 5 m, from y = 0 to 6 m."""
    obstacles = np.zeros((100, 100), bool)
    obstacles[:60, 50:52] = True
    return obstacles, (0.0, 0.0), 0.1


def test_links_through_a_wall_or_off_their_claimed_length_are_false():
    obstacles, origin, res = _room_with_wall()
    made = np.array([[2.0, 2.0], [4.0, 2.0], [7.0, 2.0], [2.0, 8.0], [8.0, 8.0], [np.nan, np.nan]])
    src = np.array([0, 1, 3, 0, 0])
    dst = np.array([1, 2, 4, 3, 5])
    claimed = np.array([2.2, 3.0, 5.5, 0.1, 0.1])
    t = link_truth(obstacles, origin, res, made, src, dst, claimed)
    np.testing.assert_allclose(t["length_m"][:4], [2.0, 3.0, 6.0, 6.0], atol=1e-9)
    # 0-1 free; 1-2 crosses the 0.2 m wall: 0.2 m inside is within the slack, so not false
    assert t["through_m"][0] == 0.0
    assert abs(t["through_m"][1] - 0.2) <= 0.05 + 1e-9
    assert not t["false"][0] and not t["false"][1]
    # 3-4 passes above the wall's end (y = 8 m): free, and 6 m against 5.5 m claimed is near enough
    assert t["through_m"][2] == 0.0 and not t["false"][2]
    # 0-3: free floor, but 6 m apart where the link claims 0.1 m (a look-alike place recognised)
    assert t["through_m"][3] == 0.0 and 6.0 - 0.1 > CLAIM_SLACK_M and t["false"][3]
    # an end with no true place is not judged
    assert not t["judged"][4] and not t["false"][4] and np.isnan(t["length_m"][4])


def test_a_thick_wall_makes_a_link_false_and_the_summary_counts_after_the_tour():
    obstacles, origin, res = _room_with_wall()
    obstacles[:60, 45:56] = True     # now 1.1 m thick
    made = np.array([[2.0, 2.0], [8.0, 2.0], [2.0, 4.0]])
    t = link_truth(obstacles, origin, res, made, np.array([0, 0]), np.array([1, 2]), np.array([6.0, 2.0]))
    assert abs(t["through_m"][0] - 1.1) <= 0.06 and t["false"][0]
    assert not t["false"][1]
    s = link_summary(t, made_time=np.array([50.0, 10.0]), tour_end=20.0)
    assert s == {"links": 2, "judged": 2, "false": 1, "false_after_tour": 1}
    assert link_summary(t, made_time=np.array([5.0, 10.0]), tour_end=20.0)["false_after_tour"] == 0
