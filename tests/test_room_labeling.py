"""RoomLabeling: the protocol route, the env contract, rewards, vector envs, the quick protocol."""

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sim.floorplan import load_floorplan
from tasks.errors import TaskError
from tasks.registration import register_envs
from tasks.room_routes import PHASES, RouteConfig, plan_protocol_route, planning_grid, split_halves
from tasks.room_scoring import confusion_matrix, outcome_rates


@pytest.fixture(scope="module")
def office():
    return load_floorplan("office_small")


# ------------------------------------------------------------------------------- route

def test_protocol_route_visits_each_half_then_revisits_it(office):
    west, east = split_halves(office)
    assert set(west) == {"room_1", "room_2", "corridor_1"}        # the floor's own sections
    assert set(east) == {"room_3", "room_4", "corridor_2"}
    config = RouteConfig()
    route = plan_protocol_route(office, np.random.default_rng(3), config)
    grid = planning_grid(office, config)
    assert [p.name for p in route.phases] == list(PHASES)
    for k, phase in enumerate(route.phases):
        pts = phase.waypoints
        assert bool(np.all(grid.is_free(pts[:, 0], pts[:, 1])))
        assert np.all(np.linalg.norm(np.diff(pts, axis=0), axis=1) < 0.6)  # resampled legs
        if k:
            np.testing.assert_allclose(pts[0], route.phases[k - 1].waypoints[-1])
        assert set(phase.rooms) == set((west, east)[phase.section - 1])
        rooms_passed = set(office.rooms_at(pts[:, 0], pts[:, 1]).tolist())
        assert set(phase.rooms) <= rooms_passed
    # the revisit repeats the tour: every revisit point near a first-pass point,
    # the detour room further than the others
    for section in (0, 1):
        learn, recog = route.phases[2 * section], route.phases[2 * section + 1]
        assert learn.rooms == recog.rooms and len(recog.detours) == 1
        d = np.min(np.linalg.norm(recog.waypoints[:, None] - learn.waypoints[None], axis=2), axis=1)
        assert np.median(d) < 0.6


def test_revisit_keeps_within_the_detour_band_of_the_first_pass(office):
    # unbanded, a detour room's shortest path can leave by another door and drive
    # corridor the learning phase never saw (the nearest label there is the room's)
    from tasks.room_routes import _resample

    worst = {True: [], False: []}
    for band in (True, False):
        config = RouteConfig(revisit_band=band)
        for seed in range(10):
            route = plan_protocol_route(office, np.random.default_rng(seed), config)
            for section in (0, 1):
                first = _resample(route.phases[2 * section].waypoints, 0.05)
                revisit = route.phases[2 * section + 1].waypoints
                d = np.min(np.linalg.norm(revisit[:, None] - first[None], axis=2), axis=1)
                worst[band].append(float(d.max()))
    assert max(worst[True]) <= RouteConfig().detour_jitter_m + 0.1
    assert max(worst[False]) > 2.0     # the band is what keeps the revisit on taught ground


def test_route_depends_on_the_seed_only(office):
    a = plan_protocol_route(office, np.random.default_rng(5))
    b = plan_protocol_route(office, np.random.default_rng(5))
    c = plan_protocol_route(office, np.random.default_rng(6))
    for pa, pb in zip(a.phases, b.phases):
        np.testing.assert_array_equal(pa.waypoints, pb.waypoints)
    assert any(pa.waypoints.shape != pc.waypoints.shape or not np.allclose(pa.waypoints, pc.waypoints)
               for pa, pc in zip(a.phases, c.phases))


def test_scoring_rates_and_confusion():
    truth = ["a", "a", "b", "b", None, "b"]
    labels = ["a", None, "b", "a", "a", "uncertain"]
    rates = outcome_rates(truth, labels)
    assert rates["steps"] == 5
    assert rates["accuracy"] == pytest.approx(2 / 5)
    assert rates["uncertain_rate"] == pytest.approx(2 / 5)
    assert rates["wrong_rate"] == pytest.approx(1 / 5)
    m = confusion_matrix(truth, labels, ["a", "b"])
    np.testing.assert_array_equal(m, [[1, 0, 1], [1, 1, 1]])


# --------------------------------------------------------------------------------- env

@pytest.fixture(scope="module")
def env():
    register_envs()
    environment = gym.make("ratsim/RoomLabeling-v0", render_mode="rgb_array")
    yield environment
    environment.close()


def test_env_passes_gymnasium_check_env(env):
    check_env(env.unwrapped)


def test_observation_info_and_render(env):
    obs, info = env.reset(seed=11)
    assert env.observation_space.contains(obs)
    concepts = info["concepts"]
    assert concepts == env.unwrapped.concepts and len(concepts) == 6
    assert info["phase"] == "learning_1" and obs["phase"] == 0
    # the teacher's label is the ground-truth room from the floor plan's polygons
    x, y, _ = info["pose"]
    assert info["room"] == env.unwrapped.task.plan.room_at(x, y)
    assert obs["label"] == concepts.index(info["room"])
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(len(concepts))
        assert reward == 0.0 and not terminated          # learning phase: no reward
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.shape == env.render().shape
    with pytest.raises(TaskError):
        env.step(len(concepts) + 1)


