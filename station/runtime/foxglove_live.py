"""The live flight for Foxglove: `--foxglove-port N` serves what the flight log writes, as it is
written, over Foxglove's WebSocket protocol (foxglove-sdk, `pip install '.[foxglove]'`).

Foxglove (app.foxglove.dev or the desktop app: Open connection → Foxglove WebSocket →
ws://HOST:N) then shows the flight live in the same 3D and Plot panels that open its log
afterwards: the same channels with the same schemas (station/runtime/flight_log.py,
`channel_schemas`: the station's JSON records and Foxglove's well-known scene messages), the
same bytes, the same log times. The flight log hands every message to `publish` (its `sink`);
with no `--log` the runtime keeps a log that writes to the null device, so what is served is
derived the one way it is logged.

Threads: `publish` is called on the control loop's thread and only queues the message (the SDK
sends it on its own threads, and drops a slow client's oldest messages rather than wait); with
no client connected it costs a check.
"""

from __future__ import annotations

import json
from typing import Any

from station.common.errors import UserError


class FoxgloveLive:
    """A Foxglove WebSocket server on `host`:`port` (0: any free port) with one channel per
    flight-log topic (`schemas`: topic -> (schema name, JSON schema))."""

    def __init__(self, port: int, schemas: dict[str, tuple[str, dict[str, Any]]],
                 host: str = "127.0.0.1") -> None:  # fmt: skip
        try:
            import foxglove
        except ImportError:
            raise UserError(
                "--foxglove-port needs the Foxglove SDK: pip install '.[foxglove]'"
                " (or pip install foxglove-sdk)"
            ) from None
        if not 0 <= port <= 65535:
            raise UserError(f"--foxglove-port {port}: expected 0..65535")
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="rgblimp station", host=host, port=port, context=self._context
            )
        except Exception as exc:  # the SDK raises its own error types for a port in use
            raise UserError(f"--foxglove-port {port}: the server did not start ({exc})") from None
        self.port: int = self._server.port
        self.url = f"ws://{host}:{self.port}"
        self._channels = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                ),
                message_encoding="json",
                context=self._context,
            )
            for topic, (name, schema) in schemas.items()
        }
        self.published = 0

    def publish(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """One flight-log message (its JSON bytes and log time) to every connected client."""
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(data, log_time=log_time_ns)
            self.published += 1

    def stop(self) -> None:
        for channel in self._channels.values():
            channel.close()
        self._server.stop()
