"""The plant: the paper's model (eq. 6), rotor allocation (eq. 5) and the rotor-speed limits.

State: x, y, z, phi, theta, psi and their rates (Euler rates, as eq. 6 treats them). The true
parameters a = [m, Ixx, Iyy, Izz] may step during a flight (the schedule of Sim 1). The plant's
b, d and Jr may differ from those the controller and the observer know (an uncertainty draw).
Also here: the nominal model a_n (the controllers' and the observer's knowledge).
"""

from __future__ import annotations

import math

from numba import njit

from . import vecmath
from .layout import DY, MAX_SCHEDULE, YT, Y, fmax, fmin, get, par, part_layout, put

PAR, STATE, SCR, _, REC = part_layout(
    "plant",
    params=[
        ("m", 1, "kg", "true mass at t = 0"),
        ("Ixx", 1, "kg m^2", "true roll inertia at t = 0"),
        ("Iyy", 1, "kg m^2", "true pitch inertia at t = 0"),
        ("Izz", 1, "kg m^2", "true yaw inertia at t = 0"),
        ("Jr", 1, "kg m^2", "rotor inertia known to the controller and the observer"),
        ("L", 1, "m", "arm length"),
        ("b", 1, "N s^2", "thrust coefficient known to the controller"),
        ("d", 1, "N m s^2", "drag coefficient known to the controller"),
        ("g", 1, "m/s^2", "gravity"),
        ("n_sched", 1, "-", "steps of the parameter schedule"),
        ("sched_t", MAX_SCHEDULE, "s", "schedule times (inf: unused)"),
        ("sched_f", 4 * MAX_SCHEDULE, "-", "factors on a(0) from each time, 4 per step"),
        ("limits_on", 1, "bool", "rotor-speed limits applied"),
        ("w_min", 1, "rad/s", "lowest rotor speed"),
        ("w_max", 1, "rad/s", "highest rotor speed"),
        ("x0", 12, "m, rad, m/s, rad/s", "initial state"),
        ("xy_on", 1, "bool", "integrate x, y (they feed back into nothing)"),
        ("nominal", 4, "kg, kg m^2", "nominal model a_n = [m, Ixx, Iyy, Izz]"),
        ("nominal_inv", 4, "1/kg, 1/(kg m^2)", "1 / a_n"),
        ("b_plant", 1, "N s^2", "the true plant's b"),
        ("d_plant", 1, "N m s^2", "the true plant's d"),
        ("Jr_plant", 1, "kg m^2", "the true plant's Jr"),
        ("plant_alloc", 1, "bool", "b or d of the plant differ from the controller's"),
        ("priority", 1, "bool", "attitude-priority desaturation (limits on)"),
        ("trig_sum", 1, "bool", "the later stages' trig by the angle sum (simulation.trig)"),
    ],
    states=[
        ("pos", 3, "m", "x, y, z"),
        ("ang", 3, "rad", "phi, theta, psi"),
        ("vel", 3, "m/s", "x_dot, y_dot, z_dot"),
        ("rate", 3, "rad/s", "phi_dot, theta_dot, psi_dot"),
    ],
    scratch=[
        ("a_true", 4, "kg, kg m^2", "true [m, Ixx, Iyy, Izz] now"),
        ("a_true_inv", 4, "", "their inverses (once per step, not per stage)"),
        ("u_app", 4, "N, N m", "applied u (held)"),
        ("jro", 1, "kg m^2/s", "Jr Omega_r with the plant's Jr (eq. 6)"),
        ("jro_known", 1, "kg m^2/s", "Jr Omega_r with the known Jr"),
        ("cphi", 1, "", "cos phi of the stage input"),
        ("cth", 1, "", "cos theta"),
        ("sphi", 1, "", "sin phi"),
        ("sth", 1, "", "sin theta"),
        ("cpsi", 1, "", "cos psi"),
        ("spsi", 1, "", "sin psi"),
        ("trig0", 6, "", "the six above at the angle sum's base (simulation.trig)"),
        ("ang0", 3, "rad", "the base's phi, theta, psi"),
        ("sched", 1, "", "next schedule step"),
        ("u_cmd", 4, "N, N m", "commanded u"),
        ("w_cmd", 4, "rad/s", "commanded rotor speeds"),
        ("w_app", 4, "rad/s", "applied rotor speeds"),
        ("sat", 1, "bool", "a rotor command was outside the limits"),
    ],
    record=[
        ("w_cmd", 4, "rad/s", "commanded rotor speeds"),
        ("w_app", 4, "rad/s", "applied rotor speeds"),
        ("u_cmd", 4, "N, N m", "[u1, u2, u3, u4] commanded"),
        ("u_app", 4, "N, N m", "applied (after the rotor limits)"),
        ("a_true", 4, "kg, kg m^2", "true [m, Ixx, Iyy, Izz]"),
        ("sat", 1, "bool", "a rotor command was outside the limits"),
    ],
)
P_M, P_IXX, P_IYY, P_IZZ = PAR["m"], PAR["Ixx"], PAR["Iyy"], PAR["Izz"]
P_JR, P_L, P_B, P_D, P_G = PAR["Jr"], PAR["L"], PAR["b"], PAR["d"], PAR["g"]
P_NSCHED, P_SCHED_T, P_SCHED_F = PAR["n_sched"], PAR["sched_t"], PAR["sched_f"]
P_LIMITS_ON, P_WMIN, P_WMAX = PAR["limits_on"], PAR["w_min"], PAR["w_max"]
P_X0, P_XY_ON = PAR["x0"], PAR["xy_on"]
P_NOMINAL, P_NOMINAL_INV = PAR["nominal"], PAR["nominal_inv"]
P_B_PLANT, P_D_PLANT, P_JR_PLANT = PAR["b_plant"], PAR["d_plant"], PAR["Jr_plant"]
P_PLANT_ALLOC, P_PRIORITY, P_TRIG_SUM = PAR["plant_alloc"], PAR["priority"], PAR["trig_sum"]
# state indices: x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, p, q, r
Y_POS, Y_ANG, Y_VEL, Y_RATE = STATE["pos"], STATE["ang"], STATE["vel"], STATE["rate"]
_AT, _IAT, _UA = SCR["a_true"], SCR["a_true_inv"], SCR["u_app"]
_JRO, _JRON = SCR["jro"], SCR["jro_known"]
_CPHI, _CTH, _SPHI, _STH, _CPSI, _SPSI = (SCR["cphi"], SCR["cth"], SCR["sphi"], SCR["sth"],
                                          SCR["cpsi"], SCR["spsi"])
