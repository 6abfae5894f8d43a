"""The performance index (eqs. 26-31) and the divergence checks.

Per control sample (the commanded speeds are held over the control period tc): the rotor-limit
violation integral IVCL = sum |w_cmd - w_lim| tc over violations (eq. 26), the rotor energy LRC =
sum w_cmd^2 tc (eq. 30), the last time each output error left its settling band (eq. 28), the
integral of e^2 and max |e|. At the end: SIVCL, SST, SLRS (eqs. 27, 29, 30), each weighted and
divided by its reference scale, J = SIVCL + SST + SLRS (eq. 31), plus the divergence penalty
P (2 - t_div / T) for a diverged flight (a finite, documented penalty).
"""

from __future__ import annotations

import math

from numba import njit

from .layout import (
    ST_ATTITUDE,
    ST_NONFINITE,
    ST_OK,
    ST_RATE,
    ST_SPEED,
    ST_STOPPED,
    Y,
    fmax,
    get,
    par,
    part_layout,
    put,
)
from .plant import P_WMAX, P_WMIN

PAR, _, SCR, SUM, _ = part_layout(
    "index",
    params=[
        ("w_a", 4, "1/(rad/s s)", "weights of the limit violations (eq. 27)"),
        ("w_b", 4, "1/s", "weights of the settling times (eq. 29)"),
        ("w_c", 4, "s/rad^2", "weights of the rotor energy (eq. 30)"),
        ("settle_tol", 4, "m, rad", "settling bands of z, phi, theta, psi"),
        ("norm", 3, "-", "reference scales of SIVCL, SST, SLRS (1: the paper's J)"),
        ("max_angle", 1, "rad", "roll / pitch beyond this: diverged"),
        ("max_speed", 1, "m/s", "linear speed beyond this: diverged"),
        ("max_rate", 1, "rad/s", "angular rate beyond this: diverged"),
        ("stop_at", 1, "-", "stop when the cost's lower bound reaches this (inf: never)"),
        ("penalty", 1, "-", "divergence penalty P"),
    ],
    scratch=[
        ("ivcl", 4, "rad", "running IVCL per rotor"),
        ("lrc", 4, "rad^2/s", "running LRC per rotor"),
        ("intw", 4, "rad", "running integral of |w_cmd|"),
        ("last_exc", 4, "s", "last sample with |e_i| > tol_i (-1: never)"),
        ("sse", 4, "m^2 s, rad^2 s", "running integral of e_i^2"),
        ("maxabs", 4, "m, rad", "running max |e_i|"),
        ("final_err", 4, "m, rad", "e_i at the last sample"),
        ("wmax_cmd", 1, "rad/s", "highest commanded speed"),
        ("wmin_cmd", 1, "rad/s", "lowest commanded speed"),
        ("t_sat", 1, "s", "time with a rotor command outside the limits"),
        ("status", 1, "code", "status after the last step"),
    ],
    summary=[
        ("status", 1, "code", "ST_* code"),
        ("t_end", 1, "s", "end of the flight (or of divergence / early stop)"),
        ("ivcl", 4, "rad", "integral of |w_cmd - w_lim| over violations (eq. 26)"),
        ("lrc", 4, "rad^2/s", "integral of w_cmd^2 (eq. 30, Table 2 LRC)"),
        ("intw", 4, "rad", "integral of |w_cmd|"),
        ("last_exc", 4, "s", "last sample time with |e_i| > tol_i (-1: never)"),
        ("sse", 4, "m^2 s, rad^2 s", "integral of e_i^2"),
        ("maxabs", 4, "m, rad", "max |e_i|"),
        ("final_err", 4, "m, rad", "e_i at the last control sample"),
        ("wmax_cmd", 1, "rad/s", "highest commanded speed"),
        ("wmin_cmd", 1, "rad/s", "lowest commanded speed"),
        ("t_sat", 1, "s", "time with at least one rotor command outside the limits"),
        ("sivcl", 1, "-", "SIVCL (eq. 27), normalised"),
        ("sst", 1, "-", "SST (eq. 29), normalised"),
        ("slrs", 1, "-", "SLRS (eq. 30), normalised"),
        ("J", 1, "-", "J (eq. 31) + divergence penalty"),
        ("n_samples", 1, "-", "control samples taken"),
    ],
)
P_WA, P_WB, P_WC, P_SETTLE_TOL, P_NORM = (PAR["w_a"], PAR["w_b"], PAR["w_c"],
                                          PAR["settle_tol"], PAR["norm"])
