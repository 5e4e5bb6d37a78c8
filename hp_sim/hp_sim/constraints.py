"""The constraints of a scored run (paper eq. 20 plus the precharge limit) as a table.

:func:`hp_sim.metrics.ride_metrics` keeps each eq. 20 constraint as a relative margin
``1 - value / limit``.  Reports and the ROS messages (``hp_msgs/ConstraintResult``) show
the value and the limit themselves, in SI units.  This module turns one into the other
and back, so that a run's metrics sent as a table come back as the very same margins
(bit for bit), which is what makes a fitness computed from a message equal the one
computed from the telemetry.

Which value is shown: the deflection and wheel-load constraints apply to every corner
(the worst corner sets the margin, see :class:`hp_sim.metrics.RideMetrics`), so the row
shows that worst corner's RMS and its own limit (the static wheel loads differ front and
rear).  The precharge rows compare each corner's precharge p_a with its static gas
pressure p_b (strictly below, else the strut is topped out and never simulated), one row
per strut, so that a leaking strut is checked on its own; an axle-form design gives the
same value on both corners of an axle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import CORNER_KEYS, StrutGeometry, VehicleParams
from .metrics import PITCH_LIMIT_RAD, ROLL_LIMIT_RAD, RideMetrics
from .model import corner_designs, static_gas_pressure_pa

#: Names of the precharge rows, one per corner FL, FR, RL, RR.
PRECHARGE_NAMES = tuple(f"precharge_{key}" for key in CORNER_KEYS)
#: Row names, in table order (the eq. 20 constraints, then the precharge limits).
CONSTRAINT_NAMES = (
    "rms_deflection",
    "rms_wheel_dynamic_load",
    "max_abs_roll",
    "max_abs_pitch",
    *PRECHARGE_NAMES,
)
#: The RideMetrics margin field of each eq. 20 row.
MARGIN_FIELDS = {
    "rms_deflection": "deflection_margin",
    "rms_wheel_dynamic_load": "wheel_load_margin",
    "max_abs_roll": "roll_margin",
    "max_abs_pitch": "pitch_margin",
}


@dataclass(frozen=True)
class ConstraintRow:
    """One constraint of one run: ``value`` must stay at or below ``limit`` (both in
    ``unit``; strictly below for the precharge rows)."""

    name: str
    unit: str
    value: float
    limit: float
    satisfied: bool

    @property
    def margin(self) -> float:
        """limit - value, in unit (>= 0 when satisfied)."""
        return self.limit - self.value

    @property
    def relative_margin(self) -> float:
        """1 - value / limit, the margin as :func:`hp_sim.metrics.ride_metrics` keeps it."""
        return 1.0 - self.value / self.limit


def precharge_rows(design, vehicle: VehicleParams, strut: StrutGeometry) -> list[ConstraintRow]:
    """The four precharge rows of one design in either form (Pa): each corner's p_a
    against its own p_b, FL, FR, RL, RR."""
    pa = corner_designs(design)[0, :, 0]
    pb = static_gas_pressure_pa(vehicle, strut)
    return [ConstraintRow(name, "Pa", float(pa[c]), float(pb[c]), bool(pa[c] < pb[c]))
            for c, name in enumerate(PRECHARGE_NAMES)]


def constraint_rows(metrics: RideMetrics, i: int, design, vehicle: VehicleParams, strut: StrutGeometry) -> list[ConstraintRow]:
    """Every constraint of run ``i`` of ``metrics`` (simulated with ``design``), in
    :data:`CONSTRAINT_NAMES` order."""
    defl = np.asarray(metrics.deflection_rms_m)[i]
    load = np.asarray(metrics.wheel_load_rms_n)[i]
    load_limits = np.asarray(vehicle.static_wheel_load_n()) / 3.0
    worst = int(np.argmax(load / load_limits))
    rows = [
        ConstraintRow("rms_deflection", "m", float(np.max(defl)), strut.limit_travel_m / 3.0,
                      bool(metrics.deflection_margin[i] >= 0)),
        ConstraintRow("rms_wheel_dynamic_load", "N", float(load[worst]), float(load_limits[worst]),
                      bool(metrics.wheel_load_margin[i] >= 0)),
        ConstraintRow("max_abs_roll", "rad", float(metrics.roll_max_abs_rad[i]), ROLL_LIMIT_RAD,
                      bool(metrics.roll_margin[i] >= 0)),
        ConstraintRow("max_abs_pitch", "rad", float(metrics.pitch_max_abs_rad[i]), PITCH_LIMIT_RAD,
                      bool(metrics.pitch_margin[i] >= 0)),
    ]
    return rows + precharge_rows(design, vehicle, strut)


def margins_from_rows(rows: list[ConstraintRow]) -> dict[str, float]:
    """The four RideMetrics margins (``deflection_margin`` ...) of one run from its rows.

    Raises ValueError naming the missing row when one of the eq. 20 rows is absent.
    """
    by_name = {row.name: row for row in rows}
    out = {}
    for name, field_name in MARGIN_FIELDS.items():
        if name not in by_name:
            raise ValueError(f"constraints: no {name!r} row; a scored run has {', '.join(CONSTRAINT_NAMES)}")
        out[field_name] = by_name[name].relative_margin
    return out


# ----------------------------------------------------------------------------- ranking

#: Fitness of an infeasible design starts here, far above any feasible objective J.
INFEASIBLE_OFFSET = 1.0e6


def constraint_violation(metrics: RideMetrics) -> np.ndarray:
    """Sum of the eq. 20 shortfalls per run (-margin where a margin is negative; 0 when
    every constraint holds)."""
    margins = np.stack([metrics.deflection_margin, metrics.wheel_load_margin, metrics.roll_margin, metrics.pitch_margin])
    return np.maximum(0.0, -margins).sum(axis=0)


def ranked_fitness(objective: np.ndarray, metrics: RideMetrics) -> np.ndarray:
    """Feasibility-first fitness of simulated runs: the objective J where every
    constraint holds and the run stayed where the model holds (``metrics.model_valid``), else
    ``INFEASIBLE_OFFSET * (1 + violation)`` (so an infeasible or invalid design never ranks
    above a feasible one, and a smaller violation ranks higher).

    :func:`hp_optimizer.problem.fitness` (the entry point everything scores through) uses
    it; it lives here so that the simulator can report it in EvaluateBatch responses
    without depending on the optimiser package.
    """
    j = np.asarray(objective, dtype=float)
    feasible = np.asarray(metrics.feasible, dtype=bool) & np.asarray(metrics.model_valid, dtype=bool) & np.isfinite(j)
    return np.where(feasible, j, INFEASIBLE_OFFSET * (1.0 + constraint_violation(metrics)))


def topped_out_fitness(designs, vehicle: VehicleParams, strut: StrutGeometry) -> np.ndarray:
    """Fitness of designs (either form) with a topped-out strut (never simulated): above
    every simulated infeasible design, ``INFEASIBLE_OFFSET * (2 + max (p_a - p_b) / p_b)``
    over the four corners (what :meth:`hp_optimizer.problem.SuspensionProblem.assess` gives them)."""
    pa = corner_designs(designs)[:, :, 0]
    pb = static_gas_pressure_pa(vehicle, strut)
    return INFEASIBLE_OFFSET * (2.0 + np.max((pa - pb) / pb, axis=1))
