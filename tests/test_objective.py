"""The tuning objective: early termination leaves the PSO's decisions unchanged (issue 6)."""

import numpy as np
import pytest

from adaptquad.kernels import names as K
from adaptquad.objective import ScenarioObjective, tuning_spec
from adaptquad.pso import pso_minimize
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate
from adaptquad.tuning import run_tuning


def _sc(**kw):
    over = {"simulation.duration_s": 4.0, "tuning.subregions": 2, "tuning.particles": 6,
            "tuning.iterations": 8, "tuning.lower": [0.0, 0.0, 0.0],
            "tuning.upper": [10.0, 10.0, 10.0]}
    over.update(kw)
    return load_scenario("sim3").replace(**over)


def test_early_stop_same_decisions():
    sc = _sc()
    runs = {}
    for early in (False, True):
        obj = ScenarioObjective(sc, early_stop=early)
        runs[early] = pso_minimize(obj, [(0.0, 10.0)] * 3, n_particles=6, max_iter=8, rng=3,
                                   vectorized=True, thresholds=True)
    a, b = runs[False], runs[True]
    # identical positions at every iteration means identical personal/global best decisions
    assert np.array_equal(a.history_positions, b.history_positions)
    assert np.array_equal(a.history_best_cost, b.history_best_cost)
    assert np.array_equal(a.x, b.x) and a.fun == b.fun
    # early termination really happened (else this test would prove nothing): stopped flights
    # report a lower bound, so some costs differ, and never below the plain cost
    diff = b.history_costs != a.history_costs
    assert diff.sum() > 0
    assert np.all(b.history_costs[diff] <= a.history_costs[diff])


def test_rows_asked_again_get_the_cost_a_flight_gives():
    """A row asked before (same gains, same threshold) is answered from memory: bit for bit
    the cost flying it again gives. The paper's PSO parks particles on the walls, so a run
    asks some rows again (else this test would prove nothing)."""
    import pickle

    from adaptquad.performance import scenario_index

    sc = _sc()
    obj = ScenarioObjective(sc, early_stop=True)
    calls = []

    def recorded(X, pbest):
        out = obj(X, pbest)
        calls.append((X.copy(), pbest.copy(), out.copy()))
        return out

    pso_minimize(recorded, [(0.0, 10.0)] * 3, n_particles=6, max_iter=8, rng=3,
                 vectorized=True, thresholds=True)
    n = sum(len(c[0]) for c in calls)
    assert obj.n_reused > 0 and obj.n_evaluations + obj.n_reused == n
    twice = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.5]])
    calls.append((twice, np.full(3, np.inf), obj(twice, np.full(3, np.inf))))
    fresh = ScenarioObjective(sc, early_stop=True)
    for X, pbest, out in calls:
        S = fresh.evaluate(X, pbest)
        flown = scenario_index(S.raw, sc, control_period=sc.simulation.control_period_s)
        assert np.array_equal(flown, out)
    # another threshold is another question: flown, not remembered
    before = obj.n_evaluations
    obj(twice[:1], np.array([1.0]))
    assert obj.n_evaluations == before + 1
    assert pickle.loads(pickle.dumps(obj))._memo == {}  # workers start with an empty memory
    forget = ScenarioObjective(sc, early_stop=True, memory=False)
    assert np.array_equal(forget(twice, np.full(3, np.inf)), calls[-1][2])
    assert forget.n_evaluations == 3 and forget.n_reused == 0


def test_stopped_flight_reports_lower_bound():
    sc = _sc()
    obj = ScenarioObjective(sc, early_stop=True)
    X = np.array([[1.0, 1.0, 1.0], [3.0, 0.5, 2.0]])
    full = obj.evaluate(X)
    thr = full.cost * 0.5  # both must stop: their final cost exceeds the threshold
    part = obj.evaluate(X, thr)
    assert np.all(part.status_code == K.ST_STOPPED)
    assert np.all(part.cost >= thr) and np.all(part.cost <= full.cost)
    assert np.all(part.t_end < sc.simulation.duration_s)


def test_objective_matches_recorded_flight():
    """The tuning path (no recording, x-y off) gives the J of a recorded simulate() run."""
    sc = _sc()
    obj = ScenarioObjective(sc, early_stop=False, dt=sc.simulation.dt_s)
    gains = {"lambda": 0.8193, "gamma1": 0.3193, "k_d": 0.5686}
    j = obj(np.array([list(gains.values())]))[0]
    r = simulate(sc, gains=gains)
    assert j == pytest.approx(r.cost, rel=1e-12)


def test_tuning_run_with_objective(tmp_path):
    sc = _sc(**{"tuning.subregions": 1, "tuning.iterations": 3})
    res = run_tuning(tuning_spec(sc), ScenarioObjective(sc), out_dir=tmp_path)
    assert (tmp_path / "result.json").exists()
    assert res.n_evaluations == 6 * 4
    assert np.isfinite(res.best_cost)
    assert all(0.0 <= v <= 10.0 for v in res.best_gains.values())


