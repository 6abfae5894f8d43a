"""A plant variant: the Newton-Euler rigid body, with first-order rotor dynamics, linear drag and
wind (``plant.dynamics = "rigid-body"``; docs/plant.md).

The paper's model (eq. 6, :mod:`.plant`) integrates Euler angles and treats their rates as body
rates. Here the attitude is a unit quaternion q = [w, x, y, z] (body to world, no gimbal
singularity in the plant) and the rates are body rates omega = [p, q, r]:

    p_dot = v,   m v_dot = -m g e3 + R e3 T + R F_drag + m d_z e3
    q_dot = 1/2 q (x) [0, omega]
    I omega_dot = tau - omega x I omega + Jr Omega_r (omega x e3) + I d_att
    tau_m w_dot_i = w_cmd,i - w_i       (when tau_m > 0; else w_i = w_cmd,i)

with T and tau from the rotor speeds by eq. 5 (the plant's b, d), Omega_r = -w1 + w2 - w3 + w4
(errata 4), the disturbance d = [d_z, d_att] of eq. 43 as accelerations (world z; body axes),
and the drag F_drag = -diag(k_lin) v_b - k_rot (sum |w_i|) [v_bx, v_by, 0] of the air-relative
velocity v_b = R^T (v - wind - gust) in body axes (linear body drag and rotor-induced drag). The
gust is seeded turbulence with Dryden spectra, as a sum of sines per axis (built by
:func:`adaptquad.simulate.dryden_sines`), held over each integration step.

The controllers, the observer and the index keep reading the paper's 12 rows: position and
velocity are states; the Euler angles (ZYX, R = Rz(psi) Ry(theta) Rx(phi), psi unwrapped) and
their rates are outputs, computed from q and omega at every stage input (``trig``) and after every
step (``after_step``, which also renormalises q). Their derivative rows are zero.

The gyroscopic torque's sign is the one eq. 5's yaw torques imply, opposite to eq. 6's (a
second-order term: Omega_r is 0 at hover). To second order in the angles and rates this is
eq. 6 (tests/test_rigid.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import vecmath
from .layout import DY, YT, Y, ext_states, fmax, fmin, get, par, part_layout, put
from .plant import (  # noqa: F401  (the plant interface the driver calls: shared with eq. 6)
    _ANG0,
    _AT,
    _CPHI,
    _CPSI,
    _CTH,
    _IAT,
    _JRO,
    _SPHI,
    _SPSI,
    _STH,
    _TRIG0,
    _UA,
    _WA,
    P_B_PLANT,
    P_D_PLANT,
    P_G,
    P_JR_PLANT,
    P_L,
    P_LIMITS_ON,
    P_M,
    P_NSCHED,
    P_TRIG_SUM,
    P_WMAX,
    P_WMIN,
    P_X0,
    P_XY_ON,
    R_U_APP,
    R_W_APP,
    actuate,
    alloc,
    hold,
    invert_nominal,
    nominal,
    schedule,
    trig_save,
)
from .plant import init as _paper_init
from .plant import prepare as _paper_prepare
from .plant import record as _paper_record
from .plant import reset as _paper_reset

N_GUST = 8  # sines per axis of the turbulence
MAX_SENSOR_DELAY = 8  # control periods a measurement may be late
_NSLOT = MAX_SENSOR_DELAY + 1  # the measurements kept (a ring of slots of 12 rows)
PAR, _, SCR, _, REC = part_layout(
    "rigid",
    params=[
        ("tau_m", 1, "s", "rotor time constant (0: rotors follow their commands at once)"),
        ("drag_lin", 3, "N s/m", "linear drag along the body axes"),
        ("drag_rotor", 1, "N s^2/m", "rotor-induced drag: force per (m/s) per (rad/s) summed"),
        ("wind", 3, "m/s", "wind velocity (world frame)"),
        ("gust_on", 1, "bool", "turbulence on"),
        ("gust_amp", 3 * N_GUST, "m/s", "turbulence: amplitudes of the sines, per axis x, y, z"),
        ("gust_cd", 3 * N_GUST, "-", "cos(omega_k dt) of each sine (one step's rotation)"),
        ("gust_sd", 3 * N_GUST, "-", "sin(omega_k dt)"),
        ("gust_s0", 3 * N_GUST, "-", "sin of each sine's phase at t = 0"),
        ("gust_c0", 3 * N_GUST, "-", "cos of it"),
        ("sens_on", 1, "bool", "the controller sees measurements (noise, bias, delay)"),
        ("sens_std", 12, "SI", "white-noise standard deviation of each of the 12 rows"),
        ("sens_bias", 12, "SI", "bias of each of the 12 rows"),
        ("sens_delay", 1, "samples", "measurement delay in whole control periods"),
        ("sens_seed", 1, "-", "the noise's seed (an integer below 2^53)"),
    ],
    scratch=[
        ("gust_s", 3 * N_GUST, "-", "sin(omega_k t + phase_k) at the step's start"),
        ("gust_c", 3 * N_GUST, "-", "cos of it"),
        ("gust", 3, "m/s", "turbulent wind velocity over the step (held)"),
        ("sens_new", 12, "SI", "the measurement of this control sample"),
        ("sens_ring", 12 * _NSLOT, "SI", "the last measurements, slot k mod (MAX_DELAY + 1)"),
        ("sens_meas", 12, "SI", "the measurement the controller sees (held over the period)"),
        ("sens_trig", 6, "-", "cos phi, cos theta, sin phi, sin theta, cos psi, sin psi of it"),
        ("sens_save", 18, "SI", "the true 12 rows and their trig, while the controller runs"),
        ("euler_k", 1, "-", "steps since after_step's last libm Euler angles (angle sum)"),
        ("euler_fix", 1, "-", "1: after_step's angles are redone by libm (after_step_fix)"),
        ("euler_psi", 1, "rad", "psi before after_step (the branch after_step_fix unwraps to)"),
    ],
    record=[("y_meas", 12, "SI", "the measured 12 rows the controller saw (sensors on)")],
)
P_TAU_M, P_DRAG_LIN, P_DRAG_ROTOR, P_WIND = (PAR["tau_m"], PAR["drag_lin"], PAR["drag_rotor"],
                                             PAR["wind"])
P_GUST_ON, P_GUST_AMP, P_GUST_CD, P_GUST_SD = (PAR["gust_on"], PAR["gust_amp"], PAR["gust_cd"],
                                               PAR["gust_sd"])
P_GUST_S0, P_GUST_C0 = PAR["gust_s0"], PAR["gust_c0"]
_GS, _GC, _GUST = SCR["gust_s"], SCR["gust_c"], SCR["gust"]
P_SENS_ON, P_SENS_STD, P_SENS_BIAS = PAR["sens_on"], PAR["sens_std"], PAR["sens_bias"]
P_SENS_DELAY, P_SENS_SEED = PAR["sens_delay"], PAR["sens_seed"]
_SNEW, _SRING, _SMEAS, _STRIG, _SSAVE = (SCR["sens_new"], SCR["sens_ring"], SCR["sens_meas"],
                                         SCR["sens_trig"], SCR["sens_save"])
_EK, _EFIX, _EPSI = SCR["euler_k"], SCR["euler_fix"], SCR["euler_psi"]
R_Y_MEAS = REC["y_meas"]
EXT = ext_states(
    "rigid",
    [
        ("quat", 4, "-", "attitude quaternion [w, x, y, z], body to world"),
        ("omega", 3, "rad/s", "body rates p, q, r"),
        ("rotor", 4, "rad/s", "rotor speeds (states of the rotor lag)"),
    ],
)
EXT0 = EXT.start
N_EXT = EXT.size
Y_QUAT, Y_OMEGA, Y_ROTOR = EXT["quat"], EXT["omega"], EXT["rotor"]

_INL = {"cache": True, "fastmath": False, "error_model": "numpy", "inline": "always"}
_TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------------------------------------------
# Attitude: quaternion <-> ZYX Euler angles, body rates <-> Euler rates
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def rotation(qw, qx, qy, qz):
    """The rotation matrix (row-major, 9 values) of q / |q| (any q != 0)."""
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    return (1.0 - s * (qy * qy + qz * qz), s * (qx * qy - qw * qz), s * (qx * qz + qw * qy),
            s * (qx * qy + qw * qz), 1.0 - s * (qx * qx + qz * qz), s * (qy * qz - qw * qx),
            s * (qx * qz - qw * qy), s * (qy * qz + qw * qx), 1.0 - s * (qx * qx + qy * qy))


@njit(**_INL)
def from_euler(phi, theta, psi):
    """The quaternion of ZYX Euler angles (R = Rz(psi) Ry(theta) Rx(phi))."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


