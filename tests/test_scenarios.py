"""Scenario files: strict validation, quick variants, thresholds, the registry of names and kinds."""

import copy
import json

import pytest

from benchmarks.harness import registry
from benchmarks.harness.errors import ScenarioError
from benchmarks.harness.runner import build_results
from benchmarks.harness.report import render_markdown, threshold_lines
from benchmarks.harness.scenario import MIN_QUICK_SEEDS, load_scenario, merge, parse_scenario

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
    "quick": {"duration_s": 2, "seeds": [2, 3], "sensors": {"laser": {"beams": 91}}},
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
        assert scenario.kind in registry.kinds()
        for threshold in scenario.thresholds:
            assert threshold.metric in scenario.metric_names
        if scenario.has_quick:
            quick = registry.load(name, quick=True)
            assert quick.is_quick and quick.digest() != scenario.digest()
            assert len(quick.seeds) >= MIN_QUICK_SEEDS, name
            # the quick variant may relax or add a bound, never drop one of the full variant's
            assert {t.key for t in scenario.thresholds} <= {t.key for t in quick.thresholds}, name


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
    assert base.seeds == (0, 1) and quick.seeds == (2, 3)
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


# -- quick thresholds merge by bound; quick variants run two seeds --------------------

def _quick(tmp_path, thresholds, base_thresholds=None, **quick):
    data = copy.deepcopy(BASE)
    if base_thresholds is not None:
        data["thresholds"] = base_thresholds
    data["quick"] = {"seeds": [0, 1], **quick, "thresholds": thresholds}
    return load_scenario(write(tmp_path, data)).variant(True)


def test_quick_threshold_relaxes_the_same_bound_and_keeps_the_others(tmp_path):
    quick = _quick(tmp_path, [
        {"metric": "drift_pct", "op": "<", "value": 20},  # same metric and side: replaces drift_pct <= 10
        {"metric": "distance_m", "op": ">=", "value": 1},  # a new bound: added
    ])
    assert [t.label for t in quick.thresholds] == [
        "drift_pct < 20", "odom_ate_rmse_m <= 0.1 x distance_m", "distance_m >= 1",
    ]


def test_the_delivery_case_a_relaxed_success_rate_keeps_spl(tmp_path):
    base = [{"metric": "drift_pct", "op": ">=", "value": 0.99}, {"metric": "distance_m", "op": ">=", "value": 0.7}]
    quick = _quick(tmp_path, [{"metric": "drift_pct", "op": ">=", "value": 0.9}], base_thresholds=base)
    assert [t.label for t in quick.thresholds] == ["drift_pct >= 0.9", "distance_m >= 0.7"]


def test_other_side_over_or_ref_is_another_bound_and_is_added(tmp_path):
    quick = _quick(tmp_path, [
        {"metric": "drift_pct", "op": ">=", "value": 0},  # lower bound: the upper one stays
        {"metric": "drift_pct", "op": "<=", "value": 5, "over": "mean"},  # over the mean: the per-seed one stays
        {"metric": "odom_ate_rmse_m", "op": "<=", "value": 2.0},  # absolute: the relative one stays
    ])
    labels = [t.label for t in quick.thresholds]
    assert labels == [
        "drift_pct <= 10", "odom_ate_rmse_m <= 0.1 x distance_m",
        "drift_pct >= 0", "mean drift_pct <= 5", "odom_ate_rmse_m <= 2",
    ]
    relaxed = _quick(tmp_path, [{"metric": "odom_ate_rmse_m", "op": "<=", "ref": "distance_m", "factor": 0.2}])
    assert [t.label for t in relaxed.thresholds] == ["drift_pct <= 10", "odom_ate_rmse_m <= 0.2 x distance_m"]


def test_quick_thresholds_can_bound_a_metric_the_quick_variant_adds(tmp_path):
    quick = _quick(tmp_path, [{"metric": "collisions", "op": "==", "value": 0}], metrics={"collisions": "lower"})
    assert quick.thresholds[-1].label == "collisions == 0" and "collisions" in quick.metric_names


