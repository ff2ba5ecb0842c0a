"""SPL and SoftSPL against their closed forms (Habitat's definitions)."""

import numpy as np
import pytest

from tasks.errors import TaskError
from tasks.metrics import EpisodeOutcome, episode_metrics, soft_spl, spl, success_rate, summarize


def test_spl_closed_form():
    eps = [
        EpisodeOutcome(True, 10.0, 10.0, 0.0),    # optimal: 1
        EpisodeOutcome(True, 10.0, 20.0, 0.5),    # twice as long: 0.5
        EpisodeOutcome(False, 10.0, 12.0, 4.0),   # failed: 0
        EpisodeOutcome(True, 10.0, 8.0, 0.9),     # shorter than l (inside the radius): capped at 1
    ]
    assert spl(eps) == pytest.approx((1.0 + 0.5 + 0.0 + 1.0) / 4)
    assert success_rate(eps) == pytest.approx(0.75)
    # SoftSPL = max(0, 1 - d/l) * l / max(l, p)
    expected = [1.0, (1 - 0.05) * 0.5, (1 - 0.4) * 10 / 12, (1 - 0.09) * 1.0]
    assert soft_spl(eps) == pytest.approx(np.mean(expected))


def test_episode_metrics_and_summary_agree():
    eps = [EpisodeOutcome(True, 5.0, 7.5, 0.2), EpisodeOutcome(False, 3.0, 1.0, 2.5)]
    rows = [episode_metrics(e) for e in eps]
    assert rows[0]["spl"] == pytest.approx(5.0 / 7.5)
    assert rows[1]["spl"] == 0.0
    assert rows[1]["soft_spl"] == pytest.approx((1 - 2.5 / 3.0) * 1.0)
    s = summarize(rows)
    assert s["spl"] == pytest.approx(spl(eps))
    assert s["soft_spl"] == pytest.approx(soft_spl(eps))
    assert s["success_rate"] == 0.5


def test_soft_spl_never_negative_and_zero_length_goal():
    assert soft_spl([EpisodeOutcome(False, 2.0, 9.0, 5.0)]) == 0.0
    assert spl([EpisodeOutcome(True, 0.0, 0.0, 0.0)]) == 1.0


def test_bad_outcomes_raise():
    with pytest.raises(TaskError) as e:
        EpisodeOutcome(True, float("nan"), 1.0, 0.0)
    assert e.value.field == "shortest_path_m"
    with pytest.raises(TaskError):
        spl([])
