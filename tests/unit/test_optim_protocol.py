"""Ask/tell protocol shared by every optimiser: reproducibility, budget, resume, robustness."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hp_optimizer.base import OptimizerInputError, OptimizerStateError, validate_bounds
from hp_optimizer.optimize import ALGORITHMS, Progress, get_algorithm, load_optimizer, minimize, run
from hp_optimizer.testfunctions import shifted_rastrigin, shifted_sphere

ALGOS = sorted(ALGORITHMS)  # ga, gwo, koa, pso, random
SPHERE = shifted_sphere(8)
RASTRIGIN = shifted_rastrigin(8)


def _same_result(a, b) -> None:
    assert a.f_best == b.f_best
    assert a.x_best.tobytes() == b.x_best.tobytes()
    assert a.evaluations == b.evaluations and a.generations == b.generations
    assert np.array_equal(a.history.evaluations, b.history.evaluations)
    assert np.array_equal(a.history.best_fitness, b.history.best_fitness)
    assert np.array_equal(a.history.population_fitness, b.history.population_fitness)


@pytest.mark.parametrize("algo", ALGOS)
def test_same_seed_is_bit_identical_and_other_seed_differs(algo):
    a = minimize(RASTRIGIN, RASTRIGIN.bounds, algo, budget=300, seed=7)
    b = minimize(RASTRIGIN, RASTRIGIN.bounds, algo, budget=300, seed=7)
    _same_result(a, b)
    c = minimize(RASTRIGIN, RASTRIGIN.bounds, algo, budget=300, seed=8)
    assert c.x_best.tobytes() != a.x_best.tobytes()


@pytest.mark.parametrize("algo", ALGOS)
def test_ask_tell_loop_equals_minimize(algo):
    cls = get_algorithm(algo)
    opt = cls(SPHERE.bounds, pop_size=20, rng=np.random.default_rng(11), budget=420)
    while not opt.done:
        X = opt.ask()
        opt.tell(SPHERE.evaluate(X))
    _same_result(opt.result(), minimize(SPHERE, SPHERE.bounds, algo, budget=420, seed=11))


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("budget", [1020, 1031, 20])
def test_budget_is_spent_exactly(algo, budget):
    sizes: list[int] = []

    def f(X):
        sizes.append(X.shape[0])
        return SPHERE.evaluate(X)

    res = minimize(f, SPHERE.bounds, algo, budget=budget, seed=0, pop_size=20)
    assert sum(sizes) == budget == res.evaluations
    assert all(1 <= s <= 20 for s in sizes)
    assert sizes[:-1] == [20] * (len(sizes) - 1)  # only the last batch is truncated
    assert sizes[-1] == (budget % 20 or 20)
    assert res.generations == len(sizes) - 1
    assert len(res.history) == len(sizes)
    assert res.history.evaluations[-1] == budget
    assert res.history.population_fitness.shape == (len(sizes), 20)
    if budget == 1020:
        assert res.generations == 50


@pytest.mark.parametrize("algo", ALGOS)
def test_best_so_far_history_is_monotone_and_consistent(algo):
    res = minimize(RASTRIGIN, RASTRIGIN.bounds, algo, budget=500, seed=2)
    bf = res.history.best_fitness
    assert np.all(np.diff(bf) <= 0)
    assert bf[-1] == res.f_best
    assert RASTRIGIN.evaluate(res.x_best)[0] == res.f_best
    # the best-so-far is never worse than anything in the recorded populations
    assert res.f_best <= res.history.population_fitness.min()


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("split_after_ask", [False, True])
def test_resumed_run_equals_uninterrupted(algo, split_after_ask, tmp_path):
    budget, seed = 390, 5
    full = minimize(RASTRIGIN, RASTRIGIN.bounds, algo, budget=budget, seed=seed)

    cls = get_algorithm(algo)
    opt = cls(RASTRIGIN.bounds, pop_size=20, rng=np.random.default_rng(seed), budget=budget)
    for _ in range(7):
        opt.tell(RASTRIGIN.evaluate(opt.ask()))
    pending = opt.ask() if split_after_ask else None
    path = tmp_path / "ckpt.json"
    opt.save(path)
    del opt

    # via the generic loader, from a JSON file
    restored = load_optimizer(path)
    assert type(restored) is cls
    if split_after_ask:
        assert np.array_equal(restored.ask(), pending)
    _same_result(run(restored, RASTRIGIN.evaluate), full)

    # via Class.from_state on a JSON round trip of state_dict()
    opt2 = cls(RASTRIGIN.bounds, pop_size=20, rng=np.random.default_rng(seed), budget=budget)
    for _ in range(3):
        opt2.tell(RASTRIGIN.evaluate(opt2.ask()))
    state = json.loads(json.dumps(opt2.state_dict(), allow_nan=False))  # strict JSON
    _same_result(run(cls.from_state(state), RASTRIGIN.evaluate), full)


@pytest.mark.parametrize("algo", ALGOS)
def test_checkpoint_with_non_finite_fitness_is_strict_json(algo, tmp_path):
    def f(X):
        y = SPHERE.evaluate(X)
        y[::3] = np.nan
        return y

    full = minimize(f, SPHERE.bounds, algo, budget=200, seed=1)
    opt = get_algorithm(algo)(SPHERE.bounds, rng=np.random.default_rng(1), budget=200)
    for _ in range(4):
        opt.tell(f(opt.ask()))
    opt.save(tmp_path / "s.json")
    _same_result(run(load_optimizer(tmp_path / "s.json"), f), full)


def test_checkpoint_before_first_tell_resumes():
    full = minimize(SPHERE, SPHERE.bounds, "koa", budget=200, seed=1)
    from hp_optimizer.koa import KOA

    opt = KOA(SPHERE.bounds, rng=np.random.default_rng(1), budget=200)
    state = json.loads(json.dumps(opt.state_dict()))
    _same_result(run(KOA.from_state(state), SPHERE.evaluate), full)


def test_state_of_another_algorithm_is_rejected():
    from hp_optimizer.ga import GA
    from hp_optimizer.koa import KOA

    opt = KOA(SPHERE.bounds, rng=np.random.default_rng(0), budget=100)
    opt.tell(SPHERE.evaluate(opt.ask()))
    with pytest.raises(OptimizerInputError, match="state.algorithm"):
        GA.from_state(opt.state_dict())


@pytest.mark.parametrize("algo", ALGOS)
def test_non_finite_fitness_counts_as_worst(algo):
    bad_values = (np.nan, np.inf, -np.inf)

    def f(X):
        y = SPHERE.evaluate(X)
        # poison about a third of the rows, deterministically from the position
        poison = (np.floor(np.abs(X[:, 0]) * 1000) % 3) == 0
        y[poison] = np.array(bad_values)[np.arange(poison.sum()) % 3]
        return y

    with np.errstate(invalid="raise", divide="raise", over="raise"):
        res = minimize(f, SPHERE.bounds, algo, budget=400, seed=3)
    assert np.isfinite(res.f_best)
    assert f(res.x_best[None])[0] == res.f_best
    pf = res.history.population_fitness
    assert not np.isnan(pf).any() and not np.isneginf(pf).any()


@pytest.mark.parametrize("algo", ALGOS)
def test_all_fitness_non_finite_never_crashes(algo):
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        res = minimize(lambda X: np.full(X.shape[0], np.nan), SPHERE.bounds, algo, budget=200, seed=0)
    assert res.f_best == np.inf and res.evaluations == 200
    assert np.all(np.isfinite(res.x_best))


@pytest.mark.parametrize("algo", ALGOS)
def test_candidates_never_leave_the_bounds(algo):
    # narrow, asymmetric box; the unconstrained optimum lies outside it, so the
    # search presses against the upper bounds all the time
    bounds = np.array([[-1.0, 0.5], [2.0, 2.001], [-300.0, -299.0], [0.0, 1e-3], [-5.0, 5.0]])
    target = np.array([3.0, 10.0, 0.0, 1.0, -50.0])
    seen: list[np.ndarray] = []

    def f(X):
        seen.append(X)
        return np.sum((X - target) ** 2, axis=1)

    minimize(f, bounds, algo, budget=600, seed=4)
    X = np.concatenate(seen)
    assert np.all(X >= bounds[:, 0]) and np.all(X <= bounds[:, 1])
    assert np.all(np.isfinite(X))
    if algo in ("koa", "pso", "gwo"):  # these push through the walls and are held there
        assert np.any(X == bounds[:, 1])


@pytest.mark.parametrize(
    "bounds, match",
    [
        ([[0.0, 1.0], [2.0, 2.0]], r"bounds\[1\].*lower must be < upper"),
        ([[0.0, 1.0], [3.0, 2.0]], r"bounds\[1\].*lower must be < upper"),
        ([[0.0, np.nan]], r"bounds\[0\].*finite"),
        ([[-np.inf, 0.0]], r"bounds\[0\].*finite"),
        ([0.0, 1.0], r"bounds: shape"),
        (np.zeros((0, 2)), r"bounds: shape"),
        ("abc", r"bounds"),
    ],
)
def test_bad_bounds_are_named(bounds, match):
    with pytest.raises(OptimizerInputError, match=match):
        validate_bounds(bounds)


def test_bad_configuration_is_named():
    from hp_optimizer.ga import GA
    from hp_optimizer.koa import KOA

    rng = np.random.default_rng(0)
    b = SPHERE.bounds
    with pytest.raises(OptimizerInputError, match="budget"):
        KOA(b, pop_size=20, rng=rng, budget=19)
    with pytest.raises(OptimizerInputError, match="pop_size"):
        KOA(b, pop_size=1, rng=rng, budget=100)
    with pytest.raises(OptimizerInputError, match="rng"):
        KOA(b, budget=100)
    with pytest.raises(OptimizerInputError, match="unknown"):
        KOA(b, rng=rng, budget=100, mu_0=0.2)
    with pytest.raises(OptimizerInputError, match="variant"):
        KOA(b, rng=rng, budget=100, variant="matlab")
    with pytest.raises(OptimizerInputError, match="gamma"):
        KOA(b, rng=rng, budget=100, gamma=-1.0)
    with pytest.raises(OptimizerInputError, match="elites"):
        GA(b, pop_size=4, rng=rng, budget=100, elites=4)
    with pytest.raises(OptimizerInputError, match="algorithm"):
        get_algorithm("simplex")
    with pytest.raises(OptimizerInputError, match="seed"):
        minimize(SPHERE, b, "koa", budget=100, seed=None)


def test_protocol_misuse_and_bad_fitness_leave_state_unchanged():
    from hp_optimizer.koa import KOA

    opt = KOA(SPHERE.bounds, rng=np.random.default_rng(0), budget=40)
    with pytest.raises(OptimizerStateError):
        opt.tell(np.zeros(20))
    X = opt.ask()
    assert np.array_equal(opt.ask(), X)  # asking again returns the pending batch
    before = json.dumps(opt.state_dict())
    with pytest.raises(OptimizerInputError, match=r"fitness: expected shape \(20,\)"):
        opt.tell(np.zeros(19))
    with pytest.raises(OptimizerInputError, match="fitness"):
        opt.tell(["a"] * 20)
    assert json.dumps(opt.state_dict()) == before
    opt.tell(SPHERE.evaluate(X))
    opt.tell(SPHERE.evaluate(opt.ask()))
    assert opt.done
    with pytest.raises(OptimizerStateError, match="budget"):
        opt.ask()


def test_callback_sees_every_generation():
    seen: list[Progress] = []
    res = minimize(SPHERE, SPHERE.bounds, "pso", budget=130, seed=0, callback=seen.append)
    assert [p.generation for p in seen] == list(range(7))
    assert [p.evaluations for p in seen] == [20, 40, 60, 80, 100, 120, 130]
    assert seen[-1].f_best == res.f_best
    assert [p.f_best for p in seen] == list(res.history.best_fitness)


def test_algorithms_share_the_initial_population():
    # same seed -> same generation-0 sample in every algorithm (a fair comparison)
    firsts = {}
    for algo in ALGOS:
        opt = get_algorithm(algo)(SPHERE.bounds, rng=np.random.default_rng(9), budget=100)
        firsts[algo] = opt.ask()
    ref = firsts.pop("koa")
    for X in firsts.values():
        assert np.array_equal(X, ref)
