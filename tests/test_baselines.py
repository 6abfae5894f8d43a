"""The baseline controllers (PID, LQR, SMC; docs/controllers.md) on the reference model.

Each property is derived analytically and checked on adaptquad.reference_model, and the
compiled baselines (adaptquad.kernels.controllers) agree with the reference model within 1e-6
over 10 s (test_kernel_agrees_with_reference), so the properties hold for them too: PID's
integrator removes a constant disturbance's steady-state error,
the LQR gain solves the Riccati equation of the hover linearisation (and matches the closed form
of a double integrator), SMC's sliding variable reaches its boundary layer in the predicted time,
every baseline flies the paper's scenarios without diverging, and bad scenario values are one-
line ConfigErrors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from adaptquad.design import hover_linearisation, lqr_gain
from adaptquad.errors import ConfigError
from adaptquad.reference_model import ReferenceModel, simulate_reference
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate

TABLE1 = np.array([0.65, 7.5e-3, 7.5e-3, 1.3e-2])


def _quiet(kind: str, **over):
    """Hover at z = 1 m with the exact model: no limits, no observer, no disturbance."""
    base = {"controller.kind": kind, "simulation.duration_s": 5.0, "simulation.dt_s": 0.01,
            "simulation.control_period_s": 0.01, "initial.position_m": [0.0, 0.0, 1.0],
            "initial.attitude_deg": [0.0, 0.0, 0.0], "reference.offset": [1.0, 0.0, 0.0, 0.0],
            "estimates.factor": 1.0, "rotors.limits": False, "observer.enabled": False,
            "disturbance.enabled": False, "observer.compensate": False}
    return load_scenario("hover").replace(**{**base, **over})


# ------------------------------------------------------------------------------------ PID
def _constant_disturbance(d: float) -> dict:
    # chi_dot = A chi with A = 0: d1 = chi_1 = d for all t (eq. 43 with a constant exosystem)
    return {"disturbance.enabled": True, "disturbance.t_on_s": 0.0, "disturbance.t_off_s": 1e3,
            "disturbance.A": np.zeros((8, 8)).tolist(), "disturbance.chi0": [d] + [0.0] * 7}


@pytest.mark.parametrize("ki", [0.0, 2.0])
def test_pid_integrator_removes_constant_disturbance(ki):
    """z_ddot = alpha + d with the exact model (v1 = m (g + alpha), no limits). At rest
    (z_dot = 0, eps constant, D = 0) alpha = -d; alpha = kp eps + ki I. With ki = 0:
    eps = -d / kp and eps = -ko e, so e = z - z_d = d / (kp ko). With ki > 0, I_dot = eps
    forces eps = 0 at rest, hence e = 0. The z channel's linear loop, s^3 (tau s + 1) +
    (s + ko) [kp s (tau s + 1) + ki (tau s + 1) + kd s^2] = 0, is stable: poles -22.2,
    -1.67 +- 2.15j, -0.487 for ki = 2 (hence 25 s) and -22.2, -1.91 +- 1.89j for ki = 0."""
    d, ko, kp, kd = 0.5, 2.0, 4.0, 0.1
    sc = _quiet("pid", **_constant_disturbance(d), **{
        "simulation.duration_s": 25.0, "pid.ko": ko, "pid.kp": kp, "pid.ki": ki,
        "pid.kd": kd, "pid.tau_d": 0.05})
    r = simulate_reference(sc)
    e = r.states[:, 2] - 1.0
    e_final = e[-1]
    if ki == 0.0:
        # the transient decays like exp(-1.91 t): ~1e-21 at 25 s; the sampled loop has the
        # same equilibrium (everything is constant there)
        assert e_final == pytest.approx(d / (kp * ko), rel=1e-8, abs=0)
    else:
        # slowest pole -0.487: the peak error (~0.1 m) decays to ~1e-6 in 25 s
        assert abs(e_final) < 1e-4
        assert np.max(np.abs(e)) > 0.02  # the disturbance did push it away first
        # the integrator holds the disturbance: ki I -> -d
        assert ki * r.controller_states[-1, 0] == pytest.approx(-d, rel=1e-3)


def test_pid_integrator_frozen_while_saturated():
    """antiwindup = "freeze": I_dot = 0 over every hold that follows a saturated sample."""
    sc = load_scenario("sim3").replace(**{
        "controller.kind": "pid", "observer.compensate": False, "simulation.duration_s": 1.0,
        "simulation.dt_s": 0.01, "simulation.control_period_s": 0.01})
    r = simulate_reference(sc, rtol=1e-8, atol=1e-10)
    dI = np.abs(np.diff(r.controller_states[:, 0:4], axis=0)).max(axis=1)
    assert r.saturated.sum() >= 3
    assert np.all(dI[r.saturated[:-1]] == 0.0)
    assert np.max(dI[~r.saturated[:-1]]) > 0.0


def test_pid_no_derivative_kick():
    """f(0) = eps(0): the filtered derivative D = (eps - f) / tau_d is 0 at t = 0, so the first
    command equals the command with kd = 0."""
    sc = load_scenario("sim3").replace(**{"controller.kind": "pid", "observer.compensate": False,
                                          "pid.kd": 0.5})
    m = ReferenceModel(sc)
    z = m.initial_state()
    v = m.ctrl.command(0.0, z[:12], m.xc(z), m.reference(0.0), 0.0)
    m0 = ReferenceModel(sc.replace(**{"pid.kd": 0.0}))
    v0 = m0.ctrl.command(0.0, z[:12], m0.xc(z), m0.reference(0.0), 0.0)
    np.testing.assert_array_equal(v, v0)


# ------------------------------------------------------------------------------------ LQR
def _double_integrator_gain(a, qp, qv, r):
    """Closed form for a x_ddot = u, J = int qp x^2 + qv x_dot^2 + r u^2: u = -k1 x - k2 x_dot,
    k1 = sqrt(qp / r), k2 = sqrt(qv / r + 2 a k1) (P = [[p1, p2], [p2, p3]] from the 2x2 CARE:
    p2^2 = qp r a^2, p3^2 = r a^2 (qv + 2 p2 / a), K = [p2, p3] / (r a))."""
    k1 = math.sqrt(qp / r)
    return k1, math.sqrt(qv / r + 2.0 * a * k1)


@pytest.mark.parametrize("weights", [
    (None, None, None),  # the defaults
    ([3.0, 0.5, 0.2, 0.1], [1.0, 0.0, 0.01, 2.0], [0.5, 10.0, 100.0, 3.0]),
])
def test_lqr_gain_solves_care(weights):
    sc = load_scenario("sim3")
    q_pos, q_vel, r = (w if w is not None else d for w, d in
                       zip(weights, (sc.lqr.q_pos, sc.lqr.q_vel, sc.lqr.r), strict=True))
    a_n = sc.initial_estimates
    K = lqr_gain(a_n, q_pos, q_vel, r)
    A, B = hover_linearisation(a_n)
    Q = np.diag(np.concatenate([q_pos, q_vel]))
    R = np.diag(r)
    P = solve_continuous_are(A, B, Q, R)
    res = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q
    assert np.max(np.abs(res)) < 1e-9 * max(1.0, np.max(np.abs(P)))
    np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ P), rtol=1e-12, atol=0)
    assert K.shape == (4, 8)
    # independent check: per channel the double integrator's closed form (decoupled A, B)
    for i in range(4):
        k1, k2 = _double_integrator_gain(a_n[i], q_pos[i], q_vel[i], r[i])
        assert K[i, i] == pytest.approx(k1, rel=1e-7)
        assert K[i, 4 + i] == pytest.approx(k2, rel=1e-7)
        off = np.delete(K[i], [i, 4 + i])
        assert np.max(np.abs(off)) < 1e-9 * max(k1, k2)
    poles = np.linalg.eigvals(A - B @ K)
    assert np.max(poles.real) < 0.0


def test_lqr_default_poles():
    """The defaults put a double pole at -[3, 6, 6, 2] rad/s per channel for Table 1's a."""
    sc = load_scenario("sim2")  # exact estimates: a_n = Table 1
    np.testing.assert_allclose(sc.initial_estimates, TABLE1)
    A, B = hover_linearisation(TABLE1)
    K = lqr_gain(TABLE1, sc.lqr.q_pos, sc.lqr.q_vel, sc.lqr.r)
    poles = np.sort(np.linalg.eigvals(A - B @ K).real)
    # a double pole is sensitive (sqrt of the rounding): 1e-6 relative
    np.testing.assert_allclose(poles, [-6, -6, -6, -6, -3, -3, -2, -2], rtol=1e-6)


