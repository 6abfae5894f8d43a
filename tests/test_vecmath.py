"""The kernels' vectorisable log, sin and cos (adaptquad.kernels.vecmath) against libm's and a
long-double reference; the sensors' fast normal deviates against libm's."""

import math

import numpy as np
import pytest
from numba import njit

from adaptquad.kernels import rigid
from adaptquad.kernels import vecmath as vm

_RNG = np.random.default_rng(20261224)
_PI_L = np.longdouble("3.14159265358979323846264338327950288")


@njit(cache=False)
def _log(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = vm.log(x[i])
    return out


@njit(cache=False)
def _sincos(x):
    s, c = np.empty_like(x), np.empty_like(x)
    for i in range(x.size):
        s[i], c[i] = vm.sincos(x[i])
    return s, c


@njit(cache=False)
def _sincos_turn(n):
    s, c = np.empty(n.size), np.empty(n.size)
    for i in range(n.size):
        s[i], c[i] = vm.sincos_turn53(n[i])
    return s, c


@njit(cache=False)
def _normals(seeds, ks, fast):
    out = np.empty((seeds.size, 12))
    for i in range(seeds.size):
        for j in range(6):
            out[i, 2 * j], out[i, 2 * j + 1] = rigid.sensor_normals(seeds[i], ks[i], j, fast)
    return out


@njit(cache=False)
def _bits(x):
    out = np.empty(x.size, dtype=np.uint64)
    back = np.empty_like(x)
    for i in range(x.size):
        out[i] = vm.bits_of(x[i])
        back[i] = vm.from_bits(out[i])
    return out, back


def _ulps(got, ref):
    return np.abs(got - ref) / np.spacing(np.abs(ref))


def test_bit_casts_are_numpy_views_and_round_trip():
    x = np.concatenate([_RNG.normal(size=1000) * 10.0 ** _RNG.integers(-300, 300, 1000),
                        [0.0, -0.0, 1.0, math.inf, -math.inf, 5e-324]])
    u, back = _bits(x)
    assert np.array_equal(u, x.view(np.uint64))
    assert np.array_equal(back.view(np.uint64), x.view(np.uint64))


def test_log_within_one_ulp_of_libm():
    # the sensors' arguments (0, 1] (uniform, and log-uniform down to 2^-53), near 1, and
    # every binade of the normal range
    x = np.concatenate([_RNG.uniform(0.0, 1.0, 100_000) + 2.0 ** -53,
                        2.0 ** -_RNG.uniform(0.0, 53.0, 100_000),
                        1.0 + _RNG.uniform(-1e-6, 1e-6, 10_000), [1.0, 0.5, 2.0 ** -53],
                        10.0 ** _RNG.uniform(-307, 307, 100_000)])
    ref = np.array([math.log(v) for v in x])
    got = _log(x)
    assert got[np.flatnonzero(x == 1.0)[0]] == 0.0
    assert np.max(_ulps(got, ref)) <= 1.0  # (measured 1.0; mean 0.09)


@pytest.mark.parametrize("half_width", [math.pi / 4, 4.0, 100.0, 1e5, vm.SINCOS_LIMIT])
def test_sincos_within_two_ulp_of_libm(half_width):
    x = _RNG.uniform(-half_width, half_width, 100_000)
    s, c = _sincos(x)
    rs = np.array([math.sin(v) for v in x])
    rc = np.array([math.cos(v) for v in x])
    # within 2 ulp, or 2.3e-16 absolute where the value is near a zero (measured at most 2 ulp
    # and 2.2e-16)
    assert np.all((_ulps(s, rs) <= 2.0) | (np.abs(s - rs) <= 2.3e-16))
    assert np.all((_ulps(c, rc) <= 2.0) | (np.abs(c - rc) <= 2.3e-16))
    assert np.all(np.abs(s * s + c * c - 1.0) < 5e-16)


def test_sincos_at_quadrant_boundaries_and_non_finite():
    x = np.array([0.0, math.pi / 2, math.pi, 3 * math.pi / 2, -math.pi / 2, 1e-300, math.nan,
                  math.inf])
    s, c = _sincos(x)
    for v, sv, cv in zip(x[:6], s[:6], c[:6], strict=True):
        assert sv == pytest.approx(math.sin(v), abs=2.3e-16)
        assert cv == pytest.approx(math.cos(v), abs=2.3e-16)
    assert s[5] == 1e-300 and c[5] == 1.0
    assert np.all(np.isnan(s[6:])) and np.all(np.isnan(c[6:]))


def test_sincos_of_a_turn_fraction_beats_libm_of_the_rounded_angle():
    """sin and cos of 2 pi n / 2^53 from n's bits: only pi/4's rounding, so closer to the
    truth (a long-double reference) than libm of the rounded 2 pi u."""
    n = np.concatenate([_RNG.integers(0, 2 ** 53, 200_000, dtype=np.uint64),
                        np.arange(8, dtype=np.uint64) << np.uint64(50),
                        (np.arange(1, 9, dtype=np.uint64) << np.uint64(50)) - np.uint64(1)])
    s, c = _sincos_turn(n)
    ang = 2.0 * _PI_L * (n.astype(np.longdouble) / np.longdouble(2.0 ** 53))
    ts, tc = np.sin(ang), np.cos(ang)
    u = n.astype(float) * 2.0 ** -53
    ls = np.array([math.sin(2.0 * math.pi * v) for v in u])
    lc = np.array([math.cos(2.0 * math.pi * v) for v in u])
    err_s = float(np.max(np.abs(s - ts)))
    err_c = float(np.max(np.abs(c - tc)))
    assert err_s < 2.3e-16 and err_c < 2.3e-16  # (measured 1.9e-16 each)
    assert err_s < float(np.max(np.abs(ls - ts))) and err_c < float(np.max(np.abs(lc - tc)))
    # the eight octant boundaries exactly: 0, 1/8 turn... (cos 0 = 1, sin of a quarter = 1)
    b = _sincos_turn(np.array([0, 2 << 50, 4 << 50, 6 << 50], dtype=np.uint64))
    np.testing.assert_array_equal(b[0], [0.0, 1.0, 0.0, -1.0])
    np.testing.assert_array_equal(np.abs(b[1]), [1.0, 0.0, 1.0, 0.0])


def test_fast_sensor_normals_agree_with_libms():
    seeds = _RNG.integers(0, 2 ** 53, 20_000)
    ks = _RNG.integers(0, 10 ** 6, 20_000)
    fast = _normals(seeds, ks, True)
    slow = _normals(seeds, ks, False)
    # the radius r within an ulp or two; the angle's sin and cos within 2.3e-16 of the truth,
    # libm's of the rounded 2 pi u2 within 6.9e-16 (above): each deviate within r 1e-15
    # (measured at most r 7.7e-16)
    r = np.repeat(np.hypot(slow[:, 0::2], slow[:, 1::2]), 2, axis=1)
    assert np.all(np.abs(fast - slow) <= 1e-15 * r)
    assert not np.array_equal(fast, slow)  # (a different evaluation, not libm's again)
