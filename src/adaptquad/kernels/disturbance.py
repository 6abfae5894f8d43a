"""The disturbance: the exosystem chi_dot = A chi, d = C chi (eqs. 43-44), propagated exactly
(chi(t + dt) = expm(A dt) chi(t)), applied while its window t_on <= t < t_off is open.

``block``: A, C and the observer's Lv are block-diagonal (2x2 per output), so the products below
take the sparse path; flights are grouped by it and a block of lanes is all one or the other.
"""

from __future__ import annotations

from numba import njit

from .layout import get, par, part_layout, put

PAR, _, SCR, SUM, REC = part_layout(
    "disturbance",
    params=[
        ("on", 1, "bool", "disturbance on"),
        ("t_on", 1, "s", "window opens"),
        ("t_off", 1, "s", "window closes"),
        ("chi0", 8, "", "exosystem state at t = 0"),
        ("phi", 64, "", "expm(A dt), row-major 8x8"),
        ("C", 32, "", "C, row-major 4x8"),
        ("C_phi_half", 32, "", "C expm(A dt / 2)"),
        ("C_phi", 32, "", "C expm(A dt)"),
        ("block", 1, "bool", "A, C, Lv block-diagonal (sparse path)"),
    ],
    scratch=[
        ("chi", 8, "", "exosystem state"),
        ("d0", 4, "m/s^2, rad/s^2", "d at the step's start"),
        ("d_half", 4, "m/s^2, rad/s^2", "d at the step's middle"),
        ("d1", 4, "m/s^2, rad/s^2", "d at the step's end"),
        ("d_stage", 4, "m/s^2, rad/s^2", "d of the current RK4 stage"),
    ],
    summary=[("chi", 8, "", "final exosystem state")],
    record=[
        ("chi", 8, "", "exosystem state"),
        ("d", 4, "m/s^2, rad/s^2", "true disturbance (accelerations)"),
    ],
)
P_DIST_ON, P_DIST_TON, P_DIST_TOFF = PAR["on"], PAR["t_on"], PAR["t_off"]
P_CHI0, P_PHI, P_C = PAR["chi0"], PAR["phi"], PAR["C"]
P_CPHIH, P_CPHI, P_OBS_BLOCK = PAR["C_phi_half"], PAR["C_phi"], PAR["block"]
_CHI, _D0, _DH, _D1, _DS = SCR["chi"], SCR["d0"], SCR["d_half"], SCR["d1"], SCR["d_stage"]
S_CHI = SUM["chi"]
R_CHI, R_DIST = REC["chi"], REC["d"]

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


@njit(**_INL)
def _d_ch(B, ln, off, i, window, dense):
    """Row i of window * M chi for the 4x8 matrix M at parameter column ``off``."""
    if dense:
        tot = 0.0
        for j in range(8):
            tot += par(B, off + 8 * i + j, ln) * get(B, _CHI + j, ln)
    else:
        j = 2 * i
        o = off + 8 * i + j
        tot = par(B, o, ln) * get(B, _CHI + j, ln) + par(B, o + 1, ln) * get(B, _CHI + j + 1, ln)
    return tot if window else 0.0


@njit(**_INL)
def _d_put(B, ln, row, off, window, dense):
    for i in range(4):
        put(B, row + i, ln, _d_ch(B, ln, off, i, window, dense))


@njit(**_INL)
def prepare(B, ln, t, dense):
    """Once per step: d at t, t + dt/2, t + dt (window of t); stage 1 uses d(t)."""
    win = ((par(B, P_DIST_ON, ln) != 0.0) & (t >= par(B, P_DIST_TON, ln))
           & (t < par(B, P_DIST_TOFF, ln)))
    _d_put(B, ln, _D0, P_C, win, dense)
    _d_put(B, ln, _DH, P_CPHIH, win, dense)
    _d_put(B, ln, _D1, P_CPHI, win, dense)
    for i in range(4):
        put(B, _DS + i, ln, get(B, _D0 + i, ln))


