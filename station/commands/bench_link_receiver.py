"""The receiving process of `rgblimp bench-link` (not a subcommand; started by bench_link).

Protocol over stdin/stdout, one JSON object per line: the parent sends ``{"op": TRANSPORT,
"warmup": w, "count": n, "deadline_s": s}``; this process opens its receiving end, answers
``{"port": p, "key": k}``, collects one-way latencies (its CLOCK_MONOTONIC minus the sender's
timestamp) until w + n frames arrived, 2 s passed without one, or the deadline; it then waits for
``{"op": "result"}`` and answers ``{"latencies_us": [...]}`` without the first w. ``{"op":
"quit"}`` ends it. Errors are answered as ``{"error": "..."}``.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import struct
import sys
import time
from collections.abc import Callable, Iterator

from comms import LinkError, open_link
from firmware_protocol.codec import Codec
from station.commands.bench_link import BENCH_KEY, DEVICE_ID, STAMP

IDLE_LIMIT_S = 2.0
POLL_S = 0.2


def _reply(answer: dict) -> None:
    sys.stdout.write(json.dumps(answer) + "\n")
    sys.stdout.flush()


def _free_tcp_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def _raw_udp() -> Iterator[tuple[dict, Callable[[], float | None]]]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # A kernel receive timeout keeps recvfrom a single blocking syscall, like a tight C loop.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", 0, int(POLL_S * 1e6)))
    sock.bind(("127.0.0.1", 0))

    def one() -> float | None:
        try:
            data = sock.recv(2048)
        except BlockingIOError:
            return None
        return time.monotonic_ns() / 1000 - STAMP.unpack_from(data)[0]

    try:
        yield {"port": sock.getsockname()[1]}, one
    finally:
        sock.close()


def _link_receiver(link) -> Callable[[], float | None]:
    def one() -> float | None:
        frame = link.recv(timeout=POLL_S)
        if frame is None:
            return None
        return time.monotonic_ns() / 1000 - frame.header.timestamp_us

    return one


@contextlib.contextmanager
def _udp_link() -> Iterator[tuple[dict, Callable[[], float | None]]]:
    with open_link("udp://127.0.0.1:0", codec=Codec(DEVICE_ID, key=BENCH_KEY)) as link:
        yield {"port": link.local_address[1]}, _link_receiver(link)


@contextlib.contextmanager
def _zenoh_link() -> Iterator[tuple[dict, Callable[[], float | None]]]:
    key = f"bench{os.getpid()}/1"
    for attempt in range(5):
        port = _free_tcp_port()
        uri = f"zenoh://?key={key}&role=device&listen=tcp/127.0.0.1:{port}"
        try:
            link = open_link(uri, codec=Codec(DEVICE_ID, key=BENCH_KEY), queue_size=1024)
            break
        except LinkError:
            if attempt == 4:
                raise
    with link:
        yield {"port": port, "key": key}, _link_receiver(link)


PHASES = {"raw_udp": _raw_udp, "udp": _udp_link, "zenoh": _zenoh_link}


def _collect(one: Callable[[], float | None], total: int, deadline_s: float) -> list[float]:
    samples: list[float] = []
    end = time.monotonic() + deadline_s
    last = None
    while len(samples) < total and time.monotonic() < end:
        latency = one()
        if latency is not None:
            samples.append(latency)
            last = time.monotonic()
        elif last is not None and time.monotonic() - last > IDLE_LIMIT_S:
            break
    return samples


def serve() -> int:
    for line in sys.stdin:
        request = json.loads(line)
        if request["op"] == "quit":
            _reply({"ok": True})
            return 0
        try:
            with PHASES[request["op"]]() as (ready, one):
                _reply(ready)
                warmup = request["warmup"]
                samples = _collect(one, warmup + request["count"], request["deadline_s"])
                if json.loads(sys.stdin.readline())["op"] != "result":
                    raise ValueError("expected the result request")
                _reply({"latencies_us": samples[warmup:]})
        except (LinkError, KeyError, ValueError) as exc:
            _reply({"error": f"{request.get('op')}: {exc}"})
    return 0


if __name__ == "__main__":
    sys.exit(serve())
