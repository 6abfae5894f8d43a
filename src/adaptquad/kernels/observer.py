"""The nonlinear disturbance observer (eqs. 45-49, errata 5, 6, 14) and the composite control
(eqs. 52-54).

The disturbance enters the velocity rows nu = [z_dot, p, q, r]; zeta(x) = Lv nu, chi_hat =
kappa + zeta, d_hat = C chi_hat and
    kappa_dot = (A - Lv C) kappa + A Lv nu - Lv (acc_model + C Lv nu)     (eq. 48, corrected)
with acc_model the model's eq. 6 right-hand side for the parameters of ``model``: 0 the nominal
a_n, 1 the controller's live estimate, 2 the true ones. Composite control: v <- v - diag(a_gamma)
d_hat, a_gamma chosen by ``gamma_model`` the same way.
"""

from __future__ import annotations

from numba import njit

from .disturbance import P_C  # the observer's output matrix is the exosystem's C
from .layout import DY, YT, Y, get, par, part_layout, put
from .plant import (
    _AT,
    _CPHI,
    _CTH,
    _IAT,
    _JRO,
    _JRON,
    _UA,
    P_G,
    P_NOMINAL,
    P_NOMINAL_INV,
    accel,
)

PAR, STATE, SCR, _, REC = part_layout(
    "observer",
    params=[
        ("on", 1, "bool", "observer on"),
        ("compensate", 1, "bool", "composite control u_c = u - gamma d_hat (eq. 54)"),
        ("model", 1, "0, 1, 2", "parameters in the observer's model: nominal, estimate, true"),
        ("gamma_model", 1, "0, 1, 2", "parameters in gamma (eq. 52): the same choices"),
        ("Lv", 32, "", "observer gain on nu, row-major 8x4 (zeta = Lv nu)"),
        ("A_LC", 64, "", "A - Lv C, row-major 8x8"),
        ("A_Lv", 32, "", "A Lv, 8x4"),
        ("C_Lv", 16, "", "C Lv, 4x4"),
    ],
    states=[("kappa", 8, "", "observer state (eq. 47)")],
    scratch=[("d_hat", 4, "m/s^2, rad/s^2", "disturbance estimate at the last sample")],
    record=[("d_hat", 4, "m/s^2, rad/s^2", "disturbance estimate d_hat")],
)
P_OBS_ON, P_OBS_COMP = PAR["on"], PAR["compensate"]
P_OBS_MODEL, P_GAMMA_MODEL = PAR["model"], PAR["gamma_model"]
P_LV, P_AMLC, P_ALV, P_CLV = PAR["Lv"], PAR["A_LC"], PAR["A_Lv"], PAR["C_Lv"]
Y_KAPPA = STATE["kappa"]
_DHAT = SCR["d_hat"]
R_DHAT = REC["d_hat"]

MODEL_NOMINAL = 0.0
MODEL_ESTIMATE = 1.0
MODEL_TRUE = 2.0

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _kappa_ch(B, ln, i, acc, vi, ka, kb):
    """Block-diagonal observer, output i: (kappa_2i_dot, kappa_2i+1_dot)."""
    j = 2 * i
    w = acc + par(B, P_CLV + 5 * i, ln) * vi
    dka = (par(B, P_AMLC + 9 * j, ln) * ka + par(B, P_AMLC + 9 * j + 1, ln) * kb
           + par(B, P_ALV + 4 * j + i, ln) * vi - par(B, P_LV + 4 * j + i, ln) * w)
    dkb = (par(B, P_AMLC + 9 * j + 8, ln) * ka + par(B, P_AMLC + 9 * j + 9, ln) * kb
           + par(B, P_ALV + 4 * j + 4 + i, ln) * vi
           - par(B, P_LV + 4 * j + 4 + i, ln) * w)
    return dka, dkb


@njit(**_INL)
def _dense_w(B, ln, i, acc, v0, v1, v2, v3):
    tot = acc
    tot += par(B, P_CLV + 4 * i, ln) * v0
    tot += par(B, P_CLV + 4 * i + 1, ln) * v1
    tot += par(B, P_CLV + 4 * i + 2, ln) * v2
    tot += par(B, P_CLV + 4 * i + 3, ln) * v3
    return tot


@njit(**_INL)
def _dense_kappa_row(B, ln, i, v0, v1, v2, v3, w0, w1, w2, w3):
    tot = 0.0
    for j in range(8):
        tot += par(B, P_AMLC + 8 * i + j, ln) * get(B, YT + Y_KAPPA + j, ln)
    tot += par(B, P_ALV + 4 * i, ln) * v0 - par(B, P_LV + 4 * i, ln) * w0
    tot += par(B, P_ALV + 4 * i + 1, ln) * v1 - par(B, P_LV + 4 * i + 1, ln) * w1
    tot += par(B, P_ALV + 4 * i + 2, ln) * v2 - par(B, P_LV + 4 * i + 2, ln) * w2
    tot += par(B, P_ALV + 4 * i + 3, ln) * v3 - par(B, P_LV + 4 * i + 3, ln) * w3
    return tot


