"""The identification's intervals are honest: over repeated noisy logs of one run (same truck,
same road, new sensor noise, jitter and dropped messages each time), the spread of each
estimate matches the standard error the fit reports, and the 95 % intervals hold the true
value about 95 % of the time (D_d's error includes the smoothing's systematic part, so its
intervals may be wider than the spread). Checked for the road-free estimates, p_b and p_a V_a (strut
level) and D_d (body level), which are cheap enough to repeat 40 times. ``-s`` prints them."""

from __future__ import annotations

import numpy as np
import pytest

from hp_ident.align import align
from hp_ident.fits import Z95, fit_damping, fit_strut, hac_covariance
from hp_ident.synth import SensorModel, VirtualTruck, raw_series, truck_config
from hp_sim.config import CORNER_KEYS, TwinConfig

REPEATS = 40


def test_reported_standard_errors_match_the_spread_over_repeated_noisy_logs() -> None:
    cfg = truck_config(TwinConfig.default(), duration_s=10.0, charge_loss={"rl": 0.35}, orifice_m={"fr": 3.8e-3},
                       road_seed=11)
    truck = VirtualTruck(cfg, SensorModel())
    truth = truck.truth()
    area, g = cfg.strut.piston_area_m2, cfg.vehicle.gravity_m_s2
    true = {"p_b": np.asarray(cfg.vehicle.static_strut_load_n()) / area,
            "p_a V_a": np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in cfg.design.struts]),
            "D_d": np.array([s.orifice_diameter_m for s in cfg.design.struts])}
    est: dict[str, list[list[float]]] = {k: [] for k in true}
    err: dict[str, list[list[float]]] = {k: [] for k in true}
    for k in range(REPEATS):
        al = align(raw_series(truck.log(truth=truth, sensors=SensorModel(seed=1000 + k))))
        fits = []
        for c in CORNER_KEYS:
            ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
            fits.append(fit_strut(c, al.values[f"stroke_{c}"][ok], al.values[f"pressure_{c}"][ok], cfg.strut, lag=50))
        mass = sum(f.static_pressure_pa.value for f in fits) * area / g
        P, okp = al.stack([f"pressure_{c}" for c in CORNER_KEYS])
        Y, oky = al.stack([f"stroke_{c}" for c in CORNER_KEYS])
        damping = fit_damping(P, Y, al.values["accel_z"], okp & oky & al.valid["accel_z"], al.rate_hz, mass, cfg.strut,
                              np.full(4, 5e-3), lag=50)
        for name, values in (("p_b", [f.static_pressure_pa for f in fits]), ("p_a V_a", [f.charge_pv_j for f in fits]),
                             ("D_d", list(damping.orifice_m))):
            est[name].append([e.value for e in values])
            err[name].append([e.std for e in values])
    print()
    for name, t in true.items():
        e, s = np.array(est[name]), np.array(err[name])
        ratio = np.std(e, axis=0, ddof=1) / np.mean(s, axis=0)
        coverage = float(np.mean(np.abs(e - t[None]) <= Z95 * s))
        print(f"{name}: spread / reported std per corner {np.array2string(ratio, precision=2)}, "
              f"95 % intervals hold the truth {coverage:.1%} of {e.size}")
        # the spread of a standard deviation over 40 draws is about 11 %: allow three of those.
        # D_d's standard error also holds the smoothing's systematic part (the same in every
        # draw, so it does not show in the spread): its spread may be smaller, not larger.
        low = 0.3 if name == "D_d" else 0.65
        assert np.all((ratio > low) & (ratio < 1.4)), ratio
        assert 0.88 <= coverage <= 1.0, coverage
        assert np.all(np.abs(np.mean(e, axis=0) - t) < 2.0 * np.mean(s, axis=0))  # no bias beyond the interval


@pytest.mark.parametrize(("n", "k", "lag"), [(400, 3, 20), (30, 2, 50), (3, 2, 50), (50, 4, 0)])
def test_the_sandwich_covariance_is_the_bartlett_double_sum(n: int, k: int, lag: int) -> None:
    """hac_covariance against its definition: bread (sum over t, s of w(t - s) g_t g_s^T) bread
    n / (n - k), w(l) = 1 - |l| / (lag + 1) for |l| <= lag, g_t = jac_t resid_t."""
    rng = np.random.default_rng(n + k + lag)
    jac, resid = rng.normal(size=(n, k)), np.cumsum(rng.normal(size=n))  # correlated residuals
    g = jac * resid[:, None]
    lags = np.subtract.outer(np.arange(n), np.arange(n))
    w = np.where(np.abs(lags) <= lag, 1.0 - np.abs(lags) / (lag + 1.0), 0.0)
    bread = np.linalg.inv(jac.T @ jac)
    expected = bread @ (g.T @ w @ g) @ bread * (n / max(n - k, 1))
    np.testing.assert_allclose(hac_covariance(jac, resid, lag), expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())
