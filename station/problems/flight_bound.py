"""The best any controller could do: one optimal-control problem over the whole flight.

A controller is judged against targets (e.g. "hold the heading within 5° and end within 0.35 m of
the line in the crosswind"). Whether a target can be met at all on a given vehicle, actuator set
and wind is a separate question, and this module answers it: it solves for the whole remaining
flight at once (from the end of the take-off to the arena's end) with the TRUE dynamics, the true
mean wind field everywhere, and the actuators' limits, minimising the final lateral offset subject
to the constraints the target states. No real controller knows more, so none can do better than
this bound (up to the solver finding the global optimum: it is a local solution from the best of
several starts, reported as such).

Two bounds are computed:
    * anticipating: the optimiser may prepare for a wind it cannot have felt yet (move upwind and
      crab before reaching the jet). A bound for a controller given a map of the wind.
    * non-anticipating: until the vehicle first meets the wind (the mean speed on its line of
      flight reaches `onset_speed_mps`), it must hold the line (|y| ≤ `hold_y_m`,
      |ψ| ≤ `hold_psi_deg`), as a controller that only knows the wind it has measured does;
      from then on it knows the future exactly. A bound for the MHE-MPC and the PID.

Modelling, stated so the bound is what it claims:
    * the vehicle: `station.model.dynamics.VehicleModel` unsaturated (the plant's equations), RK4;
    * the wind: a symbolic function of position (the plant's mean field, no turbulence);
    * the actuators, relaxed so the bound stays a bound: thrust follows its command with the
      plant's first-order lag (exactly); each moving mass may move at any speed up to the plant's
      rate limit (the plant's lag only slows it further), within the arm's range;
    * the flight ends when x reaches the arena's end; its duration is free.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from firmware_protocol.state import DOWN, EAST, HEAVE, NORTH, P_NED, PITCH, ROLL, SURGE, SWAY, YAW
from station.model.dynamics import NX, VehicleModel
from station.params.arena import paper_arena
from station.params.vehicle import GF_TO_N, VehicleParams

MIN_COARSE_STEPS = 20
"""Coarser grids integrate the 7 s flight too roughly to guide the fine one."""

WindExpression = Callable[[ca.SX], ca.SX | ca.DM]
"""Mean wind (NED, m/s, 3-vector) at a symbolic NED position (a constant wind: a DM)."""


@dataclass(frozen=True)
class BoundSettings:
    max_abs_psi_deg: float = 5.0
    """|ψ| stays within this over the whole controlled flight."""
    altitude_m: float = field(default_factory=lambda: paper_arena().release.altitude_m)
    altitude_band_m: float | None = 0.3
    """|altitude − altitude_m| stays within this (None: only the floor and the state bounds)."""
    floor_altitude_m: float = 0.2
    """Altitude stays above this always (without it the optimum dives through the floor)."""
    arena_end_x_m: float = field(default_factory=lambda: paper_arena().limits.length_m)
    thrust_time_constant_s: float = 0.1
    mass_rate_limit_mps: float = 0.1
    onset_x_m: float | None = None
    """Non-anticipating bound: hold the line until x reaches this (None: anticipating)."""
    hold_y_m: float = 0.02
    hold_psi_deg: float = 0.6
    steps: int = 90
    """Intervals of the whole flight (about 80 ms each for a 7 s flight): as fine as the bound
    needs, checked by replaying it on the plant's finer steps (docs/experiments.md, Performance
    bound)."""
    max_iterations: int = 1000

    def __post_init__(self) -> None:
        if not (self.max_abs_psi_deg > 0 and self.steps >= 10 and self.arena_end_x_m > 0):
            raise ValueError("BoundSettings: max_abs_psi_deg > 0, steps ≥ 10, arena_end_x_m > 0")
        if self.altitude_band_m is not None and not self.altitude_band_m > 0:
            raise ValueError(
                f"BoundSettings.altitude_band_m must be > 0, got {self.altitude_band_m}"
            )


@dataclass(frozen=True)
class BoundResult:
    success: bool
    """The solver converged (a local optimum that meets every constraint)."""
    status: str
    iterations: int
    t_s: np.ndarray
    """(K+1,) from the start of the bound (the end of the take-off)."""
    x: np.ndarray
    """(K+1, 12) the optimal trajectory."""
    applied: np.ndarray
    """(K+1, 3) the actuators' state: thrust N, δx m, δy m."""
    thrust_command_n: np.ndarray
    """(K,) the thrust commands (held over each interval)."""

    @property
    def final_y_m(self) -> float:
        return float(self.x[-1, EAST])

    @property
    def max_abs_psi_deg(self) -> float:
        return float(np.degrees(np.abs(self.x[:, YAW]).max()))

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def summary(self) -> dict[str, object]:
        altitude = -self.x[:, DOWN]
        return {
            "success": self.success,
            "status": self.status,
            "iterations": self.iterations,
            "final_y_m": self.final_y_m,
            "final_abs_y_m": abs(self.final_y_m),
            "max_abs_y_m": float(np.abs(self.x[:, EAST]).max()),
            "max_abs_psi_deg": self.max_abs_psi_deg,
            "duration_s": self.duration_s,
            "min_altitude_m": float(altitude.min()),
            "max_altitude_m": float(altitude.max()),
        }


