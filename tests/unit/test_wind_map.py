"""The arena wind map (station/estimation/wind_map.py): what it learns, its queries, its file."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from station.common.errors import UserError
from station.estimation.wind_map import WindMap, load_wind_map


def _jet(p: np.ndarray) -> np.ndarray:
    """A smooth crosswind bump around x = 3 m (NED m/s)."""
    vy = 0.9 * np.exp(-((p[:, 0] - 3.0) ** 2) / (2 * 0.5**2))
    return np.stack([np.zeros(len(p)), vy, np.zeros(len(p))], axis=1)


def _learned(flights: int = 4, noise: float = 0.1) -> WindMap:
    rng = np.random.default_rng(1)
    m = WindMap.empty()
    for k in range(flights):
        x = np.linspace(0.5, 5.5, 240)
        p = np.stack([x, 0.1 * k * np.sin(x), np.full_like(x, -1.5 + 0.05 * k)], axis=1)
        m.add_samples(p, _jet(p) + rng.normal(0.0, noise, (len(p), 3)), source=f"flight {k}")
    return m


def test_an_empty_map_knows_nothing():
    m = WindMap.empty()
    p = np.array([[3.0, 0.0, -1.5], [0.0, 0.0, 0.0], [50.0, 0.0, -1.5]])
    assert m.wind_at(p).shape == (3, 3) and not m.wind_at(p).any()
    assert m.confidence_at(p).shape == (3,) and not m.confidence_at(p).any()
    assert m.flights == 0 and m.samples == 0


def test_it_learns_the_wind_where_flown_and_stays_zero_elsewhere():
    m = _learned()
    path = np.stack([np.linspace(1.0, 5.0, 30), np.zeros(30), np.full(30, -1.55)], axis=1)
    assert np.max(np.abs(m.wind_at(path) - _jet(path))) < 0.08
    assert np.all(m.confidence_at(path) > 0.7)
    far = np.array([[3.0, 1.8, -1.5], [3.0, 0.0, -3.2], [-5.0, 0.0, -1.5]])  # aside, up, off grid
    assert np.allclose(m.wind_at(far), 0.0, atol=1e-6)
    assert np.all(m.confidence_at(far) < 0.05)
    assert m.flights == 4 and m.sources[0] == "flight 0"


def test_spread_lowers_the_confidence():
    calm, noisy = _learned(noise=0.02), _learned(noise=0.6)
    p = np.array([[3.0, 0.0, -1.5]])
    assert noisy.confidence_at(p)[0] < calm.confidence_at(p)[0] - 0.05


def test_non_finite_samples_are_skipped():
    m = WindMap.empty()
    p = np.array([[3.0, 0.0, -1.5], [3.0, 0.0, -1.5]])
    m.add_samples(p, np.array([[0.0, 1.0, 0.0], [np.nan, 5.0, 0.0]]))
    assert m.samples == pytest.approx(1.0)
    assert m.wind_at(p[:1])[0, 1] > 0.0


def test_the_query_is_the_trilinear_interpolation_of_the_grid():
    m = _learned()
    mean = m._smoothed()[0]
    axes = [m.origin_ned_m[a] + m.cell_m[a] * np.arange(n) for a, n in enumerate(m.shape)]
    reference = RegularGridInterpolator(axes, mean)
    rng = np.random.default_rng(2)
    p = np.stack([rng.uniform(0, 6, 50), rng.uniform(-1, 1, 50), rng.uniform(-2, -1, 50)], axis=1)
    assert np.allclose(m.wind_at(p), reference(p), atol=1e-12)


def test_save_load_round_trip_and_clear(tmp_path):
    m = _learned()
    path = tmp_path / "map.npz"
    m.save(path)
    back = load_wind_map(path)
    p = np.stack([np.linspace(0, 6, 40), np.zeros(40), np.full(40, -1.5)], axis=1)
    assert np.array_equal(back.wind_at(p), m.wind_at(p))
    assert back.arena == "paper" and back.sources == m.sources
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
    assert meta["format"] == "rgblimp-wind-map" and meta["version"] == 1
    cleared = back.cleared()
    assert cleared.flights == 0 and not cleared.wind_at(p).any() and cleared.shape == m.shape


def test_arrows_only_where_confident():
    at, wind = _learned().arrows(0.4)
    assert len(at) > 5 and wind.shape == at.shape
    assert np.all(np.abs(at[:, 1]) < 1.0)  # the flights stayed near y = 0
    assert len(WindMap.empty().arrows(0.4)[0]) == 0


def _rewrite(path, **changes):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    for key, value in changes.items():
        if key in meta:
            meta[key] = value
        else:
            arrays[key] = value
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)


@pytest.mark.parametrize(
    "damage",
    ["garbage", "truncated", "version", "format", "shape", "nan", "not-npz-json"],
)
def test_a_corrupt_file_is_a_user_error(tmp_path, damage):
    path = tmp_path / "map.npz"
    _learned(1).save(path)
    if damage == "garbage":
        path.write_bytes(b"not a map at all")
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif damage == "version":
        _rewrite(path, version=99)
    elif damage == "format":
        _rewrite(path, format="something-else")
    elif damage == "shape":
        _rewrite(path, weight=np.zeros((3, 3, 3)))
    elif damage == "nan":
        with np.load(path) as data:
            weight = data["weight"].copy()
        weight[0, 0, 0] = np.nan
        _rewrite(path, weight=weight)
    else:
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("meta.npy", "{}")
    with pytest.raises(UserError, match="wind map"):
        load_wind_map(path)


def test_a_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="no such wind map"):
        load_wind_map(tmp_path / "none.npz")


def test_off_the_grid_it_knows_nothing_even_beside_what_it_learned():
    m = WindMap.empty()
    _, high = m.extent_ned_m()
    edge = np.array([high]) - 0.01
    m.add_samples(np.repeat(edge, 50, axis=0), np.tile([1.0, 0.0, 0.0], (50, 1)))
    assert m.wind_at(edge)[0, 0] > 0.2 and m.confidence_at(edge)[0] > 0.2
    beyond = edge + [0.3, 0.0, 0.0]
    assert not m.wind_at(beyond).any() and not m.confidence_at(beyond).any()
