"""The MHE and MPC problems of the paper (§IV), stated once for every back end.

Both back ends (the do-mpc reference and the fast real-time iteration) build their problems from
the functions here, so they solve the same mathematics: the same RK4 step, the same costs, the same
bounds. Units: the state is SI (m, rad, m/s, rad/s; see `station.model.dynamics`), inputs SI (N, m,
m), wind m/s in NED. Every weight below is "per unit² of that SI quantity" unless its name says
otherwise; the MPC's input-rate weights Qu can be read in gf/mm instead (`weight_units`), see
MpcSettings.

Conventions shared with do-mpc (so the reference is a faithful do-mpc configuration):
- MHE window: states x_0..x_N (x_N is the estimate now), inputs u_0..u_{N-1} known (applied),
  measurements y_1..y_N of the pose of x_1..x_N; arrival cost on x_0 against the previous
  solution's x_1 and on the wind against the previous estimate. Slots before the first measurement
  get measurement weight 0 (start-up with fewer than N measurements).
- MPC: stage cost on x_0..x_{M-1} (x_0 = x̂ is fixed, its term a constant), terminal cost on x_M,
  input-rate cost on u_k − u_{k−1} for k = 0..M−1 with u_{−1} the controller's previous command.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from firmware_protocol.state import (
    DOWN,
    EAST,
    HEAVE,
    PITCH,
    POSE,
    ROLL,
    SURGE,
    SWAY,
    YAW,
    YAW_RATE,
)
from station.model.dynamics import NU, NX, POSE_SIZE, VehicleModel
from station.params.arena import paper_arena
from station.params.vehicle import GF_TO_N, VehicleParams

Backend = Literal["fast", "dompc"]
ThrustMode = Literal["paper", "speed", "thrust"]
TerminalCost = Literal["stage", "lqr", "lqr-longitudinal"]
WeightUnits = Literal["si", "gf-mm"]
PoseWeightUnits = Literal["si", "milli"]
Objective = Literal["heading", "track"]

BOUNDED_STATES = (SURGE, SWAY, HEAVE, ROLL, PITCH, YAW)
"""Indices of the bounded states: forward, lateral, vertical speed and the three Euler angles."""


@dataclass(frozen=True)
class SolverSettings:
    """How a problem is solved (not what is solved)."""

    backend: Backend = "fast"
    codegen: bool = True
    """fast back end: compile the stage functions to C (cached); False uses CasADi's VM."""
    sqp_iterations: int = 1
    """fast back end: Gauss-Newton SQP iterations per tick (1 = real-time iteration)."""
    cold_start_iterations: int = 10
    """fast back end: SQP iterations (line search) on a cold start, where there is no previous
    solution to warm-start from (the first tick, after a failure or a restart)."""
    qp_max_iter: int = 50
    """fast back end: HPIPM interior-point iterations per QP."""
    soft_bound_l1: float = 1000.0
    """fast back end: exact (L1) penalty on state-bound violations, per unit of violation."""
    soft_bound_l2: float = 1e6
    """fast back end: quadratic penalty on state-bound violations, per unit² (the MHE's only
    penalty: a bound the poses contradict is then exceeded by about multiplier / 2e6;
    docs/experiments.md, MHE settings)."""
    ipopt_max_iter: int = 3000
    """reference back end: IPOPT iteration limit (IPOPT's default)."""
    ipopt_tol: float = 1e-8
    """reference back end: IPOPT's convergence tolerance (IPOPT's default)."""