@njit(**_INL)
def _euler(B, ln, base, psi_ref):
    """Euler angles and Euler rates of the quaternion and body rates in rows ``base`` (Y or YT)
    into that state's rows 3-5 and 9-11; psi is unwrapped to the branch nearest ``psi_ref``.
    Returns (cos phi, cos theta, sin phi, sin theta, cos psi, sin psi)."""
    r11, _, _, r21, _, _, r31, r32, r33 = rotation(
        get(B, base + Y_QUAT, ln), get(B, base + Y_QUAT + 1, ln),
        get(B, base + Y_QUAT + 2, ln), get(B, base + Y_QUAT + 3, ln))
    sth = -fmax(-1.0, fmin(1.0, r31))
    cth = vecmath.sqrt(r32 * r32 + r33 * r33)  # >= 0: theta in [-pi/2, pi/2]
    phi = math.atan2(r32, r33)
    theta = math.asin(sth)
    psi = math.atan2(r21, r11)
    psi += _TWO_PI * math.floor((psi_ref - psi) / _TWO_PI + 0.5)
    ic = 1.0 / cth
    sphi, cphi = r32 * ic, r33 * ic
    spsi, cpsi = r21 * ic, r11 * ic
    p = get(B, base + Y_OMEGA, ln)
    q = get(B, base + Y_OMEGA + 1, ln)
    r = get(B, base + Y_OMEGA + 2, ln)
    a = (sphi * q + cphi * r) * ic
    put(B, base + 3, ln, phi)
    put(B, base + 4, ln, theta)
    put(B, base + 5, ln, psi)
    put(B, base + 9, ln, p + sth * a)  # phi_dot = p + (s_phi q + c_phi r) tan(theta)
    put(B, base + 10, ln, cphi * q - sphi * r)
    put(B, base + 11, ln, a)  # psi_dot = (s_phi q + c_phi r) / cos(theta)
    return cphi, cth, sphi, sth, cpsi, spsi


