"""Sliding-mode control with a boundary layer (docs/controllers.md).

Per output i: e = q - q_d, sigma_i = e_dot_i + lambda_i e_i (the sliding variable), and
    alpha_i = q_d_ddot_i - lambda_i e_dot_i - k_i sigma_i - eta_i sat(sigma_i / phi_i)
(sat: clip to [-1, 1]; phi_i the boundary layer's width), turned into the virtual input by the
nominal inversion of eq. 6 (plant.invert_nominal). With the model exact and no saturation,
sigma_dot = -k sigma - eta sign(sigma) outside the layer: it reaches |sigma| = phi within
(|sigma(0)| - phi) / eta (k = 0) and stays inside.
"""

from __future__ import annotations

from numba import njit

from ..layout import Y, controller_layout, fmax, fmin, get, par, put
from ..plant import invert_nominal
from .defaults import after_sample, after_step, deriv, estimate, reset, status  # noqa: F401
from .defaults import results as _results

NAME = "smc"
LAYOUT = controller_layout(
    NAME,
    params=[
        ("lambda", 4, "1/s", "sliding-surface slopes"),
        ("k", 4, "1/s", "linear reaching gains"),
        ("eta", 4, "m/s^2, rad/s^2", "switching gains"),
        ("phi", 4, "m/s, rad/s", "boundary-layer widths"),
    ],
    scratch=[("sigma", 4, "m/s, rad/s", "sliding variables at the last sample")],
    record=[("sigma", 4, "m/s, rad/s", "sliding variables sigma = e_dot + lambda e")],
)
PAR, ST, SCR, REC = LAYOUT.params, LAYOUT.states, LAYOUT.scratch, LAYOUT.record
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_LAM, P_K, P_ETA, P_PHI = PAR["lambda"], PAR["k"], PAR["eta"], PAR["phi"]
_SIG = SCR["sigma"]
R_SIG = REC["sigma"]
GAINS = {"lambda": P_LAM, "k": P_K, "eta": P_ETA, "phi": P_PHI}

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _alpha(B, ln, i, q, q1, q2):
    """Acceleration command of output i; q, q1, q2: its desired value and two derivatives."""
    e = get(B, Y + 2 + i, ln) - q
    ed = get(B, Y + 8 + i, ln) - q1
    lam = par(B, P_LAM + i, ln)
    sig = ed + lam * e
    put(B, _SIG + i, ln, sig)
    x = sig / par(B, P_PHI + i, ln)
    sat = fmin(fmax(x, -1.0), 1.0)
    return q2 - lam * ed - par(B, P_K + i, ln) * sig - par(B, P_ETA + i, ln) * sat


@njit(**_INL)
def command(B, ln, qd, qd1, qd2):
    # (the tuples indexed here: indexed one inlined call further down, numba's getitem was still
    # a call when LLVM's vectoriser ran, and the control sample's lane loop stayed scalar)
    return invert_nominal(B, ln, _alpha(B, ln, 0, qd[0], qd1[0], qd2[0]),
                          _alpha(B, ln, 1, qd[1], qd1[1], qd2[1]),
                          _alpha(B, ln, 2, qd[2], qd1[2], qd2[2]),
                          _alpha(B, ln, 3, qd[3], qd1[3], qd2[3]))








@njit(**_INL)
def init(B, ln):
    for i in range(4):
        put(B, _SIG + i, ln, 0.0)


@njit(**_INL)
def record(B, ln, row):
    for i in range(4):
        row[R_SIG + i] = get(B, _SIG + i, ln)


def fill(P, sc) -> None:
    g = sc.smc
    P[..., PAR.slice("lambda")] = g.lambda_
    P[..., PAR.slice("k")] = g.k
    P[..., PAR.slice("eta")] = g.eta
    P[..., PAR.slice("phi")] = g.phi


def results(y, r, p) -> dict:
    return _results(y, r, p, s=r[:, REC.slice("sigma")].copy())