def test_lqr_command_is_hover_plus_feedback():
    sc = _quiet("lqr", **{"initial.position_m": [0.0, 0.0, 0.7]})
    m = ReferenceModel(sc)
    z = m.initial_state()
    v = m.ctrl.command(0.0, z[:12], m.xc(z), m.reference(0.0), 0.0)
    K = lqr_gain(sc.initial_estimates, sc.lqr.q_pos, sc.lqr.q_vel, sc.lqr.r)
    ex = np.zeros(8)
    ex[0] = -0.3
    expect = np.array([TABLE1[0] * 9.8, 0.0, 0.0, 0.0]) - K @ ex
    np.testing.assert_allclose(v, expect, rtol=1e-14, atol=1e-15)


# ------------------------------------------------------------------------------------ SMC
def test_smc_reaches_boundary_layer_in_predicted_time():
    """With k = 0, the exact model, no disturbance and no limits, outside the layer
    sigma_dot = e_ddot + lam e_dot = alpha + lam e_dot = -eta sign(sigma): |sigma| falls at
    eta and reaches phi at T = (|sigma(0)| - phi) / eta. Under the 1 ms zero-order hold alpha
    uses e_dot(t_k), so over a hold sigma_dot = -eta sign + lam (e_dot(t) - e_dot(t_k)), a drift
    of at most lam max|e_ddot| Tc / 2 = 2 * 1 * 1e-3 / 2 = 1e-3 m/s^2 against eta = 1 (0.1 %
    of T); the layer is detected at the first sample inside it (up to Tc late). Tolerance:
    Tc + 0.2 % of T. z and roll step together; their coupling (cos phi inside a hold) is
    O(Tc) as well."""
    lam, eta, phi = 2.0, [1.0, 0.2, 1.0, 1.0], [0.1, 0.02, 0.1, 0.1]
    sc = _quiet("smc", **{
        "simulation.duration_s": 2.5, "simulation.dt_s": 1e-3,
        "simulation.control_period_s": 1e-3, "initial.position_m": [0.0, 0.0, 0.0],
        "reference.offset": [1.0, 5.0, 0.0, 0.0], "smc.lambda": lam, "smc.k": 0.0,
        "smc.eta": eta, "smc.phi": phi})
    r = simulate_reference(sc, rtol=1e-9, atol=1e-11)
    qd = sc.reference.evaluate(r.t)
    sigma = (r.states[:, 8:12]) + lam * (r.states[:, 2:6] - qd)
    tc = 1e-3
    for ch in (0, 1):
        s0 = abs(sigma[0, ch])
        predicted = (s0 - phi[ch]) / eta[ch]
        inside = np.nonzero(np.abs(sigma[:, ch]) <= phi[ch])[0]
        reached = r.t[inside[0]]
        print("channel", ch, "sigma0", s0, "predicted", predicted, "reached", reached)
        assert predicted > 0.5
        assert abs(reached - predicted) <= tc + 2e-3 * predicted
        # and it stays in the layer afterwards (the layer is invariant)
        assert np.all(np.abs(sigma[inside[0]:, ch]) <= phi[ch] * (1 + 1e-6))


