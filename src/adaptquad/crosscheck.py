"""Adapter to RotorPy (https://pypi.org/project/rotorpy/, tested with 3.0.0), an independent
multirotor simulator, to cross-check adaptquad's rigid-body plant against it.

RotorPy is an optional dependency (``pip install "adaptquad[crosscheck]"``); this module imports
without it and its functions raise :class:`ImportError` when they need it.

Conventions (details and the parameter table in ``docs/plant-rotorpy.md``):

* adaptquad's rotor i is RotorPy's rotor i: a "+" layout with rotor 1 at +x, 2 at -y, 3 at -x,
  4 at +y (arm L) and ``rotor_directions = [-1, 1, -1, 1]``, so that RotorPy's wrench equals
  eq. 5: u1 = b sum w_i^2, u2 = b L (w4^2 - w2^2), u3 = b L (w3^2 - w1^2),
  u4 = d (-w1^2 + w2^2 - w3^2 + w4^2).
* RotorPy's quaternion is scalar-last [x, y, z, w] (scipy's); the outputs here are scalar-first.
* RotorPy integrates body rates; adaptquad's 12-state vector has ZYX Euler angles
  (R = Rz(psi) Ry(theta) Rx(phi)) and Euler-angle rates. Both use world z up, gravity -g e3.
* RotorPy has no rotor gyroscopic (Jr Omega_r) torque: compare it with a plant without Jr.
* RotorPy hard-codes g = 9.81 m/s^2; the Multirotor built here gets the vehicle's g instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

INSTALL_HINT = 'RotorPy is not installed: pip install "adaptquad[crosscheck]"'

VEHICLE_KEYS = ("m", "Ixx", "Iyy", "Izz", "Jr", "L", "b", "d", "g", "w_min", "w_max")

# Rotor positions in units of the arm length L and the sign of each rotor's yaw reaction torque
# (adaptquad's rotor order, eq. 5).
ROTOR_POS_UNIT = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
ROTOR_DIRECTIONS = np.array([-1.0, 1.0, -1.0, 1.0])

# Integrator settings of the Multirotor built here (RotorPy's default is scipy's RK45 with
# scipy's default rtol = 1e-3, atol = 1e-6: too loose for a cross-check).
DEFAULT_INTEGRATOR = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12}


def _multirotor_class():
    """RotorPy's Multirotor class, or ImportError with the install hint."""
    try:
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    return Multirotor


def _vehicle(vehicle) -> dict:
    """The vehicle's values as floats by key (a mapping, or an object with ``to_dict``)."""
    data = vehicle.to_dict() if hasattr(vehicle, "to_dict") else vehicle
    if not isinstance(data, Mapping):
        raise TypeError("vehicle must be a mapping with keys " + ", ".join(VEHICLE_KEYS))
    missing = [k for k in VEHICLE_KEYS if k not in data]
    if missing:
        raise KeyError("vehicle lacks " + ", ".join(missing))
    return {k: float(data[k]) for k in VEHICLE_KEYS}


# ------------------------------------------------------------------------------------------------
# Attitude conversions (ZYX Euler angles, R = Rz(psi) Ry(theta) Rx(phi), body to world)
# ------------------------------------------------------------------------------------------------
def euler_to_quat(euler) -> np.ndarray:
    """Scalar-last quaternion [x, y, z, w] (RotorPy's order) of ZYX Euler angles.

    Parameters
    ----------
    euler : array_like, shape (3,)
        [phi, theta, psi] in rad.
    """
    from scipy.spatial.transform import Rotation

    phi, theta, psi = np.asarray(euler, dtype=float)
    # intrinsic "ZYX" with [psi, theta, phi] is Rz(psi) Ry(theta) Rx(phi)
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat()


def quat_to_euler(quat) -> np.ndarray:
    """ZYX Euler angles [phi, theta, psi] (each in [-pi, pi]) of scalar-last quaternions.

    Parameters
    ----------
    quat : array_like, shape (..., 4)
        [x, y, z, w].
    """
    from scipy.spatial.transform import Rotation

    q = np.asarray(quat, dtype=float)
    zyx = Rotation.from_quat(q.reshape(-1, 4)).as_euler("ZYX")
    return zyx[:, ::-1].reshape(q.shape[:-1] + (3,))


