"""CI's check of the object search (Table I): ``ratsim run office-object-search --quick``.

The robot follows the guide's tour of office_large's kitchen, builds its navigation graph from
its odometry estimate and laser, and searches four nodes spread over it; objects and
distractors are left by the seed at any yaw. Judged from ground truth afterwards.

What holds on every seed is asserted; the detection-rate and time-to-detection thresholds do
not hold yet (the cup's RFCH hypotheses at 2-5 m, docs/object-search.md) and are a strict
xfail, so the day they pass this test says so.
"""

import json

import pytest

from benchmarks.cli import main
from benchmarks.harness import registry


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("object-search") / "results"
    code = main(["run", "office-object-search", "--quick", "--out", str(out), "--no-progress"])
    return code, out, json.loads((out / "results.json").read_text())


def test_the_quick_search_runs_every_seed_and_holds_its_sure_thresholds(quick_run):
    code, out, results = quick_run
    seeds = registry.load("office-object-search", quick=True).seeds
    assert len(seeds) >= 2 and sorted(e["seed"] for e in results["episodes"]) == sorted(seeds)
    labels = {t["label"]: t for t in results["aggregate"]["thresholds"]}
    assert labels["false_recognitions == 0"]["passed"]
    assert labels["position_error_m <= 0.3"]["passed"]
    for episode in results["episodes"]:
        m = episode["metrics"]
        assert m["objects_taught"] == 4 and m["nodes_searched_mean"] == 4
        assert m["false_recognitions"] == 0
        assert m["detected_rice"] + m["detected_book"] >= 2 * m["configurations"]  # the large objects
        assert m["triangulated"] >= 2 and m["position_error_m_max"] <= 0.3
        assert 2.0 <= m["total_search_time_min"] <= 12.0  # simulated minutes, the paper's range
    for seed in seeds[:1]:
        assert (out / "plots" / f"search_map_seed-{seed:04d}.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.xfail(strict=True, reason="Table I's detection and time thresholds are not met yet (see docs/object-search.md)")
def test_the_quick_search_meets_table_one(quick_run):
    code, _, results = quick_run
    assert code == 0 and results["aggregate"]["passed"]
