"""The fetch diagnostics (scorer side): a grabbed frame's truth against the simulator's
geometry, and the per-instruction summary joined with the searcher's log, in closed form."""

import math

import gymnasium as gym
import numpy as np
import pytest

from benchmarks.diagnostics.fetch_frames import frame_truth, join_search_log, summarise_frames
from tasks.agents.fetch_agent import EnvWorld, FetchAgent
from tasks.agents.object_searcher import SearchLog
from tasks.fetch import AGENT_INFO_KEYS
from tasks.registration import register_envs
from tasks.wrappers import AgentInfo

register_envs()


def test_a_frame_facing_the_object_sees_it_at_its_distance_and_one_facing_away_does_not():
    env = AgentInfo(gym.make("ratsim/Fetch-v0", floor="office_small", objects=("rice",), rooms=("room_2",),
                             odometry_noise="none", sensors={"ptz": {"width": 64, "height": 48}, "laser": {}}),
                    AGENT_INFO_KEYS)
    try:
        env.reset(seed=0, options={"start": "room_2_centre"})
        task = env.unwrapped.task
        ox, oy, oz, _ = task._poses["rice"]
        # 1.2 m north of it (the aisle between the desk rows of room_2), facing it
        obs, _ = env.reset(options={"continue": True, "start": (ox, oy + 1.2, -math.pi / 2), "change": "none"})
        agent = FetchAgent({})
        world = EnvWorld(env, obs, agent)
        rows = []
        agent.on_grab = lambda k: rows.append(frame_truth(task, agent, k, 0))
        world.grab()
        world.turn(math.pi)
        world.grab()
        near, away = rows
        assert near["in_view"] and not away["in_view"] and near["present"]
        x, y, th = near["x"], near["y"], near["th"]
        cam = np.array([x + 0.1 * math.cos(th), y + 0.1 * math.sin(th), 1.0])
        h = task._heights["rice"]
        assert near["distance_m"] == pytest.approx(float(np.linalg.norm(np.array([ox, oy, oz + h / 2]) - cam)), abs=0.15)
        f = 24 / math.tan(math.radians(36.0) / 2)  # the 1x view: 48 px high, 36 degrees
        assert near["pixels_tall"] == pytest.approx(h * f / abs(cam[1] - oy), rel=0.2)  # depth along the axis
        assert away["pixels_tall"] == 0.0
    finally:
        env.close()


def test_summary_counts_frames_in_view_with_their_hypotheses_and_matches():
    base = {"instruction": 0, "object": "book", "distance_m": 3.0, "pixels_tall": 50.0, "zoom": 1.0}
    rows = [dict(base, frame=0, in_view=False), dict(base, frame=1, in_view=True, distance_m=2.5),
            dict(base, frame=2, in_view=True, pixels_tall=120.0, zoom=4.0), dict(base, frame=3, in_view=True),
            dict(base, frame=4, instruction=1, object="rice", in_view=False)]
    log = SearchLog()
    log.hypotheses = [(0, 0, {"book": 3}), (1, 0, {"book": 2}), (3, 0, {"book": 0})]
    log.verifications = [(2, "book", 6, 8.0), (2, "rice", 30, 9.0), (3, "book", 4, 9.0)]
    joined = join_search_log(rows, log)
    assert [r["hypotheses"] for r in joined] == [3, 2, -1, 0, -1]
    assert [r["matches"] for r in joined] == [-1, -1, 6, 4, -1]
    first, second = summarise_frames(joined)
    assert first == {"instruction": 0, "object": "book", "frames": 4, "in_view": 3, "nearest_in_view_m": 2.5,
                     "tallest_in_view_px": 120.0, "in_view_with_hypothesis": 1, "in_view_verified": 2,
                     "best_matches": 6, "best_needed": 8.0, "best_zoom": 4.0}
    assert second["frames"] == 1 and second["in_view"] == 0 and math.isnan(second["nearest_in_view_m"])
