"""`--foxglove-port`: the live flight over Foxglove's WebSocket protocol (foxglove-sdk), read by a
real WebSocket client as Foxglove reads it: the advertised channels are the flight log's, with
its schemas, and the messages that arrive validate against them and carry the station's pose."""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import sys

import jsonschema
import numpy as np
import pytest
import websockets
import websockets.sync.client

from station.runtime.flight_log import channel_schemas
from tests.integration.device_client import ROOT
from tests.integration.station_fixtures import live_station, wait_for

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01
"""The protocol's binary opcode for a message: subscription id u32, log time u64, payload."""


async def _listen(url: str, topics: tuple[str, ...], wanted: int) -> tuple[list, dict]:
    """Connect, subscribe to `topics`, and return (advertised channels, topic -> messages) once
    `wanted` messages of each arrived."""
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS) as ws:
        channels: list[dict] = []
        while not channels:
            reply = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if reply["op"] == "advertise":
                channels = reply["channels"]
        by_id = {c["topic"]: c["id"] for c in channels}
        subscriptions = [{"id": i, "channelId": by_id[t]} for i, t in enumerate(topics)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        got: dict[str, list] = {t: [] for t in topics}
        while min(len(v) for v in got.values()) < wanted:
            frame = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                got[topics[sub]].append((log_time, json.loads(frame[13:])))
        return channels, got


def test_foxglove_sees_the_logs_channels_and_the_live_pose():
    with live_station(foxglove_port=0) as (runtime, _vehicle):
        assert runtime.live is not None and runtime.config.log_path is None
        wait_for(runtime, lambda s: s.pose_ned is not None, timeout=20, what="a pose")
        topics = ("/mocap", "/foxglove/tf", "/telemetry")
        url = runtime.live.url
        channels, got = asyncio.run(_listen(url, topics, wanted=20))
        pose_now = np.asarray(runtime.snapshot().pose_ned)
    assert runtime.live is None, "the server stops with the station"
    with pytest.raises(OSError):
        websockets.sync.client.connect(url, open_timeout=2).close()
    schemas = channel_schemas()
    assert {c["topic"] for c in channels} == set(schemas)
    for c in channels:
        name, schema = schemas[c["topic"]]
        assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
        assert c["schemaName"] == name and json.loads(c["schema"]) == schema
    for topic, messages in got.items():
        for _, record in messages:
            jsonschema.validate(record, schemas[topic][1])
    times = [t for t, _ in got["/mocap"]]
    assert times == sorted(times) and times[-1] > times[0], "live log times, in order"
    last = np.asarray(got["/mocap"][-1][1]["p_ned_m"])
    assert np.linalg.norm(last - pose_now[:3]) < 0.05, "the pose the station holds"
    assert any(tf["child_frame_id"] != "arena_ned" for _, tf in got["/foxglove/tf"])


def test_fly_refuses_a_foxglove_port_in_lockstep():
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "fly", "--lockstep", "--foxglove-port", "0"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2
    assert "--foxglove-port needs the real-time flight" in result.stderr
