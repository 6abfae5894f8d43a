"""Properties of the adaptive controller (eqs. 13-25, corrected) and the disturbance observer
(eqs. 45-49, corrected), measured on closed-loop flights of the compiled kernel.

Measured values (dt = Tc = 1 ms unless stated) are quoted beside each assertion; the bounds
leave a margin of a few times the measurement so that a real regression (a sign error, a wrong
regressor, a wound-up estimate) fails while rounding-level changes do not.
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptquad.kernels import names as K
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate

CONST = {"plant.schedule_times_s": [], "plant.schedule_factors": []}


def _step(dt, tc=None):
    return {"simulation.dt_s": dt, "simulation.control_period_s": dt if tc is None else tc}


def _rms(r, t0, t1):
    m = (r.t >= t0) & (r.t < t1)
    return np.sqrt(np.mean(r.errors[m] ** 2, axis=0))


@pytest.fixture(scope="module")
def sim1_const():
    """Sim 1 with constant true parameters; no disturbance, no rotor limits applied."""
    sc = load_scenario("sim1").replace(**CONST)
    assert not sc.disturbance.enabled and not sc.rotors.limits and not sc.observer.enabled
    return sc


@pytest.fixture(scope="module")
def lyap_runs(sim1_const):
    return {
        "1ms": simulate(sim1_const.replace(**_step(1e-3))),
        "0.5ms": simulate(sim1_const.replace(**_step(5e-4))),
        "dt/2": simulate(sim1_const.replace(**_step(5e-4, 1e-3))),  # only RK4 step halved
    }


def _max_increase(r):
    d = np.diff(r.lyapunov)
    return max(float(d.max()), 0.0), float(d[d > 0].sum())


# ------------------------------------------------------------------------------------------------
# (a) Lyapunov: V of eq. 13 non-increasing up to the zero-order-hold error
# ------------------------------------------------------------------------------------------------
def test_lyapunov_non_increasing(lyap_runs):
    """V_dot = -s' K_D s exactly in continuous time (errata 1-3). Measured at Tc = 1 ms:
    V(0) = 8.787, V(40 s) = 4.2e-4, max single-sample increase 1.30e-6 (1.5e-7 V(0)),
    sum of all increases 3.3e-6; bound 1e-6 V(0) per sample and 1e-5 V(0) in total."""
    r = lyap_runs["1ms"]
    assert r.status == "ok"
    V = r.lyapunov
    V0 = V[0]
    assert V[-1] < 1e-3 * V0
    inc, total = _max_increase(r)
    assert inc < 1e-6 * V0
    assert total < 1e-5 * V0


def test_lyapunov_increase_is_zoh_error(lyap_runs):
    """Halving Tc (with dt) shrinks the largest increase at least like Tc^2 (measured factor
    0.122, i.e. ~Tc^3: 1.30e-6 -> 1.59e-7), bound 0.35 (0.25 would be exact O(Tc^2); slack for
    the increases' changing location). Halving only the RK4 step at fixed Tc leaves it
    unchanged (measured ratio 1.000000001), so it is the hold, not the integrator."""
    a, _ = _max_increase(lyap_runs["1ms"])
    b, _ = _max_increase(lyap_runs["0.5ms"])
    c, _ = _max_increase(lyap_runs["dt/2"])
    assert a > 0
    assert b / a < 0.35
    assert abs(c / a - 1.0) < 0.01


def test_lyapunov_grows_when_applied_differs_from_commanded():
    """The measure can fail: under rotor limits (applied != commanded) without anti-windup the
    same V grows (measured over 10 s: V up to 3.9e5 from V(0) = 8.8, largest single-sample
    increase 173 = 20 V(0)); bound 1e-3 V(0), 1000x the limit used above."""
    sc = load_scenario("sim1").replace(**CONST, **{"rotors.limits": True,
                                                   "simulation.duration_s": 10.0})
    r = simulate(sc)
    inc, _ = _max_increase(r)
    assert inc > 1e-3 * r.lyapunov[0]


# ------------------------------------------------------------------------------------------------
# (b) bounded estimates, (c) convergence of the tracking error
# ------------------------------------------------------------------------------------------------
def test_estimates_bounded_by_lyapunov(lyap_runs, sim1_const):
    """V non-increasing implies |a_hat_i - a_i| <= sqrt(2 Gamma1_i V(0)) at all times. Measured
    max m_hat = 2.910 against the bound 0.65 + 2.369 = 3.019; inertias stay at ~2x truth."""
    r = lyap_runs["1ms"]
    a = r.true_params[0]
    bound = np.sqrt(2.0 * np.asarray(sim1_const.gains.gamma1) * r.lyapunov[0])
    dev = np.abs(r.estimates - a).max(axis=0)
    assert np.all(np.isfinite(r.estimates))
    assert np.all(dev <= bound * (1 + 1e-6))
    assert r.estimates[:, 0].max() < 3.1


def test_estimates_bounded_with_parameter_steps():
    """The paper's Sim 1 (true m and I step up at 10, 20, 30 s): estimates stay finite and
    within 3x of max(initial estimate, truth); measured max m_hat 2.91 (2.2x of 1.3 kg)."""
    r = simulate(load_scenario("sim1"))
    assert r.status == "ok"
    ref = np.maximum(r.estimates[0], r.true_params.max(axis=0))
    assert np.all(np.abs(r.estimates) < 3.0 * ref)
    # the mass, whose regressor is rich (~g), follows each step (measured 0.8433 vs 0.845)
    assert r.estimates[-1, 0] == pytest.approx(r.true_params[-1, 0], rel=0.02)


def test_tracking_converges_constant_params(lyap_runs):
    """RMS error of the last 10 s against the first 10 s. Measured: z 0.363 -> 4.3e-6 m,
    phi/theta/psi 0.0435 -> 3.9e-4 / 3.8e-4 / 6.6e-4 rad (ratios <= 0.015); bound 0.05."""
    r = lyap_runs["1ms"]
    first = _rms(r, 0.0, 10.0)
    last = _rms(r, 30.0, 40.0 + 1e-9)
    assert np.all(last < 0.05 * first), (first, last)


# ------------------------------------------------------------------------------------------------
# (d) observer error decay (eq. 49)
# ------------------------------------------------------------------------------------------------
def _observer_error(r):
    sc = r.scenario
    A = np.asarray(sc.disturbance.A)
    C = np.asarray(sc.disturbance.C)
    Lv = sc.observer.gain_matrix(A, C)
    chi_hat = r.kappa + r.states[:, 8:12] @ Lv.T  # chi_hat = kappa + Lv v (eq. 47)
    return r.chi - chi_hat, A - Lv @ C


def _block_rates(r, err, t0, t1):
    m = (r.t >= t0) & (r.t < t1)
    rates = []
    for b in range(4):
        eb = np.linalg.norm(err[m, 2 * b:2 * b + 2], axis=1)
        rates.append(np.polyfit(r.t[m], np.log(eb), 1)[0])
    return np.array(rates)


def _block_slowest(M):
    return np.array([np.linalg.eigvals(M[2 * b:2 * b + 2, 2 * b:2 * b + 2]).real.max()
                     for b in range(4)])


@pytest.fixture(scope="module")
def sim2_true_model():
    return load_scenario("sim2").replace(**{"observer.model": "true"})


def test_observer_error_decays_at_pole_rate(sim2_true_model):
    """With the observer's model equal to the plant, chi - chi_hat obeys eq. 49. Poles
    [-6, -12]: on 0.5..2.5 s the -6 mode dominates (the -12 mode is e^-3 = 5 % of it at 0.5 s
    and falls further), and the error (1e-5 at 2.5 s) is far above the integration floor
    (~1e-10, reached after ~4 s). Measured fitted rates -5.988, -5.987, -5.988, -5.995 per
    block against -6; tolerance 2 % (the residual -12 mode biases the fit by < 0.5 %)."""
    r = simulate(sim2_true_model.replace(**{"observer.poles": [-6.0, -12.0]}))
    err, M = _observer_error(r)
    ev = np.linalg.eigvals(M)
    assert np.allclose(np.sort(ev.real), [-12] * 4 + [-6] * 4)
    rates = _block_rates(r, err, 0.5, 2.5)
    slowest = _block_slowest(M)
    np.testing.assert_allclose(rates, slowest, rtol=0.02)
    assert ev.real.max() == pytest.approx(-6.0)
    # and the error reaches the integration floor: eq. 49 holds to ~1e-10 (bound 1e-8)
    late = (r.t >= 4.0) & (r.t < 7.5)
    assert np.abs(err[late]).max() < 1e-8


def test_observer_paper_structure_large_gain_is_slower(sim2_true_model):
    """Paper structure zeta_i = [L_i v_i, 0]: s^2 + L s + w^2 per block (errata 8). L = 2w
    (4, 6, 4, 2) is a double pole at -w; envelope t e^{-wt}, fitted on 2..7.4 s at -1.69,
    -2.73, -1.69, -0.80 (w = 2, 3, 2, 1): within [-w, -0.75 w] (the t factor lowers the log
    slope by ~1/t). L = 10w: slow pole w^2/L-ish at -0.202, -0.303, -0.202, -0.101; fitted
    rates equal it to 1e-4 (tolerance 2 %), at most a quarter of the L = 2w rates
    (measured ratio ~0.12)."""
    w = np.array([2.0, 3.0, 2.0, 1.0])
    sc = sim2_true_model.replace(**{"observer.structure": "paper"})
    r_crit = simulate(sc.replace(**{"observer.gains": list(2 * w)}))
    r_big = simulate(sc.replace(**{"observer.gains": list(10 * w)}))
    e_crit, M_crit = _observer_error(r_crit)
    e_big, M_big = _observer_error(r_big)
    np.testing.assert_allclose(_block_slowest(M_crit), -w, rtol=1e-6)
    rate_crit = _block_rates(r_crit, e_crit, 2.0, 7.4)
    rate_big = _block_rates(r_big, e_big, 2.0, 7.4)
    assert np.all(rate_crit <= -0.75 * w) and np.all(rate_crit >= -w * 1.02)
    slow_big = _block_slowest(M_big)
    np.testing.assert_allclose(rate_big, slow_big, rtol=0.02)
    assert np.all(rate_big / rate_crit < 0.25)
    # at the end of the disturbance window the large-gain error is still large
    i = np.searchsorted(r_big.t, 7.4)
    assert np.linalg.norm(e_big[i]) > 100 * np.linalg.norm(e_crit[i])


# ------------------------------------------------------------------------------------------------
# (e) observer on/off
# ------------------------------------------------------------------------------------------------
def test_observer_reduces_attitude_error():
    """Sim 2, RMS error while the disturbance acts (0..7.5 s), observer on / off. Measured
    ratios: z 0.101, phi 0.027, theta 0.016, psi 0.005 (attitude norm 0.021). Bound 0.1 on
    each angle (4x the worst measured) and 0.3 on z (model error of the nominal observer)."""
    sc = load_scenario("sim2")
    on = simulate(sc.replace(**{"observer.enabled": True}))
    off = simulate(sc.replace(**{"observer.enabled": False}))
    ratio = _rms(on, 0.0, 7.5) / _rms(off, 0.0, 7.5)
    assert np.all(ratio[1:] < 0.1), ratio
    assert ratio[0] < 0.3, ratio


# ------------------------------------------------------------------------------------------------
# (f) anti-windup under rotor limits (errata 13)
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def aw_runs():
    sc = load_scenario("sim1")
    out = {"unlimited": simulate(sc)}
    for aw in ("none", "freeze", "projection", "both"):
        out[aw] = simulate(sc.replace(**{"rotors.limits": True, "adaptation.antiwindup": aw}))
    return out


def test_no_antiwindup_winds_up(aw_runs):
    """Sim 1 with 0..279 rad/s limits and the paper's law: the mass estimate winds up to
    meaningless values (measured: -32 kg at 5 s, +752 kg max, -3334 kg at 40 s; the flight
    does not trip the divergence limits, which are off by default) and z tracking is lost
    (RMS 21.6 m on 5..20 s against 0.034 m without limits)."""
    r = aw_runs["none"]
    m_hat = r.estimates[:, 0]
    assert m_hat.min() < 0.0 or r.status == "diverged"
    assert np.abs(m_hat).max() > 100 * r.true_params[:, 0].max()
    assert _rms(r, 5.0, 20.0)[0] > 1.0


@pytest.mark.parametrize("mode", ["both", "freeze"])
def test_antiwindup_keeps_tracking(aw_runs, mode):
    """With adaptation frozen while a rotor is saturated (alone or with projection) the
    estimates stay physical and tracking on 5..20 s matches the unlimited flight (measured
    RMS z 0.0057 (freeze) / 0.0057 (both) vs 0.0067 m on 10..20 s, angles 4e-4 rad in all;
    on 5..20 s z 0.0166 / 0.0164 vs 0.0340 m, angles 6.7-8.1e-4 vs 6.0-7.6e-4 rad; min m_hat
    0.17 / 0.26 kg). Bound: each output within 3x of the unlimited RMS + 1e-3. Not tested
    after 20 s: with the true mass at 1.2-1.3 x 0.65 kg, z_d_ddot = -2.5 m/s^2 at the bottom
    of the sine asks for m (g + 2.5) up to 10.4 N > 4 b w_max^2 = 9.75 N: no controller
    tracks there."""
    r = aw_runs[mode]
    ref = aw_runs["unlimited"]
    assert r.status == "ok"
    m_hat = r.estimates[:, 0]
    assert m_hat.min() > 0.1 and m_hat.max() < 2.0
    assert np.all(_rms(r, 5.0, 20.0) < 3.0 * _rms(ref, 5.0, 20.0) + 1e-3)


def test_projection_alone_bounds_but_rails(aw_runs):
    """Projection alone keeps a_hat inside [0.2, 5] x a_hat(0) (here [0.26, 6.5] kg) and tracks
    on 10..20 s (measured RMS z 0.0041 m), but the mass rails at the upper wall once the
    reference becomes infeasible (measured m_hat = 6.5 kg at 40 s)."""
    r = aw_runs["projection"]
    sc = r.scenario
    a0 = sc.initial_estimates
    lo = sc.adaptation.projection_lo * a0
    hi = sc.adaptation.projection_hi * a0
    assert np.all(r.estimates >= lo - 1e-12) and np.all(r.estimates <= hi + 1e-12)
    assert np.all(_rms(r, 10.0, 20.0) < 3.0 * _rms(aw_runs["unlimited"], 10.0, 20.0) + 1e-3)


# ------------------------------------------------------------------------------ attitude priority
def test_attitude_priority_keeps_torques():
    from adaptquad.kernels.plant import attitude_priority as _attitude_priority

    lo, hi = 0.0, 279.0**2
    # inside the limits: unchanged
    w = (5e4, 5.2e4, 4.9e4, 5.1e4)
    t = sum(w) / 4
    *out, need = _attitude_priority(*w, t, lo, hi)
    assert not need and np.allclose(out, w, rtol=0, atol=1e-9)
    # above the limit: the collective drops, the differences (torques) stay
    w = (7.9e4, 7.5e4, 7.0e4, 7.6e4)
    t = sum(w) / 4
    *out, need = _attitude_priority(*w, t, lo, hi)
    assert need and max(out) == pytest.approx(hi) and min(out) >= lo
    assert np.allclose(np.diff(out), np.diff(w), rtol=1e-12)
    # torque parts alone wider than the range: scaled to fit exactly
    w = (-6e4, 9e4, -6e4, 9e4)
    t = sum(w) / 4
    *out, need = _attitude_priority(*w, t, lo, hi)
    assert need and min(out) == pytest.approx(lo, abs=1e-6) and max(out) == pytest.approx(hi)
    d_in, d_out = np.diff(w), np.diff(out)
    assert np.allclose(d_out / d_in, d_out[0] / d_in[0])  # same direction, one scale


def test_attitude_priority_prevents_a_flip():
    """Held-out sample 15 (stream 2) of sim3-uncertain: m 1.28 x, b 0.93 x, roll 14 deg, the z
    disturbance 2.7 m/s^2 against 1.0 m/s^2 of thrust margin. With per-rotor clipping the vehicle
    flips at 2.7 s; with attitude priority it completes."""
    from adaptquad.kernels import kernel
    empty_outputs, fly_batch = kernel().empty_outputs, kernel().fly_batch
    from adaptquad.simulate import set_design
    from adaptquad.uncertainty import sample_rows

    sc = load_scenario("sim3-uncertain")
    names = ["lambda", "gamma1", "k_d", "observer.pole", "observer.model",
             "adaptation.antiwindup", "rotors.priority"]
    design = [2.539, 0.25, 4.74, 5.17, 0.819, 0.388]
    P, _ = sample_rows(sc, [15, 15], 0, 2)
    set_design(P, sc, names, [design + [0.0], design + [1.0]])
    S, R = empty_outputs(2, 0)
    fly_batch(P, 1e-3, 1, 15000, 1, S, R)
    assert S[0, K.S_STATUS] == K.ST_ATTITUDE
    assert S[1, K.S_STATUS] == K.ST_OK
