"""The reading half of the station's MCAP flight log (station/runtime/flight_log.py writes it).

It sits in the lowest room, with the topics, because a room below the runtime reads logs too: the
replay mocap source (station/mocap/replay.py) streams a log's /mocap records back into a station.
station.runtime.flight_log re-exports both names.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

TOPICS = ("/mocap", "/estimate", "/command", "/telemetry", "/truth", "/events")


def read_log(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """Every record of a flight log by topic, in order (for tests and post-flight scripts).

    Reads the file front to back, so a log cut short by a crash (no summary, maybe a partial
    last record) gives every complete record before the cut.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    records: dict[str, list[dict[str, Any]]] = {topic: [] for topic in TOPICS}
    topics: dict[int, str] = {}
    with open(path, "rb") as handle:
        try:
            for record in StreamReader(handle, skip_magic=False).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = topics[record.channel_id]
                    records.setdefault(topic, []).append(json.loads(record.data))
        except (McapError, EOFError, ValueError):
            pass  # the cut: keep what came before it
    return records
