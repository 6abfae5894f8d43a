"""Uncertainty sampling and Monte-Carlo studies (issue 9).

Checks: a zero-width distribution reproduces ``simulate`` bit for bit; sample i is the same
whatever the count, chunking, worker count; moments of each distribution within statistical
bounds; Wilson interval and CVaR against hand-computed values; replay equals the study's row;
the true plant moves while the controller's knowledge does not; bad input is refused.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from adaptquad import uncertainty as U
from adaptquad.errors import ConfigError
from adaptquad.kernels import names as K
from adaptquad.kernels.controllers import adaptive as KA
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, simulate

# the module (adaptquad.montecarlo, an attribute, is the API's function)
mc = importlib.import_module("adaptquad.montecarlo")

SHORT = {"simulation.duration_s": 1.0}


def _short(name="sim3-uncertain", **extra):
    return load_scenario(name).replace(**{**SHORT, **extra})


# ------------------------------------------------------------------------------ distributions
@pytest.mark.parametrize("spec, mean, var", [
    ("uniform(0.7, 1.3)", 1.0, 0.6**2 / 12),
    ("loguniform(0.5, 2.0)", 1.5 / math.log(4.0),
     (2.0**2 - 0.5**2) / (2 * math.log(4.0)) - (1.5 / math.log(4.0)) ** 2),
    ("normal(1.0, 0.1, 0.8, 1.3)", None, None),
])
def test_sample_moments(spec, mean, var):
    d = U.parse_dist("x", spec)
    u = U.uniforms(7, np.arange(20000))[:, 0]
    x = d.ppf(u)
    n = x.size
    m = d.mean() if mean is None else mean
    assert abs(d.mean() - m) < 1e-12
    if var is None:  # truncated normal: variance by quadrature of the density
        grid = np.linspace(d.lo, d.hi, 200001)
        pdf = np.exp(-0.5 * ((grid - 1.0) / 0.1) ** 2)
        pdf /= np.trapezoid(pdf, grid)
        var = np.trapezoid((grid - m) ** 2 * pdf, grid)
    # 5 standard errors: a seeded draw, false failure probability ~ 6e-7
    assert abs(x.mean() - m) < 5 * math.sqrt(var / n)
    assert abs(x.var() - var) < 5 * var * math.sqrt(2.0 / n) * 1.5  # 1.5: non-normal kurtosis
    assert x.min() >= d.lo and x.max() <= d.hi


def test_truncated_normal_respects_bounds_and_skew():
    d = U.parse_dist("x", "normal(1.0, 0.5, 0.9, 5.0)")
    x = d.ppf(U.uniforms(3, np.arange(5000))[:, 1])
    assert x.min() >= 0.9 and x.max() <= 5.0
    assert abs(x.mean() - d.mean()) < 5 * 0.5 / math.sqrt(5000)


@pytest.mark.parametrize("spec", ["gauss(1, 2)", "uniform(2, 1)", "normal(1, -1, 0, 2)",
                                  "loguniform(0, 1)", "uniform(1)", "uniform(a, b)",
                                  "normal(5, 0, 0, 1)", True, [1, 2], "uniform(nan, 1)"])
def test_bad_distributions(spec):
    with pytest.raises(ConfigError) as e:
        U.parse_dist("uncertainty.m", spec)
    assert "uncertainty.m" in str(e.value)


def test_bad_uncertainty_fields():
    sc = load_scenario("sim3")
    with pytest.raises(ConfigError, match="uncertainty.m"):
        sc.replace(**{"uncertainty.m": "uniform(-1, 1)"})  # factor must be > 0
    with pytest.raises(ConfigError, match="uncertainty.roll_deg"):
        sc.replace(**{"uncertainty.roll_deg": "uniform(-95, 10)"})
    with pytest.raises(ConfigError, match="unknown field"):
        sc.replace(**{"uncertainty.mass": "uniform(0.9, 1.1)"})
    # observer model "true" would know the draw
    with pytest.raises(ConfigError, match="observer.model"):
        sc.replace(**{"uncertainty.m": "uniform(0.9, 1.1)"})
    ok = sc.replace(**{"uncertainty.m": "uniform(0.9, 1.1)", "uncertainty.oracle_observer": True})
    assert ok.uncertainty.draws_plant


# ------------------------------------------------------------------------------ sampling
def test_sample_independent_of_count_and_order():
    a = U.uniforms(11, np.arange(300))
    b = U.uniforms(11, np.arange(1000))[:300]
    c = U.uniforms(11, np.array([299, 5, 130, 64, 63]))
    assert np.array_equal(a, b)
    assert np.array_equal(c, a[[299, 5, 130, 64, 63]])
    assert not np.array_equal(U.uniforms(12, np.arange(300)), a)
    assert not np.array_equal(U.uniforms(11, np.arange(300), stream=U.STREAM_TRAIN), a)


def test_zero_width_reproduces_simulate_bit_for_bit():
    base = load_scenario("sim3").replace(**SHORT)
    x0 = base.initial
    sets = {f"uncertainty.{q}": "uniform(1.0, 1.0)" for q in U.PLANT_QUANTITIES}
    sets.update({"uncertainty.roll_deg": f"uniform({x0.attitude_deg[0]}, {x0.attitude_deg[0]})",
                 "uncertainty.z_m": "fixed(0.0)",
                 "uncertainty.disturbance_amplitude": "uniform(1, 1)",
                 "uncertainty.disturbance_phase_rad": "uniform(0, 0)",
                 "uncertainty.oracle_observer": True})
    sc = base.replace(**sets)
    P, _ = U.sample_rows(sc, np.arange(3))
    assert np.array_equal(P, np.tile(build_params(base), (3, 1)))
    r0 = simulate(base)
    r1 = simulate(sc, sample=2)
    assert np.array_equal(r0.summary.raw, r1.summary.raw)
    assert np.array_equal(r0.states, r1.states)


def test_draws_move_the_plant_not_the_controller():
    sc = _short()
    base = build_params(sc)
    P, v = U.sample_rows(sc, np.arange(64))
    assert np.allclose(P[:, K.P_M], sc.vehicle.m * v["m"])
    assert np.allclose(P[:, K.P_B_PLANT], sc.vehicle.b * v["b"])
    assert np.all(P[:, K.P_PLANT_ALLOC] == 1.0)
    for off, w in ((KA.P_AHAT0, 4), (K.P_NOMINAL, 4), (K.P_B, 1), (K.P_D, 1), (K.P_JR, 1),
                   (KA.P_LAMBDA, 4)):
        assert np.all(P[:, off:off + w] == base[off:off + w])
    assert np.allclose(np.degrees(P[:, K.P_X0 + 3]), v["roll_deg"])
    assert np.ptp(v["m"]) > 0.4 and v["m"].min() >= 0.7 and v["m"].max() <= 1.3


def test_phase_shift_is_a_time_shift_of_the_exosystem():
    from scipy.linalg import expm

    sc = _short()
    P, v = U.sample_rows(sc, np.arange(5))
    A = np.asarray(sc.disturbance.A)
    chi0 = np.asarray(sc.disturbance.chi0)
    for k in range(5):
        for i, w in enumerate((2.0, 3.0, 2.0, 1.0)):
            blk = A[2 * i:2 * i + 2, 2 * i:2 * i + 2]
            tau = v["disturbance_phase_rad"][k, i] / w
            expect = v["disturbance_amplitude"][k, i] * expm(blk * tau) @ chi0[2 * i:2 * i + 2]
            got = P[k, K.P_CHI0 + 2 * i:K.P_CHI0 + 2 * i + 2]
            assert np.allclose(got, expect, rtol=1e-12, atol=1e-14)


def test_plant_b_changes_the_thrust():
    """With the plant's b 10 % high and limits off, the hover command lifts the vehicle."""
    base = load_scenario("hover").replace(**{"simulation.duration_s": 0.2,
                                             "rotors.limits": False})
    sc = base.replace(**{"uncertainty.b": "uniform(1.1, 1.1)"})
    r = simulate(sc, sample=0)
    r0 = simulate(base)
    assert r.states[-1, 8] > r0.states[-1, 8] + 1e-3


