"""A controller of one's own for plot_custom_controller.py: PD on the nominal model.

Per output i of q = [z, phi, theta, psi]:  alpha_i = q_d_ddot_i - kp_i e_i - kd_i e_dot_i,
e = q - q_d, then the nominal inversion of eq. 6 (``plant.invert_nominal``): the computed
torque that gives q_ddot = alpha on the nominal model a_n = the scenario's initial estimates.
No states of its own, so the default hooks (docs/controllers.md, "Adding a controller").
"""

from numba import njit

from adaptquad.kernels.controllers.defaults import (  # noqa: F401  (the hooks it does not need)
    after_sample,
    after_step,
    deriv,
    estimate,
    init,
    record,
    reset,
    results,
    status,
)
from adaptquad.kernels.layout import Y, controller_layout, get, par
from adaptquad.kernels.plant import invert_nominal

NAME = "pd_nominal"
LAYOUT = controller_layout(NAME, params=[("kp", 4, "1/s^2", "stiffness per output"),
                                         ("kd", 4, "1/s", "damping per output")])
PAR = LAYOUT.params
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_KP, P_KD = PAR["kp"], PAR["kd"]
GAINS = {"kp": P_KP, "kd": P_KD}  # tunable gain -> the first of its four parameter columns


@njit(inline="always")
def _alpha(B, ln, i, qd, qd1, qd2):
    """Acceleration command of output i (state rows Y: x, y, z, phi, theta, psi, then rates)."""
    e = get(B, Y + 2 + i, ln) - qd[i]
    e_dot = get(B, Y + 8 + i, ln) - qd1[i]
    return qd2[i] - par(B, P_KP + i, ln) * e - par(B, P_KD + i, ln) * e_dot


@njit(inline="always")
def command(B, ln, qd, qd1, qd2):
    return invert_nominal(B, ln, _alpha(B, ln, 0, qd, qd1, qd2), _alpha(B, ln, 1, qd, qd1, qd2),
                          _alpha(B, ln, 2, qd, qd1, qd2), _alpha(B, ln, 3, qd, qd1, qd2))


def fill(P, sc):
    """Default gains: double poles at -2 rad/s on z and psi, -6 rad/s on phi and theta."""
    w = [2.0, 6.0, 6.0, 2.0]
    P[..., PAR.slice("kp")] = [x * x for x in w]
    P[..., PAR.slice("kd")] = [2.0 * x for x in w]
