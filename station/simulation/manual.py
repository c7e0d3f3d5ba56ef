"""An operator's session with the emulated blimp (`rgblimp fly --manual`): fly, pick another wind,
fly again, in one process, with one dashboard.

    session = ManualSession(make_vehicle, make_runtime, wind="calm")
    dashboard = Dashboard(session, ..., simulation=Simulation(winds, "calm", session.request))
    ... session.relaunch_if_asked() on the main thread ...
    session.stop()

The dashboard talks to the session as to a station (`submit`, `snapshot`: the current
station's). "Fly again" in a wind restarts the emulated vehicle (a new `device-emulator` child
with that wind) and a new station against it; the dashboard and its browsers stay.

Why restart the child rather than tell it the new wind: the emulator takes its whole world at
start (wind field, seed, the blimp held in the releaser), as the firmware boots with its
hardware; after a flight the emulated blimp lies where it landed, and readiness
(station/runtime/readiness.py) rightly refuses a vehicle off the releaser. A fresh child puts it
back on the releaser in the new wind by the same code path as the first flight, where a
wind-change message would need a second, sim-only "reset the world" path in the emulator and a
message the firmware does not have. The price is a new boot id and a controller set up again
(a second or two, the compiled solvers come from the cache).

Threads: `request` is called on the dashboard's (viser's) threads and only enqueues;
`relaunch_if_asked` and `stop` on the caller's (main) thread; `submit` and `snapshot` from any.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from station.runtime.flight_state import Intent
from station.runtime.loop import FlightSample, StationRuntime
from station.runtime.snapshot import StationSnapshot
from station.simulation.emulated_vehicle import EmulatedVehicle


@dataclass
class FlownFlight:
    """One released flight of the session."""

    wind: str
    samples: list[FlightSample]
    end: str
    """How it ended (the core's code, "aborted", or "" when the station was stopped in it)."""
    control_period_s: float = 0.025


@dataclass
class _Run:
    wind: str
    vehicle: EmulatedVehicle
    runtime: StationRuntime
    emulator: dict[str, Any] = field(default_factory=dict)


class ManualSession:
    """See the module docstring."""

    def __init__(
        self,
        make_vehicle: Callable[[str], EmulatedVehicle],
        make_runtime: Callable[[EmulatedVehicle], StationRuntime],
        wind: str,
    ) -> None:
        self._make_vehicle, self._make_runtime = make_vehicle, make_runtime
        self._requests: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._done: list[_Run] = []
        self._run = self._start(wind)
        self.relaunches = 0

    def _start(self, wind: str) -> _Run:
        vehicle = self._make_vehicle(wind)
        try:
            runtime = self._make_runtime(vehicle)
        except BaseException:
            vehicle.stop()
            raise
        return _Run(wind, vehicle, runtime)

    # -- as a station, for the dashboard ---------------------------------------------------------
    @property
    def runtime(self) -> StationRuntime:
        with self._lock:
            return self._run.runtime

    @property
    def vehicle(self) -> EmulatedVehicle:
        with self._lock:
            return self._run.vehicle

    @property
    def wind(self) -> str:
        with self._lock:
            return self._run.wind

    def submit(self, intent: Intent) -> None:
        self.runtime.submit(intent)

    def snapshot(self) -> StationSnapshot:
        return self.runtime.snapshot()

    def note(self, text: str, count: str | None = None) -> None:
        self.runtime.note(text, count)

    # -- fly again -------------------------------------------------------------------------------
    def request(self, wind: str) -> None:
        """Ask for another flight in `wind` (any thread; done by `relaunch_if_asked`)."""
        self._requests.put(wind)

    def asked(self) -> bool:
        return not self._requests.empty()

    def relaunch_if_asked(self) -> str | None:
        """On the main thread: the newest request, if any, done; its wind."""
        wind = None
        while not self._requests.empty():
            wind = self._requests.get_nowait()
        if wind is None:
            return None
        old = self._run
        self._stop_run(old)
        new = self._start(wind)
        with self._lock:
            self._done.append(old)
            self._run = new
        self.relaunches += 1
        return wind

    @staticmethod
    def _stop_run(run: _Run) -> None:
        run.runtime.stop()
        run.emulator = run.vehicle.stop()

    def stop(self) -> dict[str, Any]:
        """Stop the current station and vehicle (idempotent); the emulator's summary."""
        run = self._run
        if run.vehicle.running or run.runtime.running:
            self._stop_run(run)
        return run.emulator

    # -- what was flown --------------------------------------------------------------------------
    def flights(self) -> list[FlownFlight]:
        """Every released flight of the session, in order, each with its own samples."""
        with self._lock:
            runs = [*self._done, self._run]
        out = []
        for run in runs:
            rt = run.runtime
            for samples, end in zip(rt.flights, rt.flight_ends, strict=True):
                out.append(FlownFlight(run.wind, samples, end, rt.config.control_period_s))
        return out
