"""The `rgblimp` command line: one subcommand per module in `station.commands`.

User errors (a missing file, a malformed value) end with a one-line message and exit code 2, never
a traceback; `UserError` is how any layer reports one.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from station.commands import COMMANDS
from station.common.errors import UserError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rgblimp",
        description="Ground station for the RGBlimp gliding blimp.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except UserError as exc:
        print(f"rgblimp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rgblimp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
