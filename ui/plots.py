"""The dashboard's live time plots (viser's uPlot): a scrolling window of the last `WINDOW_S`.

    plots = TimePlots(server, arena)   # builds the charts in a "Plots" folder
    plots.update(snapshot, now_s)      # each dashboard update; redraws at most at `plot_hz`

What is drawn: y and ψ with their targets (y = 0, ψ = 0), altitude and its target (the arena's
release altitude: the MPC's x_des), F, δx, δy as commanded, as the device reports applying and as
the actuator model has them, the wind estimate's three NED components (and the true wind where
the ground-truth link gives it), the solver time per tick against the 25 ms budget (with the
tick's lateness), the device link's round trip and loss.

The rows come from the snapshot's `recent_ticks` (every control tick, station/runtime/snapshot.py),
so nothing is lost between two dashboard reads; `PlotHistory` keeps `WINDOW_S` of them. What is
sent to the browsers is binned to `BIN_S` (10 points a second, the last value of each bin, the
largest for the solver time and lateness so that a spike is not averaged away): 200 points a
series, about 55 kB a redraw for the eight charts (34 float64 arrays), instead of 800 points
a series at the 40 Hz tick.

A value the station does not have (no pose yet, no command sent, no ground truth) is NaN: viser
sends the data as float64 arrays, so uPlot's gaps (null) cannot be sent. uPlot draws no line
through a NaN but takes a series' first value as the start of its range, so a series that starts
with NaN spoils its chart's scale: `chart_data` starts each chart where all its series with data
have it, and hides (legend struck through) a series with no value in the window at all, such as
the true wind on a real vehicle or the command before the first arming.

Threads: `update` runs on the dashboard's update thread only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot as up

from station.params.arena import Arena
from station.runtime.snapshot import StationSnapshot, TickRow

WINDOW_S = 20.0
BIN_S = 0.1
BUDGET_MS = 25.0
"""The control period: a tick's solves must fit in it."""
CAPACITY = 1200
"""Rows kept: 30 s at the 40 Hz tick, more than the window."""
FIELDS = TickRow._fields
_MAX_IN_BIN = ("solve_ms", "late_ms")

# Colours by role, the same in every chart: command, device, model; components n, e, d.
COMMAND, DEVICE, MODEL = "#1f5fbf", "#d9480f", "#7f7f7f"
NORTH, EAST, DOWN = "#1f5fbf", "#d9480f", "#2b8a3e"
TARGET = "#222222"


class PlotHistory:
    """The last rows of the station's ticks, as columns; `window()` bins them for drawing."""

    def __init__(self, capacity: int = CAPACITY) -> None:
        self.capacity = capacity
        self._rows = np.full((capacity, len(FIELDS)), np.nan)
        self._n = 0
        """Rows ever added (the ring's write position is `_n % capacity`)."""
        self.last_t_s = -math.inf

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    def add(self, rows: Sequence[TickRow]) -> int:
        """Append the rows newer than the newest held (a snapshot repeats the last second's);
        a station time going back (another station, a restart) starts the history afresh.
        Returns how many were added."""
        if rows and rows[-1].t_s < self.last_t_s:
            self._n, self.last_t_s = 0, -math.inf
        added = 0
        for row in rows:
            if row.t_s > self.last_t_s:
                self._rows[self._n % self.capacity] = row
                self._n += 1
                self.last_t_s = row.t_s
                added += 1
        return added

    def columns(self) -> np.ndarray:
        """(n, len(FIELDS)) oldest first."""
        n = len(self)
        if self._n <= self.capacity:
            return self._rows[:n]
        start = self._n % self.capacity
        return np.concatenate([self._rows[start:], self._rows[:start]])

    def window(self, span_s: float = WINDOW_S, bin_s: float = BIN_S) -> dict[str, np.ndarray]:
        """The last `span_s` binned to `bin_s`: each column's last value in its bin (the largest
        for the solver time and the lateness); `t_s` is the bin's last tick's time."""
        rows = self.columns()
        if len(rows) == 0:
            return {name: np.zeros(0) for name in FIELDS}
        t = rows[:, 0]
        rows = rows[t > t[-1] - span_s]
        bins = np.floor(rows[:, 0] / bin_s)
        last = np.flatnonzero(np.append(np.diff(bins) != 0, True))
        out = {name: rows[last, i] for i, name in enumerate(FIELDS)}
        starts = np.concatenate([[0], last[:-1] + 1])
        for name in _MAX_IN_BIN:
            col = rows[:, FIELDS.index(name)]
            spans = zip(starts, last, strict=True)
            out[name] = np.array([_nanmax(col[a : b + 1]) for a, b in spans])
        return out


