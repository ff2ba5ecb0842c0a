"""Days of delivery: the scenario's own quick variant (two short days, the robot's map saved at
night and loaded by a fresh process in the morning) passes its thresholds on every seed it
runs, and a day whose process is killed part-way resumes from the last saved delivery.

Real MuJoCo, real RatSLAM, real processes: each day runs in its own Python process.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from benchmarks.harness import registry
from benchmarks.harness.fileio import episode_dir
from benchmarks.kinds.delivery_days import run_days

QUICK_PLACES = ["room_1_centre", "room_2_centre", "room_3_centre", "room_4_centre"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("days") / "run"
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "run", "office-delivery-days", "--quick",
                           "--executor", "process", "--workers", "2", "--out", str(out)],
                          capture_output=True, text=True, timeout=1800)
    return out, proc


def test_quick_variant_passes_on_every_seed(quick_run):
    out, proc = quick_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    scenario = registry.load("office-delivery-days", quick=True)
    assert sorted(e["seed"] for e in results["episodes"]) == sorted(scenario.seeds)
    assert all(t["passed"] for t in results["aggregate"]["thresholds"])


def test_the_map_is_carried_over_the_night(quick_run):
    out, proc = quick_run
    assert proc.returncode == 0
    for seed in registry.load("office-delivery-days", quick=True).seeds:
        days = json.loads((episode_dir(out, seed) / "days.json").read_text())["days"]
        assert len(days) == 2
        first, second = days
        assert first["tour"] is not None and first["tour"]["missing"] == []
        assert second["tour"] is None  # the morning loads the map: no second tour
        # day 2 starts from day 1's map (the same experiences, then more) and its deliveries
        # are numbered on from day 1's
        assert second["deliveries"][0]["experiences"] >= first["deliveries"][-1]["experiences"]
        assert second["deliveries"][0]["index"] == first["deliveries"][-1]["index"] + 1
        assert first["deliveries"][-1]["goal"] == "charger" and second["deliveries"][-1]["goal"] == "charger"


def test_a_day_killed_part_way_resumes_from_the_last_saved_delivery(tmp_path):
    params = {"places": QUICK_PLACES, "charger": "charger", "quick_day_deliveries": 2, "kill_after": [1, 1]}
    metrics = run_days(3, True, tmp_path / "out", tmp_path / "work", "office_small", params)
    assert metrics["resumed_days"] == 1
    assert metrics["days"] == 2 and metrics["deliveries"] == 4  # nothing lost: it was killed right after a save
    log = (tmp_path / "out" / "day-01.log").read_text()
    assert "exit code -9" in log and "process 2: exit code 0" in log
    days = json.loads((tmp_path / "out" / "days.json").read_text())["days"]
    assert [d["index"] for d in days[1]["deliveries"]] == [2, 3]
    # a later invocation over the same work folder resumes the run: every day is read back, and
    # its speed comes from the days' own process times, not from the seconds the reading took
    again = run_days(3, True, tmp_path / "out2", tmp_path / "work", "office_small", params)
    assert again["deliveries"] == 4 and again["success_rate"] == metrics["success_rate"]
    assert metrics["x_real_time"] <= again["x_real_time"] <= 1.5 * metrics["x_real_time"]
