"""Performance index (eqs. 26-31) and flight metrics: closed-form checks of each term, and the
offline recomputation from a recorded flight against the kernel's online sums."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from adaptquad.kernels import names as K
from adaptquad.performance import (
    flight_metrics,
    index_terms,
    ivcl,
    lrc,
    settling_time,
    weighted_cost,
)
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate


def test_settling_rule_statuses():
    """One rule for every caller: stopped keeps its last exceedance, diverged gets the
    duration, an output outside the band at the last sample gets the duration."""
    from adaptquad.performance import last_exceedance, settling_rule

    t = np.arange(10) * 0.1
    E = np.zeros((10, 4))
    E[3, 0] = E[9, 2] = 1.0
    last = last_exceedance(t, E, np.full(4, 0.01))
    np.testing.assert_array_equal(last, [t[3], -np.inf, t[9], -np.inf])
    for code, want, settled in ((K.ST_OK, [t[3], 0.0, 1.5, 0.0], [1, 1, 0, 1]),
                                (K.ST_STOPPED, [t[3], 0.0, t[9], 0.0], [0, 0, 0, 0]),
                                (K.ST_ATTITUDE, [1.5] * 4, [0, 0, 0, 0])):
        st, ok = settling_rule(last, t[-1], code, 1.5)
        np.testing.assert_array_equal(st, want)
        np.testing.assert_array_equal(ok, np.array(settled, dtype=bool))


@pytest.mark.parametrize("mode", ["absolute", "relative"])
def test_settling_tolerances_one_place(mode):
    """The band the kernel receives (build_params, and the drawn initial states of an
    uncertainty study) is Scenario.settling_tolerances of the flight's initial state."""
    from adaptquad.simulate import build_params
    from adaptquad.uncertainty import sample_rows

    sc = load_scenario("sim3-uncertain").replace(**{"cost.settling": mode})
    P = build_params(sc)
    np.testing.assert_array_equal(P[K.P_SETTLE_TOL:K.P_SETTLE_TOL + 4],
                                  sc.settling_tolerances())
    rows, _ = sample_rows(sc, np.arange(5))
    tol = rows[:, K.P_SETTLE_TOL:K.P_SETTLE_TOL + 4]
    np.testing.assert_array_equal(tol, np.broadcast_to(
        sc.settling_tolerances(rows[:, K.P_X0:K.P_X0 + 12]), tol.shape))
    if mode == "relative":  # drawn attitudes move the relative bands
        assert len({tuple(r) for r in tol}) == 5


# ------------------------------------------------------------------------------------------------
# closed-form signals
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("tc", [1e-3, 1e-2])
@pytest.mark.parametrize("tau, e0, tol", [(0.5, 1.0, 0.01), (2.0, 0.1745, 0.001), (0.1, 3.0, 0.02)])
def test_settling_time_first_order(tc, tau, e0, tol):
    """e = e0 exp(-t/tau) leaves the band for good at T* = tau ln(e0/tol); the last sample
    outside the band is the last sample before T*, so T* - tc <= T_s < T*."""
    t = np.arange(0.0, 20.0 * tau, tc)
    e = e0 * np.exp(-t / tau)
    ts = settling_time(t, e, tol, duration=t[-1] + tc)
    t_star = tau * math.log(e0 / tol)
    assert t_star - tc - 1e-12 <= ts < t_star
    # a negative error of the same size settles at the same time (|e|)
    assert settling_time(t, -e, tol, duration=t[-1] + tc) == ts


def test_settling_time_edge_cases():
    t = np.arange(0.0, 1.0, 0.1)
    assert settling_time(t, np.zeros_like(t), 0.01, 1.0) == 0.0  # never outside: 0
    e = np.zeros_like(t)
    e[-1] = 1.0  # outside at the last sample: never settled -> the flight's duration
    assert settling_time(t, e, 0.01, 1.0) == 1.0
    e = np.zeros_like(t)
    e[3] = 0.02
    assert settling_time(t, e, 0.01, 1.0) == t[3]
    assert settling_time(t, e, 0.02, 1.0) == 0.0  # strictly greater than the band
    with pytest.raises(ValueError):
        settling_time(t, e[:-1], 0.01, 1.0)


def test_ivcl_constant_over_and_under_limit_exact():
    """A constant command w above w_max for T gives IVCL = (w - w_max) T (binary-exact values,
    so equality is exact); below w_min gives (w_min - w) T; inside the band 0."""
    tc = 2.0**-10
    n = 3 * 1024  # T = 3 s
    T = n * tc
    w = np.full((n, 4), 300.0)
    w[:, 1] = 279.0  # at the limit: no violation
    w[:, 2] = -20.0  # below w_min = 0
    w[:, 3] = 150.0
    got = ivcl(w, 0.0, 279.0, tc)
    assert got[0] == (300.0 - 279.0) * T
    assert got[1] == 0.0
    assert got[2] == 20.0 * T
    assert got[3] == 0.0


