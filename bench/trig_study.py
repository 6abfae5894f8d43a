"""A polynomial sin / cos for the kernel's lanes, measured against libm (issue 13): tried in the
plant's lane loops and not kept (bench/README.md, "Speed, second step").

    python bench/trig_study.py [--n 2000000]

Prints, for random arguments on several ranges, the largest error in ulp against long double
references (x86's extended precision; elsewhere the script stops) of this sincos and of libm,
the fraction of results equal to libm's bit for bit, and ns per sin/cos pair in a numba loop
(1e6 arguments, best of 5) for this sincos and for libm's two calls. Exit status 1 if this
sincos is not faithfully rounded (an error of 1 ulp or more).

Method (:func:`sincos_reduced`): q = nearest integer to x / (pi/2); r = x - q pi/2 with pi/2 in
four parts (Cody and Waite: the first three have 32 significant bits, so q times them is exact
for |q| < 2^21) and the roundings of the subtractions carried (r + rl, TwoSum); on |r| <= pi/4 the
Taylor series of sin to r^17 and of cos to r^18 (truncation below 1e-19 relative) with the
first-order correction for rl; the quadrant q mod 4 swaps and negates them. Straight-line code
(selects, no calls), so a lane loop of it vectorises; beyond |x| = REDUCE_MAX, libm (``sincos``).
No FMA and no fastmath, so its results do not depend on where it is inlined.
"""

from __future__ import annotations

import math

from numba import njit

_INL = {"cache": False, "fastmath": False, "error_model": "numpy", "inline": "always"}



def _pi_scaled(bits: int) -> int:
    """floor(pi 2^bits) by Machin's formula pi = 16 atan(1/5) - 4 atan(1/239), in integers."""
    one = 1 << (bits + 20)

    def atan_inv(n: int) -> int:
        total, term, k, sign = 0, one // n, 1, 1
        while term:
            total += sign * (term // k)
            term //= n * n
            k += 2
            sign = -sign
        return total

    return (16 * atan_inv(5) - 4 * atan_inv(239)) >> 20


def _split_pio2() -> tuple[float, float, float, float]:
    """pi/2 = a + b + c + d: a, b, c with at most 32 significant bits each (so q a, q b, q c
    are exact for |q| < 2^21), d the rest rounded to float64."""
    bits = 200
    v = _pi_scaled(bits)  # pi/2 = v 2^-(bits + 1), 1 <= pi/2 < 2
    parts = []
    for k in range(1, 4):  # the leading 32 k bits, less the parts before
        keep = bits + 1 - (32 * k - 1)
        parts.append((v >> keep << keep) - sum(parts))
    parts.append(v - sum(parts))
    return tuple(float(p) * 2.0 ** -(bits + 1) for p in parts)


PIO2_1, PIO2_2, PIO2_3, PIO2_4 = _split_pio2()
TWO_OVER_PI = 2.0 / math.pi
TINY = 2.0**-27  # |x| below which sin x rounds to x (x^3 / 6 < 2^-54 |x|)
REDUCE_MAX = 1.0e6  # |x| above which q * PIO2_1 might not be exact: libm instead (2^21 pi/2 > 3e6)

# Taylor coefficients (-1)^k / (2k+1)! and (-1)^k / (2k)!, exactly as float64 of the rationals
_S = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9))  # r^3 .. r^17
_C = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(2, 10))  # r^4 .. r^18
S1, S2, S3, S4, S5, S6, S7, S8 = _S
C2, C3, C4, C5, C6, C7, C8, C9 = _C


