"""Fault injection: Gilbert–Elliott loss, latency/jitter, duplication, reordering, TOML loading."""

from __future__ import annotations

import argparse
import random

import numpy as np
import pytest

from sim_device.faults import (
    FaultConfig,
    FaultyChannel,
    GilbertElliottLoss,
    LinkFaults,
    MocapFaults,
)
from sim_device.mocap import MocapEmulator, MocapEmulatorConfig
from station.commands.device_emulator import fault_config
from station.common.errors import UserError


def _bursts(losses: list[bool]) -> list[int]:
    runs, current = [], 0
    for lost in losses:
        if lost:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    return runs


@pytest.mark.parametrize(("percent", "burst"), [(5.0, 1.0), (10.0, 4.0), (30.0, 2.5)])
def test_gilbert_elliott_gives_the_loss_rate_and_burst_length(percent, burst):
    model = GilbertElliottLoss(percent, burst, random.Random(1))
    losses = [model.lose() for _ in range(200_000)]
    assert np.mean(losses) == pytest.approx(percent / 100, rel=0.05)
    assert np.mean(_bursts(losses)) == pytest.approx(burst, rel=0.05)


def _run(faults: LinkFaults, seed: int = 3, n: int = 2000) -> list[tuple[int, bytes]]:
    channel = FaultyChannel(faults, random.Random(seed))
    out = []
    for i in range(n):
        t_us = i * 10_000
        channel.push(i.to_bytes(4, "little"), t_us)
        out += [(t_us, d) for d in channel.pop_due(t_us)]
    out += [(10**12, d) for d in channel.pop_due(10**12)]
    return out


def test_latency_and_jitter_delay_without_reordering():
    out = _run(LinkFaults(latency_ms=20.0, jitter_ms=15.0))
    numbers = [int.from_bytes(d, "little") for _, d in out]
    assert numbers == sorted(numbers) and len(numbers) == 2000
    delays_ms = [(t - n * 10_000) / 1000 for (t, _), n in zip(out[:-5], numbers, strict=False)]
    assert min(delays_ms) >= 20.0 and max(delays_ms) <= 20.0 + 15.0 + 10.0


def test_duplication_and_reordering_happen_at_their_rates():
    out = _run(LinkFaults(duplicate_percent=10.0, reorder_percent=5.0, reorder_delay_ms=35.0))
    numbers = [int.from_bytes(d, "little") for _, d in out]
    duplicates = len(numbers) - len(set(numbers))
    assert 140 < duplicates < 260
    overtaken = sum(1 for a, b in zip(numbers, numbers[1:], strict=False) if b < a)
    assert 50 < overtaken < 200


def test_a_quiet_channel_passes_frames_at_once_and_the_same_seed_repeats():
    assert [t for t, _ in _run(LinkFaults(), n=5)] == [0, 10_000, 20_000, 30_000, 40_000]
    noisy = LinkFaults(loss_percent=20, burst_frames=3, jitter_ms=5, duplicate_percent=5)
    assert _run(noisy, seed=9) == _run(noisy, seed=9)
    assert _run(noisy, seed=9) != _run(noisy, seed=10)


def test_mocap_dropout_percent_maps_to_the_emulator_burst_start_probability():
    faults = MocapFaults(dropout_percent=10.0, dropout_burst_frames=5.0)
    config = MocapEmulatorConfig(
        dropout_probability=faults.burst_start_probability,
        dropout_burst_frames=faults.dropout_burst_frames,
    )
    mocap = MocapEmulator(config, seed=2)
    for _ in range(60_000):
        mocap.capture(np.zeros(12))
    assert mocap.frames_dropped / mocap.frames_captured == pytest.approx(0.10, rel=0.1)


@pytest.mark.parametrize(
    "bad", [{"loss_percent": 100.0}, {"latency_ms": -1.0}, {"burst_frames": 0.5}]
)
def test_out_of_range_link_faults_are_refused_naming_the_field(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        LinkFaults(**bad)


def _args(**overrides) -> argparse.Namespace:
    base = dict(
        faults=None, wind=None, mocap_dropout_percent=None, reboot_at=None, loss_percent=None,
        burst_frames=None, latency_ms=None, jitter_ms=None, duplicate_percent=None,
        reorder_percent=None,
    )  # fmt: skip
    base.update(overrides)
    return argparse.Namespace(**base)


def test_a_faults_file_loads_strictly(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text(
        'wind = "headwind-0.5"\nreboot_at_s = [4.0]\nmocap_gaps = [[2.0, 0.2]]\n'
        "[uplink]\nloss_percent = 5.0\nburst_frames = 3.0\n"
        "[downlink]\nlatency_ms = 20.0\n[mocap]\ndropout_percent = 2.0\n"
    )
    faults = fault_config(_args(faults=str(path)))
    assert faults == FaultConfig(
        wind="headwind-0.5",
        reboot_at_s=(4.0,),
        uplink=LinkFaults(loss_percent=5.0, burst_frames=3.0),
        downlink=LinkFaults(latency_ms=20.0),
        mocap=MocapFaults(dropout_percent=2.0),
        mocap_gaps=((2.0, 0.2),),
    )
    assert [faults.in_mocap_gap(t) for t in (1.99, 2.0, 2.19, 2.2)] == [False, True, True, False]
    assert fault_config(_args(faults=str(path), wind="calm")).wind == "calm"
    path.write_text("[uplink]\nlos_percent = 5.0\n")
    with pytest.raises(UserError, match="uplink.los_percent"):
        fault_config(_args(faults=str(path)))
    path.write_text("[uplink]\nloss_percent = 150.0\n")
    with pytest.raises(UserError, match="loss_percent"):
        fault_config(_args(faults=str(path)))
    path.write_text("mocap_gaps = [[2.0, -0.2]]\n")
    with pytest.raises(UserError, match="mocap_gaps"):
        fault_config(_args(faults=str(path)))


def test_fault_flags_apply_to_both_directions_and_exclude_a_file(tmp_path):
    faults = fault_config(_args(loss_percent=3.0, latency_ms=7.0, reboot_at=[1.5, 3.0]))
    assert faults.uplink == faults.downlink == LinkFaults(loss_percent=3.0, latency_ms=7.0)
    assert faults.reboot_at_s == (1.5, 3.0)
    path = tmp_path / "f.toml"
    path.write_text("")
    with pytest.raises(UserError, match="both given"):
        fault_config(_args(faults=str(path), loss_percent=3.0))