def onset_x_m(
    wind: Callable[[np.ndarray], np.ndarray],
    altitude_m: float,
    speed_mps: float,
    x_end_m: float | None = None,
) -> float | None:
    """Where a vehicle flying along y = 0 first meets a mean wind of `speed_mps` before the
    arena's end (`x_end_m`, the arena file's by default); None: never."""
    end = paper_arena().limits.length_m if x_end_m is None else x_end_m
    for x in np.arange(0.0, end, 0.01):
        if np.linalg.norm(wind(np.array([x, 0.0, -altitude_m]))) >= speed_mps:
            return float(x)
    return None


def _guess(
    opti: ca.Opti,
    variables: tuple[ca.MX, ca.MX, ca.MX, ca.MX, ca.MX],
    start: np.ndarray,
    duration_s: float,
    arena_end_x_m: float,
    previous: BoundResult | None,
) -> None:
    """A straight flight to the arena's end in `duration_s`, or `previous` (another grid)
    interpolated onto this one."""
    x_var, a_var, thrust_cmd, mass_rate, t_var = variables
    steps = x_var.shape[1] - 1
    along = np.linspace(0.0, 1.0, steps + 1)
    if previous is not None:
        old = previous.t_s / previous.t_s[-1]
        x = np.array([np.interp(along, old, previous.x[:, i]) for i in range(NX)])
        a = np.array([np.interp(along, old, previous.applied[:, i]) for i in range(3)])
        opti.set_initial(t_var, previous.duration_s)
        opti.set_initial(x_var, x)
        opti.set_initial(a_var, a)
        opti.set_initial(thrust_cmd, a[0, :-1])
        opti.set_initial(mass_rate, np.diff(a[1:], axis=1) / (previous.duration_s / steps))
        return
    opti.set_initial(t_var, duration_s)
    opti.set_initial(x_var, np.tile(start[:NX, None], (1, steps + 1)))
    opti.set_initial(x_var[NORTH, :], start[NORTH] + (arena_end_x_m - start[NORTH]) * along)
    opti.set_initial(x_var[SURGE, :], 1.0)
    opti.set_initial(a_var, np.tile(start[NX:, None], (1, steps + 1)))
    opti.set_initial(thrust_cmd, start[NX])


