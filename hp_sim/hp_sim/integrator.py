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
from .model import (
    C_KT,
    C_LS,
    C_LT,
    C_MU,
    C_SL,
    N_STATE,
    P_A2,
    P_IP,
    P_IR,
    P_MS,
    evaluate,
    evaluate_work,
    pack_parameters,
)
from .signals import N_ALL, N_METRIC, RideSignals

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


@njit(cache=True, error_model="numpy")
def _wfactor(p, e, gh, lev, dinv, sinv):
    """Factor W = I - gamma h J once per step (both stages share it).

    J is the structured Jacobian: strut stiffness k_i and damping c_i through the
    small-angle levers lev[i] = (1, ls_i, lt_i), plus the tyres; e_i = gh c_i + gh^2 k_i.
    Eliminating the wheels leaves a symmetric positive definite 3x3 body matrix S;
    fills dinv[i] = 1 / D_i (wheel pivots) and sinv (6,) = S^-1 (upper triangle).
    """
    gh2 = gh * gh
    s00 = p[P_MS]
    s11 = p[P_IP]
    s22 = p[P_IR]
    s01 = 0.0
    s02 = 0.0
    s12 = 0.0
    for i in range(4):
        dinv[i] = 1.0 / (p[C_MU + i] + e[i] + gh2 * p[C_KT + i])
        ee = e[i] * (1.0 - e[i] * dinv[i])
        l1 = lev[i, 1]
        l2 = lev[i, 2]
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
    sinv[0] = m00 * inv_det
    sinv[1] = m01 * inv_det
    sinv[2] = m02 * inv_det
    sinv[3] = (s00 * s22 - s02 * s02) * inv_det
    sinv[4] = (s01 * s02 - s00 * s12) * inv_det
    sinv[5] = (s00 * s11 - s01 * s01) * inv_det


@njit(cache=True, error_model="numpy")
def _wsolve(rq, rw, p, e, kk, gh, lev, dinv, sinv, bu, kq, kw):
    """Solve W [kq; kw] = [rq; rw] with the factors of :func:`_wfactor` (bu: work (4,)).

    Second row: (M - gh C - gh^2 K) kw = M rw + gh K rq, then kq = rq + gh kw.
    """
    b0 = p[P_MS] * rw[0]
    b1 = p[P_IP] * rw[1]
    b2 = p[P_IR] * rw[2]
    for i in range(4):
        delta = rq[3 + i] - (rq[0] + lev[i, 1] * rq[1] + lev[i, 2] * rq[2])
        t = gh * kk[i] * delta
        b0 += t
        b1 += t * lev[i, 1]
        b2 += t * lev[i, 2]
        bu[i] = p[C_MU + i] * rw[3 + i] - t - gh * p[C_KT + i] * rq[3 + i]
    c0 = b0
    c1 = b1
    c2 = b2
    for i in range(4):
        w = e[i] * bu[i] * dinv[i]
        c0 += w
        c1 += w * lev[i, 1]
        c2 += w * lev[i, 2]
    kw[0] = sinv[0] * c0 + sinv[1] * c1 + sinv[2] * c2
    kw[1] = sinv[1] * c0 + sinv[3] * c1 + sinv[4] * c2
    kw[2] = sinv[2] * c0 + sinv[4] * c1 + sinv[5] * c2
    for i in range(4):
        kw[3 + i] = (bu[i] + e[i] * (kw[0] + lev[i, 1] * kw[1] + lev[i, 2] * kw[2])) * dinv[i]
    for j in range(7):
        kq[j] = rq[j] + gh * kw[j]


