"""Convergence order of the kernel's fixed-step RK4 loop.

The same sampled-data closed loop (control period Tc = 20 ms held fixed) is flown by the kernel
with dt = Tc, Tc/2, Tc/4, Tc/8 and compared with a DOP853 (rtol 1e-12) integration of that loop
by the independent reference model. Because the control samples stay at the same instants, the
exact solution does not depend on dt, and the kernel's error is the RK4 global error O(dt^4):
halving dt must divide it by ~2^4 = 16. The scenario exercises every continuous state: tracking
of a sinusoid in all four outputs (time-dependent reference in the adaptive law), adaptation from
100 % wrong estimates, the exosystem disturbance (continuous in t inside each step) and the
observer. No parameter schedule and the disturbance window open for the whole flight, so nothing
is sampled at the integration steps (the reference can use the control period as its step).
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptquad.reference_model import simulate_reference
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate

TC = 0.02


@pytest.fixture(scope="module")
def case():
    sc = load_scenario("sim2").replace(**{
        "simulation.duration_s": 2.0, "simulation.control_period_s": TC, "simulation.dt_s": TC,
        "disturbance.t_off_s": 100.0, "reference.offset": [1.0, 0.0, 0.0, 0.0],
        "reference.amplitude": [1.0, 10.0, 10.0, 10.0], "reference.omega_rad_s": [0.5] * 4,
        "estimates.factor": 2.0, "initial.attitude_deg": [10.0, 10.0, 10.0],
        "observer.model": "nominal", "observer.gamma_model": "estimate"})
    ref = simulate_reference(sc, step=TC, rtol=1e-12, atol=1e-14)
    ref_loose = simulate_reference(sc, step=TC, rtol=1e-10, atol=1e-12)
    return sc, ref, ref_loose


def _all(r):
    return np.hstack([r.states, r.estimates, r.kappa])


def test_rk4_fourth_order(case):
    sc, ref, ref_loose = case
    # the reference is converged far below the smallest kernel error used (~7e-7)
    ref_err = np.max(np.abs(_all(ref) - _all(ref_loose)))
    assert ref_err < 1e-9
    errs = []
    for n in (1, 2, 4, 8):
        r = simulate(sc.replace(**{"simulation.dt_s": TC / n}))
        assert r.status == "ok"
        assert np.array_equal(r.t, ref.t) or np.max(np.abs(r.t - ref.t)) < 1e-12
        errs.append(np.max(np.abs(_all(r) - _all(ref))))
    ratios = [errs[i] / errs[i + 1] for i in range(len(errs) - 1)]
    print("RK4 errors", errs, "ratios", ratios)
    # Measured: errors 3.4e-3, 1.9e-4, 1.1e-5, 6.9e-7; ratios 17.7, 16.8, 16.4 (-> 16 as dt -> 0).
    # The asymptotic ratio is 2^4 = 16; at the coarse end the O(dt^5) terms still contribute, so
    # accept 12..20 (a 3rd-order method would give ~8, a 5th-order one ~32).
    for q in ratios:
        assert 12.0 < q < 20.0, (errs, ratios)
    # and the finest step is accurate in absolute terms
    assert errs[-1] < 2e-6
    assert errs[-1] > 1e3 * ref_err  # the measured error is the kernel's, not the reference's
