"""The arena's wind map: the MHE's wind estimates accumulated over position, for a controller that
predicts with the wind it will meet (issue 13) and for the dashboard's arrows.

Method: kernel regression on a grid (a Nadaraya-Watson smoother). Each estimate is splatted
trilinearly into a regular grid over the arena (cells 0.1 m along x, 0.2 m across and up) as a
weight and a weighted wind (and its square); the three accumulators are blurred with a Gaussian
kernel (`sigma_m`, per axis) and the map's wind in a cell is the blurred weighted wind over the
blurred weight plus a prior weight (`prior_weight`): where flights have been, the local mean of what
the MHE saw; away from them it falls smoothly to the prior mean, zero (no wind known). A query is a
trilinear interpolation of the precomputed grid: a few dozen numpy operations for any number of
points, tens of µs for 40 points (`rgblimp wind-map show --benchmark`; docs/experiments.md, Arena
wind map), far inside a 25 ms tick.
Chosen over a Gaussian process because the query must be cheap and fixed-cost whatever the number of
flights (a GP's cost grows with its samples, ~10⁴ per flight at 40 Hz, and needs sparsification to
stay fast), because adding a flight is adding to the accumulators (the map is updated after every
flight with no refit), and because the fan's jet is smooth on the scale of the kernel (0.15 m along
x, 0.25 m across and up), which the grid resolves.

Confidence in [0, 1]: n/(n + `half_count`) · 1/(1 + se²/`se_ref`²), with n the blurred weight (in
MHE samples, one per 25 ms tick) and se = σ/√n the standard error of the local mean from the blurred
spread σ of the estimates: 0 where nothing was seen, near 1 where many consistent estimates were.

File format (`save`/`load`): a NumPy `.npz` archive (no pickles) holding `meta`, a JSON document
{"format": "rgblimp-wind-map", "version": 1, "arena": name, "origin_ned_m": [x, y, z] (the first
cell's centre), "cell_m": [cx, cy, cz], "shape": [nx, ny, nz], "sigma_m": [sx, sy, sz],
"prior_weight", "half_count", "se_ref_mps", "flights", "sources": [what each flight was]}, and the
accumulators `weight` (nx, ny, nz) and `wind_sum`, `wind_sq_sum` (nx, ny, nz, 3), NED m/s. A file of
another format or version, or whose arrays disagree with its `meta`, is refused (UserError).
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter

from station.common.errors import UserError
from station.params.arena import Arena, paper_arena

FORMAT = "rgblimp-wind-map"
VERSION = 1
CELL_M = (0.1, 0.2, 0.2)
"""Cell sizes along x, y, z: finer along the arena, where a fan's jet is crossed (the crosswind
jet is about 0.7 m wide there), than across it and up, where flights differ by tens of cm."""
SIGMA_M = (0.15, 0.25, 0.25)
PRIOR_WEIGHT = 2.0
"""Pseudo-samples of zero wind in every cell: a cell seen by a few estimates only is pulled
towards zero (one tick of the MHE is one sample)."""
HALF_COUNT = 10.0
"""Confidence 0.5 (with consistent estimates) at this many samples, 0.25 s of flight."""
SE_REF_MPS = 0.1
MARGIN_M = 0.5
"""The grid reaches this far beyond the arena's corridor, ends and floor."""


def _meta_number(meta: dict[str, Any], key: str, path: Path) -> float:
    value = meta.get(key)
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"{path}: not a wind map (meta {key!r} must be a number)")
    return float(value)


