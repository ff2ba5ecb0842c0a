"""Days of delivery: the robot is switched off every night and wakes with yesterday's map.

Episode kind ``delivery_days`` (scenario ``office-delivery-days``). Each day is a working day
of random deliveries with docking, doors that close and reopen, walkers and a lighting cycle,
run in a **fresh process** (``python -m benchmarks.kinds.delivery_days day SPEC``), as a robot
that is switched off at night: day 0 starts with the guided tour; every later day builds a
new navigator and loads what the robot saved (:mod:`tasks.agents.navigator_state`). Between
days the furniture moves (a new simulator seed jitters every movable piece) and the day's
doors and walkers are drawn anew. A day ends with a docking at the charger once its
``day_hours`` of world time are over (the quick variant: after ``quick_day_deliveries``).

After every delivery the robot's state is saved (a complete folder, then a pointer to it),
and the day's records are written naming that state. A day process killed at any moment
(SIGKILL included) is run again by the episode and resumes from the last delivery both
name: the delivery in progress is lost and driven again; the world of a resumed day restarts
its clock (doors, walkers and light from the day's start), with the robot where it stood.
Where the robot stands is the harness's ground truth, kept beside the records and handed to
the env to place the robot, never to the navigator (which believes what it saved).

Metrics: success over all deliveries and the worst day's, dockings, the map's size at the
end, the step time (ms) over the run's first and last tenth of deliveries and their ratio,
the run's speed against real time (simulated seconds per wall second), and how many day
processes had to be resumed. Plots: map size, step time and memory (RSS) against
simulated hours; the final map over the floor plan.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from benchmarks.harness.fileio import save_figure_atomic, write_bytes_atomic, write_json_atomic
from benchmarks.harness.memory import rss_mb
from benchmarks.kinds.delivery import (DELIVERY_PARAMS, TruthStamps, checked_links, delivery_record,
                                       delivery_sequence, door_schedules, env_options, link_grid, navigator_config,
                                       scored_tour, worst_place_error)

DAYS_PARAMS: dict[str, Any] = {
    **{k: v for k, v in DELIVERY_PARAMS.items() if k not in ("n_deliveries", "quick_deliveries")},
    "tour_order": "nearest",        # the kind's default; office-delivery-days drives the door tour (its quick days
                                    # failed on office_small until the guide backed off stalls: docs/lifelong.md)
    "days": 8,                      # working days (the paper's robot: 8 days, 32 active hours, 1,089 deliveries)
    "day_hours": 4.0,               # world hours of deliveries a day (then it docks for the night)
    "quick_days": 2,
    "quick_day_deliveries": 4,      # the quick variant's deliveries a day (the last one docks)
    "furniture_jitter_m": 0.25,     # how far the movable furniture moves overnight
    "day_timeout_s": 0.0,           # wall seconds a day process may run before it is killed and resumed (0: no limit)
    "prune_radius_m": 0.0,          # > 0: each time the robot is switched on (a morning, a resume) the map is merged to
                                    # one experience per this radius (RatSLAMNavigator.maintain; the tour's map stands); 0: off
    "prune_at_docking": False,      # with prune_radius_m: the map is merged after every docking of the day too (the robot
                                    # charging), not only in the morning
    "kill_after": [],               # [day, deliveries]: that day's process SIGKILLs itself once, right after saving
                                    # that many deliveries (a test of the resume; off by default)
    "trace": False,                 # each day also writes day-NN/trace.npz (every step's truth beside the navigator's
                                    # state, for `ratsim trace DAY_DIR --delivery N`; a resumed day's covers its rest)
}

DAY_FILE = "day.json"
TRACE_FILE = "trace.npz"
STATE_DIR = "state"
TRUTH_PREFIX = "truth-"     # run_dir/truth-<label>.npz: where each experience of state <label> was truly made
FALSE_LINKS_LISTED = 20     # a day's record lists this many of the map's false links at night (the longest through walls)


def save_truth(run_dir: Path, label: int, stamps: TruthStamps) -> None:
    """The harness's ground truth beside the robot's state ``label`` (scoring only: the navigator
    never reads it): where each experience was made. Older labels' files go once the day's
    records name this one (:func:`keep_truth`)."""
    import io

    buffer = io.BytesIO()
    np.savez(buffer, made=stamps.array(), label=np.array(int(label)))
    write_bytes_atomic(Path(run_dir) / f"{TRUTH_PREFIX}{int(label):06d}.npz", buffer.getvalue())


def load_truth(run_dir: Path, label: int, nav) -> TruthStamps:
    """The stamps saved with state ``label``; where there are none, or they do not fit the map
    (a run begun before they were kept), every experience's place is unknown (NaN)."""
    path = Path(run_dir) / f"{TRUTH_PREFIX}{int(label):06d}.npz"
    n = int(nav.slam.n_experiences)
    try:
        with np.load(path, allow_pickle=False) as data:
            made = np.asarray(data["made"], float).reshape(-1, 2)
    except (OSError, KeyError, ValueError):
        made = None
    if made is None or len(made) != n:
        made = np.full((n, 2), np.nan)
    return TruthStamps(nav, made)


