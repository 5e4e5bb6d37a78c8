"""Benchmark: the re-tune budget (2 load cases x 5 roads x 1 020 designs = 10 200 runs of
20 s) against bench_sim's figure (1 020 designs on one 20 s road at 1 ms), in the same run.

    python tests/benchmarks/bench_retune.py [--budget 1020] [--roads 5] [--with-1ms]

The re-tune runs at its default 2 ms step (see hp_optimizer.retune); ``--with-1ms`` also
times it at the paper's 1 ms step.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hp_optimizer.problem import PAPER_KOA
from hp_optimizer.retune import ChargeRetuneProblem, LoadCase, RetuneResult, retune
from hp_sim.config import ISO8608_GQ_M3, RoadConfig, RunConfig, StrutGeometry, TwinConfig, VehicleParams
from hp_sim.metrics import evaluate_designs
from hp_sim.road import iso8608_road


def sim_figure(designs: int) -> float:
    """bench_sim's measurement: ``designs`` random Table 2 designs, one 20 s class C road, 1 ms."""
    vehicle, strut, run = VehicleParams(), StrutGeometry(), RunConfig()
    road = iso8608_road(RoadConfig(), vehicle, run).elevation_m
    lo, hi = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2), np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
    x = lo + (hi - lo) * np.random.default_rng(0).random((designs, 6))
    evaluate_designs(x[:2], road, vehicle, strut, run)  # compile
    t0 = time.perf_counter()
    evaluate_designs(x, road, vehicle, strut, run)
    return time.perf_counter() - t0


def retune_figure(budget: int, roads: int, step_s: float) -> tuple[float, RetuneResult]:
    truck = TwinConfig.default()
    loads = (LoadCase("loaded", truck.vehicle.sprung_mass_kg), LoadCase("empty", 0.6 * truck.vehicle.sprung_mass_kg))
    t0 = time.perf_counter()
    problem = ChargeRetuneProblem(truck, 1.5 * ISO8608_GQ_M3["C"], loads, roads=roads, step_s=step_s)
    result = retune(problem, budget=budget, reference=PAPER_KOA["design"].corners())
    return time.perf_counter() - t0, result


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget", type=int, default=1020)
    ap.add_argument("--roads", type=int, default=5)
    ap.add_argument("--with-1ms", action="store_true", help="also time the re-tune at the paper's 1 ms step")
    args = ap.parse_args(argv)
    base = sim_figure(args.budget)
    print(f"bench_sim figure: {args.budget} designs x 20 s at 1 ms: {base:.2f} s "
          f"(x {2 * args.roads} cases = {2 * args.roads * base:.1f} s by simulation alone)")
    steps = (2e-3, 1e-3) if args.with_1ms else (2e-3,)
    for step in steps:
        wall, result = retune_figure(args.budget, args.roads, step)
        runs = result.evaluations * result.cases
        print(f"re-tune at {step * 1e3:g} ms: {runs} runs of 20 s ({result.cases} cases x "
              f"{result.evaluations} designs) in {wall:.1f} s (target 30 s; {wall / base:.2f} x the bench_sim "
              f"figure); recommended FL FR RL RR "
              f"{', '.join(f'{c / 1e6:.3f}' for c in result.charges_pa)} MPa, fitness {result.fitness:.4f}, "
              f"by load {result.by_load_case}; the paper's single-road optimum: {result.reference}")


if __name__ == "__main__":
    main()
