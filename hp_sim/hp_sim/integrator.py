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
    pack_parameters,
)
from .signals import N_ALL, N_METRIC, RideSignals

GAMMA = 1.0 - 1.0 / math.sqrt(2.0)


class SimulationError(RuntimeError):
    """The integration produced a non-finite state (never returned silently)."""


@njit(cache=True, error_model="numpy")
def _wsolve(rq, rw, p, e, kk, gh, kq, kw, lev, bu, dd):
    """Solve (I - gamma h J) [kq; kw] = [rq; rw] with the structured Jacobian J.

    e_i = gh c_i + gh^2 k_i (per strut), kk_i strut stiffness, gh = gamma*h.
    lev[i] = (1, ls_i, lt_i) small-angle body lever of strut i; bu, dd: work arrays (4,).
    """
    gh2 = gh * gh
    # b = M rw + gh * Kq rq, with Kq = -(B^T diag(kk) B + tyres)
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
        dd[i] = p[C_MU + i] + e[i] + gh2 * p[C_KT + i]
    # condensed 3x3 body system S kb = c
    s00 = p[P_MS]
    s11 = p[P_IP]
    s22 = p[P_IR]
    s01 = 0.0
    s02 = 0.0
    s12 = 0.0
    c0 = b0
    c1 = b1
    c2 = b2
    for i in range(4):
        ee = e[i] * (1.0 - e[i] / dd[i])
        l1 = lev[i, 1]
        l2 = lev[i, 2]
        s00 += ee
        s11 += ee * l1 * l1
        s22 += ee * l2 * l2
        s01 += ee * l1
        s02 += ee * l2
        s12 += ee * l1 * l2
        w = e[i] * bu[i] / dd[i]
        c0 += w
        c1 += w * l1
        c2 += w * l2
    # Cramer's rule on the symmetric positive definite 3x3
    m00 = s11 * s22 - s12 * s12
    m01 = s02 * s12 - s01 * s22
    m02 = s01 * s12 - s02 * s11
    det = s00 * m00 + s01 * m01 + s02 * m02
    m11 = s00 * s22 - s02 * s02
    m12 = s01 * s02 - s00 * s12
    m22 = s00 * s11 - s01 * s01
    kw[0] = (m00 * c0 + m01 * c1 + m02 * c2) / det
    kw[1] = (m01 * c0 + m11 * c1 + m12 * c2) / det
    kw[2] = (m02 * c0 + m12 * c1 + m22 * c2) / det
    for i in range(4):
        kw[3 + i] = (bu[i] + e[i] * (kw[0] + lev[i, 1] * kw[1] + lev[i, 2] * kw[2])) / dd[i]
    for j in range(7):
        kq[j] = rq[j] + gh * kw[j]


@njit(cache=True, error_model="numpy")
def _advance_one(u, p, road, h, out, n_out):
    """Advance one design len(road)-1 steps from state u (in place); record outputs."""
    gh = GAMMA * h
    lev = np.empty((4, 3))
    for i in range(4):
        lev[i, 0] = 1.0
        lev[i, 1] = p[C_LS + i]
        lev[i, 2] = p[C_LT + i]
    acc = np.empty(7)
    y = np.empty(4)
    v = np.empty(4)
    f = np.empty(4)
    kk = np.empty(4)
    cc = np.empty(4)
    fg = np.empty(4)
    ct = np.empty(4)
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
    dd = np.empty(4)
    a = -p[C_LS + 0]
    b = p[C_LS + 2]
    a2 = p[P_A2]
    for k in range(road.shape[0] - 1):
        # stage 1 at (u_k, z_k): also the recorded sample k
        evaluate(u, road[k], p, acc, y, v, f, kk, cc, fg, ct)
        o = out[k]
        st = math.sin(u[1])
        ctt = math.cos(u[1])
        ang = ctt * acc[1] - st * u[8] * u[8]  # d2/dt2 sin(theta)
        o[0] = acc[0]
        o[1] = acc[0] - a * ang
        o[2] = acc[0] + b * ang
        o[3] = u[1]
        o[4] = u[2]
        for i in range(4):
            o[5 + i] = y[i]
            o[9 + i] = p[C_KT + i] * (road[k, i] - u[3 + i])
            o[13 + i] = ct[i]
        if n_out > 17:
            o[17] = u[0]
            o[18] = u[7]
            o[19] = u[8]
            o[20] = u[9]
            for i in range(4):
                o[21 + i] = v[i]
                o[25 + i] = f[i] + p[C_SL + i]
                o[29 + i] = fg[i] / a2
        for i in range(4):
            e[i] = gh * cc[i] + gh * gh * kk[i]
        for j in range(7):
            rq[j] = u[7 + j]
            rw[j] = acc[j]
        _wsolve(rq, rw, p, e, kk, gh, k1q, k1w, lev, bu, dd)
        for j in range(7):
            u1[j] = u[j] + h * k1q[j]
            u1[7 + j] = u[7 + j] + h * k1w[j]
        # stage 2 at (u_k + h k1, z_{k+1})
        evaluate(u1, road[k + 1], p, acc, y, v, f, dummy, dummy, fg, ct)
        for j in range(7):
            rq[j] = u1[7 + j] - 2.0 * k1q[j]
            rw[j] = acc[j] - 2.0 * k1w[j]
        _wsolve(rq, rw, p, e, kk, gh, k2q, k2w, lev, bu, dd)
        for j in range(7):
            u[j] += h * (1.5 * k1q[j] + 0.5 * k2q[j])
            u[7 + j] += h * (1.5 * k1w[j] + 0.5 * k2w[j])


@njit(parallel=True, cache=True, error_model="numpy")
def _advance_batch(params, states, road, h, out):
    n_out = out.shape[2]
    for d in prange(params.shape[0]):
        _advance_one(states[d], params[d], road, h, out[d], n_out)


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

    @property
    def n_designs(self) -> int:
        return self.params.shape[0]

    def advance(self, road: np.ndarray) -> np.ndarray:
        """Step through road samples (m+1, 4) = z_k..z_{k+m}; return outputs (N, m, C).

        ``road[0]`` must be the road at the current sample.  The state is only updated
        when the whole chunk integrated to finite values.
        """
        road = np.ascontiguousarray(road, dtype=float)
        if road.ndim != 2 or road.shape[1] != 4 or road.shape[0] < 2:
            raise ValueError(f"road chunk shape {road.shape}: expected (m+1, 4) with m >= 1")
        if not np.isfinite(road).all():
            raise ValueError("road chunk contains non-finite elevations")
        m = road.shape[0] - 1
        out = np.empty((self.n_designs, m, N_ALL if self.full else N_METRIC))
        states = self.state.copy()
        _advance_batch(self.params, states, road, self.step_s, out)
        bad = ~np.isfinite(states).all(axis=1)
        if bad.any():
            raise SimulationError(
                f"non-finite state for design rows {np.flatnonzero(bad)[:10].tolist()} "
                f"between samples {self.sample} and {self.sample + m}"
            )
        self.state = states
        self.sample += m
        return out


def simulate(
    designs,
    road_m: np.ndarray,
    vehicle: VehicleParams,
    strut: StrutGeometry,
    run: RunConfig,
    full: bool = False,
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
    return RideSignals(np.arange(n) * run.step_s, stepper.advance(road_m))
