"""`rgblimp campaign`: the paper's experiment in one command (station/experiments/campaign.py).

Flies every controller in every wind, `--trials` seeded trials each, in lockstep on the emulated
plant, on this machine's cores (`--jobs`) or a Dask cluster (`--scheduler`), and prints per
controller and wind the mean ± std over trials beside the paper's figures, then the paper's
qualitative claims checked against them. `--figures DIR` writes the analogues of the paper's
Fig. 6-8 (station/experiments/figures.py). `--mismatch` flies a plant whose vehicle is off the
station's model (station/params/mismatch.py).

JSON (`--json`): {"rows": [{"controller", "wind", "trials", "final_y_m": [per trial],
"final_y_mean_m", "final_y_std_m", "rmse_y_m", "rmse_psi_deg", "crmse_y_m", "crmse_psi_deg",
"corridor_exits", "wind_est_err_mps", ...}, ...], "elapsed_s", "executor", "claims", "flights",
"seed", "vehicle", "mismatch", "figures", "learn"} (`station.experiments.campaign.row` lists every
key of a row). `--learn` (station/experiments/learning.py) flies each condition's trials in order,
each with the wind map of the earlier ones, and adds to each row "learning" (per trial {"trial",
"seed", "final_y_m", "map_flights", "map_error_before", "map_error_after", "map_samples"}),
"map_error_before_mps" and "map_error_after_mps" (per trial, RMS m/s). `--wind-map FILE` (the
report's "wind_map") is the map every trial of `mhe-mpc-map` flies with (with `--learn`, the first
trial's, then added to); the other controllers ignore it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

from station.commands.outputs import writable_dir
from station.commands.wind_map import load_option
from station.commands.winds import FILE_HELP, selected_winds
from station.common.errors import UserError
from station.common.jsonable import jsonable
from station.experiments import campaign as c
from station.experiments import learning
from station.experiments.executors import Executor, default_jobs, run_all
from station.flight import catalogue
from station.params.arena import load_arena
from station.params.mismatch import NONE, load_mismatch, presets
from station.params.vehicle import load_vehicle


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "campaign", help="the paper's experiment: every controller in every wind, many trials"
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument(
        "--controllers",
        default=",".join(c.CONTROLLERS),
        help=f"comma-separated, from {', '.join(catalogue.NAMES)} (default %(default)s)",
    )
    p.add_argument(
        "--winds",
        default=",".join(c.WINDS),
        help="comma-separated scenarios or wind files (default %(default)s)",
    )
    p.add_argument(
        "--wind-file",
        action="append",
        default=[],
        metavar="F",
        help=FILE_HELP + "; flown instead of --winds (repeat for several)",
    )
    p.add_argument("--trials", type=int, default=c.TRIALS, help="trials per cell (%(default)s)")
    p.add_argument("--seed", type=int, default=0, help="the campaign's seed (default 0)")
    p.add_argument(
        "--mismatch",
        default=NONE,
        help=f"the plant's vehicle off the model: a preset ({', '.join(presets())}) "
        "or a mismatch file (default none)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=default_jobs(),
        help="local worker processes (default: all cores, %(default)s)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:8786",
        help="run on this Dask scheduler's workers instead",
    )
    p.add_argument(
        "--scheduler-timeout", type=float, default=10.0, help="s to reach the scheduler (10)"
    )
    p.add_argument("--figures", default=None, metavar="DIR", help="write the figures (PNG) here")
    p.add_argument(
        "--learn",
        action="store_true",
        help="fly each condition's trials in order, each with the wind map of the earlier ones",
    )
    p.add_argument(
        "--wind-map",
        default=None,
        metavar="FILE",
        help="a wind map for mhe-mpc-map: every trial's (with --learn: the first's, then learned)",
    )
    p.add_argument("--vehicle", default="rgblimp-q")
    p.add_argument("--arena", default="paper", help="an arena name or file (default paper)")
    p.add_argument("--time-limit", type=float, default=20.0, help="s per flight (default 20)")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a progress bar on stderr (default: when stderr is a terminal)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    controllers = catalogue.parse_names(args.controllers, "--controllers")
    winds = selected_winds(args.winds, args.wind_file)
    if args.trials < 1:
        raise UserError(f"--trials must be at least 1, got {args.trials}")
    if not args.time_limit > 0:
        raise UserError(f"--time-limit must be positive, got {args.time_limit}")
    params = load_vehicle(args.vehicle)
    if params.arm is None:
        raise UserError(f"--vehicle {args.vehicle}: the campaign flies a vehicle with the arm")
    mismatch = load_mismatch(args.mismatch, params)
    arena = load_arena(args.arena)
    executor = Executor(
        jobs=args.jobs, scheduler=args.scheduler, connect_timeout_s=args.scheduler_timeout
    )
    figures = Path(args.figures) if args.figures else None
    if figures is not None:
        writable_dir(figures, "--figures")
    specs = c.plan(
        controllers,
        winds,
        args.trials,
        args.seed,
        vehicle=args.vehicle,
        mismatch=mismatch,
        arena=arena,
        time_limit_s=args.time_limit,
    )
    wind_map = load_option(args.wind_map, arena)
    start = time.perf_counter()
    learned: list[list[learning.LearnedTrial]] = []
    if args.learn:
        learned = run_all(
            partial(learning.fly_chain, start=wind_map), learning.chains(specs), executor,
            progress=args.progress, label="conditions",
        )  # fmt: skip
        outcomes = [t.outcome for chain in learned for t in chain]
    else:
        fly = partial(c.fly_trial, wind_map=wind_map)
        outcomes = run_all(fly, specs, executor, progress=args.progress)
    elapsed = time.perf_counter() - start
    rows = c.campaign_rows(outcomes)
    if args.learn:
        _add_learning(rows, learned)
    written: list[str] = []
    if figures is not None:
        from station.experiments.figures import campaign_figures

        written = [str(p) for p in campaign_figures(outcomes, rows, figures)]
    report = {
        "rows": rows,
        "elapsed_s": elapsed,
        "executor": executor.name,
        "executor_detail": executor.describe(),
        "flights": len(specs),
        "seed": args.seed,
        "vehicle": args.vehicle,
        "mismatch": None if mismatch is None else mismatch.as_dict(),
        "claims": c.claims(rows),
        "figures": written,
        "learn": args.learn,
        "wind_map": args.wind_map,
    }
    if args.json:
        json.dump(jsonable(report), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print_report(report)
    return 0


def _add_learning(rows: list[dict[str, Any]], learned: list[list[learning.LearnedTrial]]) -> None:
    """Each row's learning curve: "learning" (per trial, learning.LearnedTrial.record),
    "map_error_before_mps" and "map_error_after_mps" (per trial, the RMS; None where unknown)."""
    by_cell = {
        (chain[0].outcome.spec.controller, chain[0].outcome.spec.wind): chain
        for chain in learned
        if chain
    }
    for r in rows:
        records = [t.record for t in by_cell.get((r["controller"], r["wind_scenario"]), [])]
        r["learning"] = records
        for key in ("before", "after"):
            r[f"map_error_{key}_mps"] = [
                None if t[f"map_error_{key}"] is None else t[f"map_error_{key}"]["rms_mps"]
                for t in records
            ]


def _rms(value: float | None) -> str:
    return "—" if value is None else f"{value:.3f}"


def print_learning(rows: list[dict[str, Any]]) -> None:
    print("| controller | wind | trial | map flights | final y (m) | map err before (m/s) "
          "| map err after (m/s) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        for t, before, after in zip(
            r["learning"], r["map_error_before_mps"], r["map_error_after_mps"], strict=True
        ):
            print(
                f"| {r['controller']} | {r['wind']} | {t['trial'] + 1} | {t['map_flights']} "
                f"| {t['final_y_m']:+.2f} | {_rms(before)} | {_rms(after)} |"
            )


def _pm(mean: float | None, std: float | None, fmt: str) -> str:
    if mean is None:
        return "—"
    return f"{mean:{fmt}} ± {std or 0.0:{fmt[1:] if fmt.startswith('+') else fmt}}"


def print_report(report: dict[str, Any]) -> None:
    mismatch = report["mismatch"]
    print(
        f"{report['flights']} flights of {report['vehicle']}"
        + (f" (plant mismatch {mismatch['name']})" if mismatch else "")
        + f", seed {report['seed']}, on {report['executor']}: {report['elapsed_s']:.1f} s"
    )
    print(
        "| controller | wind | trials | final y (m) | paper | RMSE y (m) | RMSE ψ (°) "
        "| cRMSE y (m) | cRMSE ψ (°) | window (s) | corridor exits (at x m) | wind err (m/s) "
        "| altitude at the probe (m) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in report["rows"]:
        paper = r["paper"].get("final_y_m")
        exits = str(r["corridor_exits"])
        if r["exit_x_m"]:
            exits += " (" + ", ".join(f"{x:.1f}" for x in r["exit_x_m"]) + ")"
        err = "—" if r["wind_est_err_mps"] is None else f"{r['wind_est_err_mps']:.2f}"
        altitude = "—" if r["probe_altitude_m"] is None else f"{r['probe_altitude_m']:.2f}"
        print(
            f"| {r['controller']} | {r['wind']} | {r['trials']} "
            f"| {_pm(r['final_y_mean_m'], r['final_y_std_m'], '+.2f')} "
            f"| {'' if paper is None else f'{paper:+.2f}'} "
            f"| {_pm(r['rmse_y_m'], r['rmse_y_std_m'], '.2f')} "
            f"| {_pm(r['rmse_psi_deg'], r['rmse_psi_std_deg'], '.1f')} "
            f"| {_pm(r['crmse_y_m'], r['crmse_y_std_m'], '.1f')} "
            f"| {_pm(r['crmse_psi_deg'], r['crmse_psi_std_deg'], '.0f')} "
            f"| {r['crmse_window_s']:.2f} | {exits} | {err} "
            f"| {altitude} |"
        )
    print()
    for claim in report["claims"]:
        verdict = {True: "holds", False: "does NOT hold", None: "cannot tell"}[claim["holds"]]
        figures = ", ".join(
            f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
            for k, v in claim["figures"].items()
            if not isinstance(v, list)
        )
        print(
            f"- {claim['claim']} ({claim['wind']}): {verdict}" + (f"; {figures}" if figures else "")
        )
    for path in report["figures"]:
        print(f"figure: {path}")
    if report["learn"]:
        print()
        print_learning(report["rows"])