_TRIG0, _ANG0 = SCR["trig0"], SCR["ang0"]
_SCHED, _UC, _WC, _WA, _SAT = SCR["sched"], SCR["u_cmd"], SCR["w_cmd"], SCR["w_app"], SCR["sat"]
R_W_CMD, R_W_APP, R_U_CMD, R_U_APP = REC["w_cmd"], REC["w_app"], REC["u_cmd"], REC["u_app"]
R_A_TRUE, R_SAT = REC["a_true"], REC["sat"]

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}

# states beyond the 12 above: none (a plant variant, :mod:`.rigid`, declares its own from EXT0)
EXT0 = 0
N_EXT = 0


# ------------------------------------------------------------------------------------------------
# Allocation (eq. 5) and limits
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def alloc_inv(u1, u2, u3, u4, b, d, arm):
    """Squared rotor speeds for [u1..u4] by the inverse of eq. 5 (may be negative)."""
    t = 0.25 / b * u1
    r = 0.5 / (b * arm)
    y = 0.25 / d * u4
    return t - r * u3 - y, t - r * u2 + y, t + r * u3 - y, t + r * u2 + y


@njit(**_INL)
def attitude_priority(w0, w1, w2, w3, t, wmin2, wmax2):
    """Squared rotor commands desaturated with the torques kept: the collective part t is moved
    so that every rotor fits [wmin2, wmax2]; when the torque parts alone span more than that,
    they are scaled down to fit. Returns the four commands and whether any had to change."""
    a0 = w0 - t
    a1 = w1 - t
    a2 = w2 - t
    a3 = w3 - t
    hi = fmax(fmax(a0, a1), fmax(a2, a3))
    lo = fmin(fmin(a0, a1), fmin(a2, a3))
    span = hi - lo
    room = wmax2 - wmin2
    k = room / span if span > room else 1.0
    tt = fmin(t, wmax2 - k * hi)
    tt = fmax(tt, wmin2 - k * lo)
    need = (t + hi > wmax2) | (t + lo < wmin2)
    return tt + k * a0, tt + k * a1, tt + k * a2, tt + k * a3, need


