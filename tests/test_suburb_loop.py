"""CI's check of the suburb: ``ratsim run suburb-loop --quick`` must pass its ground-truth
thresholds on every seed of its quick variant (a car's camera-only drive round three block
loops of a town made from the seed, mapped by RatSLAM with the suburb preset)."""

import json

from benchmarks.cli import main
from benchmarks.harness import registry
from benchmarks.kinds.suburb import CLOSURE_M


def test_suburb_loop_quick_closes_every_loop_without_a_false_one(tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["run", "suburb-loop", "--quick", "--out", str(out), "--no-progress"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    results = json.loads((out / "results.json").read_text())
    seeds = registry.load("suburb-loop", quick=True).seeds
    assert sorted(e["seed"] for e in results["episodes"]) == sorted(seeds) and results["aggregate"]["passed"]
    for episode in results["episodes"]:
        m = episode["metrics"]
        assert all(t["passed"] for t in episode["thresholds"]), (episode["seed"], episode["thresholds"])
        assert m["gt_loops"] >= 3 and m["gt_loops_closed"] == m["gt_loops"] and m["false_loop_closures"] == 0
        assert 1.8 <= m["distance_km"] <= 2.5
        assert 0.9 <= m["vo_distance_ratio"] <= 1.1       # the VO reads the road within 10%
        assert m["ate_rmse_m"] <= 0.3 * m["odom_ate_rmse_m"]
        # the episode keeps what a false closure is traced with: the true path and each closure's true gap
        folder = out / "episodes" / f"seed-{episode['seed']:04d}"
        closures = json.loads((folder / "loop_closures.json").read_text())
        assert len(closures) == m["loop_closures"] and sum(c["gap_m"] > CLOSURE_M for c in closures) == m["false_loop_closures"]
        from ratslam.tum import read_tum_planar

        assert len(read_tum_planar(folder / "groundtruth.tum")[0]) == m["frames"]
    for seed in seeds[:1]:
        assert (out / "plots" / f"suburb_map_seed-{seed:04d}.png").read_bytes()[:4] == b"\x89PNG"
