"""One flight as the campaign and `rgblimp report` judge it: `FlightSeries`, from a lockstep
flight or from a flight log, and the per-flight figures of merit computed from it.

The same code grades a campaign trial (station/experiments/campaign.py) and a flight log, real or
emulated (`rgblimp report`), so a hardware flight is judged exactly as the campaign's. The series
are sampled at the control ticks from the release (t = 0). The pose is the ground truth where
there is one (the lockstep plant, an emulator's /truth records), else what the mocap measured.

Figures of merit (`trial_metrics`; paper §V, station/flight/metrics.py):
- final y, RMSE of y and ψ over the whole flight;
- cRMSE of y and ψ (at each tick the RMSE so far, summed over ticks) over a window of the first
  `window_s` seconds, so flights of one condition are compared over the same stretch; a flight
  shorter than the window has no cRMSE (None): it left the corridor or ended early, a failure
  and never a good score;
- a corridor exit: |y| reached the lateral limit; where (x) and when;
- the wind estimate at a probe point x₀ (3 m for crosswinds and other winds, 4 m for headwinds,
  MODEL.md's "Reported results"): the mean estimate and the mean true wind while |x − x₀| ≤
  0.25 m, and the norm of their difference; and the altitude there (a fan's jet is about 1 m
  tall: a vehicle that has sunk below it meets little wind).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from firmware_protocol.state import EAST, EULER, NORTH, P_NED
from firmware_protocol.units import arm_si_from_wire
from station.common.errors import UserError

PROBE_HALF_WIDTH_M = 0.25
"""The wind estimate at x₀ is averaged over |x − x₀| ≤ this."""


@dataclass
class FlightSeries:
    """A flight at its control ticks from the release; arrays of K rows."""

    t_s: np.ndarray
    p_ned_m: np.ndarray
    """(K, 3)"""
    euler_rad: np.ndarray
    """(K, 3) roll, pitch, yaw"""
    wind_hat_ned_mps: np.ndarray
    """(K, 3) the estimator's (NaN where it had none)."""
    u_si: np.ndarray
    """(K, 3) the command in force (N, m, m)."""
    controlled: np.ndarray
    """(K,) True where the controller (not the take-off) chose the command."""
    exit_reason: str
    wind_true_ned_mps: np.ndarray | None = None
    """(K, 3) in simulation; None on hardware."""
    source: str = "truth"
    """"truth" (ground truth) or "mocap" (the measured pose)."""
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def x_m(self) -> np.ndarray:
        return self.p_ned_m[:, NORTH]

    @property
    def y_m(self) -> np.ndarray:
        return self.p_ned_m[:, EAST]

    @property
    def psi_deg(self) -> np.ndarray:
        return np.degrees(self.euler_rad[:, 2])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    def as_dict(self) -> dict[str, Any]:
        """Plain lists (for JSON and for shipping between processes)."""
        out: dict[str, Any] = {
            "t_s": self.t_s.tolist(),
            "p_ned_m": self.p_ned_m.tolist(),
            "euler_rad": self.euler_rad.tolist(),
            "wind_hat_ned_mps": self.wind_hat_ned_mps.tolist(),
            "u_si": self.u_si.tolist(),
            "controlled": self.controlled.tolist(),
            "exit_reason": self.exit_reason,
            "source": self.source,
        }
        if self.wind_true_ned_mps is not None:
            out["wind_true_ned_mps"] = self.wind_true_ned_mps.tolist()
        return out


def series_of_flight(result: Any) -> FlightSeries:
    """The series of a lockstep flight (station/simulation/lockstep.py `FlightResult`)."""
    x = np.asarray(result.x_true, dtype=float).reshape(-1, 12)
    return FlightSeries(
        t_s=np.asarray(result.t_s, dtype=float),
        p_ned_m=x[:, P_NED].copy(),
        euler_rad=x[:, EULER].copy(),
        wind_hat_ned_mps=np.asarray(result.wind_hat_ned_mps, dtype=float).reshape(-1, 3),
        u_si=np.asarray(result.u, dtype=float).reshape(-1, 3),
        controlled=np.asarray(result.controlled, dtype=bool),
        exit_reason=result.exit_reason,
        wind_true_ned_mps=np.asarray(result.wind_true_ned_mps, dtype=float).reshape(-1, 3),
    )


