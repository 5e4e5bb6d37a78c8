"""The paper's strut-tuning problem: six variables, eq. 19 objective, eq. 20 constraints.

Variables (SI, paper Table 2 box): front and rear precharge pressure p_a (Pa), gas
volume V_a (m^3) and orifice diameter D_d (m), in the order of
:data:`hp_sim.config.SuspensionDesign.VECTOR_NAMES`.

Fitness of a design = eq. 19 objective J (0.5/0.3/0.2 against the baseline design on
the same road) when it meets every constraint; otherwise ``INFEASIBLE_OFFSET * (1 +
violation)``, far above any feasible J, so an infeasible design never ranks above a
feasible one and, among infeasible designs, the smaller violation ranks higher.
violation = sum of the constraint shortfalls (-margin where a margin is negative);
a topped-out strut (p_a >= p_b, never simulated) adds 1 + (p_a - p_b)/p_b.

The road is fixed for the whole run (common random numbers, model.md "Numerics").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hp_sim.config import TABLE2_BOUNDS, SuspensionDesign, TwinConfig
# The encoding itself lives in hp_sim (the simulator reports it in EvaluateBatch without
# depending on this package); fitness() below is the entry point everything calls.
from hp_sim.constraints import INFEASIBLE_OFFSET, constraint_violation, ranked_fitness, topped_out_fitness
from hp_sim.metrics import RideMetrics, evaluate_designs, objective
from hp_sim.model import topped_out, validate_designs
from hp_sim.road import RoadProfile, iso8608_road

BOUNDS_SI = np.array([TABLE2_BOUNDS[n.split(".")[1]] for n in SuspensionDesign.VECTOR_NAMES], dtype=float)

#: What the paper reports for KOA (population 20, 50 iterations), for comparison only.
PAPER_KOA = {
    "fitness": 0.4131,
    "converged_iteration": 26,
    "design": SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3]),
}

#: The paper's Table 3 (RMS before / after optimisation); corners FL, FR, RL, RR.
PAPER_TABLE3 = {
    "accel_cg_rms_m_s2": (0.63, 0.55),
    "deflection_rms_m": ((0.01, 0.013, 0.0126, 0.0128), (0.0056, 0.0053, 0.0054, 0.0051)),
    "wheel_load_rms_n": ((8850.0, 10498.0, 10179.0, 9294.0), (7715.0, 8753.0, 9557.0, 9000.0)),
}


def fitness(metrics: RideMetrics, baseline: RideMetrics) -> np.ndarray:
    """Ranked fitness of simulated runs: J when feasible, the infeasible encoding otherwise.

    The single place where metrics become a fitness: the library problem, the ROS
    optimiser (scoring published telemetry) and the log re-scoring all call it.
    """
    j = objective(metrics, baseline)
    feasible = np.asarray(metrics.feasible, dtype=bool) & np.isfinite(j)
    if np.any(j[feasible] >= INFEASIBLE_OFFSET):
        raise ValueError(f"objective J >= {INFEASIBLE_OFFSET:g} for a feasible design: the infeasible encoding no longer separates them")
    return ranked_fitness(j, metrics)


@dataclass(frozen=True)
class Assessment:
    """Everything known about a batch: fitness for all rows, metrics for the simulated ones."""

    fitness: np.ndarray
    simulated: np.ndarray  # bool (n,): False for topped-out designs
    metrics: RideMetrics | None  # rows of the simulated designs, in order
    objective: np.ndarray  # eq. 19 J (NaN where not simulated)


@dataclass(frozen=True)
class SuspensionProblem:
    """The six-variable problem on one fixed road; ``evaluate`` scores a batch in one call."""

    config: TwinConfig = field(default_factory=TwinConfig)
    road: RoadProfile | None = None
    name: str = "suspension"

    def __post_init__(self) -> None:
        c = self.config
        if self.road is None:
            object.__setattr__(self, "road", iso8608_road(c.road, c.vehicle, c.run))
        base = evaluate_designs(c.design, self.road.elevation_m, c.vehicle, c.strut, c.run)
        object.__setattr__(self, "_baseline", base)

    @property
    def names(self) -> tuple[str, ...]:
        return SuspensionDesign.VECTOR_NAMES

    @property
    def bounds(self) -> np.ndarray:
        return BOUNDS_SI.copy()

    @property
    def baseline_metrics(self) -> RideMetrics:
        return self._baseline  # type: ignore[attr-defined]

    def assess(self, X) -> Assessment:
        c = self.config
        x = validate_designs(X)
        top = topped_out(x, c.vehicle, c.strut).any(axis=1)
        fit = np.empty(x.shape[0])
        jay = np.full(x.shape[0], np.nan)
        metrics = None
        if (~top).any():
            metrics = evaluate_designs(x[~top], self.road.elevation_m, c.vehicle, c.strut, c.run)
            fit[~top] = fitness(metrics, self.baseline_metrics)
            jay[~top] = objective(metrics, self.baseline_metrics)
        if top.any():
            fit[top] = topped_out_fitness(x[top], c.vehicle, c.strut)
        return Assessment(fit, ~top, metrics, jay)

    def evaluate(self, X) -> np.ndarray:
        """Fitness (n,) of designs X (n, 6), SI."""
        return self.assess(X).fitness

    def describe(self, x) -> dict:
        """Presentation of one design: MPa, L, mm and the p_a V_a product (J)."""
        return describe_design(x)

    def report_extras(self, summary: dict) -> tuple[dict, str]:
        """Study add-on: our numbers beside the paper's (see :func:`paper_comparison`)."""
        return paper_comparison(self, summary)