@njit(**_INL)
def stage(B, ln, which):
    """d of RK4 stages 2, 3 (``which`` 1: d(t + dt/2)) and 4 (``which`` 2: d(t + dt))."""
    src = _DH if which == 1 else _D1
    for i in range(4):
        put(B, _DS + i, ln, get(B, src + i, ln))


@njit(**_INL)
def current(B, ln):
    """d of the current stage (4-tuple)."""
    return get(B, _DS, ln), get(B, _DS + 1, ln), get(B, _DS + 2, ln), get(B, _DS + 3, ln)


@njit(**_INL)
def _row(B, ln, i):
    tot = 0.0
    for j in range(8):
        tot += par(B, P_PHI + 8 * i + j, ln) * get(B, _CHI + j, ln)
    return tot


@njit(**_INL)
def _pair(B, ln, i):
    a = get(B, _CHI + i, ln)
    c = get(B, _CHI + i + 1, ln)
    return (par(B, P_PHI + 9 * i, ln) * a + par(B, P_PHI + 9 * i + 1, ln) * c,
            par(B, P_PHI + 9 * i + 8, ln) * a + par(B, P_PHI + 9 * i + 9, ln) * c)


@njit(**_INL)
def _advance_pair(B, ln, i, on):
    """Block path: pair (i, i + 1) depends on itself only, so it is written at once."""
    c0, c1 = _pair(B, ln, i)
    put(B, _CHI + i, ln, c0 if on else get(B, _CHI + i, ln))
    put(B, _CHI + i + 1, ln, c1 if on else get(B, _CHI + i + 1, ln))


@njit(**_INL)
def advance(B, ln, dense):
    """chi(t + dt) = expm(A dt) chi(t) (eq. 43, exact), when the disturbance is on."""
    on = par(B, P_DIST_ON, ln) != 0.0
    if not dense:
        _advance_pair(B, ln, 0, on)
        _advance_pair(B, ln, 2, on)
        _advance_pair(B, ln, 4, on)
        _advance_pair(B, ln, 6, on)
        return
    c0, c1, c2, c3 = _row(B, ln, 0), _row(B, ln, 1), _row(B, ln, 2), _row(B, ln, 3)
    c4, c5, c6, c7 = _row(B, ln, 4), _row(B, ln, 5), _row(B, ln, 6), _row(B, ln, 7)
    put(B, _CHI, ln, c0 if on else get(B, _CHI, ln))
    put(B, _CHI + 1, ln, c1 if on else get(B, _CHI + 1, ln))
    put(B, _CHI + 2, ln, c2 if on else get(B, _CHI + 2, ln))
    put(B, _CHI + 3, ln, c3 if on else get(B, _CHI + 3, ln))
    put(B, _CHI + 4, ln, c4 if on else get(B, _CHI + 4, ln))
    put(B, _CHI + 5, ln, c5 if on else get(B, _CHI + 5, ln))
    put(B, _CHI + 6, ln, c6 if on else get(B, _CHI + 6, ln))
    put(B, _CHI + 7, ln, c7 if on else get(B, _CHI + 7, ln))


@njit(**_INL)
def init(B, ln):
    for i in range(8):
        put(B, _CHI + i, ln, par(B, P_CHI0 + i, ln))


@njit(**_INL)
def record(B, ln, row):
    for i in range(8):
        row[R_CHI + i] = get(B, _CHI + i, ln)
    for i in range(4):
        row[R_DIST + i] = get(B, _D0 + i, ln)


@njit(**_INL)
def summarise(B, ln, S):
    for i in range(8):
        S[S_CHI + i] = get(B, _CHI + i, ln)


@njit(**_INL)
def hold(B, ln, d):
    """Set the current stage's disturbance directly: for tests."""
    for i in range(4):
        put(B, _DS + i, ln, d[i])