# ------------------------------------------------------------------------------ statistics
def test_wilson_interval_hand_computed():
    # n = 100, 90 successes: p = 0.9, z = 1.96
    lo, hi = mc.wilson_interval(90, 100)
    z = mc.Z95
    den = 1 + z * z / 100
    c = (0.9 + z * z / 200) / den
    h = z / den * math.sqrt(0.9 * 0.1 / 100 + z * z / 40000)
    assert (lo, hi) == pytest.approx((c - h, c + h), abs=1e-15)
    assert (lo, hi) == pytest.approx((0.8256, 0.9448), abs=5e-5)  # table value
    assert mc.wilson_interval(0, 10)[0] == 0.0
    assert mc.wilson_interval(10, 10)[1] == 1.0


def test_cvar_hand_computed():
    x = np.arange(1.0, 101.0)  # worst 5 % = 96..100
    assert mc.cvar(x) == pytest.approx(98.0)
    assert mc.cvar(np.arange(1.0, 11.0)) == 10.0  # ceil(0.5) = 1 value
    assert mc.cvar(np.array([3.0, 1.0, 2.0] * 7)) == 3.0


# ------------------------------------------------------------------------------ studies
def test_study_invariant_to_chunking_and_workers(monkeypatch, tmp_path):
    sc = _short()
    a = mc.run_study(sc, 40, record=8)
    monkeypatch.setattr(mc, "CHUNK", 16)
    b = mc.run_study(sc, 40, record=0)
    c = mc.run_study(sc, 40, record=24, workers=2)
    for s in (b, c):
        assert np.array_equal(a.raw["scenario"], s.raw["scenario"])
    # resume: a finished chunk on disk is reused, a corrupt one recomputed
    d = mc.run_study(sc, 40, record=8, out_dir=tmp_path)
    files = sorted((tmp_path / "chunks").glob("*.npz"))
    assert len(files) == 3  # 8 recorded, then chunks of 16 (CHUNK patched above)
    files[1].write_bytes(b"not an npz")
    e = mc.run_study(sc, 40, record=8, out_dir=tmp_path)
    assert np.array_equal(d.raw["scenario"], e.raw["scenario"])
    assert np.array_equal(a.raw["scenario"], e.raw["scenario"])


