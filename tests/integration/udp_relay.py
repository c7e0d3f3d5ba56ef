"""A UDP relay between the station and a device that loses the frames a test names: a radio that
drops exactly what the test wants lost, on real sockets on 127.0.0.1.

    with UdpRelay(device_port, drop_up=lambda data: ...) as relay:
        station_uri = relay.station_uri   # the station sends here; the relay forwards

It reads only the plaintext header (the message id is byte 4, FIRMWARE.md, Framing), so it needs
no key: it is what anyone on the radio path can do. `dropped_up` and `dropped_down` count what it
lost. One thread, stopped and its sockets closed on exit.
"""

from __future__ import annotations

import select
import socket
import threading
from collections.abc import Callable

MSG_ID_OFFSET = 4

Drop = Callable[[bytes], bool]


def msg_id(data: bytes) -> int:
    return data[MSG_ID_OFFSET] if len(data) > MSG_ID_OFFSET else -1


class UdpRelay:
    """See the module docstring."""

    def __init__(self, device_port: int, drop_up: Drop | None = None,
                 drop_down: Drop | None = None) -> None:  # fmt: skip
        self.device = ("127.0.0.1", device_port)
        self.drop_up = drop_up or (lambda data: False)
        self.drop_down = drop_down or (lambda data: False)
        self.station_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.station_side.bind(("127.0.0.1", 0))
        self.device_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.device_side.bind(("127.0.0.1", 0))
        self.station: tuple[str, int] | None = None
        self.dropped_up = self.dropped_down = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp-relay", daemon=True)
        self._thread.start()

    @property
    def station_uri(self) -> str:
        """The device URI a station uses to talk through the relay."""
        return f"udp://127.0.0.1:0?peer=127.0.0.1:{self.station_side.getsockname()[1]}"

    def _run(self) -> None:
        sockets = [self.station_side, self.device_side]
        while not self._stop.is_set():
            readable, _, _ = select.select(sockets, [], [], 0.05)
            for sock in readable:
                data, sender = sock.recvfrom(4096)
                if sock is self.station_side:
                    self.station = sender
                    if self.drop_up(data):
                        self.dropped_up += 1
                    else:
                        self.device_side.sendto(data, self.device)
                elif self.station is not None:
                    if self.drop_down(data):
                        self.dropped_down += 1
                    else:
                        self.station_side.sendto(data, self.station)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.station_side.close()
        self.device_side.close()

    def __enter__(self) -> UdpRelay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
