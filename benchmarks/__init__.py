"""Scenarios, the runner (in-process, process pool or Ray), metrics, reports and the CLI."""
