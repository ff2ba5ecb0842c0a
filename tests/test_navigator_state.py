"""The navigator's saved state: a navigator loaded from disk is the one that was saved.

No simulator: a navigator is fed synthetic camera images, odometry and laser scans (a robot
driving a square), taught places and given laser references, saved, loaded into a freshly
built navigator, and both are fed the same next frames: their maps, places, laser
references and poses must agree exactly. Corrupt or mismatched state folders are refused
with the project's own error naming the file and field.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ratslam.errors import StateFileError
from tasks.agents.navigator_config import NavigatorConfig
from tasks.agents.navigator_state import (current_state, keep_only, load_navigator, save_navigator,
                                          state_folder)
from tasks.agents.ratslam_navigator import RatSLAMNavigator

PLACES = ("charger", "kitchen", "lab")
ANGLES = np.linspace(-math.pi / 2, math.pi / 2, 61)


def _observation(rng: np.random.Generator, k: int, scene: int = 0) -> dict[str, np.ndarray]:
    """Frame ``k`` of a drive round a 4 m square: forward 0.3 m/s with a turn every 40 frames;
    the image is a fixed pattern per side (so sides are recognised again on the next lap);
    another ``scene`` shows other patterns (the same places looking new)."""
    side = (k // 40) % 4
    turning = k % 40 >= 35
    v, w = (0.0, (math.pi / 2) / (5 * 0.1)) if turning else (0.3, 0.0)
    pattern = np.random.default_rng([side, scene]).integers(0, 255, (48, 64, 1), dtype=np.uint8)
    img = np.clip(pattern.astype(int) + rng.integers(-3, 4, pattern.shape), 0, 255).astype(np.uint8)
    laser = (2.0 + 0.5 * np.cos(3 * ANGLES + side)).astype(np.float32)
    return {"forward": img, "odometry": np.array([v, w], np.float32), "laser": laser}


def _navigator() -> RatSLAMNavigator:
    return RatSLAMNavigator(PLACES, ANGLES, 0.1, config=NavigatorConfig())


def _toured(n_frames: int = 330) -> RatSLAMNavigator:
    """A navigator after a synthetic 'tour': mapping, laser references, three taught places."""
    rng = np.random.default_rng(0)
    nav = _navigator()
    nav._touring = True
    for k in range(n_frames):
        nav.observe(_observation(rng, k))
        if k in (20, 120, 220):
            nav.teach(PLACES[(k // 100) % 3])
    nav._touring = False
    nav._taught_experiences = nav.slam.n_experiences
    nav._tour_end_time = float(nav.slam.time)
    nav.slam.experience_map.freeze()
    em = nav.slam.experience_map
    nav.tracker.seed(em.current, em.rel)
    return nav


def test_a_loaded_navigator_continues_exactly_as_the_saved_one(tmp_path):
    nav = _toured()
    assert nav.slam.n_experiences > 10 and len(nav.places) == 3 and nav.tracker.n_refs == nav.slam.n_experiences
    save_navigator(nav, tmp_path, 7)
    assert current_state(tmp_path) == state_folder(tmp_path, 7)
    other = _navigator()
    load_navigator(other, state_folder(tmp_path, 7))
    assert other.places.keys() == nav.places.keys()
    for name in nav.places:
        assert other.places[name][0] == nav.places[name][0]
        np.testing.assert_array_equal(other.places[name][1], nav.places[name][1])
    assert other.tour_end_time == nav.tour_end_time and other._taught_experiences == nav._taught_experiences
    np.testing.assert_array_equal(other.tracker.reference_arrays()[0], nav.tracker.reference_arrays()[0])
    np.testing.assert_array_equal(other.tracker.reference_arrays()[1], nav.tracker.reference_arrays()[1])
    np.testing.assert_array_equal(other.pose, nav.pose)
    # both drive on from here: the same frames give the same maps and poses
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    for k in range(330, 420):
        nav.observe(_observation(rng_a, k))
        other.observe(_observation(rng_b, k))
    assert other.slam.n_experiences == nav.slam.n_experiences
    np.testing.assert_array_equal(other.slam.experience_map.poses, nav.slam.experience_map.poses)
    np.testing.assert_allclose(other.pose, nav.pose, atol=1e-12)


def test_states_are_complete_or_absent_and_only_the_named_one_is_kept(tmp_path):
    nav = _toured(200)
    save_navigator(nav, tmp_path, 1)
    save_navigator(nav, tmp_path, 2)
    assert {p.name for p in tmp_path.glob("state-*")} == {"state-000001", "state-000002"}
    (tmp_path / ".state-000003.tmp").mkdir()  # a save killed half-way
    keep_only(tmp_path, 2)
    assert {p.name for p in tmp_path.iterdir()} == {"state-000002", "CURRENT"}
    with pytest.raises(StateFileError) as err:
        state_folder(tmp_path, 1)
    assert "state-000001" in str(err.value)


def test_bad_state_folders_are_refused_naming_file_and_field(tmp_path):
    nav = _toured(200)
    folder = save_navigator(nav, tmp_path, 0)
    (folder / "navigator.npz").write_bytes(b"not a zip file")
    with pytest.raises(StateFileError) as err:
        load_navigator(_navigator(), folder)
    assert "navigator.npz" in str(err.value)
    folder = save_navigator(nav, tmp_path, 1)
    paper = RatSLAMNavigator(PLACES, ANGLES, 0.1, config=NavigatorConfig(camera="panorama"))
    with pytest.raises(StateFileError) as err:
        load_navigator(paper, folder)
    assert err.value.field == "camera"
    (tmp_path / "CURRENT").write_text("state-999999\n")
    with pytest.raises(StateFileError) as err:
        current_state(tmp_path)
    assert err.value.field == "CURRENT"


def test_maintenance_bounds_what_delivering_added_and_keeps_the_taught_places(tmp_path):
    nav = _toured(330)
    frozen = nav.slam.experience_map.frozen
    where = {n: nav.place_position(n).copy() for n in nav.places}
    rng = np.random.default_rng(9)
    for k in range(330, 1130):  # five more laps after the tour, each looking new: the map grows where it is dense
        nav.observe(_observation(rng, k, scene=1 + k // 160))
    grown = nav.slam.n_experiences
    assert grown > frozen
    removed = nav.maintain(0.5).removed
    assert removed > 0 and nav.slam.n_experiences == grown - removed
    assert nav.slam.experience_map.frozen == frozen
    for name, xy in where.items():
        np.testing.assert_allclose(nav.place_position(name), xy, atol=1e-9)
    save_navigator(nav, tmp_path, 0)
    other = _navigator()
    load_navigator(other, state_folder(tmp_path, 0))
    assert other.slam.n_experiences == nav.slam.n_experiences