def test_recognition_rewards(env):
    obs, info = env.reset(seed=2)
    task = env.unwrapped.task
    task.phase_index = 1                  # jump to recognition phase 1 (test only)
    task._start_follower()
    obs = task.get_observation()
    concepts = info["concepts"]
    assert obs["label"] == len(concepts)  # no teacher's label while recognising
    for outcome, expected in (("correct", 1.0), ("uncertain", 0.0), ("wrong", -1.0)):
        k = concepts.index(task.get_info()["room"])
        action = {"correct": k, "uncertain": len(concepts), "wrong": (k + 1) % len(concepts)}[outcome]
        _, reward, _, _, info = env.step(action)
        assert reward == expected and info["last_outcome"] == outcome


def _make_env():
    from tasks.registration import register_envs as _register

    _register()
    return gym.make("ratsim/RoomLabeling-v0")


def test_async_vector_env_with_spawn():
    envs = gym.vector.AsyncVectorEnv([_make_env, _make_env], context="spawn")
    try:
        obs, infos = envs.reset(seed=[1, 2])
        assert obs["image"].shape[0] == 2
        actions = np.array([6, 6])
        for _ in range(3):
            obs, rewards, terminated, truncated, infos = envs.step(actions)
        assert np.all(rewards == 0.0) and not terminated.any()
        assert list(infos["phase"]) == ["learning_1", "learning_1"]
    finally:
        envs.close()


# -------------------------------------------------------------------------- the protocol

def test_quick_office_rooms_passes_its_thresholds_on_every_seed(tmp_path, capsys):
    # the scenario's own quick variant, exactly as `ratsim run office-rooms --quick` runs it
    from benchmarks.cli import main
    from benchmarks.harness.scenario import load_scenario

    scenario = load_scenario("benchmarks/scenarios/office-rooms.json")
    quick = scenario.variant(True)
    assert len(quick.seeds) >= 2
    assert {t.metric for t in scenario.thresholds} <= {t.metric for t in quick.thresholds}
    assert all(t.over == "every" for t in quick.thresholds)
    assert any(t.metric == "false_loop_closures" and t.op == "==" and t.value == 0 for t in quick.thresholds)
    # ours at least as accurate as the nearest-labelled-experience baseline, on every seed
    assert {(t.metric, t.ref) for t in quick.thresholds if t.ref} == {
        (f"{kind}_accuracy_{section}", f"baseline_{kind}_accuracy_{section}")
        for kind in ("learning", "recognition") for section in ("1", "2")}
    out = tmp_path / "results"
    code = main(["run", "office-rooms", "--quick", "--out", str(out), "--no-progress"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    results = json.loads((out / "results.json").read_text())
    assert results["scenario"]["quick_variant"] and results["aggregate"]["passed"]
    assert sorted(e["seed"] for e in results["episodes"]) == list(quick.seeds)
    for episode in results["episodes"]:
        metrics = episode["metrics"]
        # the env's own scoring of the agent's live answers agrees with the benchmark's
        for section in ("1", "2"):
            assert metrics[f"env_recognition_accuracy_{section}"] == pytest.approx(
                metrics[f"online_recognition_accuracy_{section}"])
        for prefix in ("", "online_"):
            for phase in ("learning", "recognition"):
                for section in ("1", "2"):
                    total = sum(metrics[f"{prefix}{phase}_{what}_{section}"]
                                for what in ("accuracy", "uncertain", "wrong"))
                    assert total == pytest.approx(1.0)
        assert 0.0 <= metrics["paper_recognition_accuracy_1"] <= 1.0   # the paper's method, beside
        saved = json.loads((out / "episodes" / f"seed-{episode['seed']:04d}" / "room_labeling.json").read_text())
        assert len(saved["confusion"]["recognition_1"]) == 6
    assert list((out / "plots").glob("room_labels_map_seed-*.png"))


def test_generated_floors_hold_the_same_thresholds_on_every_seed():
    from benchmarks.harness.scenario import load_scenario

    fixed = load_scenario("benchmarks/scenarios/office-rooms.json")
    generated = load_scenario("benchmarks/scenarios/office-rooms-random.json")
    for quick in (False, True):
        thresholds = generated.variant(quick).thresholds
        assert all(t.over == "every" for t in thresholds)
        assert {t.key for t in thresholds} == {t.key for t in fixed.thresholds}


def test_false_map_links_counts_links_joining_places_more_than_2_m_apart():
    """Closed form: a straight 4 m drive of experiences 0.5 m apart, then a return onto the start
    (a true closure, 0.1 m) and a link from the end onto experience 1 (3.5 m on the floor: false)."""
    from types import SimpleNamespace

    from benchmarks.kinds.room_labeling import false_map_links

    xs = np.arange(0.0, 4.01, 0.25)                          # a step every 0.25 m
    experiences = [int(x // 0.5) for x in xs]                 # each experience spans two steps
    links = [(k, k + 1) for k in range(max(experiences))]     # odometric links, 0.5 m
    links += [(max(experiences), 1)]                          # the end (x 4) onto x 0.5: 3.5 m
    links += [(max(experiences) + 1, 0)]                      # a later experience back at x 0.1
    experiences.append(max(experiences) + 1)
    xs = np.r_[xs, 0.1]
    agent = SimpleNamespace(experiences=experiences, links=lambda: np.asarray(links))
    record = {"agent": agent, "infos": [{"pose": (x, 2.0, 0.0)} for x in xs]}
    assert false_map_links(record) == 1
    assert false_map_links(record, max_distance=4.0) == 0
    assert false_map_links(record, max_distance=0.4) == len(links) - 1   # all but the 0.1 m return
