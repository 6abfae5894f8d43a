"""simulation.trig = "angle-sum": the plant's sin / cos at the RK4 stages by the angle sum from
a libm base (kernels/plant.py, ``angle_sum``), libm at every RESYNC-th step and for a lane whose
angles moved too far. Its accuracy against libm, the lane loop's fallback, the flights against
libm's and the block grouping; the reference model's agreement is in test_reference.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from adaptquad.errors import ConfigError
from adaptquad.kernels import kernel, plant
from adaptquad.kernels import names as K
from adaptquad.kernels.layout import YT, W
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, driver_of, simulate

U1 = 2.0**-52  # one ulp of 1


@njit
def _sums(a, a0):
    s, c = np.empty(a.size), np.empty(a.size)
    for i in range(a.size):
        s[i], c[i] = plant.angle_sum(a[i], a0[i], math.sin(a0[i]), math.cos(a0[i]))
    return s, c


@njit
def _chain(a):
    """sin, cos of a[-1] by the angle sum from a[0] through every a[i] (each a base)."""
    s, c = math.sin(a[0]), math.cos(a[0])
    for i in range(1, a.size):
        s, c = plant.angle_sum(a[i], a[i - 1], s, c)
    return s, c


@njit
def _libm(a):
    s, c = np.empty(a.size), np.empty(a.size)
    for i in range(a.size):
        s[i], c[i] = math.sin(a[i]), math.cos(a[i])
    return s, c


def _increments(rng, n):
    # |d| from 1e-8 to the largest the kernel takes (INC_MAX), log-uniform: a stage's change of
    # an angle at 1 ms is ~1e-4..1e-2 rad
    return rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-8, math.log10(plant.INC_MAX), n)


@pytest.mark.parametrize("span", [1.6, 50.0])  # roll / pitch range; psi far from 0
def test_angle_sum_is_within_an_ulp_of_one_of_libm(span):
    # measured on 2e6 arguments: max absolute difference 0.500 ulp of 1 (2^-53) for sin and cos,
    # 75 % equal to libm's; in relative terms up to ~9 ulp of the value where |value| > 0.01
    # (the base's rounding, ulp(sin a0), carried to a smaller value). Asserted at 1 ulp of 1.
    rng = np.random.default_rng(7)
    n = 400_000
    a0 = rng.uniform(-span, span, n)
    a = a0 + _increments(rng, n)
    s, c = _sums(a, a0)
    S, C = _libm(a)
    for got, want in ((s, S), (c, C)):
        err = np.abs(got - want)
        assert err.max() <= U1, err.max() / U1
        assert np.mean(err == 0.0) > 0.6
        big = np.abs(want) > 0.01
        assert np.max(err[big] / np.spacing(np.abs(want[big]))) <= 16.0


def test_a_chain_of_bases_stays_within_resync_ulps():
    # a step's first stage re-bases on the previous step's (chained up to RESYNC - 1 times before
    # libm again): the rounding adds up at most linearly, RESYNC ulp of 1
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(2000):
        a = np.cumsum(np.r_[rng.uniform(-1.6, 1.6), rng.uniform(-0.02, 0.02, plant.RESYNC - 1)])
        s, c = _chain(a)
        worst = max(worst, abs(s - math.sin(a[-1])), abs(c - math.cos(a[-1])))
    assert 0.0 < worst <= plant.RESYNC * U1, worst / U1


@njit
def _lane_trig(B, xy):
    far = 0
    for ln in range(W):
        far += plant.trig_sum(B, ln, xy)
    for ln in range(W):
        plant.trig_fix(B, ln, xy)
    return far


def test_far_lanes_take_libm_exactly():
    mod = kernel("adaptive")
    B = np.zeros(mod.N_ROWS * W)
    base = np.linspace(-1.0, 1.0, W)
    # lanes 0-2 near their base; 3: phi 0.1 away; 4: theta NaN; 5: psi 0.0626 away; 6, 7 near
    step = np.full((W, 3), 1e-3)
    step[3, 0], step[4, 1], step[5, 2] = 0.1, np.nan, plant.INC_MAX + 1e-4
    for ln in range(W):
        for i in range(3):
            a0 = base[ln] + 0.1 * i
            B[(plant._ANG0 + i) * W + ln] = a0
            B[(YT + 3 + i) * W + ln] = a0 + step[ln, i]
        trig0 = [math.cos(base[ln]), math.cos(base[ln] + 0.1), math.sin(base[ln]),
                 math.sin(base[ln] + 0.1), math.cos(base[ln] + 0.2), math.sin(base[ln] + 0.2)]
        for i, v in enumerate(trig0):
            B[(plant._TRIG0 + i) * W + ln] = v
    assert _lane_trig(B, True) == 3
    rows = [plant._CPHI, plant._CTH, plant._SPHI, plant._STH, plant._CPSI, plant._SPSI]
    assert rows == list(range(plant._CPHI, plant._CPHI + 6))
    for ln in range(W):
        y3, y4, y5 = (B[(YT + 3 + i) * W + ln] for i in range(3))
        libm = [math.cos(y3), math.cos(y4), math.sin(y3), math.sin(y4), math.cos(y5),
                math.sin(y5)]
        got = [B[r * W + ln] for r in rows]
        if ln in (3, 4, 5):  # libm, bit for bit (NaN for lane 4's theta)
            np.testing.assert_array_equal(got, libm)
        else:
            assert np.max(np.abs(np.subtract(got, libm))) <= U1


def _sim3(**over):
    return load_scenario("sim3").replace(**over)


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_flights_agree_with_libm(dt):
    # sim3, 15 s, the paper's gains: the two trigs' states within 1e-12 of each other (measured
    # 1.1e-14 at 1 ms and 1.8e-14 at 10 ms, where an angle moves up to 1.4e-3 rad per step, still
    # far below INC_MAX: only a diverging flight's lane takes the fallback, tested above), far
    # below RK4's own error against the reference (test_reference.py: 1e-7 on sim3)
    over = {"simulation.dt_s": dt, "simulation.control_period_s": dt}
    a = simulate(_sim3(**over, **{"simulation.trig": "libm"}))
    b = simulate(_sim3(**over))  # the default (auto): the angle sum on eq. 6
    assert a.status == b.status == "ok"
    diff = np.max(np.abs(a.states - b.states))
    assert 0.0 < diff < 1e-12, diff
    assert b.summary.cost == pytest.approx(a.summary.cost, rel=1e-12)


def test_xy_off_rows_agree_with_libm():
    # the tuning's rows (x, y off: psi's trig unused) take the other lane loop
    P = np.tile(build_params(_sim3()), (3, 1))
    P[:, K.P_XY_ON] = 0.0
    assert np.all(P[:, K.P_TRIG_SUM] == 1.0)  # the default
    P[0, K.P_TRIG_SUM] = 0.0
    mod = kernel(driver_of(_sim3()))
    S, R = mod.empty_outputs(3, 0)
    mod.fly_batch(P, 1e-3, 1, 5000, 1, S, R)
    j = S[:, K.S_J]
    assert j[1] == j[2]  # the same flight in one block
    assert j[1] == pytest.approx(j[0], rel=1e-9) and j[1] != j[0]


def test_a_flight_does_not_depend_on_the_others_trig():
    # blocks hold one trig each (driver.plan): a flight's result is its own whatever the batch
    sc = _sim3()
    P1 = build_params(sc.replace(**{"simulation.trig": "libm"}))
    P2 = build_params(sc)
    assert P1[K.P_TRIG_SUM] == 0.0 and P2[K.P_TRIG_SUM] == 1.0
    mod = kernel("adaptive")
    mixed = np.array([P1, P2, P1, P2, P2, P1] * 3)
    S, R = mod.empty_outputs(len(mixed), 0)
    mod.fly_batch(mixed, 1e-3, 1, 3000, 1, S, R)
    for P, rows in ((P1, [0, 2, 5]), (P2, [1, 3, 4])):
        S1, R1 = mod.empty_outputs(1, 0)
        mod.fly_batch(P[None, :], 1e-3, 1, 3000, 1, S1, R1)
        for r in rows:
            assert np.array_equal(S[r], S1[0])
    order, blocks = mod.plan(mixed)
    assert [b[4] for b in blocks] == [False, False, True, True]
    assert all(np.all(mixed[order[s:s + n], K.P_TRIG_SUM] == ts) for s, n, _, _, ts in blocks)
    assert mod.entry(False, True) is mod.fly_block__01


def test_the_option_is_checked():
    with pytest.raises(ConfigError, match="simulation.trig") as e:
        _sim3(**{"simulation.trig": "fast"})
    assert "'auto', 'libm', 'angle-sum'" in str(e.value)


def test_auto_is_the_angle_sum():
    # the default: eq. 6 and the rigid body fly the angle sum; "libm" the C library's
    for sc in (_sim3(), load_scenario("sim1"), load_scenario("sim3-uncertain"),
               _sim3(**{"plant.dynamics": "rigid-body"}), load_scenario("figure8")):
        assert sc.simulation.trig == "auto" and sc.angle_sum
        assert build_params(sc)[K.P_TRIG_SUM] == 1.0
    for dyn in ("paper", "rigid-body"):
        sc = _sim3(**{"simulation.trig": "libm", "plant.dynamics": dyn})
        assert not sc.angle_sum and build_params(sc)[K.P_TRIG_SUM] == 0.0
