"""Open loop: a rotor-speed program, no feedback (``[controller] kind = "openloop"``).

Rotor i is commanded w_i(t) = base_i + amplitude_i sin(omega_i t + phase_i) [rad/s], held over
each control period like any controller's command; the rotor limits and the plant act on it as on
any command. For checks of the plant against analytic answers and against other simulators
(docs/plant.md). The command is turned into the virtual input the driver expects by eq. 5 with
the controller's b, d (the plant inverts it back: w^2 to round-off) and v1 = cos(phi) cos(theta) u1.
Time is the controller's one state (t_dot = 1, exact under RK4).
"""

from __future__ import annotations

import math

from numba import njit

from ..layout import DY, Y, controller_layout, get, par, put
from ..plant import _CPHI, _CTH, P_B, P_D, P_L, alloc
from .defaults import after_sample, after_step, estimate, record, status  # noqa: F401
from .defaults import results as _results

NAME = "openloop"
LAYOUT = controller_layout(
    NAME,
    params=[
        ("base", 4, "rad/s", "rotor speeds' mean"),
        ("amplitude", 4, "rad/s", "sine amplitudes"),
        ("omega", 4, "rad/s", "sine angular frequencies"),
        ("phase", 4, "rad", "sine phases"),
    ],
    states=[("clock", 1, "s", "time")],
)
PAR, ST, SCR, REC = LAYOUT.params, LAYOUT.states, LAYOUT.scratch, LAYOUT.record
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_BASE, P_AMP, P_OMEGA, P_PHASE = PAR["base"], PAR["amplitude"], PAR["omega"], PAR["phase"]
Y_CLOCK = ST["clock"]
GAINS: dict[str, int] = {}  # nothing to tune

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def speed(B, ln, i, t):
    """Rotor i's commanded speed at time t."""
    return par(B, P_BASE + i, ln) + par(B, P_AMP + i, ln) * math.sin(
        par(B, P_OMEGA + i, ln) * t + par(B, P_PHASE + i, ln))


@njit(**_INL)
def command(B, ln, qd, qd1, qd2):
    t = get(B, Y + Y_CLOCK, ln)
    w0 = speed(B, ln, 0, t)
    w1 = speed(B, ln, 1, t)
    w2 = speed(B, ln, 2, t)
    w3 = speed(B, ln, 3, t)
    u0, u1, u2, u3 = alloc(w0 * abs(w0), w1 * abs(w1), w2 * abs(w2), w3 * abs(w3),
                           par(B, P_B, ln), par(B, P_D, ln), par(B, P_L, ln))
    return u0 * (get(B, _CPHI, ln) * get(B, _CTH, ln)), u1, u2, u3


@njit(**_INL)
def deriv(B, ln, qd, qd1, qd2):
    put(B, DY + Y_CLOCK, ln, 1.0)


@njit(**_INL)
def reset(B, ln):
    put(B, Y + Y_CLOCK, ln, 0.0)


@njit(**_INL)
def init(B, ln):
    reset(B, ln)


def fill(P, sc) -> None:
    g = sc.openloop
    P[..., PAR.slice("base")] = g.base_rad_s
    P[..., PAR.slice("amplitude")] = g.amplitude_rad_s
    P[..., PAR.slice("omega")] = g.omega_rad_s
    P[..., PAR.slice("phase")] = g.phase_rad


def results(y, r, p) -> dict:
    return _results(y, r, p)
