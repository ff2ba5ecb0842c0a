"""RatChat zones measured along the map's links: folded maps, fallbacks, presets."""

import numpy as np
import pytest

from ratslam.concepts import (
    ConceptConfig,
    ConceptLearner,
    activation_zone,
    concept_preset,
    link_zone,
    map_zone_from_nearest,
)
from ratslam.errors import ConfigError, InputError


def _chain_links(first: int, n: int) -> np.ndarray:
    return np.column_stack([np.arange(first, first + n - 1), np.arange(first + 1, first + n)])


def _folded_map(spacing: float = 0.2, n: int = 100, gap: float = 0.5):
    """Two rooms driven one after the other, laid by drift 0.5 m apart, joined at one end only."""
    x = np.arange(n) * spacing
    positions = np.vstack([np.c_[x, np.zeros(n)], np.c_[x[::-1], np.full(n, gap)]])
    links = np.vstack([_chain_links(0, n), _chain_links(n, n), [[n - 1, n]]])
    labels = np.array(["room_a"] * n + ["room_b"] * n)
    return positions, links, labels


def test_link_zone_equals_the_straight_line_zone_along_a_straight_chain():
    x = np.arange(30) * 0.3
    positions = np.c_[x, np.zeros(30)]
    links = _chain_links(0, 30)
    ids = np.array([0, 7, 29, 7])
    np.testing.assert_allclose(link_zone(positions, links, ids, 1.0).toarray(),
                               activation_zone(positions, ids, 1.0).toarray(), atol=1e-6)


def test_link_zone_keeps_a_fold_apart():
    positions, links, _ = _folded_map()
    # experience 10 of room a lies 0.5 m from room b's 189 in the map, 36 m away along the links
    straight = activation_zone(positions, [10], 1.0).toarray()[0]
    along = link_zone(positions, links, [10], 1.0).toarray()[0]
    assert straight[100:].sum() > 0 and along[100:].sum() == 0
    assert along[10] == pytest.approx(1.0) and along[[9, 11]] == pytest.approx([0.8, 0.8], abs=1e-6)


def test_rooms_crossing_in_the_map_are_learned_along_the_links_not_by_straight_line():
    # drift laid room b's path across room a's (30 degrees, the robot never drove between)
    rng = np.random.default_rng(0)
    t = np.arange(100) * 0.2
    a = np.c_[t, np.zeros(100)]
    b = np.c_[10.0 + (t - 10.0) * np.cos(np.pi / 6), (t - 10.0) * np.sin(np.pi / 6)]
    positions = np.vstack([a, b]) + rng.normal(0.0, 0.03, (200, 2))
    links = np.vstack([_chain_links(0, 100), _chain_links(100, 100), [[99, 100]]])
    labels = np.array(["room_a"] * 100 + ["room_b"] * 100)
    ids = np.arange(200)
    correct = {}
    for name in ("paper", "links"):
        learner = ConceptLearner(concept_preset(name), seed=1)
        learner.add_examples(ids, labels)
        learner.train(positions, links=links)
        recall = learner.recall(positions, ids, links=links)
        correct[name] = np.array(recall.labels, dtype=object) == labels
    assert correct["links"].all()
    assert not correct["paper"].all()                  # the crossing's zones hold both rooms
    missed = positions[~correct["paper"]]
    assert np.all(np.linalg.norm(missed - [10.0, 0.0], axis=1) < 2.0)


def test_unrecognised_revisit_falls_back_to_the_straight_line_zone():
    positions, links, labels = _folded_map(gap=3.0)     # rooms 3 m apart: no fold
    ids = np.arange(len(positions))
    # a revisit of room a that RatSLAM did not recognise: new experiences 0.3 m off,
    # linked only to each other
    revisit = positions[20:60] + [0.0, -0.3]
    grown = np.vstack([positions, revisit])
    grown_links = np.vstack([links, _chain_links(len(positions), len(revisit))])
    learner = ConceptLearner(concept_preset("links"), seed=2)
    learner.add_examples(ids, labels)
    learner.train(positions, links=links)
    new = np.arange(len(positions), len(grown))
    recall = learner.recall(grown, new, links=grown_links)
    assert all(label == "room_a" for label in recall.labels)


def test_nearest_trained_zone_reaches_past_the_radius():
    positions, links, labels = _folded_map(gap=4.0)
    ids = np.arange(len(positions))
    stray = np.vstack([positions, [[10.0, -1.6]]])      # 1.6 m from room a, 5.6 m from room b
    for name, expected in (("paper", None), ("links", "room_a")):
        learner = ConceptLearner(concept_preset(name), seed=3)
        learner.add_examples(ids, labels)
        learner.train(positions, links=links, epochs=500)
        assert learner.recall(stray, [len(positions)], links=links).labels[0] == expected
    zone = map_zone_from_nearest(stray, [len(positions)], ids, 1.0).toarray()[0]
    assert zone.max() == pytest.approx(1.0) and zone[100:].sum() == 0


def test_links_preset_needs_links_and_checks_them():
    positions, links, labels = _folded_map(n=10)
    learner = ConceptLearner(concept_preset("links"), seed=0)
    learner.add_examples(np.arange(20), labels)
    with pytest.raises(InputError):
        learner.train(positions)
    with pytest.raises(InputError):
        learner.train(positions, links=np.array([[0, 25]]))
    with pytest.raises(ConfigError):
        ConceptConfig(zone_distance="euclid")
    with pytest.raises(ConfigError):
        concept_preset("nope")
    assert concept_preset("paper") == ConceptConfig()


def test_links_learner_state_round_trip_keeps_taught_flags(tmp_path):
    positions, links, labels = _folded_map(n=40, gap=3.0)
    revisit = positions[5:30] + [0.0, -0.3]
    grown = np.vstack([positions, revisit])
    learner = ConceptLearner(concept_preset("links"), seed=4)
    learner.add_examples(np.arange(80), labels)
    learner.train(positions, links=links, epochs=300)
    learner.save(tmp_path / "c.npz")
    back = ConceptLearner.load(tmp_path / "c.npz")
    np.testing.assert_array_equal(back.taught_inputs, learner.taught_inputs)
    new = np.arange(80, len(grown))
    np.testing.assert_allclose(back.outputs(grown, new, links=links), learner.outputs(grown, new, links=links))
