"""The virtual truck's sensors (hp_sim.virtual_truck): chunked live driving equals one long
run, the signals are the twin's own channels, a leak shows as a sag on its corner only while
the static pressure (set by the load) stays, and noise has the stated sigma."""

from __future__ import annotations

import numpy as np
import pytest

from hp_sim.config import ConfigError, RunConfig, TwinConfig
from hp_sim.faults import StrutFault, design_at, static_stroke_m
from hp_sim.integrator import simulate
from hp_sim.model import static_gas_pressure_pa
from hp_sim.virtual_truck import TRUCK_SIGNALS, SensorNoise, TruckStream, truck_signals

QUIET = SensorNoise(0.0, 0.0, 0.0, 0.0)


def _config(duration_s: float) -> TwinConfig:
    return TwinConfig(run=RunConfig(duration_s=duration_s, warmup_s=0.0))


def test_live_chunks_equal_one_run_and_the_signals_are_the_twins_channels() -> None:
    cfg = _config(3.0)
    stream = TruckStream(cfg, noise=QUIET, rate_hz=500.0)
    parts = [stream.advance_to(k) for k in (7, 7, 1001, 2999, 10**9)]
    index = np.concatenate([p[0] for p in parts])
    got = np.concatenate([p[1] for p in parts])
    np.testing.assert_array_equal(index, np.arange(0, 3000, 2))  # every 2nd sample, none twice, none missing
    full = simulate([cfg.design], stream.road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True).data[0]
    np.testing.assert_array_equal(got, truck_signals(full[::2], cfg.vehicle.gravity_m_s2))
    assert stream.advance_to(10**9)[0].size == 0  # the road has ended
    # at rest the IMU reads +g and the gas sits near its static pressure
    assert got[:, TRUCK_SIGNALS.index("accel_z")].mean() == pytest.approx(cfg.vehicle.gravity_m_s2, rel=0.01)
    np.testing.assert_allclose(got[:, 0:4].mean(axis=0), static_gas_pressure_pa(cfg.vehicle, cfg.strut), rtol=0.02)


def test_a_leak_sags_its_corner_only_while_the_static_pressure_stays() -> None:
    cfg = _config(12.0)
    leak = StrutFault("rl", "leak", start_s=2.0, rate_per_s=0.05)  # 25 % lost at 7 s, 50 % at 12 s
    healthy = TruckStream(cfg, noise=QUIET, stroke_reference="nominal").advance_to(10**9)[1]
    leaking = TruckStream(cfg, [leak], noise=QUIET, stroke_reference="nominal").advance_to(10**9)[1]
    zeroed = TruckStream(cfg, [leak], noise=QUIET).advance_to(10**9)[1]  # zero at the strut's own static point
    late = slice(-1000, None)  # the last 2 s, 45-50 % of the charge lost
    sag = leaking[late, 4:8].mean(axis=0) - healthy[late, 4:8].mean(axis=0)
    expected = (static_stroke_m(design_at(cfg.design, [leak], 11.0), cfg.vehicle, cfg.strut)
                - static_stroke_m(cfg.design, cfg.vehicle, cfg.strut))
    print(f"sag after 45-50 % lost: {1000 * sag[2]:.1f} mm (static prediction at 11 s {1000 * expected[2]:.1f} mm)")
    assert sag[2] == pytest.approx(expected[2], rel=0.1)
    assert np.abs(sag[[0, 1, 3]]).max() < 0.1 * sag[2]  # the other corners move little (body tilts)
    p_late = leaking[late, 0:4].mean(axis=0)
    np.testing.assert_allclose(p_late, static_gas_pressure_pa(cfg.vehicle, cfg.strut), rtol=0.03)
    assert abs(zeroed[late, 6].mean() - healthy[late, 6].mean()) < 0.1 * sag[2]
    # the stiffer gas spring: larger pressure swings on the leaking corner
    assert leaking[late, 2].std() > 1.2 * healthy[late, 2].std()


def test_sensor_noise_has_its_sigma_and_the_rate_must_divide_the_step() -> None:
    cfg = _config(4.0)
    noise = SensorNoise(pressure_pa=50e3, stroke_m=1e-3, accel_m_s2=0.1, gyro_rad_s=0.01)
    clean = TruckStream(cfg, noise=QUIET, seed=1).advance_to(10**9)[1]
    noisy = TruckStream(cfg, noise=noise, seed=1).advance_to(10**9)[1]
    np.testing.assert_allclose((noisy - clean).std(axis=0), noise.sigmas(), rtol=0.1)
    with pytest.raises(ConfigError, match="rate_hz = 300"):
        TruckStream(cfg, rate_hz=300.0)
    with pytest.raises(ConfigError, match="stroke_reference = 'axle'"):
        TruckStream(cfg, stroke_reference="axle")