# ------------------------------------------------------------------- the paper's scenarios
def _paper(name: str, kind: str):
    over = {"controller.kind": kind, "observer.compensate": False,
            "simulation.dt_s": 5e-3, "simulation.control_period_s": 5e-3}
    if name == "sim1":
        # schedule moved inside the 10 s, as in test_reference
        over.update({"simulation.duration_s": 10.0, "plant.schedule_times_s": [2.5, 5.0, 7.5],
                     "plant.schedule_factors": [1.1, 1.2, 1.3]})
    else:
        over["simulation.duration_s"] = 10.0
    return load_scenario(name).replace(**over)


# bounds on the last 2 s (of 10): the z errors come from the baselines' model error (nominal
# a_n = 2 a in sim1, 0.8 a in sim3: a gravity feed-forward off by 100 % / 20 % that only PID's
# integrator removes) and the disturbance of eq. 44; the angles track within 0.05 rad (~3 deg).
# Measured (max over the three kinds; the printout has each): z 0.95 m (sim1, LQR), 0.044 m
# (sim2, LQR), 0.38 m (sim3, LQR); angles <= 0.011 rad. The bounds are ~2x loose on purpose:
# this test catches divergence and gross regressions, the analytic tests above check the laws.
Z_BOUND = {"sim1": 2.0, "sim2": 0.1, "sim3": 1.0}