class WindGrid:
    """A precomputed wind field on a regular grid: the mean wind (nx, ny, nz, 3) and the
    confidence (nx, ny, nz) at the cell centres, queried by trilinear interpolation (a
    `WindField`). `WindMap.grid()` is one; any field sampled on cells is another (the
    simulation's true wind, station/experiments/oracle_map.py).

    Both are stored interleaved, (nx·ny·nz, 4), so one query gathers each point's 8 corners
    once for the wind and the confidence together (`wind_and_confidence_at`, what the MPC asks
    every tick for its 22 points: docs/experiments.md, Arena wind map)."""

    def __init__(self, origin_ned_m: np.ndarray, cell_m: np.ndarray, mean: np.ndarray,
                 confidence: np.ndarray):  # fmt: skip
        nx, ny, nz = confidence.shape
        self.shape = (nx, ny, nz)
        self.origin_ned_m = np.asarray(origin_ned_m, dtype=float)
        self.cell_m = np.asarray(cell_m, dtype=float)
        self.mean = mean
        self.confidence = confidence
        self._values = np.concatenate(
            [mean.reshape(-1, 3), confidence.reshape(-1, 1)], axis=1
        )  # (nx·ny·nz, 4)
        self._inv_cell = 1.0 / self.cell_m
        self._upper = np.array([nx, ny, nz], dtype=float) - 1.0
        self._base_max = np.array([nx, ny, nz]) - 2
        self._strides = np.array([ny * nz, nz, 1])
        # Corner c = 4·bx + 2·by + bz (the order of the weights' outer product below).
        bits = np.array([[(c >> 2) & 1, (c >> 1) & 1, c & 1] for c in range(8)])
        self._offsets = bits @ self._strides

    def wind_and_confidence_at(self, p_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The wind (n, 3), NED m/s, and the confidence (n,) in [0, 1] at positions (n, 3): zero
        both off the grid. One gather of the 8 corners of each point's cell."""
        p = np.asarray(p_ned_m, dtype=float).reshape(-1, 3)
        g = (p - self.origin_ned_m) * self._inv_cell
        inside = ((g >= 0.0) & (g <= self._upper)).all(axis=1)
        base = np.minimum(np.maximum(g.astype(int), 0), self._base_max)
        f = np.minimum(np.maximum(g - base, 0.0), 1.0)
        f0 = 1.0 - f
        wx = np.stack((f0[:, 0], f[:, 0]), axis=1) * inside[:, None]
        w = (
            wx[:, :, None, None] * np.stack((f0[:, 1], f[:, 1]), axis=1)[:, None, :, None]
        ) * np.stack((f0[:, 2], f[:, 2]), axis=1)[:, None, None, :]
        corners = self._values[(base @ self._strides)[:, None] + self._offsets]  # (n, 8, 4)
        out = np.einsum("nc,nck->nk", w.reshape(len(p), 8), corners)
        return out[:, :3], np.minimum(np.maximum(out[:, 3], 0.0), 1.0)

    def wind_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        """The wind (n, 3), NED m/s, at positions (n, 3), NED m: zero off the grid."""
        return self.wind_and_confidence_at(p_ned_m)[0]

    def confidence_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        """How much the grid knows at positions (n, 3): (n,) in [0, 1]."""
        return self.wind_and_confidence_at(p_ned_m)[1]


@dataclass
class WindMap:
    """A wind map over a grid of cells (NED, metres; wind NED, m/s)."""

    arena: str
    origin_ned_m: np.ndarray
    """(3,) the centre of cell (0, 0, 0)."""
    cell_m: np.ndarray
    """(3,) the cell's size along x, y, z."""
    weight: np.ndarray
    """(nx, ny, nz) summed sample weight (unsmoothed)."""
    wind_sum: np.ndarray
    """(nx, ny, nz, 3) summed weight × wind."""
    wind_sq_sum: np.ndarray
    """(nx, ny, nz, 3) summed weight × wind²."""
    sigma_m: tuple[float, float, float] = SIGMA_M
    prior_weight: float = PRIOR_WEIGHT
    half_count: float = HALF_COUNT
    se_ref_mps: float = SE_REF_MPS
    sources: list[str] = field(default_factory=list)
    _grid: WindGrid | None = field(default=None, init=False, repr=False)

    @classmethod
    def empty(
        cls, arena: Arena | None = None, cell_m: tuple[float, float, float] = CELL_M
    ) -> WindMap:
        """A map that knows nothing (zero wind, zero confidence everywhere) over `arena`'s
        corridor (the paper's by default), floor to ceiling, with a margin."""
        a = arena or paper_arena()
        lat = a.limits.lateral_limit_m
        low = np.array([-MARGIN_M, -lat - MARGIN_M, -a.limits.ceiling_m - MARGIN_M])
        high = np.array([a.limits.length_m + MARGIN_M, lat + MARGIN_M, MARGIN_M])
        cell = np.array(cell_m, dtype=float)
        shape = tuple(int(n) for n in np.ceil((high - low) / cell).astype(int) + 1)
        return cls(
            arena=a.name,
            origin_ned_m=low,
            cell_m=cell,
            weight=np.zeros(shape),
            wind_sum=np.zeros((*shape, 3)),
            wind_sq_sum=np.zeros((*shape, 3)),
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        nx, ny, nz = self.weight.shape
        return nx, ny, nz

    @property
    def flights(self) -> int:
        return len(self.sources)

    @property
    def samples(self) -> float:
        return float(self.weight.sum())

    def extent_ned_m(self) -> tuple[list[float], list[float]]:
        """The lowest and highest cell centres."""
        high = self.origin_ned_m + self.cell_m * (np.array(self.shape) - 1)
        return self.origin_ned_m.tolist(), high.tolist()

    def copy(self) -> WindMap:
        return WindMap(
            self.arena, self.origin_ned_m.copy(), self.cell_m.copy(), self.weight.copy(),
            self.wind_sum.copy(), self.wind_sq_sum.copy(), self.sigma_m, self.prior_weight,
            self.half_count, self.se_ref_mps, list(self.sources),
        )  # fmt: skip

    def cleared(self) -> WindMap:
        """The same grid and arena, knowing nothing."""
        out = self.copy()
        out.weight[:] = 0.0
        out.wind_sum[:] = 0.0
        out.wind_sq_sum[:] = 0.0
        out.sources = []
        return out

    # -- learning ---------------------------------------------------------------------------
    def add_samples(
        self,
        p_ned_m: np.ndarray,
        wind_ned_mps: np.ndarray,
        weights: np.ndarray | None = None,
        source: str | None = None,
    ) -> None:
        """Adds wind samples (n, 3) at positions (n, 3), each of weight 1 unless given; rows with
        a non-finite value and positions off the grid are skipped. `source` names the flight."""
        p = np.asarray(p_ned_m, dtype=float).reshape(-1, 3)
        w = np.asarray(wind_ned_mps, dtype=float).reshape(-1, 3)
        k = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
        if not len(p) == len(w) == len(k):
            raise ValueError("add_samples: positions, winds and weights differ in length")
        ok = np.isfinite(p).all(axis=1) & np.isfinite(w).all(axis=1) & np.isfinite(k) & (k > 0)
        base, frac, inside = self._cells(p[ok])
        w, k = w[ok][inside], k[ok][inside]
        base, frac = base[inside], frac[inside]
        for corner in range(8):
            bits = np.array([(corner >> axis) & 1 for axis in range(3)])
            idx = base + bits
            share = k * np.prod(np.where(bits, frac, 1.0 - frac), axis=1)
            where = (idx[:, 0], idx[:, 1], idx[:, 2])
            np.add.at(self.weight, where, share)
            np.add.at(self.wind_sum, where, share[:, None] * w)
            np.add.at(self.wind_sq_sum, where, share[:, None] * w * w)
        if source is not None:
            self.sources.append(source)
        self._grid = None

    # -- querying ---------------------------------------------------------------------------
    def _cells(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each point's lower cell (n, 3), its fraction towards the upper one, and whether the
        point lies inside the grid."""
        g = (p - self.origin_ned_m) / self.cell_m
        upper = np.array(self.shape) - 1
        inside = np.all((g >= 0.0) & (g <= upper), axis=1)
        base = np.clip(np.floor(g).astype(int), 0, upper - 1)
        frac = np.clip(g - base, 0.0, 1.0)
        return base, frac, inside

    def grid(self) -> WindGrid:
        """The smoothed map (computed once per change of the accumulators)."""
        if self._grid is None:
            sigma = [s / c for s, c in zip(self.sigma_m, self.cell_m, strict=True)]
            # A kernel of peak 1 (not of unit mass): n is the number of samples nearby, each
            # counted by exp(−d²/2σ²), so the prior weight and the confidence are in samples.
            peak = (2 * math.pi) ** 1.5 * math.prod(sigma)

            def blur(a: np.ndarray) -> np.ndarray:
                return peak * gaussian_filter(a, sigma, mode="constant")

            n = blur(self.weight)
            s = np.stack([blur(self.wind_sum[..., i]) for i in range(3)], axis=-1)
            q = np.stack([blur(self.wind_sq_sum[..., i]) for i in range(3)], axis=-1)
            n = np.maximum(n, 0.0)
            mean = s / (n + self.prior_weight)[..., None]
            safe = np.maximum(n, 1e-12)[..., None]
            var = np.maximum(q / safe - (s / safe) ** 2, 0.0).sum(axis=-1)
            se2 = var / np.maximum(n, 1e-12)
            count = n / (n + self.half_count)
            confidence = np.where(n > 1e-9, count / (1.0 + se2 / self.se_ref_mps**2), 0.0)
            self._grid = WindGrid(self.origin_ned_m, self.cell_m, mean, confidence)
        return self._grid

    def _smoothed(self) -> tuple[np.ndarray, np.ndarray]:
        grid = self.grid()
        return grid.mean, grid.confidence

    def wind_and_confidence_at(self, p_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`wind_at` and `confidence_at` in one query (`WindGrid.wind_and_confidence_at`)."""
        return self.grid().wind_and_confidence_at(p_ned_m)

    def wind_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        """The map's wind (n, 3), NED m/s, at positions (n, 3), NED m: zero where it knows
        nothing (and off its grid)."""
        return self.grid().wind_at(p_ned_m)

    def confidence_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        """How much the map knows at positions (n, 3): (n,) in [0, 1]."""
        return self.grid().confidence_at(p_ned_m)

    def cell_centres(self) -> np.ndarray:
        """(nx, ny, nz, 3) NED m."""
        axes = [
            self.origin_ned_m[a] + self.cell_m[a] * np.arange(n) for a, n in enumerate(self.shape)
        ]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def known_cells(self, min_confidence: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """The centres (m, 3) and winds (m, 3) of the cells at least this confident."""
        mean, conf = self._smoothed()
        where = conf >= min_confidence
        return self.cell_centres()[where], mean[where]

    def arrows(
        self, spacing_m: float = 0.4, min_confidence: float = 0.5
    ) -> tuple[np.ndarray, np.ndarray]:
        """Where to draw the map (the dashboard): on a horizontal lattice `spacing_m` apart, in
        each column the most confident cell, if at least `min_confidence`; its centre (m, 3)
        and wind (m, 3), NED."""
        mean, conf = self._smoothed()
        sx, sy = (max(1, round(spacing_m / c)) for c in self.cell_m[:2])
        sub = conf[::sx, ::sy, :]
        best = np.argmax(sub, axis=2)
        ii, jj = np.meshgrid(
            np.arange(sub.shape[0]) * sx, np.arange(sub.shape[1]) * sy, indexing="ij"
        )
        keep = np.take_along_axis(sub, best[..., None], axis=2)[..., 0] >= min_confidence
        i, j, k = ii[keep], jj[keep], best[keep]
        centres = self.origin_ned_m + self.cell_m * np.stack([i, j, k], axis=1)
        return centres, mean[i, j, k]

    # -- the file ---------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> WindMap:
        """The map in `path` (`load_wind_map`)."""
        return load_wind_map(path)

    def meta(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "arena": self.arena,
            "origin_ned_m": self.origin_ned_m.tolist(),
            "cell_m": self.cell_m.tolist(),
            "shape": list(self.shape),
            "sigma_m": list(self.sigma_m),
            "prior_weight": self.prior_weight,
            "half_count": self.half_count,
            "se_ref_mps": self.se_ref_mps,
            "flights": self.flights,
            "sources": list(self.sources),
        }

    def save(self, path: str | Path) -> None:
        """Writes the map (see the module docstring); UserError if the file cannot be written."""
        target = Path(path)
        try:
            with open(target, "wb") as handle:
                np.savez_compressed(
                    handle, meta=np.array(json.dumps(self.meta())), weight=self.weight,
                    wind_sum=self.wind_sum, wind_sq_sum=self.wind_sq_sum,
                )  # fmt: skip
        except OSError as exc:
            raise UserError(f"{target}: cannot write the wind map: {exc.strerror}") from None


def load_wind_map(path: str | Path) -> WindMap:
    """The map in `path`; UserError, worded, if it is missing, corrupt or of another format."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: no such wind map file")
    try:
        with np.load(p, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {k: np.asarray(data[k], dtype=float) for k in
                      ("weight", "wind_sum", "wind_sq_sum")}  # fmt: skip
    except OSError as exc:
        raise UserError(f"{p}: cannot read the wind map: {exc.strerror}") from None
    except (ValueError, KeyError, zipfile.BadZipFile, EOFError):
        raise UserError(
            f"{p}: not a wind map (an .npz archive written by `rgblimp wind-map fit`), or cut short"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise UserError(f"{p}: not a wind map (format {FORMAT!r} expected)")
    if meta.get("version") != VERSION:
        raise UserError(
            f"{p}: wind map version {meta.get('version')!r}, this station reads {VERSION}"
        )
    try:
        shape = tuple(int(n) for n in meta["shape"])
        origin = np.array(meta["origin_ned_m"], dtype=float).reshape(3)
        sigma = tuple(float(s) for s in meta["sigma_m"])
        sources = [str(s) for s in meta.get("sources", [])]
        cell = np.array(meta["cell_m"], dtype=float).reshape(3)
        arena = str(meta["arena"])
    except (KeyError, TypeError, ValueError):
        raise UserError(f"{p}: not a wind map (meta incomplete)") from None
    numbers = {k: _meta_number(meta, k, p) for k in
               ("prior_weight", "half_count", "se_ref_mps")}  # fmt: skip
    ok = (
        len(shape) == 3 and min(shape) >= 2 and len(sigma) == 3
        and arrays["weight"].shape == shape
        and arrays["wind_sum"].shape == (*shape, 3) and arrays["wind_sq_sum"].shape == (*shape, 3)
        and all(np.isfinite(a).all() for a in arrays.values()) and np.isfinite(origin).all()
        and np.isfinite(cell).all() and cell.min() > 0 and min(sigma) > 0
        and numbers["prior_weight"] > 0 and numbers["half_count"] > 0 and numbers["se_ref_mps"] > 0
    )  # fmt: skip
    if not ok:
        raise UserError(f"{p}: not a wind map (its arrays disagree with its meta)")
    return WindMap(
        arena, origin, cell, arrays["weight"], arrays["wind_sum"],
        arrays["wind_sq_sum"], (sigma[0], sigma[1], sigma[2]), numbers["prior_weight"],
        numbers["half_count"], numbers["se_ref_mps"], sources,
    )  # fmt: skip
