"""Element-wise exp, log, sin, cos and tanh that give the same bits on every CPU.

NumPy (2.x) dispatches several float64 ufuncs at run time to SIMD code chosen by the CPU:
``np.tanh`` differs from the C library in 27 % of arguments on an AVX2 machine and from
itself between an AVX2 and an older CPU; on AVX-512 machines ``np.exp`` and ``np.log`` go
through vector implementations that differ from the C library's in a few per cent of
arguments (4.6 % for ``np.exp`` measured on a Zen 4). A seed then gave gains, uncertain
vehicles and indices that differed in the last bit from one machine to the next, and a tuning
run that compares such scores could take another path. These functions call Python's
``math`` module, i.e. the C library, like the kernel does (``tests/test_libm.py``).

They are for the small arrays of parameter construction and scoring (candidates x
dimensions, samples x fields, one value per flight), not for inner loops: about 0.1 us per
element.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["exp", "log", "sin", "cos", "tanh", "power"]


def _elementwise(f, name: str, nin: int = 1):
    uf = np.frompyfunc(f, nin, 1)

    def apply(*xs):
        with np.errstate(all="ignore"):  # the C library's flags, as NumPy's own ufuncs allow
            out = uf(*(np.asarray(x, dtype=float) for x in xs))
        return np.asarray(out, dtype=float) if np.ndim(out) else float(out)

    apply.__name__ = name
    args = "x, y" if nin == 2 else "x"
    apply.__doc__ = (f"``math.{name}({args})`` element-wise (array-likes of float, broadcast): "
                     "an array, or a float for scalars.")
    return apply


# NumPy's conventions where ``math`` raises: overflow to inf, log(0) = -inf, log(x < 0) = nan,
# sin and cos of inf = nan, pow of a negative base to a non-integer = nan
def _exp(x):
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


def _log(x):
    return math.log(x) if x > 0 else (-math.inf if x == 0 else math.nan)


def _sin(x):
    return math.sin(x) if math.isfinite(x) else math.nan


def _cos(x):
    return math.cos(x) if math.isfinite(x) else math.nan


def _pow(x, y):
    try:
        return math.pow(x, y)
    except OverflowError:
        return math.inf
    except ValueError:
        return math.nan


exp = _elementwise(_exp, "exp")
log = _elementwise(_log, "log")
sin = _elementwise(_sin, "sin")
cos = _elementwise(_cos, "cos")
tanh = _elementwise(math.tanh, "tanh")
power = _elementwise(_pow, "pow", nin=2)