def test_real_objective_identical_across_executors(tmp_path):
    """The closed-loop objective gives bit-identical tuning results in process and in a pool of
    two worker processes (each with its own numba threads)."""
    from adaptquad.parallel import ProcessExecutor, SerialExecutor

    sc = _sc(**{"simulation.duration_s": 2.0, "tuning.particles": 4, "tuning.iterations": 2,
                "tuning.chunk_size": 2})
    spec = tuning_spec(sc)
    with SerialExecutor() as ex:
        a = run_tuning(spec, ScenarioObjective(sc), executor=ex)
    with ProcessExecutor(2) as ex:
        b = run_tuning(spec, ScenarioObjective(sc), executor=ex)
    assert a.to_json_dict() == b.to_json_dict()
    for sa, sb in zip(a.subregions, b.subregions, strict=True):
        assert np.array_equal(sa.pso.history_costs, sb.pso.history_costs)


@pytest.mark.parametrize("form", ["paper", "tracking"])
def test_tune_and_simulate_give_the_same_j(form):
    """tune's flights keep the scenario's control period (here 5 integration steps) and read
    the divergence penalty from the cost: the paper-PSO objective, the robust objective and
    simulate give the same J for the same flight, diverged or not."""
    from adaptquad.errors import ConfigError
    from adaptquad.performance import flight_metrics
    from adaptquad.robust import RobustObjective

    sc = _sc(**{"simulation.duration_s": 2.0, "simulation.control_period_s": 0.005,
                "cost.form": form, "rotors.limits": False})
    X = np.array([[0.8193, 0.3193, 0.5686], [2.0, 0.3, 1e6]])
    names = ("lambda", "gamma1", "k_d")
    j_pso = ScenarioObjective(sc, early_stop=False)(X)
    j_robust = RobustObjective(sc, names)(X)
    sims = [simulate(sc, gains=dict(zip(names, x, strict=True))) for x in X]
    assert [r.status for r in sims] == ["ok", "diverged"]
    j_sim = np.array([flight_metrics(r)["index"]["j"] for r in sims])
    np.testing.assert_allclose(j_pso, j_sim, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(j_robust, j_pso)
    # the penalty of the cost's form: paper_penalty (1e9) on eq. 31, penalty (10) on tracking
    S = sims[1].summary.raw[0]
    T = sc.simulation.duration_s
    if form == "paper":
        added = j_sim[1] - (S[K.S_SIVCL] + S[K.S_SST] + S[K.S_SLRS])
        assert added == pytest.approx(sc.cost.paper_penalty * (2 - S[K.S_T_END] / T), rel=1e-9)
    else:
        added = j_sim[1] - sc.cost.penalty * (2 - S[K.S_T_END] / T)
        assert 0 < added <= sc.cost.penalty  # the saturated terms
    # a tuning step that does not divide the control period is refused when tuning
    bad = sc.replace(**{"tuning.dt_s": 0.002})
    for make in (lambda: ScenarioObjective(bad), lambda: RobustObjective(bad, names)):
        with pytest.raises(ConfigError, match="tuning.dt_s"):
            make()
    # the tuning spec says so when the flights are not at ratio 1 (as before this version)
    assert tuning_spec(sc).metadata["control_ratio"] == 5
    assert "control_ratio" not in tuning_spec(_sc()).metadata


def test_auto_chunk_size_follows_the_executor():
    from adaptquad.errors import ConfigError
    from adaptquad.objective import chunk_size_for

    t = load_scenario("sim3").tuning  # 125 subregions, chunk_size "auto"
    assert t.chunk_size == "auto"
    assert chunk_size_for(t) == 25 and chunk_size_for(t, 1) == 25  # 5 tasks in this process
    assert chunk_size_for(t, 2) == 16  # 4 tasks per worker process (8 tasks)
    assert chunk_size_for(t, dask="tcp://x:8786") == 4
    assert tuning_spec(load_scenario("sim3")).chunk_size == 25
    assert tuning_spec(load_scenario("sim3"), workers=3).chunk_size == 11
    one = load_scenario("sim3", {"tuning.subregions": 1}).tuning
    assert chunk_size_for(one) == 1 and chunk_size_for(one, 8) == 1
    assert chunk_size_for(load_scenario("sim3", {"tuning.chunk_size": 7}).tuning, 2) == 7
    for bad in (0, "big", 2.5, True):
        with pytest.raises(ConfigError, match="tuning.chunk_size") as e:
            load_scenario("sim3", {"tuning.chunk_size": bad})
        assert '"auto" or an integer >= 1' in str(e.value)


def test_execution_settings_are_not_part_of_a_runs_identity():
    from adaptquad.robust import _spec
    from adaptquad.scenario import scenario_identity

    a = load_scenario("sim3-uncertain")
    b = load_scenario("sim3-uncertain", {"tuning.chunk_size": 7})
    assert scenario_identity(a) == scenario_identity(b) and _spec(a) == _spec(b)
    assert tuning_spec(a).identity() == tuning_spec(b).identity()
    c = load_scenario("sim3-uncertain", {"tuning.seed": 1})
    assert scenario_identity(a) != scenario_identity(c)
