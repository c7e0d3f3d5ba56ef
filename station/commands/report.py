"""`rgblimp report LOG.mcap`: the campaign's figures of merit and figures from one flight log.

The same code as `rgblimp campaign` judges the flight (station/experiments/series.py): a log of
the real-time station on hardware (judged on the mocap pose), of an emulated flight (on the
emulator's ground truth, when the log has it) or of a lockstep flight (`rgblimp fly --lockstep
--log F`). The cRMSE window is the whole flight; `--window S` sets another (to compare with a
campaign's row, give its `crmse_window_s`). `--wind` names the wind flown, which sets where the
wind estimate is judged (x = 4 m in a headwind, else 3 m).

JSON (`--json`): {"file", "source" ("truth" or "mocap"), "ticks", "exit_reason", "wind",
"metrics": {"duration_s", "final_x_m", "final_y_m", "rmse_y_m", "rmse_psi_deg", "crmse_y_m",
"crmse_psi_deg", "crmse_window_s", "max_abs_psi_deg", "corridor_exit", "exit_x_m", "exit_t_s",
"wind_probe_x_m", "wind_est_ned_mps", "wind_true_ned_mps", "wind_est_err_mps"}, "figures"}.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from station.commands.outputs import writable_dir
from station.common.errors import UserError
from station.common.jsonable import jsonable
from station.experiments.series import series_of_log_file, trial_metrics, wind_probe_x_m
from station.params.arena import load_arena


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("report", help="a flight log's figures of merit and figures")
    p.add_argument("log", help="an MCAP flight log (rgblimp station/fly --log)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--figures", default=None, metavar="DIR", help="write the figures (PNG) here")
    p.add_argument("--wind", default="unknown", help="the wind flown (sets the probe point)")
    p.add_argument("--window", type=float, default=None, help="cRMSE window, s (whole flight)")
    p.add_argument("--arena", default="paper", help="an arena name or file (its lateral limit)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.window is not None and not args.window > 0:
        raise UserError(f"--window must be positive, got {args.window}")
    arena = load_arena(args.arena)
    figures = Path(args.figures) if args.figures else None
    if figures is not None:
        writable_dir(figures, "--figures")
    series = series_of_log_file(args.log)
    limit = arena.limits.lateral_limit_m
    metrics = trial_metrics(
        series,
        window_s=series.duration_s if args.window is None else args.window,
        lateral_limit_m=limit,
        probe_x_m=wind_probe_x_m(args.wind),
    ).as_dict()
    written: list[str] = []
    if figures is not None:
        from station.experiments.figures import flight_figures

        label = Path(args.log).stem
        written = [str(p) for p in flight_figures(series, label, figures, limit, "flight")]
    report = {
        "file": str(args.log),
        "source": series.source,
        "ticks": len(series.t_s),
        "exit_reason": series.exit_reason,
        "wind": args.wind,
        "metrics": metrics,
        "figures": written,
    }
    if args.json:
        json.dump(jsonable(report), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
        return 0
    m = metrics
    print(
        f"{args.log}: {len(series.t_s)} ticks, {m['duration_s']:.2f} s, judged on {series.source}"
    )
    print(f"ended: {series.exit_reason}")
    print(f"final x {m['final_x_m']:.2f} m, final y {m['final_y_m']:+.3f} m")
    print(f"RMSE y {m['rmse_y_m']:.3f} m, RMSE ψ {m['rmse_psi_deg']:.2f}°")
    if m["crmse_y_m"] is not None:
        print(
            f"cRMSE over {m['crmse_window_s']:.2f} s: y {m['crmse_y_m']:.1f} m, "
            f"ψ {m['crmse_psi_deg']:.0f}°"
        )
    else:
        print(f"cRMSE: the flight is shorter than the {m['crmse_window_s']:.2f} s window")
    if m["corridor_exit"]:
        print(f"left the corridor at x = {m['exit_x_m']:.2f} m, t = {m['exit_t_s']:.2f} s")
    if m["wind_est_ned_mps"] is not None:
        est = ", ".join(f"{v:+.2f}" for v in m["wind_est_ned_mps"])
        line = f"wind estimate at x = {m['wind_probe_x_m']:g} m: ({est}) m/s"
        if m["wind_est_err_mps"] is not None:
            line += f", {m['wind_est_err_mps']:.2f} m/s from the true wind"
        print(line)
    for path in written:
        print(f"figure: {path}")
    return 0
