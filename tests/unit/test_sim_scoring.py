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


# ---------------------------------------------------------------- every request answered

def test_the_cost_limits_refuse_a_long_run_and_a_large_batch_naming_field_value_and_limit() -> None:
    from hp_sim.config import ConfigError

    limits = scoring.CostLimits()
    limits.check(RunConfig(duration_s=2000.0), 100)  # 2 000 000 samples x 100 designs: at both limits
    with pytest.raises(ConfigError, match=r"settings\.duration_s = 100000\.0 is invalid; allowed: <= 2000 s at "
                                          r"step_s = 0\.001 s: 100000000 samples > max_run_samples = 2000000"):
        limits.check(RunConfig(duration_s=1.0e5))
    with pytest.raises(ConfigError, match=r"101 designs x 2000000 samples = 202000000 > max_batch_samples = 200000000"):
        limits.check(RunConfig(duration_s=2000.0), 101)
    small = scoring.CostLimits(max_run_samples=10, max_batch_samples=25)
    with pytest.raises(ConfigError, match=r"^duration_s = 0\.02 .*20 samples > max_run_samples = 10"):
        small.check(RunConfig(duration_s=0.02, warmup_s=0.0), prefix="")
    small.check(RunConfig(duration_s=0.01, warmup_s=0.0), 2)
    with pytest.raises(ConfigError, match=r"3 designs x 10 samples = 30 > max_batch_samples = 25"):
        small.check(RunConfig(duration_s=0.01, warmup_s=0.0), 3)


def test_a_diverged_design_is_named_with_its_values_and_what_to_change() -> None:
    from hp_sim.integrator import SimulationError

    cfg = TwinConfig(run=RunConfig(duration_s=1.0, warmup_s=0.2))
    road = iso8608_road(cfg.road, cfg.vehicle, cfg.run)
    base = scoring.baseline_metrics(road, cfg)
    # row 1 is topped out (never simulated), row 2 has a 0.1 mm orifice: its rebound damping
    # coefficient is 6 x 10^6 times the baseline's, and the integration diverges at 1 ms
    x = np.array([X[0], X[1], [5e6, 4.5e-3, 1e-4, 5e6, 4.5e-3, 5e-3]])
    with pytest.raises(SimulationError) as caught:
        evaluate_batch(x, road, cfg, base)
    assert caught.value.rows == (2,)  # the row of the batch, not of the simulated designs
    first, last = caught.value.samples
    assert last == first + 1 and 0 <= first < cfg.run.n_steps
    reason = scoring.failure_reason(caught.value, x, cfg.run)
    assert reason.startswith(f"designs[2] diverged: the integration gave a non-finite state between samples {first} "
                             f"and {last} of 1000 (fl.charge_pressure_pa = 5e+06, ")
    assert "fl.orifice_diameter_m = 0.0001" in reason and "orifice_diameter_m in [0.0025, 0.0075] m" in reason
    assert "a smaller step_s than 0.001 s" in reason
    assert scoring.failure_reason(caught.value, x, cfg.run, ["a", "b", "params"]).startswith("params diverged")


def test_every_failure_has_a_reason_even_without_a_message() -> None:
    from hp_sim.config import ConfigError

    assert scoring.failure_reason(ConfigError("road_csv", "/x.csv", "an existing road CSV file")) == \
        "road_csv = '/x.csv' is invalid; allowed: an existing road CSV file"
    assert scoring.failure_reason(MemoryError()).startswith("MemoryError: the request does not fit in this computer's memory")
    assert scoring.failure_reason(FileNotFoundError(2, "No such file or directory")) == \
        "FileNotFoundError: [Errno 2] No such file or directory"
    assert scoring.failure_reason(RuntimeError()) == "RuntimeError"
    assert scoring.failure_reason(ValueError("")) == "ValueError"


def test_a_road_csv_that_vanishes_is_refused_and_one_that_changes_is_read_again(tmp_path) -> None:
    from hp_sim.config import ConfigError
    from hp_sim.road import RoadProfile

    path = tmp_path / "road.csv"
    road = iso8608_road(CFG.road, CFG.vehicle, CFG.run)
    save_road_csv(road, path)
    scorer = Scorer(path)
    np.testing.assert_array_equal(scorer.road(CFG).elevation_m, road.elevation_m)
    save_road_csv(RoadProfile(road.time_s, 2.0 * road.elevation_m), path)  # rewritten: read again
    np.testing.assert_array_equal(scorer.road(CFG).elevation_m, 2.0 * road.elevation_m)
    path.unlink()
    with pytest.raises(ConfigError, match=r"road_csv = '.*road\.csv' is invalid; allowed: an existing road CSV file"):
        scorer.evaluate([SuspensionDesign()], CFG)
