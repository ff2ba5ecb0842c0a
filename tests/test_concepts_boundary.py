"""RatChat at room boundaries (presets ``trajectory`` and ``robot``): zones centred on the robot,
unrecognised revisits on their nearest taught place, uncertain steps answered along the path."""

from dataclasses import replace

import numpy as np
import pytest

from ratslam.concepts import (
    ConceptConfig,
    ConceptLearner,
    NearestLabelBaseline,
    accumulate,
    concept_preset,
    robot_zone,
)
from ratslam.errors import ConfigError, InputError, StateFileError


def _corridor(door_x: float = 5.06):
    """Experiences every 0.25 m on a straight path, steps every 0.125 m; a door inside one experience."""
    x_exp = np.arange(0.0, 10.0, 0.25)
    positions = np.c_[x_exp, np.zeros_like(x_exp)]
    links = np.c_[np.arange(len(x_exp) - 1), np.arange(1, len(x_exp))]
    x = np.arange(0.0, 9.9, 0.125) + 0.01
    ids = np.floor(x / 0.25).astype(np.int64)
    offsets = np.c_[x - x_exp[ids], np.zeros_like(x)]
    labels = np.where(x < door_x, "room_a", "corridor")
    return positions, links, ids, offsets, labels


def _quick(name: str, epochs: int = 2000) -> ConceptConfig:
    return replace(concept_preset(name), epochs=epochs)


def test_robot_zone_is_the_closeness_rule_around_the_robot_and_keeps_a_fold_apart():
    x = np.arange(0.0, 5.0, 0.25)
    positions = np.vstack([np.c_[x, np.zeros_like(x)], np.c_[x[::-1], np.full_like(x, 0.5)]])
    n = len(x)
    links = np.vstack([np.c_[np.arange(n - 1), np.arange(1, n)],
                       np.c_[np.arange(n, 2 * n - 1), np.arange(n + 1, 2 * n)], [[n - 1, n]]])
    offsets = np.array([[0.1, 0.0], [0.0, 0.0]])
    zone = robot_zone(positions, [4, 4], offsets, 1.0).toarray()
    point = positions[4] + offsets[0]
    expected = np.clip(1.0 - np.linalg.norm(positions - point, axis=1), 0.0, None)
    np.testing.assert_allclose(zone[0], expected, atol=1e-12)     # straight line: the fold joins in
    assert zone[0, n:].sum() > 0
    along = robot_zone(positions, [4, 4], offsets, 1.0, links=links).toarray()
    assert along[:, n:].sum() == 0                                 # along the links it does not
    np.testing.assert_allclose(along[0, :n], expected[:n], atol=1e-12)
    assert along[1, 4] == pytest.approx(1.0) and along[0, 4] == pytest.approx(0.9)
    with pytest.raises(InputError):
        robot_zone(positions, [4, 4], offsets[:1], 1.0)


def test_robot_centred_zones_tell_the_two_sides_of_a_door_apart():
    # the door runs through experience 20: its first step is room_a, its second corridor
    positions, links, ids, offsets, labels = _corridor()
    correct = {}
    for name in ("trajectory", "robot"):
        learner = ConceptLearner(_quick(name), seed=0)
        learner.add_examples(ids, labels, offsets=offsets)
        learner.train(positions, links=links)
        recall = learner.recall(positions, ids, links=links, offsets=offsets)
        correct[name] = np.asarray(recall.labels, dtype=object) == labels
    baseline = NearestLabelBaseline()
    baseline.add_examples(ids, labels)
    base_correct = np.asarray(baseline.predict(positions, ids), dtype=object) == labels
    assert correct["robot"].all()
    # one label per experience cannot be right on both sides of the door
    assert correct["trajectory"].sum() == base_correct.sum() == len(labels) - 1