@njit(cache=True, error_model="numpy")
def _record(u, road, k, p, acc, y, v, f, fg, ct, o, k_out, n_out):
    """Write the telemetry channels of sample k (layout: hp_sim.signals) into o[k_out]."""
    st = math.sin(u[1])
    ctt = math.cos(u[1])
    ang = ctt * acc[1] - st * u[8] * u[8]  # d2/dt2 sin(theta)
    o[k_out, 0] = acc[0]
    o[k_out, 1] = acc[0] + p[C_LS + 0] * ang  # front body point, x_s - a sin(theta)
    o[k_out, 2] = acc[0] + p[C_LS + 2] * ang  # rear body point, x_s + b sin(theta)
    o[k_out, 3] = u[1]
    o[k_out, 4] = u[2]
    for i in range(4):
        o[k_out, 5 + i] = y[i]
        o[k_out, 9 + i] = p[C_KT + i] * (road[k, i] - u[3 + i])
        o[k_out, 13 + i] = ct[i]
    if n_out > 17:
        o[k_out, 17] = u[0]
        o[k_out, 18] = u[7]
        o[k_out, 19] = u[8]
        o[k_out, 20] = u[9]
        for i in range(4):
            o[k_out, 21 + i] = v[i]
            o[k_out, 25 + i] = f[i] + p[C_SL + i]
            o[k_out, 29 + i] = fg[i] / p[P_A2]


@njit(cache=True, error_model="numpy")
def telemetry_at(states, road, p, n_out):
    """Telemetry (n, n_out) of one design at given states (n, 14) and road (n, 4)."""
    n = states.shape[0]
    out = np.empty((n, n_out))
    acc, y, v, f, kk, cc, fg, ct = evaluate_work()
    for k in range(n):
        evaluate(states[k], road, k, p, acc, y, v, f, kk, cc, fg, ct)
        _record(states[k], road, k, p, acc, y, v, f, fg, ct, out, k, n_out)
    return out


#: A step whose embedded error estimate exceeds these (per step) is redone in sub-steps:
#: positions [m, rad], rates [m/s, rad/s] (see :func:`_advance_one`).
STEP_POSITION_TOL = 1.0e-3
STEP_RATE_TOL = 1.0
_POSITION_SCALE = 1.0 / STEP_POSITION_TOL
_RATE_SCALE = 1.0 / STEP_RATE_TOL
#: Most sub-steps one step is split into (powers of two up to this).
MAX_SUBSTEPS = 64


@njit(cache=True, error_model="numpy")
def _finish_step(u, road, k, p, h, lev, acc, kk, cc, w, unew):
    """The ROS2 step from (u, road[k]) to road[k + 1] whose stage-1 right-hand side is already
    in acc, kk, cc; writes u_{k+1} into unew and returns the embedded error estimate
    h/2 |k1 + k2| (the step against its first-order solution u + h k1) relative to the
    tolerances, NaN when the step is not finite."""
    gh = GAMMA * h
    e, k1q, k1w, k2q, k2w, u1, rq, rw, dummy, bu, dinv, sinv, y, v, f, fg, ct = w
    for i in range(4):
        e[i] = gh * cc[i] + gh * gh * kk[i]
    _wfactor(p, e, gh, lev, dinv, sinv)
    for j in range(7):
        rq[j] = u[7 + j]
        rw[j] = acc[j]
    _wsolve(rq, rw, p, e, kk, gh, lev, dinv, sinv, bu, k1q, k1w)
    for j in range(7):
        u1[j] = u[j] + h * k1q[j]
        u1[7 + j] = u[7 + j] + h * k1w[j]
    # stage 2 at (u_k + h k1, z_{k+1})
    evaluate(u1, road, k + 1, p, acc, y, v, f, dummy, dummy, fg, ct)
    for j in range(7):
        rq[j] = u1[7 + j] - 2.0 * k1q[j]
        rw[j] = acc[j] - 2.0 * k1w[j]
    _wsolve(rq, rw, p, e, kk, gh, lev, dinv, sinv, bu, k2q, k2w)
    err = 0.0  # (times h/2 below)
    for j in range(7):
        unew[j] = u[j] + h * (1.5 * k1q[j] + 0.5 * k2q[j])
        unew[7 + j] = u[7 + j] + h * (1.5 * k1w[j] + 0.5 * k2w[j])
        err = max(err, abs(k1q[j] + k2q[j]) * _POSITION_SCALE, abs(k1w[j] + k2w[j]) * _RATE_SCALE)
    err *= 0.5 * h
    if not math.isfinite(err) or not math.isfinite(unew[0] + unew[7]):
        return math.nan
    return err


