"""Tests of the paper's PSO (eqs. 32-39): convergence, invariants, one hand-checked step."""

from __future__ import annotations

import numpy as np
import pytest

from adaptquad.errors import ConfigError
from adaptquad.pso import ParticleSwarm, pso_minimize


def sphere(X):
    return np.sum(np.asarray(X) ** 2, axis=-1)


def rosenbrock(X):
    X = np.asarray(X)
    return 100.0 * (X[..., 1] - X[..., 0] ** 2) ** 2 + (1.0 - X[..., 0]) ** 2


def rastrigin(X):
    X = np.asarray(X)
    return 10.0 * X.shape[-1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=-1)


# ----------------------------------------------------------------------------- convergence
# The seeds below were chosen before looking at results (0 / 1 / 2). A scan of seeds 0-19 with
# these settings passed for all of them except Rosenbrock at 200 iterations (seed 8 gave
# |x - 1| = 2.2e-3), which is why the Rosenbrock test runs 300 iterations.


def test_sphere_converges():
    r = pso_minimize(sphere, [(-5, 5)] * 3, n_particles=30, max_iter=200, rng=0, vectorized=True)
    assert r.fun < 1e-8  # tolerance from the brief
    assert np.all(np.abs(r.x) < 1e-4)


def test_rosenbrock_converges():
    r = pso_minimize(
        rosenbrock, [(-2, 2)] * 2, n_particles=30, max_iter=300, rng=1, vectorized=True
    )
    assert np.max(np.abs(r.x - 1.0)) < 1e-3  # tolerance from the brief


def test_rastrigin_converges():
    r = pso_minimize(
        rastrigin, [(-5.12, 5.12)] * 2, n_particles=40, max_iter=300, rng=2, vectorized=True
    )
    assert r.fun < 1e-6  # global minimum 0 at the origin; tolerance from the brief


def test_non_vectorized_equals_vectorized():
    a = pso_minimize(sphere, [(-5, 5)] * 3, max_iter=20, rng=3)
    b = pso_minimize(sphere, [(-5, 5)] * 3, max_iter=20, rng=3, vectorized=True)
    np.testing.assert_array_equal(a.history_positions, b.history_positions)
    assert a.fun == b.fun


# ----------------------------------------------------------------------------- invariants
def test_invariants_with_paper_settings():
    bounds = [(0.0, 100.0), (0.0, 100.0), (0.0, 100.0)]
    # shifted sphere with the optimum outside the box: particles hit the walls
    r = pso_minimize(lambda X: sphere(X - 150.0), bounds, rng=4, vectorized=True)
    n, max_iter = 8, 100
    assert r.nfev == n * (max_iter + 1) == 808  # paper: 8 + 100 * 8
    assert r.nit == max_iter
    assert r.history_positions.shape == (max_iter + 1, n, 3)
    assert r.history_costs.shape == (max_iter + 1, n)
    assert r.history_best_cost.shape == (max_iter + 1,)
    assert np.all(r.history_positions >= 0.0) and np.all(r.history_positions <= 100.0)
    assert np.all(np.diff(r.history_best_cost) <= 0.0)
    assert r.fun == r.history_best_cost[-1] == np.min(r.history_costs)
    np.testing.assert_allclose(r.x, 100.0, atol=1e-6)  # the corner closest to 150


def test_positions_inside_bounds_and_history_monotone_rastrigin():
    lo, hi = np.array([-1.0, 2.0]), np.array([3.0, 2.5])
    r = pso_minimize(rastrigin, list(zip(lo, hi, strict=True)), max_iter=50, rng=5)
    P = r.history_positions
    assert np.all(P >= lo) and np.all(P <= hi)
    assert np.all(np.diff(r.history_best_cost) <= 0.0)


