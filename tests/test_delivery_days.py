"""Days of delivery: the scenario's own quick variant (two short days, the robot's map saved at
night and loaded by a fresh process in the morning) passes its thresholds on every seed it
runs, and a day whose process is killed part-way resumes from the last saved delivery.

Real MuJoCo, real RatSLAM, real processes: each day runs in its own Python process.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from benchmarks.diagnostics.delivery_trace import load_run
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
        # day 2 starts from day 1's map as it was saved (after the evening docking's merge: the same
        # experiences, then more) and its deliveries are numbered on from day 1's
        last = first["deliveries"][-1]
        assert second["deliveries"][0]["experiences"] >= last.get("experiences_kept", last["experiences"])
        assert second["deliveries"][0]["index"] == first["deliveries"][-1]["index"] + 1
        assert first["deliveries"][-1]["goal"] == "charger" and second["deliveries"][-1]["goal"] == "charger"


def test_a_day_killed_part_way_resumes_from_the_last_saved_delivery(tmp_path):
    params = {"places": QUICK_PLACES, "charger": "charger", "quick_day_deliveries": 2, "kill_after": [1, 1],
              "trace": True}
    metrics = run_days(3, True, tmp_path / "out", tmp_path / "work", "office_small", params)
    assert metrics["resumed_days"] == 1
    assert metrics["days"] == 2 and metrics["deliveries"] == 4  # nothing lost: it was killed right after a save
    log = (tmp_path / "out" / "day-01.log").read_text()
    assert "exit code -9" in log and "process 2: exit code 0" in log
    days = json.loads((tmp_path / "out" / "days.json").read_text())["days"]
    assert [d["index"] for d in days[1]["deliveries"]] == [2, 3]
    # the day's trace covers both its deliveries (the resumed process went on with it), one row a
    # step, and `ratsim trace` explains a delivery of it
    trace, record = load_run(tmp_path / "out" / "day-01")
    steps = {d["index"]: d["steps"] for d in days[1]["deliveries"]}
    assert {i: int(np.sum(trace["delivery"] == i)) for i in steps} == steps and len(trace["delivery"]) == sum(steps.values())
    assert [d["index"] for d in record["deliveries"]] == [2, 3]
    # the truth of the map (scoring only) went with it: where every experience of the last saved
    # state was made, over the night, the kill and the prunes; every delivery's map checked against it
    truth = sorted((tmp_path / "work" / "days").glob("truth-*.npz"))
    assert [t.name for t in truth] == ["truth-000004.npz"]     # the last state's only
    with np.load(truth[0]) as saved:
        made = saved["made"]
    from ratslam.state_io import read_header

    slam = tmp_path / "work" / "days" / "state" / "state-000004" / "slam.npz"
    assert len(made) == read_header(slam)["counters"]["experiences"] and np.isfinite(made).all()
    for d in days[0]["deliveries"] + days[1]["deliveries"]:
        assert isinstance(d["false_links"], int) and d["false_links"] >= 0
    assert isinstance(days[1]["false_links_at_night"], list) and metrics["false_links"] == days[1]["deliveries"][-1]["false_links"]
    shown = subprocess.run([sys.executable, "-m", "benchmarks", "trace", str(tmp_path / "out" / "day-01"), "--delivery",
                            "3", "--plot", str(tmp_path / "d3.png")], capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0 and "delivery 3" in shown.stdout, shown.stdout + shown.stderr
    assert (tmp_path / "d3.png").stat().st_size > 10_000  # drawn over the day's floor, which day.json names
    # a later invocation over the same work folder resumes the run: every day is read back, and
    # its speed comes from the days' own process times, not from the seconds the reading took
    again = run_days(3, True, tmp_path / "out2", tmp_path / "work", "office_small", params)
    assert again["deliveries"] == 4 and again["success_rate"] == metrics["success_rate"]
    assert metrics["x_real_time"] <= again["x_real_time"] <= 1.5 * metrics["x_real_time"]


def test_a_killed_run_started_again_resumes_its_days(tmp_path):
    """The harness itself killed part-way through day 1 (power cut of the machine that runs the
    benchmark, not only the robot's): started again on the same folder, the run resumes from the
    last saved delivery instead of touring again, and its resume folder goes once it is done."""
    import os
    import signal
    import time

    from pathlib import Path

    scenario = json.loads(Path(registry.load("office-delivery-days").file).read_text())
    scenario["quick"]["params"]["quick_day_deliveries"] = 2
    spec = tmp_path / "days.json"
    spec.write_text(json.dumps(scenario))
    out = tmp_path / "run"
    command = [sys.executable, "-m", "benchmarks", "run", str(spec), "--quick", "--seed", "2", "--out", str(out),
               "--no-progress"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 900
    saved = None
    while proc.poll() is None and time.monotonic() < deadline:
        days = list((out / ".work").glob("resume-*/days/day-01/day.json"))
        if days:
            saved = json.loads(days[0].read_text())
            break
        time.sleep(0.2)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)    # the harness and the day's process with it
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    assert saved is not None, "day 1 never saved a delivery before the run ended"
    again = subprocess.run(command, capture_output=True, text=True, timeout=900)
    # 1 would only say a threshold failed: a 4-delivery run's step-time ratio on a busy machine is
    # not this test's concern; that the run finished and what it resumed are
    assert again.returncode in (0, 1) and (out / "results.json").is_file(), again.stdout[-2000:] + again.stderr[-2000:]
    days = json.loads((episode_dir(out, 2) / "days.json").read_text())["days"]
    assert days[0]["tour"] is not None and days[1]["resumes"] >= 1      # day 0 kept, day 1 resumed: no second tour
    assert [len(d["deliveries"]) for d in days] == [2, 2]
    assert not list((out / ".work").glob("resume-*"))                    # nothing left to resume


def _day_processes(session: int) -> list[int]:
    """Pids of the day processes in the harness's session ``session`` (from /proc)."""
    from pathlib import Path

    pids = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            args = (proc / "cmdline").read_bytes().split(b"\0")
            sid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[3])
        except (OSError, ValueError, IndexError):
            continue
        if sid == session and b"benchmarks.kinds.delivery_days" in args and b"day" in args:
            pids.append(int(proc.name))
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_stopped_harness_takes_its_day_process_with_it(tmp_path):
    """SIGTERM to the harness alone (what a scheduler or ``kill`` sends; not to the process
    group) while a day runs in its own process: the day process ends with it. Left running, it
    went on writing the resume folder and raced the run started again there."""
    import os
    import signal
    import time

    out = tmp_path / "run"
    command = [sys.executable, "-m", "benchmarks", "run", "office-delivery-days", "--quick", "--seed", "0",
               "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline and not _day_processes(proc.pid):
            time.sleep(0.2)
        assert _day_processes(proc.pid), "no day process started"
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=120)
        deadline = time.monotonic() + 5  # killed, not left to finish its day (tens of seconds)
        while _day_processes(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _day_processes(proc.pid)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        for pid in _day_processes(proc.pid):
            os.kill(pid, signal.SIGKILL)
