"""Default hooks for a controller without states of its own, for import by controller modules
(``from .defaults import after_sample, after_step, ...``): each does nothing or returns the obvious
value. See :mod:`adaptquad.kernels.controllers` for the interface."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..layout import ST_OK
from ..plant import P_NOMINAL, nominal

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def after_sample(B, ln, sat):
    pass


@njit(**_INL)
def deriv(B, ln, qd, qd1, qd2):
    pass


@njit(**_INL)
def after_step(B, ln):
    pass


@njit(**_INL)
def status(B, ln):
    return ST_OK


@njit(**_INL)
def estimate(B, ln, base):
    """No estimates: the nominal model a_n."""
    return nominal(B, ln)


@njit(**_INL)
def reset(B, ln):
    pass


@njit(**_INL)
def init(B, ln):
    pass


@njit(**_INL)
def record(B, ln, row):
    pass


def results(y, r, p, s=None, **record) -> dict:
    """SimResult fields of a controller without estimates: a_hat = a_n, D_hat = 0, ``s`` its
    sliding variable if it has one (NaN otherwise), no Lyapunov function; ``record`` its own
    named arrays."""
    n = len(y)
    return {"estimates": np.tile(p[P_NOMINAL:P_NOMINAL + 4], (n, 1)),
            "dhat_bias": np.zeros((n, 4)),
            "s": np.full((n, 4), np.nan) if s is None else s,
            "lyapunov": np.full(n, np.nan), "controller_record": record}
