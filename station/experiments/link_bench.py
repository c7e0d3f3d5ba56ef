"""Codec throughput and one-way setpoint latency over UDP and Zenoh (`rgblimp bench-link`).

What is measured, all in one run so the figures compare on the same (possibly busy) machine:
    * encode_per_s / decode_per_s: signed Setpoint frames through `firmware_protocol.Codec` in a
      tight loop (warm caches: the best case).
    * encode_paced_p50_us / decode_paced_p50_us: one encode, one decode right after a sleep of
      `--interval-us`, as on the latency path (cold caches; several times the tight-loop cost).
    * raw_udp: the baseline: a plain ``sendto`` of a datagram as long as a signed Setpoint frame
      (its first bytes: the send time and the frame number), read by a plain ``recv``.
    * udp / zenoh: a signed Setpoint encoded by a Codec, sent through a `comms` Link, received
      and decoded (CRC, tag, replay window) by the other Link and returned by the reader's
      ``Link.recv``. UDP links are read as `--udp-receiver` says: ``caller`` (default, as the
      station reads its device link: ``Link.recv`` reads the socket in the reader's thread) or
      ``thread`` (the link's receive thread decodes and hands the frame over through the Link's
      queue). Zenoh links always have their receive thread.

One-way latency. The receiver is another process (`station.experiments.link_bench_receiver`,
started by this command) with its three receiving ends open at once and one reader thread per
transport. The sender (this process) also has its three sending ends open at once, and sends
one frame every `--interval-us` (sleeping in between, as a control loop does) in `--rounds`
rounds, each a run of raw frames, then of udp, then of zenoh frames. So every transport has the
same pacing and the same process layout (all ends are open throughout), and a change of load
from other processes during the run hits all three alike. The send time is
CLOCK_MONOTONIC in microseconds read just before the work the path needs (raw: packing the
datagram; udp/zenoh: encoding), carried in the datagram (raw) or the header's timestamp_us;
the receiver subtracts it from its own CLOCK_MONOTONIC read just after its reader's blocking
call returns. Both processes read the same clock on Linux. The first `--warmup` frames of
each transport (by frame number) are not counted. `--pin` puts the whole receiving process (its
receive threads, Zenoh's threads and the readers) on one CPU, the second this process may use,
as a station would pin its control process: the receive thread then hands each frame to a
reader on the CPU it has just left idle. On a busy machine that trades a slower raw baseline
(its reader can no longer move to a free CPU) for faster, steadier link paths.

JSON (`--json`, one document; keys may be added, never renamed):
    {"raw_udp": L, "udp": L, "zenoh": L, "encode_per_s": x, "decode_per_s": x, ...}
    L = {"p50_us", "p99_us", "n", "mean_us", "max_us", "lost"}
    also: frame_bytes, interval_us, encode_paced_p50_us / decode_paced_p50_us,
    udp_added_p50_us / zenoh_added_p50_us (p50 minus raw_udp's), udp_p50_ratio /
    zenoh_p50_ratio (p50 over raw_udp's), rounds, pinned, zenoh_params, udp_receiver,
    codec ("c": the C fast path of firmware_protocol.native, as the station runs where it is
    built; "python": without it, `--codec python` or not built) and codec_detail (why),
    loadavg_start / loadavg_end ([1, 5, 15] minute load averages, `os.getloadavg`, before and
    after the run: how busy the machine was), cpus (CPUs this process may use)
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import socket
import struct
import subprocess
import sys
import time
from typing import Any

from comms import LinkError, open_link
from firmware_protocol import native as native_codec
from firmware_protocol.codec import Codec
from firmware_protocol.messages import Setpoint
from station.common.errors import UserError
from station.common.percentiles import summary

TRANSPORTS = ("raw_udp", "udp", "zenoh")
BENCH_KEY = bytes(range(32))  # a fixed bench-only key: the figures need a signed frame, not secrecy
BENCH_BOOT_ID = 0x0BE7C4ED  # both ends speak this boot's session, as a station and device do
SETPOINT = Setpoint(thrust_gf=12.5, delta_x_mm=-3.25, delta_y_mm=4.5, valid_for_ms=250)
STATION_ID, DEVICE_ID = 1, 2
STAMP = struct.Struct("<QI")  # raw UDP: the send time in us and the frame number, then padding


def now_us() -> int:
    return time.monotonic_ns() // 1000


def summarize(latencies_us: list[float], expected: int) -> dict[str, Any]:
    """The L entry of the report (None where nothing arrived: JSON has no NaN)."""
    if not latencies_us:
        return {"p50_us": None, "p99_us": None, "n": 0, "mean_us": None, "max_us": None,
                "lost": expected}  # fmt: skip
    s = summary(latencies_us, (0.5, 0.99))
    return {
        "p50_us": s["p50"],
        "p99_us": s["p99"],
        "n": s["n"],
        "mean_us": s["mean"],
        "max_us": s["max"],
        "lost": expected - s["n"],
    }


def codec_rates(iterations: int, native: bool) -> tuple[float, float, int]:
    """(encode_per_s, decode_per_s, frame_bytes) of signed Setpoints."""
    encoder = Codec(STATION_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID)
    start = time.perf_counter()
    frames = [encoder.encode(SETPOINT, timestamp_us=i) for i in range(iterations)]
    encode_s = time.perf_counter() - start
    decoder = Codec(DEVICE_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID)
    start = time.perf_counter()
    for frame in frames:
        decoder.decode(frame)
    decode_s = time.perf_counter() - start
    return iterations / encode_s, iterations / decode_s, len(frames[0])


def codec_paced_us(samples: int, interval_us: int, native: bool) -> tuple[float, float]:
    """p50 cost in us of one encode and one decode when called at the latency pacing.

    A call after a sleep runs with cold caches and costs several times the tight-loop figure;
    this is the share of the link latency the codec itself explains.
    """
    encoder = Codec(STATION_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID)
    decoder = Codec(DEVICE_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID)
    encode_ns, decode_ns = [], []
    frame = b""
    # Encode and decode in alternate slots, so each call comes right after a sleep.
    for i in _paced(range(2 * samples), interval_us):
        start = time.perf_counter_ns()
        if i % 2 == 0:
            frame = encoder.encode(SETPOINT, timestamp_us=i)
            encode_ns.append(time.perf_counter_ns() - start)
        else:
            decoder.decode(frame)
            decode_ns.append(time.perf_counter_ns() - start)
    return (
        summary(encode_ns, (0.5,))["p50"] / 1000,
        summary(decode_ns, (0.5,))["p50"] / 1000,
    )


class Receiver:
    """The receiving process, driven by one JSON line per phase over its stdin/stdout."""

    def __init__(self) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "station.experiments.link_bench_receiver"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip

    def ask(self, request: dict, timeout_s: float) -> dict:
        stdin, stdout = self.proc.stdin, self.proc.stdout
        if stdin is None or stdout is None:
            raise RuntimeError("bench-link: the receiver process was started without its pipes")
        stdin.write(json.dumps(request) + "\n")
        stdin.flush()
        readable, _, _ = select.select([stdout], [], [], timeout_s)
        line = stdout.readline() if readable else ""
        if not line:
            raise UserError(f"bench-link: the receiver process gave no answer to {request['op']}")
        answer = json.loads(line)
        if "error" in answer:
            raise UserError(f"bench-link: receiver: {answer['error']}")
        return answer

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(UserError, OSError, ValueError):
                self.ask({"op": "quit"}, 5.0)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _schedule(total: int, rounds: int) -> list[tuple[str, int]]:
    """(transport, frame number) in sending order: `rounds` rounds, each giving every transport
    its next run of frames in turn (so a change of machine load hits all transports alike)."""
    order = []
    for r in range(rounds):
        start, stop = total * r // rounds, total * (r + 1) // rounds
        for transport in TRANSPORTS:
            order += [(transport, index) for index in range(start, stop)]
    return order


def _paced(items, interval_us: int):
    """Yield the items one per slot, sleeping between slots (idle like a control loop)."""
    next_ns = time.monotonic_ns()
    for item in items:
        delay_ns = next_ns - time.monotonic_ns()
        if delay_ns > 0:
            time.sleep(delay_ns / 1e9)
        yield item
        next_ns += interval_us * 1000


class Senders(contextlib.ExitStack):
    """The three sending ends, open together (see the module docstring)."""

    def __init__(
        self, ready: dict, frame_bytes: int, zenoh_params: str, udp_receiver: str, native: bool
    ) -> None:
        super().__init__()
        self._raw = self.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        self._raw_to = ("127.0.0.1", ready["raw_udp"])
        self._padding = bytes(frame_bytes - STAMP.size)
        uris = {
            "udp": f"udp://127.0.0.1:0?peer=127.0.0.1:{ready['udp']}&receiver={udp_receiver}",
            "zenoh": f"zenoh://tcp/127.0.0.1:{ready['zenoh']}?key={ready['key']}{zenoh_params}",
        }
        self._links = {}
        for transport, uri in uris.items():
            codec = Codec(STATION_ID, key=BENCH_KEY, native=native, boot_id=BENCH_BOOT_ID)
            link = self.enter_context(open_link(uri, codec=codec))
            wait_matched = getattr(link, "wait_matched", None)
            if wait_matched is not None and not wait_matched(10.0):
                raise UserError(f"bench-link: no subscriber matched on {uri} within 10 s")
            self._links[transport] = (link.send, codec.encode)

    def send(self, transport: str, index: int) -> None:
        if transport == "raw_udp":
            self._raw.sendto(STAMP.pack(now_us(), index) + self._padding, self._raw_to)
        else:
            send, encode = self._links[transport]
            send(encode(SETPOINT, timestamp_us=now_us()))


def measure(
    args: argparse.Namespace, frame_bytes: int, receiver_cpu: int | None = None
) -> dict[str, dict[str, Any]]:
    total = args.warmup + args.count
    deadline_s = 10.0 + len(TRANSPORTS) * total * args.interval_us / 1e6 * 2
    receiver = Receiver()
    try:
        zenoh_params = f"&{args.zenoh_params}" if args.zenoh_params else ""
        request = {
            "op": "open",
            "cpu": receiver_cpu,
            "zenoh_params": zenoh_params,
            "udp_receiver": args.udp_receiver,
            "native": args.codec == "auto",
        }
        ready = receiver.ask(request, 30.0)
        native = args.codec == "auto"
        with Senders(ready, frame_bytes, zenoh_params, args.udp_receiver, native) as senders:
            receiver.ask({"op": "collect", "total": total, "deadline_s": deadline_s}, 10.0)
            for transport, index in _paced(_schedule(total, args.rounds), args.interval_us):
                senders.send(transport, index)
            done = receiver.ask({"op": "result"}, deadline_s + 10.0)
    except LinkError as exc:
        raise UserError(f"bench-link: {exc}") from None
    finally:
        receiver.close()
    results = {}
    for transport in TRANSPORTS:
        kept = [latency for index, latency in done["samples"][transport] if index >= args.warmup]
        results[transport] = summarize(kept, args.count)
    return results


def link_bench(args: argparse.Namespace) -> dict[str, Any]:
    """The whole report (the options as `rgblimp bench-link` parses them)."""
    for name in ("count", "interval_us", "rounds"):
        if getattr(args, name) < 1:
            raise UserError(f"bench-link: --{name.replace('_', '-')} must be at least 1")
    if args.warmup < 0:
        raise UserError("bench-link: --warmup must not be negative")
    cpus = sorted(os.sched_getaffinity(0))
    receiver_cpu = None
    if args.pin:
        if len(cpus) < 2:
            raise UserError("bench-link: --pin needs at least 2 CPUs (one left to the sender)")
        receiver_cpu = cpus[1]
    loadavg_start = list(os.getloadavg())
    native = args.codec == "auto"
    encode_per_s, decode_per_s, frame_bytes = codec_rates(max(2000, 10 * args.count), native)
    encode_paced_us, decode_paced_us = codec_paced_us(
        min(args.count, 500), args.interval_us, native
    )
    report: dict[str, Any] = measure(args, frame_bytes, receiver_cpu)
    report.update(
        encode_per_s=encode_per_s,
        decode_per_s=decode_per_s,
        encode_paced_p50_us=encode_paced_us,
        decode_paced_p50_us=decode_paced_us,
        frame_bytes=frame_bytes,
        interval_us=args.interval_us,
        pinned=args.pin,
        rounds=args.rounds,
        zenoh_params=args.zenoh_params,
        udp_receiver=args.udp_receiver,
        codec="c" if native and native_codec.status()[0] == "c" else "python",
        codec_detail=native_codec.status()[1] if native else "--codec python",
        loadavg_start=loadavg_start,
        loadavg_end=list(os.getloadavg()),
        cpus=len(cpus),
    )
    raw_p50 = report["raw_udp"]["p50_us"]
    for transport in ("udp", "zenoh"):
        p50 = report[transport]["p50_us"]
        if p50 is not None and raw_p50 is not None:
            report[f"{transport}_added_p50_us"] = p50 - raw_p50
            report[f"{transport}_p50_ratio"] = p50 / raw_p50
    return report
