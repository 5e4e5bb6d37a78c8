"""The suspension problem: eq. 19 objective, eq. 20 constraints, bounds, batch evaluation."""

import dataclasses

import numpy as np
import pytest

import hp_sim.scoring as scoring_module
from hp_optimizer.optimize import minimize
from hp_optimizer.problem import PAPER_KOA, SuspensionProblem, describe_design
from hp_sim.config import CornerDesign, RunConfig, StrutDesign, StrutGeometry, SuspensionDesign, TwinConfig
from hp_sim.constraints import INFEASIBLE_OFFSET, constraint_violation

SHORT = TwinConfig(run=RunConfig(duration_s=4.0, warmup_s=1.0))


@pytest.fixture(scope="module")
def prob():
    return SuspensionProblem(SHORT)


def test_bounds_are_table2_in_si(prob):
    np.testing.assert_allclose(prob.bounds[:, 0], [2.5e6, 2.29e-3, 2.5e-3] * 2)
    np.testing.assert_allclose(prob.bounds[:, 1], [7.5e6, 6.87e-3, 7.5e-3] * 2)
    assert prob.names == SuspensionDesign.VECTOR_NAMES


def test_baseline_design_scores_exactly_one(prob):
    assert prob.evaluate([SuspensionDesign().to_vector()])[0] == 1.0
    assert SuspensionProblem(TwinConfig()).evaluate(np.array(SuspensionDesign().to_vector()))[0] == 1.0


def test_infeasible_designs_rank_below_every_feasible_one():
    # a 30 mm limit travel makes the deflection constraint (f_d / 3 = 10 mm) bite
    cfg = dataclasses.replace(SHORT, strut=StrutGeometry(limit_travel_m=0.03))
    p = SuspensionProblem(cfg)
    rng = np.random.default_rng(3)
    x = p.bounds[:, 0] + (p.bounds[:, 1] - p.bounds[:, 0]) * rng.random((40, 6))
    a = p.assess(x)
    feas = a.metrics.feasible
    assert 0 < feas.sum() < len(feas)  # both kinds present
    assert a.fitness[~feas].min() > a.fitness[feas].max()
    assert np.all(a.fitness[feas] < INFEASIBLE_OFFSET)
    viol = constraint_violation(a.metrics)
    assert np.all(viol[feas] == 0) and np.all(viol[~feas] > 0)
    order = np.argsort(viol[~feas])
    assert np.all(np.diff(a.fitness[~feas][order]) >= 0)  # smaller violation ranks higher


def test_topped_out_struts_are_not_simulated_and_rank_last():
    cfg = dataclasses.replace(SHORT, strut=StrutGeometry(piston_area_m2=0.02))  # p_b front 6.0 MPa
    p = SuspensionProblem(cfg)
    x = np.array([SuspensionDesign().to_vector(), [7.0e6, 4.5e-3, 5e-3, 5e6, 4.5e-3, 5e-3]])
    a = p.assess(x)
    assert a.simulated.tolist() == [True, False]
    assert len(a.metrics) == 1 and np.isnan(a.objective[1])
    assert a.fitness[1] >= 2 * INFEASIBLE_OFFSET > a.fitness[0]


def test_population_is_scored_in_one_batch_call(prob, monkeypatch):
    calls = []
    real = scoring_module.evaluate_designs

    def counting(designs, *args, **kw):
        calls.append(len(np.atleast_2d(designs)))
        return real(designs, *args, **kw)

    monkeypatch.setattr(scoring_module, "evaluate_designs", counting)
    x = np.tile(SuspensionDesign().to_vector(), (20, 1))
    prob.evaluate(x)
    assert calls == [20]


@pytest.mark.parametrize("algorithm", ["koa", "ga", "pso", "gwo"])
def test_candidates_never_leave_the_bounds(prob, algorithm):
    lo, hi = prob.bounds[:, 0], prob.bounds[:, 1]

    def checked(x):
        assert np.all(x >= lo) and np.all(x <= hi)
        return prob.evaluate(x)

    res = minimize(checked, prob.bounds, algorithm, budget=60, seed=1, pop_size=12)
    assert res.evaluations == 60
    assert res.f_best < INFEASIBLE_OFFSET  # the box holds feasible designs and one was found


def test_describe_reports_presentation_units_and_pv_product():
    d = describe_design(PAPER_KOA["design"].to_vector())
    assert d["front_charge_pressure_mpa"] == pytest.approx(7.0)
    assert d["rear_gas_volume_l"] == pytest.approx(2.31)
    assert d["rear_orifice_diameter_mm"] == pytest.approx(3.69)
    assert d["front_pa_va_product_j"] == pytest.approx(7.0e6 * 2.85e-3)
    # either form: an axle-symmetric design is shown per axle, any other per corner
    corners = PAPER_KOA["design"].corners()
    assert describe_design(corners) == describe_design(corners.to_vector()) == describe_design(PAPER_KOA["design"]) == d
    leak = CornerDesign(rl=StrutDesign(3.25e6))
    c = describe_design(np.array(leak.to_vector()))
    assert c == describe_design(leak) and set(c) == {f"{k}_{v}" for k in ("fl", "fr", "rl", "rr") for v in (
        "charge_pressure_mpa", "gas_volume_l", "orifice_diameter_mm", "pa_va_product_j")}
    assert c["rl_charge_pressure_mpa"] == pytest.approx(3.25) and c["fr_charge_pressure_mpa"] == pytest.approx(5.0)


