"""The paper's adaptive controller (eqs. 9-25, corrected by errata 1-3, 15).

e = q - q_d, s = e_dot + Lambda e (errata 1), q_r_dot = q_d_dot - Lambda e,
q_r_ddot = q_d_ddot - Lambda e_dot;
    v = Y(q, q_dot, q_r_dot, q_r_ddot) a_hat + C_gyro q_r_dot - D_hat - K_D s      (eq. 21)
with v1 = cos(phi) cos(theta) u1 (errata 2), C_gyro = -Jr Omega_r S(e3) (errata 3), and the
adaptive laws a_hat_dot = -Gamma1 Y' s (eq. 23), D_hat_dot = Gamma2 s (eq. 24), which make
V = 1/2 (s'H s + a~' Gamma1^-1 a~ + D~' Gamma2^-1 D~) (eq. 13) non-increasing.
Anti-windup: the estimates freeze while a rotor is saturated (``freeze``), and / or stay in a box
by projection (``projection``). With adaptation off a_hat and D_hat hold their initial values.
"""

from __future__ import annotations

from numba import njit

from ..layout import DY, ST_ESTIMATE, ST_OK, YT, Y, controller_layout, fmax, fmin, get, par, put
from ..plant import _AT, _JRON, P_G, P_LIMITS_ON, P_NOMINAL

NAME = "adaptive"
LAYOUT = controller_layout(
    NAME,
    params=[
        ("a_hat0", 4, "kg, kg m^2", "initial estimates a_hat(0)"),
        ("d_hat0", 4, "m/s^2 kg, N m", "initial D_hat(0)"),
        ("lambda", 4, "1/s", "Lambda (diagonal)"),
        ("gamma1", 4, "-", "Gamma1, adaptation gains of a_hat (eq. 23)"),
        ("k_d", 4, "N s/m, N m s", "K_D (diagonal)"),
        ("gamma2", 4, "-", "Gamma2, adaptation gains of D_hat (eq. 24)"),
        ("adapt_on", 1, "bool", "0: a_hat, D_hat held at their initial values"),
        ("antiwindup", 1, "0..3", "none, freeze, projection, both"),
        ("proj_lo", 4, "kg, kg m^2", "projection box, lower"),
        ("proj_hi", 4, "kg, kg m^2", "projection box, upper"),
        ("max_est", 1, "-", "|a_hat_i| > max_est |a_n,i|: wound up (diverged)"),
    ],
    states=[
        ("a_hat", 4, "kg, kg m^2", "estimates of [m, Ixx, Iyy, Izz] (eq. 23)"),
        ("d_hat", 4, "N, N m", "D_hat, constant-bias estimate (eq. 24)"),
    ],
    scratch=[
        ("frozen", 1, "bool", "estimates held over this control period"),
        ("s", 4, "m/s, rad/s", "s at the last sample"),
    ],
    record=[
        ("s", 4, "m/s, rad/s", "s = e_dot + Lambda e"),
        ("V", 1, "J", "Lyapunov function of eq. 13 (D = 0)"),
    ],
)
PAR, ST, SCR, REC = LAYOUT.params, LAYOUT.states, LAYOUT.scratch, LAYOUT.record
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_AHAT0, P_DHAT0 = PAR["a_hat0"], PAR["d_hat0"]
P_LAMBDA, P_GAMMA1, P_KD, P_GAMMA2 = PAR["lambda"], PAR["gamma1"], PAR["k_d"], PAR["gamma2"]
P_ADAPT_ON, P_AW_MODE = PAR["adapt_on"], PAR["antiwindup"]
P_PROJ_LO, P_PROJ_HI, P_MAX_EST = PAR["proj_lo"], PAR["proj_hi"], PAR["max_est"]
Y_AHAT, Y_DHAT = ST["a_hat"], ST["d_hat"]
_FROZ, _S = SCR["frozen"], SCR["s"]
R_S, R_V = REC["s"], REC["V"]

