"""LQR on the hover linearisation (docs/controllers.md).

About hover (angles and rates 0, u1 = m g) eq. 6 is four double integrators: with
x = [z, phi, theta, psi, z_dot, p, q, r], A = [[0, I4], [0, 0]], B = [[0], [diag(1 / a_n)]].
K = R^-1 B' P (:func:`adaptquad.design.lqr_gain`: ``scipy.linalg.solve_continuous_are``) for
Q = diag(q_pos, q_vel), R = diag(r) (the scenario's weights), and
    v = [m_n g, 0, 0, 0] + diag(a_n) q_d_ddot - K (x - x_d)
with x_d = [q_d, q_d_dot]. K is computed in Python (:func:`derive`) from the weight columns of
each parameter row, so a tuner searches the weights.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...design import lqr_gain
from ..layout import Y, controller_layout, get, par
from ..plant import P_G, P_NOMINAL
from .defaults import (  # noqa: F401  (no states: the default hooks)
    after_sample,
    after_step,
    deriv,
    estimate,
    init,
    record,
    reset,
    status,
)
from .defaults import results as _results

NAME = "lqr"
LAYOUT = controller_layout(
    NAME,
    params=[
        ("q_pos", 4, "1/m^2, 1/rad^2", "state weights of z, phi, theta, psi"),
        ("q_vel", 4, "s^2/m^2, s^2/rad^2", "state weights of their rates"),
        ("r", 4, "1/N^2, 1/(N m)^2", "input weights of u1 - m g, u2, u3, u4"),
        ("K", 32, "N/m, N s/m, N m/rad, N m s/rad", "feedback gain, row-major 4x8"),
    ],
)
PAR, ST, SCR, REC = LAYOUT.params, LAYOUT.states, LAYOUT.scratch, LAYOUT.record
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_QPOS, P_QVEL, P_R, P_KLQR = PAR["q_pos"], PAR["q_vel"], PAR["r"], PAR["K"]
GAINS = {"q_pos": P_QPOS, "q_vel": P_QVEL, "r": P_R}

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _row(B, ln, i, e0, e1, e2, e3, d0, d1, d2, d3):
    """Row i of K (x - x_d)."""
    k = P_KLQR + 8 * i
    return (par(B, k, ln) * e0 + par(B, k + 1, ln) * e1 + par(B, k + 2, ln) * e2
            + par(B, k + 3, ln) * e3 + par(B, k + 4, ln) * d0 + par(B, k + 5, ln) * d1
            + par(B, k + 6, ln) * d2 + par(B, k + 7, ln) * d3)


@njit(**_INL)
def command(B, ln, qd, qd1, qd2):
    e0 = get(B, Y + 2, ln) - qd[0]
    e1 = get(B, Y + 3, ln) - qd[1]
    e2 = get(B, Y + 4, ln) - qd[2]
    e3 = get(B, Y + 5, ln) - qd[3]
    d0 = get(B, Y + 8, ln) - qd1[0]
    d1 = get(B, Y + 9, ln) - qd1[1]
    d2 = get(B, Y + 10, ln) - qd1[2]
    d3 = get(B, Y + 11, ln) - qd1[3]
    a = (par(B, P_NOMINAL, ln), par(B, P_NOMINAL + 1, ln), par(B, P_NOMINAL + 2, ln),
         par(B, P_NOMINAL + 3, ln))
    return (a[0] * par(B, P_G, ln) + a[0] * qd2[0] - _row(B, ln, 0, e0, e1, e2, e3, d0, d1, d2, d3),
            a[1] * qd2[1] - _row(B, ln, 1, e0, e1, e2, e3, d0, d1, d2, d3),
            a[2] * qd2[2] - _row(B, ln, 2, e0, e1, e2, e3, d0, d1, d2, d3),
            a[3] * qd2[3] - _row(B, ln, 3, e0, e1, e2, e3, d0, d1, d2, d3))










# ------------------------------------------------------------------------------------------------
# Python side
# ------------------------------------------------------------------------------------------------
def derive(P) -> None:
    """K of every row of P from its weight and nominal-model columns (after a tuner wrote
    weights); rows with the same weights share one Riccati solution."""
    P = np.atleast_2d(P)
    cols = np.r_[PAR.slice("q_pos"), PAR.slice("q_vel"), PAR.slice("r"),
                 P_NOMINAL:P_NOMINAL + 4]
    keys, inv = np.unique(P[:, cols], axis=0, return_inverse=True)
    for j, key in enumerate(keys):
        P[inv.ravel() == j, PAR.slice("K")] = lqr_gain(key[12:16], key[0:4], key[4:8],
                                                       key[8:12]).ravel()


def fill(P, sc) -> None:
    g = sc.lqr
    P[..., PAR.slice("q_pos")] = g.q_pos
    P[..., PAR.slice("q_vel")] = g.q_vel
    P[..., PAR.slice("r")] = g.r
    P[..., PAR.slice("K")] = lqr_gain(sc.initial_estimates, g.q_pos, g.q_vel, g.r).ravel()


def results(y, r, p) -> dict:
    return _results(y, r, p)
