"""A mocap source that reads the mocap datagram from a link and hands out `MocapSample`s.

The datagram (76 bytes, little-endian; any mocap bridge can send it, the device emulator does):

    magic b"RGMC" | version u8 = 1 | flags u8 (bit 0 tracking valid) | body_id u16 |
    frame_number u32 | capture_time_us u64 (mocap clock) | position_zup_m 3 × f64 |
    quaternion_xyzw 4 × f64

It is the layout of sim_device/mocap_wire.py, mirrored here because the station may not import
sim_device; tests/unit/test_mocap_wire.py checks the two agree. Samples come out in the z-up
convention of station/mocap/adapter.py (`MocapInput.push` converts them to NED), stamped with the
station's clock on arrival, so nothing downstream can tell an emulator from a real system.

Threads: the link's receive thread only enqueues bytes; `read`/`poll`/`pump` run on the caller's.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable

from comms import Link, open_link
from station.mocap.adapter import MocapInput, MocapSample

MAGIC = b"RGMC"
VERSION = 1
FLAG_TRACKING_VALID = 0x01
LAYOUT = struct.Struct("<4sBBHIQ3d4d")


def parse_datagram(data: bytes, receive_time_s: float) -> tuple[int, MocapSample, bool]:
    """(body_id, sample, tracking_valid) of one datagram; ValueError saying what is wrong."""
    if len(data) != LAYOUT.size:
        raise ValueError(f"mocap datagram of {len(data)} bytes, expected {LAYOUT.size}")
    magic, version, flags, body_id, frame, t_us, *values = LAYOUT.unpack(data)
    if magic != MAGIC or version != VERSION or flags & ~FLAG_TRACKING_VALID:
        raise ValueError(f"not a version-{VERSION} mocap datagram: {bytes(data[:6])!r}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"mocap frame {frame}: non-finite pose")
    sample = MocapSample(
        frame_number=frame,
        capture_time_s=t_us / 1e6,
        receive_time_s=receive_time_s,
        position_zup_m=(values[0], values[1], values[2]),
        quaternion_xyzw=(values[3], values[4], values[5], values[6]),
    )
    return body_id, sample, bool(flags & FLAG_TRACKING_VALID)


class MocapStream:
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

    def poll(self) -> list[MocapSample]:
        """Every sample waiting now, oldest first (no waiting)."""
        samples = []
        while (sample := self.read(0.0)) is not None:
            samples.append(sample)
        return samples

    def pump(self, into: MocapInput) -> int:
        """Push every waiting sample into the station's `MocapInput`; returns how many."""
        samples = self.poll()
        for sample in samples:
            into.push(sample)
        return len(samples)

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> MocapStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
