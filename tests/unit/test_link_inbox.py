"""comms.link.Inbox: order, bounds, close, concurrent readers, and waits that end under signals.

The signal test is why Inbox is not a `queue.SimpleQueue`: in CPython 3.11 a signal arriving as
SimpleQueue.get(timeout=...) runs out makes it wait forever (the same child program with a
SimpleQueue never finishes: measured 2026-12-13, and a device emulator stuck that way ignored
SIGTERM in about 1 run in 40).
"""

from __future__ import annotations

import subprocess
import sys
import threading

from comms.link import Inbox
from comms.stats import LinkStats
from tests.unit.test_layering import ROOT


def _inbox(mode: str = "queue", size: int = 4) -> tuple[Inbox, LinkStats]:
    stats = LinkStats()
    return Inbox(mode, size, stats), stats


def test_items_come_out_in_order_and_the_oldest_are_dropped_at_the_bound():
    inbox, stats = _inbox(size=3)
    for i in range(5):
        inbox.put(i)
    assert len(inbox) == 3
    assert [inbox.get(0) for _ in range(3)] == [2, 3, 4]
    assert inbox.get(0) is None and inbox.get(0.01) is None
    assert stats.snapshot().dropped == 2


def test_latest_mode_keeps_only_the_newest():
    inbox, stats = _inbox(mode="latest")
    for i in range(4):
        inbox.put(i)
    assert inbox.get(0) == 3 and inbox.get(0) is None
    assert stats.snapshot().dropped == 3


def test_close_wakes_every_reader_waiting_without_a_timeout_and_later_ones_return_at_once():
    inbox, _ = _inbox()
    results: list[object] = []
    readers = [threading.Thread(target=lambda: results.append(inbox.get(None))) for _ in range(3)]
    for reader in readers:
        reader.start()
    inbox.close()
    for reader in readers:
        reader.join(5)
    assert results == [None, None, None] and not any(r.is_alive() for r in readers)
    inbox.put("late")  # a straggler after close is not delivered
    assert inbox.get(None) is None and len(inbox) == 0


def test_two_waiting_readers_both_get_an_item_put_at_once():
    inbox, _ = _inbox()
    got: list[object] = []
    started = threading.Barrier(3)

    def read() -> None:
        started.wait()
        got.append(inbox.get(5.0))

    readers = [threading.Thread(target=read) for _ in range(2)]
    for reader in readers:
        reader.start()
    started.wait()
    inbox.put("a")
    inbox.put("b")
    for reader in readers:
        reader.join(10)
    assert sorted(got) == ["a", "b"]


SIGNALLED_WAITS = """
import signal
from comms.link import Inbox
from comms.stats import LinkStats
signal.signal(signal.SIGALRM, lambda *_: None)
signal.setitimer(signal.ITIMER_REAL, 0.0005, 0.0005)  # a signal every 0.5 ms
inbox = Inbox("queue", 4, LinkStats())
results = {inbox.get(timeout=0.002) for _ in range(500)}
signal.setitimer(signal.ITIMER_REAL, 0, 0)
print(sorted(map(repr, results)))
"""


def test_a_wait_interrupted_by_signals_still_ends():
    # Each wait must end (by its timeout); one that hangs makes the child outlive 60 s.
    result = subprocess.run(
        [sys.executable, "-c", SIGNALLED_WAITS],
        capture_output=True, text=True, cwd=ROOT, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "['None']"
