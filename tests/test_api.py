"""The top-level API (``import adaptquad as aq``): names, lazy loading, and the three functions
of adaptquad.api (montecarlo, tune, apply_gains) against the submodule functions they wrap."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import numpy as np
import pytest

import adaptquad as aq
from adaptquad.api import write_tuned
from adaptquad.errors import ConfigError
from adaptquad.montecarlo import GainSet, run_study
from adaptquad.scenario import load_scenario, scenario_to_dict

SHORT = {"simulation.duration_s": 1.0}


def test_import_is_cheap():
    """``import adaptquad`` (the CLI's first import) loads neither numba nor the kernels."""
    code = ("import sys, adaptquad; print(sorted(m for m in sys.modules "
            "if m == 'numba' or m.startswith('adaptquad.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("name", [n for n in aq.__all__ if n != "__version__"])
def test_every_name_resolves(name):
    obj = getattr(aq, name)
    assert obj is not None
    assert name in dir(aq)


def test_api_functions_survive_submodule_imports():
    """adaptquad.simulate / adaptquad.montecarlo are the API's functions even after their
    submodules (same names) are imported; the modules stay importable by their paths."""
    sim_mod = importlib.import_module("adaptquad.simulate")
    mc_mod = importlib.import_module("adaptquad.montecarlo")
    from adaptquad.simulate import simulate

    assert aq.simulate is simulate is sim_mod.simulate
    assert callable(aq.montecarlo) and aq.montecarlo is not mc_mod
    assert aq.montecarlo.__module__ == "adaptquad.api"
    assert aq.plots is importlib.import_module("adaptquad.plots")
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        aq.nonexistent  # noqa: B018


def test_load_scenario_overrides():
    a = aq.load_scenario("sim3", {"gains.lambda": 2.0, "rotors.limits": False})
    b = load_scenario("sim3").replace(**{"gains.lambda": 2.0, "rotors.limits": False})
    assert scenario_to_dict(a) == scenario_to_dict(b)
    assert a.gains.lambda_ == (2.0,) * 4
    with pytest.raises(ConfigError, match="gains.lambda"):
        aq.load_scenario("sim3", {"gains.lambda": -1.0})


def _tables_equal(t1: dict, t2: dict) -> None:
    assert set(t1) == set(t2)
    for k in t1:
        np.testing.assert_array_equal(t1[k], t2[k], err_msg=k)


def test_montecarlo_gain_forms(tmp_path):
    """A dict of gains, a TOML path and a GainSet fly the same flights as run_study."""
    sc = load_scenario("sim3-uncertain", SHORT)
    g = {"lambda": 2.0, "gamma1.z": 0.1, "k_d": [0.5, 0.6, 0.7, 0.8]}
    ref = run_study(sc, 8, record=0, gain_sets=[
        GainSet("fast", (("lambda", 2.0), ("gamma1.z", 0.1), ("k_d.z", 0.5), ("k_d.phi", 0.6),
                         ("k_d.theta", 0.7), ("k_d.psi", 0.8)))])
    by_dict = aq.montecarlo(sc, 8, gains={"fast": g}, record=0)
    _tables_equal(ref.tables["fast"], by_dict.tables["fast"])
    _tables_equal(ref.tables["scenario"], by_dict.tables["scenario"])
    f = tmp_path / "fast.toml"
    f.write_text('lambda = 2.0\n"gamma1.z" = 0.1\nk_d = [0.5, 0.6, 0.7, 0.8]\n')
    by_path = aq.montecarlo(sc, 8, gains=[f], record=0, include_scenario=False)
    assert list(by_path.tables) == ["fast"]
    _tables_equal(ref.tables["fast"], by_path.tables["fast"])
    with pytest.raises(ConfigError, match="gains"):
        aq.montecarlo(sc, 8, gains=3.0)
    with pytest.raises(ConfigError, match="unknown gain"):
        aq.montecarlo(sc, 8, gains={"bad": {"nope": 1.0}})


def test_tune_paper_path_is_tune_scenario():
    from adaptquad.objective import tune_scenario

    sc = load_scenario("sim3", {**SHORT, "tuning.subregions": 1, "tuning.particles": 3,
                                "tuning.iterations": 2})
    assert not sc.tuning.robust
    got = aq.tune(sc)
    assert got == tune_scenario(sc).to_json_dict()
    assert got["n_evaluations"] == 9


ROBUST_SMALL = {**SHORT, "tuning.budget": 96, "tuning.rescore_samples": 0,
                "tuning.validation_samples": 8, "tuning.validate_top": 2, "tuning.samples": 4,
                "tuning.starts": 1}


def test_tune_robust_path_is_tune_robust(tmp_path):
    from adaptquad.robust import tune_robust

    sc = load_scenario("sim3-uncertain", ROBUST_SMALL)
    assert sc.tuning.robust
    got = aq.tune(sc)
    assert json.dumps(got, sort_keys=True) == json.dumps(tune_robust(sc), sort_keys=True)
    assert got["chosen_gains"] == got["best_gains"]
    assert "validation" in got


def test_apply_gains_flies_the_tuned_flight():
    """A scenario from apply_gains flies bit for bit what the tuner scored for the same point
    (set_design on the rows): gains, one channel's gain and all five design choices."""
    sc = load_scenario("sim3-uncertain", SHORT)
    point = {"lambda": 3.1, "gamma1": 0.7, "k_d": 1.9, "gamma1.psi": 0.05,
             "observer.pole": 17.0, "observer.model": 0.2, "adaptation.antiwindup": 0.95,
             "rotors.priority": 0.7, "observer.enabled": 0.9}
    tuner = run_study(sc, 6, record=0, include_scenario=False,
                      gain_sets=[GainSet("t", tuple(point.items()))])
    tuned = aq.apply_gains(sc, point)
    assert tuned.observer.poles == (-17.0, -17.0) and tuned.observer.model == "nominal"
    assert tuned.rotors.priority == "attitude" and tuned.observer.enabled
    assert tuned.gains.gamma1 == (0.7, 0.7, 0.7, 0.05)
    flown = run_study(tuned, 6, record=0)
    _tables_equal(tuner.tables["t"], flown.tables["scenario"])
    off = aq.apply_gains(sc, {"observer.enabled": 0.1})
    assert not off.observer.enabled
    assert aq.apply_gains(sc, {"observer.model": "estimate"}).observer.model == "estimate"


def test_apply_gains_refuses():
    sc = load_scenario("sim3")
    with pytest.raises(ConfigError, match="not a gain of the adaptive controller"):
        aq.apply_gains(sc, {"kp": 1.0})
    with pytest.raises(ConfigError, match="not a gain"):
        aq.apply_gains(sc, {"lambda.x": 1.0})
    with pytest.raises(ConfigError, match="gains.lambda"):
        aq.apply_gains(sc, {"lambda": 0.0})
    pid = load_scenario("sim3", {"controller.kind": "pid", "observer.compensate": False})
    assert aq.apply_gains(pid, {"kp": 3.0}).pid.kp == (3.0,) * 4


def test_cli_tune_writes_the_tuned_scenario(tmp_path, capsys):
    from adaptquad.cli import main

    out = tmp_path / "tune"
    sets = [a for k, v in ROBUST_SMALL.items() for a in ("--set", f"{k}={v}")]
    assert main(["tune", "sim3-uncertain", *sets, "--out", str(out)]) == 0
    res = json.loads((out / "result.json").read_text())
    tuned = load_scenario(out / "tuned.toml")
    want = aq.apply_gains(load_scenario("sim3-uncertain", ROBUST_SMALL), res["chosen_gains"])
    assert scenario_to_dict(tuned) == scenario_to_dict(want)
    assert "tuned.toml" in capsys.readouterr().out


def test_scenario_base(tmp_path):
    """``base = ...`` starts a scenario file from another: sections override field by field,
    a vehicle file replaces the base's vehicle, a cycle is refused."""
    (tmp_path / "v.toml").write_text('name = "mine"\nm = 0.9\nb = 3.9e-5\n')
    (tmp_path / "a.toml").write_text('base = "sim3-uncertain"\nname = "a"\n'
                                     'vehicle = "v.toml"\n[gains]\nlambda = 2.0\n')
    a = aq.load_scenario(tmp_path / "a.toml")
    ref = load_scenario("sim3-uncertain")
    assert a.name == "a" and a.vehicle.m == 0.9 and a.vehicle.Ixx == ref.vehicle.Ixx
    assert a.gains.lambda_ == (2.0,) * 4 and a.gains.gamma1 == ref.gains.gamma1
    assert a.uncertainty == ref.uncertainty and a.tuning == ref.tuning
    (tmp_path / "b.toml").write_text('base = "a.toml"\n[simulation]\nduration_s = 2.0\n')
    b = aq.load_scenario(tmp_path / "b.toml")
    assert b.simulation.duration_s == 2.0 and b.vehicle == a.vehicle and b.name == "a"
    (tmp_path / "c.toml").write_text('base = "d.toml"\n')
    (tmp_path / "d.toml").write_text('base = "c.toml"\n')
    with pytest.raises(ConfigError, match="cycle"):
        aq.load_scenario(tmp_path / "c.toml")
    (tmp_path / "e.toml").write_text('base = "missing.toml"\n')
    with pytest.raises(ConfigError, match=r"^base = 'missing.toml': no such file"):
        aq.load_scenario(tmp_path / "e.toml")


def test_gain_names_are_checked():
    """simulate(gains=...) and montecarlo refuse a gain the controller does not have with a
    ConfigError naming it (it was a KeyError, and an internal error from the CLI)."""
    sc = load_scenario("sim3-uncertain", SHORT)
    with pytest.raises(ConfigError, match="nope"):
        aq.simulate(sc, {"nope": 1.0})
    with pytest.raises(ConfigError, match="must be a number"):
        aq.simulate(sc, {"lambda": [1.0, 2.0]})
    pid = sc.replace(**{"controller.kind": "pid", "observer.compensate": False})
    with pytest.raises(ConfigError, match="not a gain of the pid controller"):
        aq.montecarlo(pid, 4, gains={"adaptive": {"lambda": 2.0}}, record=0)


def test_simulate_flies_a_tuned_point_with_design_choices():
    """simulate(sc, chosen_gains) with design parameters is the tuner's flight of that point."""
    sc = load_scenario("sim3-uncertain", SHORT)
    point = {"lambda": 3.1, "observer.enabled": 0.1, "rotors.priority": 0.9}
    a = aq.simulate(sc, point, sample=3)
    b = aq.simulate(aq.apply_gains(sc, point), sample=3)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.summary.raw, b.summary.raw)


def test_simulate_batch_refuses_rows_and_periods_it_cannot_fly():
    """Rows of another layout were read past their end, and a control period that is not a
    whole multiple of dt (or below it: ratio 0, no control at all) was flown silently."""
    sc = load_scenario("sim3", SHORT)
    P = np.tile(aq.build_params(sc), (2, 1))
    with pytest.raises(ConfigError, match=r"^P = "):
        aq.simulate_batch(P[:, :400], sc)
    with pytest.raises(ConfigError, match="P"):
        aq.simulate_batch(P[0], sc)
    for tc in (1e-4, 1.5e-3):
        with pytest.raises(ConfigError, match="control_period"):
            aq.simulate_batch(P, sc, control_period=tc)
    assert aq.simulate_batch(P, sc, control_period=2e-3).status == ["ok", "ok"]


def test_openloop_study_and_envelope_times():
    """An openloop scenario has no gains (a study of it flies); a study's envelope times are
    those of any flight still flying, not only of sample 0."""
    ol = load_scenario("hover", {**SHORT, "controller.kind": "openloop",
                                 "observer.enabled": False, "openloop.base_rad_s": [225.6] * 4})
    assert ol.controller_gains() == {}
    st = aq.montecarlo(ol, 4, record=4)
    assert list(st.tables) == ["scenario"] and st.gain_sets[0].gains == ()
    sc = load_scenario("sim3-uncertain")  # 15 s: sample 0 diverges with these gains
    st = aq.montecarlo(sc, 16, record=16, include_scenario=False,
                       gains={"wild": {"lambda": 50.0}})
    code = st.tables["wild"]["status_code"]
    assert code[0] != 0 and (code == 0).any()
    t = st.envelopes["wild"]["t"]
    assert np.all(np.isfinite(t)) and t[-1] == pytest.approx(15.0, abs=0.05)


def test_tune_writes_the_tuned_scenario(tmp_path):
    """aq.tune(sc, out_dir) writes tuned.toml (apply_gains of the chosen gains); a gain of 0
    (the paper's linear box from 0) leaves result.json alone with a warning."""
    from adaptquad.errors import AdaptquadWarning

    sc = load_scenario("sim3-uncertain", ROBUST_SMALL)
    res = aq.tune(sc, tmp_path / "r")
    tuned = load_scenario(tmp_path / "r" / "tuned.toml")
    assert scenario_to_dict(tuned) == scenario_to_dict(aq.apply_gains(sc, res["chosen_gains"]))
    paper = load_scenario("sim3", SHORT)
    with pytest.raises(ConfigError, match="gains.lambda"):
        write_tuned(tmp_path, paper, {"lambda": 0.0})
    assert not (tmp_path / "tuned.toml").exists()

    class Zero:  # the paper's PSO on its linear box [0, 500]^3 can return a gain of 0
        def to_json_dict(self):
            return {"best_gains": {"lambda": 0.0, "gamma1": 1.0, "k_d": 1.0}, "best_cost": 1.0}

    import adaptquad.objective

    mp = pytest.MonkeyPatch()
    mp.setattr(adaptquad.objective, "tune_scenario", lambda *a, **k: Zero())
    try:
        with pytest.warns(AdaptquadWarning, match="no tuned.toml"):
            res = aq.tune(paper, tmp_path / "p")
    finally:
        mp.undo()
    assert res["best_gains"]["lambda"] == 0.0 and not (tmp_path / "p" / "tuned.toml").exists()


def test_gain_overrides_are_what_apply_gains_applies():
    from adaptquad.api import gain_overrides

    sc = load_scenario("sim3-uncertain")
    g = {"lambda": 4.3, "k_d.phi": 0.2, "observer.pole": 2.5, "observer.enabled": 0.3}
    over = gain_overrides(sc, g)
    assert over["observer.enabled"] is False and over["observer.poles"] == [-2.5, -2.5]
    assert over["gains.k_d"] == [0.5686, 0.2, 0.5686, 0.5686]
    assert scenario_to_dict(sc.replace(**over)) == scenario_to_dict(aq.apply_gains(sc, g))
