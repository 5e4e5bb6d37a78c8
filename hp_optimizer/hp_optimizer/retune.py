"""Re-tuning one truck's struts for its own roads and loads: a robust charge problem.

The paper tunes six strut variables for one road and one load. A truck in service is
re-tuned with what a maintainer can set with a charging kit, the **precharge pressure of
each strut**, keeping its gas volumes and orifices (identified, not changed in the field).
:class:`ChargeRetuneProblem` scores a charge vector (FL, FR, RL, RR) as the mean, over every
case (load case x road realisation), of :func:`hp_sim.scoring.evaluate_batch`'s fitness
(eq. 19 against the truck's current struts on that case, eq. 20 constraints); every design
sees the same cases (common random numbers). The roads are ISO 8608 realisations at the
truck's own estimated roughness G_q(n0) (:func:`hp_sim.road.road_at_roughness`), not the
paper's class C.

**Charges at 20 C.** A strut's precharge p_a is what a fitter sets with a charging kit, and
service manuals give it at 20 C (:data:`hp_sim.config.REFERENCE_TEMPERATURE_K`; at another
temperature T the same gas reads p_a T / 293.15 K). The problem's variables and its
recommendation are those charges at 20 C; the ride is scored at the gas temperature the struts
run at in service (``gas_temperature_k``, default 20 C), where each strut holds
p_a V_a T / 293.15 K. The truck's seal frictions (its design's) are in every simulation.

Cost: ``cases`` simulations per design. The problem runs at ``step_s`` (default 2 ms, twice
the paper's step): the L-stable ROS2 integrator's terms of eq. 19 at 2 ms differ from 1 ms on
the same road by under 0.7 % over a random Table 2 sample (tests/unit/test_optim_retune.py),
against the 6-17 % by which they move between 20 s road realisations; so the re-tune is
twice as cheap at no cost in what it can tell apart.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hp_sim.config import (
    CORNER_KEYS,
    ISO8608_GQ_M3,
    REFERENCE_TEMPERATURE_K,
    TABLE2_BOUNDS,
    ZERO_CELSIUS_K,
    ConfigError,
    CornerDesign,
    RunConfig,
    TwinConfig,
)
from hp_sim.constraints import INFEASIBLE_OFFSET
from hp_sim.metrics import RideMetrics, evaluate_designs
from hp_sim.model import seal_friction_of
from hp_sim.road import RoadProfile, road_at_roughness
from hp_sim.scoring import evaluate_batch

from .optimize import minimize

CHARGE_NAMES = tuple(f"{c}.charge_pressure_pa" for c in CORNER_KEYS)


@dataclass(frozen=True)
class LoadCase:
    """A load the truck carries in service: its sprung mass (body + payload) [kg]."""

    name: str
    sprung_mass_kg: float


@dataclass(frozen=True)
class Case:
    """One load case on one road realisation, with the truck's current struts' metrics."""

    load: LoadCase
    road_seed: int
    config: TwinConfig
    road: RoadProfile
    baseline: RideMetrics


@dataclass
class ChargeRetuneProblem:
    """Four charge pressures at 20 C of ``truck`` (its vehicle, strut geometry and current
    design) over ``load_cases`` x ``roads`` realisations at ``roughness_m3``, the gas at
    ``gas_temperature_k`` in service."""

    truck: TwinConfig
    roughness_m3: float
    load_cases: tuple[LoadCase, ...]
    roads: int = 5
    road_seed: int = 0
    step_s: float = 2.0e-3
    duration_s: float = 20.0
    warmup_s: float = 2.0
    gas_temperature_k: float = REFERENCE_TEMPERATURE_K
    cases: list[Case] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.load_cases:
            raise ConfigError("load_cases", self.load_cases, "at least one load case")
        if not 1 <= self.roads <= 100:
            raise ConfigError("roads", self.roads, "an integer in [1, 100]")
        lo, hi = ZERO_CELSIUS_K - 60.0, ZERO_CELSIUS_K + 150.0
        if not lo <= self.gas_temperature_k <= hi:
            raise ConfigError("gas_temperature_k", self.gas_temperature_k, f"a temperature in [{lo:g}, {hi:g}] K (-60 to 150 C)")
        self.friction = seal_friction_of(self.truck.design)[0]
        run = RunConfig(step_s=self.step_s, duration_s=self.duration_s, warmup_s=self.warmup_s)
        self.cases = []
        for load in self.load_cases:
            vehicle = dataclasses.replace(self.truck.vehicle, sprung_mass_kg=load.sprung_mass_kg)
            for r in range(self.roads):
                seed = self.road_seed + r
                cfg = dataclasses.replace(self.truck, vehicle=vehicle, run=run,
                                          road=dataclasses.replace(self.truck.road, road_seed=seed))
                road = road_at_roughness(cfg.road, vehicle, run, self.roughness_m3)
                base = evaluate_designs(self.in_service(np.asarray(self.truck.design.to_vector(), dtype=float)[None, :]),
                                        road.elevation_m, vehicle, cfg.strut, run, seal_friction_n=self.friction)
                self.cases.append(Case(load, seed, cfg, road, base))

    @property
    def names(self) -> tuple[str, ...]:
        return CHARGE_NAMES

    @property
    def bounds(self) -> np.ndarray:
        return np.array([TABLE2_BOUNDS["charge_pressure_pa"]] * 4, dtype=float)

    def designs(self, charges: Any) -> np.ndarray:
        """(n, 12) per-corner design rows: the truck's struts with the given charges at 20 C (n, 4)."""
        c = np.atleast_2d(np.asarray(charges, dtype=float))
        if c.shape[1] != 4:
            raise ValueError(f"charges shape {c.shape}: expected (n, 4), FL FR RL RR in Pa")
        rows = np.tile(np.asarray(self.truck.design.to_vector(), dtype=float), (c.shape[0], 1))
        rows[:, 0::3] = c  # CornerDesign.VECTOR_NAMES: (p_a, V_a, D_d) per corner
        return rows

    def in_service(self, rows: np.ndarray) -> np.ndarray:
        """Design rows with their charges at 20 C as they are in service: at the gas temperature."""
        out = np.array(rows, dtype=float)
        if self.gas_temperature_k != REFERENCE_TEMPERATURE_K:
            out[:, 0::3] *= self.gas_temperature_k / REFERENCE_TEMPERATURE_K
        return out

    def case_fitness(self, charges: Any) -> np.ndarray:
        """(cases, n) fitness of each design on each case."""
        rows = self.in_service(self.designs(charges))
        return np.stack([evaluate_batch(rows, case.road, case.config, case.baseline, seal_friction_n=self.friction).fitness
                         for case in self.cases])

    def evaluate(self, charges: Any) -> np.ndarray:
        """The robust fitness (n,): the mean over the cases (one infeasible case makes it large)."""
        return self.case_fitness(charges).mean(axis=0)

    def load_case_means(self, charges: Any) -> dict[str, np.ndarray]:
        """Mean fitness per load case, (n,) each: < 1 is better than the truck's current struts."""
        f = self.case_fitness(charges)
        return {load.name: f[[i for i, c in enumerate(self.cases) if c.load == load]].mean(axis=0)
                for load in self.load_cases}


