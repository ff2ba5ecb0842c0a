"""RatChat concept learner: eq. 7 optimiser, rate rule, 2/3 rule, zones, learning."""

import numpy as np
import pytest

from ratslam.concepts import (
    ConceptConfig,
    ConceptLearner,
    MomentumAdaptiveDescent,
    NearestLabelBaseline,
    activation_zone,
    linear_mse,
    uncertain_mask,
)
from ratslam.errors import ConfigError, InputError, StateFileError


# ----------------------------------------------------------------------- eq. 7 by hand

def test_optimiser_follows_eq7_on_hand_computed_two_steps():
    # One sample, input 1, target 1, one output, w = b = 0: error (w + b - 1)^2,
    # gradient 2 (w + b - 1) for both w and b.
    objective = linear_mse(np.array([[1.0]]), np.array([[1.0]]), n_outputs=1, n_inputs=1)
    opt = MomentumAdaptiveDescent(np.zeros(2), objective, ConceptConfig())
    assert opt.error == pytest.approx(1.0)
    np.testing.assert_allclose(opt.gradient, [-2.0, -2.0])
    # Epoch 1: dX = 0.9 * 0 - 0.01 * 0.1 * (-2) = 0.002; error (0.004 - 1)^2 = 0.992016,
    # lower than 1, so eta becomes 0.01 * 1.05 = 0.0105.
    assert opt.epoch()
    np.testing.assert_allclose(opt.x, [0.002, 0.002], rtol=0, atol=1e-15)
    assert opt.error == pytest.approx(0.992016, abs=1e-12)
    assert opt.learning_rate == pytest.approx(0.0105, abs=1e-15)
    # Epoch 2: g = 2 (0.004 - 1) = -1.992; dX = 0.9 * 0.002 - 0.0105 * 0.1 * (-1.992)
    # = 0.0018 + 0.0020916 = 0.0038916; w = b = 0.0058916;
    # error (0.0117832 - 1)^2 = 0.97657242..., eta 0.0105 * 1.05 = 0.011025.
    assert opt.epoch()
    np.testing.assert_allclose(opt.delta, [0.0038916, 0.0038916], rtol=0, atol=1e-15)
    np.testing.assert_allclose(opt.x, [0.0058916, 0.0058916], rtol=0, atol=1e-15)
    assert opt.error == pytest.approx((0.0117832 - 1.0) ** 2, abs=1e-12)
    assert opt.learning_rate == pytest.approx(0.011025, abs=1e-15)


def test_linear_mse_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    X, T = rng.random((7, 4)), np.eye(3)[rng.integers(0, 3, 7)]
    objective = linear_mse(X, T, n_outputs=3, n_inputs=4)
    params = rng.normal(size=3 * 4 + 3)
    _, grad = objective(params)
    eps = 1e-6
    numeric = np.array([(objective(params + eps * e)[0] - objective(params - eps * e)[0]) / (2 * eps)
                        for e in np.eye(params.size)])
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------------ learning-rate rule

def test_rate_drops_and_step_is_discarded_when_error_grows():
    # E = 2500 x^2 from x = 1: the first steps overshoot (error ratio 16, 6.25, 2.1),
    # are discarded (x stays 1, momentum cleared) and cut eta by 0.7 each time; the
    # fourth step lands at x = -0.715 (ratio 0.51), is kept and raises eta by 1.05.
    curvature = 5000.0
    opt = MomentumAdaptiveDescent(np.array([1.0]), lambda x: (0.5 * curvature * float(x[0] ** 2),
                                                             curvature * x), ConceptConfig())
    for expected_rate in (0.007, 0.0049, 0.00343):
        assert not opt.epoch()
        assert opt.x[0] == 1.0 and opt.error == pytest.approx(2500.0)
        assert opt.delta[0] == 0.0
        assert opt.learning_rate == pytest.approx(expected_rate, rel=1e-12)
    assert opt.epoch()
    assert opt.x[0] == pytest.approx(1.0 - 0.00343 * 0.1 * 5000.0)
    assert opt.learning_rate == pytest.approx(0.00343 * 1.05, rel=1e-12)
    assert (opt.accepted, opt.discarded) == (1, 3)