# anti-windup modes
AW_NONE = 0.0
AW_FREEZE = 1.0
AW_PROJECTION = 2.0
AW_BOTH = 3.0
ANTIWINDUP = {"none": AW_NONE, "freeze": AW_FREEZE, "projection": AW_PROJECTION,
              "both": AW_BOTH}
# tunable gains: name -> parameter column of the first of 4 channels
GAINS = {"lambda": P_LAMBDA, "gamma1": P_GAMMA1, "k_d": P_KD, "gamma2": P_GAMMA2}

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _track(B, ln, base, qd, qd1, qd2):
    """(s, q_r_dot, q_r_ddot) of the state at rows ``base`` (Y or YT), 4-tuples each."""
    e0 = get(B, base + 2, ln) - qd[0]
    e1 = get(B, base + 3, ln) - qd[1]
    e2 = get(B, base + 4, ln) - qd[2]
    e3 = get(B, base + 5, ln) - qd[3]
    ed0 = get(B, base + 8, ln) - qd1[0]
    ed1 = get(B, base + 9, ln) - qd1[1]
    ed2 = get(B, base + 10, ln) - qd1[2]
    ed3 = get(B, base + 11, ln) - qd1[3]
    l0 = par(B, P_LAMBDA, ln)
    l1 = par(B, P_LAMBDA + 1, ln)
    l2 = par(B, P_LAMBDA + 2, ln)
    l3 = par(B, P_LAMBDA + 3, ln)
    return ((ed0 + l0 * e0, ed1 + l1 * e1, ed2 + l2 * e2, ed3 + l3 * e3),
            (qd1[0] - l0 * e0, qd1[1] - l1 * e1, qd1[2] - l2 * e2, qd1[3] - l3 * e3),
            (qd2[0] - l0 * ed0, qd2[1] - l1 * ed1, qd2[2] - l2 * ed2, qd2[3] - l3 * ed3))


@njit(**_INL)
def command(B, ln, qd, qd1, qd2):
    """v = Y a_hat + C_gyro q_r_dot - D_hat - K_D s (eq. 21) at the sample's state."""
    s, qr1, qr2 = _track(B, ln, Y, qd, qd1, qd2)
    pr = qr1[1]
    qrr = qr1[2]
    rr = qr1[3]
    g = par(B, P_G, ln)
    jro = get(B, _JRON, ln)
    p = get(B, Y + 9, ln)
    q = get(B, Y + 10, ln)
    r = get(B, Y + 11, ln)
    m = get(B, Y + Y_AHAT, ln)
    ixx = get(B, Y + Y_AHAT + 1, ln)
    iyy = get(B, Y + Y_AHAT + 2, ln)
    izz = get(B, Y + Y_AHAT + 3, ln)
    ya0 = m * (qr2[0] + g)
    ya1 = ixx * qr2[1] + izz * qrr * r - iyy * rr * q
    ya2 = iyy * qr2[2] + ixx * rr * p - izz * pr * r
    ya3 = izz * qr2[3] + iyy * pr * q - ixx * qrr * p
    v0 = ya0 - get(B, Y + Y_DHAT, ln) - par(B, P_KD, ln) * s[0]
    v1 = ya1 + jro * qrr - get(B, Y + Y_DHAT + 1, ln) - par(B, P_KD + 1, ln) * s[1]
    v2 = ya2 - jro * pr - get(B, Y + Y_DHAT + 2, ln) - par(B, P_KD + 2, ln) * s[2]
    v3 = ya3 - get(B, Y + Y_DHAT + 3, ln) - par(B, P_KD + 3, ln) * s[3]
    for i in range(4):
        put(B, _S + i, ln, s[i])
    return v0, v1, v2, v3


