"""The CPUs this process may run on (a leaf module): what parallel work is sized by."""
from __future__ import annotations

import os


def usable_cpus() -> int:
    """``len(os.sched_getaffinity(0))`` (the CPUs this process may use), else ``os.cpu_count()``.

    Returns
    -------
    int
        At least 1. On Linux a process pinned to fewer cores than the machine has (taskset, a
        container's cpuset) gets its own count, not the machine's.
    """
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