def test_small_error_increase_is_kept_without_changing_the_rate():
    errors = iter([1.0, 1.03, 1.03 * 1.05, 1.0])

    def scripted(x):
        return next(errors), np.ones_like(x)

    opt = MomentumAdaptiveDescent(np.zeros(1), scripted, ConceptConfig())
    assert opt.epoch()                       # 1.03: within the 1.04 tolerance: kept, eta unchanged
    assert opt.learning_rate == pytest.approx(0.01) and opt.x[0] == pytest.approx(-0.001)
    assert not opt.epoch()                   # x1.05 > 1.04: discarded, eta x0.7
    assert opt.learning_rate == pytest.approx(0.007) and opt.x[0] == pytest.approx(-0.001)
    assert opt.epoch()                       # lower error: kept, eta x1.05
    assert opt.learning_rate == pytest.approx(0.007 * 1.05)


def test_slow_creep_is_caught_against_the_lowest_error():
    # Each epoch worsens the previous one by 3 % (inside the tolerance) but the third
    # is 6.09 % above the best error reached, so it is discarded.
    errors = iter([1.0, 1.03, 1.03 ** 2])

    def scripted(x):
        return next(errors), np.ones_like(x)

    opt = MomentumAdaptiveDescent(np.zeros(1), scripted, ConceptConfig())
    assert opt.epoch() and opt.error == pytest.approx(1.03)
    assert not opt.epoch()
    assert opt.error == pytest.approx(1.03) and opt.learning_rate == pytest.approx(0.007)
    assert opt.best_error == pytest.approx(1.0)


def test_rate_grows_geometrically_while_error_falls():
    # A gentle quadratic: every step improves, so eta = 0.01 * 1.05^k.
    opt = MomentumAdaptiveDescent(np.array([1.0]), lambda x: (float(x[0] ** 2), 2 * x),
                                  ConceptConfig())
    report = opt.run(20)
    np.testing.assert_allclose(report.learning_rate_history, 0.01 * 1.05 ** np.arange(20))
    assert report.discarded_steps == 0 and np.all(np.diff(report.error_history) < 0)


# ---------------------------------------------------------------------- the 2/3 rule

def test_uncertainty_rule_at_and_around_two_thirds():
    boundary = 2.0                            # exactly 2/3 of 3
    just_above = np.nextafter(boundary, 3.0)
    just_below = np.nextafter(boundary, 0.0)
    outputs = np.array([
        [3.0, boundary, 0.0],                 # equal to 2/3: not 'more than' -> certain
        [3.0, just_above, 0.0],               # more than 2/3 -> uncertain
        [just_below, 0.0, 3.0],               # below 2/3 (order does not matter) -> certain
        [1.0, 0.9, 0.95],                     # the second largest is what counts -> uncertain
        [1.0, -5.0, 0.5],                     # far below -> certain
        [-0.1, -0.5, -0.3],                   # nothing positive -> uncertain
    ])
    np.testing.assert_array_equal(uncertain_mask(outputs), [False, True, False, True, False, True])


def test_recall_applies_the_rule_to_network_outputs():
    learner = ConceptLearner(concepts=["room", "corridor"], seed=0)
    learner.grow_inputs(1)
    learner.weights[:] = [[3.0], [0.0]]
    learner.bias[:] = 0.0
    learner.trained_inputs[:] = True          # as if a training step had seen experience 0
    positions = np.zeros((1, 2))
    for second, uncertain in ((2.0, False), (np.nextafter(2.0, 3.0), True), (1.0, False)):
        learner.weights[1, 0] = second
        recall = learner.recall(positions, [0])
        assert bool(recall.uncertain[0]) is uncertain
        assert recall.labels[0] == (None if uncertain else "room")
        assert recall.indices[0] == (-1 if uncertain else 0)


# -------------------------------------------------------------------- activation zones