def test_an_uncertain_step_is_answered_with_the_room_the_robot_came_from():
    positions, links, ids, offsets, labels = _corridor(door_x=5.125)   # steps 40, 41 share experience 20
    outcomes = {}
    for name in ("links", "trajectory"):
        learner = ConceptLearner(_quick(name), seed=0)
        learner.add_examples(ids, labels)
        learner.train(positions, links=links)
        outcomes[name] = learner.recall(positions, ids, links=links)
    paper_rule = outcomes["links"]
    assert paper_rule.uncertain[40] and paper_rule.labels[40] is None       # the 2/3 rule abstains
    ours = outcomes["trajectory"]
    assert ours.boundary[40] and not ours.uncertain[40]
    assert ours.labels[40] == "room_a"        # the steps before were room_a
    assert not ours.boundary[:38].any() and list(ours.labels[:38]) == list(labels[:38])


def test_recall_one_step_at_a_time_with_carry_equals_the_whole_trajectory():
    positions, links, ids, offsets, labels = _corridor(door_x=5.125)
    learner = ConceptLearner(_quick("robot", 500), seed=1)
    learner.add_examples(ids, labels, offsets=offsets)
    learner.train(positions, links=links)
    whole = learner.recall(positions, ids, links=links, offsets=offsets)
    carry, stepwise = None, []
    for k in range(len(ids)):
        one = learner.recall(positions, ids[k:k + 1], links=links, offsets=offsets[k:k + 1], carry=carry)
        carry = one.carry
        stepwise.append(one.labels[0])
    assert stepwise == list(whole.labels)
    np.testing.assert_allclose(carry, whole.carry)


def test_accumulate_is_the_decaying_sum():
    y = np.random.default_rng(0).random((6, 3))
    s, last = accumulate(y, 0.3, np.ones(3))
    expected, prev = [], np.ones(3)
    for row in y:
        prev = row + 0.3 * prev
        expected.append(prev)
    np.testing.assert_allclose(s, expected)
    np.testing.assert_allclose(last, expected[-1])
    with pytest.raises(InputError):
        accumulate(y, 0.3, np.ones(2))


def test_an_unrecognised_revisit_takes_the_zone_of_its_nearest_taught_place():
    # a revisit RatSLAM did not recognise: new experiences 5 cm beside the first pass, linked
    # only to each other; near the door the straight-line zone also holds the far side
    positions, links, ids, offsets, labels = _corridor(door_x=5.06)
    taught = np.unique(ids)
    revisit = positions[14:27] + [0.0, 0.05]
    grown = np.vstack([positions, revisit])
    n0 = len(positions)
    new = np.arange(n0, len(grown))
    grown_links = np.vstack([links, np.c_[new[:-1], new[1:]]])
    learner = ConceptLearner(_quick("robot"), seed=2)
    learner.add_examples(ids, labels, offsets=offsets)
    learner.train(positions, links=links)
    snapped = learner.nearest_taught(grown, new)
    np.testing.assert_array_equal(snapped, taught[14:27])
    # the snapped step sees the input pattern of the taught place itself, whatever its offset
    np.testing.assert_allclose(learner.outputs(grown, new, links=grown_links, offsets=np.full((new.size, 2), 0.1)),
                               learner.outputs(grown, snapped, links=grown_links))
    truth = np.where(revisit[:, 0] < 5.06, "room_a", "corridor")
    recall = learner.recall(grown, new, links=grown_links)
    # one label per experience: right except on the far side of the door inside experience 20
    assert (np.asarray(recall.labels, dtype=object) == truth).sum() >= len(truth) - 1


def test_offsets_survive_a_state_round_trip(tmp_path):
    positions, links, ids, offsets, labels = _corridor()
    learner = ConceptLearner(_quick("robot", 200), seed=3)
    learner.add_examples(ids, labels, offsets=offsets)
    learner.train(positions, links=links)
    learner.save(tmp_path / "c.npz")
    back = ConceptLearner.load(tmp_path / "c.npz")
    np.testing.assert_allclose(back.outputs(positions, ids, links=links, offsets=offsets),
                               learner.outputs(positions, ids, links=links, offsets=offsets))
    state = learner.state_dict()
    state["example_offsets"] = state["example_offsets"][:3]
    with pytest.raises(StateFileError):
        ConceptLearner().load_state_dict(state, file="c.npz")


