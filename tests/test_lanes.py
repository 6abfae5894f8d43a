"""The lane (SoA) kernel ``kernels/lanes.py`` is a bit-identical drop-in for ``kernels/flight.py``.

Every configuration the scalar kernel supports is flown through both kernels and the summaries S
and the records R compared with ``np.array_equal`` (NaN-aware: unrecorded rows stay NaN, diverged
flights may end in NaN) and bit for bit.
Durations are short (1-2 s) so that the whole file stays well under a minute with warm caches.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptquad.kernels import flight, lanes
from adaptquad.kernels import layout as K
from adaptquad.scenario import apply_overrides, load_scenario
from adaptquad.simulate import build_params, set_gains

DUR = 2.0


def _fly(mod, P, dt, ratio, n_steps, record_every, n_rec):
    S, R = mod.empty_outputs(P.shape[0], n_rec)
    mod.fly_batch(P, float(dt), int(ratio), int(n_steps), int(record_every), S, R)
    return S, R


def _check(P, dt, ratio, n_steps, record_every=1, n_rec=0):
    P = np.ascontiguousarray(np.atleast_2d(P), dtype=np.float64)
    Sa, Ra = _fly(flight, P, dt, ratio, n_steps, record_every, n_rec)
    Sb, Rb = _fly(lanes, P, dt, ratio, n_steps, record_every, n_rec)
    bad = ~((Sa == Sb) | (np.isnan(Sa) & np.isnan(Sb)))
    # NaN-aware (a flight that diverged to NaN has NaN in its final state) ...
    assert np.array_equal(Sa, Sb, equal_nan=True), f"S differs at {np.argwhere(bad)[:10]}"
    assert np.array_equal(Ra, Rb, equal_nan=True)
    # ... and bit for bit (signed zeros, NaN payloads)
    assert np.array_equal(Sa.view(np.uint64), Sb.view(np.uint64))
    assert np.array_equal(Ra.view(np.uint64), Rb.view(np.uint64))
    return Sa, Ra


def _scenario(name, over=None):
    sc = load_scenario(name)
    return apply_overrides(sc, over or {})


def _check_scenario(sc, record, dur=DUR, xy=None):
    P = build_params(sc)[None, :].copy()
    if xy is not None:
        P[:, K.P_XY_ON] = xy
    sim = sc.simulation
    n_steps = int(round(dur / sim.dt_s))
    n_rec = 0
    if record:
        n_ctrl = -(-n_steps // sim.ratio)
        n_rec = -(-n_ctrl // 3)
    return _check(P, sim.dt_s, sim.ratio, n_steps, 3, n_rec)


@pytest.mark.parametrize("record", [False, True])
@pytest.mark.parametrize("name", ["sim1", "sim2", "sim3", "hover"])
def test_builtin_scenarios(name, record):
    _check_scenario(_scenario(name), record)


_DENSE_L = (np.arange(32).reshape(8, 4) % 5 * 0.7 + 0.3).round(2).tolist()
_VARIANTS = [
    ("sim2", {"observer.structure": "paper"}),
    ("sim2", {"observer.structure": "matrix", "observer.L": _DENSE_L}),
    ("sim2", {"observer.model": "nominal"}),
    ("sim2", {"observer.model": "estimate"}),
    ("sim2", {"observer.model": "true", "observer.gamma_model": "true"}),
    ("sim2", {"observer.gamma_model": "nominal"}),
    ("sim2", {"observer.compensate": False}),
    ("sim2", {"observer.enabled": False}),
    ("sim2", {"disturbance.t_on_s": 0.4, "disturbance.t_off_s": 1.3}),
    ("sim3", {"adaptation.antiwindup": "none"}),
    ("sim3", {"adaptation.antiwindup": "freeze"}),
    ("sim3", {"adaptation.antiwindup": "projection", "adaptation.projection_lo": 0.9,
              "adaptation.projection_hi": 1.1}),
    ("sim3", {"adaptation.antiwindup": "both", "adaptation.projection_lo": 0.9,
              "adaptation.projection_hi": 1.1}),
    ("sim3", {"adaptation.enabled": False}),
    ("sim3", {"simulation.control_period_s": 0.005}),
    ("sim3", {"observer.structure": "matrix", "observer.L": _DENSE_L,
              "observer.model": "estimate"}),
    ("sim1", {"plant.schedule_times_s": [0.3, 0.9, 1.4],
              "plant.schedule_factors": [1.1, 1.2, 1.3]}),
    ("sim1", {"reference.amplitude": [0.5, 0.0, 0.2, 0.0],
              "reference.phase_rad": [0.1, 0.0, 0.3, 0.0]}),
    ("hover", {"reference.amplitude": [0.2, 0.1, 0.1, 0.1],
               "reference.omega_rad_s": [1.0, 2.0, 3.0, 4.0]}),
]


@pytest.mark.parametrize("xy", [0.0, 1.0])
@pytest.mark.parametrize("base,over", _VARIANTS)
def test_variants(base, over, xy):
    _check_scenario(_scenario(base, over), record=True, xy=xy)


def test_observer_models_all_combinations():
    rows = []
    for m in ("nominal", "estimate", "true"):
        for g in ("nominal", "estimate", "true"):
            for structure in ("two-gain", "matrix"):
                over = {"observer.model": m, "observer.gamma_model": g}
                if structure == "matrix":
                    over.update({"observer.structure": "matrix", "observer.L": _DENSE_L})
                rows.append(build_params(_scenario("sim3", over)))
    P = np.array(rows)
    _check(P, 1e-3, 1, 1500, 7, 1500 // 7 + 1)


def test_mixed_gain_batch_with_divergence_and_early_stop():
    sc = _scenario("sim3")
    n = 21
    P = np.repeat(build_params(sc)[None, :], n, axis=0)
    X = np.random.default_rng(3).uniform(0.0, 500.0, size=(n, 3))
    X[0] = [0.8193, 0.3193, 0.5686]
    X[1] = [500.0, 500.0, 0.0]  # diverges (attitude)
    X[2] = [0.0, 500.0, 500.0]
    X[3] = [500.0, 0.0, 500.0]
    set_gains(P, ["lambda", "gamma1", "k_d"], X)
    P[:, K.P_XY_ON] = 0.0
    # tighter limits on some flights, so that every divergence check fires somewhere
    P[4::5, K.P_MAX_RATE] = 3.0
    P[5::5, K.P_MAX_ANGLE] = 0.1
    P[6::5, K.P_MAX_SPEED] = 0.5
    P[7::5, K.P_MAX_EST] = 1.05
    S, _ = _check(P, 1e-3, 1, 2000, 1, 0)
    st = set(S[:, K.S_STATUS].astype(int))
    assert {K.ST_OK, K.ST_ATTITUDE, K.ST_SPEED, K.ST_RATE, K.ST_ESTIMATE} <= st
    # absurd gains: non-finite states and the finite-cost rule
    Q = P[:4].copy()
    set_gains(Q, ["lambda", "gamma1", "k_d"], np.array([[1e200, 1e200, 1e200]] * 4))
    Q[:, K.P_MAX_ANGLE] = np.inf
    Q[:, K.P_MAX_RATE] = np.inf
    Q[:, K.P_MAX_SPEED] = np.inf
    S, _ = _check(np.vstack([P, Q]), 1e-3, 1, 500, 1, 0)
    assert np.all(np.isfinite(S[:, K.S_J]))
    # early stop at various thresholds (inf: never), with records
    stop = np.array([math.inf, 1e5, 1e8, 1e11, 1e13, 1e14, 1e15] * 3)
    P[:, K.P_STOP_AT] = stop
    S, _ = _check(P, 1e-3, 1, 2000, 5, 400)
    assert np.any(S[:, K.S_STATUS] == K.ST_STOPPED)


def test_heterogeneous_batch():
    """Flights with different flags in one batch (lanes of a block differ in every flag)."""
    rows = []
    for base, over in _VARIANTS:
        sc = _scenario(base, over)
        if sc.simulation.ratio != 1:
            continue
        r = build_params(sc)
        rows.append(r)
        r2 = r.copy()
        r2[K.P_XY_ON] = 0.0
        rows.append(r2)
    for name in ("sim1", "sim2", "sim3", "hover"):
        rows.append(build_params(_scenario(name)))
    P = np.array(rows)
    P[::3, K.P_STOP_AT] = 1.0
    P[1::4, K.P_LIMITS_ON] = 1.0 - P[1::4, K.P_LIMITS_ON]
    _check(P, 1e-3, 1, 1500, 4, 1500 // 4 + 1)


def test_ratio_and_record_every():
    sc = _scenario("sim3")
    P = np.repeat(build_params(sc)[None, :], 3, axis=0)
    P[1, K.P_XY_ON] = 0.0
    set_gains(P[2:], ["lambda", "gamma1", "k_d"], np.array([[40.0, 300.0, 2.0]]))
    for ratio in (1, 3, 5):
        for rec in (1, 2, 7):
            n_ctrl = -(-1000 // ratio)
            _check(P, 1e-3, ratio, 1000, rec, -(-n_ctrl // rec))
            _check(P, 1e-3, ratio, 1000, rec, 5)  # record capacity smaller than the flight


def test_derivative_and_allocation_match():
    rng = np.random.default_rng(0)
    for name, over in [("sim1", {}), ("sim2", {}), ("sim3", {}),
                       ("sim2", {"observer.structure": "matrix", "observer.L": _DENSE_L}),
                       ("sim3", {"adaptation.antiwindup": "both"}),
                       ("sim1", {"reference.amplitude": [0.5, 0.0, 0.2, 0.0]})]:
        P = build_params(_scenario(name, over))
        for xy in (0.0, 1.0):
            P[K.P_XY_ON] = xy
            for frozen in (False, True):
                for _ in range(5):
                    y = rng.normal(size=K.N_Y)
                    y[K.Y_AHAT:K.Y_AHAT + 4] = np.abs(y[K.Y_AHAT:K.Y_AHAT + 4]) + 0.1
                    a = np.abs(rng.normal(size=4)) + 0.1
                    u = rng.normal(size=4)
                    d = rng.normal(size=4)
                    t = float(rng.uniform(0, 10))
                    dya = np.zeros(K.N_Y)
                    dyb = np.zeros(K.N_Y)
                    flight.derivative(P, t, y, dya, a, u, 0.3, d, frozen, np.zeros(48))
                    lanes.derivative(P, t, y, dyb, a, u, 0.3, d, frozen, np.zeros(48))
                    assert np.array_equal(dya, dyb)
    for _ in range(20):
        u = rng.normal(size=4)
        wa = np.zeros(4)
        wb = np.zeros(4)
        flight.allocation_inverse(u[0], u[1], u[2], u[3], 3.13e-5, 7.5e-7, 0.23, wa)
        lanes.allocation_inverse(u[0], u[1], u[2], u[3], 3.13e-5, 7.5e-7, 0.23, wb)
        assert np.array_equal(wa, wb)
        ua = np.zeros(4)
        ub = np.zeros(4)
        flight.allocation(wa, 3.13e-5, 7.5e-7, 0.23, ua)
        lanes.allocation(wa, 3.13e-5, 7.5e-7, 0.23, ub)
        assert np.array_equal(ua, ub)
    Sa, Ra = flight.empty_outputs(3, 4)
    Sb, Rb = lanes.empty_outputs(3, 4)
    assert np.array_equal(Sa, Sb) and np.array_equal(Ra, Rb, equal_nan=True)


def test_single_flight_fly():
    sc = _scenario("sim3")
    P = build_params(sc)
    Sa, Ra = flight.empty_outputs(1, 50)
    flight.fly(P, 1e-3, 1, 1000, 20, Sa[0], Ra[0])
    Sb, Rb = lanes.empty_outputs(1, 50)
    lanes.fly(P, 1e-3, 1, 1000, 20, Sb[0], Rb[0])
    assert np.array_equal(Sa, Sb) and np.array_equal(Ra, Rb, equal_nan=True)
