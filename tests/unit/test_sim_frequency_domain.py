"""The nonlinear model in its linear limit against linear random-vibration theory.

With the linear switches (spring K0 at the static point, viscous damper) the 7-DOF model
is linear time-invariant, so the variance of every output on the OU road is
integral |H(w)|^2 S(w) dw / 2 pi, with H assembled here from M, C, K written out
independently, the exact two-sided OU spectrum S, independent left/right tracks and the
exact front-to-rear delay.  Tolerance 5 %: a 600 s run leaves ~1-2 % statistical
scatter between road seeds on these outputs (measured over seeds 1-3).
"""

import math

import numpy as np
import pytest

from hp_sim.config import RoadConfig, RunConfig, StrutGeometry, SuspensionDesign, VehicleParams
from hp_sim.metrics import evaluate_designs
from hp_sim.model import static_stiffness_n_m
from hp_sim.road import iso8608_road

C_LIN = 5.0e4


def _theory(vehicle, geom, road):
    a, b, d = vehicle.cg_to_front_axle_m, vehicle.cg_to_rear_axle_m, vehicle.half_track_m
    k0 = static_stiffness_n_m(SuspensionDesign(), vehicle, geom)[0]
    m = np.diag([vehicle.sprung_mass_kg, vehicle.pitch_inertia_kg_m2, vehicle.roll_inertia_kg_m2]
                + [vehicle.unsprung_mass_front_kg] * 2 + [vehicle.unsprung_mass_rear_kg] * 2)
    bmat = np.zeros((4, 7))
    for i, (ls, lt) in enumerate([(-a, d), (-a, -d), (b, d), (b, -d)]):
        bmat[i, :3] = [-1.0, -ls, -lt]
        bmat[i, 3 + i] = 1.0
    kt = np.array([vehicle.tyre_stiffness_front_n_m] * 2 + [vehicle.tyre_stiffness_rear_n_m] * 2)
    k = bmat.T @ np.diag(k0) @ bmat
    k[3:, 3:] += np.diag(kt)
    c = C_LIN * bmat.T @ bmat
    g = np.zeros((7, 4))
    g[3:, :] = np.diag(kt)
    w = np.concatenate([np.linspace(1e-4, 200.0, 20001)[:-1], np.geomspace(200.0, 1e6, 20000)])
    h = np.linalg.solve(-w[:, None, None] ** 2 * m + 1j * w[:, None, None] * c + k, np.broadcast_to(g, (w.size, 7, 4)))
    delay = np.exp(-1j * w * vehicle.wheelbase_m / road.speed_m_s)
    alpha = 2 * math.pi * road.lowest_frequency_1_m * road.speed_m_s
    spectrum = road.std_m**2 * 2 * alpha / (alpha**2 + w**2)

    def rms(hout):  # hout (nw, 4): response per unit input at FL, FR, RL, RR
        left = hout[:, 0] + hout[:, 2] * delay
        right = hout[:, 1] + hout[:, 3] * delay
        return math.sqrt(2 * np.trapezoid((np.abs(left) ** 2 + np.abs(right) ** 2) * spectrum, w) / (2 * math.pi))

    out = {"accel": rms(-(w**2)[:, None] * h[:, 0, :])}
    out["deflection"] = [rms(np.einsum("j,wjk->wk", bmat[i], h)) for i in range(4)]
    out["load"] = [rms(kt[i] * (np.eye(4)[i][None, :] - h[:, 3 + i, :])) for i in range(4)]
    return out


@pytest.mark.parametrize("preset", ["paper", "realistic"])
def test_linear_limit_rms_matches_frequency_domain_integral(preset):
    vehicle = VehicleParams.preset(preset)
    geom = StrutGeometry(spring_law="linear", damping_law="linear", linear_damping_n_s_m=C_LIN)
    run = RunConfig(duration_s=600.0, warmup_s=5.0)
    road = RoadConfig(road_seed=11)
    m = evaluate_designs(SuspensionDesign(), iso8608_road(road, vehicle, run).elevation_m, vehicle, geom, run)
    assert np.all(m.stop_contact_time_s == 0)  # linear regime: the stops never act
    ref = _theory(vehicle, geom, road)
    assert m.accel_cg_rms_m_s2[0] == pytest.approx(ref["accel"], rel=0.05)
    np.testing.assert_allclose(m.deflection_rms_m[0], ref["deflection"], rtol=0.05)
    np.testing.assert_allclose(m.wheel_load_rms_n[0], ref["load"], rtol=0.05)
