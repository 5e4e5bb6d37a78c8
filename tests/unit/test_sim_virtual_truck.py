"""The virtual truck's sensors (hp_sim.virtual_truck): chunked live driving equals one long
run, the signals are the twin's own channels, a leak shows as a sag on its corner and sheds
load onto the other diagonal (four struts under a rigid body), read from the calibration ride
height or from each strut's own static point; the gas temperature changes the charge by the gas
law and is published; seal friction is in the strut force; noise has the stated sigma."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hp_sim.config import CORNER_KEYS, ConfigError, CornerDesign, RunConfig, TwinConfig
from hp_sim.faults import GasTemperature, StrutFault, design_at
from hp_sim.integrator import simulate
from hp_sim.model import static_gas_pressure_pa
from hp_sim.signals import group_start
from hp_sim.statics import static_equilibrium
from hp_sim.virtual_truck import TRUCK_SIGNALS, SensorNoise, TruckStream, truck_signals

QUIET = SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0)
TEMPERATURES = slice(TRUCK_SIGNALS.index("temperature_fl"), TRUCK_SIGNALS.index("temperature_rr") + 1)


def _config(duration_s: float) -> TwinConfig:
    return TwinConfig(run=RunConfig(duration_s=duration_s, warmup_s=0.0))


def _pv(design: CornerDesign) -> np.ndarray:
    return np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in design.struts])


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
    # at rest the IMU reads +g and the gas sits near its static pressure; the gas at 20 C
    assert got[:, TRUCK_SIGNALS.index("accel_z")].mean() == pytest.approx(cfg.vehicle.gravity_m_s2, rel=0.01)
    np.testing.assert_allclose(got[:, 0:4].mean(axis=0), static_gas_pressure_pa(cfg.vehicle, cfg.strut), rtol=0.02)
    assert (got[:, TEMPERATURES] == 293.15).all()


def test_a_leak_sags_its_corner_and_sheds_load_onto_the_other_diagonal() -> None:
    """RL loses 45-50 % of its charge: read from the calibration ride height its stroke shows
    the sag of the static equilibrium (within 10 %); its static pressure falls and its
    diagonal partner's (FR) too, while FL and RR carry more (the body cannot twist); read from
    each strut's own static point the stroke does not move."""
    cfg = _config(12.0)
    leak = StrutFault("rl", "leak", start_s=2.0, rate_per_s=0.05)  # 25 % lost at 7 s, 50 % at 12 s
    healthy = TruckStream(cfg, noise=QUIET).advance_to(10**9)[1]
    stream = TruckStream(cfg, [leak], noise=QUIET)
    leaking = stream.advance_to(10**9)[1]
    zeroed = TruckStream(cfg, [leak], noise=QUIET, stroke_zero="static").advance_to(10**9)[1]
    late = slice(-1000, None)  # the last 2 s, 45-50 % of the charge lost
    sag = leaking[late, 4:8].mean(axis=0) - healthy[late, 4:8].mean(axis=0)
    statics = static_equilibrium(_pv(design_at(cfg.design, [leak], 11.0)), cfg.vehicle, cfg.strut, _pv(cfg.design))
    print(f"sag after 45-50 % lost: {1000 * sag[2]:.1f} mm (static equilibrium at 11 s {1000 * statics.stroke_m[2]:.1f} mm); "
          f"loads {np.round(100 * (statics.loads_n / np.asarray(cfg.vehicle.static_strut_load_n()) - 1), 1)} %")
    assert sag[2] == pytest.approx(statics.stroke_m[2], rel=0.1)
    p_late = leaking[late, 0:4].mean(axis=0) / static_gas_pressure_pa(cfg.vehicle, cfg.strut) - 1.0
    shed = statics.loads_n / np.asarray(cfg.vehicle.static_strut_load_n()) - 1.0
    assert shed[2] < -0.05 and shed[1] < -0.05 and shed[0] > 0.05 and shed[3] > 0.05
    np.testing.assert_allclose(p_late, shed, atol=0.02)  # the mean pressure carries the shed loads
    assert statics.diagonal_skew > 0.05, "FR-RL carries less"
    assert abs(zeroed[late, 6].mean() - healthy[late, 6].mean()) < 0.1 * sag[2]
    # the stiffer gas spring: larger pressure swings on the leaking corner
    assert leaking[late, 2].std() > healthy[late, 2].std()
    now = static_equilibrium(_pv(stream.design_now()), cfg.vehicle, cfg.strut, _pv(cfg.design))
    np.testing.assert_allclose(stream.static_now().stroke_m, now.stroke_m, rtol=0.02)  # refreshed as the leak goes (fault_refresh_s)


