"""`rgblimp keygen FILE`: write a new per-vehicle protocol key (32 random bytes as hex, mode 0600).

Give the same file to the station (and the emulator) and flash its hex into the vehicle's firmware
(`rgb_codec_init(&codec, sender_id, key)`); with a key configured, unsigned frames are refused.
"""

from __future__ import annotations

import argparse
import json

from firmware_protocol.keys import KeyFileError, generate_key, load_key, write_key
from station.common.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("keygen", help="write a new protocol key file for one vehicle")
    p.add_argument("file", help="key file to create (refused if it exists, unless --force)")
    p.add_argument("--force", action="store_true", help="replace an existing key file")
    p.add_argument("--json", action="store_true", help='print {"path": ..., "key_bytes": 32}')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    try:
        write_key(args.file, generate_key(), overwrite=args.force)
        key = load_key(args.file)  # read back: what the station will load must load
    except KeyFileError as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print(json.dumps({"path": str(args.file), "key_bytes": len(key)}))
    else:
        print(f"wrote a {len(key)}-byte key to {args.file} (keep it secret; mode 0600)")
    return 0