def keep_truth(run_dir: Path, label: int) -> None:
    """Remove the truth files of every state but ``label``."""
    keep = f"{TRUTH_PREFIX}{int(label):06d}.npz"
    for old in Path(run_dir).glob(f"{TRUTH_PREFIX}*.npz"):
        if old.name != keep:
            old.unlink(missing_ok=True)


def false_links(grid, nav, stamps: TruthStamps) -> tuple[int, list[dict[str, Any]]]:
    """How many of the map's links join places the robot never drove between (through walls or
    furniture, or far from the length they claim: :mod:`benchmarks.diagnostics.link_truth`), and
    the worst of them (their ends' true places, how far through obstacles, confidence)."""
    made = stamps.array()
    links, truth = checked_links(grid, nav, made)
    bad = np.flatnonzero(truth["false"])
    worst = bad[np.argsort(-np.nan_to_num(truth["through_m"][bad]), kind="stable")][:FALSE_LINKS_LISTED]
    listed = [{"src": int(links["src"][k]), "dst": int(links["dst"][k]),
               "a": [round(float(v), 2) for v in made[links["src"][k]]],
               "b": [round(float(v), 2) for v in made[links["dst"][k]]],
               "through_m": round(float(truth["through_m"][k]), 2), "claimed_m": round(float(links["d"][k]), 2),
               "confidence": round(float(links["confidence"][k]), 3), "made_t": round(float(links["time"][k]), 1)}
              for k in worst]
    return int(bad.size), listed


def _day_dir(run_dir: Path, day: int) -> Path:
    """Where a run keeps day ``day``'s records (and, for the last day, its final map)."""
    return Path(run_dir) / f"day-{day:02d}"


# -- one day, in its own process ------------------------------------------------------------

