"""Tests of the search space and the optimizer layer (adaptquad.space, adaptquad.optimizers).

No flight kernel: every objective here is a NumPy test function evaluated on a whole generation.

Convergence tests run every case on the seeds 0-4 and assert on the *median* of the five best
costs, so one unlucky seed does not decide a test and the numbers are not tuned to one seed.
The tolerances come from scans of seeds 0-19 at the same budgets (numbers beside each case);
each tolerance is at least 10x above the median measured over the 20 seeds, and far below what
the random baseline reaches at the same budget.
"""

from __future__ import annotations

import functools
import io
import json
import pickle
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest
from scipy.optimize import differential_evolution
from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

from adaptquad.errors import ConfigError
from adaptquad.optimizers import (
    METHODS,
    make_optimizer,
    minimize,
    restore_optimizer,
    run_optimizer,
    seed_sequence,
)
from adaptquad.pso import ParticleSwarm
from adaptquad.space import SearchSpace

SEEDS = range(5)


# ----------------------------------------------------------------------------- test functions
def sphere(X):
    """Sphere with its minimum 0 at (1.234, ...), not at the centre of the box."""
    return np.sum((X - 1.234) ** 2, axis=1)


def rosenbrock(X):
    """Minimum 0 at (1, ..., 1); for d = 4..7 also a local minimum near f = 3.99."""
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


RASTRIGIN_SHIFT = np.array([1.3, -0.7, 2.1])


def rastrigin(X):
    """Shifted Rastrigin: minimum 0 at RASTRIGIN_SHIFT; every other local minimum has f >= 0.99."""
    Z = X - RASTRIGIN_SHIFT[: X.shape[1]]
    return 10.0 * Z.shape[1] + np.sum(Z**2 - 10.0 * np.cos(2.0 * np.pi * Z), axis=1)


PROBLEMS = {  # name: (function, box half-width or (low, high), dimension)
    "sphere3": (sphere, (-5.0, 5.0), 3),
    "sphere10": (sphere, (-5.0, 5.0), 10),
    "rosen3": (rosenbrock, (-2.0, 2.0), 3),
    "rosen5": (rosenbrock, (-2.0, 2.0), 5),
    "rastrigin3": (rastrigin, (-5.12, 5.12), 3),
}


def unit_objective(problem):
    """The problem as a cost of unit-cube points (through a linear SearchSpace)."""
    f, (lo, hi), d = PROBLEMS[problem]
    space = SearchSpace([f"x{i}" for i in range(d)], [lo] * d, [hi] * d)
    return (lambda U: f(space.to_gains(U))), d


@functools.cache
def best_cost(method, problem, budget, seed):
    f, d = unit_objective(problem)
    return run_optimizer(make_optimizer(method, d, rng=seed), f, budget).fun


def median_best(method, problem, budget):
    return float(np.median([best_cost(method, problem, budget, s) for s in SEEDS]))