@njit(**_INL)
def after_sample(B, ln, sat):
    """Freeze the estimates over this hold when adaptation is off, or with the ``freeze``
    anti-windup while a rotor is saturated."""
    aw = par(B, P_AW_MODE, ln)
    freeze_mode = (aw == AW_FREEZE) | (aw == AW_BOTH)
    adapt_on = par(B, P_ADAPT_ON, ln) != 0.0
    limits_on = par(B, P_LIMITS_ON, ln) != 0.0
    frozen = (not adapt_on) | (freeze_mode & sat & limits_on)
    put(B, _FROZ, ln, 1.0 if frozen else 0.0)


@njit(**_INL)
def _proj_ch(B, ln, i, ah, da, pm):
    """Parameter projection of one estimate rate (no motion outwards at the walls)."""
    out = ((ah <= par(B, P_PROJ_LO + i, ln)) & (da < 0.0)) | (
        (ah >= par(B, P_PROJ_HI + i, ln)) & (da > 0.0))
    return 0.0 if (pm & out) else da


@njit(**_INL)
def deriv(B, ln, qd, qd1, qd2):
    """a_hat_dot = -Gamma1 Y' s (eq. 23), D_hat_dot = Gamma2 s (eq. 24) at the stage input."""
    s, qr1, qr2 = _track(B, ln, YT, qd, qd1, qd2)
    s0, s1, s2, s3 = s
    pr = qr1[1]
    qrr = qr1[2]
    rr = qr1[3]
    g = par(B, P_G, ln)
    p = get(B, YT + 9, ln)
    q = get(B, YT + 10, ln)
    r = get(B, YT + 11, ln)
    yts0 = (qr2[0] + g) * s0
    yts1 = qr2[1] * s1 + rr * p * s2 - qrr * p * s3
    yts2 = -rr * q * s1 + qr2[2] * s2 + pr * q * s3
    yts3 = qrr * r * s1 - pr * r * s2 + qr2[3] * s3
    aw = par(B, P_AW_MODE, ln)
    pm = (aw == AW_PROJECTION) | (aw == AW_BOTH)
    da0 = _proj_ch(B, ln, 0, get(B, YT + Y_AHAT, ln), -par(B, P_GAMMA1, ln) * yts0, pm)
    da1 = _proj_ch(B, ln, 1, get(B, YT + Y_AHAT + 1, ln), -par(B, P_GAMMA1 + 1, ln) * yts1, pm)
    da2 = _proj_ch(B, ln, 2, get(B, YT + Y_AHAT + 2, ln), -par(B, P_GAMMA1 + 2, ln) * yts2, pm)
    da3 = _proj_ch(B, ln, 3, get(B, YT + Y_AHAT + 3, ln), -par(B, P_GAMMA1 + 3, ln) * yts3, pm)
    db0 = par(B, P_GAMMA2, ln) * s0
    db1 = par(B, P_GAMMA2 + 1, ln) * s1
    db2 = par(B, P_GAMMA2 + 2, ln) * s2
    db3 = par(B, P_GAMMA2 + 3, ln) * s3
    if get(B, _FROZ, ln) != 0.0:
        da0 = 0.0
        da1 = 0.0
        da2 = 0.0
        da3 = 0.0
        db0 = 0.0
        db1 = 0.0
        db2 = 0.0
        db3 = 0.0
    put(B, DY + Y_AHAT, ln, da0)
    put(B, DY + Y_AHAT + 1, ln, da1)
    put(B, DY + Y_AHAT + 2, ln, da2)
    put(B, DY + Y_AHAT + 3, ln, da3)
    put(B, DY + Y_DHAT, ln, db0)
    put(B, DY + Y_DHAT + 1, ln, db1)
    put(B, DY + Y_DHAT + 2, ln, db2)
    put(B, DY + Y_DHAT + 3, ln, db3)


@njit(**_INL)
def after_step(B, ln):
    """Projection: clamp a_hat into its box (anti-windup ``projection``, ``both``)."""
    aw = par(B, P_AW_MODE, ln)
    pm = (aw == AW_PROJECTION) | (aw == AW_BOTH)
    for i in range(4):
        ya = get(B, Y + Y_AHAT + i, ln)
        yc = fmin(fmax(ya, par(B, P_PROJ_LO + i, ln)), par(B, P_PROJ_HI + i, ln))
        put(B, Y + Y_AHAT + i, ln, yc if pm else ya)


