"""Child process for the two-process link tests: echo every datagram back over a link.

Run as ``python link_echo_child.py URI [--codec SENDER_ID]``. Prints ``ready <port>`` (the bound
UDP port, or 0 for Zenoh) once the link is open, echoes each item (re-encoding frames as its own
sender when --codec is given), stops on ``b"quit"`` (with --codec: an `Abort` frame) or after 15 s
of silence, prints a JSON line of its link statistics and exits 0.
"""

from __future__ import annotations

import json
import sys
import time

from comms import open_link

SILENCE_LIMIT_S = 15.0


def main(argv: list[str]) -> int:
    uri = argv[0]
    codec = None
    if "--codec" in argv:
        from firmware_protocol.codec import Codec

        codec = Codec(int(argv[argv.index("--codec") + 1]))
    with open_link(uri, codec=codec, queue_size=1024) as link:
        port = getattr(link, "local_address", ("", 0))[1]
        print(f"ready {port}", flush=True)
        last = time.monotonic()
        while time.monotonic() - last < SILENCE_LIMIT_S:
            item = link.recv(timeout=0.5)
            if item is None:
                continue
            last = time.monotonic()
            if item == b"quit" or type(getattr(item, "message", None)).__name__ == "Abort":
                break
            if codec is None:
                link.send(item)
            else:
                link.send(codec.encode(item.message, timestamp_us=item.header.timestamp_us))
        print(json.dumps(link.stats.snapshot().to_dict()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
