"""The map gate: how far the MPC of `mhe-mpc-map` trusts its wind map, from whether the wind the
MHE sees changes as the map says it should (issue 13: a wrong map does no harm).

Stage k's wind is (1 − g)·v̂_w + g·(the map's prediction of stage k) (station/control/mpc.py):
g = 0 is the constant-wind MPC (`mhe-mpc-track`), g = 1 the map as it is. g is the map's
*gain*, estimated by least squares: each tick, the change of the MHE's wind over the last
`window_s`, d_mhe, against the change the map predicts for it over the same time, d_map (the map
at the vehicle's positions `lag_s` back, where the MHE's wind was met: it holds the wind
constant over its horizon, so its estimate is the wind of a stretch of path half a horizon
back), weighted by the map's confidence c there:

    ĝ = (S_xy + g₀·κ) / (S_xx + κ),  S_xy = Σ c·d_mhe·d_map·dt,  S_xx = Σ c·|d_map|²·dt,
    g = clip((ĝ − z) / (1 − z), 0, 1),

the sums fading with `memory_s` (the evidence of the last seconds), g₀ the trust before any
evidence (`prior`), κ (`prior_weight_m2ps`) how much evidence outweighs it and z
(`dead_zone`) the gain taken as noise. Where the map
predicts no change, a tick adds no evidence either way (both hypotheses, the map's and the
constant wind's, predict the same); where it predicts the jet that is there, d_mhe ≈ d_map and g
rises towards 1; where it predicts a fan that is off or elsewhere, d_mhe ≈ 0 and g stays or falls
to 0; a fan at half the mapped speed gives g ≈ 0.5. The gain rather than a threshold on the
residual because the MHE disagrees with a right map too (by its lag and the jet's turbulence,
0.2 m/s RMS in the jet), while a change in the wind along the path is what the map adds over the
constant-wind prediction, and the only thing the MHE can confirm.

Why g₀ = 0 by default (a map earns its trust in each flight): a map is worth most before the
vehicle meets the wind it predicts, which is also before the MHE can say whether that wind is
there; trusting the map until disproved (g₀ = 1) lets a wrong map steer the vehicle into a crab
for a wind that never comes before the first evidence, and that alone costs many times the
no-map flight's final offset (docs/experiments.md, Arena wind map). A map's gain is only a
function of this flight's evidence (reset at every release): the map itself learns from the
flight afterwards (station/experiments/learning.py).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from station.problems.ocp import MapGateSettings


class MapGate:
    """The map's gain g (`gain`) from the ticks seen since `reset`; see the module docstring."""

    def __init__(self, settings: MapGateSettings | None = None):
        self.settings = settings or MapGateSettings()
        self.reset()

    def reset(self) -> None:
        self._path: deque[tuple[float, np.ndarray]] = deque()
        self._seen: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._t_s: float | None = None
        self.s_xy = 0.0
        self.s_xx = 0.0

    @property
    def gain(self) -> float:
        st = self.settings
        if st.window_s <= 0:
            return 1.0
        g = (self.s_xy + st.prior * st.prior_weight_m2ps) / (self.s_xx + st.prior_weight_m2ps)
        g = (g - st.dead_zone) / (1.0 - st.dead_zone) if st.dead_zone < 1 else float(g >= 1)
        return float(min(max(g, 0.0), 1.0))

    def lagged_position(self, t_s: float, p_ned_m: np.ndarray) -> np.ndarray:
        """Records the vehicle's position at `t_s` and returns where it was `lag_s` before
        (linearly interpolated; the oldest position kept until the path is that long)."""
        lag = self.settings.lag_s
        self._path.append((t_s, np.array(p_ned_m, dtype=float)))
        while len(self._path) > 2 and self._path[1][0] <= t_s - lag:
            self._path.popleft()
        (t0, p0) = self._path[0]
        if len(self._path) == 1 or t0 >= t_s - lag:
            return p0
        (t1, p1) = self._path[1]
        a = (t_s - lag - t0) / (t1 - t0) if t1 > t0 else 1.0
        return p0 + min(max(a, 0.0), 1.0) * (p1 - p0)

    def update(
        self, t_s: float, map_wind_mps: np.ndarray, mhe_wind_mps: np.ndarray, confidence: float
    ) -> float:
        """Adds a tick: the map's wind where the MHE's wind was met (`lagged_position`), the
        MHE's wind, the map's confidence there; returns the gain."""
        st = self.settings
        if st.window_s <= 0:
            return 1.0
        m = np.asarray(map_wind_mps, dtype=float).reshape(3)
        v = np.asarray(mhe_wind_mps, dtype=float).reshape(3)
        if not (np.all(np.isfinite(m)) and np.all(np.isfinite(v)) and math.isfinite(confidence)):
            return self.gain
        dt = 0.0 if self._t_s is None else max(t_s - self._t_s, 0.0)
        self._t_s = t_s
        self._seen.append((t_s, m, v))
        while len(self._seen) > 1 and self._seen[1][0] <= t_s - st.window_s:
            self._seen.popleft()
        t_old, m_old, v_old = self._seen[0]
        if dt > 0 and t_old <= t_s - st.window_s + 1e-9:
            fade = math.exp(-dt / st.memory_s) if st.memory_s > 0 else 0.0
            d_map, d_mhe = m - m_old, v - v_old
            c = min(max(confidence, 0.0), 1.0) * dt
            self.s_xy = fade * self.s_xy + c * float(d_mhe @ d_map)
            self.s_xx = fade * self.s_xx + c * float(d_map @ d_map)
        return self.gain
