"""Strut law and linearised 7-DOF model against closed forms assembled here, independently."""

import math

import numpy as np
import pytest

from hp_sim.config import RunConfig, StrutDesign, StrutGeometry, SuspensionDesign, VehicleParams
from hp_sim.integrator import simulate
from hp_sim.model import (
    N_STATE,
    STATE_NAMES,
    InfeasibleDesignError,
    pack_parameters,
    rhs,
    static_gas_pressure_pa,
    static_stiffness_n_m,
    strut_forces,
)

GEOM = StrutGeometry()
PAPER = VehicleParams.preset("paper")
BASE = SuspensionDesign()


def test_static_loads_and_pressures_match_the_model_page():
    s = PAPER.static_strut_load_n()
    assert s[0] / PAPER.gravity_m_s2 == pytest.approx(12_326, abs=1)
    assert s[2] / PAPER.gravity_m_s2 == pytest.approx(13_274, abs=1)
    pb = static_gas_pressure_pa(PAPER, GEOM)
    assert pb[0] == pytest.approx(12.7e6, rel=0.005)
    assert pb[2] == pytest.approx(13.7e6, rel=0.005)


@pytest.mark.parametrize("pa, va", [(2.5e6, 2.29e-3), (5e6, 4.5e-3), (7.5e6, 6.87e-3)])
def test_k0_closed_form_equals_finite_difference_of_force_law(pa, va):
    design = SuspensionDesign(StrutDesign(pa, va, 5e-3), StrutDesign(pa, va, 5e-3))
    k0 = static_stiffness_n_m(design, PAPER, GEOM)[0]
    for corner in range(4):
        h = 1e-7
        f = strut_forces(np.array([-h, h]), 0.0, design, PAPER, GEOM, corner)["force_n"]
        fd = (f[1] - f[0]) / (2 * h)
        assert fd == pytest.approx(k0[corner], rel=1e-6)
        mg = PAPER.static_strut_load_n()[corner]
        assert k0[corner] == pytest.approx(1.4 * mg**2 / (pa * va), rel=1e-12)
    # the kernel's own stiffness output is the analytic dF/dy of eq. 8
    y = np.linspace(-0.05, 0.02, 8)
    out = strut_forces(y, 0.0, design, PAPER, GEOM, 0)
    mg = PAPER.static_strut_load_n()[0]
    analytic = mg**2 * 1.4 * (pa * va) ** 1.4 / (pa * va - mg * y) ** 2.4
    np.testing.assert_allclose(out["stiffness_n_m"], analytic, rtol=1e-12)


def test_rebound_damping_exceeds_compression_at_same_speed():
    v = np.array([0.05, 0.2, 0.5, 1.0])
    for dd in (2.5e-3, 5e-3, 7.5e-3):
        design = SuspensionDesign(StrutDesign(5e6, 4.5e-3, dd), StrutDesign(5e6, 4.5e-3, dd))
        comp = strut_forces(0.0, v, design, PAPER, GEOM)["force_n"]
        reb = strut_forces(0.0, -v, design, PAPER, GEOM)["force_n"]
        assert np.all(comp > 0) and np.all(reb < 0)
        assert np.all(-reb > comp)
        # eq. 14 closed form
        a3, ad = GEOM.annulus_area_m2, math.pi / 4 * dd**2
        cd, cfa = GEOM.discharge_coefficient, GEOM.check_valve_coefficient * GEOM.check_valve_area_m2
        np.testing.assert_allclose(comp, 860 * a3**3 * v**2 / (2 * (cd * ad + cfa) ** 2), rtol=1e-12)
        np.testing.assert_allclose(-reb, 860 * a3**3 * v**2 / (2 * (cd * ad) ** 2), rtol=1e-12)


def test_gas_spring_depends_on_pa_va_only_through_product():
    y = np.linspace(-0.09, 0.03, 50)
    a = SuspensionDesign(StrutDesign(3e6, 6e-3, 5e-3), StrutDesign(3e6, 6e-3, 5e-3))
    b = SuspensionDesign(StrutDesign(6e6, 3e-3, 5e-3), StrutDesign(6e6, 3e-3, 5e-3))
    c = SuspensionDesign(StrutDesign(6e6, 3.3e-3, 5e-3), StrutDesign(6e6, 3.3e-3, 5e-3))
    fa = strut_forces(y, 0.0, a, PAPER, GEOM)["force_n"]
    fb = strut_forces(y, 0.0, b, PAPER, GEOM)["force_n"]
    fc = strut_forces(y, 0.0, c, PAPER, GEOM)["force_n"]
    np.testing.assert_allclose(fa, fb, rtol=1e-13, atol=1e-9)
    assert np.max(np.abs(fa - fc)) > 100.0  # a different product is a different spring


