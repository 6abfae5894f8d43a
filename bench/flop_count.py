"""The arithmetic of one flight-step, counted, and the floor it puts under the kernel's time.

    python bench/flop_count.py [--scenario sim3] [--steps 200] [--ghz 2.45] [--ns-measured 294]

Runs the kernel's own Python source (numba's ``NUMBA_DISABLE_JIT``: the parts and the generated
driver as plain functions, the block buffer's accessors as Python indexing) on one block of 8
flights of the scenario, with every value in the buffer a float subclass that counts the
operations done on it, and ``math`` in each part replaced by a counting one. So it counts what
the compiled kernel is asked to compute, per flight-step (``--steps`` RK4 steps of 8 lanes):
additions and subtractions, multiplications, divisions, square roots, comparisons and each
libm function; integer and loop bookkeeping are not counted (nor is what LLVM may fold or
hoist, so this is the work as written, an upper bound of what must be done). The counted run's
summaries are checked against the compiled kernel's (another process) bit for bit: exit status
1 if they differ. Both fly ``simulation.trig = "libm"`` (the default before 2026-12-24): the
floor below counts each stage's sin/cos pair as a polynomial, which is what libm's calls are
replaced by in that bound (the angle sum, now the default, is about 25 operations a pair).

The floor: on one core of the machine's peak, each kind on its own pipes (AMD Zen 3, 256-bit
vectors: 4 lanes; 2 FP add pipes, 2 FP multiply pipes, one divider; each libm sin/cos pair
counted as the vectorisable polynomial of ``bench/trig_study.py``, counted the same way), the
largest of the
per-resource times (the ideal overlap) and their sum (none), against the kernel's measured
ns per flight-step on one thread (``--ns-measured``, the README's figure).
"""

from __future__ import annotations

import argparse
import collections
import math as _math
import os
import sys

COUNT: collections.Counter = collections.Counter()


class F(float):
    """A float whose arithmetic is counted (the result is again an F)."""

    __slots__ = ()


def _binary(name, kind, op):
    def f(a, b):
        COUNT[kind] += 1
        return F(op(float(a), float(b)))

    f.__name__ = name
    return f


def _cmp(name, op):
    def f(a, b):
        COUNT["compare"] += 1
        return op(float(a), float(b))

    f.__name__ = name
    return f


for _n, _k, _o in (("add", "add/sub", float.__add__), ("sub", "add/sub", float.__sub__),
                   ("mul", "mul", float.__mul__), ("truediv", "div", float.__truediv__),
                   ("pow", "pow", float.__pow__), ("mod", "other", float.__mod__)):
    setattr(F, f"__{_n}__", _binary(_n, _k, _o))
    setattr(F, f"__r{_n}__", _binary("r" + _n, _k, lambda a, b, _o=_o: _o(b, a)))
for _n, _o in (("lt", float.__lt__), ("le", float.__le__), ("gt", float.__gt__),
               ("ge", float.__ge__), ("eq", float.__eq__), ("ne", float.__ne__)):
    setattr(F, f"__{_n}__", _cmp(_n, _o))
F.__neg__ = lambda a: F(-float(a))  # a sign flip: not counted
F.__pos__ = lambda a: a
F.__abs__ = lambda a: F(abs(float(a)))
F.__hash__ = float.__hash__


class CountingMath:
    """``math`` with its functions counted (and their results F)."""

    def __getattr__(self, name):
        f = getattr(_math, name)
        if not callable(f):
            return f

        def counted(*a):
            COUNT[f"math.{name}"] += 1
            r = f(*(float(x) if isinstance(x, float) else x for x in a))
            if name in ("floor", "ceil", "trunc"):  # floats in numba, ints in Python
                r = float(r)
            return F(r) if isinstance(r, float) else r

        return counted


def count(scenario: str, steps: int) -> tuple[collections.Counter, int]:
    os.environ["NUMBA_DISABLE_JIT"] = "1"
    import numpy as np

    from adaptquad import kernels
    from adaptquad.kernels import layout
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import build_params, driver_of

    W, P0 = layout.W, layout.P0

    def get(B, row, ln):
        return B[row * W + ln]

    def par(B, col, ln):
        return B[(P0 + col) * W + ln]

    def put(B, row, ln, v):
        B[row * W + ln] = v if isinstance(v, F) else F(float(v))

    def load_params(B, ln, p, n):
        for j in range(n):
            B[(P0 + j) * W + ln] = F(float(p[j]))

    sc = load_scenario(scenario).replace(**{"simulation.trig": "libm"})  # (module docstring)
    key = driver_of(sc)
    drv = kernels.kernel(key)
    counting = CountingMath()
    # (vecmath.sqrt, an LLVM intrinsic, counted as the math.sqrt whose bits it gives)
    fake = {"get": get, "put": put, "par": par, "opaque": lambda x: x,
            "load_params": load_params, "math": counting, "sqrt": counting.sqrt}
    for name, mod in list(sys.modules.items()):
        if name.startswith("adaptquad.kernels") or mod is drv:
            for k, v in fake.items():
                if k in vars(mod):
                    setattr(mod, k, v)
    P = np.tile(build_params(sc), (W, 1))
    S, R = drv.empty_outputs(W, 0)
    B = np.array([F(0.0)] * (drv.N_ROWS * W), dtype=object)
    idx = np.arange(W, dtype=np.int64)
    for ln in range(W):
        load_params(B, ln, P[ln], drv.N_P)
    dense = bool(P[0, kernels.disturbance.P_OBS_BLOCK] == 0.0)
    ratio = int(round(sc.simulation.control_period_s / sc.simulation.dt_s))
    fly = getattr(drv, f"_fly_block__{int(dense)}0")  # (the libm entry)
    COUNT.clear()
    fly(B, sc.simulation.dt_s, ratio, steps, 1, S, R, idx, W, False)
    return COUNT.copy(), steps * W, S