@njit(**_INL)
def alloc(w0, w1, w2, w3, b, d, arm):
    """[u1..u4] from squared rotor speeds (eq. 5)."""
    return (b * (w0 + w1 + w2 + w3), b * arm * (w3 - w1), b * arm * (w2 - w0),
            d * (-w0 + w1 - w2 + w3))


@njit(**_INL)
def allocation_inverse(u1, u2, u3, u4, b, d, arm, w2):
    """Squared rotor speeds for [u1..u4] by the inverse of eq. 5 into ``w2`` (may be < 0)."""
    w2[0], w2[1], w2[2], w2[3] = alloc_inv(u1, u2, u3, u4, b, d, arm)


@njit(**_INL)
def allocation(w2, b, d, arm, u):
    """[u1..u4] from squared rotor speeds ``w2`` (eq. 5) into ``u``."""
    u[0], u[1], u[2], u[3] = alloc(w2[0], w2[1], w2[2], w2[3], b, d, arm)


@njit(**_INL)
def signed_sqrt(x):
    """sign(x) sqrt(|x|) with one root (-0.0 and NaN keep their sign). (LLVM's sqrt, the same
    bits as libm's: numba's math.sqrt is a libm call, which kept the baselines' control loops
    scalar where LLVM did not see that |x| >= 0.)"""
    return math.copysign(vecmath.sqrt(abs(x)), x)


@njit(**_INL)
def rotor(w2, wmin, wmax, wmin2, wmax2, limits_on):
    """One rotor command: (w_cmd, w^2 applied, w applied, outside the limits), branch-free."""
    wc = signed_sqrt(w2)
    c_hi = w2 > wmax2
    c_lo = w2 < wmin2
    w2l = wmax2 if c_hi else (wmin2 if c_lo else w2)
    wal = wmax if c_hi else (wmin if c_lo else wc)
    w2a = w2l if limits_on else w2
    wap = wal if limits_on else wc
    return wc, w2a, wap, (wc > wmax) | (wc < wmin)


