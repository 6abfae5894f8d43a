"""The kernel's closed loop agrees with the independent DOP853 reference model.

dt = Tc = 1 ms, 10 s flights, comparison at every recorded control sample of the 12 plant states,
a_hat (4), D_hat (4), the observer's d_hat (4) and the final state. Tolerance 1e-6 absolute
(the issue's requirement): RK4 at 1 ms on these dynamics has a global error of ~1e-12..1e-9
(see test_integrator for the dt^4 law), the reference is converged to ~1e-10 relative, so a
modelling difference (a sign, a lag of one sample, a wrong parameter) shows up as >> 1e-6 while
integration error does not. The measured maxima are asserted a second time, tighter, so a
regression in accuracy is visible before it reaches 1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptquad.kernels import names as K
from adaptquad.kernels.controllers import adaptive as KA
from adaptquad.reference_model import simulate_reference
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, simulate

TOL = 1e-6


def _sim1():
    # Sim 1 tracking, estimates 100 % off; the schedule moved inside the 10 s (2.5, 5, 7.5 s)
    return load_scenario("sim1").replace(**{
        "simulation.duration_s": 10.0, "plant.schedule_times_s": [2.5, 5.0, 7.5],
        "plant.schedule_factors": [1.1, 1.2, 1.3]})


def _sim2():
    # hover with the disturbance of eq. 44 switched off at 7.5 s, observer + composite control on
    return load_scenario("sim2").replace(**{"simulation.duration_s": 10.0})


def _sim3():
    # set point from 10 deg attitude, 20 % uncertainty, limits 0..279 rad/s, disturbance, observer.
    # The observer model is pinned to "nominal": with it the limits are active for ~900 samples
    # (with model "true", the scenario file's current choice, only the t = 0 sample saturates).
    return load_scenario("sim3").replace(**{"simulation.duration_s": 10.0,
                                            "observer.model": "nominal",
                                            "observer.gamma_model": "estimate"})


def _variants():
    # paths the paper scenarios leave unused: D_hat (gamma2 > 0), freeze anti-windup under rotor
    # limits, the observer on the live estimates (errata 14), gamma on the true parameters, and
    # a hold of two RK4 steps (dt = 0.5 ms, Tc = 1 ms), and a full observer gain matrix (not
    # block-diagonal: the kernel's general observer path; sim2/sim3 use the block fast path).
    # With the live estimates in the observer m_hat falls to ~0.17 kg and the observer is fast:
    # at dt = 1 ms the RK4 error of d_hat is
    # 1.5e-6 (measured; it falls 16x per halving of dt: 9.5e-8 at 0.5 ms, 6.0e-9 at 0.25 ms, so it
    # is integration error, not a model difference), hence dt = 0.5 ms here. No schedule and the
    # window open throughout, so the reference may sample them per control period.
    base = load_scenario("sim3")
    A = np.asarray(base.disturbance.A)
    C = np.asarray(base.disturbance.C)
    # two-gain Lv (poles -10, -10) plus 0.5 in every entry: A - L C stays stable (max Re -6.6)
    L = base.observer.gain_matrix(A, C) + 0.5
    return base.replace(**{
        "observer.structure": "matrix", "observer.L": L.tolist(),
        "simulation.duration_s": 3.0, "simulation.dt_s": 5e-4,
        "gains.gamma2": [0.5, 0.01, 0.01, 0.01],
        "adaptation.antiwindup": "freeze", "observer.model": "estimate",
        "observer.gamma_model": "true", "reference.amplitude": [0.5, 5.0, 5.0, 5.0],
        "reference.omega_rad_s": [1.0] * 4})


def _adapt_off():
    # [adaptation] enabled = false (the stand-in baseline, issue 11 item 2d): a_hat and D_hat
    # held at their initial values, in the kernel and in the reference alike
    return load_scenario("sim3").replace(**{"simulation.duration_s": 2.0,
                                            "adaptation.enabled": False,
                                            "gains.gamma2": 0.5})


# name -> (scenario, regression bound on states/estimates/D_hat/d_hat, reference step).
# Regression bounds ~20-100x the measured maxima: 9.5e-13 (sim1), 2.5e-10 (sim2, d_hat),
# 3.4e-9 (sim3, d_hat), 9.5e-8 (variants, d_hat), 2.5e-10 (adapt-off, d_hat). kappa and the
# final state (which holds kappa, |kappa| up to ~130 in sim3) are held to TOL only.
CASES = {"sim1": (_sim1, 1e-10, None), "sim2": (_sim2, 1e-8, None),
         "sim3": (_sim3, 1e-7, None), "variants": (_variants, 2e-6, 1e-3),
         "adapt-off": (_adapt_off, 1e-8, None)}


def _libm(make):
    return lambda: make().replace(**{"simulation.trig": "libm"})


# the cases above fly the default trig (simulation.trig = "auto": the angle sum on eq. 6, the
# kernel's later RK4 stages' trig from a libm base); simulation.trig = "libm" is held to the
# same bounds: the two differ by ~1e-14 in the states (test_trig_sum.py), far below the
# integration error. sim3 (block-diagonal observer) and variants (the general observer's entry,
# a hold of two RK4 steps)
CASES.update({f"{k}+libm": (_libm(CASES[k][0]), *CASES[k][1:]) for k in ("sim3", "variants")})


@pytest.fixture(scope="module", params=sorted(CASES))
def pair(request):
    make, tight, step = CASES[request.param]
    sc = make()
    assert sc.simulation.control_period_s == 1e-3
    if not request.param.startswith("variants"):
        assert sc.simulation.dt_s == 1e-3
    return request.param, sc, simulate(sc), simulate_reference(sc, step=step), tight


def test_same_samples(pair):
    _, sc, r, ref, _ = pair
    assert r.status == "ok"
    assert len(r.t) == len(ref.t) == round(sc.simulation.duration_s / 1e-3)
    assert np.array_equal(r.t, ref.t)


def test_states_agree(pair):
    name, sc, r, ref, tight = pair
    diffs = {
        "states": np.max(np.abs(r.states - ref.states), axis=0),
        "estimates": np.max(np.abs(r.estimates - ref.estimates), axis=0),
        "dhat_bias": np.max(np.abs(r.dhat_bias - ref.dhat_bias), axis=0),
        "disturbance_estimate": np.max(np.abs(r.disturbance_estimate
                                              - ref.disturbance_estimate), axis=0),
    }
    loose = {
        "kappa": np.max(np.abs(r.kappa - ref.kappa), axis=0),
        "final": np.abs(r.summary.final_state[0] - ref.final[:KA.N_Y]),
    }
    print(name, {k: float(v.max()) for k, v in {**diffs, **loose}.items()})
    for k, v in {**diffs, **loose}.items():
        assert np.all(v < TOL), (name, k, v)
    for k, v in diffs.items():
        assert np.all(v < tight), (name, k, v)


def test_commands_agree(pair):
    # rotor commands: relative to the ~230 rad/s speeds (measured max difference 1.3e-7 rad/s)
    name, sc, r, ref, _ = pair
    assert np.max(np.abs(r.w_cmd - ref.w_cmd)) < 1e-6 * 300
    assert np.max(np.abs(r.w_app - ref.w_app)) < 1e-6 * 300
    np.testing.assert_allclose(r.u_app, ref.u_app, rtol=0, atol=1e-6)


def test_scenario_features_exercised(pair):
    """Each case really contains what it claims to test."""
    name, sc, r, ref, _ = pair
    name, _, trig = name.partition("+")
    assert sc.simulation.trig == (trig or "auto")
    assert build_params(sc)[K.P_TRIG_SUM] == (0.0 if trig == "libm" else 1.0)
    # kernel observer/exosystem path: general 8x8 for "variants", block-diagonal otherwise
    assert build_params(sc)[K.P_OBS_BLOCK] == (0.0 if name == "variants" else 1.0)
    if name == "sim1":
        # the true parameters step three times within the flight, estimates start 100 % off
        assert len(np.unique(r.true_params[:, 0])) == 4
        assert r.estimates[0, 0] == pytest.approx(2 * 0.65)
        assert np.max(np.abs(r.reference[:, 0])) > 9.0
    elif name == "sim2":
        assert sc.observer.enabled and sc.observer.compensate
        assert np.max(np.abs(r.disturbance_estimate[:, 0])) > 1.0
        assert np.all(r.disturbance[r.t >= 7.5] == 0.0) and np.any(r.disturbance[r.t < 7.5] != 0)
    elif name == "adapt-off":
        assert np.all(r.estimates == sc.initial_estimates) and np.all(r.dhat_bias == 0.0)
        assert np.all(ref.estimates == sc.initial_estimates) and np.all(ref.dhat_bias == 0.0)
    elif name == "variants":
        assert np.max(np.abs(r.dhat_bias[:, 0])) > 0.1  # D_hat moves
        assert np.sum(r.saturated) > 1000
        # frozen adaptation: no change of a_hat or D_hat over a saturated hold
        step = np.abs(np.diff(np.hstack([r.estimates, r.dhat_bias]), axis=0)).max(axis=1)
        assert np.all(step[r.saturated[:-1]] == 0.0)
        assert np.max(step[~r.saturated[:-1]]) > 1e-3
    else:
        assert sc.rotors.limits and sc.observer.enabled
        early = r.t < 0.5
        assert np.any(r.w_cmd[early] > 279.0)
        assert np.all(r.w_app <= 279.0)
        assert np.sum(r.saturated) > 100
