"""Strut faults (hp_sim.faults): a leak and a clog develop linearly to their floor on one
corner only; a leaking strut sags by the lost charge over its static load."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hp_sim.config import ConfigError, CornerDesign, StrutGeometry, VehicleParams
from hp_sim.faults import StrutFault, design_at, static_stroke_m


def test_a_leak_lowers_one_corners_charge_linearly_down_to_its_floor() -> None:
    nominal = CornerDesign()
    leak = StrutFault("fr", "leak", start_s=30.0, rate_per_s=0.35 / 60.0, floor=0.5)
    assert design_at(nominal, [leak], 29.9) == nominal
    at_60 = design_at(nominal, [leak], 60.0)
    assert at_60.fr.charge_pressure_pa == pytest.approx(nominal.fr.charge_pressure_pa * (1 - 0.175), rel=1e-12)
    assert at_60.fr.gas_volume_m3 == nominal.fr.gas_volume_m3  # gas lost at the accumulator's volume
    assert (at_60.fl, at_60.rl, at_60.rr) == (nominal.fl, nominal.rl, nominal.rr)
    assert leak.factor(1e6) == 0.5 and design_at(nominal, [leak], 1e6).fr.charge_pressure_pa == 0.5 * 5.0e6


def test_a_clog_narrows_the_orifice_and_faults_combine() -> None:
    nominal = CornerDesign()
    faults = [StrutFault("rl", "clog", 0.0, 0.01), StrutFault("fl", "leak", 10.0, 0.02)]
    d = design_at(nominal, faults, 20.0)
    assert d.rl.orifice_diameter_m == pytest.approx(0.8 * nominal.rl.orifice_diameter_m, rel=1e-12)
    assert d.fl.charge_pressure_pa == pytest.approx(0.8 * nominal.fl.charge_pressure_pa, rel=1e-12)
    assert d.fr == nominal.fr and d.rr == nominal.rr


def test_a_leaking_strut_sags_by_the_lost_charge_over_its_static_load() -> None:
    vehicle, strut = VehicleParams(), StrutGeometry()
    nominal = CornerDesign()
    leaked = design_at(nominal, [StrutFault("rr", "leak", 0.0, 0.35)], 1.0)
    sag = static_stroke_m(leaked, vehicle, strut) - static_stroke_m(nominal, vehicle, strut)
    lost = 0.35 * nominal.rr.charge_pressure_pa * nominal.rr.gas_volume_m3
    load = np.asarray(vehicle.static_strut_load_n())
    np.testing.assert_allclose(sag, [0.0, 0.0, 0.0, lost / load[3]], rtol=1e-12, atol=0.0)
    print(f"35 % charge lost on RR: the strut sags {1000 * sag[3]:.1f} mm")
    assert 0.0 < sag[3] < strut.limit_travel_m


@pytest.mark.parametrize("kwargs, field", [
    ({"corner": "front"}, "fault.corner"),
    ({"corner": "fl", "kind": "burst"}, "fault.kind"),
    ({"corner": "fl", "rate_per_s": -0.1}, "fault.rate_per_s"),
    ({"corner": "fl", "start_s": math.nan}, "fault.start_s"),
    ({"corner": "fl", "floor": 0.0}, "fault.floor"),
])
def test_a_bad_fault_is_refused_naming_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        StrutFault(**kwargs)
    assert err.value.field == field
