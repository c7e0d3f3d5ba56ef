"""Boot-bound sessions: which key signs a frame, and the session key of one device boot.

With a vehicle key configured, every frame is signed (HMAC-SHA256, 16-byte tag). Hello and
Identity are signed with the vehicle key itself: they are how a station learns which boot it
talks to (a Hello carries a fresh nonce, the Identity answering it echoes the nonce and names the
device's random `boot_id`). Every other frame, in both directions, is signed with the session key
of that boot:

    session_key = HMAC-SHA256(vehicle_key, b"RGBLIMP-BOOT" || boot_id as 4 bytes little-endian)

So a frame recorded during one boot fails the tag check (BAD_TAG) after the device reboots with
a new random boot id: nothing captured before a reboot can arm, release or drive the vehicle
after it, even though a rebooted device starts with an empty replay table. Within one boot the
replay window refuses a frame seen before. A station sends nothing but Hello until it has
accepted an Identity answering its own nonce; a device binds its codec to its boot id at boot.
Unsigned links (no key) have no sessions: nothing there is authenticated anyway.
"""

from __future__ import annotations

import hashlib
import hmac

from firmware_protocol.schema import KEY_BYTES

SESSION_LABEL = b"RGBLIMP-BOOT"
SESSION_FREE = ("Hello", "Identity")
"""The messages signed with the vehicle key itself (the handshake); every other one is bound."""


def session_key(vehicle_key: bytes, boot_id: int) -> bytes:
    """The 32-byte key that signs a session's frames for the device boot `boot_id`."""
    if len(vehicle_key) != KEY_BYTES:
        raise ValueError(f"a protocol key is {KEY_BYTES} bytes, got {len(vehicle_key)}")
    if not 0 <= boot_id <= 0xFFFFFFFF:
        raise ValueError(f"boot_id {boot_id} outside 0..2**32-1")
    return hmac.digest(vehicle_key, SESSION_LABEL + boot_id.to_bytes(4, "little"), hashlib.sha256)
