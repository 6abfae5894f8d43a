"""Test-session set-up: the drivers the tests fly (the built-in controllers on the paper's plant,
and the rigid-body and 3-D tracking variants the plant tests use) compiled side by side before
any test runs (with an empty cache the tests would otherwise compile them one after another,
each when a test first needs it). Under pytest-xdist this runs once, in the controlling
process, before the workers start; they load the drivers from the cache."""

import pytest

from adaptquad.kernels import compile_drivers

DRIVERS = ["adaptive", "pid", "lqr", "smc", "openloop+rigid-body", "adaptive+rigid-body",
           "adaptive+rigid-body+position", "pid+rigid-body+position"]


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session):
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller compiled them
        return
    took = compile_drivers(DRIVERS, log=lambda msg: print(msg, flush=True))
    session.config._adaptquad_compile = took


def pytest_report_header(config):
    took = getattr(config, "_adaptquad_compile", None)
    if took:
        return "kernel drivers ready: " + ", ".join(f"{k} {v:.0f} s" for k, v in took.items())
    return None
