"""The station estimate-only: mocap in, the estimator every tick, the dashboard and the log, and
no device: nothing is ever commanded.

`rgblimp station --mocap replay://FILE` (no --device) runs this: a recorded flight replayed at its
rate (station/mocap/replay.py) or a live mocap stream of a vehicle someone else flies. There is
no device link to send on: the runtime opens none, so no Setpoint, Heartbeat, Arm or Release can
leave it, and an Arm or Release from the dashboard is refused with the reason.

Per 40 Hz tick on the monotonic clock ("station-estimate" thread): every waiting mocap sample
into the adapter and the log (station/runtime/pose_sources.py), then the flight core's estimator
step (`FlightCore.estimate`: the MHE, or the pose filter of the PID's pair; restarted after its
failures like in flight) with the newest pose (NaN on a tick without one) and, as what acted, the
recording's inputs at that pose when a replay has them for this vehicle's layout (a CSV's thrusts
and gondola x for `--vehicle rgblimp`; a log's applied output or commands), else no thrust and the
arm centred; its /estimate record into the log, and a snapshot for the dashboard. Without the
inputs, the wind estimate on a powered flight is mostly the missing thrust, not wind.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from station.common.lifecycle import StateEstimate
from station.common.percentiles import summary
from station.flight.catalogue import canonical, make_pair
from station.flight.core import FlightCore, TickInput, TickOutput
from station.flight.counters import station_counters
from station.params.arena import Arena, paper_arena
from station.params.vehicle import VehicleParams, arm_command_si
from station.runtime.flight_log import FlightLog
from station.runtime.flight_state import Intent, IntentKind
from station.runtime.pose_sources import PoseSources
from station.runtime.snapshot import RECENT_TICKS, SnapshotBox, StationSnapshot, tick_row

STATE = "ESTIMATE-ONLY"
REASON = "estimate-only: no device link, nothing is commanded"
RECENT_EVENTS = 50


@dataclass(frozen=True)
class EstimateOnlyConfig:
    mocap_uri: str
    controller: str = "mhe-mpc"
    """Names the estimator: its pair's (the MHE for mhe-mpc*, the pose filter for pid)."""
    log_path: str | None = None
    truth_uri: str | None = None
    control_period_s: float = 0.025
    arena: Arena = field(default_factory=paper_arena)
    """What the flight log draws for Foxglove."""