def solve_bound(
    params: VehicleParams,
    wind: WindExpression,
    start_state: np.ndarray,
    start_applied: np.ndarray,
    settings: BoundSettings,
    guesses_s: tuple[float, ...] = (6.5, 8.0),
) -> BoundResult:
    """The bound from `start_state` (12, the plant's state) with the actuators at `start_applied`
    ([F N, δx m, δy m]).

    Local optima are real here (different starts end at different bounds: docs/experiments.md,
    Performance bound), so the full grid is solved from a straight guess and, when it is fine
    enough to coarsen (≥ 3 × MIN_COARSE_STEPS intervals), once more from the best of the straight
    guesses of each duration solved on a grid a third as fine; the best converged solution is
    returned."""
    if params.arm is None:
        raise ValueError("the performance bound needs a vehicle with the moving-mass arm")
    args = (params, wind, start_state, start_applied)
    fine = [_solve_once(*args, settings, guesses_s[0])]
    if settings.steps >= 3 * MIN_COARSE_STEPS:
        coarse = dataclasses.replace(settings, steps=settings.steps // 3)
        candidates = [_solve_once(*args, coarse, duration_s) for duration_s in guesses_s]
        fine.append(_solve_once(*args, settings, guesses_s[0], min(candidates, key=_rank)))
    return min(fine, key=_rank)


def _rank(result: BoundResult) -> tuple[bool, float]:
    return (not result.success, abs(result.final_y_m))


def _solve_once(
    params: VehicleParams,
    wind: WindExpression,
    start_state: np.ndarray,
    start_applied: np.ndarray,
    settings: BoundSettings,
    duration_s: float,
    previous: BoundResult | None = None,
) -> BoundResult:
    model = VehicleModel(params, saturate=False)
    steps = settings.steps
    opti = ca.Opti()
    x_var = opti.variable(NX, steps + 1)
    a_var = opti.variable(3, steps + 1)  # applied thrust, δx, δy
    thrust_cmd = opti.variable(1, steps)
    mass_rate = opti.variable(2, steps)
    t_var = opti.variable()
    dt = t_var / steps
    tau = settings.thrust_time_constant_s

    step = _step_function(model, wind, tau).map(steps)
    x_next, a_next = step(
        x_var[:, :-1], a_var[:, :-1], thrust_cmd, mass_rate, ca.repmat(dt, 1, steps)
    )
    opti.subject_to(x_var[:, 1:] == x_next)
    opti.subject_to(a_var[:, 1:] == a_next)

    arm, limits = params.arm, params.limits
    if arm is None:
        raise ValueError("the performance bound needs a vehicle with the moving-mass arm")
    f_lo, f_hi = (v * GF_TO_N for v in arm.thrust_range_gf)
    delta = arm.delta_limit_mm * 1e-3
    rate = settings.mass_rate_limit_mps
    opti.subject_to(opti.bounded(f_lo, thrust_cmd, f_hi))
    opti.subject_to(opti.bounded(-delta, a_var[1:, :], delta))
    opti.subject_to(opti.bounded(-rate, mass_rate, rate))
    psi_max = math.radians(settings.max_abs_psi_deg)
    opti.subject_to(opti.bounded(-psi_max, x_var[YAW, :], psi_max))
    euler = limits.euler_limit_rad
    opti.subject_to(opti.bounded(-euler, x_var[ROLL : PITCH + 1, :], euler))
    v_lo, v_hi = limits.forward_speed_range_mps
    opti.subject_to(opti.bounded(v_lo, x_var[SURGE, :], v_hi))
    side = limits.lateral_speed_limit_mps
    opti.subject_to(opti.bounded(-side, x_var[SWAY : HEAVE + 1, :], side))
    opti.subject_to(x_var[DOWN, :] <= -settings.floor_altitude_m)
    if settings.altitude_band_m is not None:
        z_des, band = -settings.altitude_m, settings.altitude_band_m
        opti.subject_to(opti.bounded(z_des - band, x_var[DOWN, :], z_des + band))
    if settings.onset_x_m is not None:
        # Hold the line until the onset; the allowance opens steeply (but smoothly enough for
        # the solver) once x passes it.
        hold_psi = math.radians(settings.hold_psi_deg)
        for k in range(steps + 1):
            opening = 20.0 * ca.fmax(0.0, x_var[NORTH, k] - settings.onset_x_m)
            hold_y = settings.hold_y_m + opening
            opti.subject_to(opti.bounded(-hold_y, x_var[EAST, k], hold_y))
            opti.subject_to(opti.bounded(-hold_psi - opening, x_var[YAW, k], hold_psi + opening))
    opti.subject_to(x_var[:, 0] == start_state[:NX])
    opti.subject_to(a_var[:, 0] == start_applied)
    opti.subject_to(x_var[NORTH, steps] == settings.arena_end_x_m)
    opti.subject_to(opti.bounded(1.0, t_var, 30.0))
    # The final offset, plus a small smoothness term so the optimum is unique and realisable.
    smooth = ca.sumsqr(ca.diff(thrust_cmd, 1, 1) / GF_TO_N) + ca.sumsqr(mass_rate / rate)
    opti.minimize(x_var[EAST, steps] ** 2 + 1e-5 * smooth)
    _guess(
        opti,
        (x_var, a_var, thrust_cmd, mass_rate, t_var),
        np.concatenate([start_state, start_applied]),
        duration_s,
        settings.arena_end_x_m,
        previous,
    )
    opti.solver(
        "ipopt",
        {"print_time": False},
        {"print_level": 0, "max_iter": settings.max_iterations, "tol": 1e-8, "sb": "yes"},
    )
    solution: ca.OptiSol | ca.OptiAdvanced
    try:
        solution = opti.solve()
        success = True
    except RuntimeError:
        solution = opti.debug
        success = False
    stats = solution.stats()
    duration = float(solution.value(t_var))
    return BoundResult(
        success=success,
        status=str(stats.get("return_status", "unknown")),
        iterations=int(stats.get("iter_count", 0)),
        t_s=np.linspace(0.0, duration, steps + 1),
        x=np.asarray(solution.value(x_var)).T,
        applied=np.asarray(solution.value(a_var)).T,
        thrust_command_n=np.atleast_1d(np.asarray(solution.value(thrust_cmd))).ravel(),
    )


def _step_function(model: VehicleModel, wind: WindExpression, tau_s: float) -> ca.Function:
    """One RK4 interval of vehicle + actuators: (x, a, F_cmd, mass rates, dt) → (x⁺, a⁺)."""
    x, a = ca.SX.sym("x", NX), ca.SX.sym("a", 3)
    f_cmd, mass_dot, dt = ca.SX.sym("f_cmd"), ca.SX.sym("mass_dot", 2), ca.SX.sym("dt")

    def rates(xs: ca.SX, as_: ca.SX) -> tuple[ca.SX, ca.SX]:
        return model.f(xs, as_, wind(xs[P_NED])), ca.vertcat((f_cmd - as_[0]) / tau_s, mass_dot)

    k1 = rates(x, a)
    k2 = rates(x + dt / 2 * k1[0], a + dt / 2 * k1[1])
    k3 = rates(x + dt / 2 * k2[0], a + dt / 2 * k2[1])
    k4 = rates(x + dt * k3[0], a + dt * k3[1])
    x_next = x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    a_next = a + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return ca.Function("bound_step", [x, a, f_cmd, mass_dot, dt], [x_next, a_next])


def replay_commands(result: BoundResult, mass_time_constant_s: float) -> np.ndarray:
    """Commands (K, 3) that make a plant with lagged, rate-limited actuators follow the bound's
    actuator path: thrust as solved, each mass commanded ahead of its path by τ·rate."""
    rate = np.diff(result.applied[:, 1:], axis=0) / np.diff(result.t_s)[:, None]
    mass = result.applied[:-1, 1:] + mass_time_constant_s * rate
    return np.column_stack([result.thrust_command_n, mass])