def body_rates_from_euler_rates(euler, euler_rates) -> np.ndarray:
    """Body rates [p, q, r] (RotorPy's ``w``) from ZYX Euler angles and their rates.

    Parameters
    ----------
    euler, euler_rates : array_like, shape (..., 3)
        [phi, theta, psi] and [phi_dot, theta_dot, psi_dot].
    """
    e = np.asarray(euler, dtype=float)
    ed = np.asarray(euler_rates, dtype=float)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    st, ct = np.sin(e[..., 1]), np.cos(e[..., 1])
    fd, td, sd = ed[..., 0], ed[..., 1], ed[..., 2]
    return np.stack([fd - st * sd, cf * td + sf * ct * sd, -sf * td + cf * ct * sd], axis=-1)


def euler_rates_from_body_rates(euler, body_rates) -> np.ndarray:
    """ZYX Euler-angle rates from body rates (singular at theta = +-pi/2).

    Parameters
    ----------
    euler, body_rates : array_like, shape (..., 3)
        [phi, theta, psi] and [p, q, r].
    """
    e = np.asarray(euler, dtype=float)
    w = np.asarray(body_rates, dtype=float)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    ct, tt = np.cos(e[..., 1]), np.tan(e[..., 1])
    p, q, r = w[..., 0], w[..., 1], w[..., 2]
    a = q * sf + r * cf
    return np.stack([p + a * tt, q * cf - r * sf, a / ct], axis=-1)


def euler_accelerations(euler, euler_rates, body_acc) -> np.ndarray:
    """ZYX Euler-angle accelerations from the body angular acceleration (time derivative of
    :func:`euler_rates_from_body_rates`).

    Parameters
    ----------
    euler, euler_rates, body_acc : array_like, shape (3,)
        [phi, theta, psi], their rates, and d/dt [p, q, r].
    """
    phi, theta, _ = np.asarray(euler, dtype=float)
    fd, td, _ = np.asarray(euler_rates, dtype=float)
    p, q, r = body_rates_from_euler_rates(euler, euler_rates)
    pd, qd, rd = np.asarray(body_acc, dtype=float)
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    a = q * sf + r * cf  # p + a tan(theta) = phi_dot, a / cos(theta) = psi_dot
    a_dot = qd * sf + rd * cf + (q * cf - r * sf) * fd
    return np.array([pd + a_dot * st / ct + a * td / ct**2,
                     qd * cf - rd * sf - a * fd,
                     a_dot / ct + a * st * td / ct**2])


# ------------------------------------------------------------------------------------------------
# RotorPy vehicle
# ------------------------------------------------------------------------------------------------
def rotorpy_params(vehicle: dict, tau_m: float) -> dict:
    """RotorPy ``quad_params`` for an adaptquad vehicle, aerodynamics off.

    Rotor i of adaptquad is rotor i of RotorPy (no permutation): positions L [1, 0, 0],
    L [0, -1, 0], L [-1, 0, 0], L [0, 1, 0] and ``rotor_directions = [-1, 1, -1, 1]`` make
    RotorPy's thrust and moments equal eq. 5 with ``k_eta = b``, ``k_m = d``. All drag, inflow,
    translational-lift and flapping coefficients are 0 and motor noise is off.

    Parameters
    ----------
    vehicle : dict
        Keys m, Ixx, Iyy, Izz, Jr, L, b, d, g, w_min, w_max (``adaptquad.params.Vehicle`` also
        accepted). Jr and g have no place in ``quad_params`` (RotorPy has no rotor gyroscopic
        term and hard-codes g; see :func:`rotorpy_multirotor`).
    tau_m : float
        Motor time constant [s], >= 0. RotorPy divides by it, so 0 (instantaneous rotors) is
        given as ``inf``: RotorPy's rotor speeds then stay constant within a step, and
        :func:`fly_rotorpy_open_loop` sets them to the command at the start of every step.

    Returns
    -------
    dict
        The ``quad_params`` for ``rotorpy.vehicles.multirotor.Multirotor``.
    """
    v = _vehicle(vehicle)
    tau_m = float(tau_m)
    if not tau_m >= 0.0:
        raise ValueError(f"tau_m must be >= 0 s, got {tau_m}")
    return {
        "mass": v["m"],
        "Ixx": v["Ixx"], "Iyy": v["Iyy"], "Izz": v["Izz"],
        "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0,
        "num_rotors": 4,
        # dict order is RotorPy's rotor order
        "rotor_pos": {f"r{i + 1}": v["L"] * ROTOR_POS_UNIT[i] for i in range(4)},
        "rotor_directions": ROTOR_DIRECTIONS.copy(),
        "rI": np.zeros(3),  # IMU at the centre of mass (only RotorPy's IMU reads it)
        "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0,  # parasitic (frame) drag
        "k_eta": v["b"],  # thrust per rotor k_eta w^2
        "k_m": v["d"],  # yaw reaction torque per rotor rotor_dir k_m w^2
        "k_d": 0.0, "k_z": 0.0, "k_h": 0.0, "k_flap": 0.0,  # rotor drag, inflow, lift, flapping
        "tau_m": tau_m if tau_m > 0.0 else math.inf,
        "rotor_speed_min": v["w_min"],
        "rotor_speed_max": v["w_max"],
        "motor_noise_std": 0.0,
    }


