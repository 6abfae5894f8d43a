"""log, sin and cos that a lane loop can vectorise (the rigid body's sensors, docs/plant.md).

libm's log, sin and cos are calls, and a loop that makes a call stays scalar. These are
straight-line code: range reduction by the float's bits or by exact integer arithmetic,
polynomials (truncated Taylor series of log(1 + f) and of sin and cos, carried to well below
an ulp on the reduced interval), selects instead of branches. LLVM's loop vectoriser packs them
into SIMD registers. Each is within a few ulp of libm's (tests/test_vecmath.py), not
bit-identical to it: ``simulation.trig = "libm"`` keeps libm's.
"""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


def _bitcast(src, dst, doc):
    """A numba intrinsic reinterpreting a 64-bit value of numba type class ``src`` as ``dst``."""

    def cast(typingctx, x):
        if not isinstance(x, src) or x.bitwidth != 64:
            return None

        def codegen(context, builder, sig, args):
            return builder.bitcast(args[0], context.get_value_type(dst))

        return dst(x), codegen

    cast.__doc__ = doc
    return intrinsic(cast)


bits_of = _bitcast(types.Float, types.uint64,
                   "The IEEE 754 bits of float64 ``x`` as a uint64 (a bit cast, no conversion).")
from_bits = _bitcast(types.Integer, types.float64,
                     "The float64 whose IEEE 754 bits are the 64-bit integer ``u`` (a bit cast).")


@intrinsic
def sqrt(typingctx, x):
    """sqrt of float64 ``x`` by LLVM's intrinsic (IEEE 754's correctly rounded square root:
    the bits of libm's, NaN below 0). numba's ``math.sqrt`` calls libm's, which LLVM cannot
    vectorise unless it can prove x >= 0 (libm may set errno)."""
    if not isinstance(x, types.Float) or x.bitwidth != 64:
        return None

    def codegen(context, builder, sig, args):
        f = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(f, [args[0]])

    return types.float64(x), codegen


# ------------------------------------------------------------------------------------------------
# Constants (computed here, to 40 digits where a double's rounding matters)
# ------------------------------------------------------------------------------------------------
getcontext().prec = 40


def _high_part(x, low_bits: int) -> float:
    """float64 ``x`` with its last ``low_bits`` significand bits zeroed (a Cody-Waite part)."""
    mask = np.uint64(~((1 << low_bits) - 1) & 0xFFFFFFFFFFFFFFFF)
    return float((np.float64(float(x)).view(np.uint64) & mask).view(np.float64))


_LN2 = Decimal(2).ln()
# ln 2 as hi + lo, hi with its last 32 bits zero: k * hi is exact for |k| < 2^20
_LN2_HI = _high_part(_LN2, 32)
_LN2_LO = float(_LN2 - Decimal(_LN2_HI))
_PI = Decimal("3.141592653589793238462643383279502884197")
_PI4 = float(_PI / 4)
# pi / 2 as three parts of 33, 33 and 53 bits: k * P1 and k * P2 exact for |k| < 2^20
_P1 = _high_part(_PI / 2, 20)
_rest = _PI / 2 - Decimal(_P1)
_P2 = _high_part(_rest, 20)
_P3 = float(_rest - Decimal(_P2))
_2_PI = float(2 / _PI)
_SQRT2 = math.sqrt(2.0)
SINCOS_LIMIT = 2.0 ** 19  # |x| up to which sincos is accurate (the reduction's k below 2^20)

# Taylor coefficients: log(1 + f) = f - f^2/2 + s (f^2/2 + R(z)), s = f / (2 + f), z = s^2,
# R(z) = sum_k 2 z^k / (2k + 1), k = 1..10 (|s| <= 0.172 after the reduction: z^11 / 23 < 2^-60)
_R = tuple(2.0 / (2 * k + 1) for k in range(1, 11))
# sin r = r + r z S(z), cos r = 1 - z / 2 + z^2 C(z), z = r^2, |r| <= pi/4 (+ a rounding):
# terms through r^17 and r^18 (the first omitted ones below 2^-60 of the result)
_S = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9))
_C = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(2, 10))

