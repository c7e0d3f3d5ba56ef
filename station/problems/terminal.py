"""The MPC's trim (steady level flight) and its LQR terminal cost (cost-to-go past the horizon).

Why: the paper's horizon is 0.5 s, shorter than the vehicle's slow modes (pitch/altitude and
heading/lateral offset take seconds), so the MPC with the stage weight Qx on the last state is
myopic: it buys forward speed with altitude it never sees coming back (a calm flight sinks from
its release altitude: docs/experiments.md, Terminal cost). A terminal cost equal to the
infinite-horizon cost-to-go of the same stage cost near trim removes the myopia without
lengthening the horizon (so without extra solve time).

- Trim: level flight (ż = 0) at the body forward speed `forward_speed_ref_mps`, at the
  reference altitude, ψ = 0, no wind, δy = 0, no rotation; unknowns θ, v_z, F, δx, solved from
  v̇_x = v̇_z = ω̇_y = 0 on the controller's model (Newton, CasADi rootfinder).
- Cost-to-go: the paper's stage cost ‖x − x_des‖²_Qx + ‖Δu‖²_Qu is an LQR problem for the
  linearised step with the input in force as a state: z = [x without p_x, u_{k−1}], input Δu.
  The discrete Riccati equation gives V(z) = zᵀ P z. The terminal cost is V minimised over the
  input in force (the Schur complement P_xx − P_xu P_uu⁻¹ P_ux), so it depends on x_M only and
  both back ends state it the same way (do-mpc's terminal term takes no input).
  p_x is dropped: nothing depends on it and it is not weighted (an undetectable integrator).

What it changes on the plant, flown by the pair `mhe-mpc-fast-lqr` (this plus delay
compensation and the mass-rate weight, station.problems.ocp) against the paper's form
(docs/experiments.md, Terminal cost): in calm air it holds the release altitude where the paper's
form sinks, at a fraction of the closed-loop cost. In the crosswind the paper's weights, seen to
the end, trade heading for offset: the final offset shrinks, but the heading swings far wider;
and holding the altitude keeps the vehicle in the fan jet's core, where the sunk paper form meets
a weaker jet.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from firmware_protocol.state import DOWN, HEAVE, NORTH, PITCH, PITCH_RATE, SURGE
from station.model.dynamics import NU, NW, NX, VehicleModel
from station.params.vehicle import GF_TO_N, VehicleParams

_DETECTABILITY_EPS = 1e-6
"""Added to the unweighted states' LQR weights so the Riccati equation is well posed."""


def trim(params: VehicleParams, speed_mps: float, altitude_m: float, saturate: bool = True):
    """(x_trim (12,), u_trim (3,)): steady level flight at body forward speed `speed_mps`."""
    model = VehicleModel(params, saturate=saturate)
    z = ca.SX.sym("z", 4)  # θ, v_z, F, δx
    x = ca.SX.zeros(NX)
    x[DOWN] = -altitude_m
    x[SURGE] = speed_mps
    x[PITCH], x[HEAVE] = z[0], z[1]
    u = ca.vertcat(z[2], z[3], 0)
    xdot = model.derivatives(x, u, ca.DM.zeros(NW))
    residual = ca.vertcat(xdot[SURGE], xdot[HEAVE], xdot[PITCH_RATE], xdot[DOWN])
    solve = ca.rootfinder("trim", "newton", ca.Function("r", [z], [residual]))
    guess = np.array([0.0, 0.0, 10.0 * GF_TO_N, 0.0])
    sol = np.asarray(solve(guess)).ravel()
    if not np.all(np.isfinite(sol)):
        raise ValueError("trim: no steady level flight found")
    x_trim = np.asarray(ca.Function("x", [z], [x])(sol)).ravel()
    return x_trim, np.array([sol[2], sol[3], 0.0])


ALL_STATES = tuple(i for i in range(NX) if i != NORTH)
"""Every state but p_x."""
LONGITUDINAL_STATES = (DOWN, PITCH, SURGE, HEAVE, PITCH_RATE)
"""p_z, θ, v_x, v_z, ω_y: decoupled from the lateral ones at (symmetric) trim."""
LONGITUDINAL_INPUTS = (0, 1)
"""F, δx (the arm vehicle's; δy drives the lateral motion)."""


def lqr_terminal_weight(
    step: ca.Function,
    x_trim: np.ndarray,
    u_trim: np.ndarray,
    state_weights: np.ndarray,
    input_rate_weights_si: np.ndarray,
    states: tuple[int, ...] = ALL_STATES,
    inputs: tuple[int, ...] = tuple(range(NU)),
) -> np.ndarray:
    """P (12×12): the terminal weight on x_M − x_trim (see the module docstring).

    `states`/`inputs` pick a subsystem (e.g. the longitudinal one); the other states get no
    terminal weight here (the caller adds the stage weight on them).
    """
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    xn = step(x, u, ca.DM.zeros(NW))
    jac = ca.Function("trim_jacobians", [x, u], [ca.jacobian(xn, x), ca.jacobian(xn, u)])
    a_full, b_full = (np.asarray(m) for m in jac(x_trim, u_trim))
    keep, cols = np.array(states), np.array(inputs)
    a, b = a_full[np.ix_(keep, keep)], b_full[np.ix_(keep, cols)]
    n, nu = keep.size, cols.size
    # z = [x, u_prev], input Δu: x⁺ = A x + B (u_prev + Δu), u_prev⁺ = u_prev + Δu.
    a_aug = np.block([[a, b], [np.zeros((nu, n)), np.eye(nu)]])
    b_aug = np.vstack([b, np.eye(nu)])
    q_aug = np.diag(np.r_[np.asarray(state_weights, float)[keep], np.zeros(nu)])
    q_aug += _DETECTABILITY_EPS * np.eye(n + nu)
    r = np.diag(np.asarray(input_rate_weights_si, float)[cols])
    p_aug = solve_discrete_are(a_aug, b_aug, q_aug, r)
    p_xx, p_xu, p_uu = p_aug[:n, :n], p_aug[:n, n:], p_aug[n:, n:]
    p_red = p_xx - p_xu @ np.linalg.solve(p_uu, p_xu.T)
    p = np.zeros((NX, NX))
    p[np.ix_(keep, keep)] = 0.5 * (p_red + p_red.T)
    return p
