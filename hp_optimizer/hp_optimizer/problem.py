"""The paper's strut-tuning problem: six variables, eq. 19 objective, eq. 20 constraints.

Variables (SI, paper Table 2 box): front and rear precharge pressure p_a (Pa), gas
volume V_a (m^3) and orifice diameter D_d (m), in the order of
:data:`hp_sim.config.SuspensionDesign.VECTOR_NAMES`: the axle form, which the physics maps
onto the four struts axle-symmetrically (front -> FL and FR, rear -> RL and RR,
:meth:`hp_sim.config.SuspensionDesign.corners`), so a candidate scores exactly as its
twelve-variable per-corner equivalent would.  The fitness of a design is
:func:`hp_sim.scoring.fitness` (eq. 19 when feasible, a ranked infeasible encoding
otherwise); this module only fixes the problem: the box, the baseline and the one road.

The road is fixed for the whole run (common random numbers; see the model page, "Numerics").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hp_sim.config import CORNER_KEYS, TABLE2_BOUNDS, CornerDesign, SuspensionDesign, TwinConfig
from hp_sim.metrics import RideMetrics, evaluate_designs
from hp_sim.road import RoadProfile, iso8608_road
from hp_sim.scoring import Assessment, evaluate_batch

BOUNDS_SI = np.array([TABLE2_BOUNDS[n.split(".")[1]] for n in SuspensionDesign.VECTOR_NAMES], dtype=float)

#: What the paper reports for KOA (population 20, 50 iterations), for comparison only.
PAPER_KOA: dict[str, Any] = {
    "fitness": 0.4131,
    "converged_iteration": 26,
    "design": SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3]),
}

#: The paper's Table 3 (RMS before / after optimisation); corners FL, FR, RL, RR.
PAPER_TABLE3: dict[str, Any] = {
    "accel_cg_rms_m_s2": (0.63, 0.55),
    "deflection_rms_m": ((0.01, 0.013, 0.0126, 0.0128), (0.0056, 0.0053, 0.0054, 0.0051)),
    "wheel_load_rms_n": ((8850.0, 10498.0, 10179.0, 9294.0), (7715.0, 8753.0, 9557.0, 9000.0)),
}


@dataclass(frozen=True)
class SuspensionProblem:
    """The six-variable problem on one fixed road; ``evaluate`` scores a batch in one call."""

    config: TwinConfig = field(default_factory=TwinConfig)
    road: RoadProfile | None = None
    name: str = "suspension"

    def __post_init__(self) -> None:
        c = self.config
        road = self.road if self.road is not None else iso8608_road(c.road, c.vehicle, c.run)
        object.__setattr__(self, "road", road)
        base = evaluate_designs(c.design, road.elevation_m, c.vehicle, c.strut, c.run)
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
        assert self.road is not None  # set in __post_init__
        return evaluate_batch(X, self.road, self.config, self.baseline_metrics)

    def evaluate(self, X) -> np.ndarray:
        """Fitness (n,) of designs X (n, 6), SI (per-corner (n, 12) rows are scored too)."""
        return self.assess(X).fitness

    def describe(self, x) -> dict:
        """Presentation of one design: MPa, L, mm and the p_a V_a product (J)."""
        return describe_design(x)

    def report_extras(self, summary: dict) -> tuple[dict, str]:
        """Study add-on: our numbers beside the paper's (see :func:`paper_comparison`)."""
        return paper_comparison(self, summary)


def describe_design(x) -> dict:
    """Flat presentation of a design: MPa, L, mm and p_a V_a (J) per strut set.

    ``x``: a design object or vector of either form (6 values per axle, 12 per corner).  An
    axle-symmetric design (every axle form) is described per axle (``front_...``,
    ``rear_...``, the study's form); any other per corner (``fl_...`` ... ``rr_...``).
    """
    if isinstance(x, SuspensionDesign):
        d: SuspensionDesign | CornerDesign = x
    elif isinstance(x, CornerDesign):
        d = x
    else:
        v = np.asarray(x, dtype=float).ravel()
        d = CornerDesign.from_vector(v) if v.size == len(CornerDesign.VECTOR_NAMES) else SuspensionDesign.from_vector(v)
    if isinstance(d, CornerDesign) and d.axle_symmetric():
        d = d.axles()
    parts = zip(("front", "rear"), (d.front, d.rear)) if isinstance(d, SuspensionDesign) else zip(CORNER_KEYS, d.struts)
    out = {}
    for part, s in parts:
        out[f"{part}_charge_pressure_mpa"] = s.charge_pressure_pa / 1e6
        out[f"{part}_gas_volume_l"] = s.gas_volume_m3 * 1e3
        out[f"{part}_orifice_diameter_mm"] = s.orifice_diameter_m * 1e3
        out[f"{part}_pa_va_product_j"] = s.charge_pressure_pa * s.gas_volume_m3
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
            "feasible": bool(a.metrics is not None and a.metrics.feasible[0] and a.metrics.model_valid[0]),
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
    "BOUNDS_SI",
    "PAPER_KOA",
    "PAPER_TABLE3",
    "SuspensionProblem",
    "describe_design",
    "paper_comparison",
]