def test_activation_zone_follows_the_closeness_rule():
    positions = np.array([[0.0, 0.0], [0.25, 0.0], [0.3, 0.4], [0.0, -0.999], [1.0, 0.0],
                          [1.5, 0.0], [5.0, 5.0]])
    zone = activation_zone(positions, [0, 6, 0], radius=1.0).toarray()
    np.testing.assert_allclose(zone[0], [1.0, 0.75, 0.5, 0.001, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(zone[1], [0, 0, 0, 0, 0, 0, 1.0])
    np.testing.assert_array_equal(zone[2], zone[0])
    # a wider zone reaches further, linearly
    wide = activation_zone(positions, [1], radius=2.0).toarray()[0]
    np.testing.assert_allclose(wide[5], 1.0 - 1.25 / 2.0)


def test_activation_zone_is_the_same_for_few_and_many_queries():
    rng = np.random.default_rng(4)
    positions = rng.uniform(0, 6, (400, 2))
    ids = rng.integers(0, 400, 60)
    many = activation_zone(positions, ids).toarray()
    few = np.vstack([activation_zone(positions, [i]).toarray() for i in ids])
    np.testing.assert_allclose(many, few, atol=1e-12)


def test_activation_zone_rejects_bad_input():
    with pytest.raises(InputError) as err:
        activation_zone(np.zeros((3, 2)), [3])
    assert err.value.field == "active_ids" and err.value.value == 3
    with pytest.raises(InputError):
        activation_zone(np.zeros(3), [0])
    with pytest.raises(InputError):
        activation_zone(np.full((2, 2), np.nan), [0])


def test_input_layer_grows_with_the_map():
    learner = ConceptLearner(concepts=["a", "b", "c"], seed=5)
    learner.grow_inputs(10)
    before = learner.weights.copy()
    learner.grow_inputs(25)
    assert learner.weights.shape == (3, 25)
    np.testing.assert_array_equal(learner.weights[:, :10], before)
    assert np.all(np.abs(learner.weights) <= 0.1) and np.all(np.abs(learner.bias) <= 0.1)
    assert np.ptp(learner.weights) > 0.1      # actually random, not constant
    twin = ConceptLearner(concepts=["a", "b", "c"], seed=5)
    twin.grow_inputs(10)
    twin.grow_inputs(25)
    np.testing.assert_array_equal(twin.weights, learner.weights)
    learner.grow_inputs(5)                    # never shrinks
    assert learner.n_inputs == 25


# ------------------------------------------------------------------ learning concepts

def _floor_route(n=900, seed=0, offset=0.0):
    """A 36 x 4 m strip walked out and back: x gives the room (6 m rooms)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, 35.9, n)
    y = 1.0 + offset + 0.1 * np.sin(x) + rng.normal(0.0, 0.03, n)
    return np.c_[x, y], np.array([f"room{int(v // 6)}" for v in x])


def test_separable_concepts_are_learned_to_100_percent():
    # six clusters of experiences 3 m apart: no zone spans two concepts
    rng = np.random.default_rng(8)
    centres = np.array([[3.0 * k, (k % 2) * 3.0] for k in range(6)])
    which = np.repeat(np.arange(6), 80)
    positions = centres[which] + rng.uniform(-0.8, 0.8, (len(which), 2))
    labels = np.array([f"c{k}" for k in which])
    learner = ConceptLearner(seed=1)
    ids = rng.permutation(len(positions))
    learner.add_examples(ids, labels[ids])
    report = learner.train(positions)
    assert report.epochs == 2000 and report.final_error < report.initial_error / 10
    recall = learner.recall(positions, ids)
    assert np.all(np.array(recall.labels, dtype=object) == labels[ids])


def test_adjacent_rooms_are_learned_except_right_at_their_boundaries():
    positions, labels = _floor_route()
    for config in (ConceptConfig(), ConceptConfig(normalise_zone=False)):
        learner = ConceptLearner(config, seed=1)
        ids = np.arange(len(positions))
        learner.add_examples(ids, labels)
        learner.train(positions)
        recall = learner.recall(positions, ids)
        correct = np.array(recall.labels, dtype=object) == labels
        assert correct.mean() >= 0.97
        # the few misses sit within a zone radius of a room boundary and are 'uncertain'
        boundary_distance = np.abs(((positions[:, 0] + 3.0) % 6.0) - 3.0)
        assert np.all(boundary_distance[~correct] < 1.0)
        assert np.all(recall.uncertain[~correct])


def test_recall_ignores_experiences_created_after_training():
    positions, labels = _floor_route(n=300)
    learner = ConceptLearner(seed=3)
    learner.add_examples(np.arange(300), labels)
    learner.train(positions, epochs=500)
    # new experiences: one 0.5 m from the trained path, one 5 m away from everything
    grown = np.vstack([positions, positions[100] + [0.0, 0.5], [[18.0, 30.0]]])
    learner.grow_inputs(len(grown))          # their columns hold random initial weights
    assert not learner.trained_inputs[300:].any()
    recall = learner.recall(grown, [300, 301])
    assert recall.labels[0] == labels[100]
    assert recall.uncertain[1] and recall.labels[1] is None
    with_noise = ConceptLearner(ConceptConfig(ignore_untrained_inputs=False), seed=3)
    with_noise.load_state_dict({**learner.state_dict(), "config": ConceptConfig(
        ignore_untrained_inputs=False).__dict__})
    # with the rule off the lone new experience answers with its random initial weights
    np.testing.assert_allclose(with_noise.outputs(grown, [301])[0],
                               learner.weights[:, 301] + learner.bias)


def test_revisits_are_recognised_through_nearby_experiences():
    positions, labels = _floor_route(n=600, seed=2)
    revisit, revisit_labels = _floor_route(n=500, seed=3, offset=0.3)
    all_positions = np.vstack([positions, revisit])  # revisit made new experiences
    learner = ConceptLearner(seed=2)
    learner.add_examples(np.arange(600), labels)
    learner.train(all_positions, epochs=1500)
    recall = learner.recall(all_positions, np.arange(600, 1100))
    correct = np.array(recall.labels, dtype=object) == revisit_labels
    wrong = ~correct & ~recall.uncertain
    assert correct.mean() >= 0.9 and wrong.mean() <= 0.05


def test_incremental_teaching_keeps_section_one():
    positions, labels = _floor_route(n=900, seed=4)
    first, second = np.arange(450), np.arange(450, 900)
    learner = ConceptLearner(seed=4)
    learner.add_examples(first, labels[first])
    learner.train(positions[:450], epochs=1000)     # the map only held section 1 then
    assert set(learner.concepts) == {"room0", "room1", "room2"}
    learner.add_examples(second, labels[second])
    learner.train(positions, epochs=1000)
    assert learner.concepts == ("room0", "room1", "room2", "room3", "room4", "room5")
    recall = learner.recall(positions, np.arange(900))
    correct = np.array(recall.labels, dtype=object) == labels
    assert correct[first].mean() >= 0.97 and correct[second].mean() >= 0.97


def test_training_is_deterministic_for_a_seed():
    positions, labels = _floor_route(n=300)
    runs = []
    for _ in range(2):
        learner = ConceptLearner(seed=9)
        learner.add_examples(np.arange(300), labels)
        learner.train(positions, epochs=200)
        runs.append(learner.weights)
    np.testing.assert_array_equal(runs[0], runs[1])


# ------------------------------------------------------------------------- persistence

def test_state_round_trip_restores_outputs_and_generator(tmp_path):
    positions, labels = _floor_route(n=300)
    learner = ConceptLearner(seed=7)
    learner.add_examples(np.arange(150), labels[:150])
    learner.train(positions[:150], epochs=300)
    path = tmp_path / "concepts.npz"
    learner.save(path)
    restored = ConceptLearner.load(path)
    np.testing.assert_array_equal(restored.outputs(positions, np.arange(300)),
                                  learner.outputs(positions, np.arange(300)))
    assert restored.concepts == learner.concepts and restored.n_examples == 150
    for agent in (learner, restored):         # continuing gives the same result
        agent.add_examples(np.arange(150, 300), labels[150:])
        agent.train(positions, epochs=100)
    np.testing.assert_array_equal(restored.weights, learner.weights)
    again = ConceptLearner(seed=0)
    again.load_state_dict(learner.state_dict())
    np.testing.assert_array_equal(again.bias, learner.bias)
    assert not list(tmp_path.glob(".tmp-*"))


def test_corrupt_state_names_the_problem(tmp_path):
    learner = ConceptLearner(concepts=["a", "b"], seed=0)
    learner.grow_inputs(3)
    state = learner.state_dict()
    state["bias"] = np.zeros(5)
    with pytest.raises(StateFileError) as err:
        ConceptLearner().load_state_dict(state, file="map.npz")
    assert err.value.field == "bias" and err.value.file == "map.npz"
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not a zip")
    with pytest.raises(StateFileError):
        ConceptLearner.load(broken)


def test_bad_config_and_labels_raise_project_errors():
    with pytest.raises(ConfigError) as err:
        ConceptConfig(momentum=1.0)
    assert err.value.field == "momentum"
    with pytest.raises(ConfigError):
        ConceptConfig.from_dict({"learning_rte": 0.1}, file="preset.json")
    with pytest.raises(InputError):
        ConceptLearner().add_examples([0, 1], ["a"])


# ---------------------------------------------------------------------------- baseline

def test_nearest_labelled_baseline():
    positions = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [0.4, 0.0], [9.0, 0.0]])
    baseline = NearestLabelBaseline()
    baseline.add_examples([0, 1, 1, 1, 2], ["a", "a", "b", "b", "c"])
    assert baseline.predict(positions, [0, 1, 2, 3, 4]) == ("a", "b", "c", "a", "c")
    assert NearestLabelBaseline().predict(positions, [0]) == (None,)
