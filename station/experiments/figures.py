"""The campaign's and a flight log's figures (PNG, matplotlib): analogues of the paper's Fig. 6-8.

- `fig6_<wind>.png`: y, ψ and the wind estimate against x, the mean over a controller's trials
  with a ±1 std band (each trial interpolated onto a 5 cm grid in x; a point is drawn where at
  least one trial reached it), the true wind dashed (simulation). The wind component shown is the
  one along the fan: v_w,x in a headwind, v_w,y otherwise.
- `fig7_<wind>.png`: one trial (the first) of each controller against time: y, ψ and the inputs
  F, δx, δy as commanded.
- `fig8_<wind>.png`: cRMSE of y and of ψ against time (mean ± std over trials; a trial counts
  while it flies, so the mean steps where one ends), the campaign's cRMSE window dotted, with the
  average RMSE per controller as bars.

`flight_figures` draws the same three for one flight (`rgblimp report`). Matplotlib runs with its
file-only Agg back end; nothing opens a window.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from station.experiments.series import FlightSeries

GRID_STEP_M = 0.05
COLOURS = {"open-loop": "#7f7f7f", "pid": "#1f77b4", "mhe-mpc": "#d62728"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "-", text).strip("-")


def _colour(controller: str, index: int) -> str:
    return COLOURS.get(controller, f"C{index + 3}")


def _component(wind_label: str) -> tuple[int, str]:
    return (0, "v_w,x") if "headwind" in wind_label else (1, "v_w,y")


def _along_x(
    series: Sequence[FlightSeries], values: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and std of `values` (one array per flight) on a common grid in x."""
    x_max = max((float(np.max(s.x_m)) for s in series), default=0.0)
    grid = np.arange(0.0, max(x_max, GRID_STEP_M) + 1e-9, GRID_STEP_M)
    stack = np.full((len(series), grid.size), np.nan)
    for i, (s, v) in enumerate(zip(series, values, strict=True)):
        x = np.maximum.accumulate(s.x_m)  # the path may hesitate; keep x monotonic
        keep = np.concatenate([[True], np.diff(x) > 1e-6]) & np.isfinite(v)
        if keep.sum() < 2:
            continue
        inside = (grid >= x[keep][0]) & (grid <= x[keep][-1])
        stack[i, inside] = np.interp(grid[inside], x[keep], v[keep])
    with np.errstate(invalid="ignore"), _quiet():
        return grid, np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)