@dataclass(frozen=True)
class RetuneResult:
    """The recommended charges (FL FR RL RR) [Pa], their robust fitness and per load case,
    the same for a reference design (e.g. the paper's single-road optimum), the budget used."""

    charges_pa: tuple[float, ...]
    fitness: float
    by_load_case: dict[str, float]
    reference: dict[str, Any]
    evaluations: int
    cases: int


def retune(problem: ChargeRetuneProblem, algorithm: str = "koa", budget: int = 1020, seed: int = 0,
           pop_size: int = 20, reference: CornerDesign | None = None) -> RetuneResult:
    """Run ``algorithm`` on ``problem`` (``budget`` designs, each scored on every case)."""
    result = minimize(problem.evaluate, problem.bounds, algorithm, budget=budget, seed=seed, pop_size=pop_size)
    best = np.asarray(result.x_best, dtype=float)[None, :]
    by_case = {k: float(v[0]) for k, v in problem.load_case_means(best).items()}
    ref: dict[str, Any] = {}
    if reference is not None:
        rows = problem.in_service(np.asarray(reference.to_vector(), dtype=float)[None, :])
        f = np.stack([evaluate_batch(rows, c.road, c.config, c.baseline, seal_friction_n=problem.friction).fitness
                      for c in problem.cases])[:, 0]
        ref = {"fitness": float(f.mean()), "by_load_case": {
            load.name: float(f[[i for i, c in enumerate(problem.cases) if c.load == load]].mean())
            for load in problem.load_cases}}
    return RetuneResult(tuple(float(v) for v in best[0]), float(result.f_best), by_case, ref,
                        int(result.evaluations), len(problem.cases))


