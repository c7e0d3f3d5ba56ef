"""The child process that runs the `motioncapture` library for station/mocap/library.py.

    python -m station.mocap.library_worker        (its parent writes one JSON line on stdin)

The library's `connect` and `waitForNextFrame` are blocking C++ calls; `connect` does not even
release the GIL (Vicon's and OptiTrack's loop until a server answers), so no thread of the
station's process could time it out. Here they block only this process, which the station kills.

stdin: one JSON line {"system": "vicon", "cfg": {...}, "body": "blimp"}; then nothing: when stdin
closes (the station closed it, or died) this process exits. On Linux it also asks the kernel to
kill it when its parent dies (PR_SET_PDEATHSIG): while `connect` holds the GIL no Python code
runs here, not even the stdin watch.

stdout, one JSON line each (monotonic times; CLOCK_MONOTONIC is one clock for every process):
    {"connected": true}                                 connect returned
    {"n": N, "t": s, "p": [x, y, z], "q": [x, y, z, w]} frame N with the body (system axes)
    {"n": N, "t": s, "bodies": ["a", "b"]}              frame N without it: what it had
    {"error": "..."}                                    the library raised; the process ends
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import math
import os
import signal
import sys
import threading
import time
from typing import Any

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def _watch_stdin() -> None:
    sys.stdin.read()
    os._exit(0)


def _say(message: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(message, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def main() -> int:
    _die_with_parent()
    request = json.loads(sys.stdin.readline())
    threading.Thread(target=_watch_stdin, name="worker-stdin", daemon=True).start()
    try:
        import motioncapture  # type: ignore[import-not-found]  # compiled, no stubs

        mc = motioncapture.connect(request["system"], request["cfg"])
    except Exception as exc:  # the library's own words go to the station
        _say({"error": f"{type(exc).__name__}: {exc}"})
        return 1
    _say({"connected": True})
    body = request["body"]
    n = 0
    try:
        while True:
            mc.waitForNextFrame()
            t = time.monotonic()
            n += 1
            bodies = mc.rigidBodies
            rb = bodies.get(body)
            if rb is None:
                _say({"n": n, "t": t, "bodies": sorted(bodies)})
                continue
            p = [float(v) for v in rb.position]
            r = rb.rotation
            q = [float(r.x), float(r.y), float(r.z), float(r.w)]
            if not all(math.isfinite(v) for v in (*p, *q)):
                p, q = [math.nan] * 3, [math.nan] * 4  # the station counts it malformed
            _say({"n": n, "t": t, "p": p, "q": q})
    except BrokenPipeError:
        return 0
    except Exception as exc:
        _say({"error": f"{type(exc).__name__}: {exc}"})
        return 1


if __name__ == "__main__":
    sys.exit(main())
