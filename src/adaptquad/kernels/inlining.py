"""Faster ``inline="always"`` in numba: the callee's freshly built IR is inlined as it is, not
deep-copied block by block first.

Where a cold compilation of a driver goes (``bench/compile_profile.py``, cProfile of
``kernels.warm``): about a third of it in ``copy.deepcopy`` under numba's
``InlineWorker.inline_ir``. To inline a function, numba builds the callee's IR afresh
(``inline_function`` runs the untyped passes on it), then deep-copies it twice block by block
(a copy to mutate, and an "unmutated" copy it returns, which the untyped inlining pass
discards), with a new memo per block, so every block's copy carries its own copy of the
callee's whole scope (every variable of the callee, after its own callees were inlined into
it): the cost grows with blocks x variables, and the parts' functions are inlined into every
lane loop and each of its specialisations (numba issues #8989 and #9204 describe the same
copies).

This module makes those copies the objects themselves (a block's and the scope's
``__deepcopy__`` return ``self`` for the duration of the one ``inline_ir`` call): first only the
scope (what numba-cuda's pull request #689 does for its own inliner), since 2026-12-22 (fourth
session) the blocks as well, which took a driver's cold compilation from 19.5 s to 16.7 s. That
is safe there because the IR being copied was built for this one inlining and is discarded
afterwards; so the sharing applies only to an ``inline_ir`` call made by ``inline_function`` for
the function it just built (never to the typed ``InlineOverloads`` path, whose callee IR is
cached across call sites), and only for functions of adaptquad's own modules and generated
drivers: other numba code in the process compiles as before. The compiled code is the same:
the kernel's outputs are bit-identical with and without it (tests; ``bench/golden.py``). What
it saves is measured in bench/README.md ("Issue 13's cold start", ``python
bench/compile_profile.py``).

Installed on import of :mod:`adaptquad.kernels` when numba's inliner has the expected shape;
``ADAPTQUAD_FAST_INLINE=0`` leaves numba untouched.
"""

from __future__ import annotations

import os

from numba.core import inline_closurecall, ir

_PREFIXES = ("adaptquad.", "adaptquad_driver_")
_stack: list = []  # the functions whose inline_function call is in progress, innermost last
_installed = False


def _ours(function) -> bool:
    mod = getattr(function, "__module__", None) or ""
    return mod.startswith(_PREFIXES)


def _share(self, memo):
    # a "copy" of the fresh callee IR's blocks and scope is the object itself (module docstring)
    return self


def install() -> bool:
    """Patch numba's inliner (once per process). Returns whether the patch is in place: not when
    ``ADAPTQUAD_FAST_INLINE=0``, nor when numba's ``InlineWorker``, ``ir.Scope`` or ``ir.Block``
    no longer have the shape this was written against (then numba compiles as it always did)."""
    global _installed
    if _installed:
        return True
    if os.environ.get("ADAPTQUAD_FAST_INLINE", "1") == "0":
        return False
    worker = getattr(inline_closurecall, "InlineWorker", None)
    if (worker is None or not hasattr(worker, "inline_function")
            or not hasattr(worker, "inline_ir") or "__deepcopy__" in vars(ir.Scope)
            or "__deepcopy__" in vars(ir.Block)):
        return False
    inline_function, inline_ir = worker.inline_function, worker.inline_ir

    def fast_inline_function(self, caller_ir, block, i, function, arg_typs=None):
        _stack.append(function if _ours(function) else None)
        try:
            return inline_function(self, caller_ir, block, i, function, arg_typs=arg_typs)
        finally:
            _stack.pop()

    def fast_inline_ir(self, caller_ir, block, i, callee_ir, callee_freevars, arg_typs=None):
        fresh = (bool(_stack) and _stack[-1] is not None
                 and getattr(callee_ir.func_id, "func", None) is _stack[-1]
                 and "__deepcopy__" not in vars(ir.Scope)
                 and "__deepcopy__" not in vars(ir.Block))
        if not fresh:
            return inline_ir(self, caller_ir, block, i, callee_ir, callee_freevars,
                             arg_typs=arg_typs)
        ir.Scope.__deepcopy__ = _share
        ir.Block.__deepcopy__ = _share
        try:
            return inline_ir(self, caller_ir, block, i, callee_ir, callee_freevars,
                             arg_typs=arg_typs)
        finally:
            del ir.Scope.__deepcopy__
            del ir.Block.__deepcopy__

    fast_inline_function.__wrapped__ = inline_function
    fast_inline_ir.__wrapped__ = inline_ir
    worker.inline_function = fast_inline_function
    worker.inline_ir = fast_inline_ir
    _installed = True
    return True


def installed() -> bool:
    """Whether :func:`install` patched numba's inliner in this process."""
    return _installed
