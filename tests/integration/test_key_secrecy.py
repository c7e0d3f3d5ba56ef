"""The protocol key never leaves the key file: not in what `rgblimp station --json` or
`rgblimp fly --json` print (stdout and stderr), not in the flight logs they write."""

from __future__ import annotations

import json
import subprocess
import sys

import station.simulation.emulated_vehicle as emulated_vehicle
from firmware_protocol.keys import generate_key, write_key
from station.cli import main
from station.model import codegen
from station.simulation.emulated_vehicle import EmulatedVehicle
from tests.integration.device_client import ROOT


def _shown(key: bytes, output: str | bytes) -> list[str]:
    """The forms of `key` found in `output` (hex either case, a prefix of it, its repr)."""
    text = output.decode("latin-1") if isinstance(output, bytes) else output
    forms = {
        "hex": key.hex(),
        "HEX": key.hex().upper(),
        "hex prefix": key.hex()[:16],
        "repr": repr(key)[2:26],
        "raw": key.decode("latin-1"),
    }
    return [name for name, form in forms.items() if form in text]


def test_the_station_shows_the_key_nowhere(tmp_path):
    log = tmp_path / "station.mcap"
    with EmulatedVehicle() as vehicle:
        key_path = tmp_path / "vehicle.key"
        write_key(key_path, vehicle.key)
        result = subprocess.run(
            [sys.executable, "-m", "station.cli", "station", "--device", vehicle.device_uri,
             "--mocap", vehicle.mocap_uri, "--truth", vehicle.truth_uri, "--key", str(key_path),
             "--controller", "pid", "--no-dashboard", "--duration", "2", "--log", str(log),
             "--json", "--stats"],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["state"] == "READY"
    assert not _shown(vehicle.key, result.stdout + result.stderr)
    assert log.stat().st_size > 10_000 and not _shown(vehicle.key, log.read_bytes())


def test_a_flight_shows_its_temporary_key_nowhere(tmp_path, monkeypatch, capsys):
    key = generate_key()
    monkeypatch.setattr(emulated_vehicle, "generate_key", lambda: key)
    # The command hooks its build notice into codegen (printing to this test's captured
    # stdout): put the hook back afterwards for the tests that follow in this process.
    monkeypatch.setattr(codegen, "on_build", codegen.on_build)
    log = tmp_path / "fly.mcap"
    code = main(["fly", "--controller", "pid", "--no-dashboard", "--duration", "2",
                 "--linger", "0", "--log", str(log), "--json", "--stats"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    assert report["exit_reason"] == "time-limit", report["station"]
    assert report["emulator"]["setpoints_accepted"] > 40, "the flight used the patched key"
    assert not _shown(key, out + err)
    assert not _shown(key, log.read_bytes())
