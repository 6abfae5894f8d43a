"""Controllers: each one module, one registration, one scenario section.

A controller module declares its fields with :func:`adaptquad.kernels.layout.controller_layout`
(parameters, continuous states, scratch rows, record columns) and defines these njit functions
of one lane ``ln`` of a block buffer ``B`` (``inline="always"``; read and write only through
``layout.par`` / ``get`` / ``put`` and its own offsets):

``init(B, ln)`` / ``reset(B, ln)``
    start of a flight / the reset of a finished lane (states from the parameters);
``command(B, ln, qd, qd1, qd2) -> (v1, u2, u3, u4)``
    at a control sample, from the state at rows ``Y`` and the desired outputs q_d, q_d_dot,
    q_d_ddot (4-tuples): the virtual input v with v1 = cos(phi) cos(theta) u1 (the plant divides);
``after_sample(B, ln, sat)``
    after the rotor commands, ``sat``: a rotor was outside its limits;
``deriv(B, ln, qd, qd1, qd2)``
    the derivatives of its states at the stage input (rows ``YT``) into rows ``DY``;
``after_step(B, ln)``
    after each RK4 step (e.g. a projection);
``status(B, ln) -> int``
    ``ST_OK`` or a divergence code of its own;
``estimate(B, ln, base) -> (m, Ixx, Iyy, Izz)``
    its estimate of the parameters in the state at ``base`` (the nominal model if it has none;
    the observer's ``estimate`` model and the composite control's gamma use it);
``record(B, ln, row)``
    its record columns.

(:mod:`.defaults` has the do-nothing versions for a controller without states of its own)
and, for Python: ``NAME``, ``LAYOUT`` (and ``N_P``, ``N_Y``, ``N_S``, ``N_R``, ``N_ROWS`` from
it), ``GAINS`` (tunable gain name -> first of its four parameter columns), ``fill(P, sc)``
(its parameter columns from a scenario), ``results(y, r)`` (its named record arrays) and,
optionally, ``derive(P)`` (parameters computed from the tunable ones, after a tuner wrote them:
the LQR's gain from its weights).

Register it with :func:`register` (built-ins are registered here);
:func:`adaptquad.kernels.kernel` compiles a driver for it on first use. A built-in also has a
scenario section (``scenario.py``: ``CONTROLLER_KINDS``, ``CONTROLLER_GAINS``) and is selected by
``[controller] kind = NAME``; a controller registered from outside the package is not known to
scenarios, so its rows are built and flown through its driver directly
(``examples/plot_custom_controller.py``). Nothing in the plant, the driver or the other
controllers changes.
"""

from __future__ import annotations

import importlib
import types

_REGISTRY: dict[str, str] = {
    "adaptive": "adaptquad.kernels.controllers.adaptive",
    "pid": "adaptquad.kernels.controllers.pid",
    "lqr": "adaptquad.kernels.controllers.lqr",
    "smc": "adaptquad.kernels.controllers.smc",
    "openloop": "adaptquad.kernels.controllers.openloop",
}


def register(name: str, module: str | types.ModuleType) -> None:
    """Register controller ``name``, implemented by ``module`` (importable, a file on disk)."""
    mod = module if isinstance(module, str) else module.__name__
    if not name.isidentifier():
        raise ValueError(f"controller name {name!r} must be an identifier")
    _REGISTRY[name] = mod


def names() -> list[str]:
    """The registered controller kinds."""
    return sorted(_REGISTRY)


def module(name: str) -> types.ModuleType:
    """The controller module registered as ``name``."""
    try:
        mod = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown controller kind {name!r}; registered: "
                         f"{', '.join(names())}") from None
    return importlib.import_module(mod)
