"""Study runner, summary, writers and command line (on the test problems)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hp_optimizer.base import OptimizerInputError
from hp_optimizer.optimize import minimize
from hp_optimizer.study import (
    StudyProgress,
    convergence_generation,
    main,
    run_study,
    summarize,
    write_convergence_png,
    write_markdown,
    write_report,
)
from hp_optimizer.testfunctions import shifted_rastrigin, shifted_sphere

ALGOS = ("koa", "ga", "pso", "gwo")


class PlainProblem:
    """Minimal problem: no describe(), no name, some non-finite fitness."""

    bounds = np.array([[0.0, 1.0], [-2.0, 2.0], [10.0, 20.0]])
    names = ("a_m", "b_m", "c_pa")

    def evaluate(self, X):
        y = (X[:, 0] - 0.3) ** 2 + (X[:, 1] + 1.0) ** 2 + ((X[:, 2] - 12.0) / 10) ** 2
        y[X[:, 0] > 0.95] = np.nan
        return y


@pytest.fixture(scope="module")
def study():
    return run_study(shifted_rastrigin(5), ALGOS, seeds=range(4), pop_size=20, iterations=12)


def test_convergence_generation_rule():
    assert convergence_generation([5.0, 3.0, 3.0, 1.0, 1.0]) == 3
    assert convergence_generation([5.0, 1.0 + 5e-7, 1.0]) == 1  # within 1e-6 relative
    assert convergence_generation([5.0, 1.0 + 2e-6, 1.0]) == 2
    assert convergence_generation([3.0, 0.0, 0.0]) == 1
    assert convergence_generation([-1.0, -2.0, -2.0 - 1e-7]) == 1
    assert convergence_generation([np.inf, np.inf]) is None
    assert convergence_generation([7.0]) == 0


def test_study_runs_every_algorithm_and_seed(study):
    assert study.algorithms == ALGOS and study.seeds == (0, 1, 2, 3)
    assert study.budget == 20 * 13
    for a in ALGOS:
        assert len(study.runs[a]) == 4
        for r in study.runs[a]:
            assert r.evaluations == 260 and r.generations == 12 and len(r.history) == 13
    # each seed starts every algorithm from the same initial population
    for k in range(4):
        assert len({study.runs[a][k].history.best_fitness[0] for a in ALGOS}) == 1
    # a study run equals the stand-alone minimize() with the same seed
    fn = shifted_rastrigin(5)
    ref = minimize(fn, fn.bounds, "pso", budget=260, seed=2)
    assert study.runs["pso"][2].x_best.tobytes() == ref.x_best.tobytes()


def test_study_is_reproducible(study):
    again = run_study(shifted_rastrigin(5), ALGOS, seeds=range(4), pop_size=20, iterations=12)
    for a in ALGOS:
        assert np.array_equal(again.final_best(a), study.final_best(a))


def test_summary_statistics_and_json(study, tmp_path):
    s = summarize(study)
    for a in ALGOS:
        f = study.final_best(a)
        r = s["algorithms"][a]
        assert r["mean"] == pytest.approx(f.mean(), rel=1e-12)
        assert r["sd"] == pytest.approx(np.std(f, ddof=1), rel=1e-12)
        assert r["best"] == f.min() and r["worst"] == f.max()
        assert r["convergence_generation_per_seed"] == [convergence_generation(c) for c in study.curves(a)]
        seed, best = study.best_run(a)
        assert r["best_seed"] == seed and r["best_x"] == best.x_best.tolist()
        # best design via the problem's describe(): coordinates and distance to the optimum
        assert r["best_design"]["x0"] == best.x_best[0]
        assert "distance_to_optimum" in r["best_design"]
    assert s["algorithms"]["koa"]["params"]["variant"] == "code"
    paths = write_report(study, tmp_path / "out")
    loaded = json.loads(paths["json"].read_text())  # strict JSON
    assert loaded["budget_per_run"] == 260 and set(loaded["algorithms"]) == set(ALGOS)
    md = paths["markdown"].read_text()
    for a in ALGOS:
        assert f"| {a.upper()} | {s['algorithms'][a]['mean']:.4g} ± " in md
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_convergence_png_has_content(study, tmp_path):
    import matplotlib.image as mpimg

    p = write_convergence_png(study, tmp_path / "c.png")
    img = mpimg.imread(p)
    assert img.shape[0] > 300 and img.shape[1] > 500
    # not a blank canvas: several distinct colours (curves and bands)
    colours = np.unique((img[..., :3] * 255).astype(int).reshape(-1, 3), axis=0)
    assert len(colours) > 50


def test_progress_is_reported_every_generation():
    seen: list[StudyProgress] = []
    run_study(shifted_sphere(3), ("koa", "gwo"), seeds=[5, 6], pop_size=10, iterations=4, progress=seen.append)
    assert len(seen) == 2 * 2 * 5
    assert [(p.algorithm, p.seed, p.generation) for p in seen[:6]] == [
        ("koa", 5, 0), ("koa", 5, 1), ("koa", 5, 2), ("koa", 5, 3), ("koa", 5, 4), ("koa", 6, 0)]
    assert all(p.budget == 50 and p.iterations == 4 for p in seen)
    assert seen[4].evaluations == 50


def test_plain_problem_and_non_finite(tmp_path):
    st = run_study(PlainProblem(), ("koa", "ga"), seeds=range(3), pop_size=10, iterations=5,
                   algo_params={"koa": {"variant": "paper"}})
    assert st.problem == "PlainProblem"
    assert st.params["koa"]["variant"] == "paper"
    d = st.designs["koa"]
    assert set(d) == {"a_m", "b_m", "c_pa"}
    json.loads(write_report(st, tmp_path).get("json").read_text())
    text = write_markdown(st)
    assert "| a_m |" in text and "| c_pa |" in text


def test_study_input_errors():
    class NoEval:
        bounds = np.array([[0.0, 1.0]])
        names = ("x",)

    with pytest.raises(OptimizerInputError, match="evaluate"):
        run_study(NoEval())
    bad = PlainProblem()
    bad.names = ("a", "b")
    with pytest.raises(OptimizerInputError, match="names"):
        run_study(bad)
    with pytest.raises(OptimizerInputError, match="seeds"):
        run_study(PlainProblem(), seeds=[])
    with pytest.raises(OptimizerInputError, match="algo_params"):
        run_study(PlainProblem(), ("ga",), algo_params={"koa": {}})
    with pytest.raises(OptimizerInputError, match="algorithm"):
        run_study(PlainProblem(), ("simplex",))


def test_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(["--problem", "sphere", "--dim", "4", "--seeds", "2", "--iterations", "3", "--pop-size", "10",
               "--algorithms", "koa,pso,random", "--koa-variant", "paper", "--out", str(out), "--quiet"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert list(s["algorithms"]) == ["koa", "pso", "random"]
    assert s["algorithms"]["koa"]["params"]["variant"] == "paper"
    assert s["budget_per_run"] == 40 and s["seeds"] == [0, 1]
    assert (out / "convergence.png").exists() and (out / "summary.md").exists()
    printed = capsys.readouterr()
    assert "| KOA |" in printed.out and printed.err == ""
    main(["--problem", "rastrigin", "--dim", "2", "--seeds", "1", "--iterations", "1", "--pop-size", "5",
          "--algorithms", "ga", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert "[    ga seed   0] gen    1/1 evals     10/10" in err
    with pytest.raises(SystemExit):
        main(["--problem", "rosenbrock"])
    with pytest.raises(SystemExit):
        main(["--problem", "sphere", "--pop-size", "1", "--out", str(tmp_path / "x")])