@njit(**_INL)
def deriv(B, ln, est, dense, m1_used):
    """kappa_dot at the stage input (eq. 48); ``est`` = the controller's live estimate of a
    (4-tuple, used by model 1), ``m1_used``: some lane uses model 1 (else its four divisions
    are skipped); 0 with the observer off."""
    obs = par(B, P_OBS_ON, ln) != 0.0
    mode = par(B, P_OBS_MODEL, ln)
    m1 = mode == MODEL_ESTIMATE
    m2 = mode == MODEL_TRUE
    ah0, ah1, ah2, ah3 = est
    e_ia0 = 0.0
    e_ia1 = 0.0
    e_ia2 = 0.0
    e_ia3 = 0.0
    if m1_used:
        e_ia0 = 1.0 / ah0
        e_ia1 = 1.0 / ah1
        e_ia2 = 1.0 / ah2
        e_ia3 = 1.0 / ah3
    # every candidate loaded first: selects between values, not conditional loads (those keep
    # LLVM from vectorising the lane loop)
    at1, at2, at3 = get(B, _AT + 1, ln), get(B, _AT + 2, ln), get(B, _AT + 3, ln)
    n1, n2, n3 = par(B, P_NOMINAL + 1, ln), par(B, P_NOMINAL + 2, ln), par(B, P_NOMINAL + 3, ln)
    iat0, iat1 = get(B, _IAT, ln), get(B, _IAT + 1, ln)
    iat2, iat3 = get(B, _IAT + 2, ln), get(B, _IAT + 3, ln)
    in0, in1 = par(B, P_NOMINAL_INV, ln), par(B, P_NOMINAL_INV + 1, ln)
    in2, in3 = par(B, P_NOMINAL_INV + 2, ln), par(B, P_NOMINAL_INV + 3, ln)
    jro, jron = get(B, _JRO, ln), get(B, _JRON, ln)
    am1 = ah1 if m1 else (at1 if m2 else n1)
    am2 = ah2 if m1 else (at2 if m2 else n2)
    am3 = ah3 if m1 else (at3 if m2 else n3)
    iam0 = e_ia0 if m1 else (iat0 if m2 else in0)
    iam1 = e_ia1 if m1 else (iat1 if m2 else in1)
    iam2 = e_ia2 if m1 else (iat2 if m2 else in2)
    iam3 = e_ia3 if m1 else (iat3 if m2 else in3)
    jro_m = jro if m2 else jron  # the observer's model: the plant's own Jr only when "true"
    vz = get(B, YT + 8, ln)
    p = get(B, YT + 9, ln)
    q = get(B, YT + 10, ln)
    r = get(B, YT + 11, ln)
    w0, w1, w2, w3 = accel(par(B, P_G, ln), am1, am2, am3, iam0, iam1, iam2, iam3,
                           get(B, _CPHI, ln), get(B, _CTH, ln), get(B, _UA, ln),
                           get(B, _UA + 1, ln), get(B, _UA + 2, ln), get(B, _UA + 3, ln),
                           jro_m, p, q, r)
    if dense:
        wd0 = _dense_w(B, ln, 0, w0, vz, p, q, r)
        wd1 = _dense_w(B, ln, 1, w1, vz, p, q, r)
        wd2 = _dense_w(B, ln, 2, w2, vz, p, q, r)
        wd3 = _dense_w(B, ln, 3, w3, vz, p, q, r)
        dk0 = _dense_kappa_row(B, ln, 0, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk1 = _dense_kappa_row(B, ln, 1, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk2 = _dense_kappa_row(B, ln, 2, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk3 = _dense_kappa_row(B, ln, 3, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk4 = _dense_kappa_row(B, ln, 4, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk5 = _dense_kappa_row(B, ln, 5, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk6 = _dense_kappa_row(B, ln, 6, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk7 = _dense_kappa_row(B, ln, 7, vz, p, q, r, wd0, wd1, wd2, wd3)
    else:
        k = YT + Y_KAPPA
        dk0, dk1 = _kappa_ch(B, ln, 0, w0, vz, get(B, k, ln), get(B, k + 1, ln))
        dk2, dk3 = _kappa_ch(B, ln, 1, w1, p, get(B, k + 2, ln), get(B, k + 3, ln))
        dk4, dk5 = _kappa_ch(B, ln, 2, w2, q, get(B, k + 4, ln), get(B, k + 5, ln))
        dk6, dk7 = _kappa_ch(B, ln, 3, w3, r, get(B, k + 6, ln), get(B, k + 7, ln))
    o = DY + Y_KAPPA
    put(B, o, ln, dk0 if obs else 0.0)
    put(B, o + 1, ln, dk1 if obs else 0.0)
    put(B, o + 2, ln, dk2 if obs else 0.0)
    put(B, o + 3, ln, dk3 if obs else 0.0)
    put(B, o + 4, ln, dk4 if obs else 0.0)
    put(B, o + 5, ln, dk5 if obs else 0.0)
    put(B, o + 6, ln, dk6 if obs else 0.0)
    put(B, o + 7, ln, dk7 if obs else 0.0)


@njit(**_INL)
def _chi_hat_term(B, ln, i, j, tot, vz, p, q, r):
    """tot += C[i, j] chi_hat_j when C[i, j] != 0 (eq. 47)."""
    c = par(B, P_C + 8 * i + j, ln)
    chi_hat = (get(B, Y + Y_KAPPA + j, ln) + par(B, P_LV + 4 * j, ln) * vz
               + par(B, P_LV + 4 * j + 1, ln) * p + par(B, P_LV + 4 * j + 2, ln) * q
               + par(B, P_LV + 4 * j + 3, ln) * r)
    nt = tot + c * chi_hat
    return nt if c != 0.0 else tot


@njit(**_INL)
def _estimate_ch(B, ln, i, vz, p, q, r, dense):
    tot = 0.0
    if dense:
        for j in range(8):
            tot = _chi_hat_term(B, ln, i, j, tot, vz, p, q, r)
    else:
        tot = _chi_hat_term(B, ln, i, 2 * i, tot, vz, p, q, r)
        tot = _chi_hat_term(B, ln, i, 2 * i + 1, tot, vz, p, q, r)
    return tot


@njit(**_INL)
def estimate(B, ln, dense):
    """d_hat = C chi_hat, chi_hat = kappa + zeta(x) (eq. 47), of the sample's state (kept for
    the record); 0 with the observer off."""
    vz = get(B, Y + 8, ln)
    p = get(B, Y + 9, ln)
    q = get(B, Y + 10, ln)
    r = get(B, Y + 11, ln)
    on = par(B, P_OBS_ON, ln) != 0.0
    d0 = _estimate_ch(B, ln, 0, vz, p, q, r, dense)
    d1 = _estimate_ch(B, ln, 1, vz, p, q, r, dense)
    d2 = _estimate_ch(B, ln, 2, vz, p, q, r, dense)
    d3 = _estimate_ch(B, ln, 3, vz, p, q, r, dense)
    d0 = d0 if on else 0.0
    d1 = d1 if on else 0.0
    d2 = d2 if on else 0.0
    d3 = d3 if on else 0.0
    put(B, _DHAT, ln, d0)
    put(B, _DHAT + 1, ln, d1)
    put(B, _DHAT + 2, ln, d2)
    put(B, _DHAT + 3, ln, d3)
    return d0, d1, d2, d3


@njit(**_INL)
def _gamma_ch(B, ln, i, est_i, g1, g2):
    at = get(B, _AT + i, ln)  # both loaded: a select, not a conditional load
    nom = par(B, P_NOMINAL + i, ln)
    return est_i if g1 else (at if g2 else nom)


@njit(**_INL)
def composite(B, ln, v, dh, est):
    """Composite control (eq. 54): v - diag(a_gamma) d_hat when the observer and the
    compensation are on; ``est`` = the controller's live estimate of a at the sample."""
    gmode = par(B, P_GAMMA_MODEL, ln)
    g1 = gmode == MODEL_ESTIMATE
    g2 = gmode == MODEL_TRUE
    comp_on = (par(B, P_OBS_ON, ln) != 0.0) & (par(B, P_OBS_COMP, ln) != 0.0)
    c0 = v[0] - _gamma_ch(B, ln, 0, est[0], g1, g2) * dh[0]
    c1 = v[1] - _gamma_ch(B, ln, 1, est[1], g1, g2) * dh[1]
    c2 = v[2] - _gamma_ch(B, ln, 2, est[2], g1, g2) * dh[2]
    c3 = v[3] - _gamma_ch(B, ln, 3, est[3], g1, g2) * dh[3]
    return (c0 if comp_on else v[0], c1 if comp_on else v[1], c2 if comp_on else v[2],
            c3 if comp_on else v[3])


@njit(**_INL)
def reset(B, ln):
    """kappa(0) = -Lv nu(0), i.e. chi_hat(0) = 0 (after the plant's reset)."""
    y8 = get(B, Y + 8, ln)
    y9 = get(B, Y + 9, ln)
    y10 = get(B, Y + 10, ln)
    y11 = get(B, Y + 11, ln)
    for i in range(8):
        put(B, Y + Y_KAPPA + i, ln, -(par(B, P_LV + 4 * i, ln) * y8
                                      + par(B, P_LV + 4 * i + 1, ln) * y9
                                      + par(B, P_LV + 4 * i + 2, ln) * y10
                                      + par(B, P_LV + 4 * i + 3, ln) * y11))


@njit(**_INL)
def init(B, ln):
    reset(B, ln)
    for i in range(4):
        put(B, _DHAT + i, ln, 0.0)


@njit(**_INL)
def record(B, ln, row):
    for i in range(4):
        row[R_DHAT + i] = get(B, _DHAT + i, ln)


MODELS = {"nominal": MODEL_NOMINAL, "estimate": MODEL_ESTIMATE, "true": MODEL_TRUE}
