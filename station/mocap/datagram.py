"""A mocap source that reads the mocap datagram from a link and hands out `MocapSample`s.

The datagram (76 bytes; any mocap bridge can send it, the device emulator does) is defined once,
in firmware_protocol/mocap_wire.py, which the emulator writes with. Samples come out in the z-up
convention of station/mocap/adapter.py (`MocapInput.push` converts them to NED), stamped with the
station's clock on arrival, so nothing downstream can tell an emulator from a real system.

Threads: the link's receive thread only enqueues bytes; `read`/`poll`/`pump` run on the caller's.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from comms import Link, open_link
from firmware_protocol import mocap_wire
from station.mocap.adapter import MocapSample
from station.mocap.base import PollingSource

RATE_HZ = 60.0
"""The device emulator's mocap rate (sim_device/mocap.py), the nominal rate of this stream."""


def parse_datagram(data: bytes, receive_time_s: float) -> tuple[int, MocapSample, bool]:
    """(body_id, sample, tracking_valid) of one datagram; ValueError saying what is wrong."""
    d = mocap_wire.decode(data)
    sample = MocapSample(
        frame_number=d.frame_number,
        capture_time_s=d.capture_time_us / 1e6,
        receive_time_s=receive_time_s,
        position_zup_m=d.position_zup_m,
        quaternion_xyzw=d.quaternion_xyzw,
    )
    return d.body_id, sample, d.tracking_valid


class MocapStream(PollingSource):
    """Samples of one rigid body (`body_id`, or any) from the mocap datagrams on `uri`."""

    def __init__(
        self,
        uri: str,
        *,
        body_id: int | None = None,
        clock: Callable[[], float] = time.monotonic,
        queue_size: int = 256,
    ) -> None:
        self.link: Link = open_link(uri, queue_size=queue_size)
        self.body_id = body_id
        self._clock = clock
        self.malformed = 0
        """Datagrams that were not mocap datagrams (wrong size, magic, version, values)."""
        self.untracked = 0
        """Frames in which the mocap system lost the body (tracking_valid false)."""

    @property
    def nominal_rate_hz(self) -> float:
        return RATE_HZ

    def read(self, timeout: float | None = 0.0) -> MocapSample | None:
        """The next sample of our body, waiting up to `timeout` s; None when none came."""
        deadline = None if timeout is None else self._clock() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - self._clock())
            data = self.link.recv(timeout=remaining)
            if data is None:
                return None
            try:
                body, sample, valid = parse_datagram(data, self._clock())
            except ValueError:
                self.malformed += 1
                continue
            if self.body_id is not None and body != self.body_id:
                continue
            if not valid:
                self.untracked += 1
                continue
            return sample

    def close(self) -> None:
        self.link.close()