# ------------------------------------------------------------------------------------------------
# Sensors: what the controller sees (docs/plant.md)
# ------------------------------------------------------------------------------------------------
# Counter-based normal deviates: the noise of row i at control sample k depends only on the seed,
# k and i (no generator state: the same in any lane, block or worker). splitmix64's finaliser
# (Steele, Lea and Flood 2014) hashes the counters; Box-Muller turns two hashes into two normals.
_U30, _U27, _U31, _U11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_U1, _U16 = np.uint64(1), np.uint64(16)
_2M53 = 2.0 ** -53


@njit(**_INL)
def _mix(x):
    """splitmix64's finaliser of a uint64 (a bijection; wraps mod 2^64)."""
    x = (x ^ (x >> _U30)) * _MIX1
    x = (x ^ (x >> _U27)) * _MIX2
    return x ^ (x >> _U31)


@njit(**_INL)
def sensor_normals(seed, k, j, fast):
    """The j-th pair (j = 0..5: rows 2j, 2j + 1) of standard normal deviates of control sample
    k for ``seed`` (integers >= 0): Box-Muller of two hashes of (seed, 16 k + 2 j (+ 1)).
    ``fast``: log, sin and cos by :mod:`.vecmath` (vectorises; within a few ulp of libm's)."""
    s = _mix(np.uint64(seed) * _GOLDEN + _U1)
    c = np.uint64(k) * _U16 + np.uint64(2 * j)
    h1 = _mix(s ^ _mix(c))
    h2 = _mix(s ^ _mix(c + _U1))
    u1 = (float(h1 >> _U11) + 1.0) * _2M53  # (0, 1]
    if fast:
        r = vecmath.sqrt(-2.0 * vecmath.log(u1))
        sn, cs = vecmath.sincos_turn53(h2 >> _U11)  # of 2 pi u2
        return r * cs, r * sn
    u2 = float(h2 >> _U11) * _2M53  # [0, 1)
    r = vecmath.sqrt(-2.0 * math.log(u1))
    return r * math.cos(_TWO_PI * u2), r * math.sin(_TWO_PI * u2)


@njit(**_INL)
def senses(B, ln):
    """Whether lane ln's controller sees measurements (sensors on)."""
    return par(B, P_SENS_ON, ln) != 0.0


@njit(**_INL)
def measure(B, ln, k):
    """At control sample k (counted from 0; the same in every lane of a block), before the
    controller: measure the 12 true rows (+ bias + white noise) into ``sens_new``, by libm.
    Then :func:`measure_delay` and :func:`measure_trig`."""
    seed = int(par(B, P_SENS_SEED, ln))
    for j in range(6):
        _measure_pair(B, ln, seed, k, j, False)


@njit(**_INL)
def measure_fast(B, ln, k):
    """:func:`measure` with :func:`sensor_normals`' fast path, in straight-line code that
    vectorises: the six pairs written out, into rows of their own (not the ring's slot of k),
    the flag a constant at each call (a loop of the pairs, stores at rows known only at run
    time, or the flag passed on through one more inlined call each kept the lane loop
    scalar; so did numba's int() of a float, a call: np.uint64 of it is a cast)."""
    seed = np.uint64(par(B, P_SENS_SEED, ln))  # (an integer below 2^53: exact)
    _measure_pair(B, ln, seed, k, 0, True)
    _measure_pair(B, ln, seed, k, 1, True)
    _measure_pair(B, ln, seed, k, 2, True)
    _measure_pair(B, ln, seed, k, 3, True)
    _measure_pair(B, ln, seed, k, 4, True)
    _measure_pair(B, ln, seed, k, 5, True)


@njit(**_INL)
def _measure_pair(B, ln, seed, k, j, fast):
    """Rows 2j and 2j + 1 of the measurement."""
    n0, n1 = sensor_normals(seed, k, j, fast)
    i = 2 * j
    put(B, _SNEW + i, ln, get(B, Y + i, ln) + par(B, P_SENS_BIAS + i, ln)
        + par(B, P_SENS_STD + i, ln) * n0)
    put(B, _SNEW + i + 1, ln, get(B, Y + i + 1, ln) + par(B, P_SENS_BIAS + i + 1, ln)
        + par(B, P_SENS_STD + i + 1, ln) * n1)


