"""Read a flight log (MCAP, real or emulated) and print what is in it.

    python examples/03_read_flight_log.py FLIGHT.mcap
    python examples/03_read_flight_log.py            # flies a short lockstep flight first

Every station writes the same log (station/runtime/flight_log.py): /mocap (every pose),
/estimate, /command (every setpoint with the controller's proposal and the supervisor's veto),
/telemetry (real-time only), /truth (when an emulator publishes it) and /events, each a JSON
record. `read_log` reads it front to back, so a log cut short by a crash still reads. Foxglove
and the `mcap` package read the same file.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from station.flight import make_pair
from station.params import load_vehicle
from station.runtime import read_log
from station.simulation import FlightSettings, run_flight


def fly_one(path: Path) -> None:
    params = load_vehicle("rgblimp-q")
    estimator, controller = make_pair("pid", params)
    estimator.setup()
    controller.setup()
    run_flight(params, estimator, controller, FlightSettings(wind="calm"), log_path=path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", nargs="?", type=Path)
    args = parser.parse_args()
    path = args.log
    if path is None:
        path = Path(tempfile.mkdtemp()) / "lockstep.mcap"
        fly_one(path)
    records = read_log(path)
    for topic, items in records.items():
        print(f"{topic:11s} {len(items):6d} records")
    commands = [c for c in records["/command"] if "t_flight_s" in c]
    print("flight time  thrust gf  delta_x mm  delta_y mm  phase")
    for c in commands[:: max(1, len(commands) // 8)]:
        print(
            f"{c['t_flight_s']:9.2f} s {c['thrust_gf']:9.2f} {c['delta_x_mm']:11.1f}"
            f" {c['delta_y_mm']:11.1f}  {c['phase']}"
        )
    for event in records["/events"]:
        print(f"event at {event['t_s']:7.2f} s: {event['text']}")


if __name__ == "__main__":
    main()