@pytest.mark.parametrize("kind", ["pid", "lqr", "smc"])
@pytest.mark.parametrize("name", ["sim1", "sim2", "sim3"])
def test_baselines_fly_paper_scenarios(name, kind):
    sc = _paper(name, kind)
    r = simulate_reference(sc, rtol=1e-8, atol=1e-10)
    assert np.all(np.isfinite(r.final))
    e = r.states[:, 2:6] - sc.reference.evaluate(r.t)
    last = r.t >= r.t[-1] - 2.0
    worst = np.abs(e[last]).max(axis=0)
    print(name, kind, "last 2 s max |e|", worst, "saturated", r.saturated.mean())
    assert np.max(np.abs(r.states[:, 3:5])) < math.radians(30.0)
    assert worst[0] < Z_BOUND[name]
    assert np.all(worst[1:] < 0.05)


# ------------------------------------------------------------------------- scenario errors
@pytest.mark.parametrize("over, field", [
    ({"controller.kind": "mpc"}, "controller.kind"),
    ({"controller.kind": 3}, "controller.kind"),
    ({"pid.tau_d": 0.0}, "pid.tau_d"),
    ({"pid.tau_d": -0.01}, "pid.tau_d"),
    ({"pid.tau_d": "fast"}, "pid.tau_d"),
    ({"pid.antiwindup": "clamp"}, "pid.antiwindup"),
    ({"pid.kp": [1.0, 2.0]}, "pid.kp"),
    ({"pid.ki": -1.0}, "pid.ki"),
    ({"lqr.r": 0.0}, "lqr.r"),
    ({"lqr.q_pos": 0.0}, "lqr.q_pos"),
    ({"smc.phi": 0.0}, "smc.phi"),
    ({"smc.lambda": -1.0}, "smc.lambda"),
    ({"controller.kind": "smc", "observer.enabled": True, "observer.compensate": True},
     "observer.compensate"),
])
def test_scenario_errors_are_one_line(over, field):
    with pytest.raises(ConfigError) as exc:
        load_scenario("hover").replace(**over)
    msg = str(exc.value)
    assert exc.value.field == field
    assert "\n" not in msg and msg.startswith(field)


def test_unknown_key_in_baseline_section():
    from adaptquad.scenario import scenario_from_dict

    with pytest.raises(ConfigError) as exc:
        scenario_from_dict({"pid": {"kp": 1.0, "tau": 0.1}})
    assert exc.value.field == "pid.tau" and "tau_d" in str(exc.value)


def _kernel_case(kind: str, name: str):
    """10 s at dt = Tc = 1 ms (as tests/test_reference.py). sim1: tracking with the parameter
    schedule and the nominal model 100 % off; sim3: rotor limits active, the disturbance on, the
    observer running (its estimate unused: composite control is the adaptive controller's)."""
    if name == "sim1":
        sc = load_scenario("sim1").replace(**{
            "simulation.duration_s": 10.0, "plant.schedule_times_s": [2.5, 5.0, 7.5],
            "plant.schedule_factors": [1.1, 1.2, 1.3]})
    else:
        sc = load_scenario("sim3").replace(**{"simulation.duration_s": 10.0,
                                              "observer.model": "nominal"})
    return sc.replace(**{"controller.kind": kind, "observer.compensate": False,
                         "simulation.dt_s": 1e-3, "simulation.control_period_s": 1e-3,
                         "simulation.record_every": 1})