@dataclass(frozen=True)
class MheSettings:
    """Moving-horizon estimator of state and wind (paper §IV); defaults are the paper's."""

    horizon: int = 20
    dt_s: float = 0.025
    rk4_substeps: int = 1
    arrival_state_weight: float = 10.0
    """Px = this·1₁₂, per unit² of the SI state (m², rad², (m/s)², (rad/s)²)."""
    wind_prior_weight: float = 50.0
    """Pw = this·1₃, per (m/s)² of wind."""
    pose_weight: float = 5.0
    """Pu = this·1₆ on the mocap pose residual, per unit² in `pose_weight_units`."""
    pose_weight_units: PoseWeightUnits = "milli"
    """"milli": Pu per mm² of position and per mrad² of attitude, i.e. 5e6 per m² and rad²;
    "si": per m² and rad², read literally. "milli" by default: read in SI, the wind prior
    Pw = 50 outweighs the pose by orders of magnitude, so a crosswind is recovered slowly and
    an along-track wind not at all, where "milli" recovers either within the 2 s the
    estimator is asked for (docs/experiments.md, MHE settings)."""
    initial_wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    saturate_aero: bool = False
    """Use the controller model's α/β saturation. Off for the estimator: beyond the fits'
    range the saturated model has no sensitivity to the wind (a strong crosswind would be
    unobservable) and its kinks (fmin/fmax) stall IPOPT (docs/experiments.md, MHE settings)."""
    bound_speed: bool = False
    """Apply the paper's speed bounds (0 ≤ v_x ≤ 1.5, |v_y|, |v_z| ≤ 1.5) in the estimator too.
    Off by default: v_b is ground-relative, so a tailwind over 0.5 m/s at 1 m/s airspeed
    takes the truth past 1.5 m/s, and a bounded estimator then puts what the bound cuts off
    into the wind estimate (docs/experiments.md, MHE settings). The attitude bounds
    (|e| ≤ 90°) always apply."""
    pose_gate_m: float = 0.5
    """A pose whose position jumps more than this from the last accepted one is a glitch."""
    pose_gate_rad: float = 0.5
    """Same for any Euler angle."""
    solver: SolverSettings = SolverSettings()


@dataclass(frozen=True)
class MapGateSettings:
    """The map gate of a wind-map MPC (station/control/map_gate.py says what it is and why)."""

    window_s: float = 0.5
    """The change of the wind compared: over this long (0 = no gate: the map always trusted)."""
    lag_s: float = 0.25
    """Where the MHE's wind was met: this long back along the path (half its 0.5 s horizon)."""
    memory_s: float = 2.0
    """The evidence fades with this time constant."""
    prior: float = 0.0
    """The gain before any evidence (0: the map unused until confirmed, 1: trusted until
    disproved)."""
    prior_weight_m2ps: float = 0.01
    """The evidence (Σ c·|d_map|²·dt) that weighs as much as the prior: (0.2 m/s)² for 0.25 s."""
    dead_zone: float = 0.1
    """A gain under this is taken as 0 and the rest rescaled to [0, 1]: the few per cent that
    the MHE's noise and a learned map's small ripples confirm by chance."""