def test_lrc_constant_speed():
    """LRC of a constant w over T is w^2 T (eq. 30); the sign of a negative command is lost."""
    tc = 2.0**-10
    n = 15 * 1024
    w = np.column_stack([np.full(n, 225.5), np.full(n, -100.0), np.zeros(n), np.full(n, 1.0)])
    got = lrc(w, tc)
    np.testing.assert_allclose(got, np.array([225.5**2, 100.0**2, 0.0, 1.0]) * n * tc,
                               rtol=1e-13)


def test_weighted_cost_weights_and_normalisation():
    sc = load_scenario("hover").replace(**{"cost.a": [1.0, 2.0, 0.0, 0.0],
                                           "cost.b": 0.5, "cost.c": 0.0})
    out = weighted_cost(sc, [1.0, 1.0, 5.0, 5.0], [2.0, 2.0, 2.0, 2.0], [9.0] * 4)
    assert out == {"sivcl": 3.0, "sst": 4.0, "slrs": 0.0, "total": 7.0}
    scn = sc.replace(**{"cost.normalise": True, "cost.sivcl_ref": 3.0, "cost.sst_ref": 2.0})
    out = weighted_cost(scn, [1.0, 1.0, 5.0, 5.0], [2.0, 2.0, 2.0, 2.0], [9.0] * 4)
    assert out["sivcl"] == 1.0 and out["sst"] == 2.0 and out["total"] == 3.0


def test_index_terms_on_synthetic_result():
    """index_terms on a SimResult-like object: constant over-limit command and a first-order
    error; checks the plumbing (control period, tolerances, weights) end to end."""
    sc = load_scenario("hover").replace(**{"cost.settling": "absolute", "cost.abs_tol": 0.01,
                                           "simulation.duration_s": 3.0})
    tc = sc.simulation.control_period_s
    n = sc.simulation.n_steps
    t = np.arange(n) * tc
    tau = 0.4
    errors = np.column_stack([0.5 * np.exp(-t / tau), np.zeros(n), np.zeros(n),
                              np.full(n, 0.02)])  # psi never settles
    w = np.full((n, 4), 200.0)
    w[:, 0] = 290.0
    res = SimpleNamespace(scenario=sc, t=t, errors=errors, w_cmd=w, control_period_s=tc,
                          status_code=K.ST_OK, summary=None)
    it = index_terms(res)
    T = n * tc
    np.testing.assert_allclose(it["ivcl"], [11.0 * T, 0.0, 0.0, 0.0], rtol=1e-12)
    np.testing.assert_allclose(it["lrc"], [290.0**2 * T] + [200.0**2 * T] * 3, rtol=1e-12)
    t_star = tau * math.log(0.5 / 0.01)
    assert t_star - tc <= it["settling"][0] < t_star
    assert it["settling"][1] == 0.0 and it["settling"][3] == 3.0
    assert it["total"] == pytest.approx(it["sivcl"] + it["sst"] + it["slrs"], rel=1e-15)
    assert it["penalty"] == 0.0


