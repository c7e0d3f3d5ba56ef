"""LinkStats with a driven clock: rates, loss/reorder/duplicates from crafted sequences, RTT."""

from __future__ import annotations

import json

import pytest

from comms.stats import FOLD_EVERY, LinkStats, RateMeter


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def _feed(stats: LinkStats, sequences, sender=1) -> None:
    for sequence in sequences:
        stats.note_received(sender, sequence)


def test_gaps_count_as_loss():
    stats = LinkStats(clock=Clock())
    _feed(stats, [10, 11, 12, 15, 16, 20])
    snap = stats.snapshot()
    assert (snap.lost, snap.reordered, snap.duplicates) == (5, 0, 0)
    assert snap.loss_ratio == pytest.approx(5 / 11)


def test_a_late_frame_is_reordered_and_fills_its_gap():
    stats = LinkStats(clock=Clock())
    _feed(stats, [1, 2, 4, 3, 5])
    snap = stats.snapshot()
    assert (snap.lost, snap.reordered, snap.duplicates) == (0, 1, 0)


def test_repeats_count_as_duplicates_not_as_received():
    stats = LinkStats(clock=Clock())
    _feed(stats, [1, 2, 2, 3, 1, 3])
    snap = stats.snapshot()
    assert (snap.lost, snap.reordered, snap.duplicates) == (0, 0, 3)
    assert snap.per_sender["1"]["received"] == 3


def test_senders_are_tracked_separately():
    stats = LinkStats(clock=Clock())
    _feed(stats, [1, 2, 3], sender=1)
    _feed(stats, [1, 3], sender=2)
    snap = stats.snapshot()
    assert snap.per_sender["1"]["lost"] == 0
    assert snap.per_sender["2"]["lost"] == 1
    assert snap.lost == 1


def test_sequence_wraparound_is_not_loss():
    stats = LinkStats(clock=Clock())
    _feed(stats, [2**32 - 2, 2**32 - 1, 0, 1])
    assert stats.snapshot().lost == 0


def test_a_big_jump_back_is_a_restart_not_a_reorder():
    stats = LinkStats(clock=Clock())
    _feed(stats, [50000, 50001, 0, 1, 2])
    snap = stats.snapshot()
    assert (snap.restarts, snap.reordered, snap.lost) == (1, 0, 0)


def test_late_replayed_frames_classify_without_counting_received():
    stats = LinkStats(clock=Clock())
    _feed(stats, [1, 3])
    stats.note_late(1, 2)
    stats.note_late(1, 3)
    snap = stats.snapshot()
    assert (snap.lost, snap.reordered, snap.duplicates, snap.frames_received) == (0, 1, 1, 2)


def test_rates_follow_a_sliding_window():
    clock = Clock()
    stats = LinkStats(clock=clock, window_s=1.0)
    for _ in range(40):
        clock.now_s += 0.025
        stats.note_sent()
        stats.note_received()
    snap = stats.snapshot()
    assert snap.sent_per_s == pytest.approx(40, abs=4)
    assert snap.received_per_s == pytest.approx(40, abs=4)
    clock.now_s += 5.0
    assert stats.snapshot().received_per_s == 0


def test_rate_meter_forgets_old_buckets():
    meter = RateMeter(window_s=1.0, buckets=10)
    meter.add(0.05, 100)
    assert meter.rate(0.5) == 100
    assert meter.rate(1.2) == 0


def test_frame_age_and_rtt_from_echoes():
    clock = Clock()
    stats = LinkStats(clock=clock)
    assert stats.snapshot().last_frame_age_s is None
    assert stats.snapshot().rtt_last_ms is None
    stats.note_received(1, 1)
    clock.now_s += 0.25
    assert stats.snapshot().last_frame_age_s == pytest.approx(0.25)
    assert stats.note_echo(1_000_000, 1_004_000) == pytest.approx(4.0)
    stats.note_echo(2_000_000, 2_010_000, held_us=4_000)
    snap = stats.snapshot()
    assert (snap.rtt_last_ms, snap.rtt_min_ms, snap.rtt_max_ms) == (6.0, 4.0, 6.0)
    assert snap.rtt_mean_ms == pytest.approx(5.0)
    assert snap.rtt_samples == 2
    with pytest.raises(ValueError, match="future"):
        stats.note_echo(5, 4)