def series_of_log(records: dict[str, list[dict[str, Any]]], source_name: str) -> FlightSeries:
    """The series of a flight log's records (station/runtime/flight_log.py `read_log`): the ticks
    are its /command records stamped with the flight time; the pose at a tick the latest /truth
    record (else /mocap pose) at or before it; UserError when the log holds no released flight."""
    commands = [c for c in records.get("/command", []) if "t_flight_s" in c]
    if not commands:
        raise UserError(
            f"{source_name}: no flight in this log (no command after a release); was the "
            "vehicle released?"
        )
    truth = records.get("/truth", [])
    source = "truth" if truth else "mocap"
    if truth:
        # A real-time log stamps each record on arrival (the record's t_s is the emulator's).
        pose_t = np.array([r.get("received_t_s", r["t_s"]) for r in truth], dtype=float)
        poses = np.array([[*r["p_ned_m"], *r["euler_rad"]] for r in truth], dtype=float)
        winds = np.array([r.get("wind_ned_mps", [math.nan] * 3) for r in truth], dtype=float)
    else:
        mocap = [m for m in records.get("/mocap", []) if m.get("pose_ned") is not None]
        if not mocap:
            raise UserError(f"{source_name}: no pose in this log (neither /truth nor /mocap)")
        pose_t = np.array([m["t_s"] for m in mocap], dtype=float)
        poses = np.array([m["pose_ned"] for m in mocap], dtype=float)
        winds = None
    estimates = records.get("/estimate", [])
    est_t = np.array([e["t_s"] for e in estimates], dtype=float)
    est_w = np.array([e["wind_ned_mps"] for e in estimates], dtype=float).reshape(-1, 3)
    end_t = _end_time(records.get("/events", []))
    last = commands[-1]
    if end_t is not None and end_t > last["t_s"] + 1e-9:
        # The tick that ends the flight sends nothing new: a row with the command in force.
        t_flight = last["t_flight_s"] + end_t - last["t_s"]
        commands = [*commands, {**last, "t_s": end_t, "t_flight_s": t_flight}]
    rows_t, rows_pose, rows_wind, rows_hat, rows_u, rows_ctl = [], [], [], [], [], []
    for c in commands:
        i = int(np.searchsorted(pose_t, c["t_s"] + 1e-9)) - 1
        if i < 0:
            continue
        j = int(np.searchsorted(est_t, c["t_s"] + 1e-9)) - 1
        rows_t.append(float(c["t_flight_s"]))
        rows_pose.append(poses[i])
        rows_wind.append(winds[i] if winds is not None else None)
        hat_fresh = j >= 0 and abs(est_t[j] - c["t_s"]) < 1e-6
        rows_hat.append(est_w[j] if hat_fresh else np.full(3, math.nan))
        rows_u.append(arm_si_from_wire(c["thrust_gf"], c["delta_x_mm"], c["delta_y_mm"]))
        rows_ctl.append(c.get("phase") == "control")
    if not rows_t:
        raise UserError(f"{source_name}: no pose before the flight's commands")
    pose_arr = np.array(rows_pose, dtype=float)
    return FlightSeries(
        t_s=np.array(rows_t),
        p_ned_m=pose_arr[:, :3],
        euler_rad=pose_arr[:, 3:6],
        wind_hat_ned_mps=np.array(rows_hat, dtype=float),
        u_si=np.array(rows_u, dtype=float),
        controlled=np.array(rows_ctl, dtype=bool),
        exit_reason=_exit_reason(records.get("/events", [])),
        wind_true_ned_mps=np.array(rows_wind, dtype=float) if winds is not None else None,
        source=source,
    )


def series_of_log_file(path: str | Path) -> FlightSeries:
    from station.common.log_reader import read_flight_log

    records = {topic: [r for _, r in rows] for topic, rows in read_flight_log(path).items()}
    return series_of_log(records, str(path))


def _end_of(text: str) -> str | None:
    """The exit reason an event's text announces, else None: the lockstep shell's "flight over:
    X" or its abort in words, the real-time station's "FLYING -> ENDED: X" / "-> ABORTED: X"."""
    if text.startswith("flight over: "):
        return text[len("flight over: ") :]
    for marker, prefix in ((" -> ENDED: ", ""), (" -> ABORTED: ", "aborted: ")):
        if marker in text:
            return prefix + text.split(marker, 1)[1]
    lowered = text.lower()
    if "abort" in lowered and not lowered.endswith(("acknowledged", "refused", "unanswered")):
        return f"aborted: {text}"
    return None


def _end_time(events: list[dict[str, Any]]) -> float | None:
    ends = [float(e["t_s"]) for e in events if "t_s" in e and _end_of(str(e.get("text", "")))]
    return ends[0] if ends else None


def _exit_reason(events: list[dict[str, Any]]) -> str:
    for event in events:
        reason = _end_of(str(event.get("text", "")))
        if reason is not None:
            return reason
    return "unknown (the log has no end of flight)"