# ------------------------------------------------------------------------------------------------
# offline recomputation == kernel's online sums
# ------------------------------------------------------------------------------------------------
def _rel(a, b):
    a = np.atleast_1d(np.asarray(a, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


@pytest.fixture(scope="module")
def flights():
    # sim3 with the nominal observer model keeps the rotor limits active for ~1 s (with the
    # scenario's true-model observer they are active at t = 0 only)
    sim3 = load_scenario("sim3").replace(**{"observer.model": "nominal"})
    return {
        "sim3": simulate(sim3),
        "sim1": simulate(load_scenario("sim1")),
        # a coarser control period (5 integration steps per sample) and a relative band
        "sim3_tc5": simulate(sim3.replace(
            **{"simulation.control_period_s": 0.005, "cost.settling": "relative"})),
    }


@pytest.mark.parametrize("name", ["sim3", "sim1", "sim3_tc5"])
def test_offline_index_equals_kernel(flights, name):
    """Both sum the same terms in the same order, so only rounding differs: 1e-9 relative is
    generous (measured ~1e-14; the w^2 offline is the square of a square root)."""
    r = flights[name]
    S = r.summary.raw[0]
    it = index_terms(r)
    if name == "sim3":
        # the test needs rotor limits to be active (non-zero IVCL, applied != commanded)
        assert r.scenario.rotors.limits and S[K.S_T_SAT] > 0.1
        assert np.any(r.w_app != r.w_cmd)
    assert np.all(it["ivcl"] > 0.0)
    assert _rel(it["ivcl"], S[K.S_IVCL:K.S_IVCL + 4]) < 1e-9
    assert _rel(it["lrc"], S[K.S_LRC:K.S_LRC + 4]) < 1e-9
    for key, off in (("sivcl", K.S_SIVCL), ("sst", K.S_SST), ("slrs", K.S_SLRS), ("j", K.S_J)):
        assert _rel(it[key], S[off]) < 1e-9, key
    # settling times: the kernel's rule from its last exceedance
    last = S[K.S_LAST_EXC:K.S_LAST_EXC + 4]
    tcl = r.t[-1]
    expect = np.where(last >= tcl, r.scenario.simulation.duration_s, np.maximum(last, 0.0))
    np.testing.assert_allclose(it["settling"], expect, rtol=0, atol=1e-12)


def test_sim3_z_never_settles_counts_duration(flights):
    """sim3's altitude is still outside the 0.01 m band at the last sample (measured: it
    oscillates by a few cm), so its settling time is the duration 15 s, not the last sample."""
    r = flights["sim3"]
    it = index_terms(r)
    assert abs(r.errors[-1, 0]) > 0.01
    assert it["settling"][0] == 15.0


def test_offline_index_diverged_flight():
    """A wound-up flight (sim1, limits on, no anti-windup, estimate limit 20x): status
    'diverged', settling = duration, the kernel's penalty reproduced."""
    sc = load_scenario("sim1").replace(**{"rotors.limits": True, "adaptation.antiwindup": "none",
                                          "limits.max_estimate_factor": 20.0})
    r = simulate(sc)
    assert r.status == "diverged"
    S = r.summary.raw[0]
    it = index_terms(r)
    assert np.all(it["settling"] == sc.simulation.duration_s)
    assert it["penalty"] > 0
    assert _rel(it["ivcl"], S[K.S_IVCL:K.S_IVCL + 4]) < 1e-9
    assert _rel(it["j"], S[K.S_J]) < 1e-9
    m = flight_metrics(r)
    assert m["status"] == "diverged" and "wound up" in m["status_message"]
    json.dumps(m, allow_nan=False)


# ------------------------------------------------------------------------------------------------
# flight_metrics shape
# ------------------------------------------------------------------------------------------------
def _is_num(x):
    return isinstance(x, float | int) and not isinstance(x, bool)


@pytest.mark.parametrize("name", ["sim3", "sim1"])
def test_flight_metrics_shape_and_json(flights, name):
    r = flights[name]
    m = flight_metrics(r, windows={"early": (0.0, 5.0), "late": (10.0, 15.0)})
    text = json.dumps(m, allow_nan=False)  # strict JSON: no NaN / inf
    assert json.loads(text) == m
    assert m["status"] in ("ok", "diverged", "stopped") and m["status"] == "ok"
    assert isinstance(m["status_message"], str)
    assert m["duration_s"] == pytest.approx(r.scenario.simulation.duration_s)
    assert set(m["outputs"]) == {"z", "phi", "theta", "psi"}
    it = index_terms(r)
    for i, (_, o) in enumerate(m["outputs"].items()):
        for k in ("settling_time_s", "rms_error", "max_abs_error", "final_error"):
            assert _is_num(o[k]), k
        assert set(o["windows"]) == {"early", "late"}
        for w in o["windows"].values():
            assert _is_num(w["rms_error"]) and _is_num(w["max_abs_error"])
        assert o["settling_time_s"] == pytest.approx(it["settling"][i], abs=1e-12)
        # whole-flight statistics from the kernel agree with the recorded trajectory
        e = r.errors[:, i]
        assert o["rms_error"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
        assert o["max_abs_error"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
        assert o["final_error"] == pytest.approx(e[-1], rel=1e-12, abs=1e-15)
        m_early = (r.t >= 0.0) & (r.t < 5.0)
        assert o["windows"]["early"]["rms_error"] == pytest.approx(
            np.sqrt(np.mean(e[m_early] ** 2)), rel=1e-12)
    rot = m["rotors"]
    for k in ("max_commanded_rad_s", "min_commanded_rad_s", "time_limits_active_s"):
        assert _is_num(rot[k])
    assert rot["max_commanded_rad_s"] == pytest.approx(r.w_cmd.max(), rel=1e-12)
    assert rot["min_commanded_rad_s"] == pytest.approx(r.w_cmd.min(), rel=1e-12)
    assert rot["time_limits_active_s"] == pytest.approx(
        r.saturated.sum() * r.control_period_s, rel=1e-9)
    assert len(rot["integral_w2"]) == 4 and len(rot["integral_w"]) == 4
    np.testing.assert_allclose(rot["integral_w2"], it["lrc"], rtol=1e-9)
    np.testing.assert_allclose(rot["integral_w"],
                               np.abs(r.w_cmd).sum(0) * r.control_period_s, rtol=1e-9)
    assert set(m["cost"]) >= {"sivcl", "sst", "slrs", "total"}
    assert m["cost"]["total"] == pytest.approx(it["total"], rel=1e-9)
    assert set(m["estimates_final"]) == {"m", "Ixx", "Iyy", "Izz"}
    assert set(m["true_params_final"]) == {"m", "Ixx", "Iyy", "Izz"}
    if r.scenario.observer.enabled:
        assert len(m["observer"]["rms_error"]) == 4 and len(m["observer"]["final_error"]) == 4
    else:
        assert m["observer"] is None
    assert m["settling"]["mode"] == r.scenario.cost.settling
    assert len(m["settling"]["tolerances"]) == 4