@njit(**_INL)
def sincos_reduced(x):
    """(sin x, cos x) for |x| <= REDUCE_MAX (beyond it: :func:`sincos`)."""
    q = math.floor(x * TWO_OVER_PI + 0.5)
    t = x - q * PIO2_1  # exact (Sterbenz)
    w2 = q * PIO2_2  # exact products
    w3 = q * PIO2_3
    a = t - w2  # a + ea = t - w2 exactly (TwoSum)
    ba = a - t
    ea = (t - (a - ba)) - (w2 + ba)
    b = a - w3  # b + eb = a - w3 exactly: near a multiple of pi/2 r is far smaller than w3
    bb = b - a
    eb = (a - (b - bb)) - (w3 + bb)
    lo = (ea + eb) - q * PIO2_4
    r = b + lo  # the reduced argument as r + rl
    rl = (b - r) + lo
    z = r * r
    hz = 0.5 * z
    ps = S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * (S6 + z * (S7 + z * S8))))))
    pc = C2 + z * (C3 + z * (C4 + z * (C5 + z * (C6 + z * (C7 + z * (C8 + z * C9))))))
    # sin(r + rl) = sin r + rl cos r: r + (r z ps + rl (1 - z/2))
    s = r + ((r * (z * ps) - hz * rl) + rl)
    # cos(r + rl) = cos r - rl sin r; 1 - z/2 with its rounding carried ((1 - w) - hz, exact)
    w1 = 1.0 - hz
    c = w1 + ((((1.0 - w1) - hz) - r * rl) + z * (z * pc))
    m = q - 4.0 * math.floor(0.25 * q)  # quadrant 0..3
    odd = (m == 1.0) | (m == 3.0)
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if m >= 2.0 else sn
    cs = -cs if (m == 1.0) | (m == 2.0) else cs
    sn = x if abs(x) < TINY else sn  # sin x = x there (and sin(-0.0) = -0.0)
    return sn, cs


@njit(**_INL)
def beyond_reduction(x):
    """|x| > REDUCE_MAX (finite): :func:`sincos_reduced` is not accurate there."""
    return abs(x) > REDUCE_MAX and abs(x) < math.inf


@njit(**_INL)
def sincos(x):
    """(sin x, cos x) of any float64: :func:`sincos_reduced`, libm for |x| > REDUCE_MAX. The
    branch around the libm calls costs as much as the polynomial in a hot loop: there, use
    :func:`sincos_reduced` and redo the rare wide arguments in a loop of their own."""
    sn, cs = sincos_reduced(x)
    if beyond_reduction(x):
        sn, cs = math.sin(x), math.cos(x)
    return sn, cs


def _measure(n: int) -> int:
    import time

    import numpy as np

    if np.finfo(np.longdouble).nmant < 60:
        print("needs an extended long double (x86) for the reference values")
        return 2

    def loop_of(f):
        """A jitted loop of f over an array (f a free variable, so inlined: passed as an
        argument it would be called, about 3x slower)."""

        @njit(cache=False)
        def run(x):
            s = np.empty_like(x)
            c = np.empty_like(x)
            for i in range(x.size):
                s[i], c[i] = f(x[i])
            return s, c

        return run

    reduced, full = loop_of(sincos_reduced), loop_of(sincos)

    @njit(cache=False)
    def libm(x):
        s = np.empty_like(x)
        c = np.empty_like(x)
        for i in range(x.size):
            s[i] = math.sin(x[i])
            c[i] = math.cos(x[i])
        return s, c

    def ulp(got, ref):
        sp = np.spacing(np.abs(ref.astype(np.float64))).astype(np.longdouble)
        return float(np.max(np.abs((got.astype(np.longdouble) - ref) / sp)))

    worst = 0.0
    rng = np.random.default_rng(1)
    for lo, hi in ((-8 * math.pi, 8 * math.pi), (-1e-3, 1e-3), (-1e6, 1e6)):
        x = rng.uniform(lo, hi, n)
        s, c = reduced(x)
        ls, lc = libm(x)
        xl = x.astype(np.longdouble)
        rs, rc = np.sin(xl), np.cos(xl)
        e = max(ulp(s, rs), ulp(c, rc))
        worst = max(worst, e)
        el = max(ulp(ls, rs), ulp(lc, rc))
        print(f"[{lo:.3g}, {hi:.3g}]: max error {e:.3f} ulp (libm {el:.3f}),"
              f" equal to libm {np.mean((s == ls) & (c == lc)):.1%}")
    for lo, hi in ((-0.3, 0.3), (-3.0, 3.0)):
        x = rng.uniform(lo, hi, 1_000_000)
        for name, run in (("sincos_reduced", reduced), ("sincos (libm beyond 1e6)", full),
                          ("libm sin + cos", libm)):
            run(x)
            ts = []
            for _ in range(5):
                t0 = time.perf_counter()
                run(x)
                ts.append(time.perf_counter() - t0)
            print(f"|x| < {hi}: {name}: {min(ts) / x.size * 1e9:.1f} ns per pair")
    return 0 if worst < 1.0 else 1


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2_000_000)
    raise SystemExit(_measure(ap.parse_args().n))