# --------------------------------------------------------------------------- hp-retune

def _fitness_text(value: float) -> str:
    """A mean fitness, or why there is none: one case infeasible (eq. 20 violated or a strut
    topped out, e.g. a charge above the empty truck's static pressure)."""
    return f"{value:.4f}" if value < INFEASIBLE_OFFSET else "infeasible on a case"


def _report(result: RetuneResult, truck: TwinConfig, problem: ChargeRetuneProblem, budget: int) -> str:
    from hp_sim.config import CORNER_KEYS as CORNERS

    current = [s.charge_pressure_pa for s in truck.design.struts]
    service_c = problem.gas_temperature_k - ZERO_CELSIUS_K
    k = problem.gas_temperature_k / REFERENCE_TEMPERATURE_K
    lines = [
        "# Re-tune of the struts' charge pressures", "",
        "**The charge pressures are at 20 C**: what a fitter sets with a charging kit on a strut at 20 C. Charging at "
        "another temperature T, set p x (T + 273.15) / 293.15 (the same gas); the ride was scored with the gas at "
        f"{service_c:.1f} C in service, where a strut holds {k:.3f} x its 20 C charge.", "",
        f"{len(problem.cases)} cases ({', '.join(f'{c.name} {c.sprung_mass_kg:.0f} kg' for c in problem.load_cases)}; "
        f"{problem.roads} roads at G_q(n0) = {problem.roughness_m3:.4g} m^3), {budget} designs, step {problem.step_s:g} s.",
        "Fitness is eq. 19 against the truck's current struts on each case (1 = no change, lower is better), "
        "averaged over the cases.", "",
        f"| corner | current charge at 20 C [MPa] | recommended at 20 C [MPa] | in service at {service_c:.0f} C [MPa] |",
        "|---|---|---|---|",
        *(f"| {c.upper()} | {a / 1e6:.3f} | {b / 1e6:.3f} | {b * k / 1e6:.3f} |"
          for c, a, b in zip(CORNERS, current, result.charges_pa)),
        "", "| load case | recommended | the reference design |", "|---|---|---|",
        *(f"| {k} | {_fitness_text(v)} | {_fitness_text(result.reference['by_load_case'][k])} |"
          for k, v in result.by_load_case.items()),
        f"| all cases | {_fitness_text(result.fitness)} | {_fitness_text(result.reference['fitness'])} |", "",
        "The reference design is the paper's single-road optimum (KOA, class C, the paper's truck).",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``hp-retune``: re-tune a truck's charge pressures for its roads and loads."""
    import argparse
    import json
    import math
    import sys
    from pathlib import Path

    from hp_sim.config import ROAD_CLASSES, load_yaml, params_file_text

    from .problem import PAPER_KOA

    ap = argparse.ArgumentParser(prog="hp-retune", description=main.__doc__)
    ap.add_argument("--config", required=True, help="the truck as a TwinConfig YAML (hp-identify's identified_config.yaml)")
    rough = ap.add_mutually_exclusive_group(required=True)
    rough.add_argument("--roughness-m3", type=float, help="the haul road's G_q(n0) [m^3] (e.g. estimated from the truck)")
    rough.add_argument("--road-class", choices=ROAD_CLASSES, help="an ISO 8608 class instead")
    ap.add_argument("--empty-sprung-mass-kg", type=float, required=True,
                    help="sprung mass of the empty truck [kg]; the loaded case is the config's")
    ap.add_argument("--roads", type=int, default=5, help="road realisations per load case (default 5)")
    ap.add_argument("--budget", type=int, default=1020, help="designs evaluated (default 1020)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the algorithm (default 0)")
    ap.add_argument("--algorithm", default="koa", help="koa (default), ga, pso, gwo")
    ap.add_argument("--step-s", type=float, default=2.0e-3, help="integrator step of the re-tune (default 0.002)")
    ap.add_argument("--gas-temperature-c", type=float, default=20.0,
                    help="the struts' gas temperature in service, where the ride is scored (default 20); the "
                         "recommended charges are at 20 C whatever it is")
    ap.add_argument("--out", required=True, type=Path, help="folder for retune.json, retune.md, retuned.yaml")
    args = ap.parse_args(argv)
    try:
        truck = load_yaml(args.config)
        roughness = args.roughness_m3 if args.roughness_m3 is not None else ISO8608_GQ_M3[args.road_class]
        loaded = truck.vehicle.sprung_mass_kg
        if args.empty_sprung_mass_kg > loaded:
            raise ConfigError("--empty-sprung-mass-kg", args.empty_sprung_mass_kg,
                              f"at most the loaded truck's sprung mass, vehicle.sprung_mass_kg = {loaded:g} kg in "
                              f"--config {args.config}")
        loads = (LoadCase("loaded", loaded), LoadCase("empty", args.empty_sprung_mass_kg))
        if args.out.exists() and any(args.out.iterdir()):
            raise ConfigError("--out", str(args.out), "a new or empty folder")
        if not (math.isfinite(args.gas_temperature_c) and -60.0 <= args.gas_temperature_c <= 150.0):
            raise ConfigError("--gas-temperature-c", args.gas_temperature_c, "a temperature in [-60, 150] C")
        problem = ChargeRetuneProblem(truck, roughness, loads, roads=args.roads, step_s=args.step_s,
                                      gas_temperature_k=ZERO_CELSIUS_K + args.gas_temperature_c)
        result = retune(problem, args.algorithm, budget=args.budget, seed=args.seed,
                        reference=PAPER_KOA["design"].corners())
    except (ValueError, OSError) as err:  # ConfigError is a ValueError
        print(f"hp-retune: error: {err}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    summary = dataclasses.asdict(result) | {"charges_at_temperature_c": REFERENCE_TEMPERATURE_K - ZERO_CELSIUS_K,
                                            "gas_temperature_in_service_c": args.gas_temperature_c}
    (args.out / "retune.json").write_text(json.dumps(summary, indent=2) + "\n")
    (args.out / "retune.md").write_text(_report(result, truck, problem, args.budget))
    design = CornerDesign.from_vector(problem.designs([result.charges_pa])[0])
    (args.out / "retuned.yaml").write_text(params_file_text(
        design, {"config": str(Path(args.config).resolve())},
        comment="Re-tuned charges by hp-retune (charge pressures at 20 C).\n"
                "Use: ros2_ws/hp-twin run hp_ros simulator --ros-args --params-file retuned.yaml"))
    print(f"hp-retune: recommended charges at 20 C (set with a charging kit at 20 C) FL FR RL RR "
          f"{', '.join(f'{c / 1e6:.3f}' for c in result.charges_pa)} MPa; fitness {_fitness_text(result.fitness)} "
          f"({', '.join(f'{k} {_fitness_text(v)}' for k, v in result.by_load_case.items())}); the paper's single-road "
          f"optimum: {_fitness_text(result.reference['fitness'])}; wrote {args.out}")
    return 0