@pytest.mark.parametrize("name", ["sim1", "sim3"])
@pytest.mark.parametrize("kind", ["pid", "lqr", "smc"])
def test_kernel_agrees_with_reference(kind, name):
    """The compiled baseline (adaptquad.kernels.controllers.<kind>) against the reference
    model's independent implementation, at every control sample: plant states, controller
    states and the observer within 1e-6 (the adaptive controller's tolerance, test_reference),
    rotor commands within 1e-6 relative to the ~230 rad/s speeds."""
    sc = _kernel_case(kind, name)
    r = simulate(sc)
    ref = simulate_reference(sc)
    assert r.summary.status[0] == "ok" and len(r.t) == len(ref.t)
    assert np.max(np.abs(r.states - ref.states)) < 1e-6
    assert np.max(np.abs(r.kappa - ref.kappa), initial=0.0) < 1e-6
    assert r.controller_states.shape == ref.controller_states.shape
    if r.controller_states.size:
        assert np.max(np.abs(r.controller_states - ref.controller_states)) < 1e-6
    assert np.max(np.abs(r.w_cmd - ref.w_cmd)) < 1e-6 * 300
    np.testing.assert_allclose(r.u_app, ref.u_app, rtol=0, atol=1e-6)
    if name == "sim3":  # the case exercises the limits
        assert np.sum(r.saturated) > 10


def test_baseline_sections_round_trip():
    sc = load_scenario("hover").replace(**{"controller.kind": "smc", "smc.lambda": 3.0,
                                           "pid.tau_d": 0.05, "lqr.r": [1.0, 2.0, 3.0, 4.0]})
    from adaptquad.scenario import scenario_from_dict

    back = scenario_from_dict(sc.to_dict())
    assert back == sc
    assert back.smc.lambda_ == (3.0,) * 4 and back.to_dict()["smc"]["lambda"] == [3.0] * 4


def test_outside_controller_through_the_interface():
    """The documented extension route of the reference model: a controller defined here (a PI
    on z, a PD on the angles, through the nominal inversion) flies without any registration."""
    from adaptquad.reference_model import Controller, nominal_inversion

    class ToyPI(Controller):
        n_states = 1  # integral of the z error

        def rhs(self, t, x, xc, ref, sat):
            return np.array([ref[0][0] - x[2]])

        def command(self, t, x, xc, ref, omega_r):
            e, e1 = x[2:6] - ref[0], x[8:12] - ref[1]
            alpha = ref[2] - 4.0 * e - 4.0 * e1
            alpha[0] += 2.0 * xc[0]
            return nominal_inversion(self.nom, x, alpha, omega_r)

    sc = _quiet("adaptive", **{"initial.position_m": [0.0, 0.0, 0.5], "estimates.factor": 0.9})
    r = ReferenceModel(sc, controller=ToyPI, rtol=1e-8, atol=1e-10).run(8.0)
    assert r.controller_states.shape == (len(r.t), 1)
    # 10 % mass error: the integrator takes up the missing thrust, z -> 1 m
    assert abs(r.states[-1, 2] - 1.0) < 0.05 and abs(r.states[0, 2] - 0.5) < 1e-12


def test_a_baseline_is_tunable(tmp_path):
    """`tune` searches a baseline's own gains (here PID's kp, ki on sim3-uncertain, tiny budget)
    and validates the result beside the scenario's hand gains (the paper's adaptive gains are
    not a candidate for another controller)."""
    from adaptquad.robust import tune_robust

    sc = load_scenario("sim3-uncertain").replace(**{
        "controller.kind": "pid", "observer.compensate": False, "simulation.duration_s": 1.0,
        "tuning.budget": 48, "tuning.samples": 2, "tuning.validation_samples": 4,
        "tuning.validate_top": 2, "tuning.rescore_top": 2, "tuning.rescore_samples": 4,
        "tuning.parameters": ["kp", "ki"], "tuning.scale": "log", "tuning.lower": [1.0, 0.1],
        "tuning.upper": [40.0, 20.0]})
    res = tune_robust(sc, tmp_path / "t")
    labels = [c["label"] for c in res["validation"]["candidates"]]
    assert "scenario" in labels and "paper row 1" not in labels
    assert set(res["best_gains"]) == {"kp", "ki"} or all(
        k.split(".")[0] in ("kp", "ki", "ko", "kd") for k in res["best_gains"])
    v = res["validation"]
    tuned = [c for c in v["candidates"] if c["label"].startswith("candidate")]
    key = "mean" if v["aggregate"] == "mean" else "cvar95"
    assert v["chosen"][key] == min(c[key] for c in tuned)
