"""Frame layout constants and the schema hash that seeds the CRC.

Frame = header (19 bytes) | payload (payload_len bytes) | CRC-32 (4) | tag (16, only if signed).
All integers little-endian. The CRC is CRC-32/ISO-HDLC (the one zlib and Ethernet use) over
header + payload, started from `CRC_SEED` instead of 0 (`zlib.crc32(data, CRC_SEED)`); the seed is
taken from a SHA-256 of `schema_text()`, which lists the header layout, every message (id, name,
fields, struct codes) and every enum. Two peers whose definitions differ in any way compute
different CRCs for every frame, the idea of MAVLink's CRC_EXTRA applied to the whole schema.
"""

from __future__ import annotations

import hashlib
import struct

from firmware_protocol.messages import ENUMS, MESSAGES

PROTOCOL_VERSION = 2
MAGIC = b"RG"
# magic, version, flags, msg_id, sender_id, payload_len, sequence, timestamp_us
HEADER = struct.Struct("<2sBBBBBIQ")
HEADER_FIELDS = (
    "magic",
    "version",
    "flags",
    "msg_id",
    "sender_id",
    "payload_len",
    "sequence",
    "timestamp_us",
)
HEADER_BYTES = HEADER.size
CRC_BYTES = 4
TAG_BYTES = 16  # HMAC-SHA256 truncated to its first 16 bytes
KEY_BYTES = 32
FLAG_SIGNED = 0x01
KNOWN_FLAGS = FLAG_SIGNED
MAX_PAYLOAD_BYTES = 128
MIN_FRAME_BYTES = HEADER_BYTES + CRC_BYTES
MAX_FRAME_BYTES = HEADER_BYTES + MAX_PAYLOAD_BYTES + CRC_BYTES + TAG_BYTES


def schema_text() -> str:
    """The canonical description of the wire format; any change to it changes CRC_SEED."""
    lines = [
        f"rgblimp-protocol version={PROTOCOL_VERSION} magic={MAGIC.hex()}",
        f"header {HEADER.format} " + ",".join(HEADER_FIELDS),
        f"trailer crc32:{CRC_BYTES} hmac-sha256:{TAG_BYTES} flags signed={FLAG_SIGNED}",
        f"limits max_payload={MAX_PAYLOAD_BYTES}",
    ]
    lines += [spec.describe() for spec in MESSAGES.values()]
    for enum_type in ENUMS:
        members = " ".join(f"{m.name}={int(m.value)}" for m in enum_type)
        lines.append(f"enum {enum_type.__name__} {members}")
    for spec in MESSAGES.values():
        if spec.size > MAX_PAYLOAD_BYTES:
            raise AssertionError(f"{spec.name} payload {spec.size} > {MAX_PAYLOAD_BYTES} bytes")
    return "\n".join(lines) + "\n"


SCHEMA_HASH: bytes = hashlib.sha256(schema_text().encode()).digest()
CRC_SEED: int = int.from_bytes(SCHEMA_HASH[:4], "little")
