"""adaptquad: robust adaptive control of quadrotors.

Implements the system of "Robust Optimal Adaptive Trajectory Tracking Control of Quadrotor
Helicopter" (6-DOF model, Lyapunov-based adaptive controller, nonlinear disturbance observer,
time-domain performance index and PSO tuning), with the corrections listed in
``docs/paper-deviations.md``.

The short API (``import adaptquad as aq``)::

    sc = aq.load_scenario("sim3")               # a built-in scenario or a TOML file
    result = aq.simulate(sc)                    # one recorded flight -> SimResult
    aq.flight_metrics(result)                   # settling times, errors, index terms
    aq.plots.plot_tracking(result)              # matplotlib Figures
    summary = aq.simulate_batch(P, sc)          # many flights in one kernel call
    study = aq.montecarlo(sc, 1000)             # robustness study -> Study
    res = aq.tune(sc)                           # tuning -> result.json's dict

Every name is loaded on first use, so ``import adaptquad`` stays cheap (the command-line tool
starts without importing numba). The submodules stay importable as before
(``from adaptquad.simulate import simulate``).
"""

import importlib
import types

__version__ = "0.1.0"

# name -> submodule that defines it
_API = {
    "load_scenario": "scenario",
    "list_scenarios": "scenario",
    "Scenario": "scenario",
    "load_vehicle": "params",
    "Vehicle": "params",
    "simulate": "simulate",
    "simulate_batch": "simulate",
    "build_params": "simulate",
    "set_gains": "simulate",
    "SimResult": "simulate",
    "Summary": "simulate",
    "flight_metrics": "performance",
    "montecarlo": "api",
    "summarise": "montecarlo",
    "Study": "montecarlo",
    "tune": "api",
    "apply_gains": "api",
    "ConfigError": "errors",
}

__all__ = [*_API, "plots", "__version__"]


def __getattr__(name: str):
    if name == "plots":
        return importlib.import_module(".plots", __name__)
    if name in _API:
        obj = getattr(importlib.import_module(f".{_API[name]}", __name__), name)
        globals()[name] = obj
        return obj
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """``adaptquad.simulate`` and ``adaptquad.montecarlo`` name both a function of the API and
    a submodule. Importing a submodule binds it as an attribute of its package; this keeps the
    function (the submodule stays in ``sys.modules``, so ``from adaptquad.simulate import ...``
    is unchanged)."""

    def __setattr__(self, name, value):
        if name in _API and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


import sys as _sys  # noqa: E402

_sys.modules[__name__].__class__ = _Package
del _sys
