"""The kernel's building blocks in adaptquad.kernels.layout: the row accessors (numba
intrinsics) address the documented element, and fmax / fmin are Python's max / min exactly."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError

from adaptquad.kernels import layout
from adaptquad.kernels.layout import W, fmax, fmin, get, par, put

SPECIAL = [0.0, -0.0, 1.0, -1.0, 2.5, -2.5, math.inf, -math.inf, math.nan, 5e-324]


@njit(cache=False)
def _minmax(a, b):
    return fmax(a, b), fmin(a, b), max(a, b), min(a, b)


@pytest.mark.parametrize("a, b", list(itertools.product(SPECIAL, SPECIAL)))
def test_fmax_fmin_are_the_builtins_bit_for_bit(a, b):
    fx, fn, bx, bn = _minmax(a, b)
    for got, want in ((fx, bx), (fn, bn), (fx, max(a, b)), (fn, min(a, b))):
        assert np.float64(got).tobytes() == np.float64(want).tobytes(), (a, b, got, want)


@njit(cache=False)
def _roundtrip(B, row, ln, v, col):
    put(B, row, ln, v)
    put(B, row + 1, ln, 3)  # an integer is stored as float64
    put(B, row + 2, ln, True)
    return get(B, row, ln), par(B, col, ln)


def test_accessors_address_row_times_w_plus_lane():
    n_rows = layout.P0 + 4
    B = np.zeros(n_rows * W)
    B[(layout.P0 + 2) * W + 5] = 7.25  # parameter column 2 of lane 5
    got, p = _roundtrip(B, 3, 5, -1.5, 2)
    assert got == -1.5 and p == 7.25
    assert B[3 * W + 5] == -1.5 and B[4 * W + 5] == 3.0 and B[5 * W + 5] == 1.0
    touched = {3 * W + 5, 4 * W + 5, 5 * W + 5, (layout.P0 + 2) * W + 5}
    assert not np.any(np.delete(B, sorted(touched)))  # nothing else written


@njit(cache=False)
def _get_f32(B):
    return get(B, 0, 0)


def test_accessors_refuse_other_buffers():
    with pytest.raises(TypingError):
        _get_f32(np.zeros(8, dtype=np.float32))