@njit(**_INL)
def actuate(B, ln, v0, v1, v2, v3):
    """A control sample's inputs: u1 = v1 / (cos phi cos theta) (errata 2), rotor commands by
    eq. 5, desaturation, limits, the applied u and Jr Omega_r held until the next sample.

    Returns (w^2 commanded (4), w commanded (4), saturated).
    """
    b = par(B, P_B, ln)
    arm = par(B, P_L, ln)
    wmin = par(B, P_WMIN, ln)
    wmax = par(B, P_WMAX, ln)
    wmin2 = wmin * wmin
    wmax2 = wmax * wmax
    limits_on = par(B, P_LIMITS_ON, ln) != 0.0
    cc = get(B, _CPHI, ln) * get(B, _CTH, ln)
    u0 = v0 / cc  # errata 2
    w20, w21, w22, w23 = alloc_inv(u0, v1, v2, v3, b, par(B, P_D, ln), arm)
    p0, p1, p2, p3, need = attitude_priority(w20, w21, w22, w23, 0.25 / b * u0, wmin2, wmax2)
    prio = limits_on & (par(B, P_PRIORITY, ln) != 0.0)
    w20 = p0 if prio else w20
    w21 = p1 if prio else w21
    w22 = p2 if prio else w22
    w23 = p3 if prio else w23
    wc0, w2a0, wa0, sat0 = rotor(w20, wmin, wmax, wmin2, wmax2, limits_on)
    wc1, w2a1, wa1, sat1 = rotor(w21, wmin, wmax, wmin2, wmax2, limits_on)
    wc2, w2a2, wa2, sat2 = rotor(w22, wmin, wmax, wmin2, wmax2, limits_on)
    wc3, w2a3, wa3, sat3 = rotor(w23, wmin, wmax, wmin2, wmax2, limits_on)
    sat = sat0 | sat1 | sat2 | sat3 | (prio & need)  # desaturated counts as saturated
    # the plant's forces from the applied speeds, with the plant's b, d (eq. 5)
    ul0, ul1, ul2, ul3 = alloc(w2a0, w2a1, w2a2, w2a3, par(B, P_B_PLANT, ln),
                               par(B, P_D_PLANT, ln), arm)
    by_alloc = limits_on | (par(B, P_PLANT_ALLOC, ln) != 0.0)
    put(B, _UA, ln, ul0 if by_alloc else u0)
    put(B, _UA + 1, ln, ul1 if by_alloc else v1)
    put(B, _UA + 2, ln, ul2 if by_alloc else v2)
    put(B, _UA + 3, ln, ul3 if by_alloc else v3)
    om_r = -wa0 + wa1 - wa2 + wa3  # errata 4
    put(B, _JRO, ln, par(B, P_JR_PLANT, ln) * om_r)
    put(B, _JRON, ln, par(B, P_JR, ln) * om_r)
    put(B, _SAT, ln, 1.0 if sat else 0.0)
    put(B, _UC, ln, u0)
    put(B, _UC + 1, ln, v1)
    put(B, _UC + 2, ln, v2)
    put(B, _UC + 3, ln, v3)
    put(B, _WC, ln, wc0)
    put(B, _WC + 1, ln, wc1)
    put(B, _WC + 2, ln, wc2)
    put(B, _WC + 3, ln, wc3)
    put(B, _WA, ln, wa0)
    put(B, _WA + 1, ln, wa1)
    put(B, _WA + 2, ln, wa2)
    put(B, _WA + 3, ln, wa3)
    return (w20, w21, w22, w23), (wc0, wc1, wc2, wc3), sat


# ------------------------------------------------------------------------------------------------
# Dynamics (eq. 6)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def accel(g, am1, am2, am3, iam0, iam1, iam2, iam3, cphi, cth, u1, ua1, ua2, ua3, jro, p, q, r):
    """Model acceleration f + g1 u of [z, phi, theta, psi] (eq. 6 / eq. 42, errata 5), for the
    parameters given (the plant's own, or a model's)."""
    a0 = -g + cphi * cth * u1 * iam0
    a1 = (q * r * (am2 - am3) - jro * q + ua1) * iam1
    a2 = (r * p * (am3 - am1) + jro * p + ua2) * iam2
    a3 = (p * q * (am1 - am2) + ua3) * iam3
    return a0, a1, a2, a3


@njit(**_INL)
def deriv(B, ln, dd0, dd1, dd2, dd3):
    """dy/dt of the plant's 12 states at the stage input, disturbance d = (dd0..dd3) (eq. 6)."""
    cphi = get(B, _CPHI, ln)
    cth = get(B, _CTH, ln)
    sphi = get(B, _SPHI, ln)
    sth = get(B, _STH, ln)
    cpsi = get(B, _CPSI, ln)
    spsi = get(B, _SPSI, ln)
    im = get(B, _IAT, ln)
    u1 = get(B, _UA, ln)
    p = get(B, YT + 9, ln)
    q = get(B, YT + 10, ln)
    r = get(B, YT + 11, ln)
    xy = par(B, P_XY_ON, ln) != 0.0
    dy6x = (cphi * sth * cpsi + sphi * spsi) * u1 * im
    dy7x = (cphi * sth * spsi - sphi * cpsi) * u1 * im
    f0, f1, f2, f3 = accel(par(B, P_G, ln), get(B, _AT + 1, ln), get(B, _AT + 2, ln),
                           get(B, _AT + 3, ln), im, get(B, _IAT + 1, ln), get(B, _IAT + 2, ln),
                           get(B, _IAT + 3, ln), cphi, cth, u1, get(B, _UA + 1, ln),
                           get(B, _UA + 2, ln), get(B, _UA + 3, ln), get(B, _JRO, ln), p, q, r)
    put(B, DY, ln, get(B, YT + 6, ln))
    put(B, DY + 1, ln, get(B, YT + 7, ln))
    put(B, DY + 2, ln, get(B, YT + 8, ln))
    put(B, DY + 3, ln, p)
    put(B, DY + 4, ln, q)
    put(B, DY + 5, ln, r)
    put(B, DY + 6, ln, dy6x if xy else 0.0)
    put(B, DY + 7, ln, dy7x if xy else 0.0)
    put(B, DY + 8, ln, f0 + dd0)
    put(B, DY + 9, ln, f1 + dd1)
    put(B, DY + 10, ln, f2 + dd2)
    put(B, DY + 11, ln, f3 + dd3)


