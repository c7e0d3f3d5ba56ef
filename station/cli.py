"""The `rgblimp` command line: one subcommand per module in `station.commands`.

User errors (a missing file, a malformed value) end with a one-line message and exit code 2, never
a traceback; `UserError` is how any layer reports one.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from station import commands
from station.common.errors import UserError


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Every subcommand, or with `only` (a module of `commands.COMMANDS`) that one alone."""
    parser = argparse.ArgumentParser(
        prog="rgblimp",
        description="Ground station for the RGBlimp gliding blimp.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in commands.COMMANDS if only is None else (only,):
        commands.load(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # A named subcommand is parsed by its module alone, so only what it needs is imported (a
    # device-emulator child starts in a fraction of the time); anything else (`--help`, an
    # unknown name) by the whole parser, which lists and judges every subcommand.
    only = commands.module_for(argv[0]) if argv else None
    parser = build_parser(only)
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
