"""The real-time station against a real emulator process over real UDP, for the station tests.

`live_station(...)` starts `rgblimp device-emulator --realtime`
(station/simulation/emulated_vehicle.py) and a StationRuntime against it, yields both, and always
stops the runtime and ends the child. `wait_for(runtime, predicate, timeout, what)` polls the
runtime's snapshot.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator

from station.params.vehicle import load_vehicle
from station.runtime.loop import StationConfig, StationRuntime
from station.runtime.snapshot import StationSnapshot
from station.simulation.emulated_vehicle import EmulatedVehicle, free_udp_port


@contextlib.contextmanager
def live_station(
    *,
    controller: str = "pid",
    log_path: str | None = None,
    mocap_flows: bool = True,
    emulator_args: tuple[str, ...] = (),
    transport: str = "udp",
    **config: object,
) -> Iterator[tuple[StationRuntime, EmulatedVehicle]]:
    vehicle = EmulatedVehicle(extra_args=emulator_args, transport=transport)
    runtime = None
    try:
        # mocap_flows=False: the station listens where the emulator does not publish.
        mocap_uri = vehicle.mocap_uri if mocap_flows else f"udp://127.0.0.1:{free_udp_port()}"
        runtime = StationRuntime(
            StationConfig(
                device_uri=vehicle.device_uri, mocap_uri=mocap_uri, key=vehicle.key,
                truth_uri=vehicle.truth_uri, controller=controller, log_path=log_path,
                **config,
            ),
            load_vehicle("rgblimp-q"),
        )  # fmt: skip
        runtime.start()
        yield runtime, vehicle
    finally:
        if runtime is not None:
            runtime.stop()
        vehicle.stop()


def wait_for(
    runtime: StationRuntime,
    predicate: Callable[[StationSnapshot], bool],
    timeout: float = 10.0,
    what: str = "condition",
) -> StationSnapshot:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        snap = runtime.snapshot()
        if predicate(snap):
            return snap
        time.sleep(0.02)
    snap = runtime.snapshot()
    raise AssertionError(
        f"no {what} within {timeout} s: state {snap.state}, reasons {snap.readiness_reasons},"
        f" notice {snap.notice!r}, events {snap.events}"
    )
