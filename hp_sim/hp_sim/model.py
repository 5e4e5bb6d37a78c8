"""The hydro-pneumatic strut law and the 7-DOF truck, as compiled scalar kernels.

State vector (14, SI, from static equilibrium, positive up), see :data:`STATE_NAMES`:
heave x_s, pitch theta (paper convention: positive = nose down), roll phi, the four
unsprung heights x_u (FL, FR, RL, RR), then their seven rates.

Everything here works on one design at a time and is compiled with numba; the batch
integrator in :mod:`hp_sim.integrator` runs these kernels over many designs in parallel.
:func:`pack_parameters` turns typed configs into the flat parameter rows the kernels read.
The strut law is also exposed vectorised over numpy arrays (:func:`strut_forces`).

Designs come in either form: the axle form (:class:`hp_sim.config.SuspensionDesign`, the
paper's six variables) or per corner (:class:`hp_sim.config.CornerDesign`, twelve);
:func:`design_matrix` maps both onto the per-corner matrix that everything physical reads,
with the axle form's front set on FL and FR and its rear set on RL and RR.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
from numba import njit

from .config import (
    AXLES,
    CORNER_AXLE,
    CORNER_KEYS,
    STRUT_FIELDS,
    ConfigError,
    CornerDesign,
    StrutDesign,
    StrutGeometry,
    SuspensionDesign,
    VehicleParams,
    check_range,
    design_bounds,
    field_quantity,
)
from .lanemath import KERNEL, pow_, sin_cos

STATE_NAMES = (
    "heave_m",
    "pitch_rad",
    "roll_rad",
    "wheel_fl_m",
    "wheel_fr_m",
    "wheel_rl_m",
    "wheel_rr_m",
    "heave_rate_m_s",
    "pitch_rate_rad_s",
    "roll_rate_rad_s",
    "wheel_fl_rate_m_s",
    "wheel_fr_rate_m_s",
    "wheel_rl_rate_m_s",
    "wheel_rr_rate_m_s",
)
N_STATE = 14

# ---- parameter row layout (one row per design) --------------------------------------
P_MS, P_IP, P_IR, P_R, P_KSTOP, P_FD, P_LINK, P_LINC, P_CLIN, P_A2, P_VF = range(11)
# per corner: static load, charge, bump-stop travel, compression and rebound damper
# coefficients, unsprung mass, tyre stiffness, pitch and roll levers, seal friction
_CORNER_FIELDS = ("SL", "PV", "YB", "KC", "KE", "MU", "KT", "LS", "LT", "SF")
_BASE = 11
# corner field j of corner i lives at _BASE + 4*j + i
C_SL, C_PV, C_YB, C_KC, C_KE, C_MU, C_KT, C_LS, C_LT, C_SF = (_BASE + 4 * j for j in range(len(_CORNER_FIELDS)))
N_PARAM = _BASE + 4 * len(_CORNER_FIELDS)

#: A design object of either form (what :func:`check_design` gives back as it came).
D = TypeVar("D", bound=SuspensionDesign | CornerDesign)


class InfeasibleDesignError(ConfigError):
    """A strut is topped out at static load (precharge p_a not below static pressure p_b)."""


def static_gas_pressure_pa(vehicle: VehicleParams, strut: StrutGeometry) -> np.ndarray:
    """p_b = m_i g / A_2 for FL, FR, RL, RR (Pa), paper eq. 2."""
    return np.asarray(vehicle.static_strut_load_n()) / strut.piston_area_m2


#: Per-corner columns of the axle-form vector (SuspensionDesign.VECTOR_NAMES): front -> FL, FR; rear -> RL, RR.
_AXLE_TO_CORNER = np.array([SuspensionDesign.VECTOR_NAMES.index(f"{axle}.{name}")
                            for axle in CORNER_AXLE for name in STRUT_FIELDS])
_N_AXLE, _N_CORNER = len(SuspensionDesign.VECTOR_NAMES), len(CornerDesign.VECTOR_NAMES)


def _design_rows(designs) -> tuple[np.ndarray, np.ndarray]:
    """(N, 12) per-corner matrix of ``designs`` and, per row, whether it was given in the
    axle form (so that an error can name what the caller wrote: ``front.`` or ``fl.``)."""
    if isinstance(designs, (SuspensionDesign, CornerDesign)):
        designs = [designs]
    if isinstance(designs, (list, tuple)) and designs and all(isinstance(d, (SuspensionDesign, CornerDesign)) for d in designs):
        axle = np.array([isinstance(d, SuspensionDesign) for d in designs])
        rows = [d.corners().to_vector() if isinstance(d, SuspensionDesign) else d.to_vector() for d in designs]
        return np.array(rows, dtype=float), axle
    x = np.array(designs, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] not in (_N_AXLE, _N_CORNER):
        raise ConfigError("designs", f"array of shape {x.shape}",
                          "shape (N, 6) in the axle form " + ", ".join(SuspensionDesign.VECTOR_NAMES) +
                          "; or (N, 12) per corner " + ", ".join(CornerDesign.VECTOR_NAMES))
    if x.shape[1] == _N_AXLE:
        return x[:, _AXLE_TO_CORNER], np.ones(x.shape[0], dtype=bool)
    return x, np.zeros(x.shape[0], dtype=bool)


def _variable_name(axle_form: bool, corner: int, name: str) -> str:
    """The name of a corner's variable in the form its design was given in."""
    return f"{CORNER_AXLE[corner] if axle_form else CORNER_KEYS[corner]}.{name}"