@dataclass(frozen=True)
class TrialMetrics:
    duration_s: float
    final_x_m: float
    final_y_m: float
    rmse_y_m: float
    rmse_psi_deg: float
    crmse_y_m: float | None
    crmse_psi_deg: float | None
    crmse_window_s: float
    max_abs_psi_deg: float
    corridor_exit: bool
    exit_x_m: float | None
    exit_t_s: float | None
    wind_probe_x_m: float
    wind_est_ned_mps: tuple[float, float, float] | None
    wind_true_ned_mps: tuple[float, float, float] | None
    wind_est_err_mps: float | None
    probe_altitude_m: float | None
    """The mean altitude over the probe window: whether the flight met the jet at its height."""

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def wind_probe_x_m(wind_label: str) -> float:
    """Where the wind estimate is judged: x = 4 m in a headwind, 3 m otherwise (MODEL.md)."""
    return 4.0 if "headwind" in wind_label else 3.0


def crmse(values: np.ndarray) -> float:
    running = np.sqrt(np.cumsum(values**2) / np.arange(1, len(values) + 1))
    return float(running.sum())


def trial_metrics(
    s: FlightSeries,
    *,
    window_s: float,
    lateral_limit_m: float,
    probe_x_m: float,
    dt_s: float = 0.025,
) -> TrialMetrics:
    """The figures of merit of one flight; see the module docstring."""
    if len(s.t_s) == 0:
        nan = math.nan
        return TrialMetrics(0.0, nan, nan, nan, nan, None, None, window_s, nan, False, None, None,
                            probe_x_m, None, None, None, None)  # fmt: skip
    y, psi = s.y_m, s.psi_deg
    out = np.flatnonzero(np.abs(y) >= lateral_limit_m - 1e-9)
    exit_i = int(out[0]) if out.size else None
    n_window = int(math.floor(window_s / dt_s + 1e-9)) + 1
    covered = len(y) >= n_window and (exit_i is None or exit_i >= n_window)
    controlled = psi[s.controlled] if s.controlled.any() else np.array([])
    est, true, err = _probe(s, probe_x_m)
    return TrialMetrics(
        duration_s=s.duration_s,
        final_x_m=float(s.x_m[-1]),
        final_y_m=float(y[-1]),
        rmse_y_m=float(np.sqrt(np.mean(y**2))),
        rmse_psi_deg=float(np.sqrt(np.mean(psi**2))),
        crmse_y_m=crmse(y[:n_window]) if covered else None,
        crmse_psi_deg=crmse(psi[:n_window]) if covered else None,
        crmse_window_s=window_s,
        max_abs_psi_deg=float(np.max(np.abs(controlled))) if controlled.size else math.nan,
        corridor_exit=exit_i is not None,
        exit_x_m=None if exit_i is None else float(s.x_m[exit_i]),
        exit_t_s=None if exit_i is None else float(s.t_s[exit_i]),
        wind_probe_x_m=probe_x_m,
        wind_est_ned_mps=est,
        wind_true_ned_mps=true,
        wind_est_err_mps=err,
        probe_altitude_m=_probe_altitude(s, probe_x_m),
    )


def _probe_altitude(s: FlightSeries, x0: float) -> float | None:
    near = np.abs(s.x_m - x0) <= PROBE_HALF_WIDTH_M
    return float(-np.mean(s.p_ned_m[near, 2])) if near.any() else None


Vec3 = tuple[float, float, float]


def _vec3(values: np.ndarray) -> Vec3:
    return (float(values[0]), float(values[1]), float(values[2]))


def _probe(s: FlightSeries, x0: float) -> tuple[Vec3 | None, Vec3 | None, float | None]:
    near = np.abs(s.x_m - x0) <= PROBE_HALF_WIDTH_M
    hat = s.wind_hat_ned_mps[near]
    hat = hat[np.all(np.isfinite(hat), axis=1)]
    if hat.size == 0:
        return None, None, None
    est = _vec3(hat.mean(axis=0))
    if s.wind_true_ned_mps is None:
        return est, None, None
    true = _vec3(s.wind_true_ned_mps[near].mean(axis=0))
    return est, true, float(np.linalg.norm(np.subtract(est, true)))


def flight_summary(s: FlightSeries, wind_label: str, lateral_limit_m: float) -> dict[str, Any]:
    """One flight judged on its own (`rgblimp report`): the window is the whole flight."""
    return trial_metrics(
        s, window_s=s.duration_s, lateral_limit_m=lateral_limit_m,
        probe_x_m=wind_probe_x_m(wind_label),
    ).as_dict()  # fmt: skip
