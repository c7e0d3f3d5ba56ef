"""Run the real-time station from Python against the emulated vehicle: arm, release, fly.

    python examples/04_realtime_station.py [--controller pid|mhe-mpc] [--wind NAME]

What `rgblimp fly` does, as a script a lab can start from: the device emulator as a child
process (the firmware's protocol, arming and watchdog, the plant, a 60 Hz mocap stream) on free
loopback ports, the station (station/runtime/loop.py) talking to it over UDP, and the operator's
intents (Arm, Release) sent from here once the station says READY. Swap the EmulatedVehicle for
your vehicle's URIs and key file to fly the real thing.
"""

from __future__ import annotations

import argparse
import time

from firmware_protocol.state import EAST, NORTH
from station.params import load_vehicle
from station.runtime import Intent, IntentKind, StationConfig, StationRuntime
from station.simulation import EmulatedVehicle


def wait(runtime: StationRuntime, state: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while runtime.snapshot().state != state:
        if time.monotonic() > deadline:
            snap = runtime.snapshot()
            raise SystemExit(
                f"not {state} after {timeout_s} s: {snap.state}, {snap.readiness_reasons}"
            )
        time.sleep(0.05)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="pid")
    parser.add_argument("--wind", default="calm")
    args = parser.parse_args()
    with EmulatedVehicle(wind=args.wind) as vehicle:
        config = StationConfig(
            device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri, key=vehicle.key,
            truth_uri=vehicle.truth_uri, controller=args.controller, max_flight_s=12.0,
        )  # fmt: skip
        runtime = StationRuntime(config, load_vehicle("rgblimp-q"))
        runtime.start()
        try:
            wait(runtime, "READY", 10.0)  # heartbeat, telemetry and mocap rates in band
            runtime.submit(Intent(IntentKind.ARM))
            wait(runtime, "ARMED", 5.0)
            runtime.submit(Intent(IntentKind.RELEASE))
            runtime.finished.wait(20.0)
        finally:
            runtime.stop()
    snap = runtime.snapshot()
    end = runtime.track[-1]
    print(
        f"{snap.state}: {snap.end_reason or snap.abort_reason} after {end.t_s:.2f} s,"
        f" x {end.x[NORTH]:.2f} m, y {end.x[EAST]:+.3f} m"
    )
    c = snap.counters
    print(
        f"setpoints {c['setpoints sent']}, mocap frames {c['mocap frames']},"
        f" rejected {c['rejected']}, link RTT {snap.link.get('rtt_last_ms')} ms"
    )


if __name__ == "__main__":
    main()
