"""The soak benchmark's figures in closed form (the run itself is a benchmark, not a test)."""

import numpy as np
import pytest

from benchmarks.speed.soak import growth_figures, main


def _records(rss_of):
    hours = np.linspace(0.0, 2.0, 40)
    exps = 1000 + 1200 * np.sqrt(hours)             # the map grows, slowing down
    return [{"world_t": 3600.0 * h, "rss_mb": rss_of(h, int(e)), "experiences": int(e), "templates": int(0.8 * e)}
            for h, e in zip(hours, exps)]


def test_growth_that_is_the_maps_leaves_nothing_over():
    fig = growth_figures(_records(lambda h, e: 300.0 + 0.05 * e), map_kb_per_experience=50.0)
    assert fig["map_mb_per_hour"] == pytest.approx(fig["rss_mb_per_hour"])
    assert abs(fig["other_mb_per_hour"]) < 1e-9


def test_a_leak_beside_the_map_is_what_is_left_over():
    fig = growth_figures(_records(lambda h, e: 300.0 + 0.05 * e + 7.0 * h), map_kb_per_experience=50.0)
    assert fig["other_mb_per_hour"] == pytest.approx(7.0, abs=1e-6)
    assert fig["rss_mb_per_hour"] == pytest.approx(fig["map_mb_per_hour"] + 7.0)


def test_too_few_deliveries_give_only_counts():
    assert set(growth_figures(_records(lambda h, e: 1.0)[:3])) == {"deliveries", "hours"}


def test_a_soak_refuses_a_folder_with_something_in_it(tmp_path, capsys):
    (tmp_path / "old.txt").write_text("x")
    assert main(["--out", str(tmp_path), "--hours", "0.1"]) == 1
    assert str(tmp_path) in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "new"), "--hours", "-1"]) == 1