@njit(**_INL)
def measure_delay(B, ln, k):
    """Sample k's measurement into the ring's slot k; the measurement of ``sens_delay``
    samples before (of sample 0 while there is none that old) becomes the one the controller
    sees until the next sample (a lane's own slot: a loop of its own)."""
    _copy(B, ln, _SRING + 12 * (k % _NSLOT), _SNEW, 12)
    kd = max(k - int(par(B, P_SENS_DELAY, ln)), 0)
    _copy(B, ln, _SMEAS, _SRING + 12 * (kd % _NSLOT), 12)


@njit(**_INL)
def measure_trig(B, ln, fast):
    """The cosines and sines of the held measurement's Euler angles; ``fast``: by
    :func:`.vecmath.sincos`, 1 for a lane beyond its range (:func:`measure_trig_fix` takes
    it), else 0."""
    phi, theta, psi = _meas_angles(B, ln)
    if not fast:
        _meas_trig_libm(B, ln, phi, theta, psi)
        return 0
    sp, cp = vecmath.sincos(phi)
    st, ct = vecmath.sincos(theta)
    ss, cs = vecmath.sincos(psi)
    _put_meas_trig(B, ln, cp, ct, sp, st, cs, ss)
    return 1 if _meas_far(phi, theta, psi) else 0


@njit(**_INL)
def measure_trig_fix(B, ln):
    """libm's trig for a lane :func:`measure_trig` could not take."""
    phi, theta, psi = _meas_angles(B, ln)
    if _meas_far(phi, theta, psi):
        _meas_trig_libm(B, ln, phi, theta, psi)


@njit(**_INL)
def _meas_angles(B, ln):
    return get(B, _SMEAS + 3, ln), get(B, _SMEAS + 4, ln), get(B, _SMEAS + 5, ln)


@njit(**_INL)
def _meas_far(phi, theta, psi):
    """An angle beyond :func:`.vecmath.sincos`' range."""
    return fmax(fmax(abs(phi), abs(theta)), abs(psi)) > vecmath.SINCOS_LIMIT


@njit(**_INL)
def _meas_trig_libm(B, ln, phi, theta, psi):
    _put_meas_trig(B, ln, math.cos(phi), math.cos(theta), math.sin(phi), math.sin(theta),
                   math.cos(psi), math.sin(psi))


@njit(**_INL)
def _put_meas_trig(B, ln, cphi, cth, sphi, sth, cpsi, spsi):
    put(B, _STRIG, ln, cphi)
    put(B, _STRIG + 1, ln, cth)
    put(B, _STRIG + 2, ln, sphi)
    put(B, _STRIG + 3, ln, sth)
    put(B, _STRIG + 4, ln, cpsi)
    put(B, _STRIG + 5, ln, spsi)


# the trig scratch's six rows (cos phi, cos theta, sin phi, sin theta, cos psi, sin psi) are
# consecutive: copied as one block
if (_CTH, _SPHI, _STH, _CPSI, _SPSI) != tuple(_CPHI + i for i in range(1, 6)):
    raise RuntimeError("plant.py's trig scratch rows are no longer consecutive")


@njit(**_INL)
def _copy(B, ln, dst, src, n):
    """Rows src .. src + n - 1 of lane ln into rows dst .. dst + n - 1."""
    for i in range(n):
        put(B, dst + i, ln, get(B, src + i, ln))


@njit(**_INL)
def sense_in(B, ln, base, save):
    """The controller's view: the held measurement into rows ``base`` + 0..11 (Y at a sample, YT
    in a stage, after the plant's derivative) and its cosines and sines into the trig scratch;
    with ``save``, the true rows and trig first (:func:`sense_out` puts them back)."""
    if par(B, P_SENS_ON, ln) == 0.0:
        return
    if save:
        _copy(B, ln, _SSAVE, base, 12)
        _copy(B, ln, _SSAVE + 12, _CPHI, 6)
    _copy(B, ln, base, _SMEAS, 12)
    _copy(B, ln, _CPHI, _STRIG, 6)


@njit(**_INL)
def sense_out(B, ln):
    """After the control sample's controller, before the index: the true rows Y and trig back."""
    if par(B, P_SENS_ON, ln) == 0.0:
        return
    _copy(B, ln, Y, _SSAVE, 12)
    _copy(B, ln, _CPHI, _SSAVE + 12, 6)


# ------------------------------------------------------------------------------------------------
# The plant interface (see :mod:`.plant`)
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def _rotor(B, ln, i, lag):
    """Rotor i's speed that makes the forces now: the lag's state, or the applied command
    (both loaded, then a select: a load under a condition kept the lane loop scalar)."""
    state = get(B, YT + Y_ROTOR + i, ln)
    applied = get(B, _WA + i, ln)
    return state if lag else applied


