"""Output-error fit of the whole twin to a log when the road under the wheels is known.

The twin (hp_sim's 7-DOF model, 1 ms steps, from static equilibrium at the road's time 0 = the
log's origin) is driven by the measured road; its gas pressures, strokes, body specific
force and roll and pitch rates are compared with the log's at every valid sample after ``settle_s``. Unknowns: p_a V_a
and D_d of each corner (eight, in logarithms), the vehicle as identified (sprung mass and CG
from the static loads; ``static_loads_n``: the struts run about the identified corner loads,
not the nominal split; ``seal_friction_n``: the struts' seal friction, held). The measured
strokes are from each strut's static point (the caller takes a calibration offset off). Each
channel is weighted by the inverse of its residual RMS; the pressure and stroke residuals are
about their means (the static levels come from the strut level, whose small error would
otherwise be a constant the dynamics are bent to). With the static loads given, once the fit
has converged the twin's mean pressure of each corner against the measured one places its
static pressure again (the twin rectifies the ride as the truck does: its mean pressure is
its static pressure plus what the ride adds), the loads are set to it and Levenberg-Marquardt
runs once more (``static_pressure_pa``, ``stroke_level_m``: what it found).

Two stages: the project's own optimiser (KOA by default, through hp_optimizer's ask/tell) over
a box around the road-free estimates on the first ``global_window_s`` of the log, then
Levenberg-Marquardt on the whole log with a finite-difference Jacobian whose nine designs run
as one batch of the integrator. The covariance is the Newey-West sandwich of the final
Jacobian (as in :mod:`hp_ident.fits`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hp_optimizer.optimize import make_optimizer
from hp_sim.config import ConfigError, StrutGeometry, VehicleParams
from hp_sim.integrator import BatchStepper, SimulationError
from hp_sim.signals import ALL_CHANNELS

from .fits import Estimate

__all__ = ["OutputErrorFit", "TwinOutputs", "fit_output_error", "CHANNELS"]

#: Compared channels: gas pressure x4, stroke x4, body specific force, roll and pitch rate.
CHANNELS = ("pressure_fl", "pressure_fr", "pressure_rl", "pressure_rr", "stroke_fl", "stroke_fr", "stroke_rl", "stroke_rr",
            "accel_z", "roll_rate", "pitch_rate")
_SIM = [ALL_CHANNELS.index(f"gas_pressure_{c}_pa") for c in ("fl", "fr", "rl", "rr")] + \
       [ALL_CHANNELS.index(f"deflection_{c}_m") for c in ("fl", "fr", "rl", "rr")] + \
       [ALL_CHANNELS.index(name) for name in ("accel_cg_m_s2", "roll_rate_rad_s", "pitch_rate_rad_s", "roll_rad", "pitch_rad")]
_N = len(CHANNELS)
_LEVELS = 8  # the pressure and stroke channels, whose static level is taken out of the residual


class TwinOutputs:
    """The twin's compared channels at given times for many designs of (p_a V_a, D_d) per corner."""

    def __init__(self, vehicle: VehicleParams, strut: StrutGeometry, road_z: np.ndarray, step_s: float,
                 times_s: np.ndarray, gas_volume_m3: np.ndarray, static_loads_n: np.ndarray | None = None,
                 seal_friction_n: np.ndarray | None = None) -> None:
        self.vehicle, self.strut, self.step = vehicle, strut, step_s
        self.static_loads_n, self.seal_friction_n = static_loads_n, seal_friction_n
        pos = times_s / step_s
        self.j0 = np.floor(pos + 1e-9).astype(int)
        self.frac = np.clip(pos - self.j0, 0.0, 1.0)
        self.n_steps = int(self.j0.max()) + 2
        if road_z.shape[0] < self.n_steps + 1:
            raise ValueError(f"the road covers {(road_z.shape[0] - 1) * step_s:.3f} s, the log "
                             f"{times_s.max():.3f} s: the road must cover the whole log")
        self.road = np.ascontiguousarray(road_z[: self.n_steps + 1])
        self.va = gas_volume_m3
        self.calls = 0

    def designs(self, pv: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(N, 12) per-corner designs with p_a = p_a V_a / V_a (V_a as configured)."""
        pv, d = np.atleast_2d(pv), np.atleast_2d(d)
        x = np.empty((pv.shape[0], 12))
        x[:, 0::3] = pv / self.va[None, :]
        x[:, 1::3] = self.va[None, :]
        x[:, 2::3] = d
        return x

    def __call__(self, pv: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(N, n, 11) channels at the times: what the body's sensors read (REP-103 body frame: the
        specific force includes g and the attitude, the pitch rate the roll's cosine)."""
        stepper = BatchStepper(self.designs(pv, d), self.vehicle, self.strut, self.step, full=True,
                               static_loads_n=self.static_loads_n, seal_friction_n=self.seal_friction_n)
        n = stepper.n_designs
        out = np.empty((n, self.n_steps, len(_SIM)))
        chunk = 2000
        for a in range(0, self.n_steps, chunk):
            b = min(a + chunk, self.n_steps)
            o = stepper.advance(self.road[a : b + 1])
            out[:, a:b] = o[:, :, _SIM]
        roll, pitch = out[:, :, 11], out[:, :, 12]
        out[:, :, 8] = np.cos(roll) * np.cos(pitch) * (out[:, :, 8] + self.vehicle.gravity_m_s2)
        out[:, :, 10] *= np.cos(roll)
        out = out[:, :, :_N]
        self.calls += n
        f = self.frac[None, :, None]
        return (1.0 - f) * out[:, self.j0] + f * out[:, np.minimum(self.j0 + 1, self.n_steps - 1)]


@dataclass(frozen=True)
class OutputErrorFit:
    charge_pv_j: tuple[Estimate, ...]
    orifice_m: tuple[Estimate, ...]
    rms: dict[str, float]
    sigma: dict[str, float]
    n_samples: int
    evaluations: int
    global_algorithm: str
    global_best: list[float]
    iterations: int
    elapsed_s: float
    times_s: np.ndarray
    measured: np.ndarray
    modelled: np.ndarray
    #: with the identified static loads given: each corner's static pressure [Pa] and the level
    #: offset of its measured stroke [m] as the twin's mean levels place them (see the module doc)
    static_pressure_pa: tuple[float, ...] | None = None
    stroke_level_m: tuple[float, ...] | None = None


def fit_output_error(times_s: np.ndarray, measured: np.ndarray, ok: np.ndarray, road_z: np.ndarray, vehicle: VehicleParams,
                     strut: StrutGeometry, gas_volume_m3: np.ndarray, pv0: np.ndarray, d0: np.ndarray, *,
                     algorithm: str = "koa", budget: int = 240, pop_size: int = 16, seed: int = 0, settle_s: float = 2.0,
                     global_window_s: float = 20.0, lag: int = 50, max_iterations: int = 20,
                     static_loads_n: np.ndarray | None = None, seal_friction_n: np.ndarray | None = None) -> OutputErrorFit:
    """See the module docstring. ``measured`` (n, 11) in :data:`CHANNELS` order on ``times_s``; ``ok`` mask."""
    t_start = time.perf_counter()
    use = ok & (times_s >= settle_s) & np.isfinite(measured).all(axis=1)
    if np.count_nonzero(use) < 200:
        raise ValueError(f"{np.count_nonzero(use)} valid samples after the {settle_s:g} s settling time (need 200)")
    t, y = times_s[use], measured[use]
    twin = TwinOutputs(vehicle, strut, road_z, 1.0e-3, t, gas_volume_m3, static_loads_n, seal_friction_n)
    theta0 = np.concatenate([np.log(pv0), np.log(d0)])
    sigma = np.empty(_N)
    sigma[:] = np.std(y, axis=0) * 0.1 + 1e-12

    def resid(theta: np.ndarray, model: TwinOutputs, meas: np.ndarray) -> np.ndarray:
        th = np.atleast_2d(theta)
        out = model(np.exp(th[:, :4]), np.exp(th[:, 4:]))
        r = out - meas[None]
        # the static levels (each corner's static pressure and static point) are the strut level's:
        # their errors are a constant the twin's dynamics are not fitted to
        r[:, :, :_LEVELS] -= r[:, :, :_LEVELS].mean(axis=1, keepdims=True)
        return r / sigma[None, None, :]

    # ---- global stage: the project's optimiser on the first global_window_s
    short = t <= settle_s + global_window_s
    twin_short = TwinOutputs(vehicle, strut, road_z, 1.0e-3, t[short], gas_volume_m3, static_loads_n, seal_friction_n)
    r0 = resid(theta0, twin_short, y[short])[0]
    sigma *= np.sqrt(np.mean(r0**2, axis=0))  # first weights: each channel's RMS at the road-free start
    lo = np.concatenate([np.log(pv0 * 0.75), np.log(d0 * 0.6)])
    hi = np.concatenate([np.log(pv0 * 1.3), np.log(d0 * 1.6)])
    opt = make_optimizer(algorithm, np.stack([lo, hi], axis=1), pop_size=pop_size, budget=budget, seed=seed)
    best_f, best_x = math.inf, theta0.copy()
    f0 = float(np.mean(resid(theta0, twin_short, y[short])[0] ** 2))
    if f0 < best_f:
        best_f, best_x = f0, theta0.copy()
    while not opt.done:
        X = opt.ask()
        try:
            f = np.mean(resid(X, twin_short, y[short]) ** 2, axis=(1, 2))
        except (SimulationError, ConfigError):  # a batch the integrator cannot run: worst fitness
            f = np.full(X.shape[0], np.inf)
        opt.tell(f)
        k = int(np.argmin(f))
        if f[k] < best_f:
            best_f, best_x = float(f[k]), X[k].copy()
    global_best = best_x.copy()
    # ---- local stage: Levenberg-Marquardt on the whole log (twice with the static loads given)
    theta = best_x
    r = resid(theta, twin, y)[0]
    sigma *= np.sqrt(np.mean(r**2, axis=0))
    h = 1e-5
    iterations = 0
    theta, iterations = _levenberg_marquardt(theta, twin, y, resid, h, max_iterations)
    pb_placed: tuple[float, ...] | None = None
    y_level: tuple[float, ...] | None = None
    if static_loads_n is not None:
        est0 = np.exp(theta)
        level = (twin(est0[None, :4], est0[None, 4:])[0] - y)[:, :_LEVELS].mean(axis=0)
        area = strut.piston_area_m2
        loads = np.asarray(static_loads_n, dtype=float) - level[:4] * area
        pb_placed = tuple(float(v) for v in loads / area)
        y_level = tuple(float(v) for v in level[4:8])
        calls = twin.calls
        twin = TwinOutputs(vehicle, strut, road_z, 1.0e-3, t, gas_volume_m3, loads, seal_friction_n)
        twin.calls = calls
        theta, more = _levenberg_marquardt(theta, twin, y, resid, h, max_iterations)
        iterations += more
    batch = np.repeat(theta[None], 9, axis=0)
    batch[1:] += h * np.eye(8)
    rr = resid(batch, twin, y)
    r = rr[0]
    J3 = (rr[1:] - r[None]) / h  # (8, n, channels)
    scores = np.einsum("knc,nc->nk", J3, r)  # per time sample
    bread = np.linalg.pinv(np.einsum("knc,mnc->km", J3, J3))
    meat = scores.T @ scores
    for lag_k in range(1, lag + 1):
        w = 1.0 - lag_k / (lag + 1.0)
        c = scores[lag_k:].T @ scores[:-lag_k]
        meat += w * (c + c.T)
    n_res = r.size
    cov = bread @ meat @ bread * (n_res / max(n_res - 8, 1))
    sd = np.sqrt(np.diag(cov))
    est = np.exp(theta)
    modelled = twin(est[None, :4], est[None, 4:])[0]
    modelled[:, :_LEVELS] -= (modelled[:, :_LEVELS] - y[:, :_LEVELS]).mean(axis=0)  # at the measured static levels
    rms = {ch: float(np.sqrt(np.mean((modelled[:, i] - y[:, i]) ** 2))) for i, ch in enumerate(CHANNELS)}
    return OutputErrorFit(
        tuple(Estimate(float(est[i]), float(est[i] * sd[i])) for i in range(4)),
        tuple(Estimate(float(est[4 + i]), float(est[4 + i] * sd[4 + i])) for i in range(4)),
        rms, {ch: float(sigma[i]) for i, ch in enumerate(CHANNELS)}, int(t.size), twin.calls + twin_short.calls,
        algorithm, [float(v) for v in np.exp(global_best)], iterations, time.perf_counter() - t_start, t, y, modelled,
        pb_placed, y_level)


def _levenberg_marquardt(theta: np.ndarray, twin: TwinOutputs, y: np.ndarray, resid: Any, h: float,
                         max_iterations: int) -> tuple[np.ndarray, int]:
    """Levenberg-Marquardt from ``theta`` with a forward-difference Jacobian (its nine designs
    one batch); (the solution, iterations)."""
    lam = 1e-3
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        batch = np.repeat(theta[None], 9, axis=0)
        batch[1:] += h * np.eye(8)
        rr = resid(batch, twin, y)
        r = rr[0]
        J = ((rr[1:] - r[None]) / h).reshape(8, -1).T  # (n * channels, 8)
        rv = r.ravel()
        cost = float(rv @ rv)
        A, g = J.T @ J, J.T @ rv
        improved = False
        for _ in range(8):
            step = -np.linalg.solve(A + lam * np.diag(np.diag(A)), g)
            cand = resid(theta + step, twin, y)[0].ravel()
            c2 = float(cand @ cand)
            if c2 < cost:
                theta, lam, improved = theta + step, lam / 3.0, True
                break
            lam *= 4.0
        if not improved or np.max(np.abs(step)) < 1e-7 or (cost - c2) < 1e-10 * cost:
            break
    return theta, iterations
