"""Test-side NatNet packet writer, written from the layout documented in station/mocap/natnet.py.

It stands in for Motive (the mocap hardware): NAT_FRAMEOFDATA in the NatNet 3.x/4.0 layout and the
4.1 layout with byte counts before each section, and NAT_SERVERINFO. It shares no code with the
parser, so a parser that misreads the layout disagrees with it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field


@dataclass
class Body:
    body_id: int
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    mean_error_m: float = 0.0002
    tracking_valid: bool = True

    def pack(self) -> bytes:
        params = 0x01 if self.tracking_valid else 0x00
        return (
            struct.pack("<i", self.body_id)
            + struct.pack("<3f", *self.position_m)
            + struct.pack("<4f", *self.quaternion_xyzw)
            + struct.pack("<f", self.mean_error_m)
            + struct.pack("<h", params)
        )


@dataclass
class FrameSpec:
    frame_number: int
    bodies: list[Body] = field(default_factory=list)
    timestamp_s: float = 0.0
    marker_sets: list[tuple[str, list[tuple[float, float, float]]]] = field(default_factory=list)
    unlabeled: list[tuple[float, float, float]] = field(default_factory=list)
    skeletons: list[tuple[int, list[Body]]] = field(default_factory=list)
    labeled_markers: int = 0
    force_plates: list[tuple[int, list[list[float]]]] = field(default_factory=list)
    devices: list[tuple[int, list[list[float]]]] = field(default_factory=list)
    end_of_data_tag: bool = True


def _section(count: int, items: bytes, version: tuple[int, int]) -> bytes:
    head = struct.pack("<i", count)
    if version >= (4, 1):
        head += struct.pack("<i", len(items))
    return head + items


def _channels(entries: list[tuple[int, list[list[float]]]]) -> bytes:
    out = b""
    for entry_id, channels in entries:
        out += struct.pack("<ii", entry_id, len(channels))
        for values in channels:
            out += struct.pack("<i", len(values)) + struct.pack(f"<{len(values)}f", *values)
    return out


def frame_payload(spec: FrameSpec, version: tuple[int, int]) -> bytes:
    out = struct.pack("<i", spec.frame_number)
    sets = b"".join(
        name.encode()
        + b"\0"
        + struct.pack("<i", len(m))
        + b"".join(struct.pack("<3f", *p) for p in m)
        for name, m in spec.marker_sets
    )
    out += _section(len(spec.marker_sets), sets, version)
    unlabeled = b"".join(struct.pack("<3f", *p) for p in spec.unlabeled)
    out += _section(len(spec.unlabeled), unlabeled, version)
    out += _section(len(spec.bodies), b"".join(b.pack() for b in spec.bodies), version)
    skeletons = b"".join(
        struct.pack("<ii", sid, len(bones)) + b"".join(b.pack() for b in bones)
        for sid, bones in spec.skeletons
    )
    out += _section(len(spec.skeletons), skeletons, version)
    if version >= (4, 1):
        # One asset (id 9) with one rigid body and no markers: the parser must skip it whole.
        asset = struct.pack("<ii", 9, 1) + Body(900).pack() + struct.pack("<i", 0)
        out += _section(1, asset, version)
    labeled = b"".join(
        struct.pack("<i3ffhf", (1 << 16) | k, 0.1 * k, 0.2, 0.3, 0.014, 0, 0.0001)
        for k in range(spec.labeled_markers)
    )
    out += _section(spec.labeled_markers, labeled, version)
    out += _section(len(spec.force_plates), _channels(spec.force_plates), version)
    out += _section(len(spec.devices), _channels(spec.devices), version)
    ticks = int(spec.timestamp_s * 1e7)
    out += struct.pack("<IIdQQQ", 0, 0, spec.timestamp_s, ticks, ticks + 10, ticks + 20)
    if version >= (4, 1):
        out += struct.pack("<II", int(spec.timestamp_s), 0)
    out += struct.pack("<h", 0)
    if spec.end_of_data_tag:
        out += struct.pack("<i", 0)
    return out


def message(message_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", message_id, len(payload)) + payload


def frame_packet(spec: FrameSpec, version: tuple[int, int]) -> bytes:
    return message(7, frame_payload(spec, version))


def server_info_packet(natnet_version: tuple[int, int, int, int], name: str = "Motive") -> bytes:
    payload = name.encode().ljust(256, b"\0") + bytes((3, 1, 0, 0)) + bytes(natnet_version)
    # NatNet 3+ connection info: clock frequency, data port, multicast flag and group.
    payload += struct.pack("<QHB4B", 10_000_000, 1511, 1, 239, 255, 42, 99)
    return message(1, payload)