@njit(**_INL)
def trig(B, ln, do_xy, after_step_done):
    """libm cos / sin of the stage input's angles (scalar: libm calls do not vectorise).
    ``after_step_done``: the stage input is the state :func:`after_step` just treated (the
    first stage of a step after the first; unused here)."""
    _libm_trig(B, ln, do_xy, do_xy)  # (without x, y nothing reads sin phi, sin theta, psi's)


@njit(**_INL)
def _libm_trig(B, ln, sines, do_xy):
    """libm cos of phi and theta, their sines with ``sines``, psi's cos and sin with ``do_xy``."""
    y3 = get(B, YT + 3, ln)
    y4 = get(B, YT + 4, ln)
    put(B, _CPHI, ln, math.cos(y3))
    put(B, _CTH, ln, math.cos(y4))
    if sines:
        put(B, _SPHI, ln, math.sin(y3))
        put(B, _STH, ln, math.sin(y4))
    if do_xy:
        y5 = get(B, YT + 5, ln)
        put(B, _CPSI, ln, math.cos(y5))
        put(B, _SPSI, ln, math.sin(y5))


# simulation.trig = "angle-sum": libm at every RESYNC-th step's first stage (the base); every
# other stage from the last base by the angle sum, sin(a0 + d) = s0 + (s0 (cos d - 1) + c0 sin d)
# and cos(a0 + d) = c0 + (c0 (cos d - 1) - s0 sin d), with d = a - a0 small (at most one step's
# change of the angle: a stage's, or a step's first stage from the previous step's). Plain
# arithmetic, so the lane loop vectorises where libm's calls keep it scalar; each value within
# 2^-53 of libm's (tests/test_trig_sum.py), re-based on libm every RESYNC steps so that the
# rounding accumulates over at most RESYNC steps (bench/README.md, "The stages' trig").
RESYNC = 16  # steps between two libm bases
INC_MAX = 0.0625  # |d| beyond which (or d not finite) a lane takes libm instead
# Taylor coefficients of sin d (d^3 .. d^9) and cos d - 1 (d^2 .. d^10): for |d| <= 1/16 the
# first omitted terms, d^11 / 11! and d^12 / 12!, are below 1e-19 relative
_S3, _S5, _S7, _S9 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0
_C2, _C4, _C6, _C8, _C10 = -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0


@njit(**_INL)
def angle_sum(a, a0, s0, c0):
    """(sin a, cos a) from s0 = sin a0, c0 = cos a0 for a - a0 small (|a - a0| <= INC_MAX)."""
    d = a - a0
    z = d * d
    sd = d + d * (z * (_S3 + z * (_S5 + z * (_S7 + z * _S9))))
    cm1 = z * (_C2 + z * (_C4 + z * (_C6 + z * (_C8 + z * _C10))))
    return s0 + (s0 * cm1 + c0 * sd), c0 + (c0 * cm1 - s0 * sd)


@njit(**_INL)
def trig_all(B, ln, do_xy):
    """libm cos / sin of the stage input's phi and theta, and of psi with ``do_xy`` (the
    angle sum's base needs both of each angle)."""
    _libm_trig(B, ln, True, do_xy)


