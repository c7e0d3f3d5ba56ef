"""The `rgblimp` subcommands, one module each, each with `register(subparsers)`.

These modules are the composition root: they alone (with `station.simulation.lockstep` and
`station.experiments.validation`) may wire the station to the emulated vehicle in `sim_device`.
"""

from __future__ import annotations

from station.commands import (
    bench,
    bench_abort,
    bench_campaign,
    bench_dashboard,
    bench_emulator,
    bench_link,
    bound,
    campaign,
    compare,
    device_emulator,
    estimate_flights,
    fly,
    identify,
    keygen,
    replay,
    report,
    station,
    tune,
    validate_model,
    wind_map,
    zenoh_router,
)

COMMANDS: list = [
    fly,
    keygen,
    validate_model,
    estimate_flights,
    identify,
    zenoh_router,
    bench,
    bench_link,
    compare,
    campaign,
    report,
    replay,
    bound,
    tune,
    device_emulator,
    bench_emulator,
    bench_campaign,
    bench_abort,
    bench_dashboard,
    station,
    wind_map,
]
