"""The process's memory, for benchmarks that plot it against time."""

from __future__ import annotations

import os


def rss_mb() -> float:
    """The process's resident memory now (MB); the peak where /proc is missing."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
