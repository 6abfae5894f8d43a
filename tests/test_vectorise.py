"""The kernel's lane loops vectorise (LLVM's loop-vectoriser remarks, bench/vector_report.py):
a loop that silently stays scalar costs a factor of 2-8 on every flight that uses it (the rigid
body's derivative and step preparation did until 2026-12-24)."""

import importlib.util
from pathlib import Path

_PATH = Path(__file__).resolve().parents[1] / "bench" / "vector_report.py"
_spec = importlib.util.spec_from_file_location("vector_report", _PATH)
vector_report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(vector_report)


def test_every_lane_loop_function_vectorises():
    rep = vector_report.report()
    expected = {f"{d} {f}" for d in vector_report.DRIVERS for f in vector_report.FUNCTIONS}
    expected |= {f"rigid {p}" for p in vector_report.PROBES}
    assert set(rep) == expected  # every function was compiled and reported
    scalar = {name: missed for name, missed in rep.items() if missed}
    assert not scalar, f"lane loops left scalar: {scalar}"


def test_the_remarks_see_a_scalar_loop(tmp_path):
    """The check can fail: the rigid body's derivative as it was before 2026-12-24, a load
    under a condition (the rotor lag's state, or the applied speed), is reported scalar."""
    import os
    import subprocess
    import sys

    code = """
import llvmlite.binding as llvm
llvm.set_option("", "--pass-remarks-missed=loop-vectorize")
import numpy as np
from numba import njit
from adaptquad.kernels import layout, rigid
from adaptquad.kernels.layout import DY, YT, get, par, put
from adaptquad.kernels.controllers import adaptive as ctrl

@njit(cache=False, error_model="numpy")
def f(B):
    for ln in range(layout.opaque(layout.W)):
        lag = par(B, rigid.P_TAU_M, ln) > 0.0
        w = get(B, YT + rigid.Y_ROTOR, ln) if lag else get(B, rigid._WA, ln)
        put(B, DY + rigid.Y_ROTOR, ln, w)

f(np.zeros(ctrl.N_ROWS * layout.W))
"""
    env = {**os.environ, "ADAPTQUAD_KERNEL_DIR": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path)}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       check=True)
    assert "loop not vectorized" in p.stderr
