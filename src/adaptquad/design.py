"""Controller design functions that do not fly anything (gains from models).

:func:`lqr_gain`: the LQR gain of the hover linearisation of eq. 6 (docs/controllers.md).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are


def hover_linearisation(a_n) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x_dot = A x + B dv about hover, x = [z, phi, theta, psi, z_dot, p, q, r].

    Eq. 6 at phi = theta = 0, zero rates, v1 = cos(phi) cos(theta) u1 = m g + dv1: the velocity
    rows are q_ddot = dv / a_n (the Coriolis and gyroscopic terms are second order), so
    A = [[0, I4], [0, 0]], B = [[0], [diag(1 / a_n)]].

    Parameters
    ----------
    a_n : array_like, shape (4,)
        The model a = [m, Ixx, Iyy, Izz] [kg, kg m^2] (the LQR controller uses its nominal
        model, the scenario's initial estimates).

    Returns
    -------
    A : numpy.ndarray, shape (8, 8)
        The state matrix.
    B : numpy.ndarray, shape (8, 4)
        The input matrix of dv = [thrust beyond m g [N], roll, pitch, yaw torques [N m]].

    Examples
    --------
    >>> from adaptquad.design import hover_linearisation
    >>> A, B = hover_linearisation([0.65, 0.0075, 0.0075, 0.013])  # Table 1
    >>> A.shape, B.shape, float(A[0, 4]), B[4:].diagonal().round(2).tolist()
    ((8, 8), (8, 4), 1.0, [1.54, 133.33, 133.33, 76.92])
    """
    a = np.asarray(a_n, dtype=float)
    A = np.zeros((8, 8))
    A[0:4, 4:8] = np.eye(4)
    B = np.zeros((8, 4))
    B[4:8, 0:4] = np.diag(1.0 / a)
    return A, B


def lqr_gain(a_n, q_pos, q_vel, r) -> np.ndarray:
    """The LQR gain of the hover linearisation (the ``lqr`` baseline, docs/controllers.md).

    K = R^-1 B' P minimises the integral of e' Q e + dv' R dv on :func:`hover_linearisation`,
    Q = diag(q_pos, q_vel), R = diag(r), P from the continuous algebraic Riccati equation
    A'P + PA - PBR^-1B'P + Q = 0 (``scipy.linalg.solve_continuous_are``); the control is
    dv = -K e.

    Parameters
    ----------
    a_n : array_like, shape (4,)
        The model a = [m, Ixx, Iyy, Izz] [kg, kg m^2].
    q_pos : float or array_like, shape (4,)
        Weights of the output errors z, phi, theta, psi [1/m^2, 1/rad^2] (one for all or one
        each; the ``lqr.q_pos`` gains).
    q_vel : float or array_like, shape (4,)
        Weights of their rates [s^2/m^2, s^2/rad^2].
    r : float or array_like, shape (4,)
        Weights of the inputs dv [1/N^2, 1/(N m)^2].

    Returns
    -------
    numpy.ndarray, shape (4, 8)
        K, one row per input, columns in the state order of :func:`hover_linearisation`.

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.design import hover_linearisation, lqr_gain
    >>> a = [0.65, 0.0075, 0.0075, 0.013]
    >>> K = lqr_gain(a, 1.0, 0.1, 0.01)
    >>> K.shape, round(float(K[0, 0]), 6)  # decoupled: the position gain is sqrt(q_pos / r)
    ((4, 8), 10.0)
    >>> A, B = hover_linearisation(a)
    >>> bool(np.linalg.eigvals(A - B @ K).real.max() < 0)  # the closed loop is stable
    True
    """
    A, B = hover_linearisation(a_n)
    Q = np.diag(np.concatenate([np.broadcast_to(np.asarray(q_pos, float), (4,)),
                                np.broadcast_to(np.asarray(q_vel, float), (4,))]))
    R = np.diag(np.broadcast_to(np.asarray(r, float), (4,)))
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


__all__ = ["hover_linearisation", "lqr_gain"]
