"""The one interface every motion-capture source gives the station: `MocapSource`.

A source hands out `MocapSample`s (station/mocap/adapter.py: z-up, metres, the station's clock
on arrival) of the one tracked rigid body, oldest first, without blocking; counts what it could
not use; says at what rate it nominally streams (readiness judges the received rate against it);
and closes. The emulator's datagram (station/mocap/datagram.py), OptiTrack's NatNet
(station/mocap/natnet_source.py), the motioncapture library (station/mocap/library.py) and a
recorded flight (station/mocap/replay.py) are the four today; `station.mocap.sources.open_mocap`
picks one by the URI's scheme. `PollingSource` gives a source that can `read` one sample the rest.

Threads: every method runs on the caller's thread (the station's control loop).
"""

from __future__ import annotations

from typing import Protocol

from station.mocap.adapter import MocapInput, MocapSample


class MocapSource(Protocol):
    malformed: int
    """Datagrams or frames that could not be read (wrong size, layout, non-finite values)."""
    untracked: int
    """Frames in which the mocap system had lost the body."""

    @property
    def nominal_rate_hz(self) -> float:
        """The rate the system streams at when all is well."""
        ...

    def poll(self) -> list[MocapSample]:
        """Every sample waiting now, oldest first (never blocks)."""
        ...

    def problems(self, t_s: float) -> list[str]:
        """Why the stream must not be flown on at `t_s` (the station's clock), in words: a
        stalled stream, a missing body, a dead worker, a replay at its end. Empty when healthy.
        The rates are judged by readiness itself (station/runtime/flight_state.py)."""
        ...

    def close(self) -> None: ...


class PollingSource:
    """`poll`, `pump` and the context manager of a source that implements `read` and `close`."""

    def read(self, timeout: float | None = 0.0) -> MocapSample | None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def problems(self, t_s: float) -> list[str]:
        """None of its own: readiness's rate band judges the stream (see MocapSource)."""
        return []

    def poll(self) -> list[MocapSample]:
        """Every sample waiting now, oldest first (no waiting)."""
        samples = []
        while (sample := self.read(0.0)) is not None:
            samples.append(sample)
        return samples

    def pump(self, into: MocapInput) -> int:
        """Push every waiting sample into the station's `MocapInput`; returns how many."""
        samples = self.poll()
        for sample in samples:
            into.push(sample)
        return len(samples)

    def __enter__(self) -> PollingSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