_EXP_MASK = np.uint64(0x7FF0000000000000)
_MANT_MASK = np.uint64(0x000FFFFFFFFFFFFF)
_ONE_BITS = np.uint64(0x3FF0000000000000)
_U52 = np.uint64(52)
_U50 = np.uint64(50)
_U0, _U1, _U2 = np.uint64(0), np.uint64(1), np.uint64(2)
_LOW50 = np.uint64((1 << 50) - 1)
_2M50 = 2.0 ** -50


@njit(**_INL)
def log(x):
    """ln x for a positive, finite, normal float64 x (no checks: the callers' x is in (0, 1]);
    within 1 ulp of libm's (tests/test_vecmath.py)."""
    b = bits_of(x)
    e = float(np.int64((b & _EXP_MASK) >> _U52)) - 1023.0
    m = from_bits((b & _MANT_MASK) | _ONE_BITS)  # x = m 2^e, m in [1, 2)
    big = m > _SQRT2
    m = 0.5 * m if big else m  # m in [sqrt(1/2), sqrt(2)]: |s| <= 0.172
    e = e + 1.0 if big else e
    f = m - 1.0  # exact (Sterbenz)
    s = f / (2.0 + f)
    z = s * s
    r = _horner(_R, z) * z
    hfsq = 0.5 * f * f
    return e * _LN2_HI + ((f - hfsq + s * (hfsq + r)) + e * _LN2_LO)


@njit(**_INL)
def _horner(c, z):
    """c[0] + c[1] z + ... + c[-1] z^(n-1) by Horner's rule (a constant trip count: unrolled)."""
    p = c[-1]
    for i in range(len(c) - 2, -1, -1):
        p = p * z + c[i]
    return p


@njit(**_INL)
def _sin_poly(r, z):
    return r + r * z * _horner(_S, z)


@njit(**_INL)
def _cos_poly(z):
    return 1.0 - 0.5 * z + z * z * _horner(_C, z)


@njit(**_INL)
def sincos_turn53(n):
    """(sin, cos) of 2 pi n / 2^53 for an integer n in [0, 2^53) (uint64): the octant from n's
    top 3 bits and the angle within it exactly, so the argument has only pi/4's rounding."""
    o = n >> _U50  # the octant, 0..7
    x = float(n & _LOW50) * _2M50  # the fraction of it, exact
    odd = (o & _U1) != _U0
    a = (1.0 - x if odd else x) * _PI4  # from the octant's nearer quadrant boundary
    z = a * a
    s = _sin_poly(a, z)
    c = _cos_poly(z)
    swap = (((o + _U1) >> _U1) & _U1) != _U0  # octants 1, 2, 5, 6
    sn = c if swap else s
    cs = s if swap else c
    sn = -sn if o >= np.uint64(4) else sn  # octants 4..7
    cneg = (((o + _U2) >> _U2) & _U1) != _U0  # octants 2..5
    cs = -cs if cneg else cs
    return sn, cs


@njit(**_INL)
def sincos(x):
    """(sin x, cos x) for |x| <= SINCOS_LIMIT (Cody-Waite reduction by pi/2 in three parts):
    within 1 ulp of libm's, or 1e-16 absolute near a zero of either (tests/test_vecmath.py)."""
    k = np.floor(x * _2_PI + 0.5)  # (a float: math.floor is an int in numba)
    r = ((x - k * _P1) - k * _P2) - k * _P3  # |r| <= pi/4 (+ a rounding)
    q = k - 4.0 * np.floor(0.25 * k)  # k mod 4
    z = r * r
    s = _sin_poly(r, z)
    c = _cos_poly(z)
    odd = q == 1.0 or q == 3.0
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if q >= 2.0 else sn
    cs = -cs if q == 1.0 or q == 2.0 else cs
    return sn, cs