@contextmanager
def _quiet() -> Iterator[None]:
    """np.nanmean of an all-NaN column warns; a column no flight reached is simply not drawn."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _band(
    ax: Any, x: np.ndarray, mean: np.ndarray, std: np.ndarray, colour: str, label: str
) -> None:
    ax.plot(x, mean, color=colour, label=label, lw=1.5)
    ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2, lw=0)


def fig6(groups: dict[str, list[FlightSeries]], wind: str, path: Path, limit_m: float) -> Path:
    plt = _pyplot()
    k, name = _component(wind)
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for i, (controller, flights) in enumerate(groups.items()):
        colour = _colour(controller, i)
        label = f"{controller} (n={len(flights)})"
        _band(axes[0], *_along_x(flights, [s.y_m for s in flights]), colour, label)
        _band(axes[1], *_along_x(flights, [s.psi_deg for s in flights]), colour, label)
        hats = [s.wind_hat_ned_mps[:, k] for s in flights]
        if any(np.any(np.isfinite(h) & (h != 0)) for h in hats):
            _band(axes[2], *_along_x(flights, hats), colour, f"{controller} estimate")
    truths = [s for flights in groups.values() for s in flights if s.wind_true_ned_mps is not None]
    if truths:
        grid, mean, _ = _along_x(truths, [s.wind_true_ned_mps[:, k] for s in truths])  # type: ignore[index]
        axes[2].plot(grid, mean, "k--", lw=1, label="true wind (mean)")
    for y in (-limit_m, limit_m):
        axes[0].axhline(y, color="k", lw=0.5, ls=":")
    axes[0].set_ylabel("y (m)")
    axes[1].set_ylabel("ψ (°)")
    axes[2].set_ylabel(f"{name} (m/s)")
    axes[2].set_xlabel("x (m)")
    axes[0].set_title(f"{wind}: mean ± std over trials against x")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def fig7(groups: dict[str, FlightSeries], wind: str, path: Path) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(5, 1, figsize=(7, 10), sharex=True)
    for i, (controller, s) in enumerate(groups.items()):
        colour = _colour(controller, i)
        axes[0].plot(s.t_s, s.y_m, color=colour, label=controller)
        axes[1].plot(s.t_s, s.psi_deg, color=colour, label=controller)
        axes[2].step(s.t_s, s.u_si[:, 0] / 9.80665e-3, where="post", color=colour, label=controller)
        axes[3].step(s.t_s, s.u_si[:, 1] * 1e3, where="post", color=colour, label=controller)
        axes[4].step(s.t_s, s.u_si[:, 2] * 1e3, where="post", color=colour, label=controller)
    labels = ("y (m)", "ψ (°)", "F (gf)", "δx (mm)", "δy (mm)")
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"{wind}: one trial against time, with the inputs")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def _running_crmse(values: np.ndarray) -> np.ndarray:
    running = np.sqrt(np.cumsum(values**2) / np.arange(1, len(values) + 1))
    return np.cumsum(running)


def fig8(
    groups: dict[str, list[FlightSeries]], wind: str, path: Path, window_s: float | None = None
) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), gridspec_kw={"width_ratios": [3, 1]})
    names = list(groups)
    for row, (getter, unit) in enumerate(((lambda s: s.y_m, "m"), (lambda s: s.psi_deg, "°"))):
        means = []
        for i, (controller, flights) in enumerate(groups.items()):
            curves = [_running_crmse(getter(s)) for s in flights]
            n = max(len(c) for c in curves)
            stack = np.full((len(curves), n), np.nan)
            for j, curve in enumerate(curves):
                stack[j, : len(curve)] = curve
            with _quiet():
                mean, std = np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)
            t = flights[int(np.argmax([len(s.t_s) for s in flights]))].t_s[:n]
            _band(axes[row, 0], t, mean, std, _colour(controller, i), controller)
            means.append(float(np.mean([math.sqrt(np.mean(getter(s) ** 2)) for s in flights])))
        if window_s is not None:
            axes[row, 0].axvline(window_s, color="k", lw=0.8, ls=":", label="cRMSE window")
        axes[row, 0].set_ylabel(f"cRMSE {'y' if row == 0 else 'ψ'} ({unit})")
        axes[row, 0].grid(alpha=0.3)
        axes[row, 0].legend(fontsize=7)
        bars = axes[row, 1].bar(range(len(names)), means,
                                color=[_colour(n, i) for i, n in enumerate(names)])  # fmt: skip
        axes[row, 1].bar_label(bars, fmt="%.2f", fontsize=7)
        axes[row, 1].set_xticks(range(len(names)), names, rotation=30, fontsize=7)
        axes[row, 1].set_ylabel(f"mean RMSE ({unit})")
    axes[1, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(f"{wind}: cumulative RMSE against time")
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def campaign_figures(
    outcomes: Sequence[Any], rows: Sequence[dict[str, Any]], out: Path
) -> list[Path]:
    """Fig. 6-8 for every wind of a campaign's outcomes (station/experiments/campaign.py)."""
    out.mkdir(parents=True, exist_ok=True)
    by_wind: dict[str, dict[str, list[Any]]] = {}
    labels: dict[str, str] = {r["wind_scenario"]: r["wind"] for r in rows}
    for o in outcomes:
        by_wind.setdefault(o.spec.wind, {}).setdefault(o.spec.controller, []).append(o)
    written = []
    for wind, cells in by_wind.items():
        label = labels.get(wind, wind)
        limit = next(iter(cells.values()))[0].spec.arena.limits.lateral_limit_m
        series = {
            c: [o.series for o in sorted(v, key=lambda o: o.spec.trial)] for c, v in cells.items()
        }
        slug = _slug(label)
        written.append(fig6(series, label, out / f"fig6_{slug}.png", limit))
        written.append(fig7({c: s[0] for c, s in series.items()}, label, out / f"fig7_{slug}.png"))
        window = next((r["crmse_window_s"] for r in rows if r["wind_scenario"] == wind), None)
        written.append(fig8(series, label, out / f"fig8_{slug}.png", window))
    return written


def flight_figures(s: FlightSeries, label: str, out: Path, limit_m: float, name: str) -> list[Path]:
    """The three figures for one flight (`rgblimp report`)."""
    out.mkdir(parents=True, exist_ok=True)
    slug = _slug(label)
    return [
        fig6({name: [s]}, label, out / f"fig6_{slug}.png", limit_m),
        fig7({name: s}, label, out / f"fig7_{slug}.png"),
        fig8({name: [s]}, label, out / f"fig8_{slug}.png"),
    ]
