"""The compiled closed-loop kernel: plant (eq. 6), adaptive controller (eqs. 9-25, corrected),
disturbance observer (eqs. 45-49, corrected), composite control (eq. 54), rotor allocation and
limits (eq. 5) and the performance index (eqs. 26-31), integrated with fixed-step RK4; the
controller is sampled every ``ratio`` steps and held (zero-order hold), the adaptive states and the
observer state are integrated with the plant. This is the only implementation of the closed loop:
a single flight is a batch of one.

Symbols -> code: q = [z, phi, theta, psi]; e = q - q_d; s = e_dot + Lambda e (errata 1);
a_hat = [m, Ixx, Iyy, Izz]; v = [v1, u2, u3, u4] with v1 = cos(phi) cos(theta) u1 (errata 2);
C = -S(I eta_dot + Jr Omega_r e3) (errata 3); Omega_r = -w1 + w2 - w3 + w4 (errata 4); chi the
exosystem state (eq. 43, propagated exactly), kappa the observer state (eq. 47),
zeta = Lv [z_dot, phi_dot, theta_dot, psi_dot].

Layout (structure of arrays, SIMD across flights): flights are processed in blocks of ``W``
lanes. Each block has one flat float64 buffer ``B[row * W + lane]``: rows ``0 .. N_P-1`` hold
the parameter rows (transposed), the following rows the lane state (``_R*`` offsets below).
Every per-step computation is a loop over the W lanes that calls a scalar, branch-free
``inline="always"`` function of one lane; with compile-time row offsets and a single base
pointer LLVM vectorises the lane loops (packed SIMD over flights).

The physics is written once, as scalar functions of one flight (``_deriv_core``, ``_accel``,
``_track_ch``, ``_control_law_core``, ``_obs_est_core``, ``_dist_core``, ``_rotor``,
``_alloc_inv_core``, ``_alloc_core``, ``_cost_core``...); the single-flight API
(``derivative``, ``allocation``, ``allocation_inverse``) calls the same functions with stride 1.

Per-lane flags are evaluated per lane with selects (rotor limits, anti-windup, observer models,
composite control, adaptation on/off, x/y, sine references, schedules, early stop); only the
observer/exosystem structure (``P_OBS_BLOCK``) selects code: flights are grouped by it, so each
block is either all block-diagonal or all dense.

libm ``math.cos``/``math.sin`` are not vectorisable: they are evaluated in separate scalar lane
loops (``_trig_lanes``) into rows that the vector loops read. Strict IEEE arithmetic (no
fastmath): with fastmath, LLVM's FMA contraction depends on where code is inlined, and the same
flight differed in its last bits between a process that compiled the kernel and one that loaded
it from the cache. This kernel replaced a scalar one-flight-per-thread kernel; the commit that
added it showed the two bit-identical on every configuration (3.4x faster).

A lane that finishes (diverged, stopped) is summarised at once, at the step where it ended; it
is then excluded from records and summaries and (on divergence) reset to its initial state so
that it keeps computing finite numbers until the whole block has finished.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .layout import (
    MAX_SCHEDULE,
    N_CHI,
    N_P,
    N_R,
    N_S,
    N_Y,
    P_ADAPT_ON,
    P_AHAT0,
    P_ALV,
    P_AMLC,
    P_AW_MODE,
    P_B,
    P_B_PLANT,
    P_C,
    P_CHI0,
    P_CLV,
    P_CPHI,
    P_CPHIH,
    P_D,
    P_D_PLANT,
    P_DHAT0,
    P_DIST_ON,
    P_DIST_TOFF,
    P_DIST_TON,
    P_G,
    P_GAMMA1,
    P_GAMMA2,
    P_GAMMA_MODEL,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_JR,
    P_JR_PLANT,
    P_KD,
    P_L,
    P_LAMBDA,
    P_LIMITS_ON,
    P_LV,
    P_M,
    P_MAX_ANGLE,
    P_MAX_EST,
    P_MAX_RATE,
    P_MAX_SPEED,
    P_NOMINAL,
    P_NOMINAL_INV,
    P_NORM,
    P_NSCHED,
    P_OBS_BLOCK,
    P_OBS_COMP,
    P_OBS_MODEL,
    P_OBS_ON,
    P_PENALTY,
    P_PHI,
    P_PLANT_ALLOC,
    P_PRIORITY,
    P_PROJ_HI,
    P_PROJ_LO,
    P_REF_AMP,
    P_REF_OFF,
    P_REF_OMEGA,
    P_REF_PHASE,
    P_SCHED_F,
    P_SCHED_T,
    P_SETTLE_TOL,
    P_STOP_AT,
    P_WA,
    P_WB,
    P_WC,
    P_WMAX,
    P_WMIN,
    P_X0,
    P_XY_ON,
    R_A_TRUE,
    R_CHI,
    R_DHAT,
    R_DIST,
    R_QD,
    R_QD_DOT,
    R_S,
    R_SAT,
    R_T,
    R_U_APP,
    R_U_CMD,
    R_V,
    R_W_APP,
    R_W_CMD,
    R_Y,
    S_CHI,
    S_FINAL_ERR,
    S_INTW,
    S_IVCL,
    S_J,
    S_LAST_EXC,
    S_LRC,
    S_MAXABS,
    S_N_SAMPLES,
    S_SIVCL,
    S_SLRS,
    S_SSE,
    S_SST,
    S_STATUS,
    S_T_END,
    S_T_SAT,
    S_WMAX_CMD,
    S_WMIN_CMD,
    S_Y,
    ST_ATTITUDE,
    ST_ESTIMATE,
    ST_NONFINITE,
    ST_OK,
    ST_RATE,
    ST_SPEED,
    ST_STOPPED,
    Y_AHAT,
    Y_DHAT,
    Y_KAPPA,
)

FASTMATH = False  # strict IEEE: results independent of inlining and compilation context
_JIT = {"cache": True, "fastmath": FASTMATH, "error_model": "numpy"}
_INL = {**_JIT, "inline": "always"}

W = 8  # lanes per block (one zmm of float64; 4 and 16 measured slower)


# ------------------------------------------------------------------------------------------------
# Block buffer rows (after the N_P parameter rows)
# ------------------------------------------------------------------------------------------------
class _Rows:
    def __init__(self, start: int) -> None:
        self.n = start

    def take(self, k: int = 1) -> int:
        i = self.n
        self.n += k
        return i


_b = _Rows(N_P)
_RY = _b.take(N_Y)  # state y
_RYT = _b.take(N_Y)  # stage input yt (== y at the start of a step)
_RK = _b.take(N_Y)  # stage derivative
_RACC = _b.take(N_Y)  # k1 + 2 k2 + 2 k3 (accumulated)
_RCHI = _b.take(N_CHI)
_RAT = _b.take(4)  # true [m, Ixx, Iyy, Izz]
_RIAT = _b.take(4)  # their inverses (once per step, not once per stage)
_RUA = _b.take(4)  # applied u
_RJRO = _b.take()  # Jr Omega_r with the plant's Jr (plant, eq. 6)
_RJRON = _b.take()  # Jr Omega_r with the known Jr (controller and observer)
_RFROZ = _b.take()
_RSAT = _b.take()
_RUC = _b.take(4)
_RWC = _b.take(4)
_RWA = _b.take(4)
_RDHAT = _b.take(4)
_RS = _b.take(4)
_RQD = _b.take(4)
_RQD1 = _b.take(4)
_RD0 = _b.take(4)  # disturbance at t, t + dt/2, t + dt (window of t)
_RDH = _b.take(4)
_RD1 = _b.take(4)
_RDS = _b.take(4)  # disturbance of the current stage
_RCPHI = _b.take()  # trig of the stage input
_RCTH = _b.take()
_RSPHI = _b.take()
_RSTH = _b.take()
_RCPSI = _b.take()
_RSPSI = _b.take()
_RSN = _b.take(4)  # sin / cos of the reference arguments at the stage time
_RCS = _b.take(4)
_RIVCL = _b.take(4)
_RLRC = _b.take(4)
_RINTW = _b.take(4)
_RLEXC = _b.take(4)
_RSSE = _b.take(4)
_RMAXABS = _b.take(4)
_RFERR = _b.take(4)
_RWMAXC = _b.take()
_RWMINC = _b.take()
_RTSAT = _b.take()
_RSTAT = _b.take()
_RSCHED = _b.take()
_NROWS = _b.n


# ------------------------------------------------------------------------------------------------
# Scalar physics of one flight (single implementation of every formula)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def _alloc_inv_core(u1, u2, u3, u4, b, d, arm):
    """Squared rotor speeds for [u1..u4] by the inverse of eq. 5 (may be negative)."""
    t = 0.25 / b * u1
    r = 0.5 / (b * arm)
    y = 0.25 / d * u4
    return t - r * u3 - y, t - r * u2 + y, t + r * u3 - y, t + r * u2 + y


@njit(**_INL)
def _attitude_priority(w0, w1, w2, w3, t, wmin2, wmax2):
    """Squared rotor commands desaturated with the torques kept: the collective part t is moved
    so that every rotor fits [wmin2, wmax2]; when the torque parts alone span more than that,
    they are scaled down to fit. Returns the four commands and whether any had to change."""
    a0 = w0 - t
    a1 = w1 - t
    a2 = w2 - t
    a3 = w3 - t
    hi = max(max(a0, a1), max(a2, a3))
    lo = min(min(a0, a1), min(a2, a3))
    span = hi - lo
    room = wmax2 - wmin2
    k = room / span if span > room else 1.0
    tt = min(t, wmax2 - k * hi)
    tt = max(tt, wmin2 - k * lo)
    need = (t + hi > wmax2) | (t + lo < wmin2)
    return tt + k * a0, tt + k * a1, tt + k * a2, tt + k * a3, need


@njit(**_INL)
def _alloc_core(w0, w1, w2, w3, b, d, arm):
    """[u1..u4] from squared rotor speeds (eq. 5)."""
    return (b * (w0 + w1 + w2 + w3), b * arm * (w3 - w1), b * arm * (w2 - w0),
            d * (-w0 + w1 - w2 + w3))


@njit(**_INL)
def allocation_inverse(u1, u2, u3, u4, b, d, arm, w2):
    """Squared rotor speeds for [u1..u4] by the inverse of eq. 5 (may be negative)."""
    w2[0], w2[1], w2[2], w2[3] = _alloc_inv_core(u1, u2, u3, u4, b, d, arm)


@njit(**_INL)
def allocation(w2, b, d, arm, u):
    """[u1..u4] from squared rotor speeds (eq. 5)."""
    u[0], u[1], u[2], u[3] = _alloc_core(w2[0], w2[1], w2[2], w2[3], b, d, arm)


@njit(**_INL)
def _signed_sqrt(x):
    """sign(x) sqrt(|x|) with one root: the same bits as flight.signed_sqrt
    (``sqrt(x) if x >= 0 else -sqrt(-x)``) for every x, -0.0 and NaN (sign kept) included."""
    return math.copysign(math.sqrt(abs(x)), x)


@njit(**_INL)
def _accel(g, am1, am2, am3, iam0, iam1, iam2, iam3, cphi, cth, u1, ua1, ua2, ua3, jro, p, q, r):
    """Model acceleration f + g1 u on the velocity rows (eq. 6 / eq. 42, errata 5)."""
    a0 = -g + cphi * cth * u1 * iam0
    a1 = (q * r * (am2 - am3) - jro * q + ua1) * iam1
    a2 = (r * p * (am3 - am1) + jro * p + ua2) * iam2
    a3 = (p * q * (am1 - am2) + ua3) * iam3
    return a0, a1, a2, a3


@njit(**_INL)
def _track_ch(amp, off, w, sn, cs, lam, yq, yq1):
    """One channel of the tracking terms: (s, q_r_dot, q_r_ddot, q_d, q_d_dot).

    ``sn``, ``cs`` = sin, cos of (omega t + phase), used only when amp != 0.
    """
    qd_s = off + amp * sn
    qd1_s = amp * w * cs
    qd2_s = -amp * w * w * sn
    z = amp == 0.0
    qd = off if z else qd_s
    qd1 = 0.0 if z else qd1_s
    qd2 = 0.0 if z else qd2_s
    e = yq - qd
    e1 = yq1 - qd1
    return e1 + lam * e, qd1 - lam * e, qd2 - lam * e1, qd, qd1


@njit(**_INL)
def _track4(P, po, ps, Y, yo, ys, sn0, sn1, sn2, sn3, cs0, cs1, cs2, cs3):
    s0, r10, r20, qd0, qe0 = _track_ch(
        P[po + ps * P_REF_AMP], P[po + ps * P_REF_OFF], P[po + ps * P_REF_OMEGA], sn0, cs0,
        P[po + ps * P_LAMBDA], Y[yo + ys * 2], Y[yo + ys * 8])
    s1, r11, r21, qd1, qe1 = _track_ch(
        P[po + ps * (P_REF_AMP + 1)], P[po + ps * (P_REF_OFF + 1)],
        P[po + ps * (P_REF_OMEGA + 1)], sn1, cs1,
        P[po + ps * (P_LAMBDA + 1)], Y[yo + ys * 3], Y[yo + ys * 9])
    s2, r12, r22, qd2, qe2 = _track_ch(
        P[po + ps * (P_REF_AMP + 2)], P[po + ps * (P_REF_OFF + 2)],
        P[po + ps * (P_REF_OMEGA + 2)], sn2, cs2,
        P[po + ps * (P_LAMBDA + 2)], Y[yo + ys * 4], Y[yo + ys * 10])
    s3, r13, r23, qd3, qe3 = _track_ch(
        P[po + ps * (P_REF_AMP + 3)], P[po + ps * (P_REF_OFF + 3)],
        P[po + ps * (P_REF_OMEGA + 3)], sn3, cs3,
        P[po + ps * (P_LAMBDA + 3)], Y[yo + ys * 5], Y[yo + ys * 11])
    return ((s0, s1, s2, s3), (r10, r11, r12, r13), (r20, r21, r22, r23),
            (qd0, qd1, qd2, qd3), (qe0, qe1, qe2, qe3))


@njit(**_INL)
def _proj_ch(P, po, ps, i, ah, da, pm):
    """Parameter projection of one estimate rate (no motion outwards at the walls)."""
    out = ((ah <= P[po + ps * (P_PROJ_LO + i)]) & (da < 0.0)) | (
        (ah >= P[po + ps * (P_PROJ_HI + i)]) & (da > 0.0))
    return 0.0 if (pm & out) else da


@njit(**_INL)
def _kappa_ch(P, po, ps, i, acc, vi, ka, kb):
    """Block-diagonal observer, channel i: (kappa_2i_dot, kappa_2i+1_dot)."""
    j = 2 * i
    w = acc + P[po + ps * (P_CLV + 5 * i)] * vi
    dka = (P[po + ps * (P_AMLC + 9 * j)] * ka + P[po + ps * (P_AMLC + 9 * j + 1)] * kb
           + P[po + ps * (P_ALV + 4 * j + i)] * vi - P[po + ps * (P_LV + 4 * j + i)] * w)
    dkb = (P[po + ps * (P_AMLC + 9 * j + 8)] * ka + P[po + ps * (P_AMLC + 9 * j + 9)] * kb
           + P[po + ps * (P_ALV + 4 * j + 4 + i)] * vi
           - P[po + ps * (P_LV + 4 * j + 4 + i)] * w)
    return dka, dkb


@njit(**_INL)
def _dense_w(P, po, ps, i, acc, v0, v1, v2, v3):
    tot = acc
    tot += P[po + ps * (P_CLV + 4 * i)] * v0
    tot += P[po + ps * (P_CLV + 4 * i + 1)] * v1
    tot += P[po + ps * (P_CLV + 4 * i + 2)] * v2
    tot += P[po + ps * (P_CLV + 4 * i + 3)] * v3
    return tot


@njit(**_INL)
def _dense_kappa_row(P, po, ps, Y, yo, ys, i, v0, v1, v2, v3, w0, w1, w2, w3):
    tot = 0.0
    for j in range(8):
        tot += P[po + ps * (P_AMLC + 8 * i + j)] * Y[yo + ys * (Y_KAPPA + j)]
    tot += P[po + ps * (P_ALV + 4 * i)] * v0 - P[po + ps * (P_LV + 4 * i)] * w0
    tot += P[po + ps * (P_ALV + 4 * i + 1)] * v1 - P[po + ps * (P_LV + 4 * i + 1)] * w1
    tot += P[po + ps * (P_ALV + 4 * i + 2)] * v2 - P[po + ps * (P_LV + 4 * i + 2)] * w2
    tot += P[po + ps * (P_ALV + 4 * i + 3)] * v3 - P[po + ps * (P_LV + 4 * i + 3)] * w3
    return tot


@njit(**_INL)
def _deriv_core(P, po, ps, Y, yo, ys, DY, do, ds, at, iat, ua, jro, jro_n, dd, frozen, trig, sn,
                cs, dense, m1_used):
    """dy/dt of the RK4 state (flight.derivative) with the trig values given; branch-free except
    on ``dense`` (a compile-time constant in the lane loops).

    ``at`` true [m, Ixx, Iyy, Izz], ``iat`` = 1.0 / at, ``ua`` applied u, ``dd`` disturbance
    (4-tuples); ``jro`` = Jr Omega_r with the plant's Jr, ``jro_n`` with the known Jr;
    ``m1_used``: some flight has the observer on with model "estimate" (when False the
    four divisions 1 / a_hat are skipped: no flight selects them); ``trig`` =
    (cos phi, cos theta, sin phi, sin theta, cos psi, sin psi); ``sn``, ``cs`` sin and cos of the
    reference arguments (4-tuples).
    """
    at0, at1, at2, at3 = at
    ua0, ua1, ua2, ua3 = ua
    dd0, dd1, dd2, dd3 = dd
    cphi, cth, sphi, sth, cpsi, spsi = trig
    sn0, sn1, sn2, sn3 = sn
    cs0, cs1, cs2, cs3 = cs
    g = P[po + ps * P_G]
    ixx = at1
    iyy = at2
    izz = at3
    im, iixx, iiyy, iizz = iat
    vz = Y[yo + ys * 8]
    p = Y[yo + ys * 9]
    q = Y[yo + ys * 10]
    r = Y[yo + ys * 11]
    u1 = ua0
    # plant, eq. 6
    xy = P[po + ps * P_XY_ON] != 0.0
    dy6x = (cphi * sth * cpsi + sphi * spsi) * u1 * im
    dy7x = (cphi * sth * spsi - sphi * cpsi) * u1 * im
    dy6 = dy6x if xy else 0.0
    dy7 = dy7x if xy else 0.0
    f0, f1, f2, f3 = _accel(g, ixx, iyy, izz, im, iixx, iiyy, iizz, cphi, cth, u1, ua1, ua2, ua3,
                            jro, p, q, r)
    dy8 = f0 + dd0
    dy9 = f1 + dd1
    dy10 = f2 + dd2
    dy11 = f3 + dd3
    # adaptive laws (eqs. 23, 24)
    (s, qr1, qr2, _qd, _qd1) = _track4(P, po, ps, Y, yo, ys, sn0, sn1, sn2, sn3,
                                       cs0, cs1, cs2, cs3)
    s0, s1, s2, s3 = s
    pr = qr1[1]
    qrr = qr1[2]
    rr = qr1[3]
    yts0 = (qr2[0] + g) * s0
    yts1 = qr2[1] * s1 + rr * p * s2 - qrr * p * s3
    yts2 = -rr * q * s1 + qr2[2] * s2 + pr * q * s3
    yts3 = qrr * r * s1 - pr * r * s2 + qr2[3] * s3
    da0 = -P[po + ps * P_GAMMA1] * yts0
    da1 = -P[po + ps * (P_GAMMA1 + 1)] * yts1
    da2 = -P[po + ps * (P_GAMMA1 + 2)] * yts2
    da3 = -P[po + ps * (P_GAMMA1 + 3)] * yts3
    aw = P[po + ps * P_AW_MODE]
    pm = (aw == 2.0) | (aw == 3.0)
    da0 = _proj_ch(P, po, ps, 0, Y[yo + ys * Y_AHAT], da0, pm)
    da1 = _proj_ch(P, po, ps, 1, Y[yo + ys * (Y_AHAT + 1)], da1, pm)
    da2 = _proj_ch(P, po, ps, 2, Y[yo + ys * (Y_AHAT + 2)], da2, pm)
    da3 = _proj_ch(P, po, ps, 3, Y[yo + ys * (Y_AHAT + 3)], da3, pm)
    db0 = P[po + ps * P_GAMMA2] * s0
    db1 = P[po + ps * (P_GAMMA2 + 1)] * s1
    db2 = P[po + ps * (P_GAMMA2 + 2)] * s2
    db3 = P[po + ps * (P_GAMMA2 + 3)] * s3
    if frozen:
        da0 = 0.0
        da1 = 0.0
        da2 = 0.0
        da3 = 0.0
        db0 = 0.0
        db1 = 0.0
        db2 = 0.0
        db3 = 0.0
    # disturbance observer (eq. 48, errata 6)
    obs = P[po + ps * P_OBS_ON] != 0.0
    mode = P[po + ps * P_OBS_MODEL]
    m1 = mode == 1.0
    m2 = mode == 2.0
    ah0 = Y[yo + ys * Y_AHAT]
    ah1 = Y[yo + ys * (Y_AHAT + 1)]
    ah2 = Y[yo + ys * (Y_AHAT + 2)]
    ah3 = Y[yo + ys * (Y_AHAT + 3)]
    e_ia0 = 0.0
    e_ia1 = 0.0
    e_ia2 = 0.0
    e_ia3 = 0.0
    if m1_used:
        e_ia0 = 1.0 / ah0
        e_ia1 = 1.0 / ah1
        e_ia2 = 1.0 / ah2
        e_ia3 = 1.0 / ah3
    am1 = ah1 if m1 else (ixx if m2 else P[po + ps * (P_NOMINAL + 1)])
    am2 = ah2 if m1 else (iyy if m2 else P[po + ps * (P_NOMINAL + 2)])
    am3 = ah3 if m1 else (izz if m2 else P[po + ps * (P_NOMINAL + 3)])
    iam0 = e_ia0 if m1 else (im if m2 else P[po + ps * P_NOMINAL_INV])
    iam1 = e_ia1 if m1 else (iixx if m2 else P[po + ps * (P_NOMINAL_INV + 1)])
    iam2 = e_ia2 if m1 else (iiyy if m2 else P[po + ps * (P_NOMINAL_INV + 2)])
    iam3 = e_ia3 if m1 else (iizz if m2 else P[po + ps * (P_NOMINAL_INV + 3)])
    jro_m = jro if m2 else jro_n  # the observer's model: the plant's own Jr only when "true"
    w0, w1, w2, w3 = _accel(g, am1, am2, am3, iam0, iam1, iam2, iam3, cphi, cth, u1, ua1, ua2,
                            ua3, jro_m, p, q, r)
    if dense:
        wd0 = _dense_w(P, po, ps, 0, w0, vz, p, q, r)
        wd1 = _dense_w(P, po, ps, 1, w1, vz, p, q, r)
        wd2 = _dense_w(P, po, ps, 2, w2, vz, p, q, r)
        wd3 = _dense_w(P, po, ps, 3, w3, vz, p, q, r)
        dk0 = _dense_kappa_row(P, po, ps, Y, yo, ys, 0, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk1 = _dense_kappa_row(P, po, ps, Y, yo, ys, 1, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk2 = _dense_kappa_row(P, po, ps, Y, yo, ys, 2, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk3 = _dense_kappa_row(P, po, ps, Y, yo, ys, 3, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk4 = _dense_kappa_row(P, po, ps, Y, yo, ys, 4, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk5 = _dense_kappa_row(P, po, ps, Y, yo, ys, 5, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk6 = _dense_kappa_row(P, po, ps, Y, yo, ys, 6, vz, p, q, r, wd0, wd1, wd2, wd3)
        dk7 = _dense_kappa_row(P, po, ps, Y, yo, ys, 7, vz, p, q, r, wd0, wd1, wd2, wd3)
    else:
        dk0, dk1 = _kappa_ch(P, po, ps, 0, w0, vz, Y[yo + ys * Y_KAPPA],
                             Y[yo + ys * (Y_KAPPA + 1)])
        dk2, dk3 = _kappa_ch(P, po, ps, 1, w1, p, Y[yo + ys * (Y_KAPPA + 2)],
                             Y[yo + ys * (Y_KAPPA + 3)])
        dk4, dk5 = _kappa_ch(P, po, ps, 2, w2, q, Y[yo + ys * (Y_KAPPA + 4)],
                             Y[yo + ys * (Y_KAPPA + 5)])
        dk6, dk7 = _kappa_ch(P, po, ps, 3, w3, r, Y[yo + ys * (Y_KAPPA + 6)],
                             Y[yo + ys * (Y_KAPPA + 7)])
    dk0 = dk0 if obs else 0.0
    dk1 = dk1 if obs else 0.0
    dk2 = dk2 if obs else 0.0
    dk3 = dk3 if obs else 0.0
    dk4 = dk4 if obs else 0.0
    dk5 = dk5 if obs else 0.0
    dk6 = dk6 if obs else 0.0
    dk7 = dk7 if obs else 0.0
    DY[do] = Y[yo + ys * 6]
    DY[do + ds] = Y[yo + ys * 7]
    DY[do + ds * 2] = vz
    DY[do + ds * 3] = p
    DY[do + ds * 4] = q
    DY[do + ds * 5] = r
    DY[do + ds * 6] = dy6
    DY[do + ds * 7] = dy7
    DY[do + ds * 8] = dy8
    DY[do + ds * 9] = dy9
    DY[do + ds * 10] = dy10
    DY[do + ds * 11] = dy11
    DY[do + ds * Y_AHAT] = da0
    DY[do + ds * (Y_AHAT + 1)] = da1
    DY[do + ds * (Y_AHAT + 2)] = da2
    DY[do + ds * (Y_AHAT + 3)] = da3
    DY[do + ds * Y_DHAT] = db0
    DY[do + ds * (Y_DHAT + 1)] = db1
    DY[do + ds * (Y_DHAT + 2)] = db2
    DY[do + ds * (Y_DHAT + 3)] = db3
    DY[do + ds * Y_KAPPA] = dk0
    DY[do + ds * (Y_KAPPA + 1)] = dk1
    DY[do + ds * (Y_KAPPA + 2)] = dk2
    DY[do + ds * (Y_KAPPA + 3)] = dk3
    DY[do + ds * (Y_KAPPA + 4)] = dk4
    DY[do + ds * (Y_KAPPA + 5)] = dk5
    DY[do + ds * (Y_KAPPA + 6)] = dk6
    DY[do + ds * (Y_KAPPA + 7)] = dk7


@njit(**_INL)
def _ref_trig(P, po, ps, i, t):
    """(sin, cos) of the reference argument omega t + phase of channel i (0, 0 when amp = 0)."""
    if P[po + ps * (P_REF_AMP + i)] == 0.0:
        return 0.0, 0.0
    arg = P[po + ps * (P_REF_OMEGA + i)] * t + P[po + ps * (P_REF_PHASE + i)]
    return math.sin(arg), math.cos(arg)


@njit(**_INL)
def derivative(P, t, y, dy, a_true, u_app, jr_omega, dist, frozen, ws):
    """dy/dt of the RK4 state at time t with held inputs (same as flight.derivative)."""
    cphi = math.cos(y[3])
    cth = math.cos(y[4])
    sphi = 0.0
    sth = 0.0
    cpsi = 0.0
    spsi = 0.0
    if P[P_XY_ON] != 0.0:
        sphi = math.sin(y[3])
        sth = math.sin(y[4])
        cpsi = math.cos(y[5])
        spsi = math.sin(y[5])
    sn0, cs0 = _ref_trig(P, 0, 1, 0, t)
    sn1, cs1 = _ref_trig(P, 0, 1, 1, t)
    sn2, cs2 = _ref_trig(P, 0, 1, 2, t)
    sn3, cs3 = _ref_trig(P, 0, 1, 3, t)
    _deriv_core(P, 0, 1, y, 0, 1, dy, 0, 1, (a_true[0], a_true[1], a_true[2], a_true[3]),
                (1.0 / a_true[0], 1.0 / a_true[1], 1.0 / a_true[2], 1.0 / a_true[3]),
                (u_app[0], u_app[1], u_app[2], u_app[3]), jr_omega, jr_omega,
                (dist[0], dist[1], dist[2], dist[3]), frozen,
                (cphi, cth, sphi, sth, cpsi, spsi), (sn0, sn1, sn2, sn3), (cs0, cs1, cs2, cs3),
                P[P_OBS_BLOCK] == 0.0, True)


@njit(**_INL)
def _control_law_core(P, po, ps, Y, yo, ys, g, jro, s0, s1, s2, s3, pr, qrr, rr,
                      q20, q21, q22, q23):
    """v = Y a_hat + C_gyro q_r_dot - D_hat - K_D s (eq. 21, virtual altitude input v1)."""
    p = Y[yo + ys * 9]
    q = Y[yo + ys * 10]
    r = Y[yo + ys * 11]
    m = Y[yo + ys * Y_AHAT]
    ixx = Y[yo + ys * (Y_AHAT + 1)]
    iyy = Y[yo + ys * (Y_AHAT + 2)]
    izz = Y[yo + ys * (Y_AHAT + 3)]
    ya0 = m * (q20 + g)
    ya1 = ixx * q21 + izz * qrr * r - iyy * rr * q
    ya2 = iyy * q22 + ixx * rr * p - izz * pr * r
    ya3 = izz * q23 + iyy * pr * q - ixx * qrr * p
    v0 = ya0 - Y[yo + ys * Y_DHAT] - P[po + ps * P_KD] * s0
    v1 = ya1 + jro * qrr - Y[yo + ys * (Y_DHAT + 1)] - P[po + ps * (P_KD + 1)] * s1
    v2 = ya2 - jro * pr - Y[yo + ys * (Y_DHAT + 2)] - P[po + ps * (P_KD + 2)] * s2
    v3 = ya3 - Y[yo + ys * (Y_DHAT + 3)] - P[po + ps * (P_KD + 3)] * s3
    return v0, v1, v2, v3


@njit(**_INL)
def _chi_hat_term(P, po, ps, Y, yo, ys, i, j, tot, vz, p, q, r):
    """tot += C[i, j] chi_hat_j when C[i, j] != 0 (eq. 47)."""
    c = P[po + ps * (P_C + 8 * i + j)]
    chi_hat = (Y[yo + ys * (Y_KAPPA + j)] + P[po + ps * (P_LV + 4 * j)] * vz
               + P[po + ps * (P_LV + 4 * j + 1)] * p + P[po + ps * (P_LV + 4 * j + 2)] * q
               + P[po + ps * (P_LV + 4 * j + 3)] * r)
    nt = tot + c * chi_hat
    return nt if c != 0.0 else tot


@njit(**_INL)
def _obs_est_ch(P, po, ps, Y, yo, ys, i, vz, p, q, r, dense):
    tot = 0.0
    if dense:
        for j in range(8):
            tot = _chi_hat_term(P, po, ps, Y, yo, ys, i, j, tot, vz, p, q, r)
    else:
        tot = _chi_hat_term(P, po, ps, Y, yo, ys, i, 2 * i, tot, vz, p, q, r)
        tot = _chi_hat_term(P, po, ps, Y, yo, ys, i, 2 * i + 1, tot, vz, p, q, r)
    return tot


@njit(**_INL)
def _obs_est_core(P, po, ps, Y, yo, ys, dense):
    """d_hat = C chi_hat with chi_hat = kappa + zeta(x) (eq. 47); 0 with the observer off."""
    vz = Y[yo + ys * 8]
    p = Y[yo + ys * 9]
    q = Y[yo + ys * 10]
    r = Y[yo + ys * 11]
    on = P[po + ps * P_OBS_ON] != 0.0
    d0 = _obs_est_ch(P, po, ps, Y, yo, ys, 0, vz, p, q, r, dense)
    d1 = _obs_est_ch(P, po, ps, Y, yo, ys, 1, vz, p, q, r, dense)
    d2 = _obs_est_ch(P, po, ps, Y, yo, ys, 2, vz, p, q, r, dense)
    d3 = _obs_est_ch(P, po, ps, Y, yo, ys, 3, vz, p, q, r, dense)
    return (d0 if on else 0.0, d1 if on else 0.0, d2 if on else 0.0, d3 if on else 0.0)


@njit(**_INL)
def _dist_ch(P, po, ps, CH, co, cs, off, i, window, dense):
    if dense:
        tot = 0.0
        for j in range(8):
            tot += P[po + ps * (off + 8 * i + j)] * CH[co + cs * j]
    else:
        j = 2 * i
        o = off + 8 * i + j
        tot = P[po + ps * o] * CH[co + cs * j] + P[po + ps * (o + 1)] * CH[co + cs * (j + 1)]
    return tot if window else 0.0


@njit(**_INL)
def _dist_core(P, po, ps, CH, co, cs, off, window, dense):
    """window * M chi for the 4x8 matrix M stored at ``off``."""
    return (_dist_ch(P, po, ps, CH, co, cs, off, 0, window, dense),
            _dist_ch(P, po, ps, CH, co, cs, off, 1, window, dense),
            _dist_ch(P, po, ps, CH, co, cs, off, 2, window, dense),
            _dist_ch(P, po, ps, CH, co, cs, off, 3, window, dense))


@njit(**_INL)
def _rotor(w2, wmin, wmax, wmin2, wmax2, tc, limits_on, ivcl, lrc, intw, wmaxc, wminc):
    """One rotor of a control sample (eqs. 26-27, 30), branch-free.

    Returns (w_cmd, w2 applied, w applied, saturated, ivcl, lrc, intw, wmax_cmd, wmin_cmd).
    """
    wc = _signed_sqrt(w2)
    hi = wc > wmax
    lo = wc < wmin
    iv_hi = ivcl + (wc - wmax) * tc
    iv_lo = ivcl + (wmin - wc) * tc
    ivcl = iv_hi if hi else (iv_lo if lo else ivcl)
    lrc = lrc + abs(w2) * tc
    intw = intw + abs(wc) * tc
    wmaxc = wc if wc > wmaxc else wmaxc
    wminc = wc if wc < wminc else wminc
    c_hi = w2 > wmax2
    c_lo = w2 < wmin2
    w2l = wmax2 if c_hi else (wmin2 if c_lo else w2)
    wal = wmax if c_hi else (wmin if c_lo else wc)
    w2a = w2l if limits_on else w2
    wap = wal if limits_on else wc
    return wc, w2a, wap, hi | lo, ivcl, lrc, intw, wmaxc, wminc


@njit(**_INL)
def _rotor_lane(B, ln, i, w2, wmin, wmax, wmin2, wmax2, tc, limits_on, wmaxc, wminc):
    """:func:`_rotor` for rotor ``i`` of lane ``ln``, its integrals read from and kept in B."""
    oiv = (_RIVCL + i) * W + ln
    olr = (_RLRC + i) * W + ln
    oiw = (_RINTW + i) * W + ln
    wc, w2a, wa, sat, ivcl, lrc, intw, wmaxc, wminc = _rotor(
        w2, wmin, wmax, wmin2, wmax2, tc, limits_on, B[oiv], B[olr], B[oiw], wmaxc, wminc)
    B[oiv] = ivcl
    B[olr] = lrc
    B[oiw] = intw
    return wc, w2a, wa, sat, wmaxc, wminc


@njit(**_INL)
def _err_ch(yq, qd, tol, t, tc, sse, maxabs, lexc):
    e = yq - qd
    ae = abs(e)
    sse = sse + e * e * tc
    maxabs = ae if ae > maxabs else maxabs
    lexc = t if ae > tol else lexc
    return e, sse, maxabs, lexc


@njit(**_INL)
def _cost_core(P, po, ps, iv0, iv1, iv2, iv3, lr0, lr1, lr2, lr3, st0, st1, st2, st3):
    """Weighted terms of eq. 31: (SIVCL, SST, SLRS, J), each divided by its norm."""
    sivcl = 0.0
    sst = 0.0
    slrs = 0.0
    sivcl += P[po + ps * P_WA] * iv0
    sst += P[po + ps * P_WB] * st0
    slrs += P[po + ps * P_WC] * lr0
    sivcl += P[po + ps * (P_WA + 1)] * iv1
    sst += P[po + ps * (P_WB + 1)] * st1
    slrs += P[po + ps * (P_WC + 1)] * lr1
    sivcl += P[po + ps * (P_WA + 2)] * iv2
    sst += P[po + ps * (P_WB + 2)] * st2
    slrs += P[po + ps * (P_WC + 2)] * lr2
    sivcl += P[po + ps * (P_WA + 3)] * iv3
    sst += P[po + ps * (P_WB + 3)] * st3
    slrs += P[po + ps * (P_WC + 3)] * lr3
    sivcl = sivcl / P[po + ps * P_NORM]
    sst = sst / P[po + ps * (P_NORM + 1)]
    slrs = slrs / P[po + ps * (P_NORM + 2)]
    return sivcl, sst, slrs, sivcl + sst + slrs


@njit(**_INL)
def _status_core(P, po, ps, Y, yo, ys):
    """Divergence status of a state (the checks of flight.fly after a step), branch-free."""
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    for i in range(N_Y // 4):
        t0 += Y[yo + ys * (4 * i)]
        t1 += Y[yo + ys * (4 * i + 1)]
        t2 += Y[yo + ys * (4 * i + 2)]
        t3 += Y[yo + ys * (4 * i + 3)]
    tot = (t0 + t1) + (t2 + t3)
    max_angle = P[po + ps * P_MAX_ANGLE]
    max_speed = P[po + ps * P_MAX_SPEED]
    max_rate = P[po + ps * P_MAX_RATE]
    max_est = P[po + ps * P_MAX_EST]
    bad = False
    for i in range(4):
        bad = bad | (abs(Y[yo + ys * (Y_AHAT + i)]) > max_est * abs(P[po + ps * (P_NOMINAL + i)]))
    st = ST_ESTIMATE if bad else ST_OK
    y6 = Y[yo + ys * 6]
    y7 = Y[yo + ys * 7]
    y8 = Y[yo + ys * 8]
    rate = ((abs(Y[yo + ys * 9]) > max_rate) | (abs(Y[yo + ys * 10]) > max_rate)
            | (abs(Y[yo + ys * 11]) > max_rate))
    st = ST_RATE if rate else st
    st = ST_SPEED if y6 * y6 + y7 * y7 + y8 * y8 > max_speed * max_speed else st
    att = (abs(Y[yo + ys * 3]) >= max_angle) | (abs(Y[yo + ys * 4]) >= max_angle)
    st = ST_ATTITUDE if att else st
    # tot finite <=> tot * 0 == 0 (inf * 0 and NaN are NaN): math.isfinite without the
    # llvm.is.fpclass call that the loop vectoriser refuses
    st = ST_NONFINITE if not (tot * 0.0 == 0.0) else st
    return st


# ------------------------------------------------------------------------------------------------
# Lane loops (one call per step / stage; every offset a compile-time constant)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def _ga(B, ln, row):
    return B[row * W + ln]


@njit(**_JIT)
def _trig_lanes(B, ts, do_xy, do_ref):
    """libm trig of the stage input (scalar loop: libm calls do not vectorise)."""
    for ln in range(W):
        y3 = B[(_RYT + 3) * W + ln]
        y4 = B[(_RYT + 4) * W + ln]
        B[_RCPHI * W + ln] = math.cos(y3)
        B[_RCTH * W + ln] = math.cos(y4)
        if do_xy:
            y5 = B[(_RYT + 5) * W + ln]
            B[_RSPHI * W + ln] = math.sin(y3)
            B[_RSTH * W + ln] = math.sin(y4)
            B[_RCPSI * W + ln] = math.cos(y5)
            B[_RSPSI * W + ln] = math.sin(y5)
    if do_ref:
        for ln in range(W):
            for i in range(4):
                sn, cs = _ref_trig(B, ln, W, i, ts)
                B[(_RSN + i) * W + ln] = sn
                B[(_RCS + i) * W + ln] = cs


@njit(**_INL)
def _deriv_lane(B, ln, dense, m1_used):
    at = (B[_RAT * W + ln], B[(_RAT + 1) * W + ln], B[(_RAT + 2) * W + ln],
          B[(_RAT + 3) * W + ln])
    iat = (B[_RIAT * W + ln], B[(_RIAT + 1) * W + ln], B[(_RIAT + 2) * W + ln],
           B[(_RIAT + 3) * W + ln])
    ua = (B[_RUA * W + ln], B[(_RUA + 1) * W + ln], B[(_RUA + 2) * W + ln],
          B[(_RUA + 3) * W + ln])
    dd = (B[_RDS * W + ln], B[(_RDS + 1) * W + ln], B[(_RDS + 2) * W + ln],
          B[(_RDS + 3) * W + ln])
    trig = (B[_RCPHI * W + ln], B[_RCTH * W + ln], B[_RSPHI * W + ln], B[_RSTH * W + ln],
            B[_RCPSI * W + ln], B[_RSPSI * W + ln])
    sn = (B[_RSN * W + ln], B[(_RSN + 1) * W + ln], B[(_RSN + 2) * W + ln],
          B[(_RSN + 3) * W + ln])
    cs = (B[_RCS * W + ln], B[(_RCS + 1) * W + ln], B[(_RCS + 2) * W + ln],
          B[(_RCS + 3) * W + ln])
    _deriv_core(B, ln, W, B, _RYT * W + ln, W, B, _RK * W + ln, W, at, iat, ua, B[_RJRO * W + ln],
                B[_RJRON * W + ln], dd, B[_RFROZ * W + ln] != 0.0, trig, sn, cs, dense, m1_used)


@njit(**_JIT)
def _deriv_lanes_s0(B):
    for ln in range(W):
        _deriv_lane(B, ln, False, False)


@njit(**_JIT)
def _deriv_lanes_s1(B):
    for ln in range(W):
        _deriv_lane(B, ln, False, True)


@njit(**_JIT)
def _deriv_lanes_d0(B):
    for ln in range(W):
        _deriv_lane(B, ln, True, False)


@njit(**_JIT)
def _deriv_lanes_d1(B):
    for ln in range(W):
        _deriv_lane(B, ln, True, True)


@njit(**_JIT)
def _deriv_lanes(B, dense, m1_used):
    """One stage derivative of all lanes (the variant compiled for the block's structure)."""
    if dense:
        if m1_used:
            _deriv_lanes_d1(B)
        else:
            _deriv_lanes_d0(B)
    elif m1_used:
        _deriv_lanes_s1(B)
    else:
        _deriv_lanes_s0(B)


@njit(**_JIT)
def _stage_lanes(B, h, first):
    """After a stage: acc (+)= c k; yt = y + h k."""
    if first:
        for i in range(N_Y):
            for ln in range(W):
                kk = B[(_RK + i) * W + ln]
                B[(_RACC + i) * W + ln] = kk
                B[(_RYT + i) * W + ln] = B[(_RY + i) * W + ln] + h * kk
    else:
        for i in range(N_Y):
            for ln in range(W):
                kk = B[(_RK + i) * W + ln]
                B[(_RACC + i) * W + ln] = B[(_RACC + i) * W + ln] + 2.0 * kk
                B[(_RYT + i) * W + ln] = B[(_RY + i) * W + ln] + h * kk


@njit(**_INL)
def _clamp_lane(B, ln):
    """Projection clamp of a_hat into [lo, hi] (anti-windup modes 2, 3)."""
    aw = B[P_AW_MODE * W + ln]
    pm = (aw == 2.0) | (aw == 3.0)
    for i in range(4):
        ya = B[(_RY + Y_AHAT + i) * W + ln]
        yc = min(max(ya, B[(P_PROJ_LO + i) * W + ln]), B[(P_PROJ_HI + i) * W + ln])
        B[(_RY + Y_AHAT + i) * W + ln] = yc if pm else ya


@njit(**_INL)
def _chi_lane(B, ln, dense):
    """Exosystem, exact: chi(t + dt) = expm(A dt) chi(t) (when the disturbance is on)."""
    dist_on = B[P_DIST_ON * W + ln] != 0.0
    if dense:
        c0, c1, c2, c3, c4, c5, c6, c7 = _chi_dense(B, ln)
    else:
        c0, c1, c2, c3, c4, c5, c6, c7 = _chi_block(B, ln)
    _set_chi(B, ln, dist_on, c0, c1, c2, c3, c4, c5, c6, c7)


@njit(**_INL)
def _status_lane(B, ln):
    B[_RSTAT * W + ln] = _status_core(B, ln, W, B, _RY * W + ln, W)


@njit(**_INL)
def _chi_pair(B, ln, i):
    """Block exosystem step of the pair (i, i + 1): chi_new = expm(A dt) chi (block path)."""
    a = B[(_RCHI + i) * W + ln]
    c = B[(_RCHI + i + 1) * W + ln]
    return (B[(P_PHI + 9 * i) * W + ln] * a + B[(P_PHI + 9 * i + 1) * W + ln] * c,
            B[(P_PHI + 9 * i + 8) * W + ln] * a + B[(P_PHI + 9 * i + 9) * W + ln] * c)


@njit(**_INL)
def _chi_block(B, ln):
    c0, c1 = _chi_pair(B, ln, 0)
    c2, c3 = _chi_pair(B, ln, 2)
    c4, c5 = _chi_pair(B, ln, 4)
    c6, c7 = _chi_pair(B, ln, 6)
    return c0, c1, c2, c3, c4, c5, c6, c7


@njit(**_INL)
def _chi_row(B, ln, i):
    tot = 0.0
    for j in range(8):
        tot += B[(P_PHI + 8 * i + j) * W + ln] * B[(_RCHI + j) * W + ln]
    return tot


@njit(**_INL)
def _chi_dense(B, ln):
    return (_chi_row(B, ln, 0), _chi_row(B, ln, 1), _chi_row(B, ln, 2), _chi_row(B, ln, 3),
            _chi_row(B, ln, 4), _chi_row(B, ln, 5), _chi_row(B, ln, 6), _chi_row(B, ln, 7))


@njit(**_INL)
def _set_chi(B, ln, on, c0, c1, c2, c3, c4, c5, c6, c7):
    B[_RCHI * W + ln] = c0 if on else B[_RCHI * W + ln]
    B[(_RCHI + 1) * W + ln] = c1 if on else B[(_RCHI + 1) * W + ln]
    B[(_RCHI + 2) * W + ln] = c2 if on else B[(_RCHI + 2) * W + ln]
    B[(_RCHI + 3) * W + ln] = c3 if on else B[(_RCHI + 3) * W + ln]
    B[(_RCHI + 4) * W + ln] = c4 if on else B[(_RCHI + 4) * W + ln]
    B[(_RCHI + 5) * W + ln] = c5 if on else B[(_RCHI + 5) * W + ln]
    B[(_RCHI + 6) * W + ln] = c6 if on else B[(_RCHI + 6) * W + ln]
    B[(_RCHI + 7) * W + ln] = c7 if on else B[(_RCHI + 7) * W + ln]


@njit(**_INL)
def _rk_update(B, h6):
    """y = y + h6 (k1 + 2 k2 + 2 k3 + k4) (acc = k1 + 2 k2 + 2 k3, k = k4)."""
    for i in range(N_Y):
        for ln in range(W):
            B[(_RY + i) * W + ln] = (B[(_RY + i) * W + ln]
                                    + h6 * (B[(_RACC + i) * W + ln] + B[(_RK + i) * W + ln]))


@njit(**_INL)
def _yt_copy(B):
    for i in range(N_Y):
        for ln in range(W):
            B[(_RYT + i) * W + ln] = B[(_RY + i) * W + ln]


@njit(**_JIT)
def _combine_lanes_s(B, h6):
    """y = y + h6 (k1 + 2 k2 + 2 k3 + k4), projection clamp, exosystem step, status."""
    _rk_update(B, h6)
    for ln in range(W):
        _clamp_lane(B, ln)
    for ln in range(W):
        _chi_lane(B, ln, False)
    for ln in range(W):
        _status_lane(B, ln)
    _yt_copy(B)


@njit(**_JIT)
def _combine_lanes_d(B, h6):
    _rk_update(B, h6)
    for ln in range(W):
        _clamp_lane(B, ln)
    for ln in range(W):
        _chi_lane(B, ln, True)
    for ln in range(W):
        _status_lane(B, ln)
    _yt_copy(B)


@njit(**_INL)
def _dist_lane(B, ln, t, dense):
    for i in range(4):
        B[(_RIAT + i) * W + ln] = 1.0 / B[(_RAT + i) * W + ln]
    win = ((B[P_DIST_ON * W + ln] != 0.0) & (t >= B[P_DIST_TON * W + ln])
           & (t < B[P_DIST_TOFF * W + ln]))
    a0, a1, a2, a3 = _dist_core(B, ln, W, B, _RCHI * W + ln, W, P_C, win, dense)
    b0, b1, b2, b3 = _dist_core(B, ln, W, B, _RCHI * W + ln, W, P_CPHIH, win, dense)
    c0, c1, c2, c3 = _dist_core(B, ln, W, B, _RCHI * W + ln, W, P_CPHI, win, dense)
    B[_RD0 * W + ln] = a0
    B[(_RD0 + 1) * W + ln] = a1
    B[(_RD0 + 2) * W + ln] = a2
    B[(_RD0 + 3) * W + ln] = a3
    B[_RDH * W + ln] = b0
    B[(_RDH + 1) * W + ln] = b1
    B[(_RDH + 2) * W + ln] = b2
    B[(_RDH + 3) * W + ln] = b3
    B[_RD1 * W + ln] = c0
    B[(_RD1 + 1) * W + ln] = c1
    B[(_RD1 + 2) * W + ln] = c2
    B[(_RD1 + 3) * W + ln] = c3
    # stage 1 uses d0
    B[_RDS * W + ln] = a0
    B[(_RDS + 1) * W + ln] = a1
    B[(_RDS + 2) * W + ln] = a2
    B[(_RDS + 3) * W + ln] = a3


@njit(**_JIT)
def _dist_lanes_s(B, t):
    for ln in range(W):
        _dist_lane(B, ln, t, False)


@njit(**_JIT)
def _dist_lanes_d(B, t):
    for ln in range(W):
        _dist_lane(B, ln, t, True)


@njit(**_JIT)
def _set_ds(B, which):
    if which == 1:
        for ln in range(W):
            for i in range(4):
                B[(_RDS + i) * W + ln] = B[(_RDH + i) * W + ln]
    else:
        for ln in range(W):
            for i in range(4):
                B[(_RDS + i) * W + ln] = B[(_RD1 + i) * W + ln]


@njit(**_INL)
def _ctrl_lane(B, ln, t, tc, dense):
    """Control sample of lane ln: measure, command, allocate, limit, hold; online statistics."""
    P = B
    po = ln
    ps = W
    yo = _RY * W + ln
    g = P[po + ps * P_G]
    b = P[po + ps * P_B]
    dcoef = P[po + ps * P_D]
    arm = P[po + ps * P_L]
    jr = P[po + ps * P_JR]
    wmin = P[po + ps * P_WMIN]
    wmax = P[po + ps * P_WMAX]
    wmin2 = wmin * wmin
    wmax2 = wmax * wmax
    limits_on = P[po + ps * P_LIMITS_ON] != 0.0
    aw = P[po + ps * P_AW_MODE]
    adapt_on = P[po + ps * P_ADAPT_ON] != 0.0
    freeze_mode = (aw == 1.0) | (aw == 3.0)
    obs_on = P[po + ps * P_OBS_ON] != 0.0
    comp_on = obs_on & (P[po + ps * P_OBS_COMP] != 0.0)
    jro = B[_RJRON * W + ln]
    (s, qr1, qr2, qd, qd1) = _track4(
        P, po, ps, B, yo, W, B[_RSN * W + ln], B[(_RSN + 1) * W + ln], B[(_RSN + 2) * W + ln],
        B[(_RSN + 3) * W + ln], B[_RCS * W + ln], B[(_RCS + 1) * W + ln], B[(_RCS + 2) * W + ln],
        B[(_RCS + 3) * W + ln])
    v0, v1, v2, v3 = _control_law_core(P, po, ps, B, yo, W, g, jro, s[0], s[1], s[2], s[3],
                                       qr1[1], qr1[2], qr1[3], qr2[0], qr2[1], qr2[2], qr2[3])
    dh0, dh1, dh2, dh3 = _obs_est_core(P, po, ps, B, yo, W, dense)
    gmode = P[po + ps * P_GAMMA_MODEL]
    g1 = gmode == 1.0
    g2 = gmode == 2.0
    gm0 = B[yo + W * Y_AHAT] if g1 else (B[_RAT * W + ln] if g2 else P[po + ps * P_NOMINAL])
    gm1 = B[yo + W * (Y_AHAT + 1)] if g1 else (
        B[(_RAT + 1) * W + ln] if g2 else P[po + ps * (P_NOMINAL + 1)])
    gm2 = B[yo + W * (Y_AHAT + 2)] if g1 else (
        B[(_RAT + 2) * W + ln] if g2 else P[po + ps * (P_NOMINAL + 2)])
    gm3 = B[yo + W * (Y_AHAT + 3)] if g1 else (
        B[(_RAT + 3) * W + ln] if g2 else P[po + ps * (P_NOMINAL + 3)])
    c0 = v0 - gm0 * dh0
    c1 = v1 - gm1 * dh1
    c2 = v2 - gm2 * dh2
    c3 = v3 - gm3 * dh3
    v0 = c0 if comp_on else v0
    v1 = c1 if comp_on else v1
    v2 = c2 if comp_on else v2
    v3 = c3 if comp_on else v3
    cc = B[_RCPHI * W + ln] * B[_RCTH * W + ln]
    u0 = v0 / cc  # u1 = v1 / (cos phi cos theta) (errata 2)
    w20, w21, w22, w23 = _alloc_inv_core(u0, v1, v2, v3, b, dcoef, arm)
    p0, p1, p2, p3, need = _attitude_priority(w20, w21, w22, w23, 0.25 / b * u0, wmin2, wmax2)
    prio = limits_on & (P[po + ps * P_PRIORITY] != 0.0)
    w20 = p0 if prio else w20
    w21 = p1 if prio else w21
    w22 = p2 if prio else w22
    w23 = p3 if prio else w23
    wmaxc = B[_RWMAXC * W + ln]
    wminc = B[_RWMINC * W + ln]
    wc0, w2a0, wa0, sat0, wmaxc, wminc = _rotor_lane(
        B, ln, 0, w20, wmin, wmax, wmin2, wmax2, tc, limits_on, wmaxc, wminc)
    wc1, w2a1, wa1, sat1, wmaxc, wminc = _rotor_lane(
        B, ln, 1, w21, wmin, wmax, wmin2, wmax2, tc, limits_on, wmaxc, wminc)
    wc2, w2a2, wa2, sat2, wmaxc, wminc = _rotor_lane(
        B, ln, 2, w22, wmin, wmax, wmin2, wmax2, tc, limits_on, wmaxc, wminc)
    wc3, w2a3, wa3, sat3, wmaxc, wminc = _rotor_lane(
        B, ln, 3, w23, wmin, wmax, wmin2, wmax2, tc, limits_on, wmaxc, wminc)
    B[_RWMAXC * W + ln] = wmaxc
    B[_RWMINC * W + ln] = wminc
    sat = sat0 | sat1 | sat2 | sat3 | (prio & need)  # desaturated counts as saturated
    tsat = B[_RTSAT * W + ln]
    tsn = tsat + tc
    B[_RTSAT * W + ln] = tsn if sat else tsat
    # the plant's forces from the applied speeds, with the plant's b, d (eq. 5)
    ul0, ul1, ul2, ul3 = _alloc_core(w2a0, w2a1, w2a2, w2a3, P[po + ps * P_B_PLANT],
                                     P[po + ps * P_D_PLANT], arm)
    by_alloc = limits_on | (P[po + ps * P_PLANT_ALLOC] != 0.0)
    B[_RUA * W + ln] = ul0 if by_alloc else u0
    B[(_RUA + 1) * W + ln] = ul1 if by_alloc else v1
    B[(_RUA + 2) * W + ln] = ul2 if by_alloc else v2
    B[(_RUA + 3) * W + ln] = ul3 if by_alloc else v3
    om_r = -wa0 + wa1 - wa2 + wa3  # errata 4
    B[_RJRO * W + ln] = P[po + ps * P_JR_PLANT] * om_r
    B[_RJRON * W + ln] = jr * om_r
    frozen = (not adapt_on) | (freeze_mode & sat & limits_on)
    B[_RFROZ * W + ln] = 1.0 if frozen else 0.0
    B[_RSAT * W + ln] = 1.0 if sat else 0.0
    B[_RUC * W + ln] = u0
    B[(_RUC + 1) * W + ln] = v1
    B[(_RUC + 2) * W + ln] = v2
    B[(_RUC + 3) * W + ln] = v3
    B[_RWC * W + ln] = wc0
    B[(_RWC + 1) * W + ln] = wc1
    B[(_RWC + 2) * W + ln] = wc2
    B[(_RWC + 3) * W + ln] = wc3
    B[_RWA * W + ln] = wa0
    B[(_RWA + 1) * W + ln] = wa1
    B[(_RWA + 2) * W + ln] = wa2
    B[(_RWA + 3) * W + ln] = wa3
    B[_RDHAT * W + ln] = dh0
    B[(_RDHAT + 1) * W + ln] = dh1
    B[(_RDHAT + 2) * W + ln] = dh2
    B[(_RDHAT + 3) * W + ln] = dh3
    for i in range(4):
        B[(_RS + i) * W + ln] = s[i]
        B[(_RQD + i) * W + ln] = qd[i]
        B[(_RQD1 + i) * W + ln] = qd1[i]
        e, sse, mx, le = _err_ch(B[yo + W * (2 + i)], qd[i], P[po + ps * (P_SETTLE_TOL + i)],
                                 t, tc, B[(_RSSE + i) * W + ln], B[(_RMAXABS + i) * W + ln],
                                 B[(_RLEXC + i) * W + ln])
        B[(_RSSE + i) * W + ln] = sse
        B[(_RMAXABS + i) * W + ln] = mx
        B[(_RLEXC + i) * W + ln] = le
        B[(_RFERR + i) * W + ln] = e


@njit(**_JIT)
def _ctrl_lanes_s(B, t, tc):
    for ln in range(W):
        _ctrl_lane(B, ln, t, tc, False)


@njit(**_JIT)
def _ctrl_lanes_d(B, t, tc):
    for ln in range(W):
        _ctrl_lane(B, ln, t, tc, True)


# ------------------------------------------------------------------------------------------------
# Scalar per-lane bookkeeping: initial state, schedule, record, summary
# ------------------------------------------------------------------------------------------------
@njit(**_JIT)
def _init_state(B, ln):
    for i in range(12):
        B[(_RY + i) * W + ln] = B[(P_X0 + i) * W + ln]
    for i in range(4):
        B[(_RY + Y_AHAT + i) * W + ln] = B[(P_AHAT0 + i) * W + ln]
        B[(_RY + Y_DHAT + i) * W + ln] = B[(P_DHAT0 + i) * W + ln]
    y8 = B[(_RY + 8) * W + ln]
    y9 = B[(_RY + 9) * W + ln]
    y10 = B[(_RY + 10) * W + ln]
    y11 = B[(_RY + 11) * W + ln]
    for i in range(8):
        B[(_RY + Y_KAPPA + i) * W + ln] = -(B[(P_LV + 4 * i) * W + ln] * y8
                                           + B[(P_LV + 4 * i + 1) * W + ln] * y9
                                           + B[(P_LV + 4 * i + 2) * W + ln] * y10
                                           + B[(P_LV + 4 * i + 3) * W + ln] * y11)
        B[(_RCHI + i) * W + ln] = B[(P_CHI0 + i) * W + ln]
    for i in range(N_Y):
        B[(_RYT + i) * W + ln] = B[(_RY + i) * W + ln]
    B[_RJRO * W + ln] = 0.0
    B[_RJRON * W + ln] = 0.0
    B[_RFROZ * W + ln] = 0.0 if B[P_ADAPT_ON * W + ln] != 0.0 else 1.0
    B[_RSTAT * W + ln] = 0.0


@njit(**_JIT)
def _init_lane(B, ln):
    _init_state(B, ln)
    B[_RAT * W + ln] = B[P_M * W + ln]
    B[(_RAT + 1) * W + ln] = B[P_IXX * W + ln]
    B[(_RAT + 2) * W + ln] = B[P_IYY * W + ln]
    B[(_RAT + 3) * W + ln] = B[P_IZZ * W + ln]
    for i in range(4):
        B[(_RUA + i) * W + ln] = 0.0
        B[(_RIVCL + i) * W + ln] = 0.0
        B[(_RLRC + i) * W + ln] = 0.0
        B[(_RINTW + i) * W + ln] = 0.0
        B[(_RLEXC + i) * W + ln] = -1.0
        B[(_RSSE + i) * W + ln] = 0.0
        B[(_RMAXABS + i) * W + ln] = 0.0
        B[(_RFERR + i) * W + ln] = 0.0
        B[(_RDHAT + i) * W + ln] = 0.0
    B[_RWMAXC * W + ln] = -math.inf
    B[_RWMINC * W + ln] = math.inf
    B[_RTSAT * W + ln] = 0.0
    B[_RSAT * W + ln] = 0.0
    B[_RSCHED * W + ln] = 0.0


@njit(**_JIT)
def _sched_lanes(B, t):
    """Parameter schedule: at t >= time_j the true a becomes factor_j * a(0)."""
    for ln in range(W):
        n_sched = int(B[P_NSCHED * W + ln])
        nxt = int(B[_RSCHED * W + ln])
        while nxt < n_sched and t >= B[(P_SCHED_T + nxt) * W + ln]:
            f = P_SCHED_F + 4 * nxt
            B[_RAT * W + ln] = B[P_M * W + ln] * B[f * W + ln]
            B[(_RAT + 1) * W + ln] = B[P_IXX * W + ln] * B[(f + 1) * W + ln]
            B[(_RAT + 2) * W + ln] = B[P_IYY * W + ln] * B[(f + 2) * W + ln]
            B[(_RAT + 3) * W + ln] = B[P_IZZ * W + ln] * B[(f + 3) * W + ln]
            nxt += 1
        B[_RSCHED * W + ln] = nxt


@njit(**_JIT)
def _record(B, ln, t, row):
    """One record row of lane ln (flight.fly's record, same values)."""
    row[R_T] = t
    for i in range(N_Y):
        row[R_Y + i] = B[(_RY + i) * W + ln]
    for i in range(N_CHI):
        row[R_CHI + i] = B[(_RCHI + i) * W + ln]
    vl = 0.0
    for i in range(4):
        a_true = B[(_RAT + i) * W + ln]
        s = B[(_RS + i) * W + ln]
        row[R_QD + i] = B[(_RQD + i) * W + ln]
        row[R_QD_DOT + i] = B[(_RQD1 + i) * W + ln]
        row[R_W_CMD + i] = B[(_RWC + i) * W + ln]
        row[R_W_APP + i] = B[(_RWA + i) * W + ln]
        row[R_U_CMD + i] = B[(_RUC + i) * W + ln]
        row[R_U_APP + i] = B[(_RUA + i) * W + ln]
        row[R_DIST + i] = B[(_RD0 + i) * W + ln]
        row[R_DHAT + i] = B[(_RDHAT + i) * W + ln]
        row[R_A_TRUE + i] = a_true
        row[R_S + i] = s
        # V of eq. 13 with D = 0: s'Hs + a~' Gamma1^-1 a~ + D_hat' Gamma2^-1 D_hat
        at = B[(_RY + Y_AHAT + i) * W + ln] - a_true
        vl += a_true * s * s + at * at / B[(P_GAMMA1 + i) * W + ln]
        g2 = B[(P_GAMMA2 + i) * W + ln]
        if g2 > 0.0:
            dh = B[(_RY + Y_DHAT + i) * W + ln]
            vl += dh * dh / g2
    row[R_V] = 0.5 * vl
    row[R_SAT] = B[_RSAT * W + ln]


@njit(**_JIT)
def _lower_bound(B, ln):
    """Cost lower bound of the early stop (settle = max(last excursion, 0))."""
    return _cost_core(B, ln, W, B[_RIVCL * W + ln], B[(_RIVCL + 1) * W + ln],
                      B[(_RIVCL + 2) * W + ln], B[(_RIVCL + 3) * W + ln],
                      B[_RLRC * W + ln], B[(_RLRC + 1) * W + ln], B[(_RLRC + 2) * W + ln],
                      B[(_RLRC + 3) * W + ln],
                      max(B[_RLEXC * W + ln], 0.0), max(B[(_RLEXC + 1) * W + ln], 0.0),
                      max(B[(_RLEXC + 2) * W + ln], 0.0), max(B[(_RLEXC + 3) * W + ln], 0.0))[3]


@njit(**_JIT)
def _finalize(B, ln, status, t_end, n_samples, t_final, tc, S):
    """Summary row of lane ln (flight.fly's epilogue)."""
    S[S_STATUS] = status
    S[S_T_END] = t_end
    for i in range(N_Y):
        S[S_Y + i] = B[(_RY + i) * W + ln]
    for i in range(N_CHI):
        S[S_CHI + i] = B[(_RCHI + i) * W + ln]
    last_sample = (n_samples - 1) * tc
    settle = np.empty(4)
    for i in range(4):
        S[S_IVCL + i] = B[(_RIVCL + i) * W + ln]
        S[S_LRC + i] = B[(_RLRC + i) * W + ln]
        S[S_INTW + i] = B[(_RINTW + i) * W + ln]
        le = B[(_RLEXC + i) * W + ln]
        S[S_LAST_EXC + i] = le
        S[S_SSE + i] = B[(_RSSE + i) * W + ln]
        S[S_MAXABS + i] = B[(_RMAXABS + i) * W + ln]
        S[S_FINAL_ERR + i] = B[(_RFERR + i) * W + ln]
        if status == ST_STOPPED:
            settle[i] = max(le, 0.0)
        elif status != ST_OK or le >= last_sample:
            settle[i] = t_final
        else:
            settle[i] = max(le, 0.0)
    S[S_WMAX_CMD] = B[_RWMAXC * W + ln]
    S[S_WMIN_CMD] = B[_RWMINC * W + ln]
    S[S_T_SAT] = B[_RTSAT * W + ln]
    sivcl, sst, slrs, jtot = _cost_core(
        B, ln, W, B[_RIVCL * W + ln], B[(_RIVCL + 1) * W + ln], B[(_RIVCL + 2) * W + ln],
        B[(_RIVCL + 3) * W + ln], B[_RLRC * W + ln], B[(_RLRC + 1) * W + ln],
        B[(_RLRC + 2) * W + ln], B[(_RLRC + 3) * W + ln], settle[0], settle[1], settle[2],
        settle[3])
    if status != ST_OK and status != ST_STOPPED:
        jtot = jtot + B[P_PENALTY * W + ln] * (2.0 - t_end / t_final)
    if not math.isfinite(jtot):
        jtot = 3.0 * B[P_PENALTY * W + ln]
    S[S_SIVCL] = sivcl
    S[S_SST] = sst
    S[S_SLRS] = slrs
    S[S_J] = jtot
    S[S_N_SAMPLES] = n_samples


# ------------------------------------------------------------------------------------------------
# One block of W flights
# ------------------------------------------------------------------------------------------------
@njit(**_JIT)
def _fly_block(B, dt, ratio, n_steps, record_every, S, R, idx, n_valid, dense):
    """Fly the W lanes of B; lane ln < n_valid is flight idx[ln] (rows S[idx[ln]], R[idx[ln]])."""
    alive = np.zeros(W, dtype=np.bool_)
    any_xy = False
    any_ref = False
    any_sched = False
    any_stop = False
    m1_used = False
    for ln in range(W):
        _init_lane(B, ln)
        alive[ln] = ln < n_valid
        if alive[ln]:
            any_xy = any_xy or B[P_XY_ON * W + ln] != 0.0
            any_sched = any_sched or int(B[P_NSCHED * W + ln]) > 0
            any_stop = any_stop or B[P_STOP_AT * W + ln] < math.inf
            m1_used = m1_used or (B[P_OBS_ON * W + ln] != 0.0 and B[P_OBS_MODEL * W + ln] == 1.0)
            for i in range(4):
                any_ref = any_ref or B[(P_REF_AMP + i) * W + ln] != 0.0
    tc = dt * ratio
    t_final = dt * n_steps
    n_rec_cap = R.shape[1]
    n_alive = n_valid
    n_samples = 0
    n_rec = 0
    h2 = 0.5 * dt
    h6 = dt / 6.0
    k = 0
    while k < n_steps and n_alive > 0:
        t = k * dt
        if any_sched:
            _sched_lanes(B, t)
        if dense:
            _dist_lanes_d(B, t)
        else:
            _dist_lanes_s(B, t)
        _trig_lanes(B, t, any_xy, any_ref)
        if k % ratio == 0:
            if dense:
                _ctrl_lanes_d(B, t, tc)
            else:
                _ctrl_lanes_s(B, t, tc)
            if n_rec < n_rec_cap and n_samples % record_every == 0:
                for ln in range(W):
                    if alive[ln]:
                        _record(B, ln, t, R[idx[ln], n_rec])
                n_rec += 1
            n_samples += 1
            if any_stop and (n_samples & 15) == 0:
                for ln in range(W):
                    if alive[ln]:
                        stop_at = B[P_STOP_AT * W + ln]
                        if stop_at < math.inf and _lower_bound(B, ln) >= stop_at:
                            _finalize(B, ln, ST_STOPPED, t, n_samples, t_final, tc, S[idx[ln]])
                            alive[ln] = False
                            n_alive -= 1
                if n_alive == 0:
                    break
        # ---- one RK4 step with held inputs ----
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, h2, True)
        _set_ds(B, 1)
        _trig_lanes(B, t + h2, any_xy, any_ref)
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, h2, False)
        _trig_lanes(B, t + h2, any_xy, False)
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, dt, False)
        _set_ds(B, 2)
        _trig_lanes(B, t + dt, any_xy, any_ref)
        _deriv_lanes(B, dense, m1_used)
        if dense:
            _combine_lanes_d(B, h6)
        else:
            _combine_lanes_s(B, h6)
        k += 1
        # ---- divergence ----
        for ln in range(W):
            st = B[_RSTAT * W + ln]
            if st != 0.0:
                if alive[ln]:
                    _finalize(B, ln, int(st), k * dt, n_samples, t_final, tc, S[idx[ln]])
                    alive[ln] = False
                    n_alive -= 1
                _init_state(B, ln)  # keep the finished lane finite
    for ln in range(W):
        if alive[ln]:
            _finalize(B, ln, ST_OK, t_final, n_samples, t_final, tc, S[idx[ln]])


