"""The reading half of the station's MCAP flight log (station/runtime/flight_log.py writes it).

It sits in the lowest room, with the topics, because a room below the runtime reads logs too: the
replay mocap source (station/mocap/replay.py) streams a log's /mocap records back into a station.
station.runtime.flight_log re-exports both names.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from station.common.errors import UserError

TOPICS = ("/mocap", "/estimate", "/command", "/telemetry", "/truth", "/events")


def read_log(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """Every record of a flight log by topic, in order (for tests and post-flight scripts).

    Reads the file front to back, so a log cut short by a crash (no summary, maybe a partial
    last record) gives every complete record before the cut.
    """
    records: dict[str, list[dict[str, Any]]] = {topic: [] for topic in TOPICS}
    for topic, _log_time_ns, record in messages(path):
        records.setdefault(topic, []).append(record)
    return records


def read_log_timed(path: str | Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """As `read_log`, each record with its MCAP log time (ns): the Foxglove channels' records
    carry no station time `t_s` (the dashboard's replay places them by it)."""
    records: dict[str, list[tuple[int, dict[str, Any]]]] = {topic: [] for topic in TOPICS}
    for topic, log_time_ns, record in messages(path):
        records.setdefault(topic, []).append((log_time_ns, record))
    return records


def read_flight_log(path: str | Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """`read_log_timed` of a file a command was given: UserError, worded, when it is missing,
    unreadable or not an MCAP log at all (no record could be read)."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: no such flight log" if not p.exists() else f"{p}: not a file")
    try:
        records = read_log_timed(p)
    except OSError as exc:
        raise UserError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not any(records.values()):
        raise UserError(
            f"{p}: not an MCAP flight log (no records could be read; `rgblimp fly --log FILE`"
            " and `rgblimp station --log FILE` write one)"
        )
    return records


def messages(path: str | Path) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log time ns, record) of every message, in file order, up to a cut (see
    `read_log`); OSError if the file cannot be opened."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    with open(path, "rb") as handle:
        try:
            for record in StreamReader(handle, skip_magic=False).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = topics[record.channel_id]
                    yield topic, record.log_time, json.loads(record.data)
        except (McapError, EOFError, ValueError, struct.error):
            return  # the cut (or a file too short for a header): keep what came before it
