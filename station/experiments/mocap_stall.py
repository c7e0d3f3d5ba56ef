"""How soon a stalled mocap:// stream is reported, and how long a connect to no server takes.

    python -m station.experiments.mocap_stall [--trials 10] [--json]

Each trial opens the motioncapture library's mock at 100 Hz (station/mocap/library.py), lets it
stream 0.3 s, freezes its worker process (SIGSTOP: a mocap server that stops sending), and polls
`problems` at the station's 40 Hz tick until the stall is reported; the latency is measured from
the arrival of the last frame. Then it connects to Vicon at 127.0.0.1 and OptiTrack at
192.0.2.1 (TEST-NET: nobody there) with timeout=1 and times the refusal. Figures, not a test
(docs/experiments.md, Mocap through the motioncapture library).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import time

from station.common.errors import UserError
from station.common.percentiles import summary
from station.mocap.library import LibraryStream

MOCK = "mocap://mock?body=b&frequency=100&rigid_bodies=b(0,0,0,1,0,0,0)"
TICK_S = 0.025


def stall_latency_s() -> float:
    source = LibraryStream(MOCK)
    try:
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            source.poll()
            time.sleep(TICK_S)
        os.kill(source.worker_pid, signal.SIGSTOP)
        last = None
        while True:
            for sample in source.poll():
                last = sample.receive_time_s
            now = time.monotonic()
            if source.problems(now):
                return now - (last if last is not None else now)
            time.sleep(TICK_S)
    finally:
        os.kill(source.worker_pid, signal.SIGCONT)
        source.close()


def refusal_s(uri: str) -> tuple[float, str]:
    started = time.monotonic()
    try:
        LibraryStream(uri).close()
    except UserError as exc:
        return time.monotonic() - started, str(exc)
    return time.monotonic() - started, "connected?"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    latencies = [stall_latency_s() for _ in range(args.trials)]
    refusals = {
        uri: refusal_s(uri)
        for uri in (
            "mocap://vicon?host=127.0.0.1&body=b&timeout=1",
            "mocap://optitrack?host=192.0.2.1&body=b&timeout=1",
        )
    }
    stall = summary([1000 * v for v in latencies], (0.5, 0.99))
    out = {
        "stall_report_ms": {k: stall[k] for k in ("n", "p50", "max")},
        "no_server": {u: {"s": round(t, 3), "message": m} for u, (t, m) in refusals.items()},
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(
        f"stall reported {stall['p50']:.0f} ms (p50), {stall['max']:.0f} ms (max) after the"
        f" last frame, {stall['n']} trials (stall=0.25 s, 40 Hz polling)"
    )
    for uri, (t, message) in refusals.items():
        print(f"{uri}: refused after {t:.2f} s: {message}")


if __name__ == "__main__":
    main()
