"""The mocap datagram: one rigid-body pose per UDP datagram or Zenoh sample (76 bytes).

A deliberately small format any motion-capture bridge can produce (the emulator here; a NatNet or
VRPN relay later). Little-endian, packed:

    offset size field
    0      4    magic b"RGMC"
    4      1    version (1)
    5      1    flags: bit 0 = tracking valid (other bits 0)
    6      2    body_id u16 (the rigid body's id in the mocap system)
    8      4    frame_number u32 (mocap frame counter; gaps = dropped frames)
    12     8    capture_time_us u64 (the mocap system's clock at exposure)
    20     24   position_zup_m  3 × f64 (x forward, y left, z up)
    44     32   quaternion_xyzw 4 × f64 (Hamilton, scalar last, body FLU -> world z-up)

One definition for both ends: the device emulator (sim_device/emulator.py) writes it, the
station's reader (station/mocap/datagram.py) reads it. Standard library only, like the rest of
this room.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAGIC = b"RGMC"
VERSION = 1
FLAG_TRACKING_VALID = 0x01
LAYOUT = struct.Struct("<4sBBHIQ3d4d")
SIZE = LAYOUT.size


class MocapWireError(ValueError):
    """A datagram that is not a valid mocap datagram (the message says what is wrong)."""


@dataclass(frozen=True)
class MocapDatagram:
    body_id: int
    frame_number: int
    capture_time_us: int
    position_zup_m: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]
    tracking_valid: bool = True


def encode(d: MocapDatagram) -> bytes:
    values = (*d.position_zup_m, *d.quaternion_xyzw)
    if not all(math.isfinite(v) for v in values):
        raise MocapWireError(f"mocap frame {d.frame_number}: non-finite pose {values}")
    flags = FLAG_TRACKING_VALID if d.tracking_valid else 0
    return LAYOUT.pack(
        MAGIC, VERSION, flags, d.body_id, d.frame_number % (1 << 32), d.capture_time_us, *values
    )


def decode(data: bytes) -> MocapDatagram:
    if len(data) != SIZE:
        raise MocapWireError(f"mocap datagram of {len(data)} bytes, expected {SIZE}")
    magic, version, flags, body_id, frame, t_us, *values = LAYOUT.unpack(data)
    if magic != MAGIC:
        raise MocapWireError(f"mocap datagram magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise MocapWireError(f"mocap datagram version {version}, expected {VERSION}")
    if flags & ~FLAG_TRACKING_VALID:
        raise MocapWireError(f"mocap datagram has unknown flag bits 0x{flags:02x}")
    if not all(math.isfinite(v) for v in values):
        raise MocapWireError(f"mocap frame {frame}: non-finite pose")
    return MocapDatagram(
        body_id=body_id,
        frame_number=frame,
        capture_time_us=t_us,
        position_zup_m=tuple(values[:3]),
        quaternion_xyzw=tuple(values[3:]),
        tracking_valid=bool(flags & FLAG_TRACKING_VALID),
    )