def test_replay_equals_study_row_and_summary(tmp_path):
    sc = _short()
    gs = mc.GainSet("stiff", (("lambda", 2.0), ("k_d", 2.0)))
    st = mc.run_study(sc, 24, seed=5, gain_sets=[gs], record=8)
    for k in (3, 17):  # one recorded, one not
        r = simulate(sc, sample=k, seed=5)
        assert np.array_equal(r.summary.raw[0], st.raw["scenario"][k])
        r2 = simulate(sc, gains={"lambda": 2.0, "k_d": 2.0}, sample=k, seed=5)
        assert np.array_equal(r2.summary.raw[0], st.raw["stiff"][k])
    summary = mc.write_study(st, tmp_path)
    import csv

    rows = list(csv.DictReader(open(tmp_path / "samples.csv")))
    assert len(rows) == 48
    js = np.array([float(r["j"]) for r in rows if r["gain_set"] == "stiff"])
    e = summary["gain_sets"]["stiff"]["metrics"]["j"]
    assert e["mean"] == pytest.approx(js.mean(), rel=1e-15)
    assert e["cvar95"] == pytest.approx(mc.cvar(js), rel=1e-15)
    assert js[e["worst_sample"]] == js.max()
    m = np.array([float(r["m [1 (x vehicle.m)]"]) for r in rows if r["gain_set"] == "stiff"])
    assert np.array_equal(m, st.values["m"])
    for f in ("ecdf.png", "envelopes.png", "sensitivity.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0


def test_gain_files(tmp_path):
    (tmp_path / "g.toml").write_text("[gains]\nlambda = 2.0\nk_d = [1, 2, 3, 4]\n")
    g = mc.load_gain_set(tmp_path / "g.toml")
    assert g.label == "g" and dict(g.gains)["k_d.psi"] == 4.0
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "result.json").write_text('{"best_gains": {"lambda": 1.5}}')
    assert mc.load_gain_set(tmp_path / "r" / "result.json").label == "r"
    for text in ("lambda = [1, 2]\n", "lambda = -1\n", "speed = 1\n", "x = = 1"):
        (tmp_path / "bad.toml").write_text(text)
        with pytest.raises(ConfigError):
            mc.load_gain_set(tmp_path / "bad.toml")


# ------------------------------------------------------------------------------ the CLI
def _cli(capsys, args):
    from adaptquad.cli import main

    code = main(args)
    cap = capsys.readouterr()
    return code, cap.out, [ln for ln in cap.err.splitlines() if ln.strip()]