@njit(cache=True, error_model="numpy")
def _substeps(u, road, k, p, h, lev, acc, kk, cc, w, unew, ut, rz):
    """Advance u from road[k] to road[k + 1] in 2, 4, ... MAX_SUBSTEPS sub-steps (the road
    linear in between), the first split whose every sub-step meets the tolerances (else the
    finest); u is left as it was when even that is not finite."""
    y, v, f, fg, ct = w[12], w[13], w[14], w[15], w[16]
    s = 2
    while s <= MAX_SUBSTEPS:
        for j in range(N_STATE):
            ut[j] = u[j]
        ok = True
        for i in range(s):
            for c in range(4):
                dz = road[k + 1, c] - road[k, c]
                rz[0, c] = road[k, c] + dz * (i / s)
                rz[1, c] = road[k, c] + dz * ((i + 1) / s)
            evaluate(ut, rz, 0, p, acc, y, v, f, kk, cc, fg, ct)
            err = _finish_step(ut, rz, 0, p, h / s, lev, acc, kk, cc, w, unew)
            if not err <= 1.0 and (s < MAX_SUBSTEPS or not math.isfinite(err)):
                ok = False
                break
            for j in range(N_STATE):
                ut[j] = unew[j]
        if ok:
            for j in range(N_STATE):
                u[j] = ut[j]
            return s
        s *= 2
    for j in range(N_STATE):
        u[j] = math.nan  # not even the finest split stays finite: reported by the caller
    return s


@njit(cache=True, error_model="numpy")
def _advance_one(u, p, road, h, out, n_out):
    """Advance one design len(road)-1 steps from state u (in place); record outputs.

    Each step is one ROS2 step; one whose embedded error estimate exceeds the tolerances
    (:data:`STEP_POSITION_TOL`, :data:`STEP_RATE_TOL`: far above any step of a run on the
    Table 2 box, so those runs are unchanged bit for bit) -- a hard stop impact, a violent
    road -- is redone in sub-steps (:func:`_substeps`). Returns the number of redone steps."""
    gh = GAMMA * h
    lev = np.empty((4, 3))
    for i in range(4):
        lev[i, 0] = 1.0
        lev[i, 1] = p[C_LS + i]
        lev[i, 2] = p[C_LT + i]
    acc, y, v, f, kk, cc, fg, ct = evaluate_work()
    e = np.empty(4)
    k1q = np.empty(7)
    k1w = np.empty(7)
    k2q = np.empty(7)
    k2w = np.empty(7)
    u1 = np.empty(N_STATE)
    rq = np.empty(7)
    rw = np.empty(7)
    dummy = np.empty(4)
    bu = np.empty(4)
    dinv = np.empty(4)
    sinv = np.empty(6)
    w = (e, k1q, k1w, k2q, k2w, u1, rq, rw, dummy, bu, dinv, sinv, y, v, f, fg, ct)
    unew = np.empty(N_STATE)
    ut = np.empty(N_STATE)
    rz = np.empty((2, 4))
    half_h = 0.5 * h
    redone = 0
    # The step below is _finish_step written out: calling it here (even inlined by numba) made
    # the whole kernel 30-40 % slower (bench_sim.py side by side), so the sub-step path alone calls it.
    for k in range(road.shape[0] - 1):
        # stage 1 at (u_k, z_k): also the recorded sample k
        evaluate(u, road, k, p, acc, y, v, f, kk, cc, fg, ct)
        _record(u, road, k, p, acc, y, v, f, fg, ct, out, k, n_out)
        for i in range(4):
            e[i] = gh * cc[i] + gh * gh * kk[i]
        _wfactor(p, e, gh, lev, dinv, sinv)
        for j in range(7):
            rq[j] = u[7 + j]
            rw[j] = acc[j]
        _wsolve(rq, rw, p, e, kk, gh, lev, dinv, sinv, bu, k1q, k1w)
        for j in range(7):
            u1[j] = u[j] + h * k1q[j]
            u1[7 + j] = u[7 + j] + h * k1w[j]
        # stage 2 at (u_k + h k1, z_{k+1})
        evaluate(u1, road, k + 1, p, acc, y, v, f, dummy, dummy, fg, ct)
        for j in range(7):
            rq[j] = u1[7 + j] - 2.0 * k1q[j]
            rw[j] = acc[j] - 2.0 * k1w[j]
        _wsolve(rq, rw, p, e, kk, gh, lev, dinv, sinv, bu, k2q, k2w)
        # the embedded estimate h/2 |k1 + k2| (the step against its first-order solution u + h k1)
        err = 0.0
        for j in range(7):
            err = max(err, abs(k1q[j] + k2q[j]) * _POSITION_SCALE, abs(k1w[j] + k2w[j]) * _RATE_SCALE)
        if err * half_h <= 1.0:
            for j in range(7):
                u[j] += h * (1.5 * k1q[j] + 0.5 * k2q[j])
                u[7 + j] += h * (1.5 * k1w[j] + 0.5 * k2w[j])
        else:  # (also a non-finite step: NaN compares false)
            _substeps(u, road, k, p, h, lev, acc, kk, cc, w, unew, ut, rz)
            redone += 1
    return redone


