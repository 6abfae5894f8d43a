"""A reference variant: 3-D position tracking (``[trajectory] kind`` other than "none";
docs/plant.md, "3-D tracking").

The paper's controllers track q_d = [z_d, phi_d, theta_d, psi_d]; x and y go wherever the
attitude takes them. Here an outer loop turns a position trajectory p_d(t) into the desired roll
and pitch of that inner loop, at every control sample (held, like any command):

    a = p_d_ddot + K_v (p_d_dot - p_dot) + K_p (p_d - p) + K_i int (p_d - p) dt
                                                   (x, y; feedforward in z)
    theta_c = atan((a_x cos psi + a_y sin psi) / (g + z_d_ddot))
    phi_c   = atan(cos(theta_c) (a_x sin psi - a_y cos psi) / (g + z_d_ddot))

(the thrust direction of eq. 6's x, y rows for the wanted acceleration, each clipped to
+-max_tilt). A critically damped second-order command filter of bandwidth w_f,

    phi_f_ddot = w_f^2 (phi_c - phi_f) - 2 w_f phi_f_dot        (the same for theta)

supplies phi_d = phi_f and the derivatives phi_d_dot, phi_d_ddot the adaptive law needs (eqs.
14-23 use q_d's first two derivatives); its states are integrated with the plant. z_d comes from
the trajectory with its analytic derivatives; psi_d is constant.

A trajectory is, per axis: an offset, two sines A sin(w t + phase), and minimum-jerk segments
p0 + dp (10 s^3 - 15 s^4 + 6 s^5), s = (t - t0) / T in [0, 1] (rest to rest between waypoints):
a circle, a figure-eight and waypoints are each one of these.
"""

from __future__ import annotations

import math

from numba import njit

from .layout import DY, YT, Y, ext_states, fmax, fmin, get, par, part_layout, put
from .plant import P_G, P_X0
from .reference import hold  # noqa: F401  (q_d, q_d_dot kept for the record as the paper's)
from .reference import record as _outputs_record

MAX_SEGMENTS = 16  # minimum-jerk segments (waypoints - 1)

PAR, _, SCR, _, REC = part_layout(
    "tracking",
    params=[
        ("offset", 3, "m", "p_d offset [x, y, z]"),
        ("amp", 6, "m", "sine amplitudes, two per axis [x1, x2, y1, y2, z1, z2]"),
        ("omega", 6, "rad/s", "their angular frequencies"),
        ("phase", 6, "rad", "their phases"),
        ("n_seg", 1, "-", "minimum-jerk segments"),
        ("seg_t0", MAX_SEGMENTS, "s", "segment start times"),
        ("seg_T", MAX_SEGMENTS, "s", "segment durations"),
        ("seg_p0", 3 * MAX_SEGMENTS, "m", "segment start points, 3 per segment"),
        ("seg_dp", 3 * MAX_SEGMENTS, "m", "segment displacements, 3 per segment"),
        ("yaw", 1, "rad", "psi_d"),
        ("kp", 2, "1/s^2", "outer loop position gains [x, y]"),
        ("kv", 2, "1/s", "outer loop velocity gains [x, y]"),
        ("ki", 2, "1/s^3", "outer loop integral gains [x, y]"),
        ("w_f", 1, "rad/s", "command filter bandwidth"),
        ("max_tilt", 1, "rad", "largest commanded roll or pitch"),
    ],
    scratch=[
        ("sin", 6, "", "sines of the trajectory at the stage time"),
        ("cos", 6, "", "their cosines"),
        ("pd", 9, "m, m/s, m/s^2", "p_d, p_d_dot, p_d_ddot at the stage time"),
        ("cmd", 2, "rad", "phi_c, theta_c (held from the last sample)"),
        ("pd_hold", 6, "m, m/s", "p_d, p_d_dot at the last sample (record)"),
    ],
    record=[
        ("pos_ref", 3, "m", "position reference p_d"),
        ("vel_ref", 3, "m/s", "its rate"),
    ],
)
P_OFF, P_AMP, P_OMEGA, P_PHASE = PAR["offset"], PAR["amp"], PAR["omega"], PAR["phase"]
P_NSEG, P_SEG_T0, P_SEG_T = PAR["n_seg"], PAR["seg_t0"], PAR["seg_T"]
P_SEG_P0, P_SEG_DP = PAR["seg_p0"], PAR["seg_dp"]
P_YAW, P_KP, P_KV, P_KI = PAR["yaw"], PAR["kp"], PAR["kv"], PAR["ki"]
P_WF, P_MAXTILT = PAR["w_f"], PAR["max_tilt"]
_SN, _CS, _PD, _CMD, _PDH = SCR["sin"], SCR["cos"], SCR["pd"], SCR["cmd"], SCR["pd_hold"]
R_POS_REF, R_VEL_REF = REC["pos_ref"], REC["vel_ref"]
EXT = ext_states("tracking", [("filter", 4, "rad, rad/s",
                               "command filter [phi_f, phi_f_dot, theta_f, theta_f_dot]"),
                              ("integral", 2, "m s", "integral of p_d - p [x, y]")],
                 reference=True)