@njit(**_INL)
def trig_save(B, ln):
    """The stage input's angles and their trig become the angle sum's base."""
    for i in range(6):
        put(B, _TRIG0 + i, ln, get(B, _CPHI + i, ln))
    for i in range(3):
        put(B, _ANG0 + i, ln, get(B, YT + 3 + i, ln))


@njit(**_INL)
def _far(a, a0):
    return int(not abs(a - a0) <= INC_MAX)  # (a NaN is far)


@njit(**_INL)
def _n_far(B, ln, xy):
    """How many of the stage input's angles (psi's with ``xy``) are too far from the base."""
    far = _far(get(B, YT + 3, ln), get(B, _ANG0, ln)) + _far(get(B, YT + 4, ln),
                                                             get(B, _ANG0 + 1, ln))
    if xy:
        far += _far(get(B, YT + 5, ln), get(B, _ANG0 + 2, ln))
    return far


@njit(**_INL)
def trig_sum(B, ln, xy):
    """The stage input's trig from the base by :func:`angle_sum` (no calls: vectorises).
    Returns how many of its angles are too far from the base (:func:`trig_fix` redoes them)."""
    s3, c3 = angle_sum(get(B, YT + 3, ln), get(B, _ANG0, ln), get(B, _TRIG0 + 2, ln),
                       get(B, _TRIG0, ln))
    s4, c4 = angle_sum(get(B, YT + 4, ln), get(B, _ANG0 + 1, ln), get(B, _TRIG0 + 3, ln),
                       get(B, _TRIG0 + 1, ln))
    put(B, _CPHI, ln, c3)
    put(B, _CTH, ln, c4)
    put(B, _SPHI, ln, s3)
    put(B, _STH, ln, s4)
    if xy:
        s5, c5 = angle_sum(get(B, YT + 5, ln), get(B, _ANG0 + 2, ln), get(B, _TRIG0 + 5, ln),
                           get(B, _TRIG0 + 4, ln))
        put(B, _CPSI, ln, c5)
        put(B, _SPSI, ln, s5)
    return _n_far(B, ln, xy)


@njit(**_INL)
def trig_fix(B, ln, do_xy):
    """libm for a lane whose angles :func:`trig_sum` found too far from the base."""
    if _n_far(B, ln, do_xy) > 0:
        trig_all(B, ln, do_xy)


@njit(**_INL)
def after_step(B, ln):
    """After each RK4 step: nothing (eq. 6 integrates its 12 states directly); 0: no lane for
    :func:`after_step_fix`."""
    return 0


@njit(**_INL)
def after_step_fix(B, ln):
    """Nothing (see :func:`after_step`)."""


# sensors (the rigid body's, :func:`.rigid.measure`): eq. 6's controller sees the true state
@njit(**_INL)
def senses(B, ln):
    """No lane does."""
    return False


@njit(**_INL)
def measure(B, ln, k):
    """At control sample k: nothing."""


@njit(**_INL)
def measure_fast(B, ln, k):
    """Nothing."""


@njit(**_INL)
def measure_delay(B, ln, k):
    """Nothing."""


@njit(**_INL)
def measure_trig(B, ln, fast):
    """Nothing (0: no lane for :func:`measure_trig_fix`)."""
    return 0


@njit(**_INL)
def measure_trig_fix(B, ln):
    """Nothing."""


@njit(**_INL)
def sense_in(B, ln, base, save):
    """The controller's view of rows ``base``: the truth."""


@njit(**_INL)
def sense_out(B, ln):
    """Nothing to put back."""


@njit(**_INL)
def prepare(B, ln):
    """Once per step: the inverses of the true parameters."""
    for i in range(4):
        put(B, _IAT + i, ln, 1.0 / get(B, _AT + i, ln))