def test_ask_tell_state():
    s = ParticleSwarm([0, 0], [1, 1], n_particles=5, rng=0)
    assert np.all(np.isinf(s.personal_best_cost)) and s.n_evaluations == 0
    X0 = s.ask()
    np.testing.assert_array_equal(X0, s.ask())  # ask before tell is idempotent
    s.tell(sphere(X0))
    assert s.iteration == 0 and s.n_evaluations == 5
    np.testing.assert_array_equal(s.personal_best_position, X0)  # Step 1
    assert s.best_cost == np.min(sphere(X0))
    with pytest.raises(RuntimeError):
        s.tell(sphere(X0))
    s.tell(sphere(s.ask()))
    assert s.iteration == 1 and s.n_evaluations == 10
    assert len(s.history_best_cost) == len(s.history_positions) == len(s.history_costs) == 2


def test_first_ask_is_initial_uniform_population_zero_velocity():
    lo, hi = np.array([0.0, -3.0, 10.0]), np.array([1.0, 3.0, 20.0])
    s = ParticleSwarm(lo, hi, n_particles=6, rng=np.random.SeedSequence(11))
    expected = np.random.default_rng(np.random.SeedSequence(11)).uniform(lo, hi, size=(6, 3))
    np.testing.assert_array_equal(s.ask(), expected)
    np.testing.assert_array_equal(s.velocities, 0.0)


def test_one_iteration_by_hand():
    """Eq. 38 / 39 for one iteration, recomputed from a re-created generator."""
    lo, hi = np.array([-5.0, -5.0]), np.array([5.0, 5.0])
    n, w0, alpha, xi1, xi2 = 4, 0.9, 0.5, 1.5, 0.7
    f = lambda X: sphere(X - 1.0)  # noqa: E731
    s = ParticleSwarm(lo, hi, n_particles=n, w0=w0, alpha=alpha, xi1=xi1, xi2=xi2, rng=123)
    X0 = s.ask()
    c0 = f(X0)
    s.tell(c0)
    X1 = s.ask()

    g = np.random.default_rng(123)
    x0 = g.uniform(lo, hi, size=(n, 2))
    r1 = g.random((n, 2))
    r2 = g.random((n, 2))
    np.testing.assert_array_equal(x0, X0)
    gbest = x0[np.argmin(c0)]
    w1 = w0 * alpha  # Step 3
    v1 = w1 * 0.0 + r1 * xi1 * (x0 - x0) + r2 * xi2 * (gbest - x0)  # eq. 38, pbest = x0, v0 = 0
    x1 = np.clip(v1 + x0, lo, hi)  # eq. 39 + bound clip
    np.testing.assert_allclose(X1, x1, rtol=0, atol=1e-15)
    assert s.inertia == w1

    # second step: personal bests now differ from the positions
    c1 = f(X1)
    s.tell(c1)
    X2 = s.ask()
    better = c1 < c0
    pbest = np.where(better[:, None], x1, x0)
    pcost = np.where(better, c1, c0)
    gbest = pbest[np.argmin(pcost)]
    v1[(x1 <= lo) | (x1 >= hi)] = 0.0
    r1 = g.random((n, 2))
    r2 = g.random((n, 2))
    w2 = w1 * alpha
    v2 = w2 * v1 + r1 * xi1 * (pbest - x1) + r2 * xi2 * (gbest - x1)  # eq. 38
    np.testing.assert_allclose(X2, np.clip(v2 + x1, lo, hi), rtol=0, atol=1e-14)  # eq. 39


def test_wall_stops_velocity():
    # optimum far outside: after the first move some particles hit the upper wall
    s = ParticleSwarm([0.0], [1.0], n_particles=8, rng=0)
    for _ in range(5):
        X = s.ask()
        s.tell(-X[:, 0] * 1e3)
    at_wall = s.positions >= 1.0
    assert at_wall.any()
    np.testing.assert_array_equal(s.velocities[at_wall], 0.0)


def test_strict_improvement_and_first_index_ties():
    s = ParticleSwarm([0, 0], [1, 1], n_particles=3, rng=0)
    X0 = s.ask()
    s.tell([2.0, 1.0, 1.0])
    assert s.best_cost == 1.0
    np.testing.assert_array_equal(s.best_position, X0[1])  # first index on ties
    s.ask()
    s.tell([2.0, 1.0, 0.5])  # equal costs do not replace the personal bests
    np.testing.assert_array_equal(s.personal_best_position[:2], X0[:2])
    assert s.best_cost == 0.5