EXT0 = EXT.start
N_EXT = EXT.size
Y_FILT, Y_INT = EXT["filter"], EXT["integral"]

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}


# ------------------------------------------------------------------------------------------------
# The trajectory
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def min_jerk(s):
    """(sigma, sigma', sigma'') of the rest-to-rest minimum-jerk profile at s, clipped to
    [0, 1] (derivatives with respect to s)."""
    u = fmax(0.0, fmin(1.0, s))
    inside = (s > 0.0) & (s < 1.0)
    u2 = u * u
    sig = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
    d1 = u2 * (30.0 + u * (-60.0 + 30.0 * u))
    d2 = u * (60.0 + u * (-180.0 + 120.0 * u))
    return sig, d1 if inside else 0.0, d2 if inside else 0.0


@njit(**_INL)
def _segments(B, ln, t, a):
    """The minimum-jerk segments' (p, p_dot, p_ddot) along axis a at time t: the last segment
    that has started (before the first: its start point)."""
    n = int(par(B, P_NSEG, ln))
    if n == 0:
        return 0.0, 0.0, 0.0
    j = 0
    for k in range(1, n):
        if t >= par(B, P_SEG_T0 + k, ln):
            j = k
    T = par(B, P_SEG_T + j, ln)
    sig, d1, d2 = min_jerk((t - par(B, P_SEG_T0 + j, ln)) / T)
    dp = par(B, P_SEG_DP + 3 * j + a, ln)
    return par(B, P_SEG_P0 + 3 * j + a, ln) + dp * sig, dp * d1 / T, dp * d2 / (T * T)


@njit(**_INL)
def trig(B, ln, t):
    """The trajectory at time t: its sines (libm) and p_d with its two derivatives."""
    for i in range(6):
        if par(B, P_AMP + i, ln) != 0.0:
            arg = par(B, P_OMEGA + i, ln) * t + par(B, P_PHASE + i, ln)
            put(B, _SN + i, ln, math.sin(arg))
            put(B, _CS + i, ln, math.cos(arg))
        else:
            put(B, _SN + i, ln, 0.0)
            put(B, _CS + i, ln, 0.0)
    for a in range(3):
        p, v, acc = _segments(B, ln, t, a)
        p += par(B, P_OFF + a, ln)
        for k in range(2):
            i = 2 * a + k
            amp = par(B, P_AMP + i, ln)
            w = par(B, P_OMEGA + i, ln)
            sn = get(B, _SN + i, ln)
            p += amp * sn
            v += amp * w * get(B, _CS + i, ln)
            acc -= amp * w * w * sn
        put(B, _PD + a, ln, p)
        put(B, _PD + 3 + a, ln, v)
        put(B, _PD + 6 + a, ln, acc)


