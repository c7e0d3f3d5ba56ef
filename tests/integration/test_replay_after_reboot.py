"""A whole recorded session replayed at a rebooted device moves nothing (boot-bound sessions).

Firmware built on the C API starts every boot with an empty sender table, so without sessions
the first frame of any sender passes whatever its sequence: a recording replayed after a reboot
armed the vehicle, fired the releaser and drove the propeller. Every frame but Hello and
Identity is now signed with the session key of one boot (firmware_protocol/session.py). Real
emulator process, lockstep, real UDP on 127.0.0.1; the replay comes from another socket.
"""

from __future__ import annotations

from comms import open_link
from firmware_protocol.keys import load_key
from firmware_protocol.messages import DeviceState, Reject
from tests.integration.device_checks import (
    CRUISE,
    arm_and_release,
    connect,
    latest_telemetry,
)
from tests.integration.device_client import DeviceClient
from tests.integration.emulator_fixtures import emulator, fly, key_file

__all__ = ["emulator", "key_file"]  # fixtures used by name


class Recorder(DeviceClient):
    """A station whose every datagram is also kept, as a tap on the radio would keep it."""

    recorded: list[bytes]

    def send_raw(self, data: bytes) -> None:
        self.__dict__.setdefault("recorded", []).append(data)
        super().send_raw(data)


def test_a_recorded_session_replayed_after_a_reboot_is_refused_frame_by_frame(emulator, key_file):
    emu = emulator("--listen", "udp://127.0.0.1:0", "--key", str(key_file), "--lockstep")
    key = load_key(key_file)
    station = Recorder(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", key)
    with station:
        connect(emu, station)
        arm_and_release(emu, station)
        fly(emu, station, 1.0, CRUISE)
        assert latest_telemetry(emu, station).state is DeviceState.RELEASED
        recording = list(station.recorded)
    first_boot = emu.last["boot_id"]
    emu.request(op="reboot")
    assert emu.last["boot_id"] != first_boot and emu.last["state"] == "DISARMED"

    with open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}") as attacker:
        for data in recording:
            attacker.send(data)
        emu.request(op="step", dt_ms=300, after_datagrams=len(recording))
        assert emu.last["state"] == "DISARMED"  # not armed, not released

    # The real station comes back: a Hello, the new boot's session, the device's own counts.
    station = DeviceClient(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", key)
    with station:
        identity = connect(emu, station)
        assert identity.boot_id == emu.last["boot_id"]
        emu.step(station, 50)
        telemetry = latest_telemetry(emu, station)
    hellos = sum(1 for data in recording if data[4] == 0x01)
    bound = len(recording) - hellos
    assert telemetry.state is DeviceState.DISARMED and telemetry.thrust_gf == 0.0
    assert telemetry.rejected(Reject.BAD_TAG) == bound, "every bound frame failed its tag"
    code, summary = emu.stop()
    assert code == 0 and summary["setpoints_accepted"] == 0
    print(f"\nreplayed {len(recording)} frames ({hellos} Hello, {bound} bound) after the reboot:"
          f" 0 accepted but the Hellos, BAD_TAG {telemetry.rejected(Reject.BAD_TAG)},"
          f" state {telemetry.state.name}")  # fmt: skip
