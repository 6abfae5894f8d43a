"""adaptquad.kernels.inlining: numba's inline="always" without copying the fresh callee IR.

The patch must change how long a compilation takes, never what it computes: the same functions
compiled with and without it give the same bits, it applies only to adaptquad's functions, and it
leaves numba's classes as it found them after each inlining.
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba.core import inline_closurecall, ir

from adaptquad.kernels import inlining

SRC = '''
import math
from numba import njit

@njit(inline="always")
def leaf(x, k):
    s = 0.0
    for j in range(k):  # a loop and branches: several blocks per inlined copy
        s += math.sin(x * (j + 1)) if j % 2 == 0 else -math.cos(x / (j + 1))
    return s if x > 0.0 else 2.0 * s

@njit(inline="always")
def mid(x):
    a = leaf(x, 3)
    b = leaf(-x, 5)
    return a * b + (a if a > b else b)

@njit
def top(xs, out):
    for i in range(xs.size):
        out[i] = mid(xs[i]) - leaf(xs[i] * 0.5, 4)
'''


def _compile(module_name):
    """Fresh dispatchers of SRC in a module of the given name (so that a new compilation runs)."""
    mod = types.ModuleType(module_name)
    exec(compile(SRC, f"<{module_name}>", "exec"), mod.__dict__)
    for f in ("leaf", "mid", "top"):
        getattr(mod, f).py_func.__module__ = module_name
    return mod


def _run(mod):
    xs = np.random.default_rng(3).uniform(-4.0, 4.0, 2000)
    out = np.empty_like(xs)
    mod.top(xs, out)
    return out


def test_installed_on_import():
    assert inlining.installed()
    w = inline_closurecall.InlineWorker
    assert hasattr(w.inline_function, "__wrapped__") and hasattr(w.inline_ir, "__wrapped__")


def test_same_bits_with_and_without_the_patch(monkeypatch):
    calls = []
    share = inlining._share
    monkeypatch.setattr(inlining, "_share", lambda s, memo: calls.append(1) or share(s, memo))
    ours = _run(_compile("adaptquad._probe_inlining"))
    assert calls, "the shared-scope copy was not used for an adaptquad function"
    assert "__deepcopy__" not in vars(ir.Scope)  # restored after each inlining
    assert "__deepcopy__" not in vars(ir.Block)
    # the same source compiled by numba's own inliner (the patch bypassed)
    w = inline_closurecall.InlineWorker
    monkeypatch.setattr(w, "inline_function", w.inline_function.__wrapped__)
    monkeypatch.setattr(w, "inline_ir", w.inline_ir.__wrapped__)
    n = len(calls)
    plain = _run(_compile("adaptquad._probe_inlining_plain"))
    assert len(calls) == n
    assert ours.tobytes() == plain.tobytes()
    # and both are the Python function's values (the loop and branches compiled correctly)
    xs = np.random.default_rng(3).uniform(-4.0, 4.0, 2000)

    def py_leaf(x, k):
        s = 0.0
        for j in range(k):
            s += math.sin(x * (j + 1)) if j % 2 == 0 else -math.cos(x / (j + 1))
        return s if x > 0.0 else 2.0 * s

    def py_mid(x):
        a, b = py_leaf(x, 3), py_leaf(-x, 5)
        return a * b + (a if a > b else b)

    want = np.array([py_mid(x) - py_leaf(x * 0.5, 4) for x in xs])
    assert ours.tobytes() == want.tobytes()


def test_other_modules_untouched(monkeypatch):
    calls = []
    monkeypatch.setattr(inlining, "_share", lambda s, memo: calls.append(1) or s)
    out = _run(_compile("someone_elses_module"))
    assert not calls
    assert np.all(np.isfinite(out))


def test_opt_out(monkeypatch):
    monkeypatch.setattr(inlining, "_installed", False)
    monkeypatch.setenv("ADAPTQUAD_FAST_INLINE", "0")
    before = inline_closurecall.InlineWorker.inline_ir
    assert inlining.install() is False
    assert inline_closurecall.InlineWorker.inline_ir is before

