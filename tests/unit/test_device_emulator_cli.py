"""`rgblimp device-emulator`'s options as a user reads and gives them: defaults and their help."""

from __future__ import annotations

import re

import pytest

from firmware_protocol.timing import TELEMETRY_PERIOD_MS
from station.cli import build_parser

REQUIRED = ["device-emulator", "--listen", "udp://127.0.0.1:0", "--key", "vehicle.key"]


def _help() -> str:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return " ".join(sub.choices["device-emulator"].format_help().split())


@pytest.mark.parametrize(
    ("flags", "lockstep"), [([], False), (["--realtime"], False), (["--lockstep"], True)]
)
def test_the_emulator_runs_on_the_wall_clock_unless_told_lockstep(flags, lockstep):
    assert build_parser().parse_args([*REQUIRED, *flags]).lockstep is lockstep
    assert "--realtime run on the wall clock (default)" in _help()


def test_the_telemetry_rate_help_prints_the_default_it_uses():
    printed = re.search(r"--telemetry-hz TELEMETRY_HZ telemetry rate \(default ([0-9.]+)", _help())
    assert printed, _help()
    default = build_parser().parse_args(REQUIRED).telemetry_hz
    assert float(printed.group(1)) == default == 1000 / TELEMETRY_PERIOD_MS


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (["--key", "-"], "--key - needs the real-time emulator"),
        (["--key", "vehicle.key", "--exit-with-parent"], "already stops when stdin ends"),
    ],
)
def test_stdin_options_are_refused_in_lockstep_whose_protocol_is_on_stdin(extra, said, capsys):
    from station.cli import main

    argv = ["device-emulator", "--listen", "udp://127.0.0.1:0", "--lockstep", *extra]
    assert main(argv) == 2
    assert said in capsys.readouterr().err


def test_the_end_of_stdin_is_noticed_only_once_its_writer_is_gone():
    import os
    import time

    from sim_device.runner import InputEnd

    read_end, write_end = os.pipe()
    try:
        ended = InputEnd(read_end, every_s=0.0)
        assert not ended()
        os.write(write_end, b"anything else is read and dropped\n")
        assert not ended() and not ended()
        os.close(write_end)
        write_end = -1
        assert ended() and ended()
        polled = InputEnd(read_end, every_s=10.0, clock=time.monotonic)
        assert polled()  # a pipe that ended before anyone looked reads as ended at once
    finally:
        os.close(read_end)
        if write_end >= 0:
            os.close(write_end)