def _nanmax(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.max()) if len(finite) else math.nan


def loss_percent(received: np.ndarray, lost: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """The link's loss over the last second at each point, in % of the frames due then."""
    out = np.full(len(t_s), np.nan)
    for i in range(len(t_s)):
        j = int(np.searchsorted(t_s, t_s[i] - 1.0))
        d_lost, d_rx = lost[i] - lost[j], received[i] - received[j]
        if math.isfinite(d_lost) and math.isfinite(d_rx) and d_lost + d_rx > 0:
            out[i] = 100.0 * d_lost / (d_lost + d_rx)
    return out


@dataclass(frozen=True)
class Chart:
    """One chart: its title, its y axis label(s), and its series (a column or a constant)."""

    title: str
    y_label: str
    series: tuple[tuple[str, str | float, str, bool], ...]
    """(legend label, column name or constant, colour, dashed)."""
    right_label: str = ""
    """A second y scale on the right: series whose label ends with its unit in brackets."""


def _actuator(title: str, symbol: str, stem: str, unit: str) -> Chart:
    """One actuator as commanded, as the device applies it and as the actuator model has it."""
    return Chart(title, f"{symbol} ({unit})", (
        (f"commanded ({unit})", f"{stem}_cmd_{unit}", COMMAND, False),
        (f"device ({unit})", f"{stem}_applied_{unit}", DEVICE, False),
        (f"model ({unit})", f"{stem}_model_{unit}", MODEL, True),
    ))  # fmt: skip


def charts(arena: Arena) -> tuple[Chart, ...]:
    altitude = arena.release.altitude_m
    return (
        Chart("Lateral offset y and heading ψ", "y (m)", (
            ("y (m)", "y_m", NORTH, False),
            ("y target (m)", 0.0, TARGET, True),
            ("ψ (deg)", "psi_deg", EAST, False),
            ("ψ target (deg)", 0.0, EAST, True),
        ), right_label="ψ (deg)"),
        Chart("Altitude", "altitude (m)", (
            ("altitude (m)", "altitude_m", NORTH, False),
            ("target (m)", altitude, TARGET, True),
        )),
        _actuator("Thrust F", "F", "thrust", "gf"),
        _actuator("Moving mass δx", "δx", "delta_x", "mm"),
        _actuator("Moving mass δy", "δy", "delta_y", "mm"),
        Chart("Wind, NED (estimate solid, truth dashed)", "wind (m/s)", (
            ("north (m/s)", "wind_hat_n_mps", NORTH, False),
            ("east (m/s)", "wind_hat_e_mps", EAST, False),
            ("down (m/s)", "wind_hat_d_mps", DOWN, False),
            ("true north (m/s)", "wind_true_n_mps", NORTH, True),
            ("true east (m/s)", "wind_true_e_mps", EAST, True),
            ("true down (m/s)", "wind_true_d_mps", DOWN, True),
        )),
        Chart("Solver time per tick", "time (ms)", (
            ("solve (ms)", "solve_ms", COMMAND, False),
            ("tick late (ms)", "late_ms", DEVICE, False),
            (f"budget {BUDGET_MS:g} ms", BUDGET_MS, "#c92a2a", True),
        )),
        Chart("Device link", "round trip (ms)", (
            ("round trip (ms)", "rtt_ms", COMMAND, False),
            ("loss, last 1 s (%)", "loss_pct", DEVICE, False),
        ), right_label="loss (%)"),
    )  # fmt: skip


class TimePlots:
    """See the module docstring."""

    def __init__(
        self,
        server: viser.ViserServer,
        arena: Arena,
        *,
        plot_hz: float = 15.0,
        expanded: bool = True,
        order: float | None = None,
    ) -> None:
        self.history = PlotHistory()
        self.period_s = 1.0 / plot_hz
        self._last_draw = -math.inf
        self.draws = 0
        self.charts = charts(arena)
        self.handles: list[viser.GuiUplotHandle] = []
        self._shown = [tuple(True for _ in chart.series) for chart in self.charts]
        empty = np.zeros(2)
        with server.gui.add_folder("Plots (last 20 s)", expand_by_default=expanded, order=order):
            for chart in self.charts:
                self.handles.append(
                    server.gui.add_uplot(
                        (np.array([0.0, 1.0]), *([empty] * len(chart.series))),
                        _series(chart),
                        title=chart.title,
                        scales=_scales(chart),
                        axes=_axes(chart),
                        legend=up.Legend(show=True, live=False),
                        cursor=up.Cursor(show=False),
                        aspect=2.0,
                    )
                )

    def update(self, snap: StationSnapshot, now_s: float) -> bool:
        """Take the snapshot's new ticks; redraw if `period_s` has passed (`now_s`: the caller's
        monotonic clock). Returns whether it redrew."""
        self.history.add(snap.recent_ticks)
        # 0.9: a draw due between two of the caller's updates is made at the earlier one.
        if now_s - self._last_draw < 0.9 * self.period_s or len(self.history) < 2:
            return False
        self._last_draw = now_s
        win = self.history.window()
        t = win["t_s"]
        if len(t) < 2:
            return False
        win["psi_deg"] = np.degrees(win["psi_rad"])
        win["loss_pct"] = loss_percent(win["link_received"], win["link_lost"], t)
        for i, (chart, handle) in enumerate(zip(self.charts, self.handles, strict=True)):
            data, shown = chart_data(chart, win)
            if shown != self._shown[i]:
                handle.series = _series(chart, shown)
                self._shown[i] = shown
            handle.data = data
        self.draws += 1
        return True


def chart_data(
    chart: Chart, win: dict[str, np.ndarray]
) -> tuple[tuple[np.ndarray, ...], tuple[bool, ...]]:
    """The chart's (x, *series) arrays from the window's columns, starting where every series
    with data has it, and which series have data (see the module docstring)."""
    t = win["t_s"]
    columns = [
        np.full(len(t), float(src)) if isinstance(src, float) else win[src]
        for _, src, _, _ in chart.series
    ]
    finite = [np.isfinite(c) for c in columns]
    shown = tuple(bool(f.any()) for f in finite)
    start = max((int(np.argmax(f)) for f, on in zip(finite, shown, strict=True) if on), default=0)
    start = min(start, max(0, len(t) - 2))
    return (t[start:], *(c[start:] for c in columns)), shown


def _series(chart: Chart, shown: tuple[bool, ...] | None = None) -> tuple[up.Series, ...]:
    out = [up.Series(label="station time (s)")]
    for i, (label, _, colour, dashed) in enumerate(chart.series):
        s = up.Series(label=label, stroke=colour, width=1.5, scale=_scale_of(chart, label))
        s["show"] = True if shown is None else shown[i]
        if dashed:
            s["dash"] = (6.0, 4.0)
        out.append(s)
    return tuple(out)


def _scale_of(chart: Chart, label: str) -> str:
    unit = chart.right_label.split("(")[-1].rstrip(")") if chart.right_label else ""
    return "right" if unit and label.endswith(f"({unit})") else "y"


def _scales(chart: Chart) -> dict[str, up.Scale]:
    scales = {"x": up.Scale(time=False, auto=True), "y": up.Scale(auto=True)}
    if chart.right_label:
        scales["right"] = up.Scale(auto=True)
    return scales


def _axes(chart: Chart) -> tuple[up.Axis, ...]:
    axes = [up.Axis(label="station time (s)", scale="x"), up.Axis(label=chart.y_label, scale="y")]
    if chart.right_label:
        grid = up.Axis_Grid(show=False)
        axes.append(up.Axis(label=chart.right_label, scale="right", side=1, grid=grid))
    return tuple(axes)
