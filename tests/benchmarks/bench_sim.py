"""Benchmark: the paper's KOA budget (1 020 designs) on one 20 s class C road.

Prints designs per second and simulated seconds per wall second for the batch ROS2
integrator at its default step, and, side by side in the same run, scipy's solve_ivp
(RK45, rtol 1e-6) on the same right-hand side for a few designs, with the relative
RMS-metric differences between the two.

    python tests/benchmarks/bench_sim.py [--designs 1020] [--ivp-designs 3] [--threads N]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from scipy.integrate import solve_ivp

from hp_sim.config import RoadConfig, RunConfig, StrutGeometry, VehicleParams
from hp_sim.integrator import telemetry_at
from hp_sim.metrics import evaluate_designs, ride_metrics
from hp_sim.model import N_STATE, pack_parameters, rhs
from hp_sim.road import iso8608_road
from hp_sim.signals import N_METRIC, RideSignals

LO = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2)
HI = np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
KEYS = ("accel_cg_rms_m_s2", "deflection_rms_pooled_m", "wheel_load_rms_pooled_n", "accel_cg_wk_rms_m_s2")


def ivp_metrics(x, road, vehicle, strut, run):
    """RK45 on the same model; the road is piecewise linear between grid samples."""
    p = pack_parameters(x, vehicle, strut)[0]
    t_grid = np.arange(run.n_steps + 1) * run.step_s

    def f(t, u):
        k = min(int(t / run.step_s), run.n_steps - 1)
        s = t / run.step_s - k
        return rhs(u, (1 - s) * road[k] + s * road[k + 1], p)

    t0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, t_grid[-1]), np.zeros(N_STATE), method="RK45", rtol=1e-6, atol=1e-9, t_eval=t_grid[:-1])
    wall = time.perf_counter() - t0
    tele = telemetry_at(np.ascontiguousarray(sol.y.T), road[:-1], p, N_METRIC)
    sig = RideSignals(t_grid[:-1], tele[None])
    return ride_metrics(sig, vehicle, strut, run), wall, sol.nfev


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", type=int, default=1020)
    ap.add_argument("--ivp-designs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    vehicle, strut, run = VehicleParams.preset(args.preset), StrutGeometry(), RunConfig()
    road = iso8608_road(RoadConfig(), vehicle, run).elevation_m
    x = LO + (HI - LO) * np.random.default_rng(0).random((args.designs, 6))

    evaluate_designs(x[:2], road[:101], vehicle, strut, RunConfig(duration_s=0.1, warmup_s=0.0))  # JIT warm-up
    t0 = time.perf_counter()
    m = evaluate_designs(x, road, vehicle, strut, run)
    wall = time.perf_counter() - t0
    print(f"batch ROS2, step {run.step_s * 1e3:g} ms, {args.threads} threads, preset {args.preset}")
    print(f"  {args.designs} designs x {run.duration_s:g} s in {wall:.2f} s wall: "
          f"{args.designs / wall:.1f} designs/s, {args.designs * run.duration_s / wall:.0f} simulated s per wall s")

    ivp_wall = 0.0
    print(f"solve_ivp RK45 rtol 1e-6 on the same model, {args.ivp_designs} designs:")
    for i in range(args.ivp_designs):
        mi, w, nfev = ivp_metrics(x[i], road, vehicle, strut, run)
        ivp_wall += w
        diffs = ", ".join(f"{k} {abs(getattr(m, k)[i] / getattr(mi, k)[0] - 1):.2e}" for k in KEYS)
        print(f"  design {i}: {w:.1f} s wall, {nfev} RHS calls; rel. diff {diffs}")
    if not args.ivp_designs:
        return
    per_ivp = ivp_wall / args.ivp_designs
    print(f"  {run.duration_s / per_ivp:.1f} simulated s per wall s; batch speed-up x{per_ivp / (wall / args.designs):.0f}")


if __name__ == "__main__":
    main()
