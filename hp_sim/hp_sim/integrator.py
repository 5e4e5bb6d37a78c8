"""Fixed-step batch integrator: a two-stage Rosenbrock-W method (ROS2) over many designs.

Why this scheme: the orifice damper makes the model stiff (its local damping rate
reaches 10^3-10^4 1/s through a 2.5 mm orifice), so explicit RK4 needs <= 0.25 ms.
ROS2 (Verwer et al. 1999, gamma = 1 + 1/sqrt(2)) is second order for *any* matrix in
its linear solves and L-stable, so the matrix can be a cheap structured approximation
of the Jacobian: strut stiffness and damping (dF/dy, dF/dv) mapped through the
small-angle kinematics, plus the tyres.  The solve then condenses the four wheels and
leaves a 3x3 symmetric system per stage.  Each step costs two right-hand-side
evaluations and reads the road only at the grid points t_k and t_{k+1}.

Samples: advancing from sample k records the outputs at sample k (state u_k, road z_k,
accelerations from the same right-hand side evaluation) and ends at u_{k+1}.  A run of
n steps therefore records samples 0..n-1 and reads road samples 0..n.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .config import RunConfig, StrutGeometry, VehicleParams
from .lanemath import KERNEL
from .model import (
    C_KT,
    C_LS,
    C_LT,
    C_MU,
    C_SL,
    LANES,
    N_PARAM,
    N_STATE,
    P_A2,
    P_IP,
    P_IR,
    P_MS,
    S_ACC,
    S_CC,
    S_CONTACT,
    S_COS_PITCH,
    S_F,
    S_FG,
    S_KK,
    S_SIN_PITCH,
    S_V,
    S_Y,
    STAGE_ROWS,
    evaluate,
    lane_parameters,
    pack_parameters,
)
from .signals import (
    COL_ACCEL_CG,
    COL_ACCEL_FRONT,
    COL_ACCEL_REAR,
    COL_CONTACT,
    COL_DEFLECTION,
    COL_DEFLECTION_RATE,
    COL_GAS_PRESSURE,
    COL_HEAVE,
    COL_HEAVE_RATE,
    COL_PITCH,
    COL_PITCH_RATE,
    COL_ROLL,
    COL_ROLL_RATE,
    COL_STRUT_FORCE,
    COL_WHEEL_LOAD,
    N_ALL,
    N_METRIC,
    RideSignals,
)

GAMMA = 1.0 - 1.0 / math.sqrt(2.0)


class SimulationError(RuntimeError):
    """The integration produced a non-finite state (never returned silently).

    ``rows``: the diverged design rows of the batch; ``samples``: the chunk of samples
    (first, last) in which they diverged."""

    def __init__(self, rows: tuple[int, ...], samples: tuple[int, int]) -> None:
        self.rows = tuple(int(r) for r in rows)
        self.samples = (int(samples[0]), int(samples[1]))
        super().__init__(f"non-finite state for design rows {list(self.rows[:10])} "
                         f"between samples {self.samples[0]} and {self.samples[1]}")


# Rows of a block's array b (LANES designs side by side: row r of lane ln at b[r * LANES + ln],
# see hp_sim.model.LANES), in order: the state u_k (14), the parameters (N_PARAM), the road at
# the step's start and end (4 + 4), the right-hand sides of stage 1 and stage 2 (a stage's
# rows: hp_sim.model.STAGE_ROWS), e = gh c_i + gh^2 k_i (4), the factors of W: wheel pivots
# 1/D_i (4) and the 3x3 body inverse (6, upper triangle), the stages k1 and k2 (7 position and
# 7 rate rows each), the stage-2 state u1 (14), the solve's right-hand side rq, rw (7 + 7) and
# condensed wheel rows bu (4), the embedded error estimate (1), the new state (14) and a
# sub-stepped state (14).
_ROWS = (("U", N_STATE), ("P", N_PARAM), ("Z0", 4), ("Z1", 4), ("S1", STAGE_ROWS), ("S2", STAGE_ROWS), ("E", 4),
         ("DINV", 4), ("SINV", 6), ("K1Q", 7), ("K1W", 7), ("K2Q", 7), ("K2W", 7), ("U1", N_STATE), ("RQ", 7),
         ("RW", 7), ("BU", 4), ("ERR", 1), ("UNEW", N_STATE), ("UT", N_STATE))
_FIRST = dict(zip([name for name, _ in _ROWS], np.cumsum([0] + [n for _, n in _ROWS])[:-1].tolist()))
R_U, R_P, R_Z0, R_Z1, R_S1, R_S2 = (_FIRST[k] for k in ("U", "P", "Z0", "Z1", "S1", "S2"))
R_E, R_DINV, R_SINV, R_K1Q, R_K1W, R_K2Q, R_K2W = (_FIRST[k] for k in ("E", "DINV", "SINV", "K1Q", "K1W", "K2Q", "K2W"))
R_U1, R_RQ, R_RW, R_BU, R_ERR, R_UNEW, R_UT = (_FIRST[k] for k in ("U1", "RQ", "RW", "BU", "ERR", "UNEW", "UT"))
BLOCK_ROWS = sum(n for _, n in _ROWS)
L = LANES


@njit(**KERNEL)
def _wfactor(b, gh):
    """Factor W = I - gamma h J once per step (both stages share it).

    J is the structured Jacobian: strut stiffness k_i and damping c_i (of stage 1) through
    the small-angle levers (1, ls_i, lt_i), plus the tyres; e_i = gh c_i + gh^2 k_i.
    Eliminating the wheels leaves a symmetric positive definite 3x3 body matrix S; fills
    the rows of the wheel pivots 1 / D_i and of S^-1 (upper triangle).
    """
    gh2 = gh * gh
    for ln in range(L):
        s00 = b[(R_P + P_MS) * L + ln]
        s11 = b[(R_P + P_IP) * L + ln]
        s22 = b[(R_P + P_IR) * L + ln]
        s01 = 0.0
        s02 = 0.0
        s12 = 0.0
        for i in range(4):
            e = gh * b[(R_S1 + S_CC + i) * L + ln] + gh2 * b[(R_S1 + S_KK + i) * L + ln]
            dinv = 1.0 / (b[(R_P + C_MU + i) * L + ln] + e + gh2 * b[(R_P + C_KT + i) * L + ln])
            b[(R_E + i) * L + ln] = e
            b[(R_DINV + i) * L + ln] = dinv
            ee = e * (1.0 - e * dinv)
            l1 = b[(R_P + C_LS + i) * L + ln]
            l2 = b[(R_P + C_LT + i) * L + ln]
            s00 += ee
            s11 += ee * l1 * l1
            s22 += ee * l2 * l2
            s01 += ee * l1
            s02 += ee * l2
            s12 += ee * l1 * l2
        m00 = s11 * s22 - s12 * s12
        m01 = s02 * s12 - s01 * s22
        m02 = s01 * s12 - s02 * s11
        inv_det = 1.0 / (s00 * m00 + s01 * m01 + s02 * m02)
        b[(R_SINV + 0) * L + ln] = m00 * inv_det
        b[(R_SINV + 1) * L + ln] = m01 * inv_det
        b[(R_SINV + 2) * L + ln] = m02 * inv_det
        b[(R_SINV + 3) * L + ln] = (s00 * s22 - s02 * s02) * inv_det
        b[(R_SINV + 4) * L + ln] = (s01 * s02 - s00 * s12) * inv_det
        b[(R_SINV + 5) * L + ln] = (s00 * s11 - s01 * s01) * inv_det


@njit(**KERNEL)
def _wsolve(b, gh, kq, kw):
    """Solve W [kq; kw] = [rq; rw] (rows R_RQ, R_RW) with the factors of :func:`_wfactor`
    into the rows kq, kw.

    Second row: (M - gh C - gh^2 K) kw = M rw + gh K rq, then kq = rq + gh kw.
    """
    for ln in range(L):
        rq0 = b[R_RQ * L + ln]
        rq1 = b[(R_RQ + 1) * L + ln]
        rq2 = b[(R_RQ + 2) * L + ln]
        c0 = b[(R_P + P_MS) * L + ln] * b[R_RW * L + ln]
        c1 = b[(R_P + P_IP) * L + ln] * b[(R_RW + 1) * L + ln]
        c2 = b[(R_P + P_IR) * L + ln] * b[(R_RW + 2) * L + ln]
        for i in range(4):
            l1 = b[(R_P + C_LS + i) * L + ln]
            l2 = b[(R_P + C_LT + i) * L + ln]
            rqw = b[(R_RQ + 3 + i) * L + ln]
            t = gh * b[(R_S1 + S_KK + i) * L + ln] * (rqw - (rq0 + l1 * rq1 + l2 * rq2))
            c0 += t
            c1 += t * l1
            c2 += t * l2
            b[(R_BU + i) * L + ln] = (b[(R_P + C_MU + i) * L + ln] * b[(R_RW + 3 + i) * L + ln] - t
                                     - gh * b[(R_P + C_KT + i) * L + ln] * rqw)
        for i in range(4):
            x = b[(R_E + i) * L + ln] * b[(R_BU + i) * L + ln] * b[(R_DINV + i) * L + ln]
            c0 += x
            c1 += x * b[(R_P + C_LS + i) * L + ln]
            c2 += x * b[(R_P + C_LT + i) * L + ln]
        k0 = b[R_SINV * L + ln] * c0 + b[(R_SINV + 1) * L + ln] * c1 + b[(R_SINV + 2) * L + ln] * c2
        k1 = b[(R_SINV + 1) * L + ln] * c0 + b[(R_SINV + 3) * L + ln] * c1 + b[(R_SINV + 4) * L + ln] * c2
        k2 = b[(R_SINV + 2) * L + ln] * c0 + b[(R_SINV + 4) * L + ln] * c1 + b[(R_SINV + 5) * L + ln] * c2
        b[kw * L + ln] = k0
        b[(kw + 1) * L + ln] = k1
        b[(kw + 2) * L + ln] = k2
        for i in range(4):
            b[(kw + 3 + i) * L + ln] = (b[(R_BU + i) * L + ln] + b[(R_E + i) * L + ln] * (
                k0 + b[(R_P + C_LS + i) * L + ln] * k1 + b[(R_P + C_LT + i) * L + ln] * k2)) * b[(R_DINV + i) * L + ln]
        for j in range(7):
            b[(kq + j) * L + ln] = b[(R_RQ + j) * L + ln] + gh * b[(kw + j) * L + ln]


@njit(**KERNEL)
def _record(b, u, z, s, o, k, d0, n_valid):
    """Write the telemetry channels (layout: hp_sim.signals) of the block's lanes at state
    rows u, road rows z and stage rows s into o[d0 + lane, k] (lanes below n_valid)."""
    full = o.shape[2] > N_METRIC
    for ln in range(min(L, n_valid)):
        d = d0 + ln
        acc0 = b[(s + S_ACC) * L + ln]
        pitch_rate = b[(u + 8) * L + ln]
        # d2/dt2 sin(theta)
        ang = b[(s + S_COS_PITCH) * L + ln] * b[(s + S_ACC + 1) * L + ln] - b[(s + S_SIN_PITCH) * L + ln] * pitch_rate * pitch_rate
        o[d, k, COL_ACCEL_CG] = acc0
        o[d, k, COL_ACCEL_FRONT] = acc0 + b[(R_P + C_LS + 0) * L + ln] * ang  # front body point, x_s - a sin(theta)
        o[d, k, COL_ACCEL_REAR] = acc0 + b[(R_P + C_LS + 2) * L + ln] * ang  # rear body point, x_s + b sin(theta)
        o[d, k, COL_PITCH] = b[(u + 1) * L + ln]
        o[d, k, COL_ROLL] = b[(u + 2) * L + ln]
        for i in range(4):
            o[d, k, COL_DEFLECTION + i] = b[(s + S_Y + i) * L + ln]
            o[d, k, COL_WHEEL_LOAD + i] = b[(R_P + C_KT + i) * L + ln] * (b[(z + i) * L + ln] - b[(u + 3 + i) * L + ln])
            o[d, k, COL_CONTACT + i] = b[(s + S_CONTACT + i) * L + ln]
        if full:
            o[d, k, COL_HEAVE] = b[u * L + ln]
            o[d, k, COL_HEAVE_RATE] = b[(u + 7) * L + ln]
            o[d, k, COL_PITCH_RATE] = pitch_rate
            o[d, k, COL_ROLL_RATE] = b[(u + 9) * L + ln]
            for i in range(4):
                o[d, k, COL_DEFLECTION_RATE + i] = b[(s + S_V + i) * L + ln]
                o[d, k, COL_STRUT_FORCE + i] = b[(s + S_F + i) * L + ln] + b[(R_P + C_SL + i) * L + ln]
                o[d, k, COL_GAS_PRESSURE + i] = b[(s + S_FG + i) * L + ln] / b[(R_P + P_A2) * L + ln]


@njit(**KERNEL)
def _telemetry_at(states, road, p, out):
    """Telemetry out (n, 1, n_out) of one design p (N_PARAM,) at states (n, 14), road (n, 4):
    the samples go through the lanes."""
    n = states.shape[0]
    b = np.empty(BLOCK_ROWS * L)
    for ln in range(L):
        for j in range(N_PARAM):
            b[(R_P + j) * L + ln] = p[j]
    for k0 in range(0, n, L):
        for ln in range(L):
            k = min(k0 + ln, n - 1)
            for j in range(N_STATE):
                b[(R_U + j) * L + ln] = states[k, j]
            for j in range(4):
                b[(R_Z0 + j) * L + ln] = road[k, j]
        evaluate(b, R_U, R_Z0, R_P, R_S1)
        _record(b, R_U, R_Z0, R_S1, out, 0, k0, n - k0)


def telemetry_at(states: np.ndarray, road: np.ndarray, p: np.ndarray, n_out: int) -> np.ndarray:
    """Telemetry (n, n_out) of one design (parameter row p) at given states (n, 14) and road (n, 4)."""
    states = np.ascontiguousarray(states, dtype=float)
    out = np.empty((states.shape[0], 1, n_out))
    _telemetry_at(states, np.ascontiguousarray(road, dtype=float), np.ascontiguousarray(p, dtype=float), out)
    return out[:, 0, :]


#: A step whose embedded error estimate exceeds these (per step) is redone in sub-steps:
#: positions [m, rad], rates [m/s, rad/s] (see :func:`_advance_block`).
STEP_POSITION_TOL = 1.0e-3
STEP_RATE_TOL = 1.0
_POSITION_SCALE = 1.0 / STEP_POSITION_TOL
_RATE_SCALE = 1.0 / STEP_RATE_TOL
#: Most sub-steps one step is split into (powers of two up to this).
MAX_SUBSTEPS = 64


@njit(**KERNEL)
def _step(b, u, h):
    """The ROS2 step of the block's lanes from the state rows u and the road rows R_Z0 to the
    road rows R_Z1, whose stage-1 right-hand side (at u, R_Z0) is in the rows R_S1; writes the
    new state into the rows R_UNEW and into R_ERR the embedded error estimate h/2 |k1 + k2|
    (the step against its first-order solution u + h k1) relative to the tolerances, NaN where
    the step is not finite."""
    gh = GAMMA * h
    _wfactor(b, gh)
    for j in range(7):
        for ln in range(L):
            b[(R_RQ + j) * L + ln] = b[(u + 7 + j) * L + ln]
            b[(R_RW + j) * L + ln] = b[(R_S1 + S_ACC + j) * L + ln]
    _wsolve(b, gh, R_K1Q, R_K1W)
    for j in range(7):
        for ln in range(L):
            b[(R_U1 + j) * L + ln] = b[(u + j) * L + ln] + h * b[(R_K1Q + j) * L + ln]
            b[(R_U1 + 7 + j) * L + ln] = b[(u + 7 + j) * L + ln] + h * b[(R_K1W + j) * L + ln]
    # stage 2 at (u_k + h k1, z_{k+1}), solved with the stage-1 factors
    evaluate(b, R_U1, R_Z1, R_P, R_S2)
    for j in range(7):
        for ln in range(L):
            b[(R_RQ + j) * L + ln] = b[(R_U1 + 7 + j) * L + ln] - 2.0 * b[(R_K1Q + j) * L + ln]
            b[(R_RW + j) * L + ln] = b[(R_S2 + S_ACC + j) * L + ln] - 2.0 * b[(R_K1W + j) * L + ln]
    _wsolve(b, gh, R_K2Q, R_K2W)
    half_h = 0.5 * h
    for ln in range(L):
        err = 0.0
        for j in range(7):
            k1q = b[(R_K1Q + j) * L + ln]
            k2q = b[(R_K2Q + j) * L + ln]
            k1w = b[(R_K1W + j) * L + ln]
            k2w = b[(R_K2W + j) * L + ln]
            b[(R_UNEW + j) * L + ln] = b[(u + j) * L + ln] + h * (1.5 * k1q + 0.5 * k2q)
            b[(R_UNEW + 7 + j) * L + ln] = b[(u + 7 + j) * L + ln] + h * (1.5 * k1w + 0.5 * k2w)
            err = max(err, abs(k1q + k2q) * _POSITION_SCALE, abs(k1w + k2w) * _RATE_SCALE)
        err *= half_h
        check = err + b[R_UNEW * L + ln] + b[(R_UNEW + 7) * L + ln]
        b[R_ERR * L + ln] = err if check - check == 0.0 else math.nan  # (x - x is 0 for a finite x only)


@njit(**KERNEL)
def _road_between(b, z, road, k, frac):
    """Road rows z = the road the fraction frac of the way from road[k] to road[k + 1]."""
    for c in range(4):
        zc = road[k, c] + (road[k + 1, c] - road[k, c]) * frac
        for ln in range(L):
            b[(z + c) * L + ln] = zc


@njit(**KERNEL)
def _substeps(b, road, k, h, redo):
    """Advance the lanes marked in redo (the state rows R_U) from road[k] to road[k + 1] in 2,
    4, ... MAX_SUBSTEPS sub-steps (the road linear in between), for each lane the first split
    whose every sub-step meets the tolerances (else the finest); a lane not finite even then
    is set to NaN. The other lanes are left as they are."""
    failed = np.empty(L, dtype=np.bool_)
    s = 2
    while s <= MAX_SUBSTEPS:
        b[R_UT * L:(R_UT + N_STATE) * L] = b[R_U * L:(R_U + N_STATE) * L]
        failed[:] = False
        for i in range(s):
            _road_between(b, R_Z0, road, k, i / s)
            _road_between(b, R_Z1, road, k, (i + 1) / s)
            evaluate(b, R_UT, R_Z0, R_P, R_S1)
            _step(b, R_UT, h / s)
            for ln in range(L):
                err = b[R_ERR * L + ln]
                if not err <= 1.0 and (s < MAX_SUBSTEPS or not math.isfinite(err)):
                    failed[ln] = True
            b[R_UT * L:(R_UT + N_STATE) * L] = b[R_UNEW * L:(R_UNEW + N_STATE) * L]
        pending = False
        for ln in range(L):
            if redo[ln] and not failed[ln]:
                for j in range(N_STATE):
                    b[(R_U + j) * L + ln] = b[(R_UT + j) * L + ln]
                redo[ln] = False
            pending = pending or redo[ln]
        if not pending:
            return
        s *= 2
    for ln in range(L):
        if redo[ln]:
            for j in range(N_STATE):
                b[(R_U + j) * L + ln] = math.nan  # not even the finest split stays finite: reported by the caller


@njit(**KERNEL)
def _advance_block(u, p, road, h, out, d0, n_valid, redone):
    """Advance the LANES designs of one block (state u (14, LANES), parameters p (N_PARAM,
    LANES)) len(road)-1 steps in place, recording outputs o[d0 + lane] for lanes below n_valid.

    Each step is one ROS2 step (:func:`_step`); a lane whose embedded error estimate exceeds
    the tolerances (:data:`STEP_POSITION_TOL`, :data:`STEP_RATE_TOL`: far above any step of a
    run on the Table 2 box, so those runs are the plain scheme's) -- a hard stop impact, a
    violent road -- is redone in sub-steps (:func:`_substeps`), counted in redone[lane]."""
    b = np.empty(BLOCK_ROWS * L)
    for j in range(N_STATE):
        for ln in range(L):
            b[(R_U + j) * L + ln] = u[j, ln]
    for j in range(N_PARAM):
        for ln in range(L):
            b[(R_P + j) * L + ln] = p[j, ln]
    redo = np.empty(L, dtype=np.bool_)
    for k in range(road.shape[0] - 1):
        for c in range(4):
            for ln in range(L):
                b[(R_Z0 + c) * L + ln] = road[k, c]
                b[(R_Z1 + c) * L + ln] = road[k + 1, c]
        # stage 1 at (u_k, z_k): also the recorded sample k
        evaluate(b, R_U, R_Z0, R_P, R_S1)
        _record(b, R_U, R_Z0, R_S1, out, k, d0, n_valid)
        _step(b, R_U, h)
        n_redo = 0
        for ln in range(L):
            ok = b[R_ERR * L + ln] <= 1.0  # (NaN compares false: a non-finite step is redone)
            n_redo += 0 if ok else 1
            for j in range(N_STATE):
                b[(R_U + j) * L + ln] = b[(R_UNEW + j) * L + ln] if ok else b[(R_U + j) * L + ln]
        if n_redo:
            for ln in range(L):
                redo[ln] = not b[R_ERR * L + ln] <= 1.0
                redone[ln] += 1 if redo[ln] else 0
            _substeps(b, road, k, h, redo)
    for j in range(N_STATE):
        for ln in range(L):
            u[j, ln] = b[(R_U + j) * L + ln]


@njit(**KERNEL, parallel=True)
def _advance_batch(params, states, road, h, out, redone):
    """Every block of designs (params (B, N_PARAM, LANES), states (B, 14, LANES)) through the
    road; out (N, m, C) for the N = out.shape[0] real designs."""
    n = out.shape[0]
    for blk in prange(params.shape[0]):
        _advance_block(states[blk], params[blk], road, h, out, blk * L, n - blk * L, redone[blk])


class BatchStepper:
    """Integrates N designs in lock-step; live mode calls :meth:`advance` per chunk.

    Advancing in chunks gives bit-identical results to one long call: the per-step
    arithmetic is the same, only where the loop pauses differs.
    """

    def __init__(self, designs, vehicle: VehicleParams, strut: StrutGeometry, step_s: float, full: bool = False, *,
                 static_loads_n=None, seal_friction_n=None):
        self.params = pack_parameters(designs, vehicle, strut, static_loads_n=static_loads_n,
                                      seal_friction_n=seal_friction_n)
        self.step_s = float(step_s)
        self.full = bool(full)
        self.state = np.zeros((self.params.shape[0], N_STATE))
        self.sample = 0
        self.substepped = np.zeros(self.params.shape[0], dtype=np.int64)  # steps redone in sub-steps, per design
        self._lanes: tuple[np.ndarray, np.ndarray] | None = None  # (params, their lane blocks), see _lane_params

    @property
    def n_designs(self) -> int:
        return self.params.shape[0]

    def _lane_params(self) -> np.ndarray:
        """The parameter rows as lane blocks, made again only when ``params`` is replaced (a live
        run advances one sample per call)."""
        if self._lanes is None or self._lanes[0] is not self.params:
            self._lanes = (self.params, lane_parameters(self.params))
        return self._lanes[1]

    def advance(self, road: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Step through road samples (m+1, 4) = z_k..z_{k+m}; return outputs (N, m, C).

        ``road[0]`` must be the road at the current sample.  The state is only updated
        when the whole chunk integrated to finite values.  ``out``, if given, is a
        reusable (N, m, C) buffer (saves page faults when scoring many groups).
        """
        road = np.ascontiguousarray(road, dtype=float)
        if road.ndim != 2 or road.shape[1] != 4 or road.shape[0] < 2:
            raise ValueError(f"road chunk shape {road.shape}: expected (m+1, 4) with m >= 1")
        if not np.isfinite(road).all():
            raise ValueError("road chunk contains non-finite elevations")
        m = road.shape[0] - 1
        shape = (self.n_designs, m, N_ALL if self.full else N_METRIC)
        if out is None:
            out = np.empty(shape)
        elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"out buffer {out.shape} {out.dtype}: expected C-contiguous float64 {shape}")
        params = self._lane_params()
        n = self.n_designs
        blocks = params.shape[0]
        lanes = np.concatenate([self.state, np.repeat(self.state[-1:], blocks * LANES - n, axis=0)])
        lane_states = np.ascontiguousarray(lanes.reshape(blocks, LANES, N_STATE).transpose(0, 2, 1))
        redone = np.zeros((blocks, LANES), dtype=np.int64)
        if blocks == 1:  # one block (a live run, an episode): no parallel launch, the same arithmetic
            _advance_block(lane_states[0], params[0], road, self.step_s, out, 0, n, redone[0])
        else:
            _advance_batch(params, lane_states, road, self.step_s, out, redone)
        states = lane_states.transpose(0, 2, 1).reshape(blocks * LANES, N_STATE)[:n]
        redone = redone.reshape(-1)[:n]
        bad = ~np.isfinite(states).all(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            finite = np.isfinite(out[rows[0]]).all(axis=1)  # sample j records state j: the first bad state
            first = int(np.argmin(finite)) if not finite.all() else m  # (m: the state after the chunk)
            raise SimulationError(tuple(rows.tolist()), (self.sample + max(first - 1, 0), self.sample + first))
        self.state = np.ascontiguousarray(states)
        self.sample += m
        self.substepped += redone
        return out


def simulate(
    designs,
    road_m: np.ndarray,
    vehicle: VehicleParams,
    strut: StrutGeometry,
    run: RunConfig,
    full: bool = False,
    out: np.ndarray | None = None,
    *,
    static_loads_n=None,
    seal_friction_n=None,
) -> RideSignals:
    """Simulate every design over one road from static equilibrium.

    ``road_m`` is (run.n_steps + 1, 4) wheel elevations on the integrator grid
    (see :mod:`hp_sim.road`).  Returns telemetry for samples 0..n_steps-1.  Output
    memory is N * n_steps * channels * 8 bytes: score large batches with
    :func:`hp_sim.metrics.evaluate_designs`, which works through them in groups.
    ``static_loads_n``, ``seal_friction_n``: see :func:`hp_sim.model.pack_parameters`.
    """
    road_m = np.asarray(road_m, dtype=float)
    n = run.n_steps
    if road_m.shape != (n + 1, 4):
        raise ValueError(f"road shape {road_m.shape}: expected ({n + 1}, 4) for {run.duration_s} s at {run.step_s} s")
    stepper = BatchStepper(designs, vehicle, strut, run.step_s, full=full, static_loads_n=static_loads_n,
                           seal_friction_n=seal_friction_n)
    return RideSignals(np.arange(n) * run.step_s, stepper.advance(road_m, out))