def run_day(spec: dict[str, Any], after_delivery: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run (or resume) day ``spec["day"]`` of a run; returns the day's record, also written to its folder.

    ``spec``: seed, day, params, world (a built-in floor's name), run_dir (the run's folder:
    ``state/`` and ``day-NN/`` live there), quick, and first_label (how many deliveries the
    days before made: the label of the state this day starts from). ``after_delivery``, called
    with each delivery's record once it is saved (a benchmark's probe: the soak's heap snapshot)."""
    started = time.perf_counter()
    import gymnasium as gym

    from sim.floorplan import load_floorplan
    from tasks.agents.navigator_state import keep_only, load_navigator, save_navigator, state_folder
    from tasks.agents.ratslam_navigator import RatSLAMNavigator, deliver
    from tasks.registration import register_envs
    from tasks.wrappers import AgentInfo

    seed, day = int(spec["seed"]), int(spec["day"])
    p = {**DAYS_PARAMS, **spec["params"]}   # a spec written before a parameter existed takes its default
    run_dir = Path(spec["run_dir"])
    state_dir = run_dir / STATE_DIR
    day_dir = _day_dir(run_dir, day)
    day_dir.mkdir(parents=True, exist_ok=True)
    done = _read_day(day_dir)
    if done is not None and done.get("complete"):
        return done
    floor = str(spec["world"])
    plan = load_floorplan(floor)
    delivery, charger = list(p["places"]), str(p["charger"])
    places = tuple([charger] + delivery)
    rng = np.random.default_rng([seed, 11, day])
    day_s = float(p["day_hours"]) * 3600.0
    horizon = day_s + (600.0 if day == 0 else 0.0)
    schedules = door_schedules(plan, horizon, rng, p["door_closed_s"], p["door_open_s"]) if p["door_changes"] else ()
    quick = bool(spec["quick"])
    n_planned = int(p["quick_day_deliveries"]) if quick else max(2, int(day_s / 20.0))
    goals = delivery_sequence(delivery, charger, n_planned, int(p["dock_every"]), rng, charger)
    if quick and charger not in goals[-2:]:
        goals[-1] = charger  # the quick day docks at its end too
    nav_config = navigator_config(p["navigator"])
    world_seed = seed * 1000 + day  # the furniture stands where this seed puts it today
    register_envs()
    env = AgentInfo(gym.make("ratsim/Delivery-v0", **env_options(
        p, floor, None, places, schedules, nav_config.camera, world_seed, horizon,
        sim={"furniture_jitter_m": float(p["furniture_jitter_m"])})))
    task = env.unwrapped.task
    nav = RatSLAMNavigator(env.unwrapped.place_names, task.laser_angles, float(p["frame_dt"]),
                           config=nav_config, overrides=p["ratslam"] or None)
    records = list(done["deliveries"]) if done else []
    label = int(done["state"]) if done else int(spec["first_label"])
    tour: dict[str, Any] | None = done.get("tour") if done else None
    resumes = int(done.get("resumes", 0)) + 1 if done else 0
    earlier_wall = float(done.get("process_wall_s") or 0.0) if done else 0.0
    tracer = None
    if p["trace"]:
        from benchmarks.diagnostics.delivery_trace import DeliveryTrace

        tracer = DeliveryTrace(task, nav)
        if (day_dir / TRACE_FILE).is_file():
            # resumed: the day's trace goes on from its last saved delivery (the one in progress is run again)
            with np.load(day_dir / TRACE_FILE) as kept:
                rows = kept["delivery"] < label
                tracer.columns = {k: kept[k][rows].tolist() for k in kept.files}

    def process_wall() -> float:
        return earlier_wall + time.perf_counter() - started

    def checkpoint() -> None:
        """The robot's state saved as ``label`` (and the truth of its map beside it), then the
        records naming it, then older states gone."""
        save_navigator(nav, state_dir, label)
        save_truth(run_dir, label, stamps)
        if tracer is not None:
            tracer.save(day_dir / TRACE_FILE)
        _write_day(day_dir, spec, records, label, tour, pose=list(task._frame.pose), resumes=resumes, complete=False,
                   process_wall_s=process_wall())
        keep_only(state_dir, label)
        keep_truth(run_dir, label)

    def maintain() -> int:
        result = nav.maintain(float(p["prune_radius_m"]))
        stamps.keep(result.kept)
        return int(result.removed)

    grid = link_grid(plan)
    wall0 = time.perf_counter()
    if day == 0 and tour is None:
        stamps = TruthStamps(nav)  # ground truth where each experience was made (scoring only)
        tour = scored_tour(env, task, nav, charger, world_seed, stamps)
        checkpoint()
    else:
        load_navigator(nav, state_folder(state_dir, label))
        stamps = load_truth(run_dir, label, nav)
        pose = (done or {}).get("pose") or spec.get("pose")
        obs, _ = env.reset(seed=world_seed, options={"start": tuple(pose) if pose else charger})
        nav.wake(obs)
        if float(p["prune_radius_m"]) > 0:
            maintain()  # switched on, docked: maintenance before it drives
    hooks = [stamps] + ([tracer.record] if tracer is not None else [])

    def on_step(info: dict) -> None:
        for hook in hooks:
            hook(info)
    obs = None
    # the day's hours count from its first delivery: a resumed day has spent its records' time already
    world_t0 = float(task._frame.t) - sum(float(r["time_s"]) for r in records)
    for i in range(len(records), len(goals)):
        goal = goals[i]
        last = quick and i == len(goals) - 1
        if not quick and float(task._frame.t) - world_t0 >= day_s and goal != charger:
            goal, last = charger, True  # the day's hours are over: dock for the night
        t_wall = time.perf_counter()
        start_xy = tuple(float(v) for v in task._frame.pose[:2])
        if tracer is not None:
            tracer.delivery = label
        obs, info, report = deliver(env, nav, goal, obs, time_limit_s=float(p["time_limit_s"]), on_step=on_step)
        record = delivery_record(label, goal, charger, task, info, report, start_xy, time.perf_counter() - t_wall)
        # the map's templates are those still matched; retired ones (no experience refers to them
        # after a prune) keep only their ids, counted apart
        record.update(day=day, experiences=int(nav.slam.n_experiences), templates=int(nav.slam.n_live_templates),
                      template_ids=int(nav.slam.n_templates),
                      rss_mb=rss_mb(), ms_per_step=1000.0 * record["wall_s"] / max(1, record["steps"]),
                      world_t=float(info["t"]))
        label += 1
        records.append(record)
        if goal == charger and p["prune_at_docking"] and float(p["prune_radius_m"]) > 0:
            # docked and charging: maintenance; the record keeps the map's size before and after it
            record.update(pruned=maintain(), experiences_kept=int(nav.slam.n_experiences),
                          templates_kept=int(nav.slam.n_live_templates))
        # the map as saved, checked against the truth (scoring only): links that join places never driven between
        record["false_links"] = false_links(grid, nav, stamps)[0]
        checkpoint()
        if after_delivery is not None:
            after_delivery(record)
        if list(p["kill_after"]) == [day, len(records)] and resumes == 0:
            os.kill(os.getpid(), signal.SIGKILL)  # the robot's power cut mid-day (a test of the resume)
        if last or goal == charger and float(task._frame.t) - world_t0 >= day_s:
            break
    env.close()
    wall = time.perf_counter() - wall0
    out = _write_day(day_dir, spec, records, label, tour, pose=list(task._frame.pose), resumes=resumes,
                     complete=True, wall_s=wall, process_wall_s=process_wall(),
                     false_links_at_night=false_links(grid, nav, stamps)[1])
    if spec.get("final_map"):
        links = nav.slam.experience_map.links()
        np.savez_compressed(day_dir / "final_map.npz", poses=nav.slam.experience_map.poses, src=links["src"],
                            dst=links["dst"])
    return out


def _read_day(day_dir: Path) -> dict[str, Any] | None:
    path = day_dir / DAY_FILE
    if not path.is_file():
        return None
    from benchmarks.harness.fileio import read_json_document

    return read_json_document(path, "ratsim-delivery-day/1", "a day's delivery records")


def _write_day(day_dir: Path, spec: dict, records: list, label: int, tour, *, pose, resumes: int, complete: bool,
               process_wall_s: float, wall_s: float | None = None,
               false_links_at_night: list | None = None) -> dict[str, Any]:
    """The day's records, the state they pair with (``state``: its label) and where the robot
    stands (ground truth, the harness's; the navigator is never given it), written atomically.
    ``process_wall_s``: wall seconds the day's processes have run so far, all of them (a resumed
    day counts the killed process's time up to its last save); ``wall_s``: the last process's;
    ``false_links_at_night``: the worst false links of the map the day ends with (scoring only)."""
    doc = {"format": "ratsim-delivery-day/1", "day": int(spec["day"]), "floor": str(spec["world"]),
           "complete": bool(complete), "state": int(label),
           "pose": [float(v) for v in pose], "resumes": int(resumes), "tour": tour, "deliveries": records,
           "wall_s": wall_s, "process_wall_s": float(process_wall_s)}
    if false_links_at_night is not None:
        doc["false_links_at_night"] = false_links_at_night
    write_json_atomic(day_dir / DAY_FILE, doc)
    return doc


# -- the run: one process a day -------------------------------------------------------------

def run_days(seed: int, quick: bool, out_dir: str | Path, work_dir: str | Path, world: str,
             params: dict[str, Any] | None = None, progress=None) -> dict[str, float]:
    """Every day of the run, each in a fresh process (a day killed is run again and resumes);
    the records and plots into ``out_dir``; returns the metrics."""
    unknown = sorted(set(params or {}) - set(DAYS_PARAMS))
    if unknown:
        from benchmarks.harness.errors import ScenarioError

        raise ScenarioError(f"unknown parameter of delivery_days (known: {', '.join(DAYS_PARAMS)})",
                            field=f"params.{unknown[0]}", value=(params or {})[unknown[0]])
    p = {**DAYS_PARAMS, **(params or {})}
    days = int(p["quick_days"] if quick else p["days"])
    out_dir, run_dir = Path(out_dir), Path(work_dir) / "days"
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    label, pose, day_records, resumed = 0, None, [], 0
    for day in range(days):
        spec = {"seed": int(seed), "day": day, "params": p, "world": world, "run_dir": str(run_dir), "quick": quick,
                "first_label": label, "pose": pose, "final_map": day == days - 1}
        record = _day_process(spec, run_dir, float(p["day_timeout_s"]), out_dir / f"day-{day:02d}.log")
        resumed += int(record.get("resumes", 0))
        label, pose = int(record["state"]), record["pose"]
        day_records.append(record)
        if progress is not None:
            progress(day + 1, days)
    wall = time.perf_counter() - started
    final = _day_dir(run_dir, days - 1) / "final_map.npz"
    doc = {"complete": True, "days": [{k: v for k, v in r.items() if k != "format"} for r in day_records]}
    write_json_atomic(out_dir / "days.json", doc)
    plot_days(day_records, out_dir / "days_map_size.png")
    if final.is_file():
        (out_dir / "final_map.npz").write_bytes(final.read_bytes())
        plot_final_map(world, final, out_dir / "days_final_map.png")
    for day in range(days if p["trace"] else 0):
        # each day's trace beside its record, where `ratsim trace OUT_DAY_DIR --delivery N` reads them
        day_dir, keep = _day_dir(run_dir, day), out_dir / f"day-{day:02d}"
        keep.mkdir(exist_ok=True)
        for name in (DAY_FILE, TRACE_FILE):
            if (day_dir / name).is_file():
                write_bytes_atomic(keep / name, (day_dir / name).read_bytes())
    return days_metrics(day_records, wall, resumed, float(p["frame_dt"]))


def _day_process(spec: dict[str, Any], run_dir: Path, timeout_s: float, log: Path) -> dict[str, Any]:
    """Run one day in a fresh Python process until its records say it is complete; a process that
    dies (or runs past ``timeout_s``) is started again and resumes. What each process wrote to
    stderr is appended to ``log``."""
    from benchmarks.harness.errors import ScenarioError

    run_dir.mkdir(parents=True, exist_ok=True)
    day_dir = _day_dir(run_dir, spec["day"])
    spec_path = day_dir.with_name(day_dir.name + ".spec.json")
    write_json_atomic(spec_path, spec)
    for attempt in range(20):
        cmd = [sys.executable, "-m", "benchmarks.kinds.delivery_days", "day", str(spec_path)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            _, err = proc.communicate(timeout=timeout_s if timeout_s > 0 else None)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        except BaseException:
            # the harness is stopping (Ctrl-C, or SIGTERM, which the CLI turns into one): the day
            # goes with it, else it runs on alone and races a restarted run in the same resume folder
            proc.kill()
            proc.wait()
            raise
        with open(log, "ab") as fh:
            fh.write(f"-- day {spec['day']}, process {attempt + 1}: exit code {proc.returncode}\n".encode() + (err or b""))
        record = _read_day(day_dir)
        if record is not None and record.get("complete"):
            return record
        if proc.returncode is not None and proc.returncode > 0:  # an error, not a kill: say what it was
            tail = (err or b"").decode(errors="replace").strip().splitlines()[-1:] or ["(no message)"]
            raise ScenarioError(f"day {spec['day']} failed: {tail[0]}", field="day", value=spec["day"])
    raise ScenarioError("a day's process was restarted 20 times without finishing", field="day", value=spec["day"])


def days_metrics(day_records: list[dict[str, Any]], wall_s: float, resumed: int, frame_dt: float) -> dict[str, float]:
    """The run's metrics from its days' records (``frame_dt``: the env step, to time the tour)."""
    records = [r for d in day_records for r in d["deliveries"]]
    ok = [bool(r["success"]) for r in records]
    per_day = [float(np.mean([r["success"] for r in d["deliveries"]])) for d in day_records if d["deliveries"]]
    tenth = max(1, len(records) // 10)
    ms = np.array([r["ms_per_step"] for r in records], float)
    first, last = float(np.median(ms[:tenth])) if len(ms) else math.nan, float(np.median(ms[-tenth:])) if len(ms) else math.nan
    sim_s = sum(r["time_s"] for r in records) + sum(float((d.get("tour") or {}).get("steps", 0)) * frame_dt
                                                    for d in day_records)
    # a run resumed by a later invocation: this invocation's wall misses the days run before it,
    # which the days' own process times hold (one invocation: its wall, start-ups included, is the larger)
    wall_s = max(wall_s, sum(float(d.get("process_wall_s") or 0.0) for d in day_records))
    end = records[-1] if records else {}
    tour = (day_records[0].get("tour") or {}) if day_records else {}  # day 0's tour: the map every day builds on
    return {
        "deliveries": float(len(records)),
        "success_rate": float(np.mean(ok)) if ok else 0.0,
        "worst_day_success": float(min(per_day)) if per_day else 0.0,
        "spl": float(np.mean([r["spl"] for r in records])) if records else 0.0,
        "dockings": float(sum(1 for r in records if r["docking"] and r["success"])),
        "declared_elsewhere": float(sum(r["outcome"] == "declared_elsewhere" for r in records)),
        "timed_out": float(sum(r["outcome"] == "timed_out" for r in records)),
        "days": float(len(day_records)),
        # the map at the end: as the robot saved it, after the last docking's maintenance where there was one
        "experiences": float(end.get("experiences_kept", end.get("experiences", 0))),
        "templates": float(end.get("templates_kept", end.get("templates", 0))),
        "experiences_peak": float(max((r["experiences"] for r in records), default=0)),
        "templates_peak": float(max((r["templates"] for r in records), default=0)),
        "template_ids": float(end.get("template_ids", end.get("templates", 0))),
        "ms_per_step_first": first,
        "ms_per_step_last": last,
        "step_time_growth": last / first if first > 0 else math.nan,
        "x_real_time": sim_s / wall_s if wall_s > 0 else 0.0,
        "resumed_days": float(resumed),
        "tour_map_error_m": worst_place_error(tour),
        "tour_map_ate_m": float(tour.get("map_ate_m", math.nan)),
        # the map as saved after the last delivery, and at its worst (scoring only; NaN: not checked)
        "false_links": float(end.get("false_links", math.nan)),
        "false_links_peak": float(max((r["false_links"] for r in records if "false_links" in r), default=math.nan)),
    }


# -- plots ------------------------------------------------------------------------------------

def plot_days(day_records: list[dict[str, Any]], path: Path) -> Path:
    """Map size, step time and memory against simulated hours of delivering, days marked."""
    from benchmarks.harness.plotting import pyplot

    plt = pyplot()
    records = [r for d in day_records for r in d["deliveries"]]
    hours = np.cumsum([r["time_s"] for r in records]) / 3600.0
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(hours, [r["experiences"] for r in records], label="experiences")
    axes[0].plot(hours, [r["templates"] for r in records], label="templates")
    axes[0].legend(fontsize=8)
    axes[0].set_ylabel("map size")
    axes[1].plot(hours, [r["ms_per_step"] for r in records], ".", ms=3)
    axes[1].set_ylabel("ms per step")
    axes[2].plot(hours, [r["rss_mb"] for r in records])
    axes[2].set_ylabel("RSS (MB)")
    axes[2].set_xlabel("simulated hours of delivering")
    ends = np.cumsum([len(d["deliveries"]) for d in day_records])[:-1]
    for ax in axes:
        for e in ends:
            if 0 < e <= len(hours):
                ax.axvline(hours[e - 1], color="grey", lw=0.6, ls="--")
        ax.grid(alpha=0.3)
    ok = sum(r["success"] for r in records)
    axes[0].set_title(f"{len(day_records)} days, {ok} / {len(records)} delivered (dashed: nights, the process restarted)")
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out


def plot_final_map(world: str, map_file: Path, path: Path) -> Path:
    """The final experience map (its own frame, aligned by its first pose) over the floor plan."""
    from benchmarks.harness.plotting import pyplot
    from sim.floorplan import load_floorplan
    from sim.floorplot import plot_floorplan

    plt = pyplot()
    plan = load_floorplan(world)
    with np.load(map_file) as m:
        poses, src, dst = m["poses"], m["src"], m["dst"]
    fig, ax = plt.subplots(figsize=(11, 6))
    plot_floorplan(plan, ax=ax)
    charger = plan.charger
    x0, y0, th0 = (charger.x, charger.y, charger.theta) if charger is not None else (0.0, 0.0, 0.0)
    c, s = math.cos(th0 - poses[0, 2]), math.sin(th0 - poses[0, 2])
    px = x0 + c * (poses[:, 0] - poses[0, 0]) - s * (poses[:, 1] - poses[0, 1])
    py = y0 + s * (poses[:, 0] - poses[0, 0]) + c * (poses[:, 1] - poses[0, 1])
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(np.stack([np.column_stack([px[src], py[src]]), np.column_stack([px[dst], py[dst]])], 1),
                                     colors="tab:blue", linewidths=0.4, alpha=0.5))
    ax.set_title(f"final experience map: {len(poses)} experiences, {len(src)} links (drawn from the charger)")
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out


# -- the harness's entry and the day process's --------------------------------------------------

def delivery_days_episode(ctx) -> dict[str, float]:
    """Episode kind ``delivery_days``: the scenario's built-in floor."""
    world = ctx.scenario.world if isinstance(ctx.scenario.world, str) else "office_large"
    # the days' states and records live in the resume folder: a run killed part-way (the harness
    # itself, not only a day's process) resumes from the last saved delivery when started again
    return run_days(ctx.seed, bool(ctx.scenario.is_quick), ctx.out_dir, ctx.resume_dir or ctx.work_dir, world,
                    dict(ctx.params), progress=ctx.report)


def plot_delivery_days(records: list[dict[str, Any]], scenario, plot_dir: Path) -> list[Path]:
    """The first seed's day plots, beside the run's other plots."""
    from benchmarks.kinds.episodes import copy_episode_plots

    return copy_episode_plots(records, plot_dir, ("days_map_size.png", "days_final_map.png"))


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.kinds.delivery_days day SPEC.json``: run one day (the harness starts it)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2 or args[0] != "day":
        print("usage: python -m benchmarks.kinds.delivery_days day SPEC.json", file=sys.stderr)
        return 2
    os.environ.setdefault("MUJOCO_GL", "egl")
    spec = json.loads(Path(args[1]).read_text())
    run_day(spec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
