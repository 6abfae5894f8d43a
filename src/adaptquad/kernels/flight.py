"""The compiled closed-loop kernel: plant (eq. 6), adaptive controller (eqs. 9-25, corrected),
disturbance observer (eqs. 45-49, corrected), composite control (eq. 54), rotor allocation and
limits (eq. 5) and the performance index (eqs. 26-31), integrated with fixed-step RK4.

This is the only implementation of the closed loop: a single flight is a batch of one. The batch
loop runs in parallel over flights (``prange``); every flight is independent, so results do not
depend on the thread count. Controller output is sampled every ``ratio`` integration steps and
held (zero-order hold); the controller's adaptive states (a_hat, D_hat) and the observer state
(kappa) are continuous-time states integrated by RK4 together with the plant.

Symbols -> code: q = [z, phi, theta, psi]; e = q - q_d; s = e_dot + Lambda e (errata 1);
a_hat = [m, Ixx, Iyy, Izz] estimates; v = [v1, u2, u3, u4] with v1 = cos(phi) cos(theta) u1
(errata 2); Omega_r = -w1 + w2 - w3 + w4 (errata 4); chi exosystem state, kappa observer state,
Lv the observer gain (zeta = Lv [z_dot, phi_dot, theta_dot, psi_dot]).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .layout import (
    MAX_SCHEDULE,
    N_CHI,
    N_R,
    N_S,
    N_Y,
    P_ADAPT_ON,
    P_AHAT0,
    P_ALV,
    P_AMLC,
    P_AW_MODE,
    P_B,
    P_C,
    P_CHI0,
    P_CLV,
    P_CPHI,
    P_CPHIH,
    P_D,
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

# Strict IEEE arithmetic (no fastmath): with fastmath (even a subset without 'nnan'/'ninf') LLVM's
# FMA contraction and reciprocal rewrites depend on where a function is inlined, so the same flight
# gave results differing in the last bits between a process that compiled the kernel fresh and one
# that loaded it from the cache (tests/test_objective.py::test_real_objective_identical_across_
# executors, cold cache). Bit-for-bit reproducibility across processes comes first.
FASTMATH = False
_JIT = {"cache": True, "fastmath": FASTMATH, "error_model": "numpy"}
# the helpers are inlined into ``fly`` at numba-IR level, so no array structs are passed and no
# reference counts are touched in the integration loop
_INL = {**_JIT, "inline": "always"}


# ------------------------------------------------------------------------------------------------
# Rotor allocation (eq. 5)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def allocation_inverse(u1, u2, u3, u4, b, d, arm, w2):
    """Squared rotor speeds for [u1..u4] by the inverse of eq. 5 (may be negative)."""
    t = 0.25 / b * u1
    r = 0.5 / (b * arm)
    y = 0.25 / d * u4
    w2[0] = t - r * u3 - y
    w2[1] = t - r * u2 + y
    w2[2] = t + r * u3 - y
    w2[3] = t + r * u2 + y


@njit(**_INL)
def allocation(w2, b, d, arm, u):
    """[u1..u4] from squared rotor speeds (eq. 5)."""
    u[0] = b * (w2[0] + w2[1] + w2[2] + w2[3])
    u[1] = b * arm * (w2[3] - w2[1])
    u[2] = b * arm * (w2[2] - w2[0])
    u[3] = d * (-w2[0] + w2[1] - w2[2] + w2[3])


@njit(**_INL)
def signed_sqrt(x):
    """sign(x) sqrt(|x|): the commanded rotor speed of a (possibly negative) squared speed."""
    return math.sqrt(x) if x >= 0.0 else -math.sqrt(-x)


# ------------------------------------------------------------------------------------------------
# The adaptive controller (eqs. 14, 20, 21, 23, 24 with errata 1-3, 15)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def control_law(P, y, g, jr_omega, s, qr1, qr2, v):
    """v = Y a_hat + C_gyro q_r_dot - D_hat - K_D s (eq. 21, virtual altitude input v1)."""
    p = y[9]
    q = y[10]
    r = y[11]
    m = y[Y_AHAT]
    ixx = y[Y_AHAT + 1]
    iyy = y[Y_AHAT + 2]
    izz = y[Y_AHAT + 3]
    pr = qr1[1]
    qrr = qr1[2]
    rr = qr1[3]
    # Y a_hat (rows of eq. 20 with C_I = -S(I eta_dot))
    ya0 = m * (qr2[0] + g)
    ya1 = ixx * qr2[1] + izz * qrr * r - iyy * rr * q
    ya2 = iyy * qr2[2] + ixx * rr * p - izz * pr * r
    ya3 = izz * qr2[3] + iyy * pr * q - ixx * qrr * p
    # known gyroscopic part C_gyro q_r_dot = Jr Omega_r [q_r, -p_r, 0] (errata 15)
    v[0] = ya0 - y[Y_DHAT] - P[P_KD] * s[0]
    v[1] = ya1 + jr_omega * qrr - y[Y_DHAT + 1] - P[P_KD + 1] * s[1]
    v[2] = ya2 - jr_omega * pr - y[Y_DHAT + 2] - P[P_KD + 2] * s[2]
    v[3] = ya3 - y[Y_DHAT + 3] - P[P_KD + 3] * s[3]


@njit(**_INL)
def model_params(P, y, a_true, mode, out):
    """Parameters of a model: 0 nominal, 1 the live estimate a_hat, 2 the true values."""
    if mode == 1.0:
        for i in range(4):
            out[i] = y[Y_AHAT + i]
    elif mode == 2.0:
        for i in range(4):
            out[i] = a_true[i]
    else:
        for i in range(4):
            out[i] = P[P_NOMINAL + i]


# ------------------------------------------------------------------------------------------------
# Closed-loop derivative (plant eq. 6 + adaptation + observer)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def tracking_terms(P, t, y, ws):
    """Reference and error terms at time t into ws (no temporaries).

    ws[0:4] s = e_dot + Lambda e; ws[4:8] q_r_dot = q_d_dot - Lambda e;
    ws[8:12] q_r_ddot = q_d_ddot - Lambda e_dot; ws[12:16] q_d; ws[16:20] q_d_dot.
    """
    for i in range(4):
        amp = P[P_REF_AMP + i]
        if amp == 0.0:
            qd = P[P_REF_OFF + i]
            qd1 = 0.0
            qd2 = 0.0
        else:
            w = P[P_REF_OMEGA + i]
            arg = w * t + P[P_REF_PHASE + i]
            sn = math.sin(arg)
            qd = P[P_REF_OFF + i] + amp * sn
            qd1 = amp * w * math.cos(arg)
            qd2 = -amp * w * w * sn
        lam = P[P_LAMBDA + i]
        e = y[2 + i] - qd
        e1 = y[8 + i] - qd1
        ws[i] = e1 + lam * e
        ws[4 + i] = qd1 - lam * e
        ws[8 + i] = qd2 - lam * e1
        ws[12 + i] = qd
        ws[16 + i] = qd1


@njit(**_INL)
def derivative(P, t, y, dy, a_true, u_app, jr_omega, dist, frozen, ws):
    """dy/dt of the RK4 state at time t with held inputs.

    ``u_app`` the applied [u1..u4], ``jr_omega`` = Jr Omega_r of the applied rotor speeds,
    ``dist`` the disturbance accelerations [d1..d4] at t (eq. 6, errata 9), ``ws`` scratch
    (>= 24 floats).
    """
    g = P[P_G]
    m = a_true[0]
    ixx = a_true[1]
    iyy = a_true[2]
    izz = a_true[3]
    im = 1.0 / m
    iixx = 1.0 / ixx
    iiyy = 1.0 / iyy
    iizz = 1.0 / izz
    phi = y[3]
    theta = y[4]
    vz = y[8]
    p = y[9]
    q = y[10]
    r = y[11]
    cphi = math.cos(phi)
    cth = math.cos(theta)
    u1 = u_app[0]
    # plant, eq. 6
    dy[0] = y[6]
    dy[1] = y[7]
    dy[2] = vz
    dy[3] = p
    dy[4] = q
    dy[5] = r
    if P[P_XY_ON] != 0.0:
        sphi = math.sin(phi)
        sth = math.sin(theta)
        cpsi = math.cos(y[5])
        spsi = math.sin(y[5])
        dy[6] = (cphi * sth * cpsi + sphi * spsi) * u1 * im
        dy[7] = (cphi * sth * spsi - sphi * cpsi) * u1 * im
    else:
        dy[6] = 0.0
        dy[7] = 0.0
    dy[8] = -g + cphi * cth * u1 * im + dist[0]
    dy[9] = (q * r * (iyy - izz) - jr_omega * q + u_app[1]) * iixx + dist[1]
    dy[10] = (r * p * (izz - ixx) + jr_omega * p + u_app[2]) * iiyy + dist[2]
    dy[11] = (p * q * (ixx - iyy) + u_app[3]) * iizz + dist[3]

    # adaptive laws (eqs. 23, 24): a_hat_dot = -Gamma1 Y^T s, D_hat_dot = Gamma2 s
    if frozen:
        for i in range(8):
            dy[Y_AHAT + i] = 0.0
    else:
        tracking_terms(P, t, y, ws)
        s0 = ws[0]
        s1 = ws[1]
        s2 = ws[2]
        s3 = ws[3]
        pr = ws[5]
        qrr = ws[6]
        rr = ws[7]
        # Y^T s with the corrected regressor of eq. 20 (errata 2, 3)
        yts0 = (ws[8] + g) * s0
        yts1 = ws[9] * s1 + rr * p * s2 - qrr * p * s3
        yts2 = -rr * q * s1 + ws[10] * s2 + pr * q * s3
        yts3 = qrr * r * s1 - pr * r * s2 + ws[11] * s3
        dy[Y_AHAT] = -P[P_GAMMA1] * yts0
        dy[Y_AHAT + 1] = -P[P_GAMMA1 + 1] * yts1
        dy[Y_AHAT + 2] = -P[P_GAMMA1 + 2] * yts2
        dy[Y_AHAT + 3] = -P[P_GAMMA1 + 3] * yts3
        mode = P[P_AW_MODE]
        if mode == 2.0 or mode == 3.0:
            # parameter projection: no motion outwards at the walls of the box
            for i in range(4):
                ah = y[Y_AHAT + i]
                da = dy[Y_AHAT + i]
                if (ah <= P[P_PROJ_LO + i] and da < 0.0) or (ah >= P[P_PROJ_HI + i] and da > 0.0):
                    dy[Y_AHAT + i] = 0.0
        for i in range(4):
            dy[Y_DHAT + i] = P[P_GAMMA2 + i] * ws[i]

    # disturbance observer (eq. 48, sign corrected: errata 6)
    if P[P_OBS_ON] != 0.0:
        mode = P[P_OBS_MODEL]
        if mode == 1.0:
            am1 = y[Y_AHAT + 1]
            am2 = y[Y_AHAT + 2]
            am3 = y[Y_AHAT + 3]
            iam0 = 1.0 / y[Y_AHAT]
            iam1 = 1.0 / am1
            iam2 = 1.0 / am2
            iam3 = 1.0 / am3
        elif mode == 2.0:
            am1 = ixx
            am2 = iyy
            am3 = izz
            iam0 = im
            iam1 = iixx
            iam2 = iiyy
            iam3 = iizz
        else:
            am1 = P[P_NOMINAL + 1]
            am2 = P[P_NOMINAL + 2]
            am3 = P[P_NOMINAL + 3]
            iam0 = P[P_NOMINAL_INV]
            iam1 = P[P_NOMINAL_INV + 1]
            iam2 = P[P_NOMINAL_INV + 2]
            iam3 = P[P_NOMINAL_INV + 3]
        # model acceleration f + g1 u on the velocity rows (eq. 42, row 2 corrected: errata 5)
        ws[0] = -g + cphi * cth * u1 * iam0
        ws[1] = (q * r * (am2 - am3) - jr_omega * q + u_app[1]) * iam1
        ws[2] = (r * p * (am3 - am1) + jr_omega * p + u_app[2]) * iam2
        ws[3] = (p * q * (am1 - am2) + u_app[3]) * iam3
        ws[4] = vz
        ws[5] = p
        ws[6] = q
        ws[7] = r
        if P[P_OBS_BLOCK] != 0.0:
            # block-diagonal exosystem: one 2x2 block per channel
            for i in range(4):
                j = 2 * i
                vi = ws[4 + i]
                w = ws[i] + P[P_CLV + 5 * i] * vi
                ka = y[Y_KAPPA + j]
                kb = y[Y_KAPPA + j + 1]
                dy[Y_KAPPA + j] = (P[P_AMLC + 9 * j] * ka + P[P_AMLC + 9 * j + 1] * kb
                                   + P[P_ALV + 4 * j + i] * vi - P[P_LV + 4 * j + i] * w)
                dy[Y_KAPPA + j + 1] = (P[P_AMLC + 9 * j + 8] * ka + P[P_AMLC + 9 * j + 9] * kb
                                       + P[P_ALV + 4 * j + 4 + i] * vi
                                       - P[P_LV + 4 * j + 4 + i] * w)
        else:
            # w = acc + C zeta = acc + C Lv vel
            for i in range(4):
                tot = ws[i]
                for j in range(4):
                    tot += P[P_CLV + 4 * i + j] * ws[4 + j]
                ws[8 + i] = tot
            # kappa_dot = (A - Lv C) kappa + A Lv vel - Lv w
            for i in range(8):
                tot = 0.0
                for j in range(8):
                    tot += P[P_AMLC + 8 * i + j] * y[Y_KAPPA + j]
                for j in range(4):
                    tot += P[P_ALV + 4 * i + j] * ws[4 + j] - P[P_LV + 4 * i + j] * ws[8 + j]
                dy[Y_KAPPA + i] = tot
    else:
        for i in range(8):
            dy[Y_KAPPA + i] = 0.0


@njit(**_INL)
def observer_estimate(P, y, dhat):
    """d_hat = C chi_hat with chi_hat = kappa + zeta(x) (eq. 47)."""
    for i in range(4):
        dhat[i] = 0.0
    if P[P_OBS_ON] == 0.0:
        return
    vz = y[8]
    p = y[9]
    q = y[10]
    r = y[11]
    block = P[P_OBS_BLOCK] != 0.0
    for i in range(4):
        tot = 0.0
        j0 = 2 * i if block else 0
        j1 = 2 * i + 2 if block else 8
        for j in range(j0, j1):
            c = P[P_C + 8 * i + j]
            if c != 0.0:
                chi_hat = (y[Y_KAPPA + j] + P[P_LV + 4 * j] * vz + P[P_LV + 4 * j + 1] * p
                           + P[P_LV + 4 * j + 2] * q + P[P_LV + 4 * j + 3] * r)
                tot += c * chi_hat
        dhat[i] = tot


@njit(**_INL)
def disturbance(P, chi, cmat_offset, window, out):
    """out = window * M chi for the 4x8 matrix M stored at ``cmat_offset``."""
    block = P[P_OBS_BLOCK] != 0.0
    for i in range(4):
        tot = 0.0
        if window:
            if block:
                j = 2 * i
                o = cmat_offset + 8 * i + j
                tot = P[o] * chi[j] + P[o + 1] * chi[j + 1]
            else:
                for j in range(8):
                    tot += P[cmat_offset + 8 * i + j] * chi[j]
        out[i] = tot


@njit(**_INL)
def cost_total(P, ivcl, lrc, settle):
    """Weighted terms of eq. 31: returns (SIVCL, SST, SLRS, J), each divided by its norm."""
    sivcl = 0.0
    sst = 0.0
    slrs = 0.0
    for i in range(4):
        sivcl += P[P_WA + i] * ivcl[i]
        sst += P[P_WB + i] * settle[i]
        slrs += P[P_WC + i] * lrc[i]
    sivcl = sivcl / P[P_NORM]
    sst = sst / P[P_NORM + 1]
    slrs = slrs / P[P_NORM + 2]
    return sivcl, sst, slrs, sivcl + sst + slrs


# ------------------------------------------------------------------------------------------------
# One flight
# ------------------------------------------------------------------------------------------------
@njit(**_JIT)
def fly(P, dt, ratio, n_steps, record_every, S, R):
    """Integrate one flight of ``n_steps`` RK4 steps; write the summary S and the record R."""
    y = np.empty(N_Y)
    yt = np.empty(N_Y)
    k1 = np.empty(N_Y)
    k2 = np.empty(N_Y)
    k3 = np.empty(N_Y)
    k4 = np.empty(N_Y)
    chi = np.empty(N_CHI)
    chi_new = np.empty(N_CHI)
    ws = np.zeros(48)
    a_true = np.empty(4)
    u_cmd = np.zeros(4)
    u_app = np.zeros(4)
    v = np.zeros(4)
    w2 = np.zeros(4)
    w2a = np.zeros(4)
    w_cmd = np.zeros(4)
    w_app = np.zeros(4)
    dhat = np.zeros(4)
    d0 = np.zeros(4)
    dh = np.zeros(4)
    d1 = np.zeros(4)
    qd = np.zeros(4)
    qd1 = np.zeros(4)
    s = np.zeros(4)
    qr1 = np.zeros(4)
    qr2 = np.zeros(4)
    gm = np.zeros(4)
    ivcl = np.zeros(4)
    lrc = np.zeros(4)
    intw = np.zeros(4)
    last_exc = np.full(4, -1.0)
    settle = np.zeros(4)
    sse = np.zeros(4)
    maxabs = np.zeros(4)
    ferr = np.zeros(4)

    g = P[P_G]
    b = P[P_B]
    dcoef = P[P_D]
    arm = P[P_L]
    jr = P[P_JR]
    wmin = P[P_WMIN]
    wmax = P[P_WMAX]
    wmin2 = wmin * wmin
    wmax2 = wmax * wmax
    limits_on = P[P_LIMITS_ON] != 0.0
    aw_mode = P[P_AW_MODE]
    adapt_on = P[P_ADAPT_ON] != 0.0
    freeze_mode = aw_mode == 1.0 or aw_mode == 3.0
    proj_mode = aw_mode == 2.0 or aw_mode == 3.0
    dist_on = P[P_DIST_ON] != 0.0
    obs_on = P[P_OBS_ON] != 0.0
    comp_on = obs_on and P[P_OBS_COMP] != 0.0
    tc = dt * ratio
    t_final = dt * n_steps
    stop_at = P[P_STOP_AT]
    check_stop = stop_at < math.inf
    max_angle = P[P_MAX_ANGLE]
    max_speed = P[P_MAX_SPEED]
    max_rate = P[P_MAX_RATE]
    max_est = P[P_MAX_EST]
    n_rec_cap = R.shape[0]
    n_sched = int(P[P_NSCHED])

    # initial state: plant x0, estimates, observer kappa0 = chi_hat(0) - zeta(x0) with chi_hat(0)=0
    for i in range(12):
        y[i] = P[P_X0 + i]
    for i in range(4):
        y[Y_AHAT + i] = P[P_AHAT0 + i]
        y[Y_DHAT + i] = P[P_DHAT0 + i]
        a_true[i] = 0.0
    a_true[0] = P[P_M]
    a_true[1] = P[P_IXX]
    a_true[2] = P[P_IYY]
    a_true[3] = P[P_IZZ]
    for i in range(8):
        y[Y_KAPPA + i] = -(P[P_LV + 4 * i] * y[8] + P[P_LV + 4 * i + 1] * y[9]
                           + P[P_LV + 4 * i + 2] * y[10] + P[P_LV + 4 * i + 3] * y[11])
        chi[i] = P[P_CHI0 + i]

    status = ST_OK
    t_end = t_final
    jr_omega = 0.0
    sat = False
    frozen = not adapt_on
    n_samples = 0
    n_rec = 0
    t_sat = 0.0
    wmax_cmd = -math.inf
    wmin_cmd = math.inf
    sched_next = 0
    m0 = P[P_M]
    i0 = P[P_IXX]
    i1 = P[P_IYY]
    i2 = P[P_IZZ]
    k = 0
    while k < n_steps:
        t = k * dt
        # parameter schedule (steps in m and I; Sim 1)
        while sched_next < n_sched and t >= P[P_SCHED_T + sched_next]:
            f = P_SCHED_F + 4 * sched_next
            a_true[0] = m0 * P[f]
            a_true[1] = i0 * P[f + 1]
            a_true[2] = i1 * P[f + 2]
            a_true[3] = i2 * P[f + 3]
            sched_next += 1
        window = dist_on and t >= P[P_DIST_TON] and t < P[P_DIST_TOFF]
        if k % ratio == 0:
            # ---- control sample: measure, command, hold (zero-order hold) ----
            tracking_terms(P, t, y, ws)
            for i in range(4):
                s[i] = ws[i]
                qr1[i] = ws[4 + i]
                qr2[i] = ws[8 + i]
                qd[i] = ws[12 + i]
                qd1[i] = ws[16 + i]
            control_law(P, y, g, jr_omega, s, qr1, qr2, v)
            if obs_on:
                observer_estimate(P, y, dhat)
                if comp_on:
                    # composite control u_c = u + gamma d_hat, g1 gamma = -g2 (eqs. 52, 54)
                    model_params(P, y, a_true, P[P_GAMMA_MODEL], gm)
                    for i in range(4):
                        v[i] -= gm[i] * dhat[i]
            cc = math.cos(y[3]) * math.cos(y[4])
            u_cmd[0] = v[0] / cc  # u1 = v1 / (cos phi cos theta) (errata 2)
            u_cmd[1] = v[1]
            u_cmd[2] = v[2]
            u_cmd[3] = v[3]
            allocation_inverse(u_cmd[0], u_cmd[1], u_cmd[2], u_cmd[3], b, dcoef, arm, w2)
            sat = False
            for i in range(4):
                wc = signed_sqrt(w2[i])
                w_cmd[i] = wc
                # eqs. 26-27: violation of the commanded speed against [w_min, w_max]
                if wc > wmax:
                    ivcl[i] += (wc - wmax) * tc
                    sat = True
                elif wc < wmin:
                    ivcl[i] += (wmin - wc) * tc
                    sat = True
                lrc[i] += abs(w2[i]) * tc  # eq. 30: integral of w_cmd^2 (Table 2 "LRC")
                intw[i] += abs(wc) * tc
                if wc > wmax_cmd:
                    wmax_cmd = wc
                if wc < wmin_cmd:
                    wmin_cmd = wc
                if limits_on:
                    # clip the squared speed: no square root needed for the thrust
                    if w2[i] > wmax2:
                        w2a[i] = wmax2
                        w_app[i] = wmax
                    elif w2[i] < wmin2:
                        w2a[i] = wmin2
                        w_app[i] = wmin
                    else:
                        w2a[i] = w2[i]
                        w_app[i] = wc
                else:
                    w2a[i] = w2[i]
                    w_app[i] = wc
            if sat:
                t_sat += tc
            if limits_on:
                allocation(w2a, b, dcoef, arm, u_app)
            else:
                for i in range(4):
                    u_app[i] = u_cmd[i]
            jr_omega = jr * (-w_app[0] + w_app[1] - w_app[2] + w_app[3])  # errata 4
            frozen = (not adapt_on) or (freeze_mode and sat and limits_on)
            # tracking-error statistics and settling (last time |e_i| > tol_i)
            for i in range(4):
                e = y[2 + i] - qd[i]
                ae = abs(e)
                sse[i] += e * e * tc
                if ae > maxabs[i]:
                    maxabs[i] = ae
                if ae > P[P_SETTLE_TOL + i]:
                    last_exc[i] = t
                ferr[i] = e
            if n_rec < n_rec_cap and n_samples % record_every == 0:
                row = R[n_rec]
                row[R_T] = t
                for i in range(N_Y):
                    row[R_Y + i] = y[i]
                for i in range(N_CHI):
                    row[R_CHI + i] = chi[i]
                disturbance(P, chi, P_C, window, d0)
                vl = 0.0
                for i in range(4):
                    row[R_QD + i] = qd[i]
                    row[R_QD_DOT + i] = qd1[i]
                    row[R_W_CMD + i] = w_cmd[i]
                    row[R_W_APP + i] = w_app[i]
                    row[R_U_CMD + i] = u_cmd[i]
                    row[R_U_APP + i] = u_app[i]
                    row[R_DIST + i] = d0[i]
                    row[R_DHAT + i] = dhat[i]
                    row[R_A_TRUE + i] = a_true[i]
                    row[R_S + i] = s[i]
                    # V of eq. 13 with D = 0: s'Hs + a~' Gamma1^-1 a~ + D_hat' Gamma2^-1 D_hat
                    at = y[Y_AHAT + i] - a_true[i]
                    vl += a_true[i] * s[i] * s[i] + at * at / P[P_GAMMA1 + i]
                    if P[P_GAMMA2 + i] > 0.0:
                        vl += y[Y_DHAT + i] * y[Y_DHAT + i] / P[P_GAMMA2 + i]
                row[R_V] = 0.5 * vl
                row[R_SAT] = 1.0 if sat else 0.0
                n_rec += 1
            n_samples += 1
            if check_stop and (n_samples & 15) == 0:
                # every 16th sample: stopping a little later changes no PSO decision
                for i in range(4):
                    settle[i] = max(last_exc[i], 0.0)
                lb = cost_total(P, ivcl, lrc, settle)[3]
                if lb >= stop_at:
                    status = ST_STOPPED
                    t_end = t
                    break

        # ---- one RK4 step with held inputs ----
        if dist_on:
            disturbance(P, chi, P_C, window, d0)
            disturbance(P, chi, P_CPHIH, window, dh)
            disturbance(P, chi, P_CPHI, window, d1)
        else:
            for i in range(4):
                d0[i] = 0.0
                dh[i] = 0.0
                d1[i] = 0.0
        h2 = 0.5 * dt
        derivative(P, t, y, k1, a_true, u_app, jr_omega, d0, frozen, ws)
        for i in range(N_Y):
            yt[i] = y[i] + h2 * k1[i]
        derivative(P, t + h2, yt, k2, a_true, u_app, jr_omega, dh, frozen, ws)
        for i in range(N_Y):
            yt[i] = y[i] + h2 * k2[i]
        derivative(P, t + h2, yt, k3, a_true, u_app, jr_omega, dh, frozen, ws)
        for i in range(N_Y):
            yt[i] = y[i] + dt * k3[i]
        derivative(P, t + dt, yt, k4, a_true, u_app, jr_omega, d1, frozen, ws)
        h6 = dt / 6.0
        for i in range(N_Y):
            y[i] = y[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if proj_mode:
            for i in range(4):
                y[Y_AHAT + i] = min(max(y[Y_AHAT + i], P[P_PROJ_LO + i]), P[P_PROJ_HI + i])
        if dist_on:
            # exosystem, exact: chi(t + dt) = expm(A dt) chi(t)
            if P[P_OBS_BLOCK] != 0.0:
                for i in range(0, 8, 2):
                    chi_new[i] = P[P_PHI + 9 * i] * chi[i] + P[P_PHI + 9 * i + 1] * chi[i + 1]
                    chi_new[i + 1] = (P[P_PHI + 9 * i + 8] * chi[i]
                                      + P[P_PHI + 9 * i + 9] * chi[i + 1])
            else:
                for i in range(8):
                    tot = 0.0
                    for j in range(8):
                        tot += P[P_PHI + 8 * i + j] * chi[j]
                    chi_new[i] = tot
            for i in range(8):
                chi[i] = chi_new[i]
        k += 1

        # ---- divergence checks ----
        # one sum over every state: NaN or infinity anywhere makes it non-finite
        # (four accumulators, so the additions do not form one long dependency chain)
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        t3 = 0.0
        for i in range(0, N_Y, 4):
            t0 += y[i]
            t1 += y[i + 1]
            t2 += y[i + 2]
            t3 += y[i + 3]
        tot = (t0 + t1) + (t2 + t3)
        if not math.isfinite(tot):
            status = ST_NONFINITE
        elif abs(y[3]) >= max_angle or abs(y[4]) >= max_angle:
            status = ST_ATTITUDE
        elif y[6] * y[6] + y[7] * y[7] + y[8] * y[8] > max_speed * max_speed:
            status = ST_SPEED
        elif abs(y[9]) > max_rate or abs(y[10]) > max_rate or abs(y[11]) > max_rate:
            status = ST_RATE
        else:
            for i in range(4):
                if abs(y[Y_AHAT + i]) > max_est * abs(P[P_NOMINAL + i]):
                    status = ST_ESTIMATE
        if status != ST_OK:
            t_end = k * dt
            break

    # ---- summary ----
    S[S_STATUS] = status
    S[S_T_END] = t_end
    for i in range(N_Y):
        S[S_Y + i] = y[i]
    for i in range(N_CHI):
        S[S_CHI + i] = chi[i]
    last_sample = (n_samples - 1) * tc
    for i in range(4):
        S[S_IVCL + i] = ivcl[i]
        S[S_LRC + i] = lrc[i]
        S[S_INTW + i] = intw[i]
        S[S_LAST_EXC + i] = last_exc[i]
        S[S_SSE + i] = sse[i]
        S[S_MAXABS + i] = maxabs[i]
        S[S_FINAL_ERR + i] = ferr[i]
        # settling time (eq. 29): last sample outside the band; never settled -> the duration
        if status == ST_STOPPED:
            settle[i] = max(last_exc[i], 0.0)
        elif status != ST_OK or last_exc[i] >= last_sample:
            settle[i] = t_final
        else:
            settle[i] = max(last_exc[i], 0.0)
    S[S_WMAX_CMD] = wmax_cmd
    S[S_WMIN_CMD] = wmin_cmd
    S[S_T_SAT] = t_sat
    sivcl, sst, slrs, jtot = cost_total(P, ivcl, lrc, settle)
    if status != ST_OK and status != ST_STOPPED:
        # finite, documented penalty for a diverged flight: grows the earlier it diverges
        jtot = jtot + P[P_PENALTY] * (2.0 - t_end / t_final)
    if not math.isfinite(jtot):
        # terms overflowed (e.g. absurd gains): keep the cost finite and worse than any penalty
        jtot = 3.0 * P[P_PENALTY]
    S[S_SIVCL] = sivcl
    S[S_SST] = sst
    S[S_SLRS] = slrs
    S[S_J] = jtot
    S[S_N_SAMPLES] = n_samples


@njit(parallel=True, **_JIT)
def fly_batch(P, dt, ratio, n_steps, record_every, S, R):
    """Run every row of P as an independent flight (parallel over flights).

    ``S`` (n, N_S) receives the summaries; ``R`` (n, n_rec, N_R) the records (n_rec may be 0).
    """
    n = P.shape[0]
    for i in prange(n):
        fly(P[i], dt, ratio, n_steps, record_every, S[i], R[i])


def empty_outputs(n_flights: int, n_rec: int):
    """Allocate summary and record arrays for ``fly_batch``."""
    S = np.zeros((n_flights, N_S))
    R = np.full((n_flights, n_rec, N_R), np.nan)
    return S, R


__all__ = ["fly_batch", "fly", "empty_outputs", "allocation", "allocation_inverse", "MAX_SCHEDULE"]