def test_a_payload_beyond_the_calibrated_one_sags_every_strut() -> None:
    """The truck calibrated empty carries 10 t more: read from the calibration every strut
    sags as the static equilibrium says (a smooth road: the ride hardly moves the mean), and the
    loads are the loaded truck's split."""
    cfg = dataclasses.replace(_config(4.0), road=dataclasses.replace(TwinConfig().road, road_class="A"))
    loaded = dataclasses.replace(cfg, vehicle=dataclasses.replace(cfg.vehicle, sprung_mass_kg=61_200.0))
    rows = TruckStream(loaded, noise=QUIET, calibration=cfg).advance_to(10**9)[1]
    statics = static_equilibrium(_pv(cfg.design), loaded.vehicle, cfg.strut, _pv(cfg.design), cfg.vehicle)
    assert (statics.stroke_m > 0.01).all()
    np.testing.assert_allclose(statics.loads_n, loaded.vehicle.static_strut_load_n(), rtol=1e-9)
    np.testing.assert_allclose(rows[-1000:, 4:8].mean(axis=0), statics.stroke_m, atol=1e-3)


def test_the_gas_temperature_scales_the_charge_and_is_published() -> None:
    """Every strut at -35 C: each holds 238.15 / 293.15 of its 20 C charge (the gas law at the
    accumulator's volume), all four sag alike (no load shed), and the temperature columns read
    it; a ramp from 20 to 60 C is followed in the columns."""
    cfg = _config(6.0)
    cold = TruckStream(cfg, noise=QUIET, temperatures=[GasTemperature(-35.0)])
    rows = cold.advance_to(10**9)[1]
    np.testing.assert_allclose(_pv(cold.design_now()), _pv(cfg.design) * 238.15 / 293.15, rtol=1e-12)
    np.testing.assert_allclose(rows[:, TEMPERATURES], 238.15)
    statics = cold.static_now()
    np.testing.assert_allclose(statics.loads_n, cfg.vehicle.static_strut_load_n(), rtol=1e-9)
    assert abs(statics.diagonal_skew) < 1e-9 and (statics.stroke_m > 0.03).all()
    warming = TruckStream(cfg, noise=QUIET, temperatures=[GasTemperature(20.0, 60.0, ramp_start_s=1.0, ramp_s=4.0)])
    index, rows = warming.advance_to(10**9)
    t = index * cfg.run.step_s
    expected = 293.15 + np.clip((t - 1.0) / 4.0, 0.0, 1.0) * 40.0
    np.testing.assert_allclose(rows[:, TRUCK_SIGNALS.index("temperature_rl")], expected, atol=40.0 * 0.1 / 4.0 + 1e-9)
    with pytest.raises(ConfigError, match="gas_temperature.start_c"):
        GasTemperature(-100.0)
    with pytest.raises(ConfigError, match="each corner in one temperature"):
        TruckStream(cfg, temperatures=[GasTemperature(10.0), GasTemperature(30.0, corners=("rl",))])


def test_seal_friction_is_in_the_strut_force_and_damps_the_ride() -> None:
    """3 kN on every strut: the strut force (total) differs from the gas and damper forces by
    the friction's smooth sign of the stroke rate, and the strokes move less."""
    cfg = _config(6.0)
    rough = CornerDesign(*(dataclasses.replace(s, seal_friction_n=3000.0) for s in cfg.design.struts))
    free = simulate([cfg.design], TruckStream(cfg).road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True).data[0]
    sticky = simulate([rough], TruckStream(cfg).road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True).data[0]
    y, v = group_start("deflection"), group_start("deflection_rate")
    f = group_start("strut_force")
    assert (sticky[:, y : y + 4].std(axis=0) < 0.9 * free[:, y : y + 4].std(axis=0)).all()
    frictionless = simulate([cfg.design], TruckStream(cfg).road.elevation_m, cfg.vehicle, cfg.strut, cfg.run,
                            full=True, seal_friction_n=np.zeros(4)).data[0]
    np.testing.assert_array_equal(frictionless, free)
    # the same states with friction 0 and 3 kN: the forces differ by F_s s(v)
    from hp_sim.integrator import telemetry_at
    from hp_sim.model import pack_parameters
    from hp_sim.signals import N_ALL

    states = np.zeros((50, 14))
    states[:, 10:14] = np.linspace(-0.3, 0.3, 50)[:, None]  # wheel rates: strut rates v
    road = np.zeros((50, 4))
    a = telemetry_at(states, road, pack_parameters(rough, cfg.vehicle, cfg.strut)[0], N_ALL)
    b = telemetry_at(states, road, pack_parameters(cfg.design, cfg.vehicle, cfg.strut)[0], N_ALL)
    rate = a[:, v : v + 4]
    sign = (rate / cfg.strut.seal_friction_velocity_m_s) / np.sqrt(1.0 + (rate / cfg.strut.seal_friction_velocity_m_s) ** 2)
    np.testing.assert_allclose(a[:, f : f + 4] - b[:, f : f + 4], 3000.0 * sign, rtol=1e-9, atol=1e-6)
    assert CORNER_KEYS == ("fl", "fr", "rl", "rr")


