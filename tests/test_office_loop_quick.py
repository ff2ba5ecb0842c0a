"""CI's ground-truth accuracy check: ``ratsim run office-loop --quick`` must pass its thresholds
on every seed of the scenario's own quick variant.

It records a guided tour with the simulator, runs the RatSLAM stack over the log and
scores the map against the simulator's ground truth, exactly as a user's run does.
"""

import json

from benchmarks.harness import registry
from benchmarks.cli import main


def test_office_loop_quick_passes_its_ground_truth_thresholds(tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["run", "office-loop", "--quick", "--out", str(out), "--no-progress"])
    printed = capsys.readouterr().out
    assert code == 0, printed

    results = json.loads((out / "results.json").read_text())
    assert results["scenario"]["quick_variant"] and results["aggregate"]["passed"]
    seeds = registry.load("office-loop", quick=True).seeds
    assert len(seeds) >= 2 and sorted(e["seed"] for e in results["episodes"]) == sorted(seeds)
    labels = {t["label"]: t for t in results["aggregate"]["thresholds"]}
    assert labels["ate_rmse_m <= 0.3 x odom_ate_rmse_m"]["passed"]
    assert labels["false_loop_closures == 0"]["passed"]
    assert labels["loop_closures >= revisits"]["passed"]
    for episode in results["episodes"]:
        assert all(t["passed"] for t in episode["thresholds"]), (episode["seed"], episode["thresholds"])
        metrics = episode["metrics"]
        assert metrics["revisits"] >= 10, "the quick tour must come back to the places it has seen"
        assert metrics["odom_ate_rmse_m"] > 0.0 and metrics["experiences"] > 0 and metrics["templates"] > 0

    assert f"report:  {out / 'report.md'}" in printed
    for seed in seeds:
        assert (out / "plots" / f"map_seed-{seed:04d}.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "plots" / "trajectory_error.png").is_file()
    report = (out / "report.md").read_text()
    assert "## Beside the paper" in report and "## Ground-truth thresholds" in report
