"""Independent plain-numpy/scipy reference of the adaptquad closed loop (not the kernel's code).

One reference serves the tests (``test_reference.py``, ``test_integrator.py``,
``test_baselines.py``: the compiled RK4 kernel ``adaptquad.kernels`` against a DOP853
integration of the same sampled-data closed loop) and ``adaptquad bench`` (the same loop with
the control inside the right-hand side, continuous in time, as the naive scipy baseline). Only
scenario *data* is read from a :class:`adaptquad.scenario.Scenario`, plus two design functions
of the scenario: the observer gains ``sc.observer.gain_matrix`` and the LQR gain
:func:`adaptquad.design.lqr_gain`; nothing of the kernel or of ``adaptquad.simulate`` is used.

Controllers
-----------
The controller is a part of its own (``[controller] kind``; the laws, equation by equation, are
in ``docs/controllers.md``). A controller is an object with

* ``n_states`` (int): its continuous states xc, integrated with the plant between samples;
* ``states0(x, ref) -> xc0``: initial states from the plant state x (12) and the reference at
  t = 0 (PID needs it for f(0) = eps(0));
* ``rhs(t, x, xc, ref, sat) -> dxc``: their derivative; ``sat`` is True when a rotor command
  was outside the limits at the last control sample and the limits are on;
* ``command(t, x, xc, ref, omega_r) -> v``: the virtual input v = [v1, u2, u3, u4] with
  v1 = cos(phi) cos(theta) u1, at a control sample; ``omega_r`` is the signed rotor sum
  -w1 + w2 - w3 + w4 of the speeds applied over the previous hold (errata 4);
* ``params(xc) -> a`` and ``bias(xc) -> D_hat``: the parameter vector [m, Ixx, Iyy, Izz] the
  controller currently works with (a_hat for the adaptive law, the nominal a_n otherwise; read by
  the observer's ``model = "estimate"``) and its bias estimate (zeros unless adaptive);

with ``ref = (q_d, q_d_dot, q_d_ddot)`` (4-vectors for q = [z, phi, theta, psi]). The loop then
applies u1 = v1 / (cos phi cos theta), the allocation of eq. 5, the rotor limits and the
zero-order hold. :class:`Controller` gives the defaults (no states, nominal parameters); the
kinds are registered in :data:`CONTROLLERS`; ``ReferenceModel(sc, controller=obj)`` flies any
object with this interface.

Derivation (paper eqs. 2-8, 9-25, 42-54 with errata 1-9, 13-15)
----------------------------------------------------------------
Notation: q = [z, phi, theta, psi], eta = [phi, theta, psi], eta_dot = [p, q, r] (Euler rates,
the state of eq. 6), a = [m, Ixx, Iyy, Izz], I = diag(Ixx, Iyy, Izz), S(v) w = v x w, e3 = [0,0,1].

Plant.  Eq. 2, third row: z_ddot = -g + (R e3)_z u1 / m + d1 with (R e3)_z = cos(phi) cos(theta)
(eq. 1, entry (3,3)); rows x, y use (R e3)_x = c_psi s_theta c_phi + s_psi s_phi and
(R e3)_y = s_psi s_theta c_phi - c_psi s_phi.  Eq. 3 (read with the time derivatives the printed
text dropped, and d as angular acceleration, errata 9):
    I eta_ddot = -eta_dot x (I eta_dot) - Jr Omega_r (eta_dot x e3) + [u2, u3, u4] + I d.
Component-wise, -eta_dot x (I eta_dot) = [q r (Iyy - Izz), r p (Izz - Ixx), p q (Ixx - Iyy)] and
eta_dot x e3 = [q, -p, 0], which gives eq. 6:
    phi_ddot   = (q r (Iyy - Izz) - Jr Omega_r q + u2) / Ixx + d2
    theta_ddot = (r p (Izz - Ixx) + Jr Omega_r p + u3) / Iyy + d3
    psi_ddot   = (p q (Ixx - Iyy) + u4) / Izz + d4
with the signed rotor sum Omega_r = -w1 + w2 - w3 + w4 (errata 4: rotors 1, 3 turn one way, 2, 4
the other, as the drag-torque signs of eq. 4 say), of the *applied* speeds.

Allocation (eq. 4/5).  u = M w^2 with M = [[b, b, b, b], [0, -bL, 0, bL], [-bL, 0, bL, 0],
[-d, d, -d, d]]; the commanded squared speeds are M^-1 u (solved numerically here), clipped to
[w_min^2, w_max^2] when the limits are on; the applied u is M w2_clipped.

Adaptive controller (errata 1-3, 15).  With the virtual input v1 = cos(phi) cos(theta) u1 the
altitude row is m z_ddot + m g = v1 + m d1, so for q
    H q_ddot + C(eta_dot) q_dot + G = v + H d,  H = diag(m, Ixx, Iyy, Izz), G = [m g, 0, 0, 0],
and on the attitude rows C eta_dot must equal eta_dot x (I eta_dot) + Jr Omega_r (eta_dot x e3)
= -(I eta_dot + Jr Omega_r e3) x eta_dot, i.e. C = -S(I eta_dot + Jr Omega_r e3) = C_I + C_gyro
(skew-symmetric; C_I = -S(I eta_dot) is linear in the inertias, C_gyro = -Jr Omega_r S(e3) known).
e = q - q_d, s = e_dot + Lambda e = q_dot - q_r_dot with q_r_dot = q_d_dot - Lambda e,
q_r_ddot = q_d_ddot - Lambda e_dot.  Y(q, q_dot, q_r_dot, q_r_ddot) a = H q_r_ddot + C_I q_r_dot
+ G; with C_I q_r_dot = -(I eta_dot) x eta_r_dot = eta_r_dot x (I eta_dot):
    Y a = [m (z_r_ddot + g),
           Ixx p_r_dot + Izz q_r r - Iyy r_r q,
           Iyy q_r_dot' + Ixx r_r p - Izz p_r r,
           Izz r_r_dot + Iyy p_r q - Ixx q_r p]
(p_r, q_r, r_r the components of eta_r_dot).  The control
    v = Y a_hat + C_gyro q_r_dot - D_hat - K_D s
gives H s_dot + C s = Y a~ - K_D s + (D - D_hat) (a~ = a_hat - a; D the unknown constant bias).
With V = 1/2 (s'H s + a~' Gamma1^-1 a~ + D~' Gamma2^-1 D~), D~ = D - D_hat, and s'C s = 0:
    V_dot = s'Y a~ - s'K_D s + s'D~ + a~'Gamma1^-1 a_hat_dot - D~'Gamma2^-1 D_hat_dot,
so a_hat_dot = -Gamma1 Y' s and D_hat_dot = Gamma2 s give V_dot = -s'K_D s.  Then
u1 = v1 / (cos(phi) cos(theta)), [u2, u3, u4] = v[1:].

Disturbance (eqs. 43-44, errata 7, 9).  chi_dot = A chi (integrated with the plant), d = C chi
while the window t_on <= t < t_off is open.

Observer (eqs. 45-49, errata 5, 6, 14).  The disturbance enters only the velocity rows
nu = [z_dot, p, q, r]: nu_dot = acc(x, u; a_model) + C chi with acc the model's eq. 6 right-hand
side without d.  With zeta = Lv nu, chi_hat = kappa + zeta and
    kappa_dot = (A - Lv C) kappa + A Lv nu - Lv (acc_model + C Lv nu)
one gets chi_hat_dot = A chi_hat + Lv C (chi - chi_hat) + Lv (acc_true - acc_model), i.e. the
error e_chi = chi - chi_hat obeys e_chi_dot = (A - Lv C) e_chi when the model is exact (eq. 49).
d_hat = C chi_hat; kappa(0) = -Lv nu(0) (chi_hat(0) = 0).

Composite control (eqs. 52-54).  The disturbance enters the v-equation as H d, so the
compensation is v <- v - diag(a_gamma) d_hat with a_gamma the parameters of the gamma model
(nominal a_hat(0), live a_hat, or true a).

Sampling (zero-order hold).  At t_k = k Tc the controller reads the state and computes v, the
commanded and applied rotor speeds; they are held on [t_k, t_k + Tc).  The Omega_r in C_gyro is
the measured one at t_k, i.e. that of the speeds applied over the previous hold (0 at t = 0),
because the speeds about to be commanded depend on v itself.  a_hat, D_hat, kappa and chi are
continuous states integrated together with the plant (their derivatives use the state at every
instant).  The parameter schedule and the disturbance window are sampled at the start of each
integration step of length ``step`` (the kernel's dt) and held over that step.

Continuous control (:meth:`ReferenceModel.run_continuous`, the naive baseline of ``adaptquad
bench``).  The controller is evaluated inside the right-hand side at every instant, with the
schedule, the window and the saturation flag taken at that instant.  The Omega_r the command
needs is that of the command itself (an algebraic loop): one fixed-point pass resolves it (the
command at Omega_r = 0, its applied speeds' Omega_r, the command again; Jr Omega_r is ~1e-4 of
the attitude torques).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .design import lqr_gain

N_PLANT = 12
NU = [8, 9, 10, 11]  # velocity rows [z_dot, p, q, r] of the plant state


@dataclass
class RefResult:
    """Reference trajectory at the control samples t (same layout as adaptquad's SimResult)."""

    t: np.ndarray
    states: np.ndarray  # (n, 12)
    controller_states: np.ndarray  # (n, n_states)
    estimates: np.ndarray  # (n, 4) the controller's parameters (a_hat, or a_n)
    dhat_bias: np.ndarray  # (n, 4)
    kappa: np.ndarray  # (n, 8)
    disturbance_estimate: np.ndarray  # (n, 4)
    w_cmd: np.ndarray  # (n, 4)
    w_app: np.ndarray  # (n, 4)
    u_cmd: np.ndarray  # (n, 4)
    u_app: np.ndarray  # (n, 4)
    v: np.ndarray  # (n, 4) virtual input after composite control
    saturated: np.ndarray  # (n,) a rotor command outside [w_min, w_max]
    final: np.ndarray  # state at the end: plant 12, kappa 8, controller n_states, chi 8
    nfev: int = 0


def rotor_matrix(b: float, d: float, arm: float) -> np.ndarray:
    """M of eq. 5: [u1, u2, u3, u4] = M [w1^2, w2^2, w3^2, w4^2]."""
    bl = b * arm
    return np.array([[b, b, b, b],
                     [0.0, -bl, 0.0, bl],
                     [-bl, 0.0, bl, 0.0],
                     [-d, d, -d, d]])


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def signed_rotor_sum(w) -> float:
    """Omega_r = -w1 + w2 - w3 + w4 (errata 4)."""
    return -w[0] + w[1] - w[2] + w[3]


@dataclass(frozen=True)
class Nominal:
    """What every controller knows: a_n = [m, Ixx, Iyy, Izz] (the scenario's initial estimates),
    g and Jr."""

    a: np.ndarray
    g: float
    jr: float


def nominal_inversion(nom: Nominal, x, alpha, omega_r: float) -> np.ndarray:
    """v that gives q_ddot = alpha under eq. 6 with a = a_n, d = 0 and v1 = cos phi cos theta u1:

    v1 = m (g + alpha_z); u2 = Ixx alpha_phi - q r (Iyy - Izz) + Jr Omega_r q;
    u3 = Iyy alpha_theta - r p (Izz - Ixx) - Jr Omega_r p; u4 = Izz alpha_psi - p q (Ixx - Iyy)
    (p, q, r the Euler rates, x[9:12])."""
    p, q, r = x[9], x[10], x[11]
    m, ixx, iyy, izz = nom.a
    jo = nom.jr * omega_r
    return np.array([m * (nom.g + alpha[0]),
                     ixx * alpha[1] - q * r * (iyy - izz) + jo * q,
                     iyy * alpha[2] - r * p * (izz - ixx) - jo * p,
                     izz * alpha[3] - p * q * (ixx - iyy)])


class Controller:
    """Defaults of the controller interface (see the module docstring): no states, the nominal
    parameters, no bias estimate. Subclasses implement ``command``."""

    n_states = 0

    def __init__(self, sc, nom: Nominal):
        self.nom = nom

    def states0(self, x, ref) -> np.ndarray:
        return np.zeros(self.n_states)

    def rhs(self, t, x, xc, ref, sat) -> np.ndarray:
        return np.zeros(self.n_states)

    def command(self, t, x, xc, ref, omega_r) -> np.ndarray:
        raise NotImplementedError

    def params(self, xc) -> np.ndarray:
        return self.nom.a.copy()

    def bias(self, xc) -> np.ndarray:
        return np.zeros(4)


class Adaptive(Controller):
    """The paper's controller (eqs. 14-24, errata 1-3, 15): xc = [a_hat (4), D_hat (4)]."""

    n_states = 8

    def __init__(self, sc, nom):
        super().__init__(sc, nom)
        gains = sc.gains
        self.lam = np.asarray(gains.lambda_, dtype=float)
        self.gamma1 = np.asarray(gains.gamma1, dtype=float)
        self.kd = np.asarray(gains.k_d, dtype=float)
        self.gamma2 = np.asarray(gains.gamma2, dtype=float)
        aw = sc.adaptation.antiwindup
        if aw not in ("none", "freeze"):
            raise NotImplementedError("reference model: projection anti-windup not modelled")
        self.freeze = aw == "freeze"
        self.adapt = bool(sc.adaptation.enabled)

    def states0(self, x, ref):
        return np.concatenate([self.nom.a, np.zeros(4)])

    def errors(self, x, ref):
        qd, qd1, qd2 = ref
        e = x[2:6] - qd
        e1 = x[8:12] - qd1
        s = e1 + self.lam * e  # errata 1
        qr1 = qd1 - self.lam * e
        qr2 = qd2 - self.lam * e1
        return s, qr1, qr2

    def regressor(self, x, qr1, qr2) -> np.ndarray:
        """Y with Y a = H q_r_ddot + C_I(eta_dot) q_r_dot + G.

        C_I q_r_dot = -(I eta_dot) x eta_r_dot = eta_r_dot x (I eta_dot); its column j (the
        derivative by I_j) is eta_r_dot x (e_j eta_dot_j), plus I_j q_r_ddot_j e_j on the
        diagonal (eta_dot = [p, q, r], eta_r_dot = [p_r, q_r, r_r])."""
        p, q, r = x[9], x[10], x[11]
        pr, qr, rr = qr1[1], qr1[2], qr1[3]
        return np.array([[qr2[0] + self.nom.g, 0.0, 0.0, 0.0],
                         [0.0, qr2[1], -rr * q, qr * r],
                         [0.0, rr * p, qr2[2], -pr * r],
                         [0.0, -qr * p, pr * q, qr2[3]]])

    def rhs(self, t, x, xc, ref, sat):
        if not self.adapt or (self.freeze and sat):
            return np.zeros(8)
        s, qr1, qr2 = self.errors(x, ref)
        Y = self.regressor(x, qr1, qr2)
        return np.concatenate([-self.gamma1 * (Y.T @ s),  # eq. 23
                               self.gamma2 * s])  # eq. 24

    def command(self, t, x, xc, ref, omega_r):
        s, qr1, qr2 = self.errors(x, ref)
        Y = self.regressor(x, qr1, qr2)
        cgyro = np.zeros((4, 4))
        cgyro[1:4, 1:4] = -_skew(np.array([0.0, 0.0, self.nom.jr * omega_r]))  # errata 3, 15
        return Y @ xc[0:4] + cgyro @ qr1 - xc[4:8] - self.kd * s

    def params(self, xc):
        return xc[0:4].copy()

    def bias(self, xc):
        return xc[4:8].copy()


class PID(Controller):
    """Cascaded PID on each output: xc = [I (4), f (4)] (docs/controllers.md)."""

    n_states = 8

    def __init__(self, sc, nom):
        super().__init__(sc, nom)
        g = sc.pid
        self.ko, self.kp = np.asarray(g.ko, float), np.asarray(g.kp, float)
        self.ki, self.kd = np.asarray(g.ki, float), np.asarray(g.kd, float)
        self.tau = float(g.tau_d)
        self.freeze = g.antiwindup == "freeze"

    def rate_error(self, x, ref):
        qd, qd1, _ = ref
        r = qd1 + self.ko * (qd - x[2:6])  # rate set point
        return r - x[8:12]

    def states0(self, x, ref):
        return np.concatenate([np.zeros(4), self.rate_error(x, ref)])  # f(0) = eps(0): no kick

    def rhs(self, t, x, xc, ref, sat):
        eps = self.rate_error(x, ref)
        dI = np.zeros(4) if (self.freeze and sat) else eps
        return np.concatenate([dI, (eps - xc[4:8]) / self.tau])

    def command(self, t, x, xc, ref, omega_r):
        eps = self.rate_error(x, ref)
        D = (eps - xc[4:8]) / self.tau  # filtered derivative of eps
        alpha = ref[2] + self.kp * eps + self.ki * xc[0:4] + self.kd * D
        return nominal_inversion(self.nom, x, alpha, omega_r)


class LQR(Controller):
    """LQR on the hover linearisation, K from :func:`adaptquad.design.lqr_gain`."""

    def __init__(self, sc, nom):
        super().__init__(sc, nom)
        w = sc.lqr
        self.K = lqr_gain(nom.a, w.q_pos, w.q_vel, w.r)

    def command(self, t, x, xc, ref, omega_r):
        qd, qd1, qd2 = ref
        ex = np.concatenate([x[2:6] - qd, x[8:12] - qd1])
        v = self.nom.a * qd2 - self.K @ ex
        v[0] += self.nom.a[0] * self.nom.g
        return v


class SMC(Controller):
    """Sliding mode with a boundary layer on each output (docs/controllers.md)."""

    def __init__(self, sc, nom):
        super().__init__(sc, nom)
        g = sc.smc
        self.lam, self.k = np.asarray(g.lambda_, float), np.asarray(g.k, float)
        self.eta, self.phi = np.asarray(g.eta, float), np.asarray(g.phi, float)

    def sigma(self, x, ref):
        e = x[2:6] - ref[0]
        e1 = x[8:12] - ref[1]
        return e1 + self.lam * e, e1

    def command(self, t, x, xc, ref, omega_r):
        sig, e1 = self.sigma(x, ref)
        alpha = (ref[2] - self.lam * e1 - self.k * sig
                 - self.eta * np.clip(sig / self.phi, -1.0, 1.0))
        return nominal_inversion(self.nom, x, alpha, omega_r)


class OpenLoop(Controller):
    """The rotor-speed program of ``[openloop]``: w_i(t) = base + amplitude sin(omega t +
    phase), as v = [cos(phi) cos(theta) u1, u2, u3, u4] with u = M w|w| (eq. 5, known b, d)."""

    def __init__(self, sc, nom):
        super().__init__(sc, nom)
        g, v = sc.openloop, sc.vehicle
        self.prog = [np.asarray(x, float) for x in (g.base_rad_s, g.amplitude_rad_s,
                                                    g.omega_rad_s, g.phase_rad)]
        self.M = rotor_matrix(v.b, v.d, v.L)

    def command(self, t, x, xc, ref, omega_r):
        base, amp, om, ph = self.prog
        w = base + amp * np.sin(om * t + ph)
        u = self.M @ (w * np.abs(w))
        u[0] *= math.cos(x[3]) * math.cos(x[4])
        return u


CONTROLLERS = {"adaptive": Adaptive, "pid": PID, "lqr": LQR, "smc": SMC, "openloop": OpenLoop}


class OuterLoop:
    """3-D position tracking (``[trajectory]`` with ``[outer]``), independent of the kernel's
    ``tracking`` part: the numpy twin the RotorPy cross-check flies (docs/plant.md, "3-D
    tracking").

    At a control sample, from the plant state x (12) and the integral states xi = int (p_d - p)
    dt (x, y), the wanted horizontal acceleration
        a = p_d_ddot + K_v (p_d_dot - p_dot) + K_p (p_d - p) + K_i xi
    becomes the roll and pitch that tilt eq. 6's thrust that way (held to the next sample):
        theta_c = atan((a_x cos psi + a_y sin psi) / g_z),
        phi_c = atan(cos theta_c (a_x sin psi - a_y cos psi) / g_z),  g_z = max(g + z_d_ddot, g/10),
    each clipped to +-max_tilt. The command filter, critically damped of bandwidth w_f,
        phi_f_ddot = w_f^2 (phi_c - phi_f) - 2 w_f phi_f_dot   (and theta),
    gives the inner loop q_d = [z_d, phi_f, theta_f, psi_d] and its two derivatives.
    States s = [phi_f, phi_f_dot, theta_f, theta_f_dot, xi_x, xi_y], integrated with the plant;
    the filter starts at rest at the initial roll and pitch.
    """

    n_states = 6

    def __init__(self, sc):
        tr, ou = sc.trajectory, sc.outer
        if tr.kind == "none":
            raise ValueError("OuterLoop: the scenario has no [trajectory]")
        self.traj = tr
        self.kp = np.asarray(ou.kp, dtype=float)
        self.kv = np.asarray(ou.kv, dtype=float)
        self.ki = np.asarray(ou.ki, dtype=float)
        self.wf = float(ou.filter_rad_s)
        self.tilt = math.radians(ou.max_tilt_deg)
        self.yaw = math.radians(tr.yaw_deg)
        self.g = sc.vehicle.g
        self._last = (math.nan, None)

    def states0(self, x) -> np.ndarray:
        return np.array([x[3], 0.0, x[4], 0.0, 0.0, 0.0])

    def trajectory(self, t: float):
        """(p_d, p_d_dot, p_d_ddot) at t, each (3,). The last time's values are kept: the
        command and the reference at a sample, and the reference and the states' derivative
        in a right-hand side, ask for the same t."""
        if self._last[0] != t:
            p, v, a = self.traj.evaluate(t)
            self._last = (t, (p[0], v[0], a[0]))
        return self._last[1]

    def command(self, t, x, s) -> np.ndarray:
        """[phi_c, theta_c] at a control sample."""
        p, v, acc = self.trajectory(t)
        ax, ay = (acc[:2] + self.kv * (v[:2] - x[6:8]) + self.kp * (p[:2] - x[0:2])
                  + self.ki * s[4:6])
        gz = max(self.g + acc[2], 0.1 * self.g)
        c, sn = math.cos(x[5]), math.sin(x[5])
        theta_c = min(max(math.atan((ax * c + ay * sn) / gz), -self.tilt), self.tilt)
        phi_c = min(max(math.atan(math.cos(theta_c) * (ax * sn - ay * c) / gz), -self.tilt),
                    self.tilt)
        return np.array([phi_c, theta_c])

    def _filter_acc(self, s, cmd):
        return self.wf ** 2 * (cmd - s[[0, 2]]) - 2.0 * self.wf * s[[1, 3]]

    def reference(self, t, s, cmd):
        """The inner loop's (q_d, q_d_dot, q_d_ddot) from the filter's states s and command."""
        p, v, acc = self.trajectory(t)
        fa = self._filter_acc(s, cmd)
        return (np.array([p[2], s[0], s[2], self.yaw]), np.array([v[2], s[1], s[3], 0.0]),
                np.array([acc[2], fa[0], fa[1], 0.0]))

    def rhs(self, t, x, s, cmd) -> np.ndarray:
        p = self.trajectory(t)[0]
        fa = self._filter_acc(s, cmd)
        return np.array([s[1], fa[0], s[3], fa[1], p[0] - x[0], p[1] - x[1]])


class ReferenceModel:
    """The closed loop of a Scenario, integrated piecewise with DOP853.

    ``controller``: an object with the controller interface (module docstring), or a class
    taking (sc, nominal); default: ``CONTROLLERS[sc.controller.kind]``.
    """

    def __init__(self, sc, step: float | None = None, rtol: float = 1e-10, atol: float = 1e-12,
                 controller=None):
        veh = sc.vehicle
        if sc.rotors.priority != "none":
            raise NotImplementedError("reference model: rotors.priority = 'attitude' not modelled")
        self.g = veh.g
        self.jr = veh.Jr
        self.M = rotor_matrix(veh.b, veh.d, veh.L)
        self.Minv = np.linalg.inv(self.M)
        self.wmin, self.wmax = veh.w_min, veh.w_max
        self.limits = bool(sc.rotors.limits)
        self.a0 = np.array([veh.m, veh.Ixx, veh.Iyy, veh.Izz])
        self.nominal = self.a0 * np.asarray(sc.estimates.factor, dtype=float)
        self.nom = Nominal(a=self.nominal.copy(), g=self.g, jr=self.jr)
        if controller is None:
            controller = CONTROLLERS[sc.controller.kind]
        self.ctrl = controller(sc, self.nom) if isinstance(controller, type) else controller
        self.nc = int(self.ctrl.n_states)
        self.i_kappa = N_PLANT  # the kernel's order: plant, kappa, controller (then chi)
        self.i_c = N_PLANT + 8
        self.i_chi = self.i_c + self.nc
        self.n_z = self.i_chi + 8
        self.sched_t = list(sc.plant.schedule_times_s)
        self.sched_f = [np.asarray(f, dtype=float) for f in sc.plant.schedule_factors]
        sim = sc.simulation
        self.tc = sim.control_period_s
        self.step = sim.dt_s if step is None else step
        self.ratio = int(round(self.tc / self.step))
        assert abs(self.ratio * self.step - self.tc) < 1e-12 * self.tc
        self.duration = sim.duration_s
        ref = sc.reference
        scale = np.array([1.0, math.pi / 180.0, math.pi / 180.0, math.pi / 180.0])
        self.r_off = np.asarray(ref.offset, dtype=float) * scale
        self.r_amp = np.asarray(ref.amplitude, dtype=float) * scale
        self.r_w = np.asarray(ref.omega_rad_s, dtype=float)
        self.r_ph = np.asarray(ref.phase_rad, dtype=float)
        dist = sc.disturbance
        self.dist_on = bool(dist.enabled)
        self.t_on, self.t_off = dist.t_on_s, dist.t_off_s
        self.A = np.asarray(dist.A, dtype=float)
        self.C = np.asarray(dist.C, dtype=float)
        self.chi0 = np.asarray(dist.chi0, dtype=float)
        obs = sc.observer
        self.obs_on = bool(obs.enabled)
        self.comp_on = self.obs_on and bool(obs.compensate)
        self.obs_model = obs.model
        self.gamma_model = obs.gamma_model
        self.Lv = obs.gain_matrix(self.A, self.C) if self.obs_on else np.zeros((8, 4))
        self.AmLC = self.A - self.Lv @ self.C
        ini = sc.initial
        self.x0 = np.concatenate([ini.position_m, np.radians(ini.attitude_deg),
                                  ini.velocity_m_s, np.radians(ini.rates_deg_s)])
        self.rtol, self.atol = rtol, atol

    # --- pieces -----------------------------------------------------------------------------
    def true_params(self, t: float) -> np.ndarray:
        a = self.a0.copy()
        for ts, f in zip(self.sched_t, self.sched_f, strict=True):
            if t >= ts:
                a = self.a0 * f
        return a

    def window(self, t: float) -> float:
        return 1.0 if (self.dist_on and self.t_on <= t < self.t_off) else 0.0

    def reference(self, t: float):
        arg = self.r_w * t + self.r_ph
        qd = self.r_off + self.r_amp * np.sin(arg)
        qd1 = self.r_amp * self.r_w * np.cos(arg)
        qd2 = -self.r_amp * self.r_w ** 2 * np.sin(arg)
        return qd, qd1, qd2

    def acc(self, z, a, u, jr_om):
        """Eq. 6 velocity-row accelerations [z, phi, theta, psi] without disturbance."""
        phi, th = z[3], z[4]
        p, q, r = z[9], z[10], z[11]
        m, ixx, iyy, izz = a
        return np.array([
            -self.g + math.cos(phi) * math.cos(th) * u[0] / m,
            (q * r * (iyy - izz) - jr_om * q + u[1]) / ixx,
            (r * p * (izz - ixx) + jr_om * p + u[2]) / iyy,
            (p * q * (ixx - iyy) + u[3]) / izz,
        ])

    def xc(self, z) -> np.ndarray:
        return z[self.i_c:self.i_chi]

    def model_params(self, which, z, a_true):
        if which == "estimate":
            return self.ctrl.params(self.xc(z))
        if which == "true":
            return a_true.copy()
        return self.nominal.copy()

    def dhat(self, z) -> np.ndarray:
        if not self.obs_on:
            return np.zeros(4)
        return self.C @ (z[self.i_kappa:self.i_kappa + 8] + self.Lv @ z[NU])

    def initial_state(self) -> np.ndarray:
        z = np.zeros(self.n_z)
        z[:N_PLANT] = self.x0
        z[self.i_c:self.i_chi] = self.ctrl.states0(self.x0.copy(), self.reference(0.0))
        z[self.i_kappa:self.i_kappa + 8] = -self.Lv @ z[NU]  # chi_hat(0) = 0
        z[self.i_chi:self.i_chi + 8] = self.chi0
        return z

    # --- closed loop ------------------------------------------------------------------------
    def rhs(self, t, z, a_true, u, jr_om, win, sat, ref=None):
        """dz/dt with the applied u and Jr Omega_r held; ``sat``: saturated and limits on;
        ``ref``: the reference at t (computed if None)."""
        dz = np.zeros(self.n_z)
        phi, th, psi = z[3], z[4], z[5]
        m = a_true[0]
        acc = self.acc(z, a_true, u, jr_om)
        ik, ic = self.i_kappa, self.i_chi
        chi = z[ic:ic + 8]
        d = win * (self.C @ chi)
        dz[0:6] = z[6:12]
        dz[6] = (math.cos(phi) * math.sin(th) * math.cos(psi)
                 + math.sin(phi) * math.sin(psi)) * u[0] / m
        dz[7] = (math.cos(phi) * math.sin(th) * math.sin(psi)
                 - math.sin(phi) * math.cos(psi)) * u[0] / m
        dz[8:12] = acc + d
        if self.nc:
            ref = self.reference(t) if ref is None else ref
            dz[self.i_c:ic] = self.ctrl.rhs(t, z[:N_PLANT], self.xc(z), ref, sat)
        if self.obs_on:
            am = self.model_params(self.obs_model, z, a_true)
            nu = z[NU]
            kap = z[ik:ik + 8]
            acc_m = self.acc(z, am, u, jr_om)
            # eq. 48 with the sign of errata 6
            dz[ik:ik + 8] = (self.AmLC @ kap + self.A @ (self.Lv @ nu)
                             - self.Lv @ (acc_m + self.C @ (self.Lv @ nu)))
        dz[ic:ic + 8] = self.A @ chi
        return dz

    def virtual(self, t, z, a_true, omega_r, ref=None):
        """The controller's v at (t, z) with composite control (eq. 54); also d_hat."""
        ref = self.reference(t) if ref is None else ref
        v = self.ctrl.command(t, z[:N_PLANT], self.xc(z), ref, omega_r)
        dh = self.dhat(z)
        if self.comp_on:
            v = v - self.model_params(self.gamma_model, z, a_true) * dh
        return v, dh

    def allocate(self, v, z):
        """u1 = v1 / (cos phi cos theta), eq. 5, limits: (u_cmd, u_app, w_cmd, w_app, sat)."""
        u_cmd = v.copy()
        u_cmd[0] = v[0] / (math.cos(z[3]) * math.cos(z[4]))
        w2 = self.Minv @ u_cmd
        w_cmd = np.sign(w2) * np.sqrt(np.abs(w2))
        sat = bool(w_cmd.max() > self.wmax or w_cmd.min() < self.wmin)
        if self.limits:
            w2a = np.clip(w2, self.wmin ** 2, self.wmax ** 2)
            u_app = self.M @ w2a
            w_app = np.sqrt(w2a)
        else:
            u_app = u_cmd.copy()
            w_app = w_cmd.copy()
        return u_cmd, u_app, w_cmd, w_app, sat

    def control(self, t, z, a_true, omega_meas):
        """Sampled controller at t: (v, u_cmd, u_app, w_cmd, w_app, Omega_r applied, sat, dhat)."""
        v, dh = self.virtual(t, z, a_true, omega_meas)
        u_cmd, u_app, w_cmd, w_app, sat = self.allocate(v, z)
        return v, u_cmd, u_app, w_cmd, w_app, signed_rotor_sum(w_app), sat, dh

    def run(self, duration: float | None = None) -> RefResult:
        """The sampled-data loop (zero-order hold), one DOP853 call per integration step."""
        duration = self.duration if duration is None else duration
        n_steps = int(round(duration / self.step))
        z = self.initial_state()
        rec = {k: [] for k in ("t", "z", "dh", "wc", "wa", "uc", "ua", "v", "sat")}
        om = 0.0
        u_app = np.zeros(4)
        sat_on = False
        nfev = 0
        for k in range(n_steps):
            t = k * self.step
            a_true = self.true_params(t)
            if k % self.ratio == 0:
                v, u_cmd, u_app, w_cmd, w_app, om, sat, dh = self.control(t, z, a_true, om)
                sat_on = sat and self.limits
                for key, val in (("t", t), ("z", z.copy()), ("dh", dh), ("wc", w_cmd),
                                 ("wa", w_app), ("uc", u_cmd), ("ua", u_app), ("v", v),
                                 ("sat", sat)):
                    rec[key].append(val)
            t1 = (k + 1) * self.step
            sol = solve_ivp(self.rhs, (t, t1), z, method="DOP853", rtol=self.rtol,
                            atol=self.atol, first_step=t1 - t,
                            args=(a_true, u_app, self.jr * om, self.window(t), sat_on))
            if not sol.success:
                raise RuntimeError(f"reference integration failed at t = {t}: {sol.message}")
            nfev += sol.nfev
            z = sol.y[:, -1].copy()
        return self._result(rec, z, nfev)

    def continuous_rhs(self, t, z):
        """dz/dt with the control evaluated at (t, z) (the module docstring's continuous mode)."""
        a_true = self.true_params(t)
        ref = self.reference(t)
        # Omega_r of the command itself: one fixed-point pass
        v0, _ = self.virtual(t, z, a_true, 0.0, ref)
        om = signed_rotor_sum(self.allocate(v0, z)[3])
        v, _ = self.virtual(t, z, a_true, om, ref)
        _, u_app, _, w_app, sat = self.allocate(v, z)
        return self.rhs(t, z, a_true, u_app, self.jr * signed_rotor_sum(w_app), self.window(t),
                        sat and self.limits, ref)

    def run_continuous(self, duration: float | None = None, method: str = "RK45",
                       rtol: float = 1e-6, atol: float = 1e-8):
        """The loop with the control inside the right-hand side (continuous in time), one
        solve_ivp call for the whole flight: (final state, nfev, solver status)."""
        duration = self.duration if duration is None else duration
        sol = solve_ivp(self.continuous_rhs, (0.0, duration), self.initial_state(),
                        method=method, rtol=rtol, atol=atol)
        return sol.y[:, -1], sol.nfev, sol.status

    def _result(self, rec, z, nfev) -> RefResult:
        Z = np.array(rec["z"])
        XC = Z[:, self.i_c:self.i_chi]
        return RefResult(
            t=np.array(rec["t"]), states=Z[:, :N_PLANT], controller_states=XC,
            estimates=np.array([self.ctrl.params(xc) for xc in XC]),
            dhat_bias=np.array([self.ctrl.bias(xc) for xc in XC]),
            kappa=Z[:, self.i_kappa:self.i_kappa + 8],
            disturbance_estimate=np.array(rec["dh"]), w_cmd=np.array(rec["wc"]),
            w_app=np.array(rec["wa"]), u_cmd=np.array(rec["uc"]), u_app=np.array(rec["ua"]),
            v=np.array(rec["v"]), saturated=np.array(rec["sat"], dtype=bool), final=z,
            nfev=int(nfev),
        )


def simulate_reference(sc, duration: float | None = None, step: float | None = None,
                       rtol: float = 1e-10, atol: float = 1e-12, controller=None) -> RefResult:
    """Reference flight of a scenario (``step``: schedule/window sampling, default sc's dt)."""
    return ReferenceModel(sc, step=step, rtol=rtol, atol=atol, controller=controller).run(duration)