@njit(parallel=True, **_JIT)
def fly_batch(P, dt, ratio, n_steps, record_every, S, R):
    """Run every row of P as an independent flight (blocks of W lanes, parallel over blocks).

    ``S`` (n, N_S) receives the summaries; ``R`` (n, n_rec, N_R) the records (n_rec may be 0).
    """
    n = P.shape[0]
    order = np.empty(n, dtype=np.int64)
    ns = 0
    for i in range(n):
        if P[i, P_OBS_BLOCK] != 0.0:
            order[ns] = i
            ns += 1
    nd = 0
    for i in range(n):
        if P[i, P_OBS_BLOCK] == 0.0:
            order[ns + nd] = i
            nd += 1
    nbs = (ns + W - 1) // W
    nbd = (nd + W - 1) // W
    for bi in prange(nbs + nbd):
        if bi < nbs:
            start = bi * W
            cnt = min(W, ns - start)
            dense = False
        else:
            start = ns + (bi - nbs) * W
            cnt = min(W, n - start)
            dense = True
        B = np.zeros(_NROWS * W)
        idx = np.empty(W, dtype=np.int64)
        for ln in range(W):
            src = order[start + min(ln, cnt - 1)]  # pad with the last valid flight
            idx[ln] = src
            for j in range(N_P):
                B[j * W + ln] = P[src, j]
        _fly_block(B, dt, ratio, n_steps, record_every, S, R, idx, cnt, dense)


@njit(**_JIT)
def fly(P, dt, ratio, n_steps, record_every, S, R):
    """One flight (a batch of one): P (N_P,), S (N_S,), R (n_rec, N_R)."""
    B = np.zeros(_NROWS * W)
    for ln in range(W):
        for j in range(N_P):
            B[j * W + ln] = P[j]
    idx = np.zeros(W, dtype=np.int64)
    _fly_block(B, dt, ratio, n_steps, record_every, S.reshape((1, S.shape[0])),
               R.reshape((1, R.shape[0], R.shape[1])), idx, 1, P[P_OBS_BLOCK] == 0.0)


def empty_outputs(n_flights: int, n_rec: int):
    """Allocate summary and record arrays for ``fly_batch``."""
    S = np.zeros((n_flights, N_S))
    R = np.full((n_flights, n_rec, N_R), np.nan)
    return S, R


__all__ = ["fly_batch", "fly", "empty_outputs", "allocation", "allocation_inverse", "derivative",
           "MAX_SCHEDULE", "W"]
