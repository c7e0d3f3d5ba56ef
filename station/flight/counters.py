"""The station's counters, one set of names for every shell (`station.counters` in the JSON).

`rgblimp fly --json`, `rgblimp fly --lockstep --json` and `rgblimp station --json` report the
same names, zero where nothing happened (a lockstep flight has no link to reject frames, no
wall clock to overrun), so a script reads a simulated and a real flight alike.

    ticks, setpoints sent, tick overruns         the control loop
    estimator failures, controller failures,     the flight core (station/flight/core.py)
    estimator resets, aborts
    clamps, vetoes {reason: n}                   the safety supervisor
    rejected {reason: n}, nacks {reason: n}      the device link (frames refused, Nacks)
    mocap frames, mocap missed, mocap malformed, the mocap source (frames received, gaps in the
    mocap untracked, mocap stalls,               frame numbers, bad datagrams, body not tracked,
    truth malformed                              streams found stalled)
    log write failures                           flight log writes that failed or were dropped
                                                 once it was cut (a full disk): the flight goes on
    recorded inputs                              estimate-only ticks fed a replay's recorded
                                                 inputs (station/runtime/estimate_only.py)
    dashboard deaths                             the dashboard's own process died while the
                                                 station ran (ui/dashboard_process.py)
    log records {topic: n}                       the flight log, when one is written
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from station.flight.core import FlightCore

SHELL_COUNTS = (
    "ticks",
    "setpoints sent",
    "tick overruns",
    "mocap frames",
    "mocap missed",
    "mocap malformed",
    "mocap untracked",
    "mocap stalls",
    "truth malformed",
    "log write failures",
    "recorded inputs",
    "dashboard deaths",
)
CORE_COUNTS = ("estimator failures", "controller failures", "estimator resets", "aborts")
BY_REASON = ("vetoes", "rejected", "nacks", "log records")
NAMES = (*SHELL_COUNTS, *CORE_COUNTS, "clamps", *BY_REASON)
"""Every key of the report, in its order."""


def station_counters(
    core: FlightCore,
    shell: Mapping[str, int],
    *,
    rejected: Mapping[str, int] | None = None,
    nacks: Mapping[str, int] | None = None,
    log_records: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """The report: the shell's counts (names from SHELL_COUNTS only) and the core's."""
    unknown = set(shell) - set(SHELL_COUNTS)
    if unknown:
        raise ValueError(f"not a station counter: {sorted(unknown)} (known: {SHELL_COUNTS})")
    out: dict[str, Any] = {name: int(shell.get(name, 0)) for name in SHELL_COUNTS}
    out.update({name: int(core.counters[name]) for name in CORE_COUNTS})
    out["clamps"] = core.safety.clamps
    out["vetoes"] = dict(core.safety.vetoes)
    out["rejected"] = dict(rejected or {})
    out["nacks"] = dict(nacks or {})
    out["log records"] = dict(log_records or {})
    return out