COMPILED = """
import sys, numpy as np
from adaptquad.kernels import kernel, layout
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, driver_of
sc = load_scenario(sys.argv[1]).replace(**{"simulation.trig": "libm"})
drv = kernel(driver_of(sc))
P = np.tile(build_params(sc), (layout.W, 1))
S, R = drv.empty_outputs(layout.W, 0)
ratio = int(round(sc.simulation.control_period_s / sc.simulation.dt_s))
drv.fly_batch(P, sc.simulation.dt_s, ratio, int(sys.argv[2]), 1, S, R)
np.save(sys.argv[3], S)
"""


def compiled_summaries(scenario: str, steps: int):
    """The compiled kernel's summaries of the same block (another process, JIT on)."""
    import subprocess
    import tempfile

    import numpy as np

    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "S.npy")
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
        subprocess.run([sys.executable, "-c", COMPILED, scenario, str(steps), out], env=env,
                       check=True)
        return np.load(out)


def polynomial_sincos() -> collections.Counter:
    """The operations of one sin/cos pair by ``bench/trig_study.py``'s polynomial (counted the
    same way, on an argument in [-pi, pi])."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import trig_study

    trig_study.math = CountingMath()
    COUNT.clear()
    trig_study.sincos_reduced(F(2.5))
    c = COUNT.copy()
    COUNT.clear()
    return c


# one core of AMD Zen 3 (256-bit): lanes per cycle of each resource
LANES_PER_CYCLE = {"add/sub": 8.0, "mul": 8.0, "compare": 8.0, "div": 0.8, "sqrt": 0.45}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="sim3")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--ghz", type=float, default=2.45, help="core clock (/proc/cpuinfo)")
    ap.add_argument("--ns-measured", type=float, default=294.0,
                    help="the kernel's ns per flight-step on one thread")
    a = ap.parse_args()
    c, n, S = count(a.scenario, a.steps)
    ref = compiled_summaries(a.scenario, a.steps)
    same = S.tobytes() == ref.tobytes()
    print(f"the counted run's summaries {'equal' if same else 'DIFFER FROM'} the compiled "
          "kernel's bit for bit")
    per = {k: v / n for k, v in sorted(c.items())}
    print(f"{a.scenario}: operations per flight-step ({a.steps} steps x 8 lanes)")
    for k, v in per.items():
        print(f"  {k:12s} {v:8.1f}")
    trig = sum(v for k, v in per.items() if k in ("math.sin", "math.cos")) / 2
    res = {k: per.get(k, 0.0) for k in ("add/sub", "mul", "compare", "div")}
    res["sqrt"] = per.get("math.sqrt", 0.0)
    poly = polynomial_sincos()
    for k in ("add/sub", "mul", "compare"):
        res[k] += trig * poly[k]
    cycles = {k: v / LANES_PER_CYCLE[k] for k, v in res.items()}
    lo, hi = max(cycles.values()), sum(cycles.values())
    ns = lambda cyc: cyc / a.ghz  # noqa: E731
    flops = res["add/sub"] + res["mul"] + res["div"] + res["sqrt"]
    print(f"  sin/cos pairs {trig:.1f}, counted as the polynomial's {poly['add/sub']} adds, "
          f"{poly['mul']} multiplications and {poly['compare']} comparisons each; "
          f"{flops:.0f} floating-point operations in all")
    print("cycles per flight-step on one core: " + ", ".join(
        f"{k} {v:.1f}" for k, v in cycles.items()))
    print(f"floor: {ns(lo):.1f} ns (ideal overlap) to {ns(hi):.1f} ns (none) per flight-step "
          f"at {a.ghz} GHz; measured {a.ns_measured:.0f} ns: {a.ns_measured / ns(hi):.1f}x to "
          f"{a.ns_measured / ns(lo):.1f}x the floor")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
