"""GA, PSO and GWO building blocks behave as their standard definitions say."""

from __future__ import annotations

import numpy as np
import pytest

from hp_optimizer.ga import GAParams, elitist_survival, polynomial_mutation, sbx_crossover, tournament_select
from hp_optimizer.gwo import gwo_a, gwo_leaders, gwo_move
from hp_optimizer.optimize import minimize
from hp_optimizer.pso import PSOParams, pso_inertia, pso_move
from hp_optimizer.testfunctions import shifted_rastrigin


def test_tournament_prefers_the_fitter():
    rng = np.random.default_rng(0)
    f = np.arange(10.0)
    assert np.all(tournament_select(f, 200, 10**3, rng) == 0)  # huge tournaments: the best wins
    wins = tournament_select(f, 20000, 2, rng)
    counts = np.bincount(wins, minlength=10) / 20000
    # binary tournament with replacement: P(rank k wins) = (2 (N - k) - 1) / N^2
    expected = (2 * (10 - np.arange(10)) - 1) / 100
    assert np.allclose(counts, expected, atol=0.01)


def test_sbx_children_stay_in_box_and_preserve_the_mean():
    rng = np.random.default_rng(1)
    lb, ub = np.zeros(3), np.ones(3)
    p1 = rng.random((5000, 3)) * 0.2 + 0.4
    p2 = rng.random((5000, 3)) * 0.2 + 0.4
    c1, c2 = sbx_crossover(p1, p2, 15.0, 1.0, lb, ub, rng)
    assert np.allclose(c1 + c2, p1 + p2)  # SBX is mean preserving (no clipping needed here)
    edge1, edge2 = np.zeros((100, 3)), np.ones((100, 3))
    c1, c2 = sbx_crossover(edge1, edge2, 0.0, 1.0, lb, ub, rng)
    assert np.all((c1 >= 0) & (c1 <= 1) & (c2 >= 0) & (c2 <= 1))


def test_polynomial_mutation_stays_in_box_and_is_local():
    rng = np.random.default_rng(2)
    lb, ub = np.array([-1.0, 10.0]), np.array([1.0, 20.0])
    X = np.vstack([np.tile(lb, (500, 1)), np.tile(ub, (500, 1)), np.tile([0.0, 15.0], (500, 1))])
    Y = polynomial_mutation(X, 20.0, 1.0, lb, ub, rng)
    assert np.all((Y >= lb) & (Y <= ub))
    assert np.all(Y[1000:] != X[1000:])  # p_m = 1 mutates every interior entry
    # on a bound the bounded form can only move inwards, which it does half the time
    assert 0.4 < np.mean(Y[:500] > lb) < 0.6 and 0.4 < np.mean(Y[500:1000] < ub) < 0.6
    # eta_m = 20: the typical step is a few percent of the range
    step = np.abs(Y - X)[1000:] / (ub - lb)
    assert 0.01 < np.median(step) < 0.1


def test_elitist_survival():
    X = np.arange(5.0)[:, None]
    f = np.array([5.0, 1.0, 4.0, 2.0, 3.0])
    Xo = 10 + np.arange(5.0)[:, None]
    fo = np.array([9.0, 0.5, 8.0, 7.0, 6.0])
    Xn, fn = elitist_survival(X, f, Xo, fo, elites=2)
    assert fn.tolist() == [1.0, 2.0, 0.5, 6.0, 7.0]
    assert Xn[:, 0].tolist() == [1.0, 3.0, 11.0, 14.0, 13.0]
    # truncated generation: 2 offspring, the next best parents fill the rest
    Xn, fn = elitist_survival(X, f, Xo[:2], fo[:2], elites=2)
    assert fn.tolist() == [1.0, 2.0, 0.5, 9.0, 3.0]


def test_ga_params_default_and_validation():
    p = GAParams()
    assert (p.tournament, p.p_crossover, p.eta_c, p.p_mutation, p.eta_m, p.elites) == (2, 0.9, 15.0, None, 20.0, 2)
    with pytest.raises(ValueError, match="p_crossover"):
        GAParams(p_crossover=1.5)


def test_pso_schedule_and_clamp():
    assert pso_inertia(0, 1000) == 0.9 and pso_inertia(1000, 1000) == pytest.approx(0.4)
    assert pso_inertia(500, 1000) == pytest.approx(0.65)
    rng = np.random.default_rng(3)
    lb, ub = np.zeros(2), np.array([1.0, 10.0])
    X = np.full((50, 2), 0.5)
    V = np.full((50, 2), 100.0)  # far above the clamp
    Xn, Vn = pso_move(X, V, X, X[0], 0.9, PSOParams(), lb, ub, rng)
    vmax = 0.2 * (ub - lb)
    assert np.all(np.abs(Vn) <= vmax)
    assert np.all((Xn >= lb) & (Xn <= ub))
    # coordinate 0 hit the wall (0.5 + 0.2 clamp -> 0.7 inside); coordinate 1: 0.5 + 2 = 2.5 inside
    assert np.allclose(Xn, X + vmax)
    Xw, Vw = pso_move(np.full((3, 2), 0.95), np.full((3, 2), 1.0), np.full((3, 2), 0.95), np.array([0.95, 0.95]),
                      1.0, PSOParams(), lb, ub, rng)
    assert np.all(Xw[:, 0] == 1.0) and np.all(Vw[:, 0] == 0.0)  # absorbing wall


def test_gwo_schedule_leaders_and_contraction():
    assert gwo_a(0, 1000) == 2.0 and gwo_a(1000, 1000) == 0.0 and gwo_a(250, 1000) == 1.5
    lx = np.array([[0.0], [1.0], [2.0]])
    lf = np.array([0.0, 1.0, 2.0])
    nx, nf = gwo_leaders(lx, lf, np.array([[5.0], [6.0]]), np.array([0.5, -1.0]))
    assert nf.tolist() == [-1.0, 0.0, 0.5] and nx[:, 0].tolist() == [6.0, 0.0, 5.0]
    # a = 0: every wolf jumps exactly onto the leaders' mean
    rng = np.random.default_rng(4)
    leaders = np.array([[1.0, 2.0], [3.0, 2.0], [2.0, 5.0]])
    Xn = gwo_move(rng.random((10, 2)) * 10, leaders, 0.0, np.zeros(2), np.full(2, 10.0), rng)
    assert np.allclose(Xn, leaders.mean(axis=0))


@pytest.mark.parametrize("algo", ["ga", "pso", "gwo"])
def test_baselines_improve_steadily(algo):
    fn = shifted_rastrigin(10)
    res = minimize(fn, fn.bounds, algo, budget=2020, seed=0)
    bf = res.history.best_fitness
    assert bf[-1] < 0.5 * bf[0]
