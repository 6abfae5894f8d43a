"""Test-session set-up: the built-in controllers' drivers compiled side by side before any test
runs (with an empty cache the tests would otherwise compile them one after another, each when a
test first needs it). Under pytest-xdist this runs once, in the controlling process, before the
workers start; they load the drivers from the cache."""

import pytest

from adaptquad.kernels import compile_drivers


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session):
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller compiled them
        return
    took = compile_drivers(log=lambda msg: print(msg, flush=True))
    session.config._adaptquad_compile = took


def pytest_report_header(config):
    took = getattr(config, "_adaptquad_compile", None)
    if took:
        return "kernel drivers ready: " + ", ".join(f"{k} {v:.0f} s" for k, v in took.items())
    return None
