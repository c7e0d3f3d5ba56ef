"""Zenoh transport: one session with explicit endpoints, a publisher and a ring-channel subscriber.

The session is configured from a `ZenohSpec` (see `comms.uri`): mode, listen/connect endpoints,
multicast scouting off unless asked. The station publishes ``<key>/cmd`` and subscribes
``<key>/telemetry``; the device the reverse.

Threads: the subscriber uses a Zenoh `RingChannel` (Zenoh's own threads push into it and drop the
oldest sample when it is full, never blocking the network), and our receive thread blocks in the
channel's ``recv()``. No Python callback is registered with Zenoh, so nothing of ours runs on
Zenoh's threads. `close` undeclares the subscriber, which makes ``recv()`` raise and the thread
end, then closes the session (a session left open can keep a process from exiting).

Zenoh detects a frozen peer only after its lease expires (seconds), so liveness is judged by our own
deadlines on heartbeats and frame age (`LinkStats.last_frame_age_s`), never by the session.

`open_router` starts a session in router mode for machines without ``zenohd``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from typing import Any

import zenoh

from comms.errors import LinkOpenError, LinkSendError
from comms.link import Link
from comms.uri import ZenohSpec


def session_config(
    mode: str,
    listen: Sequence[str],
    connect: Sequence[str],
    *,
    multicast: bool = False,
    connect_timeout_ms: int = 2000,
    retry: bool = False,
    lowlatency: bool = False,
    shared_memory: bool = True,
) -> zenoh.Config:
    """A Zenoh config with exactly these endpoints and no scouting surprises.

    `lowlatency` selects Zenoh's LowLatency unicast transport (the sending thread writes to the
    link; no transmit queue, no batching; requires QoS off); `shared_memory` False turns Zenoh's
    shared-memory transport off. The defaults are Zenoh's own (what a router wants).
    """
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    if lowlatency:
        config.insert_json5("transport/unicast/lowlatency", "true")
        config.insert_json5("transport/unicast/qos/enabled", "false")
    if not shared_memory:
        config.insert_json5("transport/shared_memory/enabled", "false")
    if connect and not retry:
        # Fail open() when no connect endpoint answers in time instead of retrying forever.
        config.insert_json5("connect/timeout_ms", json.dumps(connect_timeout_ms))
        config.insert_json5("connect/exit_on_failure", "true")
    return config


def open_session(config: zenoh.Config, what: str) -> zenoh.Session:
    """`zenoh.open`, with its errors turned into a `LinkOpenError` naming `what`."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise LinkOpenError(f"{what}: cannot open the Zenoh session: {exc}") from exc


def open_router(listen: Sequence[str], connect: Sequence[str] = ()) -> zenoh.Session:
    """A Zenoh session in router mode listening on `listen`; the caller must `close()` it."""
    if not listen:
        raise LinkOpenError("zenoh router: at least one listen endpoint is needed")
    config = session_config("router", listen, connect, retry=True)
    return open_session(config, f"zenoh router on {', '.join(listen)}")


class ZenohLink(Link):
    """A `Link` over a Zenoh session (see the module docstring)."""

    def __init__(self, spec: ZenohSpec, **options: Any) -> None:
        super().__init__(spec.uri, **options)
        self.spec = spec
        config = session_config(
            spec.mode,
            spec.listen,
            spec.connect,
            multicast=spec.multicast,
            connect_timeout_ms=spec.connect_timeout_ms,
            retry=spec.retry,
            lowlatency=spec.lowlatency,
            shared_memory=spec.shared_memory,
        )
        self._session = open_session(config, f"link {spec.uri!r}")
        self._publisher = None
        self._subscriber = None
        try:
            if spec.tx_key is not None:
                self._publisher = self._session.declare_publisher(
                    spec.tx_key,
                    express=spec.express,
                    congestion_control=(
                        zenoh.CongestionControl.BLOCK
                        if spec.congestion == "block"
                        else zenoh.CongestionControl.DROP
                    ),
                )
            if spec.rx_key is not None:
                self._subscriber = self._session.declare_subscriber(
                    spec.rx_key, zenoh.handlers.RingChannel(spec.ring_capacity)
                )
                # Blocking on the Handler (not the Subscriber) lets close() undeclare the
                # subscriber while the receive thread waits.
                self._channel = self._subscriber.handler
        except zenoh.ZError as exc:
            self._session.close()
            raise LinkOpenError(f"link {spec.uri!r}: cannot declare keys: {exc}") from exc
        self._start()

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def matched(self) -> bool:
        """Whether a subscriber somewhere matches our publisher's key (routing has converged)."""
        if self._publisher is None:
            return False
        status = self._publisher.matching_status
        # zenoh-python 1.x returns a MatchingStatus (its stub says bool; accept both).
        return bool(getattr(status, "matching", status))

    def wait_matched(self, timeout: float) -> bool:
        """Wait up to `timeout` s for a matching subscriber; frames published before are lost."""
        deadline = time.monotonic() + timeout
        while not self.matched():
            if time.monotonic() >= deadline or self.closed:
                return False
            time.sleep(0.01)
        return True

    def _send(self, data: bytes) -> None:
        if self._publisher is None:
            raise LinkSendError(f"link {self.uri!r} has no tx key; it only receives")
        try:
            self._publisher.put(data)
        except zenoh.ZError as exc:
            raise LinkSendError(f"link {self.uri!r}: publishing failed: {exc}") from exc

    def _receive_loop(self) -> None:
        if self._subscriber is None:
            return
        recv, deliver, closed = self._channel.recv, self._deliver, self._closed.is_set
        while not closed():
            try:
                sample = recv()
            except zenoh.ZError:
                # The channel closed: the subscriber was undeclared or the session closed.
                return
            # No sender: the key expression is fixed per link and frames name their sender.
            deliver(sample.payload.to_bytes())

    def _shutdown(self) -> None:
        try:
            if self._subscriber is not None:
                self._subscriber.undeclare()
            if self._thread is not None:
                self._thread.join(1.0)
            if self._publisher is not None:
                self._publisher.undeclare()
        finally:
            self._session.close()