def design_matrix(designs) -> np.ndarray:
    """The per-corner (N, 12) matrix (:data:`hp_sim.config.CornerDesign.VECTOR_NAMES`) of
    ``designs``: a SuspensionDesign or CornerDesign, a sequence of them (forms may mix), an
    (N, 6) / (6,) array in the axle form (mapped as :meth:`SuspensionDesign.corners`) or an
    (N, 12) / (12,) array per corner."""
    return _design_rows(designs)[0]


def corner_designs(designs) -> np.ndarray:
    """(N, 4, 3) strut variables (p_a, V_a, D_d) of each corner FL FR RL RR, from designs
    in either form (see :func:`design_matrix`; an axle form puts its front set on FL and FR,
    its rear set on RL and RR)."""
    x = design_matrix(designs)
    return x.reshape(x.shape[0], 4, len(STRUT_FIELDS))


def topped_out(designs, vehicle: VehicleParams, strut: StrutGeometry) -> np.ndarray:
    """(N, 4) bool: strut precharge not below its static pressure (infeasible, see the model page)."""
    pa = corner_designs(designs)[:, :, 0]
    return pa >= static_gas_pressure_pa(vehicle, strut)[None, :]


def validate_designs(designs) -> np.ndarray:
    """The per-corner (N, 12) matrix of ``designs`` (see :func:`design_matrix`) if every
    variable lies inside the physical ranges of :class:`hp_sim.config.StrutDesign`, else
    ConfigError naming row, variable (``designs[3].rl.gas_volume_m3``; ``front.`` ... for a
    design given in the axle form), value and range."""
    x, axle = _design_rows(designs)
    for j in range(x.shape[1]):
        corner, name = j // len(STRUT_FIELDS), STRUT_FIELDS[j % len(STRUT_FIELDS)]
        q = field_quantity(StrutDesign, name)
        col = x[:, j]
        bad = ~np.isfinite(col) | (col < q.lo) | (col > q.hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            q.check(f"designs[{i}].{_variable_name(bool(axle[i]), corner, name)}", float(col[i]))
    return x


def _topped_out_error(name: str, pa: float, pb: float) -> InfeasibleDesignError:
    return InfeasibleDesignError(name, pa, f"below the static gas pressure p_b = {pb:.4g} Pa (else the strut is topped out)")


def check_design(design: D, vehicle: VehicleParams, strut: StrutGeometry, *, table2: bool,
                 prefix: str = "", topped_out_ok: bool = False) -> D:
    """``design`` (either form, returned as given) if a simulator with these bounds accepts
    it, else ConfigError naming the field (``prefix`` + ``front.gas_volume_m3`` for the axle
    form, ``rl.gas_volume_m3`` per corner), the value, the range and its unit.

    ``table2``: the paper's box (else the physical ranges); ``topped_out_ok``: accept a
    topped-out strut (a batch reports it as not simulated instead of refusing it)."""
    axle_form = isinstance(design, SuspensionDesign)
    if isinstance(design, SuspensionDesign):
        parts = list(zip(AXLES, (design.front, design.rear)))
    elif isinstance(design, CornerDesign):
        parts = list(zip(CORNER_KEYS, design.struts))
    else:
        raise ConfigError(prefix.rstrip(".") or "design", design, "a SuspensionDesign or a CornerDesign")
    for part, strut_set in parts:
        for name, (lo, hi) in design_bounds(table2).items():
            check_range(f"{prefix}{part}.{name}", getattr(strut_set, name), lo, hi, unit=field_quantity(StrutDesign, name).unit)
    if not topped_out_ok:
        top = topped_out(design, vehicle, strut)[0]
        if top.any():
            c = int(np.flatnonzero(top)[0])
            pb = static_gas_pressure_pa(vehicle, strut)[c]
            raise _topped_out_error(f"{prefix}{_variable_name(axle_form, c, 'charge_pressure_pa')}",
                                    float(corner_designs(design)[0, c, 0]), float(pb))
    return design


def seal_friction_of(designs) -> np.ndarray:
    """(N, 4) seal friction of each corner [N]: from design objects (their struts'
    ``seal_friction_n``); a design given as a vector of the design variables has
    frictionless seals (the paper's strut)."""
    if isinstance(designs, (SuspensionDesign, CornerDesign)):
        designs = [designs]
    if isinstance(designs, (list, tuple)) and designs and all(isinstance(d, (SuspensionDesign, CornerDesign)) for d in designs):
        corners = [d.corners() if isinstance(d, SuspensionDesign) else d for d in designs]
        return np.array([[s.seal_friction_n for s in c.struts] for c in corners], dtype=float)
    return np.zeros((design_matrix(designs).shape[0], 4))


def _corner_rows(name: str, values, n: int, lo: float, hi: float, unit: str) -> np.ndarray:
    """``values`` ((4,) or (n, 4)) as (n, 4), every entry finite in [lo, hi], else ConfigError."""
    a = np.asarray(values, dtype=float)
    if a.shape not in ((4,), (n, 4)):
        raise ConfigError(name, f"array of shape {a.shape}", f"shape (4,) or ({n}, 4): FL, FR, RL, RR")
    a = np.broadcast_to(a, (n, 4))
    bad = ~np.isfinite(a) | (a < lo) | (a > hi)
    if bad.any():
        i, c = map(int, np.argwhere(bad)[0])
        raise ConfigError(f"{name}[{c}]", float(a[i, c]), f"a finite number in [{lo:g}, {hi:g}] {unit}")
    return a


def pack_parameters(designs, vehicle: VehicleParams, strut: StrutGeometry, *, static_loads_n=None,
                    seal_friction_n=None) -> np.ndarray:
    """Flat kernel parameter rows (N, N_PARAM) for validated, feasible designs in either
    form (see :func:`design_matrix`); each corner's row entries come from its own strut.

    ``static_loads_n`` ((4,) or (N, 4), FL FR RL RR [N]): the loads the struts carry at rest,
    when they are not the vehicle's nominal split (:meth:`VehicleParams.static_strut_load_n`;
    four struts under a rigid body share its weight by their charges too:
    :func:`hp_sim.statics.static_equilibrium`). ``seal_friction_n`` (the same shapes): each
    strut's seal friction instead of the designs' own (:func:`seal_friction_of`).

    Raises :class:`InfeasibleDesignError` for a topped-out strut (never simulated).
    """
    x = validate_designs(designs)
    n = x.shape[0]
    v = vehicle
    loads = np.broadcast_to(np.asarray(v.static_strut_load_n()), (n, 4)) if static_loads_n is None else \
        _corner_rows("static_loads_n", static_loads_n, n, 1.0, 1.0e8, "N")
    pb_all = loads / strut.piston_area_m2
    top = corner_designs(x)[:, :, 0] >= pb_all
    if top.any():
        i, c = map(int, np.argwhere(top)[0])
        axle_form = bool(_design_rows(designs)[1][i])
        raise _topped_out_error(f"designs[{i}].{_variable_name(axle_form, c, 'charge_pressure_pa')}",
                                float(corner_designs(x)[i, c, 0]), float(pb_all[i, c]))
    friction = _corner_rows("seal_friction_n", seal_friction_of(designs) if seal_friction_n is None else seal_friction_n,
                            n, 0.0, field_quantity(StrutDesign, "seal_friction_n").hi, "N")
    p = np.zeros((n, N_PARAM))
    p[:, P_MS] = v.sprung_mass_kg
    p[:, P_IP] = v.pitch_inertia_kg_m2
    p[:, P_IR] = v.roll_inertia_kg_m2
    p[:, P_R] = strut.polytropic_index
    p[:, P_KSTOP] = strut.stop_stiffness_n_m
    p[:, P_FD] = strut.limit_travel_m
    p[:, P_LINK] = 1.0 if strut.spring_law == "linear" else 0.0
    p[:, P_LINC] = 1.0 if strut.damping_law == "linear" else 0.0
    p[:, P_CLIN] = strut.linear_damping_n_s_m
    p[:, P_A2] = strut.piston_area_m2
    p[:, P_VF] = strut.seal_friction_velocity_m_s
    a, b, d = v.cg_to_front_axle_m, v.cg_to_rear_axle_m, v.half_track_m
    a3 = strut.annulus_area_m2
    corners = corner_designs(x)
    for i in range(4):
        front = i < 2
        pa, va, dd = corners[:, i, 0], corners[:, i, 1], corners[:, i, 2]
        pv = pa * va
        area = strut.discharge_coefficient * math.pi / 4.0 * dd**2
        valve = strut.check_valve_coefficient * strut.check_valve_area_m2
        half = 0.5 * strut.oil_density_kg_m3 * a3**3
        sl = loads[:, i]
        p[:, C_SL + i] = sl
        p[:, C_PV + i] = pv
        if strut.spring_law == "gas":
            p[:, C_YB + i] = np.minimum(strut.limit_travel_m, strut.gas_stop_fraction * pv / sl)
        else:
            p[:, C_YB + i] = strut.limit_travel_m
        p[:, C_KC + i] = half / (area + valve) ** 2
        p[:, C_KE + i] = half / area**2
        p[:, C_MU + i] = v.unsprung_mass_front_kg if front else v.unsprung_mass_rear_kg
        p[:, C_KT + i] = v.tyre_stiffness_front_n_m if front else v.tyre_stiffness_rear_n_m
        p[:, C_LS + i] = -a if front else b
        p[:, C_LT + i] = d if i in (0, 2) else -d
        p[:, C_SF + i] = friction[:, i]
    return p


# ---- compiled kernels ---------------------------------------------------------------

#: Designs per block of the compiled kernels. A block's states, parameters and work arrays
#: are rows of one flat array b (row r of lane ln at b[r * LANES + ln]; the rows: :mod:`hp_sim.integrator`),
#: and a loop over the lanes has no per-design branch (the strut's regimes are selects). The
#: integrator's loops over rows at fixed offsets compile to SIMD code; :func:`evaluate` reads and
#: writes rows at offsets it is given, which LLVM cannot prove apart, so it stays scalar per lane
#: (hp_sim/MODEL.md, "How it runs"). 16 float64 lanes are four AVX2 vectors (faster than 8 or 4
#: in bench_sim.py).
LANES = 16

# Rows of one right-hand side evaluation (a "stage", :func:`evaluate`), from its first row:
# acc (7 generalised accelerations), per strut (4 rows each) deflection y, rate v, dynamic
# force f, its y- and v-derivatives kk and cc, gas force fg, stop contact; then sin and cos of
# pitch and roll.
S_ACC, S_Y, S_V, S_F, S_KK, S_CC, S_FG, S_CONTACT = 0, 7, 11, 15, 19, 23, 27, 31
S_SIN_PITCH, S_COS_PITCH, S_SIN_ROLL, S_COS_ROLL = 35, 36, 37, 38
STAGE_ROWS = 39


#: The seal friction's smooth sign is evaluated for stroke rates within this many velocity
#: scales (beyond, it is 1 to 1e-12); it keeps the sign finite for any rate, so a friction
#: of 0.0 adds exactly 0.0.
_FRICTION_RATE_LIMIT = 1.0e6


@njit(**KERNEL, inline="always")
def strut_law(y, v, sl, pv, yb, kc, ke, r, kstop, fd, lin_spring, lin_damp, clin, sf, vf):
    """One strut: deflection y (m, + compression), rate v (m/s).

    Returns (F, dF/dy, dF/dv, gas force, contact): F is the dynamic strut force
    (total minus the static load, N, + pushes body up); gas force is the absolute
    gas-spring force, clamped at the bump stop (N); contact is 1.0 on a stop.
    Every regime is a select, so that a loop over designs stays one SIMD loop.

    The rod seals' Coulomb friction sf opposes the rate with a smooth sign over the
    velocity scale vf: sf q / sqrt(1 + q^2), q = v / vf. The sign is finite for every rate,
    so with sf = 0.0 the term is a zero and F and dF/dv are the frictionless strut's bit
    for bit (the sum it is added to is never -0.0).
    """
    # gas spring, paper eq. 7; beyond the bump stop it is continued along its tangent
    ye = min(y, yb)
    yc = pv / sl
    fg_gas = sl * pow_(1.0 - ye / yc, -r)
    kk_gas = r * fg_gas / (yc - ye)
    k0 = r * sl * sl / pv
    linear = lin_spring != 0.0
    fg = sl + k0 * ye if linear else fg_gas
    kk = k0 if linear else kk_gas
    fk = sl + k0 * y if linear else fg_gas + kk_gas * (y - ye)
    bump = y > yb
    rebound = y < -fd
    fs = kstop * (y - yb) if bump else (kstop * (y + fd) if rebound else 0.0)
    on_stop = bump or rebound
    ks = kstop if on_stop else 0.0
    contact = 1.0 if on_stop else 0.0
    # orifice + check valve, paper eq. 14 (v >= 0 compression: valve open)
    coef = kc if v >= 0.0 else ke
    fc = clin * v if lin_damp != 0.0 else coef * v * abs(v)
    cc = clin if lin_damp != 0.0 else 2.0 * coef * abs(v)
    # seal friction
    q = min(max(v / vf, -_FRICTION_RATE_LIMIT), _FRICTION_RATE_LIMIT)
    root = math.sqrt(1.0 + q * q)
    ff = sf * (q / root)
    cf = sf / (vf * root * root * root)
    return fk - sl + fs + fc + ff, kk + ks, cc + cf, fg, contact


@njit(**KERNEL)
def evaluate(b, u, z, p, s):
    """Right-hand side pieces of a block's LANES designs from the rows of b at state u (14),
    road heights z (4) and parameters p (N_PARAM) into the stage rows s (:data:`STAGE_ROWS`)."""
    for ln in range(LANES):
        st, ct = sin_cos(b[(u + 1) * LANES + ln])
        sf, cf = sin_cos(b[(u + 2) * LANES + ln])
        b[(s + S_SIN_PITCH) * LANES + ln] = st
        b[(s + S_COS_PITCH) * LANES + ln] = ct
        b[(s + S_SIN_ROLL) * LANES + ln] = sf
        b[(s + S_COS_ROLL) * LANES + ln] = cf
        b[(s + S_ACC + 0) * LANES + ln] = 0.0
        b[(s + S_ACC + 1) * LANES + ln] = 0.0
        b[(s + S_ACC + 2) * LANES + ln] = 0.0
    for i in range(4):
        for ln in range(LANES):
            ls = b[(p + C_LS + i) * LANES + ln]
            lt = b[(p + C_LT + i) * LANES + ln]
            xs = b[u * LANES + ln] + ls * b[(s + S_SIN_PITCH) * LANES + ln] + lt * b[(s + S_SIN_ROLL) * LANES + ln]  # eq. 17
            vs = (b[(u + 7) * LANES + ln] + ls * b[(s + S_COS_PITCH) * LANES + ln] * b[(u + 8) * LANES + ln]
                  + lt * b[(s + S_COS_ROLL) * LANES + ln] * b[(u + 9) * LANES + ln])
            y = b[(u + 3 + i) * LANES + ln] - xs
            v = b[(u + 10 + i) * LANES + ln] - vs
            fi, ki, ci, gi, hi = strut_law(
                y, v, b[(p + C_SL + i) * LANES + ln], b[(p + C_PV + i) * LANES + ln], b[(p + C_YB + i) * LANES + ln],
                b[(p + C_KC + i) * LANES + ln], b[(p + C_KE + i) * LANES + ln], b[(p + P_R) * LANES + ln],
                b[(p + P_KSTOP) * LANES + ln], b[(p + P_FD) * LANES + ln], b[(p + P_LINK) * LANES + ln],
                b[(p + P_LINC) * LANES + ln], b[(p + P_CLIN) * LANES + ln], b[(p + C_SF + i) * LANES + ln],
                b[(p + P_VF) * LANES + ln],
            )
            b[(s + S_Y + i) * LANES + ln] = y
            b[(s + S_V + i) * LANES + ln] = v
            b[(s + S_F + i) * LANES + ln] = fi
            b[(s + S_KK + i) * LANES + ln] = ki
            b[(s + S_CC + i) * LANES + ln] = ci
            b[(s + S_FG + i) * LANES + ln] = gi
            b[(s + S_CONTACT + i) * LANES + ln] = hi
            b[(s + S_ACC + 0) * LANES + ln] += fi
            b[(s + S_ACC + 1) * LANES + ln] += ls * fi  # eq. 15: -a(F1+F2) + b(F3+F4)
            b[(s + S_ACC + 2) * LANES + ln] += lt * fi  # eq. 15:  d(F1+F3) - d(F2+F4)
            tyre = b[(p + C_KT + i) * LANES + ln] * (b[(z + i) * LANES + ln] - b[(u + 3 + i) * LANES + ln])
            b[(s + S_ACC + 3 + i) * LANES + ln] = (tyre - fi) / b[(p + C_MU + i) * LANES + ln]  # eq. 16
    for ln in range(LANES):
        b[(s + S_ACC + 0) * LANES + ln] = b[(s + S_ACC + 0) * LANES + ln] / b[(p + P_MS) * LANES + ln]
        b[(s + S_ACC + 1) * LANES + ln] = b[(s + S_ACC + 1) * LANES + ln] / b[(p + P_IP) * LANES + ln]
        b[(s + S_ACC + 2) * LANES + ln] = b[(s + S_ACC + 2) * LANES + ln] / b[(p + P_IR) * LANES + ln]


def lane_parameters(params: np.ndarray) -> np.ndarray:
    """Parameter rows (N, N_PARAM) as blocks (ceil(N / LANES), N_PARAM, LANES); the last
    block's spare lanes repeat the last design (computed, never recorded)."""
    n = params.shape[0]
    blocks = -(-n // LANES)
    rows = np.concatenate([params, np.repeat(params[-1:], blocks * LANES - n, axis=0)])
    return np.ascontiguousarray(rows.reshape(blocks, LANES, N_PARAM).transpose(0, 2, 1))


# rows of the block that :func:`rhs` uses
_RHS_U, _RHS_Z, _RHS_P, _RHS_S = 0, N_STATE, N_STATE + 4, N_STATE + 4 + N_PARAM


@njit(**KERNEL)
def rhs(u, zg, p):
    """du/dt of the 7-DOF model for one design (state u (14,), road zg (4,), params p (N_PARAM,))."""
    b = np.empty((_RHS_S + STAGE_ROWS) * LANES)
    for ln in range(LANES):
        for j in range(N_STATE):
            b[(_RHS_U + j) * LANES + ln] = u[j]
        for j in range(4):
            b[(_RHS_Z + j) * LANES + ln] = zg[j]
        for j in range(N_PARAM):
            b[(_RHS_P + j) * LANES + ln] = p[j]
    evaluate(b, _RHS_U, _RHS_Z, _RHS_P, _RHS_S)
    du = np.empty(N_STATE)
    du[:7] = u[7:]
    for j in range(7):
        du[7 + j] = b[(_RHS_S + S_ACC + j) * LANES]
    return du


def strut_forces(y, v, designs, vehicle: VehicleParams, strut: StrutGeometry, corner: int = 0):
    """Vectorised strut law for one corner over arrays of y, v (broadcast together).

    Returns dict of arrays: force_n (dynamic), stiffness_n_m, damping_n_s_m,
    gas_force_n (absolute), contact (0/1).  ``designs``: one design in either form (or
    rows of them; the first row is used), see :func:`design_matrix`.
    """
    p = pack_parameters(designs, vehicle, strut)[0]
    y, v = np.broadcast_arrays(np.asarray(y, float), np.asarray(v, float))
    out = np.empty((5,) + y.shape)
    _strut_array(y.ravel(), v.ravel(), p, corner, out.reshape(5, -1))
    names = ("force_n", "stiffness_n_m", "damping_n_s_m", "gas_force_n", "contact")
    return {n: out[k] for k, n in enumerate(names)}


@njit(**KERNEL)
def _strut_array(y, v, p, i, out):
    for k in range(y.shape[0]):
        res = strut_law(
            y[k], v[k], p[C_SL + i], p[C_PV + i], p[C_YB + i], p[C_KC + i], p[C_KE + i],
            p[P_R], p[P_KSTOP], p[P_FD], p[P_LINK], p[P_LINC], p[P_CLIN], p[C_SF + i], p[P_VF],
        )
        for j in range(5):
            out[j, k] = res[j]


def static_stiffness_n_m(designs, vehicle: VehicleParams, strut: StrutGeometry) -> np.ndarray:
    """Closed-form K0 = r (m_i g)^2 / (p_a V_a) per corner, (N, 4) (paper eq. 8 at y = 0)."""
    p = pack_parameters(designs, vehicle, strut)
    sl = p[:, C_SL : C_SL + 4]
    return p[:, [P_R]] * sl**2 / p[:, C_PV : C_PV + 4]