FASTMC = ["--set", "simulation.duration_s=1.0"]


def test_cli_study_then_replay_worst(capsys, tmp_path):
    import json

    (tmp_path / "g.toml").write_text("lambda = 2.0\nk_d = 2.0\n")
    out = tmp_path / "mc"
    code, text, err = _cli(capsys, ["montecarlo", "sim3-uncertain", "--samples", "40", "--seed",
                                    "3", "--gains", str(tmp_path / "g.toml"), "--record", "8",
                                    "--out", str(out), *FASTMC])
    assert code == 0, err
    assert "scenario:" in text and "g:" in text
    summary = json.loads((out / "summary.json").read_text())
    worst = summary["gain_sets"]["scenario"]["metrics"]["j"]["worst_sample"]
    rep = tmp_path / "rep"
    code, text, err = _cli(capsys, ["simulate", "sim3-uncertain", "--sample", str(worst),
                                    "--seed", "3", "--out", str(rep), *FASTMC])
    assert code == 0, err
    m = json.loads((rep / "metrics.json").read_text())
    assert m["index"]["j"] == summary["gain_sets"]["scenario"]["metrics"]["j"]["worst"]
    # a finished folder is not overwritten without --force
    code, _, err = _cli(capsys, ["montecarlo", "sim3-uncertain", "--samples", "40", "--out",
                                 str(out), *FASTMC])
    assert code == 2 and len(err) == 1


@pytest.mark.parametrize("args, field", [
    (["--set", 'uncertainty.m="gauss(1, 2)"'], "uncertainty.m"),
    (["--set", 'uncertainty.m="uniform(1.3, 0.7)"'], "uncertainty.m"),
    (["--set", 'uncertainty.b="normal(1, -0.1, 0.5, 1.5)"'], "uncertainty.b"),
    (["--set", 'uncertainty.roll_deg="uniform(-100, 0)"'], "uncertainty.roll_deg"),
    (["--set", "uncertainty.seed=-1"], "uncertainty.seed"),
    (["--samples", "0"], "--samples"),
    (["--samples", "-5"], "--samples"),
    (["--seed", "-2"], "--seed"),
    (["--record", "-1"], "--record"),
    (["--gains", "/nonexistent/g.toml"], "--gains"),
    (["--set", 'observer.model="true"'], "observer.model"),
])
def test_cli_bad_input(capsys, tmp_path, args, field):
    code, _, err = _cli(capsys, ["montecarlo", "sim3-uncertain", "--out", str(tmp_path / "o"),
                                 *FASTMC, *args])
    assert code == 2
    assert len(err) == 1 and field in err[0], err


@pytest.mark.parametrize("text", ["lambda = [1, 2]\n", "lambda = -1\n", "speed = 2\n",
                                  "lambda = \n", "gains = 3\n"])
def test_cli_bad_gain_files(capsys, tmp_path, text):
    (tmp_path / "g.toml").write_text(text)
    code, _, err = _cli(capsys, ["montecarlo", "sim3-uncertain", "--gains",
                                 str(tmp_path / "g.toml"), "--out", str(tmp_path / "o"),
                                 *FASTMC])
    assert code == 2 and len(err) == 1 and "--gains" in err[0], err


def test_cli_sample_needs_uncertainty(capsys, tmp_path):
    code, _, err = _cli(capsys, ["simulate", "sim3", "--sample", "1", "--out",
                                 str(tmp_path / "o"), *FASTMC])
    assert code == 2 and "--sample" in err[0]
    code, _, err = _cli(capsys, ["simulate", "sim3-uncertain", "--seed", "1", "--out",
                                 str(tmp_path / "o"), *FASTMC])
    assert code == 2 and "--seed" in err[0]


def test_normal_of_zero_std_is_fixed():
    """A normal of standard deviation 0 returns its mean: a fixed quantity (it took a Sobol
    dimension and made draws_plant true, refusing observer.model = "true")."""
    d = U.parse_dist("m", "normal(1, 0, 0.5, 1.5)")
    assert d.is_fixed and np.all(d.ppf(np.array([0.01, 0.5, 0.99])) == 1.0)
    assert not U.parse_dist("m", "normal(1, 0.1, 0.5, 1.5)").is_fixed