@njit(**_INL)
def deriv(B, ln, dd0, dd1, dd2, dd3):
    """dy/dt of the rigid body at the stage input, disturbance d = (dd0..dd3)."""
    qw = get(B, YT + Y_QUAT, ln)
    qx = get(B, YT + Y_QUAT + 1, ln)
    qy = get(B, YT + Y_QUAT + 2, ln)
    qz = get(B, YT + Y_QUAT + 3, ln)
    p = get(B, YT + Y_OMEGA, ln)
    q = get(B, YT + Y_OMEGA + 1, ln)
    r = get(B, YT + Y_OMEGA + 2, ln)
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = rotation(qw, qx, qy, qz)
    lag = par(B, P_TAU_M, ln) > 0.0
    w0 = _rotor(B, ln, 0, lag)
    w1 = _rotor(B, ln, 1, lag)
    w2 = _rotor(B, ln, 2, lag)
    w3 = _rotor(B, ln, 3, lag)
    bp = par(B, P_B_PLANT, ln)
    arm = par(B, P_L, ln)
    # eq. 5 with the plant's b, d from the rotor states (w |w|: w^2 for w >= 0)
    l0, l1, l2, l3 = alloc(w0 * abs(w0), w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), bp,
                           par(B, P_D_PLANT, ln), arm)
    # (loads first, then selects: see _rotor)
    u0, u1, u2, u3, jro_a = (get(B, _UA, ln), get(B, _UA + 1, ln), get(B, _UA + 2, ln),
                             get(B, _UA + 3, ln), get(B, _JRO, ln))
    thrust = l0 if lag else u0
    tx = l1 if lag else u1
    ty = l2 if lag else u2
    tz = l3 if lag else u3
    jro_l = par(B, P_JR_PLANT, ln) * (-w0 + w1 - w2 + w3)  # errata 4
    jro = jro_l if lag else jro_a
    # drag of the air-relative velocity, in body axes
    vx = get(B, YT + 6, ln)
    vy = get(B, YT + 7, ln)
    vz = get(B, YT + 8, ln)
    ax_ = vx - par(B, P_WIND, ln) - get(B, _GUST, ln)
    ay_ = vy - par(B, P_WIND + 1, ln) - get(B, _GUST + 1, ln)
    az_ = vz - par(B, P_WIND + 2, ln) - get(B, _GUST + 2, ln)
    vbx = r11 * ax_ + r21 * ay_ + r31 * az_
    vby = r12 * ax_ + r22 * ay_ + r32 * az_
    vbz = r13 * ax_ + r23 * ay_ + r33 * az_
    kr = par(B, P_DRAG_ROTOR, ln) * (abs(w0) + abs(w1) + abs(w2) + abs(w3))
    fbx = -(par(B, P_DRAG_LIN, ln) + kr) * vbx
    fby = -(par(B, P_DRAG_LIN + 1, ln) + kr) * vby
    fbz = -par(B, P_DRAG_LIN + 2, ln) * vbz + thrust
    im = get(B, _IAT, ln)
    put(B, DY, ln, vx)
    put(B, DY + 1, ln, vy)
    put(B, DY + 2, ln, vz)
    put(B, DY + 3, ln, 0.0)  # Euler angles and rates: outputs, not states
    put(B, DY + 4, ln, 0.0)
    put(B, DY + 5, ln, 0.0)
    put(B, DY + 6, ln, (r11 * fbx + r12 * fby + r13 * fbz) * im)
    put(B, DY + 7, ln, (r21 * fbx + r22 * fby + r23 * fbz) * im)
    put(B, DY + 8, ln, (r31 * fbx + r32 * fby + r33 * fbz) * im - par(B, P_G, ln) + dd0)
    put(B, DY + 9, ln, 0.0)
    put(B, DY + 10, ln, 0.0)
    put(B, DY + 11, ln, 0.0)
    # q_dot = 1/2 q (x) [0, omega]
    put(B, DY + Y_QUAT, ln, -0.5 * (qx * p + qy * q + qz * r))
    put(B, DY + Y_QUAT + 1, ln, 0.5 * (qw * p + qy * r - qz * q))
    put(B, DY + Y_QUAT + 2, ln, 0.5 * (qw * q + qz * p - qx * r))
    put(B, DY + Y_QUAT + 3, ln, 0.5 * (qw * r + qx * q - qy * p))
    # Euler's equations with the rotors' gyroscopic torque +Jr Omega_r (omega x e3): the sign
    # eq. 5's yaw torques imply (rotors 2, 4 spin clockwise, so the rotors' angular momentum is
    # -Jr Omega_r e3); eq. 6 prints the opposite sign (docs/paper-deviations.md)
    a1 = get(B, _AT + 1, ln)
    a2 = get(B, _AT + 2, ln)
    a3 = get(B, _AT + 3, ln)
    put(B, DY + Y_OMEGA, ln, (q * r * (a2 - a3) + jro * q + tx) * get(B, _IAT + 1, ln) + dd1)
    put(B, DY + Y_OMEGA + 1, ln, (r * p * (a3 - a1) - jro * p + ty) * get(B, _IAT + 2, ln) + dd2)
    put(B, DY + Y_OMEGA + 2, ln, (p * q * (a1 - a2) + tz) * get(B, _IAT + 3, ln) + dd3)
    itau = 1.0 / par(B, P_TAU_M, ln)
    for i in range(4):
        d = (get(B, _WA + i, ln) - get(B, YT + Y_ROTOR + i, ln)) * itau
        put(B, DY + Y_ROTOR + i, ln, d if lag else 0.0)


