"""The wire format shared by the station and the ESP32 firmware (standard library only).

- `messages`: every message as a frozen dataclass with its id and layout; the enums.
- `codec`: `Codec` (framing, CRC seeded by the schema hash, HMAC tag, replay window), errors.
- `schema`: frame layout constants and the schema hash; `timing`: heartbeat/watchdog rules.
- `keys`: per-vehicle key files. `wire`: how field declarations become struct layouts.
- `gen_c`, `gen_vectors`: regenerate the C message code, FIRMWARE.md tables, golden vectors.
- `c/`: the C99 implementation for the firmware; `FIRMWARE.md`: the firmware author's guide.
"""