@njit(**_INL)
def status(B, ln):
    """ST_ESTIMATE when an estimate wound up beyond max_est times its nominal value."""
    max_est = par(B, P_MAX_EST, ln)
    bad = False
    for i in range(4):
        bad = bad | (abs(get(B, Y + Y_AHAT + i, ln)) > max_est * abs(par(B, P_NOMINAL + i, ln)))
    return ST_ESTIMATE if bad else ST_OK


@njit(**_INL)
def estimate(B, ln, base):
    """The live estimate of a = [m, Ixx, Iyy, Izz] in the state at rows ``base``."""
    return (get(B, base + Y_AHAT, ln), get(B, base + Y_AHAT + 1, ln),
            get(B, base + Y_AHAT + 2, ln), get(B, base + Y_AHAT + 3, ln))


@njit(**_INL)
def reset(B, ln):
    for i in range(4):
        put(B, Y + Y_AHAT + i, ln, par(B, P_AHAT0 + i, ln))
        put(B, Y + Y_DHAT + i, ln, par(B, P_DHAT0 + i, ln))
    put(B, _FROZ, ln, 0.0 if par(B, P_ADAPT_ON, ln) != 0.0 else 1.0)


@njit(**_INL)
def init(B, ln):
    reset(B, ln)
    for i in range(4):
        put(B, _S + i, ln, 0.0)


@njit(**_INL)
def record(B, ln, row):
    """s, and V of eq. 13 with D = 0: s'Hs + a~' Gamma1^-1 a~ + D_hat' Gamma2^-1 D_hat."""
    vl = 0.0
    for i in range(4):
        a_true = get(B, _AT + i, ln)
        s = get(B, _S + i, ln)
        row[R_S + i] = s
        at = get(B, Y + Y_AHAT + i, ln) - a_true
        vl += a_true * s * s + at * at / par(B, P_GAMMA1 + i, ln)
        g2 = par(B, P_GAMMA2 + i, ln)
        if g2 > 0.0:
            dh = get(B, Y + Y_DHAT + i, ln)
            vl += dh * dh / g2
    row[R_V] = 0.5 * vl


# ------------------------------------------------------------------------------------------------
# Python side
# ------------------------------------------------------------------------------------------------
def fill(P, sc) -> None:
    """This controller's parameter columns of row(s) ``P`` from scenario ``sc``."""
    ahat0 = sc.initial_estimates
    g = sc.gains
    ad = sc.adaptation
    P[..., PAR.slice("a_hat0")] = ahat0
    P[..., PAR.slice("d_hat0")] = 0.0
    P[..., PAR.slice("lambda")] = g.lambda_
    P[..., PAR.slice("gamma1")] = g.gamma1
    P[..., PAR.slice("k_d")] = g.k_d
    P[..., PAR.slice("gamma2")] = g.gamma2
    P[..., P_ADAPT_ON] = 1.0 if ad.enabled else 0.0
    P[..., P_AW_MODE] = ANTIWINDUP[ad.antiwindup]
    P[..., PAR.slice("proj_lo")] = ad.projection_lo * ahat0
    P[..., PAR.slice("proj_hi")] = ad.projection_hi * ahat0
    P[..., P_MAX_EST] = sc.limits.max_estimate_factor


def results(y, r, p) -> dict:
    """Named arrays of this controller for :class:`adaptquad.simulate.SimResult`, from the
    recorded state ``y`` (n, N_Y), the record rows ``r`` (n, N_R) and the parameter row ``p``."""
    return {"estimates": y[:, ST.slice("a_hat")].copy(),
            "dhat_bias": y[:, ST.slice("d_hat")].copy(),
            "s": r[:, REC.slice("s")].copy(),
            "lyapunov": r[:, R_V].copy()}
