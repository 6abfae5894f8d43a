"""Which of the kernel's lane loops LLVM vectorises: its loop vectoriser's remarks, per function.

    python bench/vector_report.py [--drivers adaptive,adaptive+rigid-body,...] [--json]

A lane loop that stays scalar costs a factor of 2-8 on the flights that use it (on 2026-12-24
the rigid body's ``_deriv_lanes`` and ``_prepare_lanes`` were scalar, for a load and a loop
under conditions: bench/README.md), and nothing in the results shows it. This compiles, for
each driver, the functions that hold one lane loop each (the RK4 stage's derivative, the step's
preparation, the control sample, the sensors' measurement and its trig) with LLVM's remarks on
(``--pass-remarks-missed`` and ``--pass-remarks-analysis`` of ``loop-vectorize``, through
llvmlite), and reports each function's missed remarks: none means its loop vectorised.
``tests/test_vectorise.py`` runs it. What it does not see: a libm call (log, sin...) in a loop
that vectorises otherwise, which LLVM packs as a vector intrinsic and then lowers to one scalar
call per lane. What it found, besides loads and loops under conditions: numba's math.sqrt (a
libm call, vectorised only where LLVM proves the argument non-negative), numba's int() of a
float and its tuple getitem (calls, inlined by LLVM only after its vectoriser when they sit one
inlined function further down): ``kernels.vecmath.sqrt``, ``np.uint64(x)`` and indexing in the
caller replace them. The options are process-wide: run
it in a process of its own (it compiles in a temporary kernel cache, so as not to load compiled
code without remarks).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

DRIVERS = ("adaptive", "adaptive+rigid-body", "adaptive+rigid-body+position", "pid", "lqr", "smc")
# the lane-loop functions of a driver and their argument types (B, then the rest)
FUNCTIONS = {"_deriv_lanes__0": ("boolean",), "_deriv_lanes__1": ("boolean",),
             "_prepare_lanes__0": ("float64",), "_ctrl_lanes__0": ("float64", "float64")}
# the rigid body's sensors (their loops live in _fly_block, with much else): the same loops in
# small functions of their own
PROBES = ("measure_fast", "measure_trig")
_MARK = "@@adaptquad-vector-report@@"


def _child(drivers: list[str]) -> None:
    import llvmlite.binding as llvm

    llvm.set_option("", "--pass-remarks-missed=loop-vectorize")
    llvm.set_option("", "--pass-remarks-analysis=loop-vectorize")
    import numpy as np
    from numba import njit, types

    from adaptquad.kernels import kernel, layout, rigid
    from adaptquad.kernels.controllers import adaptive as ctrl

    def mark(name):
        print(f"{_MARK} {name}", file=sys.stderr, flush=True)

    for key in drivers:
        k = kernel(key)
        for name, rest in FUNCTIONS.items():
            mark(f"{key} {name}")
            getattr(k, name).compile((types.float64[::1], *(getattr(types, r) for r in rest)))
    jit = {"cache": False, "error_model": "numpy"}  # the drivers' error model

    @njit(**jit)
    def measure_fast(B, k):
        for ln in range(layout.opaque(layout.W)):
            rigid.measure_fast(B, ln, k)

    @njit(**jit)
    def measure_trig(B):
        n = 0
        for ln in range(layout.opaque(layout.W)):
            n += rigid.measure_trig(B, ln, True)
        return n

    B = np.zeros(ctrl.N_ROWS * layout.W)
    mark("rigid measure_fast")
    measure_fast(B, 3)
    mark("rigid measure_trig")
    measure_trig(B)
    mark("end")


def report(drivers=DRIVERS) -> dict[str, list[str]]:
    """{"driver function": [missed remark, ...]} (an empty list: the loop vectorised), from a
    child process with LLVM's remarks on and a kernel cache of its own."""
    with tempfile.TemporaryDirectory(prefix="adaptquad-vector-") as tmp:
        env = {**os.environ, "ADAPTQUAD_KERNEL_DIR": tmp, "NUMBA_CACHE_DIR": tmp}
        cmd = [sys.executable, __file__, "--child", "--drivers", ",".join(drivers)]
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"vector_report's child failed ({p.returncode}):\n{p.stderr[-4000:]}")
    out: dict[str, list[str]] = {}
    cur = None
    for line in p.stderr.splitlines():
        if line.startswith(_MARK):
            cur = line[len(_MARK):].strip()
            if cur != "end":
                out[cur] = []
        elif cur and cur != "end" and "remark:" in line and "not vectorized" in line:
            out[cur].append(line.split("remark:", 1)[1].strip())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drivers", default=",".join(DRIVERS))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    drivers = [d for d in a.drivers.split(",") if d]
    if a.child:
        _child(drivers)
        return 0
    rep = report(drivers)
    if a.json:
        print(json.dumps(rep, indent=2))
    else:
        for name, missed in rep.items():
            print(f"{name:52s} {'vectorised' if not missed else 'SCALAR: ' + '; '.join(missed)}")
    return 0 if not any(rep.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
