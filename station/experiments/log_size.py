"""What a flight log costs an hour, per topic (docs/experiments.md, Flight log size).

    python -m station.experiments.log_size LOG.mcap [--json]

Re-chunks the log's messages the way the writer does (zstd, a chunk every FLUSH_S of log time)
and prints the chunk bytes per hour of log time: the whole log, without /truth (a real flight
has no emulator ground truth), and each topic alone; as the messages are, and as the writer
writes them today (`flight_log.rounded`), so a log written before the rounding measures both.
The file's own size adds a fixed summary (schemas and indexes, about 90 kB whatever the length)
that an hour does not feel, so the figures leave it out.
"""

from __future__ import annotations

import argparse
import io
import json
import struct
import sys
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from station.common.errors import UserError
from station.runtime.flight_log import CHUNK_BYTES, FLUSH_S, rounded

Message = tuple[str, int, Any]


def read_messages(path: str) -> list[Message]:
    """(topic, log time ns, decoded JSON) of every message, in log order."""
    try:
        with open(path, "rb") as f:
            return [(ch.topic, m.log_time, json.loads(m.data))
                    for _, ch, m in make_reader(f).iter_messages(log_time_order=True)]  # fmt: skip
    except (OSError, ValueError, struct.error, McapError) as exc:
        raise UserError(f"{path}: not a readable MCAP flight log ({exc})") from None


def chunk_bytes(messages: list[Message], as_written: bool) -> int:
    """The zstd chunk bytes of `messages` cut every FLUSH_S, as they are or rounded."""
    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
    writer.start()
    channels: dict[str, int] = {}
    start: int | None = None
    for topic, t_ns, record in messages:
        if topic not in channels:
            schema = writer.register_schema(name=topic, encoding="jsonschema", data=b"{}")
            channels[topic] = writer.register_channel(topic, "json", schema)
        if start is None:
            start = t_ns
        elif t_ns - start >= FLUSH_S * 1e9:
            writer.flush()
            start = t_ns
        value = rounded(record) if as_written else record
        data = json.dumps(value, separators=(",", ":")).encode()
        writer.add_message(channels[topic], log_time=t_ns, data=data, publish_time=t_ns)
    writer.flush()
    return buf.tell()


def log_size(path: str) -> dict[str, Any]:
    messages = read_messages(path)
    if not messages:
        raise UserError(f"{path}: the log holds no messages")
    span_s = (messages[-1][1] - messages[0][1]) / 1e9
    if span_s <= 0:
        raise UserError(f"{path}: the log spans no time")

    def per_hour(selected: list[Message]) -> dict[str, float]:
        return {
            kind: round(chunk_bytes(selected, kind == "as_written") / span_s * 3600 / 1e6, 1)
            for kind in ("as_read", "as_written")
        }

    topics = sorted({m[0] for m in messages})
    return {
        "log": path,
        "span_s": round(span_s, 3),
        "messages": len(messages),
        "mb_per_hour": per_hour(messages),
        "mb_per_hour_without_truth": per_hour([m for m in messages if m[0] != "/truth"]),
        "topics_mb_per_hour": {t: per_hour([m for m in messages if m[0] == t]) for t in topics},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m station.experiments.log_size")
    parser.add_argument("log", help="an MCAP flight log")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    args = parser.parse_args(argv)
    try:
        figures = log_size(args.log)
    except UserError as exc:
        print(f"log_size: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f"{args.log}: {figures['messages']} messages over {figures['span_s']} s; MB an hour")
    print(f"{'':28s} {'as read':>10s} {'as written':>10s}")
    rows = {"all": figures["mb_per_hour"], "without /truth": figures["mb_per_hour_without_truth"]}
    for name, v in {**rows, **figures["topics_mb_per_hour"]}.items():
        print(f"{name:28s} {v['as_read']:10.1f} {v['as_written']:10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
