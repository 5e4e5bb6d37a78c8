"""The one scorer: batches with topped-out rows, the guard of the infeasible encoding, the
road and baseline caches, and the same answer whoever calls it."""

from __future__ import annotations

import numpy as np
import pytest

import hp_sim.scoring as scoring
from hp_optimizer.problem import SuspensionProblem
from hp_sim.config import RunConfig, SuspensionDesign, TwinConfig
from hp_sim.constraints import INFEASIBLE_OFFSET, topped_out_fitness
from hp_sim.metrics import evaluate_designs
from hp_sim.road import iso8608_road, save_road_csv
from hp_sim.scoring import BASELINE, Scorer, assess, evaluate_batch, fitness

CFG = TwinConfig(run=RunConfig(duration_s=2.0, warmup_s=0.5))
X = np.array([
    [7e6, 2.85e-3, 3e-3, 7.2e6, 2.31e-3, 3.69e-3],
    [1.3e7, 4.5e-3, 5e-3, 5e6, 4.5e-3, 5e-3],  # front struts topped out (p_a > p_b = 12.7 MPa)
    [5e6, 4.5e-3, 5e-3, 5e6, 4.5e-3, 5e-3],
])


def test_a_batch_with_a_topped_out_row_is_simulated_where_it_can_be() -> None:
    road = iso8608_road(CFG.road, CFG.vehicle, CFG.run)
    base = evaluate_designs(BASELINE, road.elevation_m, CFG.vehicle, CFG.strut, CFG.run)
    a = evaluate_batch(X, road, CFG, base)
    assert a.simulated.tolist() == [True, False, True]
    assert [a.metrics_row(i) for i in range(3)] == [0, None, 1]
    assert np.isnan(a.objective[1]) and a.fitness[1] == topped_out_fitness(X[1:2], CFG.vehicle, CFG.strut)[0]
    assert a.fitness[2] == pytest.approx(1.0, abs=1e-12)  # the baseline against itself: J = 1
    sim = evaluate_designs(X[[0, 2]], road.elevation_m, CFG.vehicle, CFG.strut, CFG.run)
    np.testing.assert_array_equal(a.fitness[[0, 2]], fitness(sim, base))
    np.testing.assert_array_equal(assess(X, sim, base, CFG).fitness, a.fitness)  # the same function underneath
    with pytest.raises(ValueError, match="1 metric rows for 2 simulated designs"):
        assess(X, sim.select([0]), base, CFG)


def test_the_infeasible_encoding_guard_fires() -> None:
    road = iso8608_road(CFG.road, CFG.vehicle, CFG.run)
    base = evaluate_designs(BASELINE, road.elevation_m, CFG.vehicle, CFG.strut, CFG.run)
    tiny = scoring.RideMetrics(**{**{f: getattr(base, f) for f in base.__dataclass_fields__},
                                  "accel_cg_rms_m_s2": base.accel_cg_rms_m_s2 * 1e-7})
    with pytest.raises(ValueError, match="no longer separates"):
        fitness(base, tiny)  # J ~ 0.5e7 for a feasible run


def test_the_scorer_caches_roads_and_baselines_and_equals_the_problem(tmp_path) -> None:
    scorer = Scorer(cache_size=2)
    r1 = scorer.road(CFG)
    assert scorer.road(CFG) is r1  # cached
    assert scorer.baseline(CFG, r1) is scorer.baseline(CFG, r1)
    for seed in (1, 2):
        scorer.road(TwinConfig(road=CFG.road.__class__(road_seed=seed), run=CFG.run))
    assert scorer.road(CFG) is not r1  # evicted (two entries), made again: same values
    np.testing.assert_array_equal(scorer.road(CFG).elevation_m, r1.elevation_m)
    problem = SuspensionProblem(CFG)
    np.testing.assert_array_equal(scorer.evaluate(X, CFG).fitness, problem.evaluate(X))
    path = tmp_path / "road.csv"
    save_road_csv(r1, path)
    csv = Scorer(road_csv=path)
    np.testing.assert_allclose(csv.road(CFG).elevation_m, r1.elevation_m, rtol=0, atol=1e-15)


def test_the_infeasible_offset_separates_feasible_from_infeasible() -> None:
    a = SuspensionProblem(CFG).assess(X)
    assert a.fitness[1] >= 2 * INFEASIBLE_OFFSET and a.fitness[0] < INFEASIBLE_OFFSET
    assert SuspensionDesign.from_vector(X[2]) == BASELINE