def test_study_command_on_the_suspension_problem_reports_the_paper_beside_ours(tmp_path):
    import json

    from hp_optimizer.study import main

    out = tmp_path / "study"
    assert main(["--seeds", "2", "--iterations", "2", "--pop-size", "5", "--duration-s", "4",
                 "--algorithms", "koa,pso", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    extras = json.loads((out / "extras.json").read_text())
    assert summary["budget_per_run"] == 15 and set(summary["algorithms"]) == {"koa", "pso"}
    assert extras["our_best_fitness"]["koa"] == summary["algorithms"]["koa"]["best"]
    # the paper's design re-scored independently on the same short run
    p = SuspensionProblem(TwinConfig(run=RunConfig(duration_s=4.0)))
    assert extras["paper_design_on_our_model"]["fitness"] == p.evaluate([PAPER_KOA["design"].to_vector()])[0]
    # eq. 19 from Table 3 (pooled RMS over the four corners)
    d0, d1 = np.array([0.01, 0.013, 0.0126, 0.0128]), np.array([0.0056, 0.0053, 0.0054, 0.0051])
    f0, f1 = np.array([8850, 10498, 10179, 9294.0]), np.array([7715, 8753, 9557, 9000.0])
    rms = lambda v: np.sqrt(np.mean(v**2))  # noqa: E731
    j = 0.5 * 0.55 / 0.63 + 0.3 * rms(d1) / rms(d0) + 0.2 * rms(f1) / rms(f0)
    assert extras["eq19_from_paper_table3"] == pytest.approx(j, rel=1e-12)
    assert j > 0.4131 + 0.3  # the paper's 0.4131 is not reachable from its own table
    assert "Against the paper" in (out / "summary.md").read_text()
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _corner_rows(x6: np.ndarray) -> np.ndarray:
    """The explicit twelve-variable per-corner rows of axle-form rows: front -> FL, FR; rear -> RL, RR."""
    x6 = np.atleast_2d(x6)
    return np.hstack([x6[:, :3], x6[:, :3], x6[:, 3:], x6[:, 3:]])


#: minimize(koa, budget 60, seed 1, population 12) on SHORT: x_best, f_best, history (float.hex).
#: x_best is the axle-level tree's before the per-corner design (commit c4ec3b5); the fitness
#: values are the lane kernel's with fused multiply-adds (its own sin, cos and pow, one rounding
#: per a * b + c: the same search, every fitness within 6 ulp of the C library kernel's).
RECORDED_KOA = {
    "paper": (
        ["0x1.91de20f782b53p+22", "0x1.ea8676fa8156fp-9", "0x1.48ec320d7dde4p-8", "0x1.3af58ac41aec9p+21",
         "0x1.5d07d34fb360cp-8", "0x1.2707cf48cc374p-8"],
        "0x1.e7ef7258af43dp-1",
        ["0x1.eb9ce674e2590p-1"] * 4 + ["0x1.e7ef7258af43dp-1"],
    ),
    "small_piston": (  # p_b 6.05 / 6.51 MPa: 24 of the 60 candidates are topped out
        ["0x1.49ada12279e20p+22", "0x1.700092dcb230cp-8", "0x1.909717363a19ap-8", "0x1.63bc34e2549d1p+21",
         "0x1.a9a03c69f9860p-9", "0x1.dd2be01db3952p-9"],
        "0x1.e9d549fe378b4p-1",
        ["0x1.f99500dbde148p-1"] + ["0x1.ea5135b6a502ep-1"] * 3 + ["0x1.e9d549fe378b4p-1"],
    ),
}


@pytest.mark.parametrize("case", sorted(RECORDED_KOA))
def test_six_variable_optimisation_is_bit_identical_to_its_corner_equivalent_and_to_the_axle_release(case):
    cfg = SHORT if case == "paper" else dataclasses.replace(SHORT, strut=StrutGeometry(piston_area_m2=0.02))
    p = SuspensionProblem(cfg)
    assert p.bounds.shape == (6, 2)
    axle = minimize(p.evaluate, p.bounds, "koa", budget=60, seed=1, pop_size=12)
    seen: list[np.ndarray] = []

    def per_corner(x6: np.ndarray) -> np.ndarray:  # the same candidates, scored as explicit 12-variable designs
        x12 = _corner_rows(x6)
        assert x12.shape[1] == 12
        f = p.evaluate(x12)
        seen.append(f)
        return f

    corner = minimize(per_corner, p.bounds, "koa", budget=60, seed=1, pop_size=12)
    assert axle.x_best.tobytes() == corner.x_best.tobytes() and axle.f_best == corner.f_best
    assert axle.history.best_fitness.tobytes() == corner.history.best_fitness.tobytes()
    x_best, f_best, history = RECORDED_KOA[case]
    assert [float(v).hex() for v in axle.x_best] == x_best
    assert float(axle.f_best).hex() == f_best
    assert [float(v).hex() for v in axle.history.best_fitness] == history
    assert int(np.sum(np.concatenate(seen) >= 2 * INFEASIBLE_OFFSET)) == (0 if case == "paper" else 24)
