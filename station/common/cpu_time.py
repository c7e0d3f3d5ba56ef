"""CPU time of a process or a thread as Linux's /proc reports it, for the benches' figures."""

from __future__ import annotations

import os


def stat_cpu_s(path: str) -> float:
    """User + system CPU seconds from a /proc stat file (`/proc/PID/stat`,
    `/proc/self/task/TID/stat`); OSError when the process or thread is gone."""
    with open(path) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
