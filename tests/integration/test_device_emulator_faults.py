"""Fault injection in the emulator process: a faults file, loss, latency, duplicates, dropouts."""

from __future__ import annotations

from firmware_protocol.keys import load_key
from firmware_protocol.messages import Ack, Arm, Heartbeat, Reject, Release, Setpoint, Telemetry
from station.mocap.adapter import MocapInput
from station.mocap.datagram import MocapStream
from tests.integration.device_checks import connect
from tests.integration.device_client import DeviceClient
from tests.integration.emulator_fixtures import emulator, fly, key_file

__all__ = ["emulator", "key_file"]  # fixtures used by name

CRUISE = Setpoint(thrust_gf=10.0, delta_x_mm=0.0, delta_y_mm=0.0, valid_for_ms=250)


def test_a_faults_file_delays_duplicates_and_drops(emulator, key_file, tmp_path):
    faults = tmp_path / "faults.toml"
    faults.write_text(
        'wind = "headwind-0.5"\n'
        "[uplink]\nlatency_ms = 20.0\nduplicate_percent = 50.0\n"
        "[downlink]\nlatency_ms = 20.0\nduplicate_percent = 50.0\n"
        "[mocap]\ndropout_percent = 20.0\ndropout_burst_frames = 2.0\n"
    )
    with MocapStream("udp://127.0.0.1:0") as mocap:
        emu = emulator(
            "--listen", "udp://127.0.0.1:0", "--key", str(key_file), "--lockstep",
            "--faults", str(faults), "--seed", "3",
            "--mocap", f"udp://127.0.0.1:0?peer=127.0.0.1:{mocap.link.local_address[1]}",
        )  # fmt: skip
        assert emu.ready["wind"] == "headwind-0.5"
        client = DeviceClient(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", load_key(key_file))
        with client:
            connect(emu, client, step_ms=45)  # 20 ms up, 20 ms down
            client.send(Heartbeat())
            sequence = client.send(Arm())
            emu.step(client, 35)  # 20 ms up + 20 ms down: not back yet
            assert not [f for f in client.poll(0.1) if isinstance(f.message, Ack)]
            emu.step(client, 10)
            assert isinstance(client.answer_to(sequence), Ack)
            sequence = client.send(Release())
            emu.step(client, 50)
            assert isinstance(client.answer_to(sequence), Ack)
            fly(emu, client, 1.0, CRUISE)
            client.poll(0.2)
            telemetry = client.telemetry()[-1].message
        station = MocapInput()
        received = mocap.pump(station)
    assert isinstance(telemetry, Telemetry)
    assert telemetry.rejected(Reject.REPLAY) > 5  # uplink duplicates, refused by the firmware
    assert client.refused["REPLAY"] > 5  # downlink duplicates, refused by the client
    assert station.frames_missed > 3 and received > 30  # mocap dropouts show as frame gaps
    assert telemetry.thrust_gf == 10.0


def test_bursty_loss_loses_frames_both_ways(emulator, key_file):
    emu = emulator(
        "--listen", "udp://127.0.0.1:0", "--key", str(key_file), "--lockstep",
        "--loss-percent", "30", "--burst-frames", "2", "--seed", "5",
    )  # fmt: skip
    client = DeviceClient(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", load_key(key_file))
    with client:
        connect(emu, client, step_ms=5)
        fly(emu, client, 2.0, None)
        client.poll(0.2)
        received = len(client.telemetry())
    code, summary = emu.stop()
    assert code == 0
    assert summary["uplink_lost"] > 0 and summary["downlink_lost"] > 0
    assert 40 < received < 75  # of 80 telemetry frames in 2 s, about 30 % lost
