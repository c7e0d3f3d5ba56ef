"""The receiving process of `rgblimp bench-link` (not a subcommand; started by bench_link).

Protocol over stdin/stdout, one JSON object per line. ``{"op": "open", "cpu": c,
"zenoh_params": "&k=v...", "udp_receiver": "caller"|"thread", "native": true|false}`` opens
the three receiving ends (a raw UDP socket, a UDP Link read by that receiver and a Zenoh Link
with those extra URI parameters, each Link with a Codec, on the C fast path unless native is
false); the process is pinned to CPU c when c is not null) and
answers ``{"raw_udp": port, "udp": port,
"zenoh": port, "key": k}``. ``{"op": "collect", "total": n, "deadline_s": s}`` answers
``{"collecting": true}`` at once, then one reader thread per transport collects until it has n
frames, 2 s passed without one (after the first), or the deadline. ``{"op": "result"}`` waits for
the readers and answers ``{"samples": {transport: [[index, latency_us], ...]}}`` where index is
the sender's frame number (the header sequence; the second STAMP field for raw UDP) and latency
is this process's CLOCK_MONOTONIC when the reader got the item minus the sender's timestamp.
``{"op": "quit"}`` ends it. Errors are answered as ``{"error": "..."}``.

Every reader is a thread of its own, blocked in the same kind of call a station's control loop
would block in (``recv`` on the socket, ``Link.recv`` on a link), and takes its timestamp right
after that call returns, so the raw and the protocol figures are taken at the same point.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable

from comms import LinkError, open_link
from comms.udp import UdpLink
from firmware_protocol.codec import Codec
from station.experiments.link_bench import (
    BENCH_BOOT_ID,
    BENCH_KEY,
    DEVICE_ID,
    STAMP,
    TRANSPORTS,
)

IDLE_LIMIT_S = 2.0
POLL_S = 0.2

Sample = tuple[int, float]


def _reply(answer: dict) -> None:
    sys.stdout.write(json.dumps(answer) + "\n")
    sys.stdout.flush()


def _free_tcp_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _now_us() -> float:
    return time.monotonic_ns() / 1000


def _raw_reader(sock: socket.socket) -> Callable[[], Sample | None]:
    def one() -> Sample | None:
        try:
            data = sock.recv(2048)
        except (BlockingIOError, TimeoutError):
            return None
        now_us = _now_us()  # first, as for the links: only the receiving call is measured
        stamp_us, index = STAMP.unpack_from(data)
        return index, now_us - stamp_us

    return one


def _link_reader(link) -> Callable[[], Sample | None]:
    def one() -> Sample | None:
        frame = link.recv(timeout=POLL_S)
        now_us = _now_us()
        if frame is None:
            return None
        return frame.header.sequence, now_us - frame.header.timestamp_us

    return one


class Ends(contextlib.ExitStack):
    """The three receiving ends, open together so every transport sees the same process."""

    def __init__(self) -> None:
        super().__init__()
        self.readers: dict[str, Callable[[], Sample | None]] = {}
        self.ready: dict[str, object] = {}

    def open(self, zenoh_params: str, udp_receiver: str, native: bool) -> None:
        sock = self.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        # A kernel receive timeout keeps recv a single blocking syscall, like a tight C loop.
        timeout = struct.pack("ll", 0, int(POLL_S * 1e6))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, timeout)
        sock.bind(("127.0.0.1", 0))
        self.readers["raw_udp"] = _raw_reader(sock)
        self.ready["raw_udp"] = sock.getsockname()[1]
        udp = self.enter_context(
            open_link(
                f"udp://127.0.0.1:0?receiver={udp_receiver}",
                codec=Codec(DEVICE_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID),
                queue_size=1024,
            )
        )
        if not isinstance(udp, UdpLink):
            raise TypeError(f"{udp.uri!r} is not a UDP link")
        self.readers["udp"] = _link_reader(udp)
        self.ready["udp"] = udp.local_address[1]
        key = f"bench{os.getpid()}/1"
        for attempt in range(5):
            port = _free_tcp_port()
            uri = f"zenoh://?key={key}&role=device&listen=tcp/127.0.0.1:{port}{zenoh_params}"
            try:
                codec = Codec(DEVICE_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID)
                link = open_link(uri, codec=codec, queue_size=1024)
                break
            except LinkError:
                if attempt == 4:
                    raise
        self.enter_context(link)
        self.readers["zenoh"] = _link_reader(link)
        self.ready.update(zenoh=port, key=key)


def _collect(one: Callable[[], Sample | None], total: int, end_s: float, out: list) -> None:
    last = None
    while len(out) < total and time.monotonic() < end_s:
        sample = one()
        if sample is not None:
            out.append(sample)
            last = time.monotonic()
        elif last is not None and time.monotonic() - last > IDLE_LIMIT_S:
            break


def serve() -> int:
    with Ends() as ends:
        threads: list[threading.Thread] = []
        samples: dict[str, list[Sample]] = {}
        for line in sys.stdin:
            request = json.loads(line)
            op = request.get("op")
            try:
                if op == "quit":
                    _reply({"ok": True})
                    return 0
                if op == "open":
                    if request.get("cpu") is not None:
                        os.sched_setaffinity(0, {request["cpu"]})
                    ends.open(
                        request.get("zenoh_params", ""),
                        request["udp_receiver"],
                        request.get("native", True),
                    )
                    _reply(ends.ready)
                elif op == "collect":
                    end_s = time.monotonic() + request["deadline_s"]
                    samples = {transport: [] for transport in TRANSPORTS}
                    threads = [
                        threading.Thread(
                            target=_collect,
                            args=(ends.readers[t], request["total"], end_s, samples[t]),
                            name=f"bench-reader {t}",
                        )
                        for t in TRANSPORTS
                    ]
                    for thread in threads:
                        thread.start()
                    _reply({"collecting": True})
                elif op == "result":
                    for thread in threads:
                        thread.join()
                    _reply({"samples": samples})
                else:
                    raise ValueError(f"unknown op {op!r}")
            except (LinkError, KeyError, ValueError, OSError) as exc:
                _reply({"error": f"{op}: {exc}"})
    return 0


if __name__ == "__main__":
    sys.exit(serve())