def test_stops_engage_before_gas_collapse_and_force_stays_finite():
    # 2.5 MPa x 2.29 L: gas volume collapses at 47 mm of compression
    design = SuspensionDesign(StrutDesign(2.5e6, 2.29e-3, 5e-3), StrutDesign(2.5e6, 2.29e-3, 5e-3))
    mg = PAPER.static_strut_load_n()[0]
    y_collapse = 2.5e6 * 2.29e-3 / mg
    assert y_collapse == pytest.approx(0.047, abs=0.001)
    y = np.linspace(-0.2, 0.2, 4001)
    out = strut_forces(y, 0.0, design, PAPER, GEOM)
    assert np.isfinite(out["force_n"]).all()
    assert np.all(np.diff(out["force_n"]) > 0)  # monotone spring through both stops
    yb = GEOM.gas_stop_fraction * y_collapse
    np.testing.assert_array_equal(out["contact"] > 0, (y > yb) | (y < -GEOM.limit_travel_m))


def test_topped_out_design_is_rejected_not_simulated():
    small_piston = StrutGeometry(piston_area_m2=0.02)  # p_b = 6.0 MPa front
    design = SuspensionDesign(StrutDesign(7e6, 4.5e-3, 5e-3), StrutDesign(5e6, 4.5e-3, 5e-3))
    with pytest.raises(InfeasibleDesignError, match=r"designs\[0\]\.front\.charge_pressure_pa"):
        pack_parameters(design, PAPER, small_piston)
    with pytest.raises(InfeasibleDesignError):
        simulate(design, np.zeros((11, 4)), PAPER, small_piston, RunConfig(duration_s=0.01, warmup_s=0.0))


def _jacobian(p):
    u0 = np.zeros(N_STATE)
    z = np.zeros(4)
    jac = np.empty((N_STATE, N_STATE))
    for j in range(N_STATE):
        h = 1e-7
        up, um = u0.copy(), u0.copy()
        up[j] += h
        um[j] -= h
        jac[:, j] = (rhs(up, z, p) - rhs(um, z, p)) / (2 * h)
    return jac


def _assembled_mass_stiffness(vehicle, k0):
    """M, K of the 7-DOF model written out from eqs. 15-17 (small angles)."""
    a, b, d = vehicle.cg_to_front_axle_m, vehicle.cg_to_rear_axle_m, vehicle.half_track_m
    m = np.diag([vehicle.sprung_mass_kg, vehicle.pitch_inertia_kg_m2, vehicle.roll_inertia_kg_m2]
                + [vehicle.unsprung_mass_front_kg] * 2 + [vehicle.unsprung_mass_rear_kg] * 2)
    lever = [(-a, d), (-a, -d), (b, d), (b, -d)]
    k = np.zeros((7, 7))
    kt = [vehicle.tyre_stiffness_front_n_m] * 2 + [vehicle.tyre_stiffness_rear_n_m] * 2
    for i, (ls, lt) in enumerate(lever):
        bvec = np.zeros(7)
        bvec[[0, 1, 2]] = [-1.0, -ls, -lt]
        bvec[3 + i] = 1.0  # y_i = x_ui - (x_s + ls th + lt ph)
        k += k0[i] * np.outer(bvec, bvec)
        k[3 + i, 3 + i] += kt[i]
    return m, k


@pytest.mark.parametrize("preset", ["paper", "realistic"])
def test_linearised_eigenfrequencies_match_independent_assembly(preset):
    vehicle = VehicleParams.preset(preset)
    p = pack_parameters(BASE, vehicle, GEOM)[0]
    jac = _jacobian(p)
    # at rest the orifice damper has zero slope, so the model is undamped there
    assert np.abs(jac[7:, 7:]).max() < 1e-3
    lam = np.linalg.eigvals(jac)
    f_model = np.sort(np.abs(lam.imag))[::2] / (2 * math.pi)
    m, k = _assembled_mass_stiffness(vehicle, static_stiffness_n_m(BASE, vehicle, GEOM)[0])
    w2, modes = np.linalg.eig(np.linalg.solve(m, k))
    f_ref = np.sqrt(np.sort(w2.real)) / (2 * math.pi)
    np.testing.assert_allclose(f_model, f_ref, rtol=1e-5)
    heave_mode = np.argmax(np.abs(modes[0, :]) / np.linalg.norm(modes[:3, :], axis=0) * (np.abs(modes[0]) > 0))
    f_heave = math.sqrt(w2[heave_mode].real) / (2 * math.pi)
    assert f_heave == pytest.approx(1.13, abs=0.03)


def test_state_names_cover_the_state_vector():
    assert len(STATE_NAMES) == N_STATE == 14
    assert STATE_NAMES[:3] == ("heave_m", "pitch_rad", "roll_rad")