@njit(**_INL)
def trig(B, ln, do_xy, after_step_done):
    """The stage input's Euler angles, their rates and their cosines and sines (every stage:
    the rigid body always moves in x, y). With ``after_step_done`` the stage input is the state
    :func:`after_step` treated (then copied into YT): its rows and the trig scratch already
    hold exactly these values (the same arithmetic on the same quaternion; psi's branch is the
    one after_step chose), so nothing is recomputed."""
    if after_step_done:
        return
    _stash_trig(B, ln, _euler(B, ln, YT, get(B, Y + 5, ln)))


# simulation.trig = "angle-sum" (the default, "auto"): a stage's Euler angles by their difference
# from the step's start (after_step's: the same difference from the step before, by libm every
# REBASE-th step), d = atan2(sin(a - a0), cos(a - a0)) with sin and
# cos of the difference from the rotation's own sines and cosines and the start's, and atan of a
# small argument by its series: no atan2 / asin calls, so the lane loop vectorises (libm for a
# lane whose angle moved more than INC_MAX). A base every step (RESYNC = 1): the driver's
# first stage of a step takes the values after_step (or init, reset) made.
RESYNC = 1
INC_MAX = 0.0625  # |tan(a - a0)| beyond which (or not finite, or cos(a - a0) <= 0) libm
# atan t = t - t^3/3 + ... - t^15/15 ...: for |t| <= 1/16 the first omitted term, t^15 / 15, is
# below 2^-56 relative
_A3, _A5, _A7, _A9, _A11, _A13 = (-1.0 / 3.0, 1.0 / 5.0, -1.0 / 7.0, 1.0 / 9.0, -1.0 / 11.0,
                                  1.0 / 13.0)


@njit(**_INL)
def _atan_near(sd, cd):
    """atan2(sd, cd) for cd > 0 and |sd / cd| <= INC_MAX (the series of atan), and whether the
    lane is too far for it (1) or not (0)."""
    t = sd / cd
    z = t * t
    far = int(not (abs(t) <= INC_MAX and cd > 0.0))  # (a NaN is far)
    return t + t * (z * (_A3 + z * (_A5 + z * (_A7 + z * (_A9 + z * (_A11 + z * _A13)))))), far


@njit(**_INL)
def trig_all(B, ln, do_xy):
    """A step's first stage: its input is the state after_step (or init, reset) treated, whose
    Euler rows and trig are already in place."""


@njit(**_INL)
def trig_sum(B, ln, xy):
    """A stage input's Euler angles, rates and trig, the angles by their difference from the
    step's start (no calls: vectorises). Returns 1 if the lane is too far (:func:`trig_fix`)."""
    return _near(B, ln, YT)


@njit(**_INL)
def _near(B, ln, base):
    """:func:`_euler` of the state in rows ``base`` with the angles by their difference from the
    step's start (the angle sum's base, :func:`trig_save`); 1 if too far from it, else 0."""
    r11, _, _, r21, _, _, r31, r32, r33 = rotation(
        get(B, base + Y_QUAT, ln), get(B, base + Y_QUAT + 1, ln),
        get(B, base + Y_QUAT + 2, ln), get(B, base + Y_QUAT + 3, ln))
    sth = -fmax(-1.0, fmin(1.0, r31))
    cth = vecmath.sqrt(r32 * r32 + r33 * r33)
    ic = 1.0 / cth
    sphi, cphi = r32 * ic, r33 * ic
    spsi, cpsi = r21 * ic, r11 * ic
    c0f = get(B, _TRIG0, ln)
    c0t = get(B, _TRIG0 + 1, ln)
    s0f = get(B, _TRIG0 + 2, ln)
    s0t = get(B, _TRIG0 + 3, ln)
    c0p = get(B, _TRIG0 + 4, ln)
    s0p = get(B, _TRIG0 + 5, ln)
    dphi, f1 = _atan_near(sphi * c0f - cphi * s0f, cphi * c0f + sphi * s0f)
    dth, f2 = _atan_near(sth * c0t - cth * s0t, cth * c0t + sth * s0t)
    dpsi, f3 = _atan_near(spsi * c0p - cpsi * s0p, cpsi * c0p + spsi * s0p)
    p = get(B, base + Y_OMEGA, ln)
    q = get(B, base + Y_OMEGA + 1, ln)
    r = get(B, base + Y_OMEGA + 2, ln)
    a = (sphi * q + cphi * r) * ic
    put(B, base + 3, ln, get(B, _ANG0, ln) + dphi)
    put(B, base + 4, ln, get(B, _ANG0 + 1, ln) + dth)
    put(B, base + 5, ln, get(B, _ANG0 + 2, ln) + dpsi)  # (psi0 unwrapped: so is psi)
    put(B, base + 9, ln, p + sth * a)
    put(B, base + 10, ln, cphi * q - sphi * r)
    put(B, base + 11, ln, a)
    _stash_trig(B, ln, (cphi, cth, sphi, sth, cpsi, spsi))
    return min(f1 + f2 + f3, 1)


