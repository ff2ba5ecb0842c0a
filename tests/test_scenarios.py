"""Scenario files: strict validation, quick variants, thresholds, the registry of names and kinds."""

import copy
import json

import pytest

from benchmarks import registry
from benchmarks.errors import ScenarioError
from benchmarks.scenario import load_scenario, merge, parse_scenario

BASE = {
    "description": "a drive",
    "kind": "sim_drive",
    "tags": ["smoke"],
    "world": "office_small",
    "route": "tour",
    "duration_s": 10,
    "sensors": {"forward": None, "laser": {"beams": 181}},
    "seeds": [0, 1],
    "metrics": {
        "drift_pct": "lower",
        "odom_ate_rmse_m": {"better": "lower", "unit": "m"},
        "distance_m": {"better": "none", "unit": "m"},
        "sim_ms_per_frame": {"better": "lower", "timing": True},
    },
    "thresholds": [
        {"metric": "drift_pct", "op": "<=", "value": 10},
        {"metric": "odom_ate_rmse_m", "op": "<=", "ref": "distance_m", "factor": 0.1},
    ],
    "quick": {"duration_s": 2, "seeds": [0], "sensors": {"laser": {"beams": 91}}},
}


def write(tmp_path, data, name="demo"):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def test_every_builtin_scenario_and_its_quick_variant_validates():
    names = registry.scenario_names()
    assert {"office-loop", "office-loop-random", "sim-drive-smoke"} <= set(names)
    for name in names:
        scenario = registry.load(name)
        assert scenario.name == name and scenario.description and "\n" not in scenario.description
        assert scenario.kind in registry.KINDS
        for threshold in scenario.thresholds:
            assert threshold.metric in scenario.metric_names
        if scenario.has_quick:
            quick = registry.load(name, quick=True)
            assert quick.is_quick and quick.digest() != scenario.digest()


def test_office_loop_has_the_ratslam_thresholds():
    scenario = registry.load("office-loop")
    labels = {t.label for t in scenario.thresholds}
    assert "ate_rmse_m <= 0.3 x odom_ate_rmse_m" in labels
    assert "false_loop_closures == 0" in labels
    assert "loop_closures >= revisits" in labels
    for metric in ("ate_rmse_m", "odom_ate_rmse_m", "loop_closures", "false_loop_closures", "experiences", "templates", "ms_per_frame"):
        assert metric in scenario.metric_names
    assert scenario.metric("ms_per_frame").timing
    assert registry.load("office-loop-random").generated_world


def test_unknown_scenario_lists_the_available_ones():
    with pytest.raises(ScenarioError) as info:
        registry.load("office-lop")
    message = str(info.value)
    assert "office-lop" in message and "unknown scenario" in message
    for name in registry.scenario_names():
        assert name in message


def test_missing_scenario_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match="scenario file not found") as info:
        registry.load(str(tmp_path / "nothere.json"))
    assert "nothere.json" in str(info.value)


def test_quick_variant_merges_nested_objects_and_replaces_the_rest(tmp_path):
    base = load_scenario(write(tmp_path, BASE))
    quick = base.variant(True)
    assert base.duration_s == 10 and quick.duration_s == 2
    assert base.seeds == (0, 1) and quick.seeds == (0,)
    assert quick.sensors == {"forward": None, "laser": {"beams": 91}}
    assert base.sensors["laser"] == {"beams": 181}  # the base is untouched
    assert quick.thresholds == base.thresholds and quick.metrics == base.metrics
    assert merge({"a": {"b": 1, "c": [1, 2]}}, {"a": {"c": [3]}}) == {"a": {"b": 1, "c": [3]}}


def test_digest_ignores_seeds_but_not_what_determines_an_episode(tmp_path):
    a = load_scenario(write(tmp_path, BASE))
    other_seeds = load_scenario(write(tmp_path, {**BASE, "seeds": [5, 6, 7]}))
    longer = load_scenario(write(tmp_path, {**BASE, "duration_s": 11}))
    rejudged = load_scenario(write(tmp_path, {**BASE, "thresholds": [], "description": "other words"}))
    assert a.digest() == other_seeds.digest() == rejudged.digest()
    assert a.digest() != longer.digest()


