"""Benchmark: the paper's KOA budget (1 020 designs) on one 20 s class C road.

Prints designs per second and simulated seconds per wall second for the batch ROS2
integrator at its default step, and, side by side in the same run, scipy's solve_ivp
(RK45, rtol 1e-6) on the same right-hand side for a few designs, with the relative
RMS-metric differences between the two.

``--against COMMIT`` also times the hp_sim of that commit (``git archive`` of hp_sim/ into a
temporary folder), each kernel in its own process, alternately (``--runs`` times each), and
prints min/median/max wall times, the ratio, and the accuracy table: the largest relative
difference of every metric between the two kernels on 100 designs spanning Table 2 (its 64
corners, its centre, 35 random designs; paper and realistic presets, class C, 20 s), on class
E (stop contacts, 6 s) and on the class H hard stop impacts at 100 m/s (5 s, both presets).

    python tests/benchmarks/bench_sim.py [--designs 1020] [--ivp-designs 3] [--threads N]
    python tests/benchmarks/bench_sim.py --against HEAD~3 [--runs 3] [--ivp-designs 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np

LO = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2)
HI = np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
KEYS = ("accel_cg_rms_m_s2", "deflection_rms_pooled_m", "wheel_load_rms_pooled_n", "accel_cg_wk_rms_m_s2")
REPO = Path(__file__).resolve().parents[2]


def ivp_metrics(x, road, vehicle, strut, run):
    """RK45 on the same model; the road is piecewise linear between grid samples."""
    from scipy.integrate import solve_ivp

    from hp_sim.integrator import telemetry_at
    from hp_sim.metrics import ride_metrics
    from hp_sim.model import N_STATE, pack_parameters, rhs
    from hp_sim.signals import N_METRIC, RideSignals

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


def study_designs(n: int) -> np.ndarray:
    return LO + (HI - LO) * np.random.default_rng(0).random((n, 6))


def time_batch(designs: int, threads: int, preset: str = "paper") -> float:
    """Wall time of evaluate_designs on ``designs`` random Table 2 designs (after a warm-up call)."""
    from hp_sim.config import RoadConfig, RunConfig, StrutGeometry, VehicleParams
    from hp_sim.metrics import evaluate_designs
    from hp_sim.road import iso8608_road

    numba.set_num_threads(threads)
    vehicle, strut, run = VehicleParams.preset(preset), StrutGeometry(), RunConfig()
    road = iso8608_road(RoadConfig(), vehicle, run).elevation_m
    x = study_designs(designs)
    evaluate_designs(x[:2], road[:101], vehicle, strut, RunConfig(duration_s=0.1, warmup_s=0.0))  # JIT warm-up
    t0 = time.perf_counter()
    evaluate_designs(x, road, vehicle, strut, run)
    return time.perf_counter() - t0


def accuracy_cases() -> dict[str, np.ndarray]:
    """Every metric of the accuracy cases (see the module docstring), flattened by name."""
    from hp_sim.config import RoadConfig, RunConfig, StrutGeometry, SuspensionDesign, VehicleParams
    from hp_sim.integrator import BatchStepper
    from hp_sim.metrics import evaluate_designs, ride_metrics
    from hp_sim.road import iso8608_road
    from hp_sim.signals import RideSignals

    corners = np.array(list(itertools.product([0.0, 1.0], repeat=6)))
    x = np.vstack([LO + (HI - LO) * corners, 0.5 * (LO + HI), LO + (HI - LO) * np.random.default_rng(0).random((35, 6))])
    geom, out = StrutGeometry(), {}

    def keep(case, m):
        for f in dataclasses.fields(m):
            out[f"{case}.{f.name}"] = np.asarray(getattr(m, f.name), dtype=float)

    for preset in ("paper", "realistic"):
        vehicle, run = VehicleParams.preset(preset), RunConfig()
        keep(f"Table 2 box, {preset}, class C 20 s", evaluate_designs(
            x, iso8608_road(RoadConfig(), vehicle, run).elevation_m, vehicle, geom, run))
    vehicle, run = VehicleParams.preset("paper"), RunConfig(duration_s=6.0, warmup_s=1.0)
    keep("Table 2 box, paper, class E 6 s (stops)", evaluate_designs(
        x, iso8608_road(RoadConfig(road_class="E", road_seed=2), vehicle, run).elevation_m, vehicle, geom, run))
    for preset in ("paper", "realistic"):
        vehicle, run = VehicleParams.preset(preset), RunConfig(duration_s=5.0, warmup_s=1.0)
        road = iso8608_road(RoadConfig(road_class="H", speed_m_s=100.0), vehicle, run).elevation_m
        stepper = BatchStepper(SuspensionDesign(), vehicle, geom, run.step_s)
        sig = RideSignals(np.arange(run.n_steps) * run.step_s, stepper.advance(road))
        keep(f"class H 100 m/s, {preset} 5 s (sub-steps)", ride_metrics(sig, vehicle, geom, run))
    return out


def _worker(args) -> None:
    if args.worker == "time":
        print(json.dumps({"wall_s": time_batch(args.designs, args.threads, args.preset)}))
    else:
        cases: dict[str, Any] = accuracy_cases()
        np.savez(args.out, **cases)


def _run_worker(hp_sim_dir: Path | None, *extra: str) -> str:
    env = dict(os.environ)
    if hp_sim_dir is not None:
        env["PYTHONPATH"] = f"{hp_sim_dir}{os.pathsep}{env.get('PYTHONPATH', '')}"
    cmd = [sys.executable, str(Path(__file__).resolve()), *extra]
    return subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir()).stdout


def _stats(xs: list[float]) -> str:
    return f"min {min(xs):6.2f}  median {float(np.median(xs)):6.2f}  max {max(xs):6.2f} s"


def against(args) -> None:
    """Time this tree's kernel and the one of ``args.against`` alternately; the accuracy table."""
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", args.against], check=True,
                         capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", sha, "hp_sim"], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        base_dir = Path(tmp) / "hp_sim"
        kernels = {"this tree": None, sha: base_dir}
        common = ["--designs", str(args.designs), "--threads", str(args.threads), "--preset", args.preset]
        for where in kernels.values():  # compile both (numba's cache beside each source) before timing
            _run_worker(where, "--worker", "time", "--designs", "2", "--threads", str(args.threads))
        walls: dict[str, list[float]] = {name: [] for name in kernels}
        for r in range(args.runs):
            for name, where in kernels.items():
                wall = json.loads(_run_worker(where, "--worker", "time", *common))["wall_s"]
                walls[name].append(wall)
                print(f"  run {r + 1}: {name:>9s} {wall:6.2f} s", flush=True)
        print(f"{args.designs} designs x 20 s, {args.threads} threads, preset {args.preset}, {args.runs} alternating runs:")
        for name in kernels:
            print(f"  {name:>9s}: {_stats(walls[name])}")
        ratio = float(np.median(walls["this tree"])) / float(np.median(walls[sha]))
        pairs = ", ".join(f"{a / b:.3f}" for a, b in zip(walls["this tree"], walls[sha]))
        print(f"  ratio this tree / {sha} (medians): {ratio:.3f} (x {1 / ratio:.2f} faster); per run pair: {pairs}")
        if args.no_accuracy:
            return
        files = {name: Path(tmp) / f"accuracy-{i}.npz" for i, name in enumerate(kernels)}
        for name, where in kernels.items():
            _run_worker(where, "--worker", "accuracy", "--out", str(files[name]))
        new, old = np.load(files["this tree"]), np.load(files[sha])
        print(f"accuracy: largest relative difference of each metric, this tree against {sha}")
        worst = 0.0
        case_of = list(dict.fromkeys(k.split(".")[0] for k in new.files))
        for case in case_of:
            print(f"  {case}:")
            for key in (k for k in new.files if k.split(".")[0] == case):
                a, b = new[key], old[key]
                with np.errstate(divide="ignore", invalid="ignore"):
                    rel = np.where(a == b, 0.0, np.abs(a - b) / np.maximum(np.abs(b), 1e-300))
                d = float(np.nan_to_num(rel, nan=np.inf).max()) if rel.size else 0.0
                worst = max(worst, d)
                print(f"    {key.split('.', 1)[1]:28s} {d:.2e}")
        print(f"  largest over every metric and case: {worst:.2e} (bound 5e-4)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", type=int, default=1020)
    ap.add_argument("--ivp-designs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--against", metavar="COMMIT", help="also time the hp_sim of COMMIT, alternately, and compare metrics")
    ap.add_argument("--runs", type=int, default=3, help="alternating runs of each kernel with --against")
    ap.add_argument("--no-accuracy", action="store_true", help="with --against: timing only")
    ap.add_argument("--worker", choices=("time", "accuracy"), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        _worker(args)
        return
    if args.against:
        against(args)
    else:
        from hp_sim.config import RunConfig

        run = RunConfig()
        wall = time_batch(args.designs, args.threads, args.preset)
        print(f"batch ROS2, step {run.step_s * 1e3:g} ms, {args.threads} threads, preset {args.preset}")
        print(f"  {args.designs} designs x {run.duration_s:g} s in {wall:.2f} s wall: "
              f"{args.designs / wall:.1f} designs/s, {args.designs * run.duration_s / wall:.0f} simulated s per wall s")
    if not args.ivp_designs:
        return
    from hp_sim.config import RoadConfig, RunConfig, StrutGeometry, VehicleParams
    from hp_sim.metrics import evaluate_designs
    from hp_sim.road import iso8608_road

    vehicle, strut, run = VehicleParams.preset(args.preset), StrutGeometry(), RunConfig()
    road = iso8608_road(RoadConfig(), vehicle, run).elevation_m
    x = study_designs(args.ivp_designs)
    m = evaluate_designs(x, road, vehicle, strut, run)
    print(f"solve_ivp RK45 rtol 1e-6 on the same model, {args.ivp_designs} designs:")
    for i in range(args.ivp_designs):
        mi, w, nfev = ivp_metrics(x[i], road, vehicle, strut, run)
        diffs = ", ".join(f"{k} {abs(getattr(m, k)[i] / getattr(mi, k)[0] - 1):.2e}" for k in KEYS)
        print(f"  design {i}: {w:.1f} s wall, {nfev} RHS calls, {run.duration_s / w:.1f} simulated s per wall s; "
              f"rel. diff {diffs}")


if __name__ == "__main__":
    main()