def test_heartbeat_echoes_feed_rtt_once_the_peer_echoes():
    from firmware_protocol.messages import Heartbeat

    stats = LinkStats(clock=Clock())
    assert stats.note_heartbeat(Heartbeat(), now_us=5_000_000) is None
    echo = Heartbeat(echo_sequence=3, echo_timestamp_us=4_990_000, echo_delay_us=2_000)
    assert stats.note_heartbeat(echo, now_us=5_000_000) == pytest.approx(8.0)
    assert stats.snapshot().rtt_samples == 1


def test_rejections_and_drops_by_reason_survive_json():
    stats = LinkStats(clock=Clock())
    stats.note_rejected("CRC_MISMATCH")
    stats.note_rejected("CRC_MISMATCH")
    stats.note_rejected("BAD_TAG")
    stats.note_dropped(3)
    snap = stats.snapshot()
    assert snap.rejected == {"CRC_MISMATCH": 2, "BAD_TAG": 1}
    assert (snap.rejected_total, snap.dropped) == (3, 3)
    assert json.loads(json.dumps(snap.to_dict()))["rejected"]["BAD_TAG"] == 1


def test_counting_is_deferred_but_bounded_and_exact_across_threads():
    """Feeders only log; the log is folded by snapshot() or every FOLD_EVERY entries, so it
    stays bounded with nobody reading, and concurrent feeders and readers lose no event."""
    import threading

    from comms.stats import FOLD_EVERY

    stats = LinkStats()
    per_thread = 3 * FOLD_EVERY + 7

    def feed(sender: int) -> None:
        for sequence in range(per_thread):
            stats.note_received(sender, sequence)
            stats.note_sent()

    threads = [threading.Thread(target=feed, args=(sender,)) for sender in (1, 2)]
    for thread in threads:
        thread.start()
    while any(thread.is_alive() for thread in threads):
        stats.snapshot()
        assert len(stats._rx_log) <= 2 * FOLD_EVERY + 2
    for thread in threads:
        thread.join()
    snap = stats.snapshot()
    assert (snap.frames_received, snap.frames_sent) == (2 * per_thread, 2 * per_thread)
    assert (snap.lost, snap.reordered, snap.duplicates) == (0, 0, 0)
    assert snap.per_sender["2"]["received"] == per_thread


def test_entries_appended_through_received_log_count_as_note_received_does():
    clock = Clock()
    noted, appended = LinkStats(clock=clock), LinkStats(clock=clock)
    append, stats_clock = appended.received_log()
    for i, sequence in enumerate([5, 6, 8, 7, 7, *range(9, 9 + 3 * FOLD_EVERY)]):
        clock.now_s = 100.0 + i * 0.001
        noted.note_received(3, sequence)
        append((stats_clock(), 3, sequence))
        appended.fold_if_long()
        assert len(appended._rx_log) < FOLD_EVERY  # bounded as note_received keeps it
    noted.note_received("peer")
    append((stats_clock(), "peer", None))
    assert appended.snapshot() == noted.snapshot()


def test_a_drop_source_is_asked_by_each_snapshot_and_once_more_when_removed():
    stats, drops = LinkStats(clock=Clock()), [4, 0, 2, 5, 7]
    source = lambda: drops.pop(0)  # noqa: E731 - new drops since the previous call
    stats.note_dropped(1)
    stats.add_drop_source(source)
    assert [stats.snapshot().dropped for _ in range(3)] == [5, 5, 7]
    stats.remove_drop_source(source)
    stats.remove_drop_source(source)  # a second time: nothing more is taken
    assert stats.snapshot().dropped == 12
    assert drops == [7]
