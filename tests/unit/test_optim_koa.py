"""KOA: the control functions, masses, guards, variants, invariance and long-budget fidelity."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hp_optimizer.koa import (
    KOA,
    KOAParams,
    koa_a2,
    koa_candidates,
    koa_handle_bounds,
    koa_masses,
    koa_mu,
    koa_speed_mu,
    minmax_normalise,
)
from hp_optimizer.optimize import minimize
from hp_optimizer.testfunctions import shifted_ackley, shifted_rastrigin, shifted_sphere


def test_mu_schedule():
    assert koa_mu(0, 1000) == pytest.approx(0.1, rel=1e-15)
    assert koa_mu(500, 1000) == pytest.approx(5.53e-5, rel=1e-3)
    assert koa_mu(500, 1000) == pytest.approx(0.1 * math.exp(-7.5), rel=1e-14)
    assert koa_mu(1000, 1000) == pytest.approx(0.1 * math.exp(-15.0), rel=1e-14)
    assert np.all(np.diff(koa_mu(np.arange(1001), 1000)) < 0)


@pytest.mark.parametrize("t_max, t_c", [(1000, 3), (49975, 3), (1000, 1), (999, 5)])
def test_a2_sawtooth_has_t_c_cycles(t_max, t_c):
    t = np.arange(t_max)  # the evaluation indices of one run
    a2 = koa_a2(t, t_max, t_c)
    assert a2[0] == -1.0
    assert np.all(a2 <= -1.0) and np.all(a2 > -2.0)
    resets = np.flatnonzero(np.diff(a2) > 0) + 1
    assert resets.size + 1 == t_c  # the run starts a cycle, then T_c - 1 resets
    period = t_max / t_c
    assert np.allclose(resets, np.ceil(period * np.arange(1, t_c)), atol=1)
    # between resets a2 falls linearly from -1 towards -2
    seg = a2[: resets[0] if resets.size else t_max]
    assert np.allclose(np.diff(seg), -1.0 / period)


def test_masses_properties():
    rng = np.random.default_rng(0)
    for _ in range(50):
        f = rng.normal(size=25) * 10 ** rng.uniform(-3, 3)
        ms, m = koa_masses(f, f.min(), rng.random(25))
        assert np.all(ms >= 0) and np.all(m >= 0)
        assert m.sum() == pytest.approx(1.0, rel=1e-12)
        assert np.argmax(m) == np.argmin(f)
        assert m[np.argmax(f)] == 0.0
        assert np.all(ms <= m.max() + 1e-15)  # MS_i = r_i * m_best


def test_masses_guards():
    with np.errstate(all="raise"):
        ms, m = koa_masses(np.full(6, 3.25), 3.25, np.full(6, 0.5))
        assert np.allclose(m, 1 / 6) and np.allclose(ms, 0.5 / 6)
        f = np.array([1.0, np.nan, 0.5, np.inf, -np.inf, 2.0])
        ms, m = koa_masses(f, 0.5, np.ones(6))
        assert np.all(np.isfinite(ms)) and np.all(np.isfinite(m))
        assert m[[1, 3, 4]].tolist() == [0.0, 0.0, 0.0]  # non-finite = the worst
        assert m.sum() == pytest.approx(1.0) and np.argmax(m) == 2
        ms, m = koa_masses(np.full(4, np.nan), np.inf, np.ones(4))
        assert np.allclose(m, 0.25)
    assert minmax_normalise(np.array([2.0, 2.0, 2.0])).tolist() == [0.0, 0.0, 0.0]
    assert minmax_normalise(np.array([1.0, 3.0, 2.0])).tolist() == [0.0, 1.0, 0.5]


def test_speed_mu_reuse_follows_the_authors_sweep():
    M = np.array([0.11, 0.22, 0.33, 0.44, 0.55, 0.66])
    took = np.array([False, True, False, True, True, False])
    assert koa_speed_mu(1e-3, M, took, reuse=True).tolist() == [1e-3, 1e-3, 0.22, 0.22, 0.44, 0.55]
    assert koa_speed_mu(1e-3, M, took, reuse=False).tolist() == [1e-3] * 6
    assert koa_speed_mu(1e-3, M, np.zeros(6, bool), reuse=True).tolist() == [1e-3] * 6


def test_bounds_handling_redraw_or_clip():
    lb, ub = np.array([0.0, 0.0, 0.0]), np.array([1.0, 2.0, 3.0])
    X = np.array([[-1.0, 1.0, 9.0], [-1.0, 1.0, 9.0]])
    val = np.full((2, 3), 0.25)
    out = koa_handle_bounds(X, lb, ub, np.array([True, False]), val)
    assert out.tolist() == [[0.25, 1.0, 0.75], [0.0, 1.0, 3.0]]  # row 0 re-drawn, row 1 clipped


def _run_batches(objective, variant="code", seed=0, budget=400, dim=10):
    fn = shifted_rastrigin(dim)
    opt = KOA(fn.bounds, pop_size=20, rng=np.random.default_rng(seed), budget=budget, variant=variant)
    batches = []
    while not opt.done:
        X = opt.ask()
        batches.append(X)
        opt.tell(objective(fn, X))
    return batches, opt.result()


def test_affine_fitness_map_gives_identical_trajectory():
    # an integer-valued objective makes 3 f + 7 exact, so the trajectory must be bit-identical
    b1, r1 = _run_batches(lambda fn, X: np.floor(100 * fn(X)))
    b2, r2 = _run_batches(lambda fn, X: 3.0 * np.floor(100 * fn(X)) + 7.0)
    assert len(b1) == len(b2)
    for x1, x2 in zip(b1, b2):
        assert np.array_equal(x1, x2)
    assert r2.f_best == 3.0 * r1.f_best + 7.0
    # a continuous objective: equal up to rounding of the fitness arithmetic
    b1, r1 = _run_batches(lambda fn, X: fn(X), budget=200)
    b2, r2 = _run_batches(lambda fn, X: 3.0 * fn(X) + 7.0, budget=200)
    for x1, x2 in zip(b1, b2):
        assert np.allclose(x1, x2, rtol=1e-9, atol=1e-12)
    # a non-affine monotone map changes the masses and hence the trajectory
    b3, _ = _run_batches(lambda fn, X: np.floor(100 * fn(X)) ** 2)
    assert not all(np.array_equal(x1, x3) for x1, x3 in zip(b1, b3))


def test_variants_differ_and_both_improve():
    fn = shifted_sphere(10)
    code = minimize(fn, fn.bounds, "koa", budget=2020, seed=1, variant="code")
    paper = minimize(fn, fn.bounds, "koa", budget=2020, seed=1, variant="paper")
    assert code.x_best.tobytes() != paper.x_best.tobytes()
    start = code.history.best_fitness[0]
    assert code.f_best < 1e-2 * start and paper.f_best < 1e-2 * start


def test_boundary_rule_of_each_variant():
    # Many candidates overshoot the box. 'paper' clips every violating coordinate onto
    # the bound; 'code' re-draws the violators of about half of the candidates instead,
    # so far fewer coordinates end exactly on a bound.
    lb, ub = np.zeros(4), np.ones(4)
    rng = np.random.default_rng(3)
    N = 400
    X = rng.random((N, 4))
    f = np.sum((X - 5.0) ** 2, axis=1)
    k = int(np.argmin(f))
    e, T = rng.random(N), np.abs(rng.standard_normal(N))
    on_bound = {}
    for variant in ("code", "paper"):
        Xn = koa_candidates(X, f, X[k], f[k], e, T, 0, 1000, lb, ub, N, KOAParams(variant=variant),
                            np.random.default_rng(4))
        assert Xn.shape == (N, 4) and np.all((Xn >= lb) & (Xn <= ub))
        on_bound[variant] = np.mean((Xn == lb) | (Xn == ub))
    assert on_bound["paper"] > 0.1
    assert on_bound["code"] < 0.8 * on_bound["paper"]


def test_elitism_keeps_each_slot_and_the_sun():
    res = minimize(shifted_rastrigin(10), shifted_rastrigin(10).bounds, "koa", budget=1020, seed=6)
    pf = res.history.population_fitness
    assert np.all(np.diff(pf, axis=0) <= 0)  # eq. 30: a slot only ever improves
    assert np.array_equal(pf.min(axis=1), res.history.best_fitness)  # the Sun is in the population


def test_constant_objective_no_nan():
    fn = shifted_sphere(5)
    seen = []

    def f(X):
        seen.append(X)
        return np.full(X.shape[0], 4.0)

    with np.errstate(invalid="raise", divide="raise", over="raise"):
        for variant in ("code", "paper"):
            res = minimize(f, fn.bounds, "koa", budget=300, seed=0, variant=variant)
            assert res.f_best == 4.0 and res.evaluations == 300
    X = np.concatenate(seen)
    assert np.all(np.isfinite(X)) and np.all((X >= fn.bounds[:, 0]) & (X <= fn.bounds[:, 1]))


def test_not_shift_invariant_in_x():
    # moving the problem (and its box) changes KOA's trajectory, as koa.md says
    f0 = shifted_sphere(6)
    moved = shifted_sphere(6)
    d = 7.0
    r0 = minimize(f0, f0.bounds, "koa", budget=300, seed=2)
    r1 = minimize(lambda X: moved(X - d), moved.bounds + d, "koa", budget=300, seed=2)
    assert not np.allclose(r0.x_best + d, r1.x_best, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------
# long-budget fidelity (N = 25, 50 000 evaluations, 30-D); ~1.3 s per run
# ---------------------------------------------------------------------------


def _long_runs(fn, seeds, variant="code"):
    out = []
    for s in seeds:
        out.append(minimize(fn, fn.bounds, "koa", budget=50_000, seed=s, pop_size=25, variant=variant).f_best)
    return np.array(out)


@pytest.mark.slow(seconds=15)
def test_fidelity_sphere_long_budget():
    t0 = time.perf_counter()
    f = _long_runs(shifted_sphere(30), range(10))
    print(f"\nKOA shifted Sphere 30-D, N=25, 50k evals: median {np.median(f):.3g}, max {f.max():.3g} "
          f"({time.perf_counter() - t0:.1f} s)")
    assert np.all(f < 1e-15)


@pytest.mark.slow(seconds=23)
def test_fidelity_ackley_long_budget():
    # The authors' figure (~4e-10 median, koa.md) is for Ackley centred at the origin,
    # the usual benchmark setting; KOA is not shift-invariant (eqs. 13a/13b mix absolute
    # positions and r*ub - lb), and neither this batch KOA nor a literal sequential port
    # of the authors' loop gets past the first ring of local minima (~0.9-2) when the
    # optimum is moved off the origin, so the fidelity check uses the centred function
    # and the shifted case is pinned as a known property below.
    t0 = time.perf_counter()
    centred = _long_runs(shifted_ackley(30, shift=np.zeros(30)), range(10))
    t1 = time.perf_counter()
    print(f"\nKOA Ackley 30-D at origin, N=25, 50k evals: median {np.median(centred):.3g}, "
          f"values {np.array2string(centred, precision=2)} ({t1 - t0:.1f} s)")
    assert np.median(centred) < 1e-8
    shifted = _long_runs(shifted_ackley(30), range(5))
    print(f"KOA shifted Ackley 30-D: median {np.median(shifted):.3g} ({time.perf_counter() - t1:.1f} s)")
    assert np.median(shifted) > 1e-3