@dataclass(frozen=True)
class MpcSettings:
    """Model predictive controller (paper §IV); defaults are the paper's numbers, SI units."""

    horizon: int = 20
    dt_s: float = 0.025
    rk4_substeps: int = 1
    state_weights: tuple[float, ...] = (0, 10, 10, 0, 0, 100, 0, 0, 0, 5, 5, 5)
    """Qx diagonal, per unit² of the SI state (m², rad², (m/s)², (rad/s)²)."""
    input_rate_weights: tuple[float, float, float] = (200.0, 300.0, 300.0)
    """Qu diagonal on u_k − u_{k−1}, per unit² of the inputs in `weight_units`."""
    weight_units: WeightUnits = "si"
    """"si": Qu per N² and m² (free to act); "gf-mm": per gf² and mm². "si" by default: the
    paper says its weights follow the physical units, and read in gf and mm its Qu freezes
    the controller (the moving mass barely moves, and the flight costs several times the SI
    controller's; tests/unit/test_mpc.py; docs/experiments.md, MPC settings)."""
    altitude_m: float = field(default_factory=lambda: paper_arena().release.altitude_m)
    """x_des: p_z = −altitude_m (NED), p_y = 0, ψ = 0, ω = 0 (the arena's release altitude)."""
    saturate_aero: bool = True
    """Saturate α/β to the fits' range in the prediction model (station.model.dynamics's
    default)."""
    thrust_mode: ThrustMode = "speed"
    """"paper": the cost as written (nothing rewards thrust); "speed": add a reference on the
    forward speed; "thrust": add a reference on the thrust. "speed" by default: with "paper"
    the thrust sinks towards its floor and the blimp slows to a crawl; "thrust" keeps the
    thrust but the blimp climbs, since nothing then trades thrust against altitude
    (docs/experiments.md, MPC settings)."""
    forward_speed_ref_mps: float = 1.0
    forward_speed_weight: float = 10.0
    """thrust_mode "speed": weight per (m/s)² on v_x − forward_speed_ref_mps."""
    thrust_ref_gf: float = 10.0
    thrust_weight: float = 1000.0
    """thrust_mode "thrust": weight per N² on F − thrust_ref_gf."""
    mass_rate_weight: float = 0.0
    """Added to Qu on the moving-mass inputs (per m² of u_k − u_{k−1}): a soft model of the
    mass's rate limit, which the prediction model does not have. The mass moves at most
    100 mm/s (2.5 mm per sample); with Qu = 300 per m² alone a 45 mm jump costs 0.6, so the plan
    slams the mass across its range in one sample, the winch needs 0.45 s to follow, and the
    commands flip from end to end. 0 = the paper; `LQR_PRESET` sets 3e4: with the LQR terminal
    cost it lowers the headwind's cost and the crosswind's final offset, with the "stage"
    terminal cost it does not help (docs/experiments.md, MPC settings)."""
    terminal_cost: TerminalCost = "stage"
    """Cost on the last predicted state x_M. "stage": Qx on x_M − x_des (the paper; do-mpc's
    usual mterm). "lqr": the infinite-horizon cost-to-go of the same stage cost around steady
    level flight (station.problems.terminal: trim and discrete Riccati equation), so the 0.5 s
    horizon sees the slow altitude and lateral modes: it holds the altitude that "stage" lets
    sink, but trades heading for lateral offset as an infinite horizon does. "lqr-longitudinal":
    the cost-to-go of the longitudinal subsystem (p_z, θ, v_x, v_z, ω_y with F, δx) and Qx on
    the lateral states: it holds altitude too, but in the headwind jet the heading swings wide
    (docs/experiments.md, Terminal cost)."""
    trim_input_weights: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Weights (SI, per N², m²) on u − u_trim, u_trim = the inputs of steady level flight at
    `forward_speed_ref_mps` (station.problems.terminal.trim; δy = 0). 0 = the paper: with the
    "stage" terminal cost even large weights do not keep the calm flight from sinking
    (docs/experiments.md, MPC settings)."""
    terminal_scale: float = 1.0
    """The terminal weight (either kind) is multiplied by this (1 = as stated)."""
    input_delay_s: float = 0.0
    """Delay compensation: the plan starts from x̂ predicted this far ahead with the commands
    already sent (the actuators' first-order lags, ≈ 0.1 s on the vehicle, act like a delay of
    their time constant). 0 = the paper (the plan starts at x̂). Rounded to whole samples.
    `LQR_PRESET` sets 0.1 s. With the "stage" terminal cost alone it narrows the heading's
    swings in the crosswind, but a long flight then sinks to the floor sooner
    (docs/experiments.md, MPC settings)."""
    objective: Objective = "heading"
    """"heading": the paper's regulation of ψ to 0 and p_y, p_z by `state_weights` (the
    reference). "track": hold the line y = 0 and the altitude. The heading is steered by
    line-of-sight guidance, `track_heading_weight`·(ψ − ψ_c + p_y/`track_lookahead_m`)² in
    place of Qx's ψ term, ψ_c the crab angle that cancels the predicted wind's lateral part at
    each stage (`track_velocity`), the heading asked for held within ±`max_crab_deg`
    (`line_of_sight_terms`); p_y and p_z are weighted by `track_lateral_weight` and
    `track_altitude_weight` instead of their `state_weights`. Why guidance rather than a
    heavier p_y weight: with p_y weighted 200 or more beside the paper's ψ weight the nose
    turns 100° and more in a quartering wind (docs/experiments.md, Track holding)."""
    max_crab_deg: float = 45.0
    """objective "track": the heading asked for never leaves ±this (a wind that needs more
    crab drifts the vehicle instead of turning it across the arena). No hard bound on ψ itself
    (as a soft state bound it made the solve ten times slower and did not narrow the swings).
    The flown heading overshoots the heading asked for when the turn is stopped late (the
    moving mass lags its command and reverses at 100 mm/s): `TRACK_PRESET`'s delay
    compensation and `track_yaw_rate_weight` keep it within this limit (a narrower reference,
    a margin of 3-5°, did not: docs/experiments.md, Track holding)."""
    track_heading_weight: float = 100.0
    """objective "track": the weight of the line-of-sight term, per rad²."""
    track_max_ground_speed_mps: float = 1.5
    """objective "track": the tailwind-raised ground speed asked for (`track_velocity`) never
    passes this; 1.5 = the vehicles' forward-speed bound (`forward_speed_range_mps`, the
    paper's v_b ≤ 1.5 m/s). Why: asked for more than its own bound allows (1.68 m/s in a
    0.68 m/s tailwind), the MPC cut the thrust to its floor for 1.6 s, sank 0.6 m and drifted
    0.35 m off the line (docs/experiments.md, Track holding)."""
    track_lookahead_m: float = 2.0
    """objective "track": an offset of this much asks for 1 rad of heading towards the line."""
    track_lateral_weight: float = 10.0
    """objective "track": Qx on p_y, per m² (replaces state_weights[1])."""
    track_altitude_weight: float = 10.0
    """objective "track": Qx on p_z, per m² (replaces state_weights[2])."""
    track_yaw_rate_weight: float = 5.0
    """objective "track": Qx on the yaw rate ω_z, per (rad/s)² (replaces state_weights[11];
    5 = the paper's). `TRACK_PRESET` sets 30: it damps the turn into a jet, which with the
    paper's 5 overshot the crab limit by up to 9° (docs/experiments.md, Track holding)."""
    thrust_floor_restart: bool = False
    """fast back end, the arm vehicle: when the warm start's first thrust is at its floor while
    the vehicle is slower than asked, cost it at full thrust too (as it is, and with the lateral
    mass mirrored) and start from the cheapest (`FastMpc._restart_if_cheaper`). Why: the plan
    then has a second, slow local minimum that a warm start does not leave while the vehicle
    sinks (docs/experiments.md, Track holding). `TRACK_PRESET` sets it."""
    map_residual_decay_s: float = 0.0
    """With a wind map: the MHE's residual (the estimate now minus the map here) is added to
    the map along the horizon, fading where the map is confident with this time constant
    (stage k: residual·(1 − c_k(1 − e^(−t_k/τ))), c_k the map's confidence there); 0 holds
    the residual over the whole horizon (docs/experiments.md, Track holding)."""
    map_gate: MapGateSettings = MapGateSettings()
    """With a wind map: how far to trust it, from whether the MHE sees the wind change as the
    map says (station/control/map_gate.py; docs/experiments.md, Arena wind map)."""
    solver: SolverSettings = SolverSettings()


def state_bounds(params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the `BOUNDED_STATES` (paper: v_b ∈ [0, 1.5], |e| ≤ 90°)."""
    lim = params.limits
    lo_v, hi_v = lim.forward_speed_range_mps
    s, e = lim.lateral_speed_limit_mps, lim.euler_limit_rad
    return np.array([lo_v, -s, -s, -e, -e, -e]), np.array([hi_v, s, s, e, e, e])


def mhe_state_bounds(params: VehicleParams, settings: MheSettings) -> tuple[np.ndarray, np.ndarray]:
    """The MHE's bounds of the `BOUNDED_STATES`: roll and pitch always, the speeds if asked.

    Never the heading: the paper's |e| ≤ 90° is the controller's arena (it flies along +x), but
    an estimator follows the vehicle wherever it points, and the mocap adapter's unwrapped ψ
    passes ±90° in any turn. Bounded, the MHE of a spiral flight lost the pose by metres and
    its heading by tens of degrees within seconds of passing 90° (docs/experiments.md, The
    estimator on real flights)."""
    lb, ub = state_bounds(params)
    if not settings.bound_speed:
        lb[:3], ub[:3] = -np.inf, np.inf
    heading = BOUNDED_STATES.index(YAW)
    lb[heading], ub[heading] = -np.inf, np.inf
    return lb, ub


def input_rate_weights_si(settings: MpcSettings, params: VehicleParams) -> np.ndarray:
    """Qu in SI (per N², m²), from the settings' units."""
    q = np.array(settings.input_rate_weights, dtype=float)
    extra = np.zeros(3)
    extra[[1, 2] if params.arm is not None else [2]] = settings.mass_rate_weight
    if settings.weight_units == "si":
        return q + extra
    force_per_unit = GF_TO_N
    if params.arm is not None:
        scale = np.array([force_per_unit, 1e-3, 1e-3])
    else:
        scale = np.array([force_per_unit, force_per_unit, 1e-3])
    return q / scale**2 + extra


LQR_PRESET = {
    "terminal_cost": "lqr",
    "input_delay_s": 0.1,
    "mass_rate_weight": 3e4,
}
"""The altitude-holding MPC (pair `mhe-mpc-fast-lqr`): the paper's weights plus the LQR
cost-to-go, delay compensation for the actuators' lag and a soft rate limit on the mass."""


def lqr_mpc_settings(**overrides) -> MpcSettings:
    """`LQR_PRESET` (and `overrides`) on top of the defaults."""
    return MpcSettings(**{**LQR_PRESET, **overrides})


TRACK_PRESET: dict[str, Any] = {
    "objective": "track",
    "dt_s": 0.075,
    "track_lateral_weight": 80.0,
    "track_heading_weight": 150.0,
    "track_altitude_weight": 30.0,
    "track_yaw_rate_weight": 30.0,
    "mass_rate_weight": 3e3,
    "input_delay_s": 0.1,
    "thrust_floor_restart": True,
}
"""The track-holding MPC (pairs `mhe-mpc-track`, `mhe-mpc-map`): the line y = 0 and the
altitude held, the heading crabbing into the wind, a 1.5 s horizon (20 samples of 75 ms: the
same compute as the paper's 0.5 s; 40 samples of 25 ms cost over twenty times the solve time);
delay compensation for the actuators' lag and a heavier yaw-rate weight, so the heading stops
at the crab limit rather than swinging past it; the offset itself weighted beside the
line-of-sight heading, so a vehicle blown off the line at a take-off in a quartering tailwind
comes back before the arena's end (its subsection "The lateral weight and the horizon" of
docs/experiments.md, Track holding); a plan stuck at the thrust floor restarted at full thrust
(`thrust_floor_restart`)."""


def track_mpc_settings(**overrides) -> MpcSettings:
    """`TRACK_PRESET` (and `overrides`) on top of the defaults."""
    return MpcSettings(**{**TRACK_PRESET, **overrides})


def paper_mpc_settings(**overrides) -> MpcSettings:
    """The paper's MPC as written (with a thrust-keeping choice): Qx on the last state, no
    delay compensation, no actuator-rate term; `overrides` as for MpcSettings."""
    base = {"terminal_cost": "stage", "input_delay_s": 0.0, "mass_rate_weight": 0.0}
    return MpcSettings(**{**base, **overrides})


def mhe_pose_weights(settings: MheSettings) -> np.ndarray:
    """Pu (6,) in SI (per m², rad²), from the settings' units."""
    scale = 1e6 if settings.pose_weight_units == "milli" else 1.0
    return np.full(POSE_SIZE, settings.pose_weight * scale)


def mpc_reference(settings: MpcSettings) -> np.ndarray:
    x_des = np.zeros(NX)
    x_des[DOWN] = -settings.altitude_m
    x_des[SURGE] = settings.forward_speed_ref_mps
    return x_des


def mpc_state_weights(settings: MpcSettings) -> np.ndarray:
    q = np.array(settings.state_weights, dtype=float)
    if q.shape != (NX,):
        raise ValueError(f"state_weights needs {NX} entries, got {q.size}")
    if settings.thrust_mode == "speed":
        q = q.copy()
        q[SURGE] += settings.forward_speed_weight
    if settings.objective == "track":
        q = q.copy()
        q[EAST] = settings.track_lateral_weight
        q[DOWN] = settings.track_altitude_weight
        q[YAW_RATE] = settings.track_yaw_rate_weight
        q[YAW] = 0.0  # the line-of-sight term (`line_of_sight_cost`) steers the heading
    return q


def track_velocity(
    settings: MpcSettings, winds_ned_mps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Winds (n, 3) NED -> (ψ (n,), U (n,)): the heading that holds y = 0 in each, and the
    ground speed along +x to fly at there.

    U is `forward_speed_ref_mps` (the paper's ground-speed reference), raised by a tailwind so
    the air speed never falls below it (a tailwind would otherwise leave the vehicle too slow
    through the air to steer), up to `track_max_ground_speed_mps`. The air velocity
    (U − w_x, −w_y) sets the nose:
    ψ = atan2(−w_y, U − w_x), clipped to ±`max_crab_deg`. For the "heading" objective ψ = 0
    and U = the reference (the paper)."""
    w = np.asarray(winds_ned_mps, dtype=float).reshape(-1, 3)
    u_ref = np.full(len(w), settings.forward_speed_ref_mps)
    if settings.objective != "track":
        return np.zeros(len(w)), u_ref
    ground = np.minimum(u_ref + np.maximum(w[:, 0], 0.0), settings.track_max_ground_speed_mps)
    limit = np.radians(settings.max_crab_deg)
    return np.clip(np.arctan2(-w[:, 1], ground - w[:, 0]), -limit, limit), ground


def crab_heading_rad(settings: MpcSettings, winds_ned_mps: np.ndarray) -> np.ndarray:
    """The heading references (n,) of `track_velocity`."""
    return track_velocity(settings, winds_ned_mps)[0]


def mpc_stage_references(settings: MpcSettings, winds_ned_mps: np.ndarray) -> np.ndarray:
    """(M, 12): row k is the reference of x_{k+1}, which the wind of stage k leads to; for the
    "track" objective its heading and forward speed (body frame, over the ground) are
    `track_velocity`'s."""
    w = np.asarray(winds_ned_mps, dtype=float).reshape(-1, 3)
    refs = np.tile(mpc_reference(settings), (len(w), 1))
    if settings.objective == "track":
        psi, ground = track_velocity(settings, w)
        refs[:, YAW] = psi
        refs[:, SURGE] = ground
    return refs


def line_of_sight_terms(
    settings: MpcSettings, psi_crab_rad: np.ndarray, y_guess_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The line-of-sight term of each stage is w·(ψ + c_k·p_y − t_k)²; returns (c, t) (n,).

    Unsaturated, c = 1/lookahead and t = ψ_c: the heading asked for is ψ_c − p_y/lookahead.
    Where that would pass ±`max_crab_deg` at the stage's guessed offset `y_guess_m` (the
    current plan's), the stage asks for the limit itself (c = 0, t = ±limit): the heading's
    reference never leaves the crab limit, and the cost stays quadratic."""
    psi_c = np.asarray(psi_crab_rad, dtype=float)
    limit = np.radians(settings.max_crab_deg)
    wanted = psi_c - np.asarray(y_guess_m, dtype=float) / settings.track_lookahead_m
    saturated = np.abs(wanted) > limit
    coef = np.where(saturated, 0.0, 1.0 / settings.track_lookahead_m)
    return coef, np.where(saturated, np.sign(wanted) * limit, psi_c)


def line_of_sight_cost(x: ca.SX, settings: MpcSettings, track_ref: ca.SX) -> ca.SX:
    """The "track" objective's heading term on x; `track_ref` = (t, v_x, c) of the stage
    (`line_of_sight_terms`)."""
    e = x[YAW] + track_ref[2] * x[EAST] - track_ref[0]
    return settings.track_heading_weight * e**2


def _reference_sx(x_ref: np.ndarray, track_ref: ca.SX | None) -> ca.SX | ca.DM:
    """x_ref as CasADi, its heading and forward speed replaced by the symbols `track_ref`
    (ψ, v_x, ...) of the "track" objective (`mpc_stage_references`)."""
    if track_ref is None:
        return ca.DM(x_ref)
    swap = {YAW: track_ref[0], SURGE: track_ref[1]}
    return ca.vertcat(*[swap.get(i, ca.DM(x_ref[i])) for i in range(NX)])


def mpc_stage_cost(
    x: ca.SX,
    u: ca.SX,
    u_prev: ca.SX,
    settings: MpcSettings,
    params: VehicleParams,
    track_ref: ca.SX | None = None,
) -> ca.SX:
    """‖x − x_des‖²_Qx + ‖u − u_prev‖²_Qu (+ the thrust-keeping term of `thrust_mode`);
    `track_ref` (symbols t, v_x, c: `line_of_sight_cost`) replaces x_des's heading and speed
    and adds the line-of-sight term (objective "track")."""
    dx = x - _reference_sx(mpc_reference(settings), track_ref)
    du = u - u_prev
    cost = ca.dot(ca.DM(mpc_state_weights(settings)) * dx, dx)
    if track_ref is not None:
        cost += line_of_sight_cost(x, settings, track_ref)
    cost += ca.dot(ca.DM(input_rate_weights_si(settings, params)) * du, du)
    return cost + mpc_input_cost(u, settings, params)


def mpc_input_weights(
    settings: MpcSettings, params: VehicleParams
) -> tuple[np.ndarray, np.ndarray]:
    """(w (3,), u_ref (3,)) of the input cost Σ w_i (u_i − u_ref,i)²: thrust mode "thrust"
    and `trim_input_weights` (one quadratic; the reference is their weighted mean)."""
    w = np.zeros(NU)
    wu = np.zeros(NU)  # Σ w·ref
    if settings.thrust_mode == "thrust":
        w[0] += settings.thrust_weight
        wu[0] += settings.thrust_weight * settings.thrust_ref_gf * GF_TO_N
    w_trim = np.asarray(settings.trim_input_weights, dtype=float)
    if np.any(w_trim):
        from station.problems.terminal import trim

        _, u_trim = trim(
            params, settings.forward_speed_ref_mps, settings.altitude_m, settings.saturate_aero
        )
        w += w_trim
        wu += w_trim * u_trim
    u_ref = np.divide(wu, w, out=np.zeros(NU), where=w > 0)
    return w, u_ref


def mpc_input_cost(u: ca.SX, settings: MpcSettings, params: VehicleParams) -> ca.SX:
    """The cost on u itself (not its rate), from `mpc_input_weights`."""
    w, u_ref = mpc_input_weights(settings, params)
    du = u - ca.DM(u_ref)
    return ca.dot(ca.DM(w) * du, du)


def mpc_state_cost(x: ca.SX, settings: MpcSettings, track_ref: ca.SX | None = None) -> ca.SX:
    """‖x − x_des‖²_Qx (the state part of the stage cost; `track_ref` as in mpc_stage_cost)."""
    dx = x - _reference_sx(mpc_reference(settings), track_ref)
    cost = ca.dot(ca.DM(mpc_state_weights(settings)) * dx, dx)
    if track_ref is not None:
        cost += line_of_sight_cost(x, settings, track_ref)
    return cost


def mpc_terminal_weight(
    settings: MpcSettings, params: VehicleParams
) -> tuple[np.ndarray, np.ndarray]:
    """(P (12×12), x_ref (12,)): the terminal cost is (x_M − x_ref)ᵀ P (x_M − x_ref)."""
    q = mpc_state_weights(settings)
    if settings.terminal_cost == "stage":
        return settings.terminal_scale * np.diag(q), mpc_reference(settings)
    from station.problems.terminal import (
        LONGITUDINAL_INPUTS,
        LONGITUDINAL_STATES,
        lqr_terminal_weight,
        trim,
    )

    x_trim, u_trim = trim(
        params, settings.forward_speed_ref_mps, settings.altitude_m, settings.saturate_aero
    )
    step = discrete_step(
        params, settings.dt_s, settings.rk4_substeps, saturate=settings.saturate_aero
    )
    rate = input_rate_weights_si(settings, params)
    if settings.terminal_cost == "lqr":
        p = lqr_terminal_weight(step, x_trim, u_trim, q, rate)
    else:
        if params.arm is None:
            raise ValueError("terminal_cost 'lqr-longitudinal' needs the arm vehicle's inputs")
        p = lqr_terminal_weight(
            step, x_trim, u_trim, q, rate, LONGITUDINAL_STATES, LONGITUDINAL_INPUTS
        )
        lateral = [i for i in range(NX) if i not in LONGITUDINAL_STATES]
        p[lateral, lateral] = q[lateral]  # the paper's Qx on the lateral states (diagonal)
    return settings.terminal_scale * p, x_trim


def mpc_terminal_cost(
    x: ca.SX, settings: MpcSettings, params: VehicleParams, track_ref: ca.SX | None = None
) -> ca.SX:
    """The cost on x_M, from `mpc_terminal_weight` (`track_ref` as in mpc_stage_cost)."""
    p, x_ref = mpc_terminal_weight(settings, params)
    dx = x - _reference_sx(x_ref, track_ref)
    cost = ca.dot(dx, ca.mtimes(ca.DM(p), dx))
    if track_ref is not None:
        cost += settings.terminal_scale * line_of_sight_cost(x, settings, track_ref)
    return cost


def discrete_step(
    params: VehicleParams, dt_s: float, substeps: int, *, saturate: bool = True
) -> ca.Function:
    """The controller's and the estimator's model: F(x, u, w), RK4 over one sample."""
    return VehicleModel(params, saturate=saturate).discrete(dt_s, substeps)


def initial_state_from_pose(pose: np.ndarray) -> np.ndarray:
    """A first guess from one pose: at rest. The arrival cost lets the MHE correct it."""
    x = np.zeros(NX)
    x[POSE] = pose
    return x
