"""Independent plain-numpy/scipy reference of the adaptquad closed loop (not the kernel's code).

Used by ``test_reference.py`` and ``test_integrator.py`` to check the compiled RK4 kernel
(``adaptquad.kernels.flight``) against a DOP853 integration of the same sampled-data closed loop.
Only scenario *data* is read from a :class:`adaptquad.scenario.Scenario` (plus the scenario's
observer-gain construction ``sc.observer.gain_matrix``); nothing of the kernel or of
``adaptquad.simulate`` is used.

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

Controller (errata 1-3, 15).  With the virtual input v1 = cos(phi) cos(theta) u1 the altitude row
is m z_ddot + m g = v1 + m d1, so for q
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

N_PLANT = 12
I_AHAT = 12
I_DHAT = 16
I_KAPPA = 20
I_CHI = 28
N_Z = 36


@dataclass
class RefResult:
    """Reference trajectory at the control samples t (same layout as adaptquad's SimResult)."""

    t: np.ndarray
    states: np.ndarray  # (n, 12)
    estimates: np.ndarray  # (n, 4)
    dhat_bias: np.ndarray  # (n, 4)
    kappa: np.ndarray  # (n, 8)
    disturbance_estimate: np.ndarray  # (n, 4)
    w_cmd: np.ndarray  # (n, 4)
    w_app: np.ndarray  # (n, 4)
    u_cmd: np.ndarray  # (n, 4)
    u_app: np.ndarray  # (n, 4)
    final: np.ndarray  # (36,) state at the end


def rotor_matrix(b: float, d: float, arm: float) -> np.ndarray:
    """M of eq. 5: [u1, u2, u3, u4] = M [w1^2, w2^2, w3^2, w4^2]."""
    bl = b * arm
    return np.array([[b, b, b, b],
                     [0.0, -bl, 0.0, bl],
                     [-bl, 0.0, bl, 0.0],
                     [-d, d, -d, d]])


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class ReferenceModel:
    """The closed loop of a Scenario, integrated piecewise with DOP853."""

    def __init__(self, sc, step: float | None = None, rtol: float = 1e-10, atol: float = 1e-12):
        veh = sc.vehicle
        self.g = veh.g
        self.jr = veh.Jr
        self.M = rotor_matrix(veh.b, veh.d, veh.L)
        self.Minv = np.linalg.inv(self.M)
        self.wmin, self.wmax = veh.w_min, veh.w_max
        self.limits = bool(sc.rotors.limits)
        self.a0 = np.array([veh.m, veh.Ixx, veh.Iyy, veh.Izz])
        self.nominal = self.a0 * np.asarray(sc.estimates.factor, dtype=float)
        self.sched_t = list(sc.plant.schedule_times_s)
        self.sched_f = [np.asarray(f, dtype=float) for f in sc.plant.schedule_factors]
        sim = sc.simulation
        self.tc = sim.control_period_s
        self.step = sim.dt_s if step is None else step
        self.ratio = int(round(self.tc / self.step))
        assert abs(self.ratio * self.step - self.tc) < 1e-12 * self.tc
        self.duration = sim.duration_s
        gains = sc.gains
        self.lam = np.asarray(gains.lambda_, dtype=float)
        self.gamma1 = np.asarray(gains.gamma1, dtype=float)
        self.kd = np.asarray(gains.k_d, dtype=float)
        self.gamma2 = np.asarray(gains.gamma2, dtype=float)
        aw = sc.adaptation.antiwindup
        if aw not in ("none", "freeze"):
            raise NotImplementedError("reference model: projection anti-windup not modelled")
        self.freeze = aw == "freeze"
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

    def errors(self, t, z):
        qd, qd1, qd2 = self.reference(t)
        e = z[2:6] - qd
        e1 = z[8:12] - qd1
        s = e1 + self.lam * e
        qr1 = qd1 - self.lam * e
        qr2 = qd2 - self.lam * e1
        return s, qr1, qr2, qd

    def regressor(self, z, qr1, qr2) -> np.ndarray:
        """Y with Y a = H q_r_ddot + C_I(eta_dot) q_r_dot + G (built as a matrix)."""
        Y = np.zeros((4, 4))
        Y[0, 0] = qr2[0] + self.g
        etad = z[9:12]
        etr = qr1[1:4]
        # C_I q_r_dot = -(I eta_dot) x eta_r_dot = eta_r_dot x (I eta_dot); column j of the
        # inertia part: d/dI_j of that, i.e. eta_r_dot x (e_j eta_dot_j), plus I_j q_r_ddot_j e_j
        for j in range(3):
            col = np.zeros(3)
            col[j] = etad[j]
            Y[1:4, 1 + j] = np.cross(etr, col)
            Y[1 + j, 1 + j] += qr2[1 + j]
        return Y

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

    def model_params(self, which, z, a_true):
        if which == "estimate":
            return z[I_AHAT:I_AHAT + 4].copy()
        if which == "true":
            return a_true.copy()
        return self.nominal.copy()

    def dhat(self, z) -> np.ndarray:
        if not self.obs_on:
            return np.zeros(4)
        return self.C @ (z[I_KAPPA:I_KAPPA + 8] + self.Lv @ z[[8, 9, 10, 11]])

    # --- closed loop ------------------------------------------------------------------------
    def rhs(self, t, z, a_true, u, jr_om, win, frozen):
        dz = np.zeros(N_Z)
        phi, th, psi = z[3], z[4], z[5]
        m = a_true[0]
        acc = self.acc(z, a_true, u, jr_om)
        chi = z[I_CHI:I_CHI + 8]
        d = win * (self.C @ chi)
        dz[0:6] = z[6:12]
        dz[6] = (math.cos(phi) * math.sin(th) * math.cos(psi)
                 + math.sin(phi) * math.sin(psi)) * u[0] / m
        dz[7] = (math.cos(phi) * math.sin(th) * math.sin(psi)
                 - math.sin(phi) * math.cos(psi)) * u[0] / m
        dz[8:12] = acc + d
        if not frozen:
            s, qr1, qr2, _ = self.errors(t, z)
            Y = self.regressor(z, qr1, qr2)
            dz[I_AHAT:I_AHAT + 4] = -self.gamma1 * (Y.T @ s)
            dz[I_DHAT:I_DHAT + 4] = self.gamma2 * s
        if self.obs_on:
            am = self.model_params(self.obs_model, z, a_true)
            nu = z[[8, 9, 10, 11]]
            kap = z[I_KAPPA:I_KAPPA + 8]
            acc_m = self.acc(z, am, u, jr_om)
            dz[I_KAPPA:I_KAPPA + 8] = ((self.A - self.Lv @ self.C) @ kap + self.A @ (self.Lv @ nu)
                                       - self.Lv @ (acc_m + self.C @ (self.Lv @ nu)))
        dz[I_CHI:I_CHI + 8] = self.A @ chi
        return dz

    def control(self, t, z, a_true, jr_om_meas):
        """Sampled controller at t: returns (u_cmd, u_app, w_cmd, w_app, Jr Omega_r, sat, dhat)."""
        s, qr1, qr2, _ = self.errors(t, z)
        Y = self.regressor(z, qr1, qr2)
        cgyro = np.zeros((4, 4))
        cgyro[1:4, 1:4] = -_skew(np.array([0.0, 0.0, jr_om_meas]))
        v = Y @ z[I_AHAT:I_AHAT + 4] + cgyro @ qr1 - z[I_DHAT:I_DHAT + 4] - self.kd * s
        dh = self.dhat(z)
        if self.comp_on:
            v = v - self.model_params(self.gamma_model, z, a_true) * dh
        u_cmd = v.copy()
        u_cmd[0] = v[0] / (math.cos(z[3]) * math.cos(z[4]))
        w2 = self.Minv @ u_cmd
        w_cmd = np.sign(w2) * np.sqrt(np.abs(w2))
        sat = bool(np.any(w_cmd > self.wmax) or np.any(w_cmd < self.wmin))
        if self.limits:
            w2a = np.clip(w2, self.wmin ** 2, self.wmax ** 2)
            u_app = self.M @ w2a
            w_app = np.sqrt(w2a)
        else:
            u_app = u_cmd.copy()
            w_app = w_cmd.copy()
        jr_om = self.jr * (-w_app[0] + w_app[1] - w_app[2] + w_app[3])
        return u_cmd, u_app, w_cmd, w_app, jr_om, sat, dh

    def run(self, duration: float | None = None) -> RefResult:
        duration = self.duration if duration is None else duration
        n_steps = int(round(duration / self.step))
        z = np.zeros(N_Z)
        z[:12] = self.x0
        z[I_AHAT:I_AHAT + 4] = self.nominal
        z[I_KAPPA:I_KAPPA + 8] = -self.Lv @ z[[8, 9, 10, 11]]
        z[I_CHI:I_CHI + 8] = self.chi0
        rec = {k: [] for k in ("t", "z", "dh", "wc", "wa", "uc", "ua")}
        jr_om = 0.0
        u_app = np.zeros(4)
        frozen = False
        for k in range(n_steps):
            t = k * self.step
            a_true = self.true_params(t)
            if k % self.ratio == 0:
                u_cmd, u_app, w_cmd, w_app, jr_new, sat, dh = self.control(t, z, a_true, jr_om)
                jr_om = jr_new
                frozen = self.freeze and sat and self.limits
                rec["t"].append(t)
                rec["z"].append(z.copy())
                rec["dh"].append(dh)
                rec["wc"].append(w_cmd)
                rec["wa"].append(w_app)
                rec["uc"].append(u_cmd)
                rec["ua"].append(u_app)
            t1 = (k + 1) * self.step
            sol = solve_ivp(self.rhs, (t, t1), z, method="DOP853", rtol=self.rtol,
                            atol=self.atol, first_step=t1 - t,
                            args=(a_true, u_app, jr_om, self.window(t), frozen))
            if not sol.success:
                raise RuntimeError(f"reference integration failed at t = {t}: {sol.message}")
            z = sol.y[:, -1].copy()
        Z = np.array(rec["z"])
        return RefResult(
            t=np.array(rec["t"]), states=Z[:, :12], estimates=Z[:, I_AHAT:I_AHAT + 4],
            dhat_bias=Z[:, I_DHAT:I_DHAT + 4], kappa=Z[:, I_KAPPA:I_KAPPA + 8],
            disturbance_estimate=np.array(rec["dh"]), w_cmd=np.array(rec["wc"]),
            w_app=np.array(rec["wa"]), u_cmd=np.array(rec["uc"]), u_app=np.array(rec["ua"]),
            final=z,
        )


def simulate_reference(sc, duration: float | None = None, step: float | None = None,
                       rtol: float = 1e-10, atol: float = 1e-12) -> RefResult:
    """Reference flight of a scenario (``step``: schedule/window sampling, default sc's dt)."""
    return ReferenceModel(sc, step=step, rtol=rtol, atol=atol).run(duration)
