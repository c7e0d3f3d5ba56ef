"""The entry point of the dashboard's own process: `python -m ui.dashboard_child FD`.

It leaves real-time scheduling and SIGINT behind before it imports anything: the station starts
it from a thread that may run under SCHED_FIFO (`--rt-priority`), which a new process inherits,
and the imports that follow (the station's runtime package, viser) take seconds of CPU that must
not compete with the control loop at its priority. Hence not station/runtime/priority.py's
`ordinary_priority` here (importing it imports the whole runtime package first); the child calls
that one again once loaded. Everything else is ui/dashboard_process.py's `child_main`.
"""

from __future__ import annotations

import os
import signal
import sys


def main(argv: list[str]) -> int:
    if hasattr(os, "SCHED_OTHER"):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the station stops it, in order, on Ctrl-C
    from ui.dashboard_process import child_main

    return child_main(int(argv[1]))


if __name__ == "__main__":
    sys.exit(main(sys.argv))