def describe_design(x) -> dict:
    """Flat presentation of a design vector: MPa, L, mm and p_a V_a (J) per axle."""
    d = SuspensionDesign.from_vector(np.asarray(x, dtype=float).ravel())
    out = {}
    for axle in ("front", "rear"):
        s = getattr(d, axle)
        out[f"{axle}_charge_pressure_mpa"] = s.charge_pressure_pa / 1e6
        out[f"{axle}_gas_volume_l"] = s.gas_volume_m3 * 1e3
        out[f"{axle}_orifice_diameter_mm"] = s.orifice_diameter_m * 1e3
        out[f"{axle}_pa_va_product_j"] = s.charge_pressure_pa * s.gas_volume_m3
    return out


def paper_comparison(problem: SuspensionProblem, summary: dict) -> tuple[dict, str]:
    """Our study next to the paper's KOA result: the paper's design re-scored on our
    model and road, and eq. 19's arithmetic floor for the paper's own Table 3 ratios."""
    x_paper = np.array(PAPER_KOA["design"].to_vector())
    a = problem.assess(x_paper[None, :])
    # eq. 19 with Table 3's before/after values (deflections and loads pooled over corners)
    acc = PAPER_TABLE3["accel_cg_rms_m_s2"]
    defl = np.array(PAPER_TABLE3["deflection_rms_m"])
    load = np.array(PAPER_TABLE3["wheel_load_rms_n"])
    pooled = np.sqrt(np.mean(defl**2, axis=1)), np.sqrt(np.mean(load**2, axis=1))
    table3_j = 0.5 * acc[1] / acc[0] + 0.3 * pooled[0][1] / pooled[0][0] + 0.2 * pooled[1][1] / pooled[1][0]
    ours = {k: v["best"] for k, v in summary["algorithms"].items()}
    data = {
        "paper_koa_fitness": PAPER_KOA["fitness"],
        "paper_koa_converged_iteration": PAPER_KOA["converged_iteration"],
        "paper_koa_design": describe_design(x_paper),
        "paper_design_on_our_model": {
            "fitness": float(a.fitness[0]),
            "feasible": bool(a.metrics.feasible[0]),
        },
        "eq19_from_paper_table3": float(table3_j),
        "our_best_fitness": ours,
        "note": (
            "0.4131 cannot come from eq. 19 with the paper's Table 3: its acceleration term alone is "
            "0.5*0.55/0.63 = 0.437, and all of Table 3 gives the value in eq19_from_paper_table3."
        ),
    }
    lines = [
        "",
        "## Against the paper (KOA, population 20, 50 iterations)",
        "",
        "| | paper | ours |",
        "|---|---|---|",
        f"| best fitness (KOA) | {PAPER_KOA['fitness']} (iteration {PAPER_KOA['converged_iteration']}) | "
        f"{ours.get('koa', float('nan')):.4f} |",
        f"| the paper's design on our model and road | — | {data['paper_design_on_our_model']['fitness']:.4f} |",
        f"| eq. 19 recomputed from the paper's Table 3 | {table3_j:.4f} | — |",
        "",
        "Paper's KOA design: front 7 MPa / 2.85 L / 3 mm (p_a V_a = 19 950 J), "
        "rear 7.2 MPa / 2.31 L / 3.69 mm (16 632 J). " + data["note"],
    ]
    return data, "\n".join(lines) + "\n"


__all__ = [
    "INFEASIBLE_OFFSET",
    "BOUNDS_SI",
    "PAPER_KOA",
    "PAPER_TABLE3",
    "Assessment",
    "SuspensionProblem",
    "constraint_violation",
    "fitness",
    "describe_design",
    "paper_comparison",
]