@njit(parallel=True, cache=True, error_model="numpy")
def _advance_batch(params, states, road, h, out, redone):
    n_out = out.shape[2]
    for d in prange(params.shape[0]):
        redone[d] += _advance_one(states[d], params[d], road, h, out[d], n_out)


class BatchStepper:
    """Integrates N designs in lock-step; live mode calls :meth:`advance` per chunk.

    Advancing in chunks gives bit-identical results to one long call: the per-step
    arithmetic is the same, only where the loop pauses differs.
    """

    def __init__(self, designs, vehicle: VehicleParams, strut: StrutGeometry, step_s: float, full: bool = False):
        self.params = pack_parameters(designs, vehicle, strut)
        self.step_s = float(step_s)
        self.full = bool(full)
        self.state = np.zeros((self.params.shape[0], N_STATE))
        self.sample = 0
        self.substepped = np.zeros(self.params.shape[0], dtype=np.int64)  # steps redone in sub-steps, per design

    @property
    def n_designs(self) -> int:
        return self.params.shape[0]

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
        states = self.state.copy()
        redone = np.zeros(self.n_designs, dtype=np.int64)
        _advance_batch(self.params, states, road, self.step_s, out, redone)
        bad = ~np.isfinite(states).all(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            finite = np.isfinite(out[rows[0]]).all(axis=1)  # sample j records state j: the first bad state
            first = int(np.argmin(finite)) if not finite.all() else m  # (m: the state after the chunk)
            raise SimulationError(tuple(rows.tolist()), (self.sample + max(first - 1, 0), self.sample + first))
        self.state = states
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
) -> RideSignals:
    """Simulate every design over one road from static equilibrium.

    ``road_m`` is (run.n_steps + 1, 4) wheel elevations on the integrator grid
    (see :mod:`hp_sim.road`).  Returns telemetry for samples 0..n_steps-1.  Output
    memory is N * n_steps * channels * 8 bytes: score large batches with
    :func:`hp_sim.metrics.evaluate_designs`, which works through them in groups.
    """
    road_m = np.asarray(road_m, dtype=float)
    n = run.n_steps
    if road_m.shape != (n + 1, 4):
        raise ValueError(f"road shape {road_m.shape}: expected ({n + 1}, 4) for {run.duration_s} s at {run.step_s} s")
    stepper = BatchStepper(designs, vehicle, strut, run.step_s, full=full)
    return RideSignals(np.arange(n) * run.step_s, stepper.advance(road_m, out))