# ------------------------------------------------------------------------------------------------
# The outer loop and the command filter
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def sample(B, ln):
    """At a control sample: the commanded roll and pitch from the position error (held)."""
    ax = (get(B, _PD + 6, ln) + par(B, P_KV, ln) * (get(B, _PD + 3, ln) - get(B, Y + 6, ln))
          + par(B, P_KP, ln) * (get(B, _PD, ln) - get(B, Y, ln))
          + par(B, P_KI, ln) * get(B, Y + Y_INT, ln))
    ay = (get(B, _PD + 7, ln) + par(B, P_KV + 1, ln) * (get(B, _PD + 4, ln) - get(B, Y + 7, ln))
          + par(B, P_KP + 1, ln) * (get(B, _PD + 1, ln) - get(B, Y + 1, ln))
          + par(B, P_KI + 1, ln) * get(B, Y + Y_INT + 1, ln))
    g = par(B, P_G, ln)
    gz = fmax(g + get(B, _PD + 8, ln), 0.1 * g)  # (a trajectory falling faster than g / 0.9)
    psi = get(B, Y + 5, ln)
    cpsi = math.cos(psi)
    spsi = math.sin(psi)
    tilt = par(B, P_MAXTILT, ln)
    theta_c = fmax(-tilt, fmin(tilt, math.atan((ax * cpsi + ay * spsi) / gz)))
    phi_c = fmax(-tilt, fmin(tilt, math.atan(math.cos(theta_c) * (ax * spsi - ay * cpsi) / gz)))
    put(B, _CMD, ln, phi_c)
    put(B, _CMD + 1, ln, theta_c)
    for i in range(6):
        put(B, _PDH + i, ln, get(B, _PD + i, ln))


@njit(**_INL)
def _filtered(B, ln, k):
    """(angle, rate, acceleration) of the command filter of angle k (0: phi, 1: theta)."""
    wf = par(B, P_WF, ln)
    x = get(B, YT + Y_FILT + 2 * k, ln)
    xd = get(B, YT + Y_FILT + 2 * k + 1, ln)
    return x, xd, wf * wf * (get(B, _CMD + k, ln) - x) - 2.0 * wf * xd


@njit(**_INL)
def deriv(B, ln):
    """The command filter's and the integrators' derivatives at the stage input (the position
    error at the stage time: p_d of ``trig``, p of the stage input)."""
    for k in range(2):
        _, xd, xdd = _filtered(B, ln, k)
        put(B, DY + Y_FILT + 2 * k, ln, xd)
        put(B, DY + Y_FILT + 2 * k + 1, ln, xdd)
        put(B, DY + Y_INT + k, ln, get(B, _PD + k, ln) - get(B, YT + k, ln))


@njit(**_INL)
def desired(B, ln):
    """((q_d), (q_d_dot), (q_d_ddot)) at the stage input: z_d from the trajectory, phi_d and
    theta_d from the command filter, psi_d constant."""
    ph, ph1, ph2 = _filtered(B, ln, 0)
    th, th1, th2 = _filtered(B, ln, 1)
    return ((get(B, _PD + 2, ln), ph, th, par(B, P_YAW, ln)),
            (get(B, _PD + 5, ln), ph1, th1, 0.0),
            (get(B, _PD + 8, ln), ph2, th2, 0.0))


@njit(**_INL)
def active(B, ln):
    """The trajectory is evaluated at every stage."""
    return True


# ------------------------------------------------------------------------------------------------
# Book-keeping
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def reset(B, ln):
    """The command filter at rest at the initial roll and pitch."""
    for k in range(2):
        a = par(B, P_X0 + 3 + k, ln)
        put(B, Y + Y_FILT + 2 * k, ln, a)
        put(B, Y + Y_FILT + 2 * k + 1, ln, 0.0)
        put(B, _CMD + k, ln, a)
        put(B, Y + Y_INT + k, ln, 0.0)


@njit(**_INL)
def init(B, ln):
    reset(B, ln)


@njit(**_INL)
def record(B, ln, row):
    """q_d, q_d_dot in the reference's columns (its ``hold`` keeps them), then p_d, p_d_dot."""
    _outputs_record(B, ln, row)
    for i in range(3):
        row[R_POS_REF + i] = get(B, _PDH + i, ln)
        row[R_VEL_REF + i] = get(B, _PDH + 3 + i, ln)
