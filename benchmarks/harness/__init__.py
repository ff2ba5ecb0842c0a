"""The harness: scenarios, the registry of episode kinds, the runner and its executors, results, reports, sweeps and comparisons.

The bottom of benchmarks/: it imports neither the episode kinds (they register themselves) nor the CLI.
"""