def test_sensor_noise_has_its_sigma_and_the_rate_must_divide_the_step() -> None:
    cfg = _config(4.0)
    noise = SensorNoise(pressure_pa=50e3, stroke_m=1e-3, accel_m_s2=0.1, gyro_rad_s=0.01, temperature_k=0.5)
    clean = TruckStream(cfg, noise=QUIET, seed=1).advance_to(10**9)[1]
    noisy = TruckStream(cfg, noise=noise, seed=1).advance_to(10**9)[1]
    np.testing.assert_allclose((noisy - clean).std(axis=0), noise.sigmas(), rtol=0.1)
    with pytest.raises(ConfigError, match="rate_hz = 300"):
        TruckStream(cfg, rate_hz=300.0)
    with pytest.raises(ConfigError, match="stroke_zero = 'nominal'"):
        TruckStream(cfg, stroke_zero="nominal")


def test_the_design_is_refreshed_often_enough_that_one_refresh_moves_a_charge_by_at_most_a_tenth_of_a_percent() -> None:
    from hp_sim.virtual_truck import FAULT_REFRESH_CHANGE, FAULT_REFRESH_MAX_S, fault_refresh_s

    step = 1e-3
    assert fault_refresh_s((), (), 0.0, step) == FAULT_REFRESH_MAX_S == 0.5
    slow_leak, fast_clog = StrutFault("rl", "leak", 120.0, 0.30 / 240.0), StrutFault("fr", "clog", 1.0, 0.05, 0.8)
    warming = GasTemperature(20.0, 60.0, ramp_start_s=0.0, ramp_s=600.0)
    assert fault_refresh_s((slow_leak,), (warming,), 200.0, step) == 0.5  # 0.06 % and 0.01 % a refresh
    assert fault_refresh_s((slow_leak, fast_clog), (), 2.0, step) == pytest.approx(0.02)  # the faster one sets it
    assert fault_refresh_s((fast_clog,), (), 0.3, step) == pytest.approx(0.5)  # not started within 0.5 s
    assert fault_refresh_s((fast_clog,), (), 0.7, step) == pytest.approx(0.02)  # starts within 0.5 s
    assert fault_refresh_s((fast_clog,), (), 0.99, step) == pytest.approx(0.01)  # ends on its start
    assert fault_refresh_s((fast_clog,), (), 5.0, step) == 0.5  # at its floor since 5 s
    assert fault_refresh_s((), (GasTemperature(-35.0, 60.0, ramp_s=10.0),), 1.0, step) == pytest.approx(
        1e-3 * 238.15 / 9.5)  # 95 K in 10 s, relative to the colder end
    assert fault_refresh_s((), (GasTemperature(20.0, -10.0, ramp_start_s=3.0),), 2.8, step) == pytest.approx(0.2)
    assert fault_refresh_s((StrutFault("rl", "leak", 0.0, 1.0),), (), 0.0, step) == step  # never below a step
    # in a stream: the design in effect moves by at most FAULT_REFRESH_CHANGE between refreshes,
    # and the stream is the same however the calls divide the drive
    cfg = dataclasses.replace(TwinConfig.default(), run=RunConfig(step_s=step, duration_s=3.0, warmup_s=0.0))
    stream = TruckStream(cfg, (fast_clog,), noise=QUIET)
    diameters, rows = [], []
    for k in range(1, 150):  # at every refresh once the clog started (every 20 samples)
        rows.append(stream.advance_to(k * 20)[1])
        diameters.append(stream.design_now().struts[1].orifice_diameter_m)
    change = np.abs(np.diff(diameters)) / stream.nominal.struts[1].orifice_diameter_m
    assert change.max() <= FAULT_REFRESH_CHANGE * (1 + 1e-9) and np.count_nonzero(change) >= 90
    assert diameters[48] == stream.nominal.struts[1].orifice_diameter_m != diameters[50]  # from 1.0 s on
    other = TruckStream(cfg, (fast_clog,), noise=QUIET)
    np.testing.assert_array_equal(np.concatenate([other.advance_to(k)[1] for k in (7, 1001, 1002, 2980)]),
                                  np.concatenate(rows))