def test_non_finite_costs_never_best():
    s = ParticleSwarm([0, 0], [1, 1], n_particles=4, rng=0)
    s.ask()
    s.tell([np.nan, -np.inf, np.inf, 3.0])
    assert s.best_cost == 3.0 and s._best_index == 3
    np.testing.assert_array_equal(s.history_costs[0], [np.inf, np.inf, np.inf, 3.0])

    r = pso_minimize(lambda x: np.nan, [(0, 1)], max_iter=3, rng=0)
    assert r.fun == np.inf and not r.success


# ----------------------------------------------------------------------------- determinism
def test_same_seed_same_result_different_seed_differs():
    kw = dict(n_particles=8, max_iter=30, vectorized=True)
    a = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, rng=7, **kw)
    b = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, rng=7, **kw)
    c = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, rng=8, **kw)
    np.testing.assert_array_equal(a.history_positions, b.history_positions)
    np.testing.assert_array_equal(a.history_costs, b.history_costs)
    assert a.fun == b.fun
    assert not np.array_equal(a.history_positions, c.history_positions)
    # a Generator and a SeedSequence work too
    d = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, rng=np.random.default_rng(7), **kw)
    np.testing.assert_array_equal(a.history_positions, d.history_positions)


# ----------------------------------------------------------------------------- thresholds
def test_thresholds_early_stop_changes_nothing():
    calls = []

    def early(X, pbest):
        f = rastrigin(X)
        calls.append(pbest.copy())
        # "stopped early": any value >= pbest is allowed for a particle that cannot improve
        return np.where(f >= pbest, np.maximum(f, pbest) + 1e9, f)

    kw = dict(n_particles=8, max_iter=40, rng=9, vectorized=True)
    plain = pso_minimize(rastrigin, [(-5.12, 5.12)] * 3, **kw)
    thr = pso_minimize(early, [(-5.12, 5.12)] * 3, thresholds=True, **kw)
    assert np.all(np.isinf(calls[0]))  # inf on the first evaluation
    np.testing.assert_array_equal(plain.history_positions, thr.history_positions)
    np.testing.assert_array_equal(plain.history_best_cost, thr.history_best_cost)
    np.testing.assert_array_equal(plain.x, thr.x)
    assert plain.fun == thr.fun


def test_thresholds_non_vectorized():
    def early(x, p):
        assert np.ndim(p) == 0
        f = float(sphere(x))
        return f if f < p else p  # a particle that cannot improve reports exactly its pbest

    a = pso_minimize(sphere, [(-5, 5)] * 2, max_iter=15, rng=1)
    b = pso_minimize(early, [(-5, 5)] * 2, max_iter=15, rng=1, thresholds=True)
    np.testing.assert_array_equal(a.history_positions, b.history_positions)


# ----------------------------------------------------------------------------- misc API
def test_callback_stops():
    seen = []

    def cb(res):
        seen.append((res.nit, res.fun))
        return res.nit == 5

    r = pso_minimize(sphere, [(-1, 1)] * 2, max_iter=100, rng=0, callback=cb, vectorized=True)
    assert r.nit == 5 and r.nfev == 8 * 6 and len(seen) == 5
    assert r.history_positions.shape[0] == 6
    assert "callback" in r.message.lower()


@pytest.mark.parametrize(
    "bounds",
    [[(1, 0)], [(0, 0)], [(0, np.inf)], [(np.nan, 1)], [], [(0, 1, 2)], "ab"],
)
def test_bad_bounds(bounds):
    with pytest.raises(ConfigError):
        pso_minimize(sphere, bounds)


def test_bad_settings():
    with pytest.raises(ConfigError):
        pso_minimize(sphere, [(0, 1)], n_particles=0)
    with pytest.raises(ConfigError):
        pso_minimize(sphere, [(0, 1)], max_iter=-1)
    with pytest.raises(ConfigError):
        ParticleSwarm([0], [1], xi1=np.nan)
    s = ParticleSwarm([0], [1], n_particles=3, rng=0)
    s.ask()
    with pytest.raises(ConfigError):
        s.tell([1.0, 2.0])
