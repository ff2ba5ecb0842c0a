"""Speed benchmarks: each a `python -m benchmarks.speed.NAME` script that prints its figures (ratios where the machine's noise matters)."""
