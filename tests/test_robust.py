"""Robust tuning (issue 10): the well-posed index ranks controllers sensibly, robust scores
are means of single flights, validation is held out, results survive resume and workers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from adaptquad.errors import ConfigError
from adaptquad.objective import ScenarioObjective
from adaptquad.performance import scenario_index, tracking_index
from adaptquad.robust import STREAM_VALID, RobustObjective, tune_robust
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate
from adaptquad.uncertainty import STREAM_TRAIN, uniforms


def test_tracking_index_ranks_controllers_on_sim3():
    """No control and the paper-PSO's degenerate corners < the paper's row-1 gains < gains
    the tuner finds (measured: J = 10.0, 9.43, 9.31, 1.025, 0.440; raw sums before the soft
    saturation at cost.penalty = 10: 120, 16.1, 16.1, 1.03, 0.44)."""
    sc = load_scenario("sim3").replace(**{"cost.form": "tracking"})
    obj = ScenarioObjective(sc, ["lambda", "gamma1", "k_d"])
    X = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [250.0, 0.0, 0.0],
                  [0.8193, 0.3193, 0.5686], [5.2, 0.01, 2.4]])
    J = obj(X)
    assert np.all(np.isfinite(J))
    assert min(J[0], J[1], J[2]) > J[3] > J[4]
    assert J[0] > 9.9 and J[3] / J[4] > 2  # J < 10 = cost.penalty for a completed flight
    raw = tracking_index(obj.evaluate(X[[0, 3]]).raw, sc)["raw"]
    assert raw[0] > 50 * raw[1]
    # the paper's J (eqs. 26-31) gets it backwards: no control beats the paper's gains
    paper = ScenarioObjective(load_scenario("sim3"), ["lambda", "gamma1", "k_d"])(X[[0, 3]])
    assert paper[0] < paper[1]


def test_tracking_terms_and_divergence_penalty():
    sc = load_scenario("sim3").replace(**{"cost.form": "tracking",
                                          "simulation.duration_s": 2.0})
    r = simulate(sc)
    t = tracking_index(r.summary.raw, sc)
    assert 0 < t["settle"][0] <= 1 and t["penalty"][0] == 0
    assert t["energy"][0] == pytest.approx(1.0, rel=0.2)  # about hovering
    assert scenario_index(r.summary.raw, sc)[0] == pytest.approx(t["j"][0])
    bad = simulate(sc, gains={"lambda": 500.0, "gamma1": 500.0, "k_d": 500.0})
    tb = tracking_index(bad.summary.raw, sc)
    assert np.isfinite(tb["j"][0]) and tb["j"][0] > 5 * t["j"][0]
    assert tb["raw"][0] > 1e3 * t["raw"][0]
    # a diverged flight costs at least the penalty, more than any completed flight
    div = simulate(sc.replace(**{"limits.max_rate_rad_s": 0.05}))
    td = tracking_index(div.summary.raw, sc)
    assert div.status == "diverged" and td["j"][0] > sc.cost.penalty >= tb["j"][0]


def _tiny(**sets):
    base = {"simulation.duration_s": 1.0, "tuning.budget": 96, "tuning.samples": 4,
            "tuning.validation_samples": 8, "tuning.validate_top": 2,
            "tuning.rescore_top": 4, "tuning.rescore_samples": 8}
    return load_scenario("sim3-uncertain").replace(**{**base, **sets})


def test_robust_score_is_the_mean_of_single_flights():
    sc = _tiny()
    obj = RobustObjective(sc, ["lambda", "gamma1", "k_d"])
    x = np.array([[2.0, 0.05, 3.0], [0.8193, 0.3193, 0.5686]])
    got = obj(x)
    for c in range(2):
        singles = []
        for k in range(4):
            # training sample k of stream 1 flown alone through the public API
            P = obj.base[k:k + 1].copy()
            from adaptquad.simulate import set_gains, simulate_batch

            set_gains(P, ["lambda", "gamma1", "k_d"], x[c:c + 1])
            S = simulate_batch(P, sc, dt=sc.tuning.dt_s, control_period=sc.tuning.dt_s)
            singles.append(scenario_index(S.raw, sc)[0])
        assert got[c] == pytest.approx(np.mean(singles), rel=1e-14)


def test_sobol_training_samples_stratified_nested_and_flown():
    """tuning.sampling = "sobol": the first K points of the racing set are the search's K
    samples, every drawn component has one point in each 1/K of its range, and the rows are
    those the draws give (the same rows as random sampling would build from these values)."""
    from adaptquad.uncertainty import draw, sample_rows, sobol_uniforms

    sc = load_scenario("sim3-uncertain").replace(**{"tuning.sampling": "sobol"})
    unc = sc.uncertainty
    small, big = sobol_uniforms(unc, 3, 32), sobol_uniforms(unc, 3, 256)
    assert np.array_equal(small, big[:32])
    drawn = [j for j in range(small.shape[1]) if not np.all(small[:, j] == 0.5)]
    assert len(drawn) == 16  # m, Ixx, Iyy, Izz, b, 3 angles, 4 amplitudes, 4 phases
    for j in drawn:  # stratified: one point per 1/32 of every drawn component
        assert np.array_equal(np.sort(np.floor(small[:, j] * 32)), np.arange(32))
    assert not np.array_equal(sobol_uniforms(unc, 4, 32), small)  # the seed scrambles
    obj = RobustObjective(sc.replace(**{"tuning.samples": 32, "tuning.seed": 3}),
                          ["lambda", "gamma1", "k_d"])
    _, vals = sample_rows(sc, np.arange(32), 3, STREAM_TRAIN, sampling="sobol")
    assert np.array_equal(vals["m"], draw(unc, 3, np.arange(32), STREAM_TRAIN, "sobol")["m"])
    assert np.allclose(np.sort(vals["m"]), 0.7 + 0.6 * (np.arange(32) + 0.5) / 32,
                       atol=0.6 / 64)
    from adaptquad.kernels import names as K
    from adaptquad.simulate import build_params

    base = build_params(sc, dt=sc.tuning.dt_s)
    base[K.P_XY_ON] = 0.0
    assert np.array_equal(obj.base, sample_rows(sc, np.arange(32), 3, STREAM_TRAIN, base=base,
                                                sampling="sobol")[0])
    assert not np.array_equal(obj.base, sample_rows(sc, np.arange(32), 3, STREAM_TRAIN,
                                                    base=base)[0])
    with pytest.raises(ConfigError, match="samples"):
        draw(unc, 3, np.array([1, 2]), STREAM_TRAIN, "sobol")


def test_validation_samples_disjoint_from_training():
    from adaptquad.uncertainty import sobol_uniforms

    b = uniforms(0, np.arange(1000), STREAM_VALID)
    a = uniforms(0, np.arange(256), STREAM_TRAIN)  # tuning.sampling = "random"
    assert not np.isin(a.ravel(), b.ravel()).any()
    s = sobol_uniforms(load_scenario("sim3-uncertain").uncertainty, 0, 256)  # "sobol"
    assert not np.isin(s[s != 0.5], b.ravel()).any()


def test_tune_resume_and_workers_identical(tmp_path):
    # two starts of 26 candidates each (popsize 10: two full generations and a truncated one)
    sc = _tiny(**{"tuning.starts": 2, "tuning.budget": 240, "tuning.method": "cmaes"})
    full = tune_robust(sc, tmp_path / "a")
    two = tune_robust(sc, tmp_path / "b", workers=2)
    assert json.dumps(full, sort_keys=True) == json.dumps(two, sort_keys=True)
    # interrupted (Ctrl-C) after part of the budget, then rerun: it resumes from state.json

    def stop(done, total):
        if done >= 48:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune_robust(sc, tmp_path / "c", progress=stop)
    assert (tmp_path / "c" / "state.json").is_file()
    assert not (tmp_path / "c" / "result.json").exists()
    resumed = tune_robust(sc, tmp_path / "c")
    assert json.dumps(resumed, sort_keys=True) == json.dumps(full, sort_keys=True)
    assert full["validation"]["stream"] == STREAM_VALID
    labels = [c["label"] for c in full["validation"]["candidates"]]
    assert "paper row 1" in labels and "scenario" in labels
    assert full["chosen_gains"] == full["validation"]["chosen"]["gains"]


@pytest.mark.parametrize("key, value", [("tuning.method", "sgd"), ("tuning.scale", "cubic"),
                                        ("tuning.budget", 0), ("tuning.aggregate", "max"),
                                        ("tuning.samples", -1), ("tuning.sampling", "lhs"),
                                        ("tuning.scale",
                                                                 ["log", "log"])])
def test_bad_tuning_settings(key, value):
    with pytest.raises(ConfigError, match=key.split(".")[1]):
        load_scenario("sim3-uncertain").replace(**{key: value})
    # log scale needs a positive box
    with pytest.raises(ConfigError, match="tuning.lower"):
        load_scenario("sim3-uncertain").replace(**{"tuning.lower": [0.0, 0.01, 0.01]})


def test_design_parameters_equal_the_scenario_settings():
    """Searching observer.pole / observer.model / adaptation.antiwindup writes the same kernel
    row as setting them in the scenario."""
    from adaptquad.simulate import build_params, design_choice, set_design

    sc = load_scenario("sim3-uncertain")
    P = build_params(sc)[None, :].copy()
    set_design(P, sc, ["lambda", "observer.pole", "observer.model", "adaptation.antiwindup"],
               [[2.0, 4.5, 0.1, 0.6]])
    assert design_choice("observer.model", 0.1) == "nominal"
    assert design_choice("adaptation.antiwindup", 0.6) == "projection"
    assert design_choice("adaptation.antiwindup", 1.0) == "both"
    ref = build_params(sc.replace(**{"gains.lambda": 2.0, "observer.poles": [-4.5, -4.5],
                                     "observer.model": "nominal",
                                     "adaptation.antiwindup": "projection"}))
    assert np.array_equal(P[0], ref)


def test_observer_switched_off_by_the_search_flies_the_observerless_flight():
    """observer.enabled in the search: below 0.5 the flight is bit for bit the flight of the
    scenario with observer.enabled = false (the observer's columns are left unread)."""
    from adaptquad.simulate import build_params, design_choice, set_design, simulate_batch

    sc = load_scenario("sim3-uncertain").replace(**{"simulation.duration_s": 2.0})
    P = np.tile(build_params(sc), (2, 1))
    set_design(P, sc, ["lambda", "observer.pole", "observer.enabled"],
               [[2.0, 4.5, 0.3], [2.0, 4.5, 0.7]])
    assert design_choice("observer.enabled", 0.3) == "off"
    off = build_params(sc.replace(**{"gains.lambda": 2.0, "observer.enabled": False}))
    on = build_params(sc.replace(**{"gains.lambda": 2.0, "observer.poles": [-4.5, -4.5]}))
    assert np.array_equal(P[1], on)
    got = simulate_batch(P, sc).raw
    assert np.array_equal(got[0], simulate_batch(off[None, :], sc).raw[0])
    assert not np.array_equal(got[0], got[1])
    nobs = sc.replace(**{"observer.enabled": False})
    with pytest.raises(ConfigError, match="observer.enabled"):
        set_design(build_params(nobs)[None, :], nobs, ["observer.enabled"], [[0.7]])


def test_cli_refuses_the_observer_switch_without_an_observer(tmp_path, capsys):
    """One line, exit 2, and no output folder: the check runs before the folder is claimed."""
    from adaptquad.cli import main

    out = tmp_path / "t"
    argv = ["tune", "sim3-uncertain", "--set", 'tuning.parameters=["lambda", "observer.enabled"]',
            "--set", "tuning.lower=[0.1, 0.0]", "--set", "tuning.upper=[5.0, 1.0]",
            "--set", 'tuning.scale=["log", "linear"]', "--set", "observer.enabled=false",
            "--out", str(out)]
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "observer.enabled" in err[0]
    assert not out.exists()


def test_subregion_limit_only_for_the_papers_split():
    """tuning.subregions^dim <= 1e5 binds the paper's subregion search (paper-pso, linear),
    not the robust tuning, which never splits the box (8 parameters with the default 5)."""
    eight = ("lambda", "gamma1", "k_d", "observer.pole", "observer.model",
             "adaptation.antiwindup", "rotors.priority", "observer.enabled")
    sc = load_scenario("sim3-uncertain").replace(**{
        "tuning.parameters": list(eight), "tuning.scale": ["log"] * 4 + ["linear"] * 4,
        "tuning.lower": [0.01, 0.01, 0.01, 1.0, 0, 0, 0, 0],
        "tuning.upper": [500.0, 500.0, 500.0, 100.0, 1, 1, 1, 1], "tuning.subregions": 5})
    assert sc.tuning.robust and len(sc.tuning.parameters) == 8
    with pytest.raises(ConfigError, match="subregions"):
        load_scenario("sim3").replace(**{"tuning.subregions": 100})


def test_overlapping_parameters_refused():
    with pytest.raises(ConfigError, match="overlaps"):
        load_scenario("sim3-uncertain").replace(**{
            "tuning.parameters": ["lambda", "lambda.z"], "tuning.lower": [0.1, 0.1],
            "tuning.upper": [1.0, 1.0], "tuning.scale": "log"})


def test_cli_budget_too_small_for_racing(tmp_path, capsys):
    from adaptquad.cli import main

    out = tmp_path / "t"
    assert main(["tune", "sim3-uncertain", "--budget", "100", "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "tuning.budget" in err[0]
    assert not out.exists()  # refused before the folder is touched
