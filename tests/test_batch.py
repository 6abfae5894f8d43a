"""Batch runs equal single runs bit for bit; divergence is detected and reported, not raised."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from adaptquad.kernels import kernel
from adaptquad.kernels import names as K
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, set_gains, simulate, simulate_batch

empty_outputs, fly_batch = kernel().empty_outputs, kernel().fly_batch

DT = 1e-3
N_STEPS = 2000
REC_EVERY = 10
N_REC = N_STEPS // REC_EVERY


def _batch_rows():
    """Six different flights of sim3 (limits, disturbance, observer): gains, true parameters,
    initial state; the last one diverges (K_D = 1e4, limits off): a diverged row in the batch."""
    sc = load_scenario("sim3")
    base = build_params(sc)
    P = np.tile(base, (6, 1))
    set_gains(P, ["lambda", "gamma1", "k_d"],
              [[0.8193, 0.3193, 0.5686], [2.0, 0.3, 1.0], [1.5, 0.1, 2.0],
               [0.8193, 0.3193, 0.5686], [3.0, 1.0, 0.8], [1.0, 0.3, 1e4]])
    P[3, K.P_M] *= 1.2
    P[3, K.P_IXX] *= 0.9
    P[4, K.P_X0 + 3] = math.radians(-15.0)
    P[4, K.P_X0 + 2] = 0.5
    P[2, K.P_X0 + 9] = 0.3
    P[5, K.P_LIMITS_ON] = 0.0  # rotor limits would bound the torques and prevent the blow-up
    return P


def _run(P):
    P = np.ascontiguousarray(np.atleast_2d(P))
    S, R = empty_outputs(P.shape[0], N_REC)
    fly_batch(P, DT, 1, N_STEPS, REC_EVERY, S, R)
    return S, R


@pytest.fixture(scope="module")
def batch():
    P = _batch_rows()
    return P, _run(P)


def test_rows_differ_and_last_diverges(batch):
    P, (S, R) = batch
    assert list(S[:5, K.S_STATUS]) == [K.ST_OK] * 5
    assert K.STATUS_NAMES[int(S[5, K.S_STATUS])] == "diverged"
    finals = S[:5, K.S_Y:K.S_Y + 12]
    assert len({tuple(f) for f in finals}) == 5  # five genuinely different flights


def test_batch_equals_single_flights(batch):
    P, (S, R) = batch
    for i in range(P.shape[0]):
        Si, Ri = _run(P[i:i + 1])
        assert np.array_equal(Si[0], S[i]), i
        assert np.array_equal(Ri[0], R[i], equal_nan=True), i  # NaN: rows after a divergence


def _run_on_threads(P):
    """{n: _run(P) on n numba threads} for 1 and 2 threads."""
    old = numba.get_num_threads()
    try:
        out = {}
        for n in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(n)
            out[n] = _run(P)
    finally:
        numba.set_num_threads(old)
    return out


def test_thread_count_does_not_change_results(batch):
    P, (S, R) = batch
    for S_n, R_n in _run_on_threads(P).values():
        assert np.array_equal(S_n, S)
        assert np.array_equal(R_n, R, equal_nan=True)


def test_simulate_batch_equals_simulate():
    sc = load_scenario("hover").replace(**{"simulation.duration_s": 1.0})
    P = np.tile(build_params(sc), (3, 1))
    set_gains(P, ["k_d"], [[1.0], [2.0], [0.5]])
    summ = simulate_batch(P, sc)
    for i, kd in enumerate((1.0, 2.0, 0.5)):
        r = simulate(sc.replace(**{"gains.k_d": kd}))
        assert np.array_equal(r.summary.raw[0], summ.raw[i])


def test_huge_kd_diverges_with_status():
    # K_D = 1e4 with a 1 ms hold: the sampled roll loop multiplies s by about 1 - K_D Tc / Ixx
    # = -1.3e3 per sample, so the rates explode within a few samples. Rotor limits off (they
    # would bound the torques).
    sc = load_scenario("hover").replace(**{"gains.k_d": 1e4, "rotors.limits": False,
                                           "simulation.duration_s": 2.0})
    r = simulate(sc)  # returned, not raised
    assert r.status == "diverged"
    assert r.status_code in (K.ST_NONFINITE, K.ST_RATE)
    t_end = float(r.summary.t_end[0])
    assert 0.0 < t_end < 0.05
    reason = K.STATUS_REASONS[r.status_code]
    assert r.status_message == f"{reason} at t = {t_end:.3f} s"
    # the records stop at the last control sample before the divergence
    assert r.t[-1] == pytest.approx(t_end - 1e-3, abs=1e-12)
    assert np.all(np.abs(r.states[:, 9:12]) <= sc.limits.max_rate_rad_s)
    final = r.summary.final_state[0]
    if r.status_code == K.ST_RATE:
        assert np.max(np.abs(final[9:12])) > sc.limits.max_rate_rad_s
    assert np.isfinite(r.cost) and r.cost > sc.cost.paper_penalty


def test_roll_beyond_limit_gives_attitude_status():
    # 85 deg roll rolling on at 200 deg/s, a controller far too weak to stop it: roll passes
    # 90 deg after about 25 ms
    sc = load_scenario("hover").replace(**{
        "initial.attitude_deg": [85.0, 0.0, 0.0], "initial.rates_deg_s": [200.0, 0.0, 0.0],
        "gains.k_d": 1e-4, "gains.lambda": 1e-3, "rotors.limits": False,
        "simulation.duration_s": 1.0})
    r = simulate(sc)
    assert r.status == "diverged"
    assert r.status_code == K.ST_ATTITUDE
    t_end = float(r.summary.t_end[0])
    assert 0.02 < t_end < 0.03
    assert "roll or pitch beyond the limit" in r.status_message
    assert f"t = {t_end:.3f} s" in r.status_message
    # crossing between the last record and the final state
    assert np.all(np.abs(r.states[:, 3]) < math.pi / 2)
    assert abs(r.summary.final_state[0][3]) >= math.pi / 2
    assert r.t[-1] == pytest.approx(t_end - 1e-3, abs=1e-12)


def test_nonfinite_observer_state_is_detected():
    """A NaN in the observer state alone (no feedback into the plant) is a divergence."""
    sc = load_scenario("sim2")
    A = np.asarray(sc.disturbance.A)
    C = np.asarray(sc.disturbance.C)
    L = sc.observer.gain_matrix(A, C)
    L[0, 0] = -200.0  # unstable observer error dynamics
    sc = sc.replace(**{"observer.structure": "matrix", "observer.L": L.tolist(),
                       "observer.compensate": False, "simulation.duration_s": 10.0})
    r = simulate(sc)
    assert r.status == "diverged"
    assert r.status_message.startswith("non-finite state at t = ")


def test_adaptation_disabled_is_pd_with_gravity_compensation():
    """adaptation.enabled = false: estimates stay at their initial values; with exact ones the
    vehicle still settles (PD on s plus gravity compensation through the allocation inverse)."""
    sc = load_scenario("hover").replace(**{"adaptation.enabled": False,
                                          "estimates.factor": [1.2, 1.0, 1.0, 1.0]})
    r = simulate(sc)
    assert r.status == "ok"
    assert np.all(r.estimates == r.estimates[0])
    assert r.estimates[0, 0] == pytest.approx(1.2 * sc.vehicle.m)
    # with the mass over-estimated by 20 %, a PD without integral action keeps an offset
    e = r.errors[-1]
    assert abs(e[1]) < 1e-6  # roll settles
    # altitude offset of a PD without integral action: 0.2 m g / (K_D Lambda) = 0.637 m
    # (10 s is ~20 time constants of the altitude loop: measured within 4e-5 relative)
    kd, lam = sc.gains.k_d[0], sc.gains.lambda_[0]
    assert e[0] == pytest.approx(0.2 * sc.vehicle.m * sc.vehicle.g / (kd * lam), rel=1e-3)


def _mixed_rows():
    """41 flights, more than a block: the six above with other gains, a third with x and y off,
    and early-stop thresholds that stop a third of them at different times."""
    base = _batch_rows()
    rng = np.random.default_rng(3)
    P = base[rng.integers(0, 6, 41)]
    set_gains(P, ["lambda", "k_d"], rng.uniform(0.3, 3.0, (41, 2)))
    tail = P[-3:]  # (a view) as row 5: K_D = 1e4, the limits off, diverges
    set_gains(tail, ["k_d"], [[1e4]] * 3)
    tail[:, K.P_LIMITS_ON] = 0.0
    P[::3, K.P_XY_ON] = 0.0
    P[1::3, K.P_STOP_AT] = rng.uniform(1e3, 4e5, P[1::3].shape[0])  # (J over 2 s: ~4e5)
    return P


@pytest.mark.parametrize("trig", ["libm", "angle-sum"])
def test_flights_that_end_early_fly_as_single_flights(trig):
    P = _mixed_rows()
    P[:, K.P_TRIG_SUM] = float(trig == "angle-sum")
    out = _run_on_threads(P)
    S, R = out[1]
    status = S[:, K.S_STATUS].astype(int)
    # flights end early and at different steps (finished lanes beside flying ones)
    assert {K.ST_OK, K.ST_STOPPED} <= set(status) and (status != K.ST_OK).sum() >= 10
    assert len(set(S[status != K.ST_OK, K.S_T_END])) >= 5
    for S_n, R_n in out.values():
        assert np.array_equal(S_n, S)
        assert np.array_equal(R_n, R, equal_nan=True)
    for i in range(P.shape[0]):
        Si, Ri = _run(P[i:i + 1])
        assert np.array_equal(Si[0], S[i]), i
        assert np.array_equal(Ri[0], R[i], equal_nan=True), i


def test_an_angle_sum_flight_with_x_y_off_is_the_same_beside_one_with_them_on():
    """A block with x/y on checks psi's distance from its base in every lane; an x/y-off lane
    spinning in yaw (70 rad/s at first: more than the 1/16 rad per 1 ms step the angle sum
    takes) was sent to libm by it (phi's and theta's trig too), so it differed from itself
    flown alone (by 2.6e-13 in a record). Such flights now fly in blocks of their own kind."""
    P = _batch_rows()[[0, 1, 2]]
    P[:, K.P_TRIG_SUM] = 1.0
    P[0, K.P_XY_ON] = 0.0
    P[0, K.P_X0 + 11] = 70.0  # yaw rate r at t = 0 (limits.max_rate_rad_s = 100)
    S, R = _run(P)
    assert S[0, K.S_STATUS] == K.ST_OK
    alone = _run(P[:1])
    assert np.array_equal(alone[0][0], S[0]) and np.array_equal(alone[1][0], R[0], equal_nan=True)


def test_flights_of_no_steps_are_summarised():
    P = _mixed_rows()[:11]
    S, R = empty_outputs(P.shape[0], 2)
    fly_batch(P, DT, 1, 0, 1, S, R)
    assert np.all(S[:, K.S_STATUS] == K.ST_OK) and np.all(S[:, K.S_T_END] == 0.0)
    assert np.all(S[:, K.S_N_SAMPLES] == 0) and np.all(np.isnan(R))
