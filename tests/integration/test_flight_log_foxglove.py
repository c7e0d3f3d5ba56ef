"""The flight log as the field's tools read it: Foxglove's schemas, JSON Schemas that its
messages satisfy, compressed chunks, and a killed station's log readable to within a second.

A lockstep MHE-MPC flight in a crosswind writes the log; the `mcap` package's indexed reader opens
it as Foxglove would, and `jsonschema` checks every message against its channel's schema. The
killed station is a real `rgblimp station --auto` process flying the emulated vehicle, SIGKILLed
mid-flight; the log's own times (station wall clock) are compared with the kill's, taken on the
same clock.
"""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import time

import jsonschema
import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from scipy.spatial.transform import Rotation

from firmware_protocol.keys import write_key
from station.flight.catalogue import make_pair
from station.params.arena import paper_arena
from station.params.vehicle import load_vehicle
from station.runtime.flight_log import read_log
from station.simulation.emulated_vehicle import EmulatedVehicle
from station.simulation.lockstep import FlightSettings, run_flight
from tests.integration.device_client import ROOT

FOXGLOVE = {
    "/foxglove/tf": "foxglove.FrameTransform",
    "/foxglove/arena": "foxglove.SceneUpdate",
    "/foxglove/plan": "foxglove.SceneUpdate",
    "/foxglove/wind": "foxglove.SceneUpdate",
}


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "crosswind.mcap"
    params = load_vehicle("rgblimp-q")
    estimator, controller = make_pair("mhe-mpc", params)
    estimator.setup()
    controller.setup()
    settings = FlightSettings(wind="crosswind-1.0", time_limit_s=4.0)
    run_flight(params, estimator, controller, settings, log_path=path)
    return path


def _messages(path):
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        messages = [(ch.topic, json.loads(m.data)) for _, ch, m in reader.iter_messages()]
    return summary, messages


def test_the_log_has_foxglove_schemas_and_every_message_validates(flight_log):
    summary, messages = _messages(flight_log)
    schemas = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    for topic, name in FOXGLOVE.items():
        assert schemas[topic].name == name and schemas[topic].encoding == "jsonschema"
    assert all(ch.message_encoding == "json" for ch in summary.channels.values())
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    validators = {
        topic: jsonschema.Draft202012Validator(json.loads(schema.data))
        for topic, schema in schemas.items()
    }
    for validator in validators.values():
        validator.check_schema(validator.schema)
    seen = set()
    for topic, message in messages:
        validators[topic].validate(message)
        seen.add(topic)
    assert seen >= {"/mocap", "/estimate", "/command", "/truth", "/events", *FOXGLOVE}
    # A real schema names its fields: /estimate's x is described slice by slice.
    estimate = json.loads(schemas["/estimate"].data)
    assert {"p_ned_m", "euler_rad", "v_body_mps", "omega_body_radps"} <= set(estimate["required"])


def test_a_message_that_breaks_its_schema_is_refused(flight_log):
    summary, messages = _messages(flight_log)
    tf = next(s for s in summary.schemas.values() if s.name == "foxglove.FrameTransform")
    message = next(m for topic, m in messages if topic == "/foxglove/tf")
    del message["rotation"]["w"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(message, json.loads(tf.data))


def test_the_frames_put_the_vehicle_where_mocap_saw_it(flight_log):
    records = read_log(flight_log)
    for estimate in records["/estimate"]:
        x = estimate["x"]
        assert estimate["p_ned_m"] == x[0:3] and estimate["omega_body_radps"] == x[9:12]
    tfs = records["/foxglove/tf"]
    world = [tf for tf in tfs if tf["child_frame_id"] == "arena_ned"]
    assert world and all(tf["parent_frame_id"] == "world" for tf in world)
    # world is z up: NED turned 180° about x, so NED down is world -z.
    q = world[0]["rotation"]
    down = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).apply([0, 0, 1])
    np.testing.assert_allclose(down, [0, 0, -1], atol=1e-12)
    bodies = [tf for tf in tfs if tf["child_frame_id"] == "body"]
    poses = [r["pose_ned"] for r in records["/mocap"] if r["pose_ned"] is not None]
    assert len(bodies) == len(poses) > 50
    for tf, pose in zip(bodies, poses, strict=True):
        assert tf["parent_frame_id"] == "arena_ned"
        t = tf["translation"]
        np.testing.assert_allclose([t["x"], t["y"], t["z"]], pose[:3], atol=1e-4)
        r = tf["rotation"]
        zyx = Rotation.from_quat([r["x"], r["y"], r["z"], r["w"]]).as_euler("ZYX")
        np.testing.assert_allclose(zyx[::-1], pose[3:6], atol=1e-5)


def test_the_scene_draws_the_arena_the_plan_and_the_wind(flight_log):
    records = read_log(flight_log)
    arena = paper_arena()
    walls = records["/foxglove/arena"][-1]["entities"]
    cubes = next(e for e in walls if e["id"] == "walls")["cubes"]
    assert sorted(c["pose"]["position"]["y"] for c in cubes) == [-2.0, 2.0]
    assert all(c["size"]["x"] == arena.limits.length_m for c in cubes)
    plans = records["/foxglove/plan"]
    assert plans, "the MPC's predicted path is drawn"
    line = plans[-1]["entities"][0]["lines"][0]["points"]
    assert len(line) > 5 and line[-1]["x"] > line[0]["x"], "the plan runs ahead along +x"
    arrows = [e for u in records["/foxglove/wind"] for e in u["entities"]]
    hats = [e for e in arrows if e["id"].startswith("wind-hat")]
    trues = [e for e in arrows if e["id"].startswith("wind-true")]
    assert hats and trues, "the estimate and the emulator's true wind, along the path"
    xs = [e["arrows"][0]["pose"]["position"]["x"] for e in hats]
    assert xs == sorted(xs) and xs[-1] - xs[0] > 1.0, "a row of arrows along the path"


def _in_flight(log, after_s: float) -> bool:
    """The log shows a setpoint sent more than `after_s` after the release."""
    return log.exists() and any(
        r.get("t_flight_s", 0.0) > after_s for r in read_log(log)["/command"]
    )


def test_a_killed_station_loses_at_most_the_last_second(tmp_path):
    log = tmp_path / "killed.mcap"
    with EmulatedVehicle() as vehicle:
        write_key(tmp_path / "vehicle.key", vehicle.key)
        links = ["--device", vehicle.device_uri, "--mocap", vehicle.mocap_uri,
                 "--truth", vehicle.truth_uri, "--key", str(tmp_path / "vehicle.key")]  # fmt: skip
        flags = ["--controller", "pid", "--no-dashboard", "--auto", "--log", str(log)]
        command = [sys.executable, "-m", "station.cli", "station", *links, *flags]
        proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not _in_flight(log, 2.0):
                time.sleep(0.1)
            # The poll sees a chunk just written; killing later than a second after it puts
            # the kill where only chunks written since (every half second) can save the tail.
            time.sleep(1.5)
            kill_ns = time.time_ns()
            proc.send_signal(signal.SIGKILL)  # mid-flight: no chance to close the log
        finally:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    last_ns = 0
    # The cut chunk at the end stops the reader.
    with open(log, "rb") as handle, contextlib.suppress(McapError, EOFError, ValueError):
        for record in StreamReader(handle).records:
            if isinstance(record, Message):
                last_ns = max(last_ns, record.log_time)
    records = read_log(log)
    assert records["/command"][-1]["t_flight_s"] > 2.0, "killed in flight"
    assert 0 < kill_ns - last_ns < 1_000_000_000, "at most the last second lost"
