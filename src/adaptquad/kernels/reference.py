"""The reference: desired outputs q_d = [z_d, phi_d, theta_d, psi_d] and their first two time
derivatives, per output q_d = offset + amplitude sin(omega t + phase) (a constant when the
amplitude is 0)."""

from __future__ import annotations

import math

from numba import njit

from .layout import get, par, part_layout, put

PAR, _, SCR, _, REC = part_layout(
    "reference",
    params=[
        ("offset", 4, "m, rad", "q_d offset"),
        ("amplitude", 4, "m, rad", "q_d amplitude (0: constant)"),
        ("omega", 4, "rad/s", "angular frequency"),
        ("phase", 4, "rad", "phase"),
    ],
    scratch=[
        ("sin", 4, "", "sin(omega t + phase) at the stage time"),
        ("cos", 4, "", "cos(omega t + phase) at the stage time"),
        ("qd", 4, "m, rad", "q_d at the last control sample"),
        ("qd_dot", 4, "m/s, rad/s", "q_d_dot at the last control sample"),
    ],
    record=[
        ("qd", 4, "m, rad", "desired outputs q_d"),
        ("qd_dot", 4, "m/s, rad/s", "their rates"),
    ],
)
P_REF_OFF, P_REF_AMP = PAR["offset"], PAR["amplitude"]
P_REF_OMEGA, P_REF_PHASE = PAR["omega"], PAR["phase"]
_SN, _CS, _QD, _QD1 = SCR["sin"], SCR["cos"], SCR["qd"], SCR["qd_dot"]
R_QD, R_QD_DOT = REC["qd"], REC["qd_dot"]

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}

# no states of its own (a reference variant, :mod:`.tracking`, declares them from its EXT0)
EXT0 = 0
N_EXT = 0


@njit(**_INL)
def active(B, ln):
    """Whether any output's reference moves (its sines are then evaluated at every stage)."""
    on = False
    for i in range(4):
        on = on or par(B, P_REF_AMP + i, ln) != 0.0
    return on


@njit(**_INL)
def sample(B, ln):
    """At a control sample: nothing (the outputs' reference has no outer loop)."""


@njit(**_INL)
def deriv(B, ln):
    """No states."""


@njit(**_INL)
def reset(B, ln):
    """No states."""


@njit(**_INL)
def init(B, ln):
    """No states."""


@njit(**_INL)
def trig_ch(B, ln, i, t):
    """(sin, cos) of output i's argument omega t + phase (0, 0 when its amplitude is 0)."""
    if par(B, P_REF_AMP + i, ln) == 0.0:
        return 0.0, 0.0
    arg = par(B, P_REF_OMEGA + i, ln) * t + par(B, P_REF_PHASE + i, ln)
    return math.sin(arg), math.cos(arg)


@njit(**_INL)
def trig(B, ln, t):
    """libm sin / cos of the four arguments at time t (scalar: libm does not vectorise)."""
    for i in range(4):
        sn, cs = trig_ch(B, ln, i, t)
        put(B, _SN + i, ln, sn)
        put(B, _CS + i, ln, cs)


@njit(**_INL)
def desired_ch(B, ln, i):
    """(q_d, q_d_dot, q_d_ddot) of output i at the time of the last ``trig``."""
    amp = par(B, P_REF_AMP + i, ln)
    off = par(B, P_REF_OFF + i, ln)
    w = par(B, P_REF_OMEGA + i, ln)
    sn = get(B, _SN + i, ln)
    cs = get(B, _CS + i, ln)
    qd_s = off + amp * sn
    qd1_s = amp * w * cs
    qd2_s = -amp * w * w * sn
    z = amp == 0.0
    qd = off if z else qd_s
    qd1 = 0.0 if z else qd1_s
    qd2 = 0.0 if z else qd2_s
    return qd, qd1, qd2


@njit(**_INL)
def desired(B, ln):
    """((q_d), (q_d_dot), (q_d_ddot)) of the four outputs, each a 4-tuple."""
    a0, b0, c0 = desired_ch(B, ln, 0)
    a1, b1, c1 = desired_ch(B, ln, 1)
    a2, b2, c2 = desired_ch(B, ln, 2)
    a3, b3, c3 = desired_ch(B, ln, 3)
    return (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3)


@njit(**_INL)
def hold(B, ln, qd, qd1):
    """Keep the sample's q_d, q_d_dot for the record."""
    for i in range(4):
        put(B, _QD + i, ln, qd[i])
        put(B, _QD1 + i, ln, qd1[i])


@njit(**_INL)
def record(B, ln, row):
    for i in range(4):
        row[R_QD + i] = get(B, _QD + i, ln)
        row[R_QD_DOT + i] = get(B, _QD1 + i, ln)