def test_bad_boundary_settings_raise_project_errors():
    for field, value in (("zone_centre", "pose"), ("untaught_zone", "far"), ("boundary_answer", "guess"),
                         ("trajectory_decay", 1.0), ("trajectory_decay", -0.1), ("trajectory_decay", True)):
        with pytest.raises(ConfigError) as err:
            ConceptConfig(**{field: value})
        assert err.value.field == field
    learner = ConceptLearner(concept_preset("robot"), seed=0)
    with pytest.raises(InputError):
        learner.add_examples([0, 1], ["a", "b"], offsets=np.zeros((3, 2)))
    with pytest.raises(InputError):
        learner.add_examples([0, 1], ["a", "b"], offsets=np.full((2, 2), np.nan))


def test_a_fold_is_told_apart_along_the_links_and_a_door_by_the_straight_line():
    """Closed form. Taught: a corridor along y = 0.6 (ids 0-20) and a room along y = 0 (ids
    21-41), joined only at their far ends by a 6 m detour (ids 42-65): drift laid the room
    within 0.6 m of the corridor. An unrecognised revisit of the room (untaught ids 66-72, 5 cm
    beside the room, linked to the room's start) is nearer the corridor in a straight line at
    one step (0.29 against 0.31 m): the links give it the room. A step within an experience's
    length (0.25 m) of the corridor stays with it. Beside a door (both sides a link apart) the
    straight line decides."""
    corridor = np.c_[np.linspace(0.0, 5.0, 21), np.full(21, 0.6)]
    room = np.c_[np.linspace(0.0, 5.0, 21), np.zeros(21)]
    detour = np.c_[np.full(24, 5.5), np.linspace(-3.0, 3.0, 24)]           # the long way round
    revisit = np.c_[np.linspace(1.0, 2.5, 7), np.full(7, 0.05)]
    revisit[3, 1] = 0.31                                                   # a step nearer the corridor
    revisit[5, 1] = 0.40                                                   # 0.2 m from the corridor
    positions = np.vstack([corridor, room, detour, revisit])
    chain = lambda ids: np.c_[ids[:-1], ids[1:]]  # noqa: E731
    links = np.vstack([chain(np.arange(21)), chain(np.arange(21, 42)), chain(np.r_[20, np.arange(42, 66), 41]),
                       chain(np.r_[25, np.arange(66, 73)])])
    taught = np.arange(42)
    labels = ["corridor"] * 21 + ["room"] * 21
    base = _quick("robot", 10)
    for zone, expect_room in (("nearest", False), ("nearest_links", True)):
        learner = ConceptLearner(replace(base, untaught_zone=zone), seed=0)
        learner.add_examples(taught, labels, offsets=np.zeros((42, 2)))
        learner.train(positions[:42], links=links[:40])
        snapped = learner.nearest_taught(positions, np.arange(66, 73), links=links if zone == "nearest_links" else None)
        in_room = snapped[3] >= 21
        assert in_room == expect_room, (zone, snapped)
        assert np.all(snapped[[0, 1, 2, 4, 6]] >= 21)                      # plainly nearer the room
        assert snapped[5] < 21                                             # at the corridor, whatever the links
    # a door: the two sides one link apart; a point 0.1 m nearer side A stays with A
    learner = ConceptLearner(replace(base, untaught_zone="nearest_links"), seed=0)
    door = np.array([[0.0, 0.0], [0.2, 0.0], [0.4, 0.0], [0.5, 0.12]])
    door_links = np.array([[0, 1], [1, 2], [2, 3]])
    learner.add_examples(np.arange(3), ["a", "a", "b"], offsets=np.zeros((3, 2)))
    learner.train(door[:3], links=door_links[:2])
    assert learner.nearest_taught(door, [3], links=door_links)[0] == 2
    assert learner.nearest_taught(np.vstack([door[:3], [[0.27, 0.05]]]), [3],
                                  links=np.array([[0, 1], [1, 2], [2, 3]]))[0] == 1
