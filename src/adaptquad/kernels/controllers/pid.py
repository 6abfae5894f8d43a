"""Cascaded PID on altitude and attitude, with a filtered derivative and integrator anti-windup.

Per output i of q = [z, phi, theta, psi] (docs/controllers.md):
    rate set point      r_i = q_d_dot_i + ko_i (q_d_i - q_i)
    rate error          eps_i = r_i - q_dot_i
    integrator          I_i_dot = eps_i (held while a rotor saturates, ``antiwindup = "freeze"``)
    filtered derivative f_i_dot = (eps_i - f_i) / tau_d,  D_i = (eps_i - f_i) / tau_d
                        (f_i = eps_i at the first sample: no derivative kick)
    acceleration        alpha_i = q_d_ddot_i + kp_i eps_i + ki_i I_i + kd_i D_i
and the nominal inversion of eq. 6 (a_n the nominal model, Jr Omega_r measured):
    v = [m_n (g + alpha_0),
         Ixx_n alpha_1 - q r (Iyy_n - Izz_n) + Jr Omega_r q,
         Iyy_n alpha_2 - r p (Izz_n - Ixx_n) - Jr Omega_r p,
         Izz_n alpha_3 - p q (Ixx_n - Iyy_n)].
"""

from __future__ import annotations

from numba import njit

from ..layout import DY, YT, Y, controller_layout, get, par, put
from ..plant import P_LIMITS_ON, invert_nominal
from .defaults import after_step, estimate, status  # noqa: F401
from .defaults import results as _results

NAME = "pid"
LAYOUT = controller_layout(
    NAME,
    params=[
        ("ko", 4, "1/s", "outer (position / angle) gains"),
        ("kp", 4, "1/s", "rate-loop proportional gains"),
        ("ki", 4, "1/s^2", "rate-loop integral gains"),
        ("kd", 4, "-", "rate-loop derivative gains"),
        ("tau_d", 1, "s", "derivative filter time constant"),
        ("antiwindup", 1, "0, 1", "none, freeze the integrators while saturated"),
    ],
    states=[
        ("integral", 4, "m, rad", "integrals of the rate errors"),
        ("filter", 4, "m/s, rad/s", "derivative filter states"),
    ],
    scratch=[
        ("frozen", 1, "bool", "integrators held over this control period"),
        ("started", 1, "bool", "the filter has been set at the first sample"),
        ("eps", 4, "m/s, rad/s", "rate errors at the last sample"),
    ],
    record=[("eps", 4, "m/s, rad/s", "rate errors r - q_dot")],
)
PAR, ST, SCR, REC = LAYOUT.params, LAYOUT.states, LAYOUT.scratch, LAYOUT.record
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_KO, P_KP, P_KI, P_KD = PAR["ko"], PAR["kp"], PAR["ki"], PAR["kd"]
P_TAU, P_AW = PAR["tau_d"], PAR["antiwindup"]
Y_INT, Y_FILT = ST["integral"], ST["filter"]
_FROZ, _STARTED, _EPS = SCR["frozen"], SCR["started"], SCR["eps"]
R_EPS = REC["eps"]

AW_NONE = 0.0
AW_FREEZE = 1.0
ANTIWINDUP = {"none": AW_NONE, "freeze": AW_FREEZE}
GAINS = {"ko": P_KO, "kp": P_KP, "ki": P_KI, "kd": P_KD}

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _eps(B, ln, base, i, q, q1):
    """Rate error of output i in the state at rows ``base``; q, q1: its desired value and
    rate."""
    r = q1 + par(B, P_KO + i, ln) * (q - get(B, base + 2 + i, ln))
    return r - get(B, base + 8 + i, ln)


@njit(**_INL)
def _start_filter(B, ln, i, q, q1, start):
    """f(0) = eps(0): no derivative kick (the stage input YT equals Y here). (Both loaded,
    then a select: a load under a condition kept the lane loop scalar.)"""
    e = _eps(B, ln, Y, i, q, q1)
    held = get(B, Y + Y_FILT + i, ln)
    f = e if start else held
    put(B, Y + Y_FILT + i, ln, f)
    put(B, YT + Y_FILT + i, ln, f)


@njit(**_INL)
def _alpha(B, ln, i, q, q1, q2, tau):
    """Acceleration command of output i at the sample (keeps eps for the record)."""
    e = _eps(B, ln, Y, i, q, q1)
    put(B, _EPS + i, ln, e)
    dd = (e - get(B, Y + Y_FILT + i, ln)) / tau
    return (q2 + par(B, P_KP + i, ln) * e + par(B, P_KI + i, ln) * get(B, Y + Y_INT + i, ln)
            + par(B, P_KD + i, ln) * dd)


@njit(**_INL)
def command(B, ln, qd, qd1, qd2):
    # (the tuples indexed here, by constants: indexed one inlined call further down, numba's
    # getitem was still a call when LLVM's vectoriser ran, and the lane loop stayed scalar)
    start = get(B, _STARTED, ln) == 0.0
    _start_filter(B, ln, 0, qd[0], qd1[0], start)
    _start_filter(B, ln, 1, qd[1], qd1[1], start)
    _start_filter(B, ln, 2, qd[2], qd1[2], start)
    _start_filter(B, ln, 3, qd[3], qd1[3], start)
    put(B, _STARTED, ln, 1.0)
    tau = par(B, P_TAU, ln)
    return invert_nominal(B, ln, _alpha(B, ln, 0, qd[0], qd1[0], qd2[0], tau),
                          _alpha(B, ln, 1, qd[1], qd1[1], qd2[1], tau),
                          _alpha(B, ln, 2, qd[2], qd1[2], qd2[2], tau),
                          _alpha(B, ln, 3, qd[3], qd1[3], qd2[3], tau))


@njit(**_INL)
def after_sample(B, ln, sat):
    frozen = (par(B, P_AW, ln) == AW_FREEZE) & sat & (par(B, P_LIMITS_ON, ln) != 0.0)
    put(B, _FROZ, ln, 1.0 if frozen else 0.0)


@njit(**_INL)
def deriv(B, ln, qd, qd1, qd2):
    tau = par(B, P_TAU, ln)
    frozen = get(B, _FROZ, ln) != 0.0
    for i in range(4):
        e = _eps(B, ln, YT, i, qd[i], qd1[i])
        put(B, DY + Y_INT + i, ln, 0.0 if frozen else e)
        put(B, DY + Y_FILT + i, ln, (e - get(B, YT + Y_FILT + i, ln)) / tau)





@njit(**_INL)
def reset(B, ln):
    for i in range(4):
        put(B, Y + Y_INT + i, ln, 0.0)
        put(B, Y + Y_FILT + i, ln, 0.0)
    put(B, _FROZ, ln, 0.0)
    put(B, _STARTED, ln, 0.0)


@njit(**_INL)
def init(B, ln):
    reset(B, ln)
    for i in range(4):
        put(B, _EPS + i, ln, 0.0)


@njit(**_INL)
def record(B, ln, row):
    for i in range(4):
        row[R_EPS + i] = get(B, _EPS + i, ln)


def fill(P, sc) -> None:
    g = sc.pid
    for name in ("ko", "kp", "ki", "kd"):
        P[..., PAR.slice(name)] = getattr(g, name)
    P[..., P_TAU] = g.tau_d
    P[..., P_AW] = ANTIWINDUP[g.antiwindup]


def results(y, r, p) -> dict:
    return _results(y, r, p, integral=y[:, ST.slice("integral")].copy(),
                    rate_error=r[:, REC.slice("eps")].copy())
