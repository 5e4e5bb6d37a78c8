"""How four struts share a rigid body's weight at rest, and where each then stands.

A rigid body on four supports is statically indeterminate: the weight and the pitch and roll
moments are three equations for four strut loads, so one load pattern, the warp (FL and RR
against FR and RL), is set by how the struts and tyres give. A strut with less gas charge than
its neighbours (leaking, cold) stands lower at the same load; the body cannot twist to follow
it, so that strut and its diagonal partner carry less and the other diagonal more. The nominal
split of :meth:`hp_sim.config.VehicleParams.static_strut_load_n` holds only while the struts
are alike on each axle.

:func:`static_equilibrium` solves the statics of the truck (struts of given charges under the
vehicle's body, on level ground, small angles) against a **calibration**: the nominal struts
under the configured load at 20 C, whose ride height is where a stroke sensor reads zero. Per
strut, in the charge convention of the model (the static gas state p_b V_b = p_a V_a):

* the gas volume at compression y from the calibration ride height is V0 - A_2 y, with V0 the
  nominal strut's static gas volume (the sensor is fixed to the strut, so the volume at a
  reading is geometry);
* at rest its load is L = A_2 p_a V_a / (V0 - A_2 y);
* the wheel stands (L_cal - L) / k_t higher than at calibration (the tyre is a linear spring),
  the body point at h + l_s theta + l_t phi (the model's levers), and y is their difference;

with the weight and both moments in balance. Newton's method on (h, theta, phi), each strut's
load from its quadratic in closed form. The struts are taken between their stops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import StrutGeometry, VehicleParams

__all__ = ["StaticState", "static_equilibrium", "diagonal_skew", "levers"]


@dataclass(frozen=True)
class StaticState:
    """The truck at rest: each strut's load [N] and compression from the calibration ride
    height [m] (FL FR RL RR), the body's heave [m], pitch and roll [rad] from it."""

    loads_n: np.ndarray
    stroke_m: np.ndarray
    heave_m: float
    pitch_rad: float
    roll_rad: float

    @property
    def diagonal_skew(self) -> float:
        """(L_FL + L_RR - L_FR - L_RL) / total load (see :func:`diagonal_skew`)."""
        return diagonal_skew(self.loads_n)


def diagonal_skew(loads_n: np.ndarray) -> float:
    """The diagonal load skew (L_FL + L_RR - L_FR - L_RL) / (sum of the four): 0 for a body on
    struts alike per axle, negative when the FL-RR diagonal carries less (a soft FL or RR),
    positive when FR-RL does."""
    loads = np.asarray(loads_n, dtype=float)
    return float(((loads[0] - loads[1]) + (loads[3] - loads[2])) / loads.sum())  # exactly 0 for axles alike


def levers(vehicle: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(pitch, roll) levers of the four strut points: the model's -a, -a, b, b and d, -d, d, -d."""
    a, b, d = vehicle.cg_to_front_axle_m, vehicle.cg_to_rear_axle_m, vehicle.half_track_m
    return np.array([-a, -a, b, b]), np.array([d, -d, d, -d])


def static_equilibrium(charge_pv_j: np.ndarray, vehicle: VehicleParams, strut: StrutGeometry,
                       calibration_pv_j: np.ndarray, calibration_vehicle: VehicleParams | None = None) -> StaticState:
    """The truck at rest with struts of charges ``charge_pv_j`` (4,) (p_a V_a in effect: at the
    gas temperature) under ``vehicle``, against the calibration: struts of ``calibration_pv_j``
    under ``calibration_vehicle`` (default ``vehicle``) at their nominal split (see the
    module docstring). Exactly the calibration (nominal loads, zero strokes) when the charges
    and the vehicle are the calibration's; ValueError when no equilibrium is found."""
    cal_vehicle = calibration_vehicle or vehicle
    pv = np.asarray(charge_pv_j, dtype=float)
    pv_cal = np.asarray(calibration_pv_j, dtype=float)
    if pv.shape != (4,) or pv_cal.shape != (4,) or not (np.isfinite(pv).all() and (pv > 0).all()
                                                         and np.isfinite(pv_cal).all() and (pv_cal > 0).all()):
        raise ValueError(f"charges {pv} and calibration charges {pv_cal}: four finite values > 0 J each")
    area = strut.piston_area_m2
    cal_loads = np.asarray(cal_vehicle.static_strut_load_n(), dtype=float)
    if np.array_equal(pv, pv_cal) and vehicle == cal_vehicle:
        return StaticState(cal_loads.copy(), np.zeros(4), 0.0, 0.0, 0.0)
    v0 = pv_cal * area / cal_loads  # gas volume at the calibration ride height
    kt = np.array([vehicle.tyre_stiffness_front_n_m] * 2 + [vehicle.tyre_stiffness_rear_n_m] * 2)
    ls, lt = levers(vehicle)
    weight = vehicle.sprung_mass_kg * vehicle.gravity_m_s2
    c = area / kt

    def loads(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = x[0] + ls * x[1] + lt * x[2]  # body point heights
        b = v0 - c * cal_loads + area * s
        load = 2.0 * area * pv / (b + np.sqrt(b * b + 4.0 * c * area * pv))  # root of c L^2 + b L - A_2 pv = 0
        dload = -area * load / (b + 2.0 * c * load)  # d L / d s
        return load, s, dload

    g = np.stack([np.ones(4), ls, lt])  # heave, pitch, roll of each strut point
    x = np.zeros(3)
    for _ in range(50):
        load, s, dload = loads(x)
        r = g @ load - np.array([weight, 0.0, 0.0])
        jac = (g * dload) @ g.T
        step = np.linalg.solve(jac, -r)
        x = x + step
        if np.max(np.abs(r)) < 1e-9 * weight and np.max(np.abs(step[0])) < 1e-12:
            break
    else:
        raise ValueError(f"no static equilibrium found for charges {pv} J (residual {r})")
    load, s, _ = loads(x)
    stroke = (cal_loads - load) / kt - s
    if not (np.isfinite(load).all() and (v0 - area * stroke > 0).all()):
        raise ValueError(f"no static equilibrium for charges {pv} J: a strut's gas would vanish")
    return StaticState(load, stroke, float(x[0]), float(x[1]), float(x[2]))