# ----------------------------------------------------------------------------- search space
def test_space_corners_are_exact():
    lo = [0.1, -3.0, 1e-2, 3e-5]
    hi = [0.3, 7.0, 5e2, 0.7]
    s = SearchSpace(["a", "b", "lambda", "gamma1.phi"], lo, hi, ["linear", "linear", "log", "log"])
    corners = s.to_gains(np.array([[0.0] * 4, [1.0] * 4]))
    np.testing.assert_array_equal(corners[0], lo)  # bit for bit
    np.testing.assert_array_equal(corners[1], hi)
    np.testing.assert_array_equal(s.to_unit(np.array([lo, hi])), [[0.0] * 4, [1.0] * 4])
    # mixed corners too
    U = np.array([[0.0, 1.0, 0.0, 1.0], [1.0, 0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(s.to_gains(U), np.where(U == 0.0, lo, hi))


def test_space_round_trips():
    s = SearchSpace(
        ["a", "b", "c", "d"],
        [0.1, -3.0, 1e-2, 3e-5],
        [0.3, 7.0, 5e2, 0.7],
        ["linear", "linear", "log", "log"],
    )
    U = np.random.default_rng(0).random((2000, 4))
    assert np.max(np.abs(s.to_unit(s.to_gains(U)) - U)) < 1e-12
    X = s.to_gains(U)
    width = s.upper - s.lower
    err = np.abs(s.to_gains(s.to_unit(X)) - X)
    rel = np.where(np.array(s.scales) == "log", err / np.abs(X), err / width)
    assert np.max(rel) < 1e-12  # measured: 3e-15
    assert np.all(s.contains(X))


def test_log_scale_is_log_uniform():
    s = SearchSpace(["lambda"], [1e-2], [5e2], "log")
    np.testing.assert_allclose(s.to_gains([[0.5]])[0, 0], np.sqrt(1e-2 * 5e2), rtol=1e-14)
    np.testing.assert_allclose(s.to_gains([[0.25]])[0, 0], 1e-2 * (5e4) ** 0.25, rtol=1e-14)
    # the fraction of a uniform sample of the cube below 1.0 is log(1/0.01) / log(5e4)
    X = s.to_gains(np.random.default_rng(1).random((100_000, 1)))
    assert abs(np.mean(X < 1.0) - np.log(100) / np.log(5e4)) < 0.01  # 0.426
    # a linear box of the same size puts only 0.2 % of its volume below 1
    lin = SearchSpace(["lambda"], [1e-2], [5e2])
    assert np.mean(lin.to_gains(np.random.default_rng(1).random((100_000, 1))) < 1.0) < 0.003


def test_space_is_vectorised_and_serialisable():
    s = SearchSpace(["lambda", "gamma1", "k_d"], [1e-2] * 3, [5e2] * 3, {"lambda": "log"})
    assert s.scales == ("log", "linear", "linear")
    assert s.to_gains(np.full(3, 0.5)).shape == (3,)
    assert s.to_gains(np.full((4, 5, 3), 0.5)).shape == (4, 5, 3)
    assert SearchSpace.from_dict(json.loads(json.dumps(s.as_dict()))) == s
    assert s.gains_dict(s.upper) == {"lambda": 5e2, "gamma1": 5e2, "k_d": 5e2}
    # out-of-cube points are clipped into the box, out-of-box gains map outside the cube
    np.testing.assert_array_equal(s.to_gains([[-1.0, 2.0, 0.0]]), [[1e-2, 5e2, 1e-2]])
    assert s.to_unit([[5e2, 1e3, 1e-2]])[0, 1] > 1.0


@pytest.mark.parametrize(
    "names, lower, upper, scale, field",
    [
        (["a", "a"], [0, 0], [1, 1], "linear", "tuning.names"),
        ([], [], [], "linear", "tuning.names"),
        (["a", ""], [0, 0], [1, 1], "linear", "tuning.names"),
        (["a", "b"], [0, 2], [1, 1], "linear", "tuning.box"),
        (["a", "b"], [0, 1], [1, 1], "linear", "tuning.box"),
        (["a", "b"], [0, 0], [1, np.inf], "linear", "tuning.box"),
        (["a", "b"], [0, 0, 0], [1, 1, 1], "linear", "tuning.box"),
        (["a", "b"], [0, 1e-2], [1, 1], "log", "tuning.box"),  # log needs lower > 0
        (["a", "b"], [1e-3, -1], [1, 1], ["log", "log"], "tuning.box"),
        (["a", "b"], [1, 1], [2, 2], "cubic", "tuning.scale"),
        (["a", "b"], [1, 1], [2, 2], ["log"], "tuning.scale"),
        (["a", "b"], [1, 1], [2, 2], {"c": "log"}, "tuning.scale"),
    ],
)
def test_space_errors_name_the_field(names, lower, upper, scale, field):
    with pytest.raises(ConfigError) as e:
        SearchSpace(names, lower, upper, scale)
    assert e.value.field == field


# ----------------------------------------------------------------------------- convergence
# (method, problem, budget, tolerance on the median of seeds 0-4)
# measured over seeds 0-19 at these budgets: median / max
CONVERGENCE = [
    ("cmaes", "sphere3", 3000, 1e-10),  # 6.5e-16 / 5.3e-15
    ("cmaes", "sphere10", 6000, 1e-10),  # 1.6e-14 / 6.7e-14
    ("cmaes", "rosen3", 6000, 1e-10),  # 8.6e-16 / 3.0e-15
    ("cmaes", "rosen5", 6000, 1e-10),  # 6.3e-15 / 1.8e-14
    ("de", "sphere3", 3000, 1e-10),  # 4.8e-18 / 3.8e-16
    ("de", "sphere10", 6000, 1e-8),  # 7.7e-12 / 2.8e-10
    ("de", "rosen3", 6000, 1e-10),  # 7.3e-21 / 6.8e-19
    ("de", "rosen5", 6000, 1e-4),  # 5.0e-7 / 4.0 (4 of 20 seeds stop in the local minimum)
    ("spso", "sphere3", 3000, 1e-10),  # 5.2e-16 / 3.0e-14
    ("spso", "sphere10", 6000, 1e-10),  # 5.0e-16 / 1.0e-14
    ("spso", "rosen3", 6000, 0.05),  # 6.1e-3 / 2.2e-2: PSO crawls along Rosenbrock's valley
    ("spso", "rosen5", 6000, 1.0),  # 0.20 / 4.0
    ("paper-pso", "sphere3", 808, 1e-4),  # its own budget: 8.0e-8 / 4.4e-6
]


@pytest.mark.parametrize("method, problem, budget, tol", CONVERGENCE)
def test_converges(method, problem, budget, tol):
    assert median_best(method, problem, budget) < tol


@pytest.mark.parametrize("method", ["cmaes", "de", "spso"])
def test_shifted_rastrigin_finds_the_global_basin(method):
    # Runs ending in the global basin (f < 1e-3; every other local minimum has f >= 0.99) at
    # 6,000 evaluations, seeds 0-19: de 17, spso 15, cmaes 14 (IPOP; BIPOP: 8), random 0 (its
    # best: 0.067). Seeds 0-9 here: de 9, spso 8, cmaes 5. Asserting 4 of 10 leaves a margin
    # for a method whose success rate is 0.7 (P(X >= 4) = 0.99) but not for one at 0.2.
    seeds = range(10)
    costs = np.array([best_cost(method, "rastrigin3", 6000, s) for s in seeds])
    assert np.sum(costs < 1e-3) >= 4
    rand = np.array([best_cost("random", "rastrigin3", 6000, s) for s in seeds])
    assert np.all(rand > 1e-3) and np.median(rand) > 1.0  # measured median 3.7


@pytest.mark.parametrize("problem", ["sphere3", "sphere10", "rosen3", "rosen5"])
@pytest.mark.parametrize("method", ["cmaes", "de", "spso"])
def test_beats_random_at_equal_budget(method, problem):
    budget = 3000 if problem == "sphere3" else 6000
    ours = median_best(method, problem, budget)
    rand = median_best("random", problem, budget)
    # random at these budgets (median of seeds 0-19): sphere3 0.12, sphere10 13, rosen3 0.58,
    # rosen5 14 -- the optimizers are at least 10x better (spso on rosen5, the weakest, ~60x)
    assert ours < rand / 10


def test_cmaes_beats_random_on_rosenbrock_small_budget():
    f, d = unit_objective("rosen5")
    for seed in SEEDS:
        c = run_optimizer(make_optimizer("cmaes", d, rng=seed), f, 1500).fun
        r = run_optimizer(make_optimizer("random", d, rng=seed), f, 1500).fun
        assert c < r


# ----------------------------------------------------------------------------- protocol
ALL = list(METHODS)


def drive(opt, f, generations):
    asked, told = [], []
    for _ in range(generations):
        X = opt.ask()
        c = f(X)
        opt.tell(c)
        asked.append(X)
        told.append(np.asarray(c, dtype=float))
    return asked, told


def bowl(U):
    return np.sum((U - 0.3) ** 2, axis=1)


@pytest.mark.parametrize("method", ALL)
def test_ask_tell_protocol(method):
    opt = make_optimizer(method, 4, rng=1)
    X = opt.ask()
    assert X.shape == (opt.popsize, 4)
    assert np.all((X >= 0.0) & (X <= 1.0))
    np.testing.assert_array_equal(opt.ask(), X)  # ask twice: same generation
    assert opt.pending and opt.n_evaluations == 0 and opt.best_position is None
    with pytest.raises(ConfigError) as e:
        opt.tell(np.zeros(X.shape[0] + 1))
    assert e.value.field == "costs"
    opt.tell(bowl(X))
    with pytest.raises(RuntimeError):
        opt.tell(bowl(X))  # tell without ask
    assert opt.n_evaluations == X.shape[0] and opt.n_generations == 1
    assert opt.best_cost == np.min(bowl(X))
    np.testing.assert_array_equal(opt.best_position, X[np.argmin(bowl(X))])
    for _ in range(30):
        U = opt.ask()
        assert np.all((U >= 0.0) & (U <= 1.0))
        opt.tell(bowl(U))
    best = np.min(np.concatenate(opt.history_of_costs))
    assert opt.best_cost == best


@pytest.mark.parametrize("method", ALL)
def test_same_seed_same_run_other_seed_other_run(method):
    a = drive(make_optimizer(method, 3, rng=3), bowl, 25)
    b = drive(make_optimizer(method, 3, rng=3), bowl, 25)
    c = drive(make_optimizer(method, 3, rng=np.random.SeedSequence(3)), bowl, 25)
    d = drive(make_optimizer(method, 3, rng=4), bowl, 25)
    for x, y, z in zip(a[0], b[0], c[0], strict=True):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)  # int n and SeedSequence(n) are the same seed
    assert not np.array_equal(a[0][0], d[0][0])
    assert not np.array_equal(a[0][-1], d[0][-1])
    # a Generator seeds deterministically too (it is advanced by one draw)
    g1 = drive(make_optimizer(method, 3, rng=np.random.default_rng(9)), bowl, 5)
    g2 = drive(make_optimizer(method, 3, rng=np.random.default_rng(9)), bowl, 5)
    np.testing.assert_array_equal(g1[0][-1], g2[0][-1])


def test_seed_is_required_and_no_global_rng_is_used():
    with pytest.raises(ConfigError) as e:
        make_optimizer("spso", 3, rng=None)
    assert e.value.field == "rng"
    with pytest.raises(ConfigError):
        seed_sequence(-1)
    ss = np.random.SeedSequence(5)
    seed_sequence(ss)
    assert ss.n_children_spawned == 0  # the caller's SeedSequence is not spawned from
    # results do not depend on NumPy's global state
    np.random.seed(1)
    a = drive(make_optimizer("de", 3, rng=2), bowl, 10)[0][-1]
    np.random.seed(2)
    b = drive(make_optimizer("de", 3, rng=2), bowl, 10)[0][-1]
    np.testing.assert_array_equal(a, b)


def nasty(U):
    """A bowl that is NaN for U0 > 0.7, -inf for U1 > 0.9 and +inf for U2 > 0.9."""
    c = bowl(U)
    c = np.where(U[:, 0] > 0.7, np.nan, c)
    c = np.where(U[:, 1] > 0.9, -np.inf, c)
    return np.where(U[:, 2] > 0.9, np.inf, c)


@pytest.mark.parametrize("method", ALL)
def test_pickle_resume_is_identical(method):
    ref = drive(make_optimizer(method, 4, rng=11), nasty, 40)
    opt = make_optimizer(method, 4, rng=11)
    first = drive(opt, nasty, 15)
    opt = pickle.loads(pickle.dumps(opt))  # after a tell
    second = drive(opt, nasty, 10)
    opt.ask()
    opt = pickle.loads(pickle.dumps(opt))  # with an ask pending
    assert opt.pending
    third = drive(opt, nasty, 15)
    asked = first[0] + second[0] + third[0]
    for x, y in zip(ref[0], asked, strict=True):
        np.testing.assert_array_equal(x, y)
    assert opt.n_evaluations == sum(len(x) for x in ref[0])


@pytest.mark.parametrize("method", ALL)
def test_checkpoint_replay_is_identical(method):
    ref_opt = make_optimizer(method, 4, rng=12, popsize=None)
    ref = drive(ref_opt, nasty, 40)
    opt = make_optimizer(method, 4, rng=12)
    drive(opt, nasty, 20)
    state = json.loads(json.dumps(opt.checkpoint(), allow_nan=False))  # strict JSON
    restored = restore_optimizer(state)
    assert restored.n_evaluations == opt.n_evaluations and restored.best_cost == opt.best_cost
    rest = drive(restored, nasty, 20)
    for x, y in zip(ref[0][20:], rest[0], strict=True):
        np.testing.assert_array_equal(x, y)
    assert restored.best_cost == ref_opt.best_cost
    np.testing.assert_array_equal(restored.best_position, ref_opt.best_position)
    # a checkpoint that no longer matches what the code proposes fails loudly
    state["digests"][3] = "0" * 16
    with pytest.raises(RuntimeError, match="generation 3"):
        restore_optimizer(state)


def test_run_optimizer_resumes_to_the_same_result():
    f, d = unit_objective("rosen3")
    full = run_optimizer(make_optimizer("cmaes", d, rng=5), f, 1200)
    opt = make_optimizer("cmaes", d, rng=5)
    run_optimizer(opt, f, 500)  # interrupted (its last batch truncated, not told)
    resumed = run_optimizer(restore_optimizer(opt.checkpoint()), f, 1200)
    assert resumed.fun == full.fun and resumed.nfev == full.nfev == 1200
    np.testing.assert_array_equal(resumed.x, full.x)
    np.testing.assert_array_equal(resumed.history_best, full.history_best)


@pytest.mark.parametrize("method", ALL)
def test_non_finite_costs_are_never_a_best(method):
    opt = make_optimizer(method, 4, rng=13, **({"max_iter": None} if method == "paper-pso" else {}))
    drive(opt, nasty, 60)
    assert np.isfinite(opt.best_cost) and opt.best_cost >= 0.0
    x = opt.best_position
    assert x[0] <= 0.7 and x[1] <= 0.9 and x[2] <= 0.9
    told = np.concatenate(opt.history_of_costs)
    assert not np.any(np.isnan(told)) and not np.any(told == -np.inf)
    assert np.any(told == np.inf)  # the non-finite ones were told, as +inf
    # still optimises around the holes (bowl minimum 0 at 0.3); measured: paper-pso 0.09 (480
    # evaluations), random 6e-3 (3840), spso 2e-7, cmaes 2e-9, de 1e-10
    assert opt.best_cost < (0.2 if method == "paper-pso" else 0.05)


@pytest.mark.parametrize("method", ALL)
def test_generations_of_only_non_finite_costs(method):
    opt = make_optimizer(method, 3, rng=14)
    for _ in range(3):
        opt.tell(np.full(opt.ask().shape[0], np.nan))
    assert opt.best_cost == np.inf and opt.best_position is None
    for _ in range(40):
        if opt.done:
            break
        opt.tell(bowl(opt.ask()))
    assert np.isfinite(opt.best_cost)


# ----------------------------------------------------------------------------- per method
def test_paper_pso_is_the_particle_swarm_in_the_unit_cube():
    lo, hi = np.array([-5.0, -1.0, 0.0]), np.array([5.0, 3.0, 10.0])
    space = SearchSpace(["a", "b", "c"], lo, hi)

    def f(X):
        return np.sum((X - [1.0, 2.0, 3.0]) ** 2, axis=1)

    swarm = ParticleSwarm(lo, hi, rng=7)  # the paper's settings are its defaults
    adapter = make_optimizer("paper-pso", 3, rng=7)
    assert adapter.popsize == 8
    while not adapter.done:
        X, XU = swarm.ask(), space.to_gains(adapter.ask())
        np.testing.assert_allclose(XU, X, rtol=0, atol=1e-12)  # measured 1e-14 after 100 its
        swarm.tell(f(X))
        adapter.tell(f(XU))
    assert adapter.n_evaluations == 808 and swarm.iteration == 100
    r = run_optimizer(make_optimizer("paper-pso", 3, rng=7), lambda U: f(space.to_gains(U)), 5000)
    assert r.nfev == 808 and "max_iter" in r.message


def wall_corner(U):
    """Minimum outside the cube, beyond the corner (1, 1, 1)."""
    return np.sum((U - 1.5) ** 2, axis=1)


def test_spso_does_not_park_particles_on_the_walls():
    opt = make_optimizer("spso", 3, rng=15)
    asked, _ = drive(opt, wall_corner, 100)
    P = np.concatenate(asked)
    assert np.all((P >= 0.0) & (P <= 1.0))
    assert np.mean((P == 0.0) | (P == 1.0)) == 0.0  # no coordinate exactly on a wall
    assert np.all(opt.best_position > 0.999)  # yet the best approaches the corner
    # the paper's clipping parks most particles on the walls of this problem
    paper = make_optimizer("paper-pso", 3, rng=15)
    Q = np.concatenate(drive(paper, wall_corner, 100)[0])
    assert np.mean(Q == 1.0) > 0.5


def test_spso_defaults_and_topologies():
    assert [make_optimizer("spso", d, rng=0).popsize for d in (3, 10, 11, 12)] == [16, 16, 24, 24]
    f, d = unit_objective("sphere10")
    ring = run_optimizer(make_optimizer("spso", d, rng=0, topology="ring"), f, 4000).fun
    glob = run_optimizer(make_optimizer("spso", d, rng=0), f, 4000).fun
    assert glob < ring < 1e-3  # measured 2e-10 and 4e-6


def test_de_is_scipys_differential_evolution():
    """The ask/tell wrapper reproduces scipy.optimize.differential_evolution bit for bit."""
    for d in (3, 5):
        ref = differential_evolution(
            lambda x: bowl(x.T),  # SciPy's vectorized objective gets shape (d, S)
            [(0.0, 1.0)] * d,
            vectorized=True,
            updating="deferred",
            polish=False,
            init="sobol",
            popsize=32 // d,
            rng=5,
            maxiter=30,
            tol=0.0,
        )
        opt = make_optimizer("de", d, rng=5, tol=0.0)
        assert isinstance(opt.solver, DifferentialEvolutionSolver) and opt.popsize == 32
        drive(opt, bowl, 31)  # initial population + 30 generations
        assert opt.best_cost == ref.fun
        np.testing.assert_array_equal(opt.best_position, ref.x)
        np.testing.assert_array_equal(opt.solver.population, ref.population)


def test_de_population_is_a_power_of_two_and_it_stops_on_convergence():
    assert make_optimizer("de", 3, rng=0, popsize=20).popsize == 32
    assert make_optimizer("de", 12, rng=0).popsize == 32
    assert make_optimizer("de", 20, rng=0).popsize == 64
    opt = make_optimizer("de", 2, rng=0, tol=0.5)
    r = run_optimizer(opt, bowl, 100_000)
    assert opt.done and "converged" in r.message and r.nfev < 100_000


def test_cmaes_is_quiet_writes_nothing_and_leaves_the_global_rng_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        f, d = unit_objective("rosen3")
        run_optimizer(make_optimizer("cmaes", d, rng=0), f, 3000)  # includes restarts
    assert out.getvalue() == "" and err.getvalue() == ""
    assert list(tmp_path.iterdir()) == []  # no outcmaes/ files
    np.testing.assert_array_equal(np.random.get_state()[1], before)
    # and cma's samples do not depend on other code using np.random between calls
    a = drive(make_optimizer("cmaes", 3, rng=1), bowl, 20)[0]
    opt = make_optimizer("cmaes", 3, rng=1)
    b = []
    for _ in range(20):
        np.random.standard_normal(7)
        X = opt.ask()
        np.random.seed(99)
        opt.tell(bowl(X))
        b.append(X)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_cmaes_restarts():
    f, d = unit_objective("rastrigin3")
    ipop = make_optimizer("cmaes", d, rng=2, restarts="ipop")
    run_optimizer(ipop, f, 6000)
    sizes = [r["popsize"] for r in ipop.runs]
    assert len(sizes) >= 2 and sizes == [7 * 2**k for k in range(len(sizes))]
    assert all(r["stop"] for r in ipop.runs)
    bipop = make_optimizer("cmaes", d, rng=2, restarts="bipop")
    run_optimizer(bipop, f, 6000)
    kinds = [r["kind"] for r in bipop.runs]
    assert kinds[0] == "first" and "large" in kinds and "small" in kinds
    small = [r for r in bipop.runs if r["kind"] == "small"]
    assert all(r["popsize"] >= 2 and r["sigma0"] <= 0.3 for r in small)
    # the overall best is kept across runs
    assert bipop.best_cost == min(r["best_cost"] for r in bipop.runs + [bipop._run])
    once = make_optimizer("cmaes", d, rng=2, restarts="none")
    r = run_optimizer(once, f, 100_000)
    assert once.done and len(once.runs) == 1 and r.nfev < 100_000
    capped = make_optimizer("cmaes", d, rng=2, restarts="ipop", max_restarts=1)
    run_optimizer(capped, f, 100_000)
    assert capped.done and len(capped.runs) == 2


def test_random_is_a_scrambled_sobol_sequence():
    opt = make_optimizer("random", 4, rng=0)
    X = opt.ask()
    assert X.shape == (64, 4)
    # (0, m, s)-net property: each coordinate has one point in each of the 64 intervals
    for j in range(4):
        assert sorted(np.floor(X[:, j] * 64).astype(int)) == list(range(64))
    u = make_optimizer("random", 4, rng=0, sampler="uniform").ask()
    assert not all(sorted(np.floor(u[:, j] * 64).astype(int)) == list(range(64)) for j in range(4))


# ----------------------------------------------------------------------------- drivers
def test_run_optimizer_budget_is_exact_when_truncating():
    r = run_optimizer(make_optimizer("random", 3, rng=0), bowl, 1000)
    assert r.nfev == 1000 and r.nit == 15  # 15 whole batches of 64 + 40 of the 16th
    assert r.history_nfev[-1] == 1000 and r.history_nfev[-2] == 960
    assert np.all(np.diff(r.history_best) <= 0) and r.history_best[-1] == r.fun
    opt = make_optimizer("random", 3, rng=0)
    r = run_optimizer(opt, bowl, 1000, truncate=False)
    assert r.nfev == 1024 == opt.n_evaluations
    stopped = []
    r = run_optimizer(
        make_optimizer("spso", 3, rng=0),
        bowl,
        10_000,
        callback=lambda o: stopped.append(1) or len(stopped) == 3,
    )
    assert r.nfev == 48 and "callback" in r.message


def test_minimize_over_a_log_space():
    space = SearchSpace(["lambda", "gamma1", "k_d"], [1e-2] * 3, [5e2] * 3, "log")
    target = np.array([5.2, 0.01, 2.4])  # the best random gains of issue 10, one on a wall

    def cost(X):
        return np.sum(np.log(X / target) ** 2, axis=1)

    r = minimize(cost, space, "cmaes", 2000, rng=0)
    assert r.nfev == 2000 and space.contains(r.x)
    np.testing.assert_allclose(r.x, target, rtol=1e-4)
    assert set(r.gains) == {"lambda", "gamma1", "k_d"}
    np.testing.assert_allclose(space.to_gains(r.x_unit), r.x)


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "method, kwargs, field",
    [
        ("pso", {}, "tuning.method"),
        ("spso", {"popsize": 1}, "tuning.popsize"),
        ("de", {"popsize": 4}, "tuning.popsize"),
        ("spso", {"popsize": 2.5}, "tuning.popsize"),
        ("spso", {"inertia": 0.7}, "tuning.options"),
        ("spso", {"topology": "star"}, "tuning.topology"),
        ("spso", {"w": 1.5}, "tuning.w"),
        ("cmaes", {"sigma0": 0.0}, "tuning.sigma0"),
        ("cmaes", {"x0": [0.5, 0.5, 1.5]}, "tuning.x0"),
        ("cmaes", {"x0": [0.5, 0.5]}, "tuning.x0"),
        ("cmaes", {"restarts": "lpop"}, "tuning.restarts"),
        ("cmaes", {"cma_options": {"seed": 3}}, "tuning.cma_options"),
        ("cmaes", {"cma_options": {"no_such_option": 3}}, "tuning.cma_options"),
        ("de", {"strategy": "best9bin"}, "tuning.strategy"),
        ("de", {"mutation": (1.0, 0.5)}, "tuning.mutation"),
        ("random", {"sampler": "halton"}, "tuning.sampler"),
        ("paper-pso", {"max_iter": -1}, "tuning.max_iter"),
    ],
)
def test_bad_settings_raise_config_error_naming_the_field(method, kwargs, field):
    with pytest.raises(ConfigError) as e:
        make_optimizer(method, 3, rng=0, **kwargs)
    assert e.value.field == field


def test_bad_dimension_and_budget():
    for method, dim in [("spso", 0), ("de", 1.5), ("cmaes", 1)]:
        with pytest.raises(ConfigError) as e:
            make_optimizer(method, dim, rng=0)
        assert e.value.field == "tuning.dim"
    with pytest.raises(ConfigError) as e:
        run_optimizer(make_optimizer("spso", 2, rng=0), bowl, 0)
    assert e.value.field == "tuning.budget"
    with pytest.raises(ConfigError) as e:
        run_optimizer(make_optimizer("spso", 2, rng=0), lambda U: bowl(U)[:-1], 100)
    assert e.value.field == "costs"
