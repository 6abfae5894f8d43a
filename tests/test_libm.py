"""The same seed gives the same bits on any CPU: parameter construction and scoring use the C
library's exp, log, sin, cos, tanh and pow (adaptquad.libm), not NumPy's CPU-dispatched SIMD
ufuncs (np.tanh differs from the C library in 27 % of arguments on an AVX2 machine, np.exp in
4.6 % on an AVX-512 one). Each test recomputes a result with Python's math module, so it fails
on a machine where the code goes back to NumPy's vector implementations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptquad import libm
from adaptquad.objective import ScenarioObjective
from adaptquad.performance import tracking_index
from adaptquad.scenario import load_scenario
from adaptquad.simulate import dryden_sines
from adaptquad.space import SearchSpace
from adaptquad.uncertainty import parse_dist


@pytest.mark.parametrize("name", ["exp", "log", "sin", "cos", "tanh"])
def test_functions_are_the_c_librarys(name):
    rng = np.random.default_rng(7)
    x = rng.uniform(1e-3, 20.0, (50, 40)) * (1 if name == "log" else rng.choice([-1, 1],
                                                                               (50, 40)))
    got = getattr(libm, name)(x)
    want = np.array([getattr(math, name)(v) for v in x.ravel()]).reshape(x.shape)
    assert got.shape == x.shape and got.dtype == float
    assert np.array_equal(got, want)
    assert isinstance(getattr(libm, name)(0.5), float)


def test_numpy_conventions_where_math_raises():
    with np.errstate(all="raise"):  # no floating-point warning escapes either
        assert np.array_equal(libm.exp([1000.0, -1000.0]), [math.inf, 0.0])
        assert libm.log(0.0) == -math.inf and math.isnan(libm.log(-1.0))
        assert math.isnan(libm.sin(math.inf)) and math.isnan(libm.cos(-math.inf))
        assert math.isnan(libm.exp(math.nan)) and libm.tanh(math.inf) == 1.0
        assert np.array_equal(libm.power(10.0, [2.0, 400.0]), [100.0, math.inf])
        assert math.isnan(libm.power(-2.0, 0.5))


def test_log_scaled_space_maps_with_the_c_librarys_exp():
    sp = SearchSpace(["lambda", "gamma1", "k_d"], [0.01, 0.01, 0.01], [500.0, 500.0, 500.0],
                     "log")
    U = np.random.default_rng(3).random((400, 3))
    lo, ratio = math.log(0.01), math.log(500.0 / 0.01)
    want = np.array([[math.exp(lo + u * ratio) for u in row] for row in U])
    assert np.array_equal(sp.to_gains(U), want)
    back = np.array([[math.log(x / 0.01) / ratio for x in row] for row in want])
    assert np.array_equal(sp.to_unit(want), back)


def test_loguniform_draws_with_the_c_librarys_exp():
    d = parse_dist("m", "loguniform(0.5, 2.0)")
    u = np.random.default_rng(5).random(1000)
    a, b = math.log(0.5), math.log(2.0)
    assert np.array_equal(d.ppf(u), np.clip([math.exp(a + (b - a) * v) for v in u], 0.5, 2.0))


def test_turbulence_frequencies_with_the_c_librarys_pow():
    amp, om, _ = dryden_sines((1.0, 1.0, 0.5), (200.0, 200.0, 50.0), 5.0, seed=0, n=8)
    wb = 5.0 / 200.0
    edges = [wb * math.pow(10.0, e) for e in np.linspace(-1.5, 1.5, 9)]
    assert np.array_equal(om[0], np.sqrt(np.multiply(edges[:-1], edges[1:])))


def test_tracking_index_saturates_with_the_c_librarys_tanh():
    sc = load_scenario("sim3").replace(**{"cost.form": "tracking",
                                          "simulation.duration_s": 1.0})
    # 64 log-uniform gains: raw / penalty from 0.1 to 20, where np.tanh (AVX2) differed from
    # the C library's in 26 of the 64 flights
    gains = libm.exp(np.random.default_rng(0).uniform(math.log(0.01), math.log(50.0), (64, 3)))
    t = tracking_index(ScenarioObjective(sc, ["lambda", "gamma1", "k_d"]).evaluate(gains).raw, sc)
    p = sc.cost.penalty
    want = np.array([p * math.tanh(r / p) for r in t["raw"]]) + t["penalty"]
    assert np.array_equal(t["j"], want)