def rotorpy_state(x0, rotor_speeds0) -> dict:
    """RotorPy state dict from adaptquad's 12-state vector and the rotor speeds.

    Parameters
    ----------
    x0 : array_like, shape (12,)
        [x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot].
    rotor_speeds0 : array_like, shape (4,)
        Rotor speeds [rad/s] in adaptquad's (= RotorPy's) order.
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (12,):
        raise ValueError(f"x0 must have 12 entries, got shape {x0.shape}")
    return {"x": x0[0:3].copy(), "v": x0[6:9].copy(), "q": euler_to_quat(x0[3:6]),
            "w": body_rates_from_euler_rates(x0[3:6], x0[9:12]), "wind": np.zeros(3),
            "rotor_speeds": np.array(rotor_speeds0, dtype=float).reshape(4)}


def rotorpy_multirotor(vehicle: dict, tau_m: float, integrator: dict | None = None):
    """RotorPy ``Multirotor`` for the vehicle: motor-speed commands, no aerodynamics, no ground,
    the vehicle's gravity.

    Parameters
    ----------
    vehicle : dict
        As for :func:`rotorpy_params`.
    tau_m : float
        Motor time constant [s] (0: see :func:`rotorpy_params`).
    integrator : dict, optional
        Keyword arguments for ``scipy.integrate.solve_ivp`` in RotorPy's ``step``; default
        :data:`DEFAULT_INTEGRATOR` (DOP853, rtol 1e-10, atol 1e-12).
    """
    multirotor = _multirotor_class()
    v = _vehicle(vehicle)
    model = multirotor(rotorpy_params(v, tau_m), control_abstraction="cmd_motor_speeds",
                       aero=False, enable_ground=False,
                       integrator_kwargs=dict(integrator or DEFAULT_INTEGRATOR))
    # RotorPy sets g = 9.81 and weight = [0, 0, -m g] in __init__; use the vehicle's g
    model.g = v["g"]
    model.weight = np.array([0.0, 0.0, -v["m"] * v["g"]])
    return model


def rotorpy_derivative(vehicle: dict, x0, rotor_speeds, tau_m: float = 0.0) -> dict:
    """RotorPy's accelerations at one state, rotors at ``rotor_speeds`` (RotorPy's ``statedot``,
    the right-hand side its ``step`` integrates).

    Parameters
    ----------
    vehicle : dict
        As for :func:`rotorpy_params`.
    x0 : array_like, shape (12,)
        adaptquad state (Euler angles and Euler-angle rates).
    rotor_speeds : array_like, shape (4,)
        Rotor speeds [rad/s], both the state's and the command.
    tau_m : float
        Motor time constant (no effect on the accelerations returned).

    Returns
    -------
    dict
        ``acc`` (3,) world linear acceleration, ``body_acc`` (3,) d/dt of the body rates,
        ``euler_acc`` (3,) ZYX Euler-angle accelerations.
    """
    model = rotorpy_multirotor(vehicle, tau_m)
    w = np.asarray(rotor_speeds, dtype=float)
    sd = model.statedot(rotorpy_state(x0, w), {"cmd_motor_speeds": w}, 0.0)
    x0 = np.asarray(x0, dtype=float)
    return {"acc": np.array(sd["vdot"]), "body_acc": np.array(sd["wdot"]),
            "euler_acc": euler_accelerations(x0[3:6], x0[9:12], sd["wdot"])}


def fly_rotorpy_open_loop(vehicle: dict, rotor_speeds: Callable[[float], np.ndarray],
                          t_final: float, dt: float, x0, tau_m: float,
                          integrator: dict | None = None) -> dict:
    """Fly RotorPy's Multirotor open loop on commanded rotor speeds.

    The command ``rotor_speeds(t_k)`` (adaptquad's rotor order) is held over each
    [t_k, t_k + dt), t_k = k dt, and RotorPy's own ``step`` (``scipy.integrate.solve_ivp``)
    integrates each interval. RotorPy clips the command to [w_min, w_max]; the initial rotor
    speeds are the (clipped) command at t = 0.

    Parameters
    ----------
    vehicle : dict
        As for :func:`rotorpy_params`.
    rotor_speeds : callable
        t -> (4,) commanded rotor speeds [rad/s].
    t_final, dt : float
        Duration and step [s]; t_final must be a whole number of steps.
    x0 : array_like, shape (12,)
        [x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot].
    tau_m : float
        Motor time constant [s]; 0 for instantaneous rotors (speed = held command).
    integrator : dict, optional
        ``solve_ivp`` keyword arguments; default :data:`DEFAULT_INTEGRATOR` with
        ``first_step = dt`` (without it, scipy's first-step guess on a flight whose derivative
        is 0, such as a hover, starts at 1e-6 s and costs four times the evaluations).

    Returns
    -------
    dict of numpy arrays, n = t_final / dt + 1 samples
        ``t`` (n,); ``pos``, ``vel`` (n, 3) world frame; ``euler`` (n, 3) ZYX [phi, theta, psi],
        unwrapped, starting at x0's angles; ``euler_rates`` (n, 3); ``body_rates`` (n, 3)
        [p, q, r]; ``quat`` (n, 4) scalar-first [w, x, y, z]; ``rotor_speeds`` (n, 4) the
        rotor speeds (for tau_m = 0 the held command in force from t_k on); ``cmd`` (n, 4) the
        command at t_k (unclipped).
    """
    v = _vehicle(vehicle)
    dt = float(dt)
    n = round(float(t_final) / dt)
    if dt <= 0.0 or n < 0 or abs(n * dt - float(t_final)) > 1e-9 * max(1.0, abs(t_final)):
        raise ValueError(f"t_final = {t_final} must be a whole number of steps dt = {dt} > 0")
    x0 = np.asarray(x0, dtype=float)
    if integrator is None:
        integrator = {**DEFAULT_INTEGRATOR, "first_step": dt}
    model = rotorpy_multirotor(v, tau_m, integrator)
    instant = float(tau_m) == 0.0

    def command(t):
        c = np.array(rotor_speeds(t), dtype=float).reshape(4)
        return c, np.clip(c, v["w_min"], v["w_max"])

    t = np.arange(n + 1) * dt
    out = {k: np.empty((n + 1, m)) for k, m in
           (("pos", 3), ("vel", 3), ("body_rates", 3), ("quat", 4), ("rotor_speeds", 4),
            ("cmd", 4))}
    raw, held = command(0.0)
    state = rotorpy_state(x0, held)
    for k in range(n + 1):
        if k > 0:
            raw, held = command(t[k])
            if instant:  # rotor speed state = the command held over this step
                state["rotor_speeds"] = held.copy()
        out["pos"][k] = state["x"]
        out["vel"][k] = state["v"]
        out["body_rates"][k] = state["w"]
        out["quat"][k] = np.roll(state["q"], 1)  # [x, y, z, w] -> [w, x, y, z]
        out["rotor_speeds"][k] = held if instant else state["rotor_speeds"]
        out["cmd"][k] = raw
        if k < n:
            state = model.step(state, {"cmd_motor_speeds": held}, dt)

    # Euler angles: unwrap in time, then shift by whole turns to start at x0's angles
    euler = np.unwrap(quat_to_euler(np.roll(out["quat"], -1, axis=1)), axis=0)
    euler += 2.0 * np.pi * np.round((x0[3:6] - euler[0]) / (2.0 * np.pi))
    out["euler"] = euler
    out["euler_rates"] = euler_rates_from_body_rates(euler, out["body_rates"])
    out["t"] = t
    return out


def fly_rotorpy_closed_loop(sc, t_final: float | None = None, rtol: float = 1e-10,
                            atol: float = 1e-12) -> dict:
    """Fly RotorPy's vehicle under adaptquad's controller of scenario ``sc``, closed loop.

    The controller is the independent numpy one of :mod:`adaptquad.reference_model`: the
    paper's adaptive law, or a baseline. At each control sample t_k it takes RotorPy's state
    (as Euler angles and Euler-angle rates), gives v, then u1 = v1 / (cos phi cos theta), eq. 5's
    inverse and the rotor limits, and commands those rotor speeds, held. Over [t_k, t_k + Tc)
    one DOP853 integration carries RotorPy's vehicle (its own right-hand side,
    ``Multirotor._s_dot_fn``, with its motor lag) together with the controller's states (the
    adaptive estimates, integrated on the vehicle's state at every stage, as the kernel does).
    RotorPy has no disturbance input, no observer and no rotor inertia here: ``sc`` must have the
    disturbance and the observer off and ``vehicle.Jr = 0``. Rotors start at the hover speed,
    as adaptquad's rigid body does. With a ``[trajectory]`` (3-D tracking) the outer loop and
    its command filter are :class:`adaptquad.reference_model.OuterLoop`, sampled and held like
    the controller, its states integrated with the vehicle's.

    Returns
    -------
    dict of numpy arrays at the control samples
        ``t``, ``states`` (n, 12) in adaptquad's order, ``w_cmd`` (n, 4) the applied commands.
    """
    from scipy.integrate import solve_ivp

    from .reference_model import OuterLoop, ReferenceModel, signed_rotor_sum

    if sc.disturbance.enabled or sc.observer.enabled:
        raise ValueError("RotorPy closed loop: set disturbance.enabled and observer.enabled "
                         "to false (RotorPy has no disturbance input)")
    if sc.vehicle.Jr != 0.0:
        raise ValueError("RotorPy closed loop: set vehicle.Jr = 0 (RotorPy has no rotor inertia)")
    veh = _vehicle(sc.vehicle)
    tau_m = sc.plant.tau_m_s
    model = rotorpy_multirotor(veh, tau_m if tau_m > 0 else math.inf)
    rm = ReferenceModel(sc)
    ctrl = rm.ctrl
    tc = sc.simulation.control_period_s
    n = int(round((sc.simulation.duration_s if t_final is None else t_final) / tc))
    w_hover = math.sqrt(veh["m"] * veh["g"] / (4.0 * veh["b"]))
    x0 = rm.x0.copy()
    s = _pack(rotorpy_state(x0, np.full(4, w_hover)))
    outer = OuterLoop(sc) if sc.trajectory.kind != "none" else None
    xo = outer.states0(x0) if outer else np.zeros(0)
    cmd = xo[[0, 2]] if outer else None  # (the filter starts at rest at the initial attitude)

    def reference(tt, so, c):
        return outer.reference(tt, so, c) if outer else rm.reference(tt)

    xc = ctrl.states0(x0.copy(), reference(0.0, xo, cmd))
    nc, no = len(xc), len(xo)
    psi_prev = x0[5]

    def twelve(sv, psi_ref):
        eul = quat_to_euler(sv[6:10])
        eul[2] += 2.0 * math.pi * round((psi_ref - eul[2]) / (2.0 * math.pi))
        return np.concatenate([sv[0:3], eul, sv[3:6], euler_rates_from_body_rates(eul,
                                                                                   sv[10:13])])

    out_t, out_x, out_w = [], [], []
    omega_r = 0.0
    for k in range(n + 1):
        t = k * tc
        x = twelve(s, psi_prev)
        psi_prev = x[5]
        if outer:
            cmd = outer.command(t, x, xo)
        ref = reference(t, xo, cmd)
        v = np.asarray(ctrl.command(t, x, xc, ref, omega_r), dtype=float)
        _, _, _, w, sat = rm.allocate(v, x)  # the reference model's u1, eq. 5 and limits
        sat = sat and rm.limits
        omega_r = signed_rotor_sum(w)
        out_t.append(t)
        out_x.append(x)
        out_w.append(w)
        if k == n:
            break
        if not math.isfinite(tau_m) or tau_m == 0.0:
            s[16:20] = w

        def rhs(tt, y, w=w, sat=sat, psi_ref=psi_prev, c=cmd):
            dy = np.empty_like(y)
            dy[:20] = model._s_dot_fn(tt, y[:20], w)
            xs, so = twelve(y[:20], psi_ref), y[20 + nc:]
            if nc:
                dy[20:20 + nc] = ctrl.rhs(tt, xs, y[20:20 + nc], reference(tt, so, c), sat)
            if no:
                dy[20 + nc:] = outer.rhs(tt, xs, so, c)
            return dy

        y = solve_ivp(rhs, (t, t + tc), np.concatenate([s, xc, xo]), method="DOP853", rtol=rtol,
                      atol=atol).y[:, -1]
        s, xc, xo = y[:20].copy(), y[20:20 + nc].copy(), y[20 + nc:].copy()
        s[6:10] /= np.linalg.norm(s[6:10])
    return {"t": np.array(out_t), "states": np.array(out_x), "w_cmd": np.array(out_w)}


def _pack(state: dict) -> np.ndarray:
    """RotorPy's state dict as its internal vector (x, v, q, w, wind, rotor speeds)."""
    return np.concatenate([state["x"], state["v"], state["q"], state["w"],
                           state.get("wind", np.zeros(3)), state["rotor_speeds"]]).astype(float)