@pytest.mark.parametrize("thresholds,field,message", [
    ([{"metric": "drift_pct", "op": "<=", "value": 5}, {"metric": "drift_pct", "op": "<", "value": 6}],
     "quick.thresholds[1]", "bounds the same as thresholds[0]"),
    ([{"metric": "drift_pct", "op": "<=", "value": 5}, {"metric": "speed", "op": "<", "value": 6}],
     "quick.thresholds[1].metric", "not one of the scenario's metrics"),
    ({"metric": "drift_pct"}, "quick.thresholds", "must be a list"),
])
def test_a_bad_quick_threshold_names_its_own_index(tmp_path, thresholds, field, message):
    with pytest.raises(ScenarioError) as info:
        _quick(tmp_path, thresholds)
    assert info.value.field == field and message in str(info.value)
    assert info.value.file.endswith("demo.json")


def test_two_thresholds_on_the_same_bound_in_the_base_are_an_error(tmp_path):
    data = copy.deepcopy(BASE)
    data["thresholds"].append({"metric": "drift_pct", "op": "<", "value": 12})
    file = write(tmp_path, data)
    with pytest.raises(ScenarioError, match=r"bounds the same as thresholds\[0\] \(drift_pct <= 10\)") as info:
        load_scenario(file)
    assert info.value.field == "thresholds[2]" and info.value.file == str(file)


@pytest.mark.parametrize("quick,base_seeds,inherited", [({"seeds": [0]}, [0, 1], False), ({}, [4], True)])
def test_a_quick_variant_with_one_seed_is_an_error_naming_file_and_field(tmp_path, quick, base_seeds, inherited):
    data = {**copy.deepcopy(BASE), "seeds": base_seeds, "quick": {"duration_s": 2, **quick}}
    file = write(tmp_path, data)
    with pytest.raises(ScenarioError, match="at least 2 seeds") as info:
        registry.load(str(file))
    err = info.value
    assert err.file == str(file) and err.field == "quick.seeds" and err.value == (quick.get("seeds") or base_seeds)
    assert ("inherited from the base" in str(err)) == inherited


# -- thresholds hold on every seed; reports show each seed's verdict ----------------

def _results(tmp_path, per_seed):
    data = copy.deepcopy(BASE)
    data["thresholds"].append({"metric": "distance_m", "op": ">", "value": 3, "over": "mean"})
    scenario = load_scenario(write(tmp_path, data))
    records = [{"seed": seed, "metrics": metrics, "wall_s": 1.0, "files": []} for seed, metrics in per_seed.items()]
    return scenario, build_results(scenario, records)


def test_a_threshold_fails_when_one_seed_fails_and_the_report_names_that_seed(tmp_path):
    ok = {"drift_pct": 2.0, "odom_ate_rmse_m": 0.1, "distance_m": 5.0, "sim_ms_per_frame": 3.0}
    bad = {**ok, "drift_pct": 14.0}  # the mean over the three seeds (6.0) would pass
    scenario, results = _results(tmp_path, {0: ok, 1: bad, 2: ok})
    assert scenario.thresholds[0].over == "every"  # the default
    verdicts = {t["label"]: t for t in results["aggregate"]["thresholds"]}
    assert not verdicts["drift_pct <= 10"]["passed"] and verdicts["drift_pct <= 10"]["failed_seeds"] == [1]

    lines = threshold_lines(results)
    assert lines[0] == "FAIL drift_pct <= 10: seed 0 PASS 2, seed 1 FAIL 14, seed 2 PASS 2"
    assert lines[1] == ("PASS odom_ate_rmse_m <= 0.1 x distance_m: "
                        "seed 0 PASS 0.1 vs 0.5, seed 1 PASS 0.1 vs 0.5, seed 2 PASS 0.1 vs 0.5")
    assert lines[2] == "PASS mean distance_m > 3 (mean of seeds 0, 1, 2): 5 vs 3"

    report = render_markdown(results, scenario, [])
    assert "| `drift_pct <= 10` | every seed | **FAIL** | 14 vs 10 (seed 1) | 1 |" in report
    assert "| `mean distance_m > 3` | mean of seeds | PASS |" in report
    per_seed = report.split("## Thresholds per seed")[1]
    assert "| threshold | seed 0 | seed 1 | seed 2 | mean of seeds |" in per_seed
    assert "| `drift_pct <= 10` | PASS 2 | **FAIL** 14 | PASS 2 | - |" in per_seed
    assert "| `mean distance_m > 3` | - | - | - | PASS 5 |" in per_seed