@njit(**_INL)
def schedule(B, ln, t):
    """Parameter schedule: at t >= time_j the true a becomes factor_j * a(0)."""
    n_sched = int(par(B, P_NSCHED, ln))
    nxt = int(get(B, _SCHED, ln))
    while nxt < n_sched and t >= par(B, P_SCHED_T + nxt, ln):
        f = P_SCHED_F + 4 * nxt
        put(B, _AT, ln, par(B, P_M, ln) * par(B, f, ln))
        put(B, _AT + 1, ln, par(B, P_IXX, ln) * par(B, f + 1, ln))
        put(B, _AT + 2, ln, par(B, P_IYY, ln) * par(B, f + 2, ln))
        put(B, _AT + 3, ln, par(B, P_IZZ, ln) * par(B, f + 3, ln))
        nxt += 1
    put(B, _SCHED, ln, nxt)


@njit(**_INL)
def reset(B, ln):
    """Initial state and held rotor inputs (also the reset of a finished lane)."""
    for i in range(12):
        put(B, Y + i, ln, par(B, P_X0 + i, ln))
    put(B, _JRO, ln, 0.0)
    put(B, _JRON, ln, 0.0)


@njit(**_INL)
def init(B, ln):
    """Start of a flight: state, true parameters, held inputs."""
    reset(B, ln)
    put(B, _AT, ln, par(B, P_M, ln))
    put(B, _AT + 1, ln, par(B, P_IXX, ln))
    put(B, _AT + 2, ln, par(B, P_IYY, ln))
    put(B, _AT + 3, ln, par(B, P_IZZ, ln))
    for i in range(4):
        put(B, _UA + i, ln, 0.0)
    put(B, _SAT, ln, 0.0)
    put(B, _SCHED, ln, 0.0)


@njit(**_INL)
def record(B, ln, row):
    """The plant's record columns of lane ln into ``row``."""
    for i in range(4):
        row[R_W_CMD + i] = get(B, _WC + i, ln)
        row[R_W_APP + i] = get(B, _WA + i, ln)
        row[R_U_CMD + i] = get(B, _UC + i, ln)
        row[R_U_APP + i] = get(B, _UA + i, ln)
        row[R_A_TRUE + i] = get(B, _AT + i, ln)
    row[R_SAT] = get(B, _SAT, ln)


@njit(**_INL)
def hold(B, ln, a_true, u_app, jr_omega):
    """Set the held inputs directly (true parameters, applied u, Jr Omega_r): for tests."""
    for i in range(4):
        put(B, _AT + i, ln, a_true[i])
        put(B, _IAT + i, ln, 1.0 / a_true[i])
        put(B, _UA + i, ln, u_app[i])
    put(B, _JRO, ln, jr_omega)
    put(B, _JRON, ln, jr_omega)


@njit(**_INL)
def invert_nominal(B, ln, a0, a1, a2, a3):
    """The virtual input v that gives the output accelerations (a0..a3) on the nominal model
    a_n (eq. 6 solved for the inputs; Jr Omega_r measured, no disturbance):
    v = [m_n (g + a0), Ixx_n a1 - q r (Iyy_n - Izz_n) + Jr Omega_r q,
         Iyy_n a2 - r p (Izz_n - Ixx_n) - Jr Omega_r p, Izz_n a3 - p q (Ixx_n - Iyy_n)]."""
    p = get(B, Y + 9, ln)
    q = get(B, Y + 10, ln)
    r = get(B, Y + 11, ln)
    m = par(B, P_NOMINAL, ln)
    ixx = par(B, P_NOMINAL + 1, ln)
    iyy = par(B, P_NOMINAL + 2, ln)
    izz = par(B, P_NOMINAL + 3, ln)
    jro = get(B, _JRON, ln)
    return (m * (par(B, P_G, ln) + a0), ixx * a1 - q * r * (iyy - izz) + jro * q,
            iyy * a2 - r * p * (izz - ixx) - jro * p, izz * a3 - p * q * (ixx - iyy))


@njit(**_INL)
def nominal(B, ln):
    """The nominal model a_n = (m, Ixx, Iyy, Izz)."""
    return (par(B, P_NOMINAL, ln), par(B, P_NOMINAL + 1, ln), par(B, P_NOMINAL + 2, ln),
            par(B, P_NOMINAL + 3, ln))