@njit(**_INL)
def trig_fix(B, ln, do_xy):
    """libm (:func:`_euler`) for a lane :func:`trig_sum` found too far from the step's start
    (the test is trig_sum's own, run again; libm then overwrites every row it wrote)."""
    if trig_sum(B, ln, do_xy) > 0:
        _stash_trig(B, ln, _euler(B, ln, YT, get(B, Y + 5, ln)))


@njit(**_INL)
def _stash_trig(B, ln, trig6):
    cphi, cth, sphi, sth, cpsi, spsi = trig6
    put(B, _CPHI, ln, cphi)
    put(B, _CTH, ln, cth)
    put(B, _SPHI, ln, sphi)
    put(B, _STH, ln, sth)
    put(B, _CPSI, ln, cpsi)
    put(B, _SPSI, ln, spsi)


REBASE = 16  # steps between two of after_step's libm Euler angles (angle sum)


@njit(**_INL)
def after_step(B, ln):
    """After each RK4 step: renormalise q; the Euler rows of the new state and their cosines
    and sines (the next step's first stage uses them: :func:`trig`). With the angle sum, the
    angles by their difference from the step's start (no calls: the lane loop vectorises), by
    libm every REBASE-th step (so that the roundings of the chained differences stay within a
    few ulp) and for a lane too far; libm's trig: every step. Returns 1 if the lane's rows are
    to be redone by libm (:func:`after_step_fix`), else 0."""
    qw = get(B, Y + Y_QUAT, ln)
    qx = get(B, Y + Y_QUAT + 1, ln)
    qy = get(B, Y + Y_QUAT + 2, ln)
    qz = get(B, Y + Y_QUAT + 3, ln)
    n = 1.0 / vecmath.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    put(B, Y + Y_QUAT, ln, qw * n)
    put(B, Y + Y_QUAT + 1, ln, qx * n)
    put(B, Y + Y_QUAT + 2, ln, qy * n)
    put(B, Y + Y_QUAT + 3, ln, qz * n)
    put(B, _EPSI, ln, get(B, Y + 5, ln))
    k = get(B, _EK, ln) + 1.0
    rebase = k >= REBASE
    put(B, _EK, ln, 0.0 if rebase else k)
    far = _near(B, ln, Y)
    fix = 1 if (rebase or par(B, P_TRIG_SUM, ln) == 0.0) else far
    put(B, _EFIX, ln, float(fix))
    return fix


@njit(**_INL)
def after_step_fix(B, ln):
    """libm's Euler rows and trig for a lane :func:`after_step` marked (every lane with
    ``simulation.trig = "libm"``: exactly the rows libm gives, whatever after_step wrote)."""
    if get(B, _EFIX, ln) != 0.0:
        _stash_trig(B, ln, _euler(B, ln, Y, get(B, _EPSI, ln)))


@njit(**_INL)
def prepare(B, ln):
    """Once per step: the inverses of the true parameters (eq. 6's), and the turbulence: its
    value at the step's start, held over the step, then each sine rotated by one step (exact
    recurrence: sin and cos of omega_k (t + dt) from those of omega_k t). Straight-line code,
    the sines of a lane without turbulence rotated too (unread): a loop inside the lane loop,
    or a store under a condition, kept the lane loop from vectorising."""
    _paper_prepare(B, ln)
    on = par(B, P_GUST_ON, ln) != 0.0
    g0 = _gust_axis(B, ln, 0)
    g1 = _gust_axis(B, ln, 1)
    g2 = _gust_axis(B, ln, 2)
    put(B, _GUST, ln, g0 if on else 0.0)
    put(B, _GUST + 1, ln, g1 if on else 0.0)
    put(B, _GUST + 2, ln, g2 if on else 0.0)


@njit(**_INL)
def _gust_sine(B, ln, i):
    """Sine i's term of the gust at the step's start; its sin and cos rotated by one step."""
    sn = get(B, _GS + i, ln)
    cs = get(B, _GC + i, ln)
    cd = par(B, P_GUST_CD + i, ln)
    sd = par(B, P_GUST_SD + i, ln)
    put(B, _GS + i, ln, sn * cd + cs * sd)
    put(B, _GC + i, ln, cs * cd - sn * sd)
    return par(B, P_GUST_AMP + i, ln) * sn


