"""An independent reference for the rigid-body plant: scipy's DOP853 on the Newton-Euler
equations in adaptquad's conventions, with a rotation-matrix state (adaptquad's kernel uses a
quaternion, RotorPy its own code). Used by tests/test_rigid.py (against the kernel) and
tests/test_crosscheck.py (against RotorPy)."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

KEYS = ("m", "Ixx", "Iyy", "Izz", "Jr", "L", "b", "d", "g", "w_min", "w_max")


def _hat(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rot_zyx(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), body to world."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    return rz @ ry @ rx


def newton_euler_reference(vehicle, rotor_speeds, t_eval, x0, tau_m, jr=True, *, hold=True,
                           rtol=1e-10, atol=1e-12, rotor0=None, drag_linear=(0.0, 0.0, 0.0)):
    """Newton-Euler quadrotor integrated by scipy's DOP853 in adaptquad's conventions.

    State: position, world velocity, rotation matrix R (body to world, row-major), body rates
    omega, rotor speeds w (when tau_m > 0). Dynamics::

        p_dot = v,  m v_dot = -m g e3 + R (u1 e3 - diag(k) R^T v),  R_dot = R S(omega),
        I omega_dot = [u2, u3, u4] - omega x (I omega + h),  h = -Jr Omega_r e3,
        w_dot = (w_cmd - w) / tau_m   (tau_m = 0: w = w_cmd),

    h is the rotors' angular momentum: eq. 5's yaw signs make rotors 1, 3 spin counter-clockwise
    and 2, 4 clockwise, so h = Jr (w1 - w2 + w3 - w4) e3 (the gyroscopic torque is
    +Jr Omega_r (omega x e3); eq. 6 prints the opposite sign, docs/paper-deviations.md).

    with u from eq. 5 (u1 = b sum w^2, u2 = b L (w4^2 - w2^2), u3 = b L (w3^2 - w1^2),
    u4 = d (-w1^2 + w2^2 - w3^2 + w4^2)), Omega_r = -w1 + w2 - w3 + w4 and the command clipped
    to [w_min, w_max].

    Parameters
    ----------
    vehicle : dict
        Keys m, Ixx, Iyy, Izz, Jr, L, b, d, g, w_min, w_max.
    rotor_speeds : callable
        t -> (4,) commanded rotor speeds [rad/s].
    t_eval : array_like
        Output times (increasing); with ``hold`` also the hold grid.
    x0 : array_like, shape (12,)
        [x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot] (ZYX Euler
        angles and their rates). Initial rotor speeds: the clipped command at t_eval[0].
    tau_m : float
        Motor time constant [s], >= 0.
    jr : bool
        Include the rotor gyroscopic torque (RotorPy has none: compare it with ``jr=False``).
    hold : bool
        True: the command rotor_speeds(t_k) is held over [t_k, t_k+1) of t_eval (zero-order
        hold, each interval integrated on its own); False: rotor_speeds(t) is used continuously.
    rtol, atol : float
        ``solve_ivp`` tolerances.
    rotor0 : array_like, shape (4,), optional
        Initial rotor speeds with tau_m > 0 (default: the clipped command at t_eval[0]).
    drag_linear : array_like, shape (3,)
        Linear drag along the body axes [N s/m] (no wind).

    Returns
    -------
    dict of numpy arrays
        ``t``, ``pos``, ``vel``, ``R`` (n, 3, 3), ``euler`` (ZYX, unwrapped, from x0's angles),
        ``euler_rates``, ``body_rates``, ``quat`` (scalar-first, w >= 0), ``rotor_speeds``
        (for tau_m = 0 the command in force from each t_k on).
    """
    v = {k: float(vehicle[k]) for k in KEYS}
    inertia = np.diag([v["Ixx"], v["Iyy"], v["Izz"]])
    inv_inertia = np.diag([1.0 / v["Ixx"], 1.0 / v["Iyy"], 1.0 / v["Izz"]])
    jr_val = v["Jr"] if jr else 0.0
    bl = v["b"] * v["L"]
    e3 = np.array([0.0, 0.0, 1.0])
    t_eval = np.asarray(t_eval, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    lag = tau_m > 0.0
    kd = np.asarray(drag_linear, dtype=float)

    def cmd(t):
        return np.clip(np.asarray(rotor_speeds(t), dtype=float).reshape(4), v["w_min"],
                       v["w_max"])

    def rhs(t, s, held):
        c = cmd(t) if held is None else held
        w = s[18:22] if lag else c
        w2 = w * w
        u1 = v["b"] * w2.sum()
        tau = np.array([bl * (w2[3] - w2[1]), bl * (w2[2] - w2[0]),
                        v["d"] * (-w2[0] + w2[1] - w2[2] + w2[3])])
        omega_r = -w[0] + w[1] - w[2] + w[3]
        rot = s[6:15].reshape(3, 3)
        om = s[15:18]
        ds = np.empty_like(s)
        ds[0:3] = s[3:6]
        ds[3:6] = (rot @ (u1 * e3 - kd * (rot.T @ s[3:6]))) / v["m"] - v["g"] * e3
        ds[6:15] = (rot @ _hat(om)).ravel()
        h = -jr_val * omega_r * e3
        ds[15:18] = inv_inertia @ (tau - np.cross(om, inertia @ om + h))
        if lag:
            ds[18:22] = (c - s[18:22]) / tau_m
        return ds

    phi, theta, psi = x0[3:6]
    fd, td, sd = x0[9:12]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    om0 = np.array([fd - st * sd, cf * td + sf * ct * sd, -sf * td + cf * ct * sd])
    s0 = np.concatenate([x0[0:3], x0[6:9], rot_zyx(phi, theta, psi).ravel(), om0,
                         (cmd(t_eval[0]) if rotor0 is None else np.asarray(rotor0, float))
                         if lag else np.zeros(0)])
    if hold:
        ys = [s0]
        for k in range(len(t_eval) - 1):
            sol = solve_ivp(rhs, (t_eval[k], t_eval[k + 1]), ys[-1], method="DOP853",
                            rtol=rtol, atol=atol, args=(cmd(t_eval[k]),))
            ys.append(sol.y[:, -1])
        y = np.array(ys)
    else:
        sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), s0, method="DOP853", t_eval=t_eval,
                        rtol=rtol, atol=atol, args=(None,))
        y = sol.y.T

    rot = y[:, 6:15].reshape(-1, 3, 3)
    om = y[:, 15:18]
    euler = np.stack([np.arctan2(rot[:, 2, 1], rot[:, 2, 2]),
                      -np.arcsin(np.clip(rot[:, 2, 0], -1.0, 1.0)),
                      np.arctan2(rot[:, 1, 0], rot[:, 0, 0])], axis=1)
    euler = np.unwrap(euler, axis=0)
    euler += 2.0 * np.pi * np.round((x0[3:6] - euler[0]) / (2.0 * np.pi))
    sf, cf, ct = np.sin(euler[:, 0]), np.cos(euler[:, 0]), np.cos(euler[:, 1])
    a = om[:, 1] * sf + om[:, 2] * cf
    euler_rates = np.stack([om[:, 0] + a * np.tan(euler[:, 1]),
                            om[:, 1] * cf - om[:, 2] * sf, a / ct], axis=1)
    quat = np.roll(Rotation.from_matrix(rot).as_quat(), 1, axis=1)  # [w, x, y, z]
    quat *= np.where(quat[:, :1] < 0.0, -1.0, 1.0)
    if lag:
        speeds = y[:, 18:22]
    else:
        speeds = np.array([cmd(t) for t in t_eval])
    return {"t": t_eval.copy(), "pos": y[:, 0:3], "vel": y[:, 3:6], "R": rot, "euler": euler,
            "euler_rates": euler_rates, "body_rates": om, "quat": quat, "rotor_speeds": speeds}
