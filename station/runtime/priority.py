"""Real-time scheduling for a station (or emulator) process on Linux: `--rt-priority N`.

A ground-station computer also runs the operator's browser. Software-rendered Chromium takes
about a core per page, and on a 2-core machine two pages starved the control loop of its ticks
(docs/experiments.md, Dashboard cost). Under SCHED_FIFO the kernel runs the station's threads
before any ordinary process whenever they are ready, so the browsers get what the station leaves
(it needs well under half a core) instead of the other way round: the usual remedy of real-time
robotics (ROS 2's real-time guides ask for the same).

`use_realtime_priority(n)` puts the calling thread under SCHED_FIFO at priority n, and the threads
and processes it starts afterwards inherit it. The station runtime calls it in `start` once its
solvers are set up (StationConfig.rt_priority), before its links and its loop start, from the
thread that then starts the dashboard: every thread of the station is real-time, the dashboard's
too, as it must be, since a dashboard thread holding Python's GIL while a browser preempts it
would stall the loop as surely as the browser itself. A process that starts ordinary programs
calls `ordinary_priority` in them first (the bench's browsers do); SCHED_RESET_ON_FORK is no
help, since the kernel applies it to new threads as well. The kernel's real-time throttling
(/proc/sys/kernel/sched_rt_runtime_us, 95 % by default) still leaves the rest of the machine a
share even if a real-time thread never blocked.

Needs root, CAP_SYS_NICE or an rtprio limit (`ulimit -r`, /etc/security/limits.conf); without
one the system's refusal comes back as a UserError saying so.
"""

from __future__ import annotations

import os

from station.common.errors import UserError


def realtime_range() -> tuple[int, int]:
    """The SCHED_FIFO priorities this system accepts (1..99 on Linux)."""
    if not hasattr(os, "SCHED_FIFO"):
        raise UserError("--rt-priority: real-time scheduling needs Linux")
    return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)


def use_realtime_priority(priority: int) -> None:
    """SCHED_FIFO at `priority` for the calling thread and the threads and processes it starts
    afterwards; UserError with the reason if the priority is out of range or the system refuses
    it."""
    low, high = realtime_range()
    if not low <= priority <= high:
        raise UserError(f"--rt-priority {priority}: expected {low}..{high}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise UserError(
            f"--rt-priority {priority}: the system refused real-time scheduling; it needs root,"
            f" CAP_SYS_NICE or an rtprio limit of at least {priority} (`ulimit -r`,"
            " /etc/security/limits.conf)"
        ) from None


def ordinary_priority() -> None:
    """Back to SCHED_OTHER for the calling thread (no privilege needed to lower it)."""
    if hasattr(os, "SCHED_OTHER"):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def current_policy() -> str:
    """The calling thread's policy as `chrt` names it ("SCHED_FIFO 20", "SCHED_OTHER")."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
    name = names.get(policy, f"policy {policy}")
    priority = os.sched_getparam(0).sched_priority
    return f"{name} {priority}" if priority else name
