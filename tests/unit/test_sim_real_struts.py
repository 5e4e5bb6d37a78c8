"""What the paper's strut leaves out, in hp_sim: seal friction in the strut law (an exact zero at
its default), the gas temperature's effect on the charge, and the statics of four struts under a
rigid body (a soft strut sheds load onto the other diagonal; the calibration is exact)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hp_sim.config import CORNER_KEYS, ConfigError, CornerDesign, StrutDesign, TwinConfig, VehicleParams
from hp_sim.faults import GasTemperature, StrutFault, design_at, gas_temperatures_k, static_stroke_m
from hp_sim.model import pack_parameters, seal_friction_of, strut_forces
from hp_sim.statics import diagonal_skew, levers, static_equilibrium

CFG = TwinConfig.default()


def _pv(design: CornerDesign) -> np.ndarray:
    return np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in design.struts])


def _with_friction(newtons: float) -> CornerDesign:
    return CornerDesign(*(dataclasses.replace(s, seal_friction_n=newtons) for s in CFG.design.struts))


def test_seal_friction_opposes_the_rate_with_a_smooth_sign_and_is_exactly_zero_at_its_default() -> None:
    y = np.linspace(-0.02, 0.02, 41)[:, None] * np.ones((1, 61))
    v = np.linspace(-1.0, 1.0, 61)[None, :] * np.ones((41, 1))
    v[0, 0], v[0, 1] = 1e300, -1e300  # the sign stays finite for any rate
    free = strut_forces(y, v, CFG.design, CFG.vehicle, CFG.strut)
    zero = strut_forces(y, v, _with_friction(0.0), CFG.vehicle, CFG.strut)
    for name in free:  # bit for bit
        assert np.array_equal(free[name], zero[name], equal_nan=True), name
    rough = strut_forces(y, v, _with_friction(3000.0), CFG.vehicle, CFG.strut)
    assert np.array_equal(rough["force_n"][0, :2], free["force_n"][0, :2]), "the damper's infinity, not a NaN"
    y, v = y[1:], v[1:]
    rough, free = ({k: a[1:] for k, a in d.items()} for d in (rough, free))
    vs = CFG.strut.seal_friction_velocity_m_s
    q = np.clip(v / vs, -1e6, 1e6)
    np.testing.assert_allclose(rough["force_n"] - free["force_n"], 3000.0 * q / np.sqrt(1 + q * q), rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(rough["damping_n_s_m"] - free["damping_n_s_m"], 3000.0 / (vs * (1 + q * q) ** 1.5),
                               rtol=1e-9, atol=1e-9)
    assert (rough["gas_force_n"] == free["gas_force_n"]).all(), "friction is not in the gas: the pressure does not see it"
    assert abs(rough["force_n"][19, -1] - free["force_n"][19, -1] - 3000.0) < 1.0, "at 1 m/s it is all of F_s"


def test_seal_friction_comes_from_the_designs_or_is_given_and_is_checked() -> None:
    design = CornerDesign(CFG.design.fl, CFG.design.fr, dataclasses.replace(CFG.design.rl, seal_friction_n=2500.0),
                          CFG.design.rr)
    np.testing.assert_array_equal(seal_friction_of([design, CFG.design]), [[0, 0, 2500.0, 0], [0, 0, 0, 0]])
    np.testing.assert_array_equal(seal_friction_of(np.array([CFG.design.to_vector()])), np.zeros((1, 4)))
    a = pack_parameters(design, CFG.vehicle, CFG.strut)
    b = pack_parameters(np.array([CFG.design.to_vector()]), CFG.vehicle, CFG.strut, seal_friction_n=[0, 0, 2500.0, 0])
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ConfigError, match=r"seal_friction_n\[1\] = -1.0"):
        pack_parameters(CFG.design, CFG.vehicle, CFG.strut, seal_friction_n=[0, -1.0, 0, 0])
    with pytest.raises(ConfigError, match="seal_friction_n = 200000.0 is invalid; allowed: a finite number in"):
        StrutDesign(seal_friction_n=2.0e5)


def test_the_gas_temperature_scales_the_charge_at_constant_volume() -> None:
    ramp = GasTemperature(20.0, 60.0, ramp_start_s=60.0, ramp_s=600.0)
    assert [ramp.celsius(t) for t in (0.0, 60.0, 360.0, 660.0, 1e6)] == [20.0, 20.0, 40.0, 60.0, 60.0]
    assert GasTemperature(-35.0).celsius(123.0) == -35.0
    kelvin = gas_temperatures_k([GasTemperature(60.0, corners=("rl",))], 0.0)
    np.testing.assert_array_equal(kelvin, [293.15, 293.15, 333.15, 293.15])
    leak = StrutFault("rl", "leak", 0.0, 1.0, 0.78)  # 22 % lost (at 20 C)
    hot = design_at(CFG.design, [leak], 1.0, [GasTemperature(60.0)])
    ratio = _pv(hot) / _pv(CFG.design)
    np.testing.assert_allclose(ratio, [333.15 / 293.15] * 2 + [0.78 * 333.15 / 293.15, 333.15 / 293.15], rtol=1e-12)
    print(f"\n22 % low at 60 C holds {ratio[2]:.3f} of the nominal charge (looks {100 * (1 - ratio[2]):.1f} % low); "
          f"healthy at -35 C {238.15 / 293.15:.3f}")
    assert 0.10 < 1 - ratio[2] < 0.12, "the issue's 'about 11 % low'"
    assert design_at(CFG.design, [], 5.0, [GasTemperature(20.0)]) == CFG.design, "20 C is the charge itself"
    for bad in ({"start_c": -61.0}, {"end_c": 151.0}, {"ramp_s": -1.0}, {"corners": ("front",)}):
        with pytest.raises(ConfigError, match="gas_temperature."):
            GasTemperature(**bad)


def test_the_calibration_is_its_own_equilibrium_exactly_and_every_equilibrium_balances() -> None:
    nominal = _pv(CFG.design)
    cal = static_equilibrium(nominal, CFG.vehicle, CFG.strut, nominal)
    np.testing.assert_array_equal(cal.loads_n, CFG.vehicle.static_strut_load_n())
    assert (cal.stroke_m == 0.0).all() and cal.diagonal_skew == 0.0
    ls, lt = levers(CFG.vehicle)
    weight = CFG.vehicle.sprung_mass_kg * CFG.vehicle.gravity_m_s2
    for pv in (nominal * [1, 1, 0.7, 1], nominal * [0.6, 1.1, 0.9, 1.0], nominal * 0.8):
        st = static_equilibrium(pv, CFG.vehicle, CFG.strut, nominal)
        assert st.loads_n.sum() == pytest.approx(weight, rel=1e-9)
        assert abs((ls * st.loads_n).sum()) < 1e-6 * weight and abs((lt * st.loads_n).sum()) < 1e-6 * weight
        # each strut at rest: the gas law at its volume
        v0 = nominal * CFG.strut.piston_area_m2 / np.asarray(CFG.vehicle.static_strut_load_n())
        np.testing.assert_allclose(st.loads_n, CFG.strut.piston_area_m2 * pv / (v0 - CFG.strut.piston_area_m2 * st.stroke_m),
                                   rtol=1e-9)


def test_a_soft_strut_sheds_load_onto_the_other_diagonal_and_rigid_tyres_give_the_determinate_sag() -> None:
    nominal = _pv(CFG.design)
    leaky = design_at(CFG.design, [StrutFault("rl", "leak", 0.0, 1.0, 0.7)], 1.0)
    st = static_equilibrium(_pv(leaky), CFG.vehicle, CFG.strut, nominal)
    shed = st.loads_n / np.asarray(CFG.vehicle.static_strut_load_n()) - 1.0
    print(f"\nRL 30 % low: loads {np.round(100 * shed, 2)} %, strokes {np.round(1e3 * st.stroke_m, 1)} mm, "
          f"diagonal skew {100 * st.diagonal_skew:+.2f} %")
    assert shed[2] < -0.04 and shed[1] < -0.04 and shed[0] > 0.04 and shed[3] > 0.04, "RL and FR carry less"
    assert st.diagonal_skew == pytest.approx(diagonal_skew(st.loads_n)) and st.diagonal_skew > 0.04
    sag_rl = st.stroke_m[2]
    determinate = (static_stroke_m(leaky, CFG.vehicle, CFG.strut) - static_stroke_m(CFG.design, CFG.vehicle, CFG.strut))[2]
    assert 0.7 * determinate < sag_rl < determinate, "sharing the load, the strut sinks less than carrying all of it"
    # both rear struts alike soft: no warp, the loads stay the split, and on (nearly) rigid tyres each
    # sinks by the charge it lost over its load
    both_rear = design_at(CFG.design, [StrutFault("rl", "leak", 0.0, 1.0, 0.7), StrutFault("rr", "leak", 0.0, 1.0, 0.7)], 1.0)
    stiff = dataclasses.replace(CFG.vehicle, tyre_stiffness_front_n_m=1e9, tyre_stiffness_rear_n_m=1e9)
    st2 = static_equilibrium(_pv(both_rear), stiff, CFG.strut, nominal, CFG.vehicle)
    expected = static_stroke_m(both_rear, CFG.vehicle, CFG.strut) - static_stroke_m(CFG.design, CFG.vehicle, CFG.strut)
    np.testing.assert_allclose(st2.stroke_m, expected, atol=2e-4)  # tyres of 1e9 N/m: 0.1 mm
    np.testing.assert_allclose(st2.loads_n, CFG.vehicle.static_strut_load_n(), rtol=1e-9)
    assert CORNER_KEYS[2] == "rl"


def test_a_payload_against_the_calibrated_load_and_bad_charges() -> None:
    loaded = dataclasses.replace(CFG.vehicle, sprung_mass_kg=60_000.0)
    st = static_equilibrium(_pv(CFG.design), loaded, CFG.strut, _pv(CFG.design), CFG.vehicle)
    np.testing.assert_allclose(st.loads_n, loaded.static_strut_load_n(), rtol=1e-9)
    assert (st.stroke_m > 0.01).all() and st.heave_m < 0.0
    with pytest.raises(ValueError, match="four finite values > 0 J"):
        static_equilibrium(np.array([1.0, 1.0, -1.0, 1.0]), CFG.vehicle, CFG.strut, _pv(CFG.design))
    assert isinstance(VehicleParams(), VehicleParams)