def test_thresholds_absolute_relative_and_over_the_mean(tmp_path):
    data = copy.deepcopy(BASE)
    data["thresholds"].append({"metric": "distance_m", "op": ">", "value": 3, "over": "mean"})
    scenario = load_scenario(write(tmp_path, data))
    absolute, relative, mean = scenario.thresholds
    assert absolute.label == "drift_pct <= 10"
    assert relative.label == "odom_ate_rmse_m <= 0.1 x distance_m"
    assert mean.label == "mean distance_m > 3"
    assert relative.holds({"odom_ate_rmse_m": 0.5, "distance_m": 6.0})
    assert not relative.holds({"odom_ate_rmse_m": 0.7, "distance_m": 6.0})
    assert relative.bound({"distance_m": 6.0}) == pytest.approx(0.6)
    assert absolute.holds({"drift_pct": 10}) and not absolute.holds({"drift_pct": 10.01})


def _mutate(path, value):
    data = copy.deepcopy(BASE)
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


BAD = [
    (("kind",), KeyError, "kind", "missing required field"),
    (("colour",), "red", "colour", "unknown field"),
    (("tags",), ["fast"], "tags[0]", "unknown tag"),
    (("seeds",), [0, -1], "seeds[1]", "non-negative"),
    (("seeds",), [1, 1], "seeds", "distinct"),
    (("duration_s",), -5, "duration_s", "must be positive"),
    (("duration_s",), "long", "duration_s", "finite number"),
    (("description",), "two\nlines", "description", "one line"),
    (("world",), {"generated": False}, "world.generated", "must be true"),
    (("world",), 7, "world", "built-in floor name"),
    (("world",), "office_huge", "world", "unknown built-in floor; available: office_large, office_small"),
    (("world",), "floors/nothere.json", "world", "floor-plan file not found"),
    (("odometry_noise",), "loud", "odometry_noise", '"default" or "none"'),
    (("metrics", "drift_pct"), "smaller", "metrics.drift_pct.better", "choose from"),
    (("thresholds", 0, "metric"), "speed", "thresholds[0].metric", "not one of the scenario's metrics"),
    (("thresholds", 0, "op"), "=<", "thresholds[0].op", "choose from"),
    (("thresholds", 1, "ref"), "nope", "thresholds[1].ref", "not one of the scenario's metrics"),
    (("thresholds", 0, "factor"), 2, "thresholds[0].factor", "factor goes with ref"),
    (("thresholds", 0, "over"), "median", "thresholds[0].over", "choose from"),
    (("quick", "kind"), "slam_mapping", "quick.kind", "cannot change"),
    (("quick", "duration_s"), 0, "quick.duration_s", "must be positive"),
    (("params",), {"speed": 3}, "params.speed", "unknown param of kind 'sim_drive'"),
    (("params",), {"follower": "fast"}, "params.follower", "must be of type dict"),
    (("kind",), "teleport", "kind", "unknown episode kind"),
    (("quick", "world"), None, "quick.world", "kind 'sim_drive' needs this field"),
]


@pytest.mark.parametrize("path,value,field,message", BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_bad_scenario_is_an_error_naming_file_field_and_value(tmp_path, path, value, field, message):
    file = write(tmp_path, _mutate(path, value))
    with pytest.raises(ScenarioError) as info:
        registry.load(str(file))
    err = info.value
    assert err.file == str(file), str(err)
    assert err.field == field, str(err)
    assert message in str(err)
    if value is not KeyError and value is not None:
        assert err.has_value


def test_a_scenario_that_is_not_json_names_the_line(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"kind": "sim_drive",\n  "tags": [smoke]}')
    with pytest.raises(ScenarioError, match="line 2") as info:
        load_scenario(path)
    assert info.value.file == str(path)


def test_name_field_must_match_the_file(tmp_path):
    with pytest.raises(ScenarioError, match="must match the file name"):
        parse_scenario({**BASE, "name": "other"}, name="demo", file="demo.json")


def test_suites_group_scenarios_by_tag():
    assert "sim-drive-smoke" in registry.suite("smoke")
    assert "office-loop" in registry.suite("paper")
    assert "office-loop" not in registry.suite("smoke")
    with pytest.raises(ScenarioError, match="unknown tag"):
        registry.suite("nightly")


def test_no_quick_variant_is_an_error(tmp_path):
    data = {k: v for k, v in BASE.items() if k != "quick"}
    scenario = load_scenario(write(tmp_path, data))
    with pytest.raises(ScenarioError, match="no quick variant") as info:
        scenario.variant(True)
    assert info.value.field == "quick"