P_MAX_ANGLE, P_MAX_SPEED, P_MAX_RATE = PAR["max_angle"], PAR["max_speed"], PAR["max_rate"]
P_STOP_AT, P_PENALTY = PAR["stop_at"], PAR["penalty"]
_IVCL, _LRC, _INTW, _LEXC = SCR["ivcl"], SCR["lrc"], SCR["intw"], SCR["last_exc"]
_SSE, _MAXABS, _FERR = SCR["sse"], SCR["maxabs"], SCR["final_err"]
_WMAXC, _WMINC, _TSAT, _STAT = SCR["wmax_cmd"], SCR["wmin_cmd"], SCR["t_sat"], SCR["status"]
S_STATUS, S_T_END, S_IVCL, S_LRC, S_INTW = (SUM["status"], SUM["t_end"], SUM["ivcl"],
                                            SUM["lrc"], SUM["intw"])
S_LAST_EXC, S_SSE, S_MAXABS, S_FINAL_ERR = (SUM["last_exc"], SUM["sse"], SUM["maxabs"],
                                            SUM["final_err"])
S_WMAX_CMD, S_WMIN_CMD, S_T_SAT = SUM["wmax_cmd"], SUM["wmin_cmd"], SUM["t_sat"]
S_SIVCL, S_SST, S_SLRS, S_J, S_N_SAMPLES = (SUM["sivcl"], SUM["sst"], SUM["slrs"], SUM["J"],
                                            SUM["n_samples"])

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _rotor(B, ln, i, w2, wc, tc, wmin, wmax, wmaxc, wminc):
    """Rotor i's terms of one control sample (eqs. 26, 30)."""
    ivcl = get(B, _IVCL + i, ln)
    hi = wc > wmax
    lo = wc < wmin
    iv_hi = ivcl + (wc - wmax) * tc
    iv_lo = ivcl + (wmin - wc) * tc
    put(B, _IVCL + i, ln, iv_hi if hi else (iv_lo if lo else ivcl))
    put(B, _LRC + i, ln, get(B, _LRC + i, ln) + abs(w2) * tc)
    put(B, _INTW + i, ln, get(B, _INTW + i, ln) + abs(wc) * tc)
    wmaxc = wc if wc > wmaxc else wmaxc
    wminc = wc if wc < wminc else wminc
    return wmaxc, wminc


@njit(**_INL)
def sample(B, ln, t, tc, w2, wc, sat, qd):
    """A control sample's terms: ``w2``, ``wc`` the commanded squared speeds and speeds,
    ``sat`` a rotor outside the limits, ``qd`` the desired outputs (4-tuples)."""
    wmin = par(B, P_WMIN, ln)
    wmax = par(B, P_WMAX, ln)
    wmaxc = get(B, _WMAXC, ln)
    wminc = get(B, _WMINC, ln)
    wmaxc, wminc = _rotor(B, ln, 0, w2[0], wc[0], tc, wmin, wmax, wmaxc, wminc)
    wmaxc, wminc = _rotor(B, ln, 1, w2[1], wc[1], tc, wmin, wmax, wmaxc, wminc)
    wmaxc, wminc = _rotor(B, ln, 2, w2[2], wc[2], tc, wmin, wmax, wmaxc, wminc)
    wmaxc, wminc = _rotor(B, ln, 3, w2[3], wc[3], tc, wmin, wmax, wmaxc, wminc)
    put(B, _WMAXC, ln, wmaxc)
    put(B, _WMINC, ln, wminc)
    tsat = get(B, _TSAT, ln)
    tsn = tsat + tc
    put(B, _TSAT, ln, tsn if sat else tsat)
    for i in range(4):
        e = get(B, Y + 2 + i, ln) - qd[i]
        ae = abs(e)
        put(B, _SSE + i, ln, get(B, _SSE + i, ln) + e * e * tc)
        mx = get(B, _MAXABS + i, ln)
        put(B, _MAXABS + i, ln, ae if ae > mx else mx)
        le = get(B, _LEXC + i, ln)
        put(B, _LEXC + i, ln, t if ae > par(B, P_SETTLE_TOL + i, ln) else le)
        put(B, _FERR + i, ln, e)