class EstimateOnlyRuntime:
    """`start()`, then `submit`/`snapshot` from any thread, `stop()` (the dashboard's interface)."""

    session = None
    """No device link, ever (the summary reads it)."""

    def __init__(self, config: EstimateOnlyConfig, params: VehicleParams) -> None:
        self.config = config
        self.params = params
        estimator, controller = make_pair(config.controller, params)
        # The core's estimator step only: the pair's controller is never set up nor stepped.
        self.core = FlightCore(params, estimator, controller)
        self._box = SnapshotBox()
        self._stop = threading.Event()
        self.finished = threading.Event()
        """Set once a replay is over (a live stream never is) or the loop stopped."""
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.sources: PoseSources | None = None
        self.log: FlightLog | None = None
        self.counters: Counter[str] = Counter()
        self.jitter_ms: deque[float] = deque(maxlen=20_000)
        self.estimates = 0
        self.last_estimate: StateEstimate | None = None
        self._recent: deque[str] = deque(maxlen=RECENT_EVENTS)
        self._ticks: deque = deque(maxlen=RECENT_TICKS)
        self._notes: queue.SimpleQueue[tuple[str, str | None]] = queue.SimpleQueue()
        self._solve_ms = math.nan
        self._notice = ""
        self._t0 = time.monotonic()
        self._first_pose_s: float | None = None
        self._solver: dict[str, Any] = {}
        self._u_known = arm_command_si(0.0, 0.0, 0.0)
        self._layout_warned = False

    @property
    def estimator_name(self) -> str:
        return type(self.core.estimator).__name__

    def start(self) -> None:
        self.core.estimator.setup()
        c = self.config
        try:
            self.sources = PoseSources(c.mocap_uri, c.truth_uri, self._write)
            self.log = FlightLog(c.log_path, arena=c.arena) if c.log_path else None
        except BaseException:
            self._close_all()
            raise
        self._event(f"{REASON}; estimator {self.estimator_name} ({canonical(c.controller)})")
        self._thread = threading.Thread(target=self._run, name="station-estimate", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def submit(self, intent: Intent) -> None:
        """Arm and Release are refused (nothing is commanded); the rest means nothing here."""
        if intent.kind in (IntentKind.ARM, IntentKind.RELEASE):
            self._notice = f"{intent.kind.value} refused: {REASON}"
            self._event(self._notice)

    def snapshot(self) -> StationSnapshot:
        return self._box.get()

    def note(self, text: str, count: str | None = None) -> None:
        """As StationRuntime.note: an event from outside the loop, `count` counted."""
        self._notes.put((text, count))

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self._close_all()

    def tick_stats(self) -> dict[str, float]:
        late = summary(self.jitter_ms, (0.5, 0.99))
        return {"ticks": late["n"], "late_p50_ms": late["p50"], "late_p99_ms": late["p99"]}

    # -- the loop --------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # recorded and shown
            self.error = exc
            self._event(f"station loop crashed: {type(exc).__name__}: {exc}")
        finally:
            snap = self._box.get()
            self._box.set(StationSnapshot(**{**snap.__dict__, "running": False}))
            self.finished.set()

    def _loop(self) -> None:
        sources = self.sources
        if sources is None:
            raise RuntimeError("the loop runs only after start() opened the mocap source")
        period = self.config.control_period_s
        self._t0 = next_tick = time.monotonic()
        while not self._stop.is_set():
            delay = next_tick - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                break
            now = time.monotonic()
            self.jitter_ms.append((now - next_tick) * 1000)
            next_tick += period
            if now > next_tick:
                self.counters["tick overruns"] += 1
                next_tick = now + period
            self._tick(sources, now)
            if getattr(sources.mocap, "finished", False):
                self._event("the replay is over")
                self.finished.set()
                break

    def _tick(self, sources: PoseSources, now: float) -> None:
        t = now - self._t0
        self._solve_ms = math.nan
        pose = sources.read_mocap(t)
        sources.read_truth(t)
        latest = sources.input.pose_ned
        if latest is not None:
            if self._first_pose_s is None:
                self._first_pose_s = now
                self.core.release()  # the estimator starts from the first pose
            estimate, events = self.core.estimate(
                TickInput(
                    released=True, clock_s=now, t_s=now - self._first_pose_s, pose_ned=latest,
                    pose_is_new=pose is not None, pose_age_s=sources.input.age_s(now),
                    link_age_s=math.inf, reported_si=self._known_input(sources),
                )
            )  # fmt: skip
            self.estimates += 1
            self.last_estimate = estimate
            self._solve_ms = estimate.stats.solve_time_ms
            self._solver["estimator"] = {
                "status": estimate.stats.status,
                "solve_time_ms": round(estimate.stats.solve_time_ms, 3),
                "iterations": estimate.stats.iterations,
            }
            # The records of a tick that commands nothing: /estimate and /events, no /command.
            out = TickOutput("control", None, estimate=estimate, events=events)
            for text in events:
                self._recent.append(f"{t:7.2f} s  {text}")
            if self.log is not None:
                self.log.write_tick(t, out, None)
        self.counters["ticks"] += 1
        self._publish(sources, now, t)
        if self.log is not None:
            self.log.flush_if_due()

    def _known_input(self, sources: PoseSources) -> np.ndarray:
        """What acted: the recording's inputs when a replay has them for this vehicle's layout
        (station/mocap/replay.py `known_input_si`), else no thrust and the arm centred."""
        recorded = getattr(sources.mocap, "known_input_si", None)
        layout = getattr(getattr(sources.mocap, "recording", None), "input_layout", None)
        if recorded is None or layout is None:
            return self._u_known
        ours = "arm" if self.params.arm is not None else "gondola"
        if layout != ours:
            if not self._layout_warned:
                self._layout_warned = True
                self._event(
                    f"the recording's inputs are the {layout}'s and this vehicle has the "
                    f"{ours}: estimating as if nothing acted (give the recording's --vehicle)"
                )
            return self._u_known
        self.counters["recorded inputs"] += 1
        return np.asarray(recorded, dtype=float)

    # -- output ----------------------------------------------------------------------------------
    def _event(self, text: str) -> None:
        t = time.monotonic() - self._t0
        self._recent.append(f"{t:7.2f} s  {text}")
        self._write("/events", {"t_s": t, "text": text})

    def _write(self, topic: str, record: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.write(topic, record)

    def _publish(self, sources: PoseSources, now: float, t: float) -> None:
        while not self._notes.empty():
            text, count = self._notes.get_nowait()
            self._event(text)
            if count is not None:
                self.counters[count] += 1
        est, pose, truth = self.last_estimate, sources.input.pose_ned, sources.truth_state
        counters = station_counters(
            self.core,
            {
                **self.counters,
                **sources.counters(),
                "log write failures": self.log.failures if self.log else 0,
            },
            log_records=self.log.counts if self.log else None,
        )
        counters["estimates"] = self.estimates
        wind_true = None if truth is None else truth["wind_ned_mps"]
        wind_hat = None if est is None else _vec3(est.wind_ned_mps)
        self._ticks.append(
            tick_row(
                t, pose_ned=pose, wind_hat_ned_mps=wind_hat, wind_true_ned_mps=wind_true,
                solve_ms=self._solve_ms, late_ms=self.jitter_ms[-1] if self.jitter_ms else math.nan,
            )
        )  # fmt: skip
        mocap_age = sources.input.age_s(now)
        self._box.set(
            StationSnapshot(
                t_s=t,
                state=STATE,
                readiness_reasons=(REASON, *sources.problems(now)),
                notice=self._notice,
                controller=self.config.controller,
                pose_ned=None if pose is None else tuple(float(v) for v in pose),
                trail_ned_m=tuple(sources.trail),
                estimate_x=None if est is None else tuple(float(v) for v in est.x),
                wind_hat_ned_mps=wind_hat,
                wind_true_ned_mps=wind_true,
                truth_p_ned_m=None if truth is None else truth["p_ned_m"],
                rates_hz={"mocap": round(sources.rate.rate_hz(now), 1)},
                counters=counters,
                solver=dict(self._solver),
                events=tuple(self._recent),
                trail_count=sources.trail_count,
                recent_ticks=tuple(self._ticks),
                mocap_age_s=mocap_age if math.isfinite(mocap_age) else None,
                truth_age_s=None if sources.truth_t_s is None else max(0.0, t - sources.truth_t_s),
            )
        )

    def _close_all(self) -> None:
        if self.sources is not None:
            self.sources.close()
        if self.log is not None:
            self.log.close()


def _vec3(values: Any) -> tuple[float, float, float]:
    x, y, z = np.asarray(values, dtype=float).tolist()
    return (x, y, z)
