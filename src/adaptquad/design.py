"""Controller design functions that do not fly anything (gains from models).

:func:`lqr_gain`: the LQR gain of the hover linearisation of eq. 6 (docs/controllers.md).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are


def hover_linearisation(a_n) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x_dot = A x + B v about hover, x = [z, phi, theta, psi, z_dot, p, q, r].

    Eq. 6 at phi = theta = 0, zero rates, v1 = cos(phi) cos(theta) u1 = m g + dv1: the velocity
    rows are q_ddot = dv / a_n (the Coriolis and gyroscopic terms are second order), so
    A = [[0, I4], [0, 0]], B = [[0], [diag(1 / a_n)]]."""
    a = np.asarray(a_n, dtype=float)
    A = np.zeros((8, 8))
    A[0:4, 4:8] = np.eye(4)
    B = np.zeros((8, 4))
    B[4:8, 0:4] = np.diag(1.0 / a)
    return A, B


def lqr_gain(a_n, q_pos, q_vel, r) -> np.ndarray:
    """K (4x8) = R^-1 B' P minimising the integral of e' Q e + dv' R dv on the hover
    linearisation, Q = diag(q_pos, q_vel), R = diag(r), P from the continuous algebraic Riccati
    equation A'P + PA - PBR^-1B'P + Q = 0 (``scipy.linalg.solve_continuous_are``)."""
    A, B = hover_linearisation(a_n)
    Q = np.diag(np.concatenate([np.broadcast_to(np.asarray(q_pos, float), (4,)),
                                np.broadcast_to(np.asarray(q_vel, float), (4,))]))
    R = np.diag(np.broadcast_to(np.asarray(r, float), (4,)))
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


__all__ = ["hover_linearisation", "lqr_gain"]