@njit(**_INL)
def status(B, ln, st, n_y):
    """Divergence status after a step, branch-free: ``st`` (the controller's verdict) is
    overridden by, in rising order, rate, speed, attitude and a non-finite state."""
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    for i in range(n_y // 4):
        t0 += get(B, Y + 4 * i, ln)
        t1 += get(B, Y + 4 * i + 1, ln)
        t2 += get(B, Y + 4 * i + 2, ln)
        t3 += get(B, Y + 4 * i + 3, ln)
    for i in range(4 * (n_y // 4), n_y):
        t0 += get(B, Y + i, ln)
    tot = (t0 + t1) + (t2 + t3)
    max_angle = par(B, P_MAX_ANGLE, ln)
    max_speed = par(B, P_MAX_SPEED, ln)
    max_rate = par(B, P_MAX_RATE, ln)
    y6 = get(B, Y + 6, ln)
    y7 = get(B, Y + 7, ln)
    y8 = get(B, Y + 8, ln)
    rate = ((abs(get(B, Y + 9, ln)) > max_rate) | (abs(get(B, Y + 10, ln)) > max_rate)
            | (abs(get(B, Y + 11, ln)) > max_rate))
    st = ST_RATE if rate else st
    st = ST_SPEED if y6 * y6 + y7 * y7 + y8 * y8 > max_speed * max_speed else st
    att = (abs(get(B, Y + 3, ln)) >= max_angle) | (abs(get(B, Y + 4, ln)) >= max_angle)
    st = ST_ATTITUDE if att else st
    # tot finite <=> tot * 0 == 0 (inf * 0 and NaN are NaN): math.isfinite without the
    # llvm.is.fpclass call that the loop vectoriser refuses
    st = ST_NONFINITE if not (tot * 0.0 == 0.0) else st
    put(B, _STAT, ln, st)


@njit(**_INL)
def status_of(B, ln):
    return get(B, _STAT, ln)


@njit(**_INL)
def cost(B, ln, st0, st1, st2, st3):
    """Weighted terms of eq. 31 with the settling times given: (SIVCL, SST, SLRS, J), each
    divided by its reference scale."""
    sivcl = 0.0
    sst = 0.0
    slrs = 0.0
    sivcl += par(B, P_WA, ln) * get(B, _IVCL, ln)
    sst += par(B, P_WB, ln) * st0
    slrs += par(B, P_WC, ln) * get(B, _LRC, ln)
    sivcl += par(B, P_WA + 1, ln) * get(B, _IVCL + 1, ln)
    sst += par(B, P_WB + 1, ln) * st1
    slrs += par(B, P_WC + 1, ln) * get(B, _LRC + 1, ln)
    sivcl += par(B, P_WA + 2, ln) * get(B, _IVCL + 2, ln)
    sst += par(B, P_WB + 2, ln) * st2
    slrs += par(B, P_WC + 2, ln) * get(B, _LRC + 2, ln)
    sivcl += par(B, P_WA + 3, ln) * get(B, _IVCL + 3, ln)
    sst += par(B, P_WB + 3, ln) * st3
    slrs += par(B, P_WC + 3, ln) * get(B, _LRC + 3, ln)
    sivcl = sivcl / par(B, P_NORM, ln)
    sst = sst / par(B, P_NORM + 1, ln)
    slrs = slrs / par(B, P_NORM + 2, ln)
    return sivcl, sst, slrs, sivcl + sst + slrs


@njit(**_INL)
def lower_bound(B, ln):
    """The cost's lower bound of the early stop (settling = max(last excursion, 0))."""
    return cost(B, ln, fmax(get(B, _LEXC, ln), 0.0), fmax(get(B, _LEXC + 1, ln), 0.0),
                fmax(get(B, _LEXC + 2, ln), 0.0), fmax(get(B, _LEXC + 3, ln), 0.0))[3]


@njit(**_INL)
def _settle(le, status, last_sample, t_final):
    """Settling time of one output (eq. 28): the last excursion from the band, or the whole
    flight when the output is outside the band at the last sample or the flight diverged."""
    if status == ST_STOPPED:
        return fmax(le, 0.0)
    if status != ST_OK or le >= last_sample:
        return t_final
    return fmax(le, 0.0)


@njit(**_INL)
def summarise(B, ln, status, t_end, n_samples, t_final, tc, S):
    """The index's summary columns of lane ln into the summary row S."""
    S[S_STATUS] = status
    S[S_T_END] = t_end
    last_sample = (n_samples - 1) * tc
    for i in range(4):
        S[S_IVCL + i] = get(B, _IVCL + i, ln)
        S[S_LRC + i] = get(B, _LRC + i, ln)
        S[S_INTW + i] = get(B, _INTW + i, ln)
        S[S_LAST_EXC + i] = get(B, _LEXC + i, ln)
        S[S_SSE + i] = get(B, _SSE + i, ln)
        S[S_MAXABS + i] = get(B, _MAXABS + i, ln)
        S[S_FINAL_ERR + i] = get(B, _FERR + i, ln)
    S[S_WMAX_CMD] = get(B, _WMAXC, ln)
    S[S_WMIN_CMD] = get(B, _WMINC, ln)
    S[S_T_SAT] = get(B, _TSAT, ln)
    sivcl, sst, slrs, jtot = cost(
        B, ln, _settle(get(B, _LEXC, ln), status, last_sample, t_final),
        _settle(get(B, _LEXC + 1, ln), status, last_sample, t_final),
        _settle(get(B, _LEXC + 2, ln), status, last_sample, t_final),
        _settle(get(B, _LEXC + 3, ln), status, last_sample, t_final))
    if status != ST_OK and status != ST_STOPPED:
        jtot = jtot + par(B, P_PENALTY, ln) * (2.0 - t_end / t_final)
    if not math.isfinite(jtot):
        jtot = 3.0 * par(B, P_PENALTY, ln)
    S[S_SIVCL] = sivcl
    S[S_SST] = sst
    S[S_SLRS] = slrs
    S[S_J] = jtot
    S[S_N_SAMPLES] = n_samples


@njit(**_INL)
def init(B, ln):
    for i in range(4):
        put(B, _IVCL + i, ln, 0.0)
        put(B, _LRC + i, ln, 0.0)
        put(B, _INTW + i, ln, 0.0)
        put(B, _LEXC + i, ln, -1.0)
        put(B, _SSE + i, ln, 0.0)
        put(B, _MAXABS + i, ln, 0.0)
        put(B, _FERR + i, ln, 0.0)
    put(B, _WMAXC, ln, -math.inf)
    put(B, _WMINC, ln, math.inf)
    put(B, _TSAT, ln, 0.0)
    put(B, _STAT, ln, 0.0)


@njit(**_INL)
def clear_status(B, ln):
    put(B, _STAT, ln, 0.0)
