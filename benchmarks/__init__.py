"""ratsim's top layer: the harness (scenarios, runner, executors, reports), the episode kinds above it,
speed benchmarks and delivery diagnostics beside them, and the `ratsim` CLI on top."""