if N_GUST != 8:
    raise RuntimeError("_gust_axis sums 8 sines: write out N_GUST terms")


@njit(**_INL)
def _gust_axis(B, ln, a):
    """Axis a's gust: the sum of its N_GUST sines, in order, written out (a loop of them
    kept the lane loop from vectorising)."""
    i = a * N_GUST
    return (0.0 + _gust_sine(B, ln, i) + _gust_sine(B, ln, i + 1) + _gust_sine(B, ln, i + 2)
            + _gust_sine(B, ln, i + 3) + _gust_sine(B, ln, i + 4) + _gust_sine(B, ln, i + 5)
            + _gust_sine(B, ln, i + 6) + _gust_sine(B, ln, i + 7))


@njit(**_INL)
def hover_speed(B, ln):
    """sqrt(m g / (4 b)) of the plant's m, b (in the limits when they apply)."""
    w = vecmath.sqrt(par(B, P_M, ln) * par(B, P_G, ln) / (4.0 * par(B, P_B_PLANT, ln)))
    wl = fmax(par(B, P_WMIN, ln), fmin(par(B, P_WMAX, ln), w))
    return wl if par(B, P_LIMITS_ON, ln) != 0.0 else w


@njit(**_INL)
def _reset_ext(B, ln):
    """Quaternion and body rates of the initial Euler angles and rates; rotors at hover."""
    phi = par(B, P_X0 + 3, ln)
    theta = par(B, P_X0 + 4, ln)
    psi = par(B, P_X0 + 5, ln)
    qw, qx, qy, qz = from_euler(phi, theta, psi)
    put(B, Y + Y_QUAT, ln, qw)
    put(B, Y + Y_QUAT + 1, ln, qx)
    put(B, Y + Y_QUAT + 2, ln, qy)
    put(B, Y + Y_QUAT + 3, ln, qz)
    dphi = par(B, P_X0 + 9, ln)
    dth = par(B, P_X0 + 10, ln)
    dpsi = par(B, P_X0 + 11, ln)
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    put(B, Y + Y_OMEGA, ln, dphi - sth * dpsi)
    put(B, Y + Y_OMEGA + 1, ln, cphi * dth + sphi * cth * dpsi)
    put(B, Y + Y_OMEGA + 2, ln, -sphi * dth + cphi * cth * dpsi)
    wh = hover_speed(B, ln)
    for i in range(4):
        put(B, Y + Y_ROTOR + i, ln, wh)
        put(B, _WA + i, ln, wh)  # the lag's target until the first control sample
    for i in range(3 * N_GUST):
        put(B, _GS + i, ln, par(B, P_GUST_S0 + i, ln))
        put(B, _GC + i, ln, par(B, P_GUST_C0 + i, ln))
    for a in range(3):
        put(B, _GUST + a, ln, 0.0)
    put(B, _EK, ln, 0.0)


@njit(**_INL)
def reset(B, ln):
    """Initial state (also the reset of a finished lane: its first stage reuses the trig, as
    after a step, so the Euler rows and trig of the reset state are made here)."""
    _paper_reset(B, ln)
    _reset_ext(B, ln)
    _stash_trig(B, ln, _euler(B, ln, Y, get(B, Y + 5, ln)))


@njit(**_INL)
def init(B, ln):
    """Start of a flight (with the angle sum, the first step's first stage takes the trig of
    the initial angles made here, :func:`trig_all`; libm's first stage computes its own)."""
    _paper_init(B, ln)
    _reset_ext(B, ln)
    phi = par(B, P_X0 + 3, ln)
    theta = par(B, P_X0 + 4, ln)
    psi = par(B, P_X0 + 5, ln)
    _stash_trig(B, ln, (math.cos(phi), math.cos(theta), math.sin(phi), math.sin(theta),
                        math.cos(psi), math.sin(psi)))


@njit(**_INL)
def record(B, ln, row):
    """The plant's record columns; with the rotor lag, the applied speeds and forces are the
    rotor states and what they make."""
    _paper_record(B, ln, row)
    if par(B, P_TAU_M, ln) > 0.0:
        w = (get(B, Y + Y_ROTOR, ln), get(B, Y + Y_ROTOR + 1, ln), get(B, Y + Y_ROTOR + 2, ln),
             get(B, Y + Y_ROTOR + 3, ln))
        u = alloc(w[0] * abs(w[0]), w[1] * abs(w[1]), w[2] * abs(w[2]), w[3] * abs(w[3]),
                  par(B, P_B_PLANT, ln), par(B, P_D_PLANT, ln), par(B, P_L, ln))
        for i in range(4):
            row[R_W_APP + i] = w[i]
            row[R_U_APP + i] = u[i]
    if par(B, P_SENS_ON, ln) != 0.0:
        for i in range(12):
            row[R_Y_MEAS + i] = get(B, _SMEAS + i, ln)
