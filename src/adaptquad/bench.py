"""Benchmark of the compiled closed-loop kernel against a straightforward scipy implementation.

:func:`run_bench` measures, in one process and on the paper's Sim 3 (set point z = 1 m from a
10 deg attitude, 20 % uncertainty, rotor limits, disturbance of eq. 44, observer on):

* compile time: the first call of ``fly_batch`` minus a warm call of the same size, and whether
  numba's on-disk cache was hit (the kernel uses ``cache=True``);
* kernel throughput on all threads and on one thread (``numba.set_num_threads``), counting the
  flight-steps actually simulated (sum over flights of t_end / dt: the kernel stops diverged
  flights early). Two gain sets: the paper's PSO box [0, 500]^3 for (Lambda, Gamma1, K_D), where
  many flights wind up (errata 13), and a "stable" box [0.1, 5]^3, which is the honest figure;
* a baseline: the same closed loop written in plain numpy and integrated by one
  ``scipy.integrate.solve_ivp`` call per flight (RK45, rtol 1e-6), controller evaluated inside the
  right-hand side (continuous in time);
* agreement: a tight-tolerance reference (DOP853, rtol 1e-10, atol 1e-12) with the kernel's
  zero-order hold, integrated piecewise over each hold interval, against the kernel's final
  states (28: plant 12, a_hat 4, D_hat 4, kappa 8).

The equations of both scipy implementations are written here from the paper and its errata
(s = e_dot + Lambda e, v1 = cos(phi) cos(theta) u1, H = diag(m, I), C_I = -S(I eta_dot),
U = Y a_hat + C_gyro q_r_dot - D_hat - K_D s, a_hat_dot = -Gamma1 Y^T s, D_hat_dot = Gamma2 s,
kappa_dot = (A - Lv C) kappa + A Lv v - Lv (f + g1 u + C Lv v), d_hat = C (kappa + Lv v),
composite v -= diag(gamma params) d_hat, signed Omega_r, rotor limits clipping squared speeds);
they share no code with the kernel, only the parameter values.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time

import numba
import numpy as np
import scipy
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from .kernels import layout as K
from .kernels.flight import empty_outputs, fly_batch
from .scenario import MODELS, Scenario, load_scenario
from .simulate import build_params, set_gains

GAINS = ("lambda", "gamma1", "k_d")
RANDOM_BOX = (0.0, 500.0)
STABLE_BOX = (0.1, 5.0)
BASELINE_RTOL = 1e-6
BASELINE_ATOL = 1e-8
REF_RTOL = 1e-10
REF_ATOL = 1e-12
AGREEMENT_TOL = 1e-6


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo, else ``platform.processor()``."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _run_kernel(P: np.ndarray, dt: float, ratio: int, n_steps: int) -> np.ndarray:
    P = np.ascontiguousarray(P, dtype=np.float64)
    S, R = empty_outputs(P.shape[0], 0)
    fly_batch(P, float(dt), int(ratio), int(n_steps), 1, S, R)
    return S


def _time_kernel(P, dt, ratio, n_steps, repeats: int, warmup: bool = True):
    """Median wall time of ``repeats`` kernel calls (after one warm-up call) and the summaries."""
    if warmup:
        _run_kernel(P, dt, ratio, n_steps)
    times = []
    S = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        S = _run_kernel(P, dt, ratio, n_steps)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, S


def _draw_gains(P0: np.ndarray, rng: np.random.Generator, n: int, box) -> np.ndarray:
    P = np.tile(P0, (n, 1))
    set_gains(P, GAINS, rng.uniform(box[0], box[1], size=(n, len(GAINS))))
    return P


def _throughput(wall: float, S: np.ndarray, dt: float) -> dict:
    steps = float(np.sum(np.round(S[:, K.S_T_END] / dt)))
    n = S.shape[0]
    return {
        "wall_s": wall,
        "flights": n,
        "flight_steps": steps,
        "flights_per_s": n / wall,
        "flight_steps_per_s": steps / wall,
        "ns_per_flight_step": wall / steps * 1e9 if steps else math.inf,
        "completed_fraction": float(np.mean(S[:, K.S_STATUS] == K.ST_OK)),
    }


# ------------------------------------------------------------------------------------------------
# The closed loop in plain numpy (shared by the baseline and the zero-order-hold reference)
# ------------------------------------------------------------------------------------------------
class ClosedLoop:
    """Plant (eq. 6), adaptive controller (corrected eqs. 14-24), observer (eqs. 45-49) and
    composite control (eq. 54) for one flight, from a scenario and that flight's gains."""

    def __init__(self, sc: Scenario, lam, gamma1, kd, gamma2=None):
        v = sc.vehicle
        if sc.adaptation.antiwindup != "none":
            raise ValueError("the scipy closed loop implements antiwindup = 'none' only")
        if sc.plant.schedule_times_s:
            raise ValueError("the scipy closed loop implements constant true parameters only")
        self.g = v.g
        self.a_true = np.array([v.m, v.Ixx, v.Iyy, v.Izz])
        self.jr, self.arm, self.b, self.dcoef = v.Jr, v.L, v.b, v.d
        self.limits = sc.rotors.limits
        self.wmin2, self.wmax2 = v.w_min**2, v.w_max**2
        self.lam = np.broadcast_to(np.asarray(lam, float), (4,)).copy()
        self.gamma1 = np.broadcast_to(np.asarray(gamma1, float), (4,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, float), (4,)).copy()
        g2 = sc.gains.gamma2 if gamma2 is None else gamma2
        self.gamma2 = np.broadcast_to(np.asarray(g2, float), (4,)).copy()
        self.ahat0 = sc.initial_estimates.copy()
        self.x0 = sc.initial.state()
        off, amp = sc.reference.si()
        self.ref_off, self.ref_amp = off, amp
        self.ref_w = np.asarray(sc.reference.omega_rad_s, float)
        self.ref_ph = np.asarray(sc.reference.phase_rad, float)
        dist = sc.disturbance
        self.A = np.asarray(dist.A, float)
        self.C = np.asarray(dist.C, float)
        self.chi0 = np.asarray(dist.chi0, float)
        self.dist_on = dist.enabled
        self.t_on, self.t_off = dist.t_on_s, dist.t_off_s
        # chi(t) = expm(A t) chi0 in closed form by eigen-decomposition (exact for the paper's
        # harmonic exosystem); fall back to expm if A is (nearly) defective
        lam_a, V = np.linalg.eig(self.A)
        self._eig = None
        if np.linalg.cond(V) < 1e8:
            self._eig = (lam_a, V, np.linalg.solve(V, self.chi0.astype(complex)))
        obs = sc.observer
        self.obs_on = obs.enabled
        self.comp_on = obs.enabled and obs.compensate
        self.obs_model = MODELS[obs.model]
        self.gamma_model = MODELS[obs.gamma_model]
        self.Lv = obs.gain_matrix(self.A, self.C) if obs.enabled else np.zeros((8, 4))
        self.AmLC = self.A - self.Lv @ self.C
        self.ALv = self.A @ self.Lv
        self.CLv = self.C @ self.Lv
        # inverse allocation (eq. 5): w^2 = M^-1 u
        b, d, arm = self.b, self.dcoef, self.arm
        M = np.array([[b, b, b, b],
                      [0.0, -b * arm, 0.0, b * arm],
                      [-b * arm, 0.0, b * arm, 0.0],
                      [-d, d, -d, d]])
        self.M = M
        self.Minv = np.linalg.inv(M)

    # pieces ------------------------------------------------------------------------------
    def y0(self) -> np.ndarray:
        y = np.zeros(K.N_Y)
        y[:12] = self.x0
        y[12:16] = self.ahat0
        vel = np.array([y[8], y[9], y[10], y[11]])
        y[20:28] = -self.Lv @ vel  # chi_hat(0) = 0
        return y

    def chi(self, t: float) -> np.ndarray:
        if self._eig is not None:
            lam_a, V, c0 = self._eig
            return (V @ (np.exp(lam_a * t) * c0)).real
        return expm(self.A * t) @ self.chi0

    def window(self, t: float) -> bool:
        return self.dist_on and self.t_on <= t < self.t_off

    def reference(self, t: float):
        arg = self.ref_w * t + self.ref_ph
        sn, cs = np.sin(arg), np.cos(arg)
        qd = self.ref_off + self.ref_amp * sn
        qd1 = self.ref_amp * self.ref_w * cs
        qd2 = -self.ref_amp * self.ref_w**2 * sn
        return qd, qd1, qd2

    def model(self, y, which: int) -> np.ndarray:
        if which == 1:
            return y[12:16]
        if which == 2:
            return self.a_true
        return self.ahat0

    def errors(self, t, y):
        qd, qd1, qd2 = self.reference(t)
        e = y[2:6] - qd
        e1 = y[8:12] - qd1
        s = e1 + self.lam * e
        qr1 = qd1 - self.lam * e
        qr2 = qd2 - self.lam * e1
        return s, qr1, qr2

    def regressor(self, y, qr1, qr2) -> np.ndarray:
        """Y(eta_dot, q_r_dot, q_r_ddot) of eq. 20 with H = diag(m, I), C_I = -S(I eta_dot).

        C_I q_r_dot = -(I eta_dot) x q_r_dot = q_r_dot x (I eta_dot), linear in [Ixx, Iyy, Izz].
        """
        p, q, r = y[9], y[10], y[11]
        pr, qrr, rr = qr1[1], qr1[2], qr1[3]
        return np.array([
            [qr2[0] + self.g, 0.0, 0.0, 0.0],
            [0.0, qr2[1], -rr * q, qrr * r],
            [0.0, rr * p, qr2[2], -pr * r],
            [0.0, -qrr * p, pr * q, qr2[3]],
        ])

    def dhat(self, y) -> np.ndarray:
        if not self.obs_on:
            return np.zeros(4)
        vel = y[8:12]
        return self.C @ (y[20:28] + self.Lv @ vel)

    def command(self, t, y, jr_omega):
        """Controller at (t, y) with Jr Omega_r = ``jr_omega``: applied u and applied Jr Omega_r.

        ``jr_omega`` None: Omega_r of the command itself (an algebraic loop, resolved by one
        fixed-point pass from the command without gyroscopic compensation; Jr Omega_r is ~1e-4
        of the attitude torques).
        """
        s, qr1, qr2 = self.errors(t, y)
        Y = self.regressor(y, qr1, qr2)
        v0 = Y @ y[12:16] - y[16:20] - self.kd * s
        if self.comp_on:
            v0 -= self.model(y, self.gamma_model) * self.dhat(y)
        c = 1.0 / (math.cos(y[3]) * math.cos(y[4]))
        if jr_omega is None:
            _, jr_omega = self._apply(v0, c)
        # known gyroscopic part C_gyro q_r_dot = -(Jr Omega_r e3) x q_r_dot (errata 3, 15)
        v = v0.copy()
        v[1] += jr_omega * qr1[2]
        v[2] -= jr_omega * qr1[1]
        u_app, jr_app = self._apply(v, c)
        return u_app, jr_app, s, Y

    def _apply(self, v, c):
        """u1 = v1 / (cos phi cos theta), rotor speeds, limits (clip w^2): applied u, Jr Omega_r."""
        u = v.copy()
        u[0] = v[0] * c
        w2 = self.Minv @ u
        if self.limits:
            w2 = np.clip(w2, self.wmin2, self.wmax2)
            u_app = self.M @ w2
            w_app = np.sqrt(w2)
        else:
            u_app = u
            w_app = np.sign(w2) * np.sqrt(np.abs(w2))
        return u_app, self.jr * (-w_app[0] + w_app[1] - w_app[2] + w_app[3])  # errata 4

    def rhs_held(self, t, y, u, jr_omega, dist, xy_on=True) -> np.ndarray:
        """dy/dt with the inputs u (applied) and Jr Omega_r held, disturbance accelerations dist."""
        g = self.g
        m, ixx, iyy, izz = self.a_true
        phi, theta, psi = y[3], y[4], y[5]
        p, q, r = y[9], y[10], y[11]
        cphi, cth = math.cos(phi), math.cos(theta)
        dy = np.empty(K.N_Y)
        dy[0:3] = y[6:9]
        dy[3:6] = y[9:12]
        if xy_on:
            sphi, sth, cpsi, spsi = math.sin(phi), math.sin(theta), math.cos(psi), math.sin(psi)
            dy[6] = (cphi * sth * cpsi + sphi * spsi) * u[0] / m
            dy[7] = (cphi * sth * spsi - sphi * cpsi) * u[0] / m
        else:
            dy[6] = dy[7] = 0.0
        dy[8] = -g + cphi * cth * u[0] / m + dist[0]
        dy[9] = (q * r * (iyy - izz) - jr_omega * q + u[1]) / ixx + dist[1]
        dy[10] = (r * p * (izz - ixx) + jr_omega * p + u[2]) / iyy + dist[2]
        dy[11] = (p * q * (ixx - iyy) + u[3]) / izz + dist[3]
        s, qr1, qr2 = self.errors(t, y)
        Y = self.regressor(y, qr1, qr2)
        dy[12:16] = -self.gamma1 * (Y.T @ s)  # eq. 23
        dy[16:20] = self.gamma2 * s  # eq. 24
        if self.obs_on:
            am = self.model(y, self.obs_model)
            vel = y[8:12]
            f_g1u = np.array([
                -g + cphi * cth * u[0] / am[0],
                (q * r * (am[2] - am[3]) - jr_omega * q + u[1]) / am[1],
                (r * p * (am[3] - am[1]) + jr_omega * p + u[2]) / am[2],
                (p * q * (am[1] - am[2]) + u[3]) / am[3],
            ])
            # eq. 48 with the sign of errata 6
            dy[20:28] = self.AmLC @ y[20:28] + self.ALv @ vel - self.Lv @ (f_g1u + self.CLv @ vel)
        else:
            dy[20:28] = 0.0
        return dy

    def rhs_continuous(self, t, y) -> np.ndarray:
        """The baseline: controller evaluated inside the right-hand side, continuous in time.

        The gyroscopic compensation needs Omega_r of the command it is part of (an algebraic
        loop); one fixed-point pass resolves it (Jr Omega_r is ~1e-4 of the attitude torques).
        """
        u, jr_omega, _, _ = self.command(t, y, None)
        dist = self.C @ self.chi(t) if self.window(t) else np.zeros(4)
        return self.rhs_held(t, y, u, jr_omega, dist)


def baseline_flight(cl: ClosedLoop, duration_s: float):
    """One solve_ivp call (RK45, rtol 1e-6) for the whole flight; returns (final state, nfev)."""
    sol = solve_ivp(cl.rhs_continuous, (0.0, duration_s), cl.y0(), method="RK45",
                    rtol=BASELINE_RTOL, atol=BASELINE_ATOL)
    return sol.y[:, -1], sol.nfev, sol.status


def zoh_reference(cl: ClosedLoop, duration_s: float, tc: float):
    """The kernel's sampled-data loop, integrated tightly: the controller is evaluated at
    t_k = k Tc and held over [t_k, t_k + Tc); a_hat, D_hat and kappa are continuous states
    integrated with the plant (DOP853, rtol 1e-10, atol 1e-12, one solve_ivp per interval).

    Conventions of the kernel: the gyroscopic compensation of sample k uses Jr Omega_r of the
    rotor speeds applied since sample k-1 (0 at k = 0); the disturbance window is decided at the
    start of each interval; chi is exact (chi(t_k) = expm(A t_k) chi0).
    """
    n = int(round(duration_s / tc))
    y = cl.y0()
    jr_omega = 0.0
    nfev = 0
    for k in range(n):
        t0 = k * tc
        u, jr_omega, _, _ = cl.command(t0, y, jr_omega)
        win = cl.window(t0)

        def f(t, yy, u=u, jr=jr_omega, win=win):
            dist = cl.C @ cl.chi(t) if win else np.zeros(4)
            return cl.rhs_held(t, yy, u, jr, dist)

        t1 = (k + 1) * tc
        sol = solve_ivp(f, (t0, t1), y, method="DOP853", rtol=REF_RTOL, atol=REF_ATOL,
                        first_step=t1 - t0)
        nfev += sol.nfev
        y = sol.y[:, -1]
        if not np.all(np.isfinite(y)):
            break
    return y, nfev


# ------------------------------------------------------------------------------------------------
# the benchmark
# ------------------------------------------------------------------------------------------------
def _gains_of(P_row: np.ndarray):
    return (P_row[K.P_LAMBDA:K.P_LAMBDA + 4], P_row[K.P_GAMMA1:K.P_GAMMA1 + 4],
            P_row[K.P_KD:K.P_KD + 4], P_row[K.P_GAMMA2:K.P_GAMMA2 + 4])


def bench_bytes(n_flights: int) -> int:
    """Memory of :func:`run_bench` for ``n_flights``: two gain sets (parameter rows, their tiled
    copy and the summaries, kept while the report is built) and the scipy baselines."""
    return 4 * n_flights * (K.N_P + K.N_S) * 8 + 300_000_000


def check_bench_memory(n_flights: int, field: str = "n_flights") -> None:
    """Refuse (ConfigError naming ``field``) a benchmark that cannot fit in memory."""
    from .memory import check

    check(bench_bytes(n_flights), field, n_flights, "benchmark fewer flights")


def run_bench(n_flights: int = 512, seed: int = 0,
              baseline_flights: int = 3, duration_s: float | None = None,
              repeats: int = 5, n_flights_1thread: int | None = 64,
              agreement_duration_s: float = 2.0, verbose: bool = False) -> dict:
    """Run the benchmark; returns a dict (see the module docstring and ``format_report``).

    ``n_flights`` 512 by default: 64 blocks of 8 flights, enough per thread that the two threads
    finish together (with 256, 1.77x scaling was measured against 1.89x with 512).
    ``duration_s`` None: the scenario's 15 s. ``n_flights_1thread``: flights of the one-thread
    run (a throughput per flight-step does not depend on the batch size on one thread; None:
    ``n_flights``). ``agreement_duration_s``: the span of the tight piecewise reference check.
    """
    check_bench_memory(n_flights)
    t_start = time.perf_counter()

    def log(msg):
        if verbose:
            print(f"[bench {time.perf_counter() - t_start:7.1f} s] {msg}", flush=True)

    sc = load_scenario("sim3")
    if duration_s is not None:
        sc = sc.replace(**{"simulation.duration_s": float(duration_s)})
    sim = sc.simulation
    dt, ratio, n_steps = sim.dt_s, sim.ratio, sim.n_steps
    duration = sim.duration_s
    P0 = build_params(sc)
    threads = numba.get_num_threads()
    out: dict = {
        "scenario": "sim3",
        "n_flights": int(n_flights),
        "duration_s": duration,
        "dt_s": dt,
        "control_period_s": sim.control_period_s,
        "threads": threads,
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "numba_version": numba.__version__,
        "numpy_version": np.__version__,
        "scipy_version": scipy.__version__,
        "python_version": platform.python_version(),
        "threading_layer": None,
        "seed": seed,
        "repeats": repeats,
        "loadavg_start": list(os.getloadavg()),
    }

    # ---- compile time / cache ------------------------------------------------------------
    already = len(fly_batch.signatures) > 0
    Psmall = np.tile(P0, (2, 1))
    small_steps = min(n_steps, 100)
    t0 = time.perf_counter()
    _run_kernel(Psmall, dt, ratio, small_steps)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    _run_kernel(Psmall, dt, ratio, small_steps)
    t_warm = time.perf_counter() - t0
    stats = fly_batch.stats
    hits = sum(stats.cache_hits.values())
    misses = sum(stats.cache_misses.values())
    out.update({
        "compile_s": max(t_first - t_warm, 0.0),
        "first_call_s": t_first,
        "warm_call_s": t_warm,
        "compiled_before_bench": already,
        "numba_cache_hit": bool(hits > 0) if not already else None,
        "numba_cache_hits": int(hits),
        "numba_cache_misses": int(misses),
        "numba_cache_dir": stats.cache_path,
    })
    try:
        out["threading_layer"] = numba.threading_layer()
    except ValueError:
        pass
    log(f"compile {out['compile_s']:.3f} s (cache hits {hits}, misses {misses})")

    rng = np.random.default_rng(seed)
    # ---- random gains from the paper's box (many wind up and stop early) -------------------
    P_rand = _draw_gains(P0, rng, n_flights, RANDOM_BOX)
    wall, times, S_rand = _time_kernel(P_rand, dt, ratio, n_steps, repeats, warmup=False)
    r = _throughput(wall, S_rand, dt)
    codes = S_rand[:, K.S_STATUS].astype(int)
    out["random_box"] = list(RANDOM_BOX)
    out["random_box_completed_fraction"] = r["completed_fraction"]
    out["random_box_status_counts"] = {K.STATUS_REASONS[c]: int(np.sum(codes == c))
                                       for c in np.unique(codes)}
    out["random_box_mean_t_end_s"] = float(np.mean(S_rand[:, K.S_T_END]))
    out["random_box_flight_steps_per_s"] = r["flight_steps_per_s"]
    out["random_box_ns_per_flight_step"] = r["ns_per_flight_step"]
    out["random_box_wall_s"] = wall
    ahat = S_rand[:, K.S_Y + K.Y_AHAT]
    done = codes == K.ST_OK
    out["random_box_completed_wound_up_fraction"] = (
        float(np.mean(np.abs(ahat[done]) > 10.0 * P0[K.P_NOMINAL])) if done.any() else 0.0)
    log(f"random box: {r['flight_steps_per_s']:.3g} steps/s, completed {r['completed_fraction']}")

    # ---- stable gains: the honest throughput ----------------------------------------------
    P_stab = _draw_gains(P0, rng, n_flights, STABLE_BOX)
    wall, times, S_stab = _time_kernel(P_stab, dt, ratio, n_steps, repeats)
    st = _throughput(wall, S_stab, dt)
    out["stable_box"] = list(STABLE_BOX)
    out["stable_box_completed_fraction"] = st["completed_fraction"]
    codes_s = S_stab[:, K.S_STATUS].astype(int)
    out["stable_box_status_counts"] = {K.STATUS_REASONS[c]: int(np.sum(codes_s == c))
                                       for c in np.unique(codes_s)}
    out["kernel_wall_s"] = wall
    out["kernel_wall_s_all"] = times
    out["kernel_flight_steps_per_s_best"] = st["flight_steps"] / min(times)
    out["kernel_flight_steps"] = st["flight_steps"]
    out["kernel_flight_steps_per_s"] = st["flight_steps_per_s"]
    out["flights_per_s"] = st["flights_per_s"]
    out["ns_per_flight_step"] = st["ns_per_flight_step"]
    out["ns_per_flight_step_per_thread"] = st["ns_per_flight_step"] * threads
    log(f"stable box: {st['flight_steps_per_s']:.3g} steps/s")

    # ---- one thread ------------------------------------------------------------------------
    n1 = n_flights if n_flights_1thread is None else min(n_flights, n_flights_1thread)
    P1 = P_stab[:n1]
    numba.set_num_threads(1)
    try:
        wall1, _, S1 = _time_kernel(P1, dt, ratio, n_steps, repeats)
    finally:
        numba.set_num_threads(threads)
    one = _throughput(wall1, S1, dt)
    out["n_flights_1thread"] = n1
    out["kernel_flight_steps_per_s_1thread"] = one["flight_steps_per_s"]
    out["flights_per_s_1thread"] = one["flights_per_s"]
    out["ns_per_flight_step_1thread"] = one["ns_per_flight_step"]
    out["thread_scaling"] = st["flight_steps_per_s"] / one["flight_steps_per_s"]
    out["thread_efficiency"] = out["thread_scaling"] / threads
    same = np.array_equal(S1, S_stab[:n1])
    out["results_independent_of_threads"] = bool(same)
    log(f"1 thread: {one['flight_steps_per_s']:.3g} steps/s, same results {same}")

    # ---- baseline and agreement on completed flights of the stable set -----------------------
    ok_idx = np.where(codes_s == K.ST_OK)[0][:baseline_flights]
    out["baseline_method"] = (f"solve_ivp RK45 rtol {BASELINE_RTOL:g} atol {BASELINE_ATOL:g}, "
                              "numpy, controller inside the RHS (continuous), one call per flight")
    bl_wall = 0.0
    bl_time = 0.0
    bl_nfev = []
    bl_diff = []
    for i in ok_idx:
        cl = ClosedLoop(sc, *_gains_of(P_stab[i]))
        t0 = time.perf_counter()
        yb, nfev, status = baseline_flight(cl, duration)
        bl_wall += time.perf_counter() - t0
        bl_time += duration
        bl_nfev.append(int(nfev))
        bl_diff.append(float(np.max(np.abs(yb - S_stab[i, K.S_Y:K.S_Y + K.N_Y]))))
        log(f"baseline flight {i}: nfev {nfev}, status {status}")
    out["baseline_flights"] = len(ok_idx)
    out["baseline_wall_s"] = bl_wall
    out["baseline_nfev"] = bl_nfev
    if bl_wall > 0:
        out["baseline_flight_steps_per_s"] = (bl_time / dt) / bl_wall
        out["speedup_vs_baseline"] = out["kernel_flight_steps_per_s"] / \
            out["baseline_flight_steps_per_s"]
        out["speedup_vs_baseline_1thread"] = out["kernel_flight_steps_per_s_1thread"] / \
            out["baseline_flight_steps_per_s"]
    else:
        out["baseline_flight_steps_per_s"] = None
        out["speedup_vs_baseline"] = None
    # informational: continuous control vs the kernel's zero-order hold differ by O(Tc)
    out["baseline_vs_kernel_max_abs_state_diff"] = max(bl_diff) if bl_diff else None

    # tight zero-order-hold reference over agreement_duration_s
    tc = sim.control_period_s
    ad = min(duration, float(agreement_duration_s))
    ad = round(ad / tc) * tc
    n_ad = int(round(ad / dt))
    S_ad = _run_kernel(P_stab[ok_idx], dt, ratio, n_ad) if len(ok_idx) else None
    diffs = []
    per_group = {"plant": [], "a_hat": [], "D_hat": [], "kappa": []}
    ref_wall = 0.0
    for j, i in enumerate(ok_idx):
        cl = ClosedLoop(sc, *_gains_of(P_stab[i]))
        t0 = time.perf_counter()
        yr, _ = zoh_reference(cl, ad, tc)
        ref_wall += time.perf_counter() - t0
        yk = S_ad[j, K.S_Y:K.S_Y + K.N_Y]
        d = np.abs(yk - yr)
        diffs.append(float(np.max(d)))
        per_group["plant"].append(float(np.max(d[:12])))
        per_group["a_hat"].append(float(np.max(d[12:16])))
        per_group["D_hat"].append(float(np.max(d[16:20])))
        per_group["kappa"].append(float(np.max(d[20:28])))
        log(f"reference flight {i}: max diff {diffs[-1]:.3g}")
    out["agreement_method"] = (f"solve_ivp DOP853 rtol {REF_RTOL:g} atol {REF_ATOL:g}, "
                               "zero-order hold, one call per hold interval")
    out["agreement_duration_s"] = ad
    out["agreement_wall_s"] = ref_wall
    out["max_abs_state_diff"] = max(diffs) if diffs else None
    out["max_abs_state_diff_by_group"] = {k: max(v) if v else None for k, v in per_group.items()}
    out["agreement_ok"] = bool(diffs) and max(diffs) < AGREEMENT_TOL
    out["agreement_tolerance"] = AGREEMENT_TOL
    out["loadavg_end"] = list(os.getloadavg())
    out["bench_wall_s"] = time.perf_counter() - t_start
    return out


def format_report(d: dict) -> str:
    """A human-readable table of a :func:`run_bench` result."""

    def f(x, fmt="{:.4g}"):
        return "n/a" if x is None else fmt.format(x)

    rows = [
        ("CPU", f"{d['cpu']} ({d['cpu_count']} CPUs, numba threads {d['threads']}, "
                f"{d.get('threading_layer')})"),
        ("versions", f"numba {d['numba_version']}, numpy {d['numpy_version']}, "
                     f"scipy {d['scipy_version']}"),
        ("scenario", f"sim3, {d['n_flights']} flights x {d['duration_s']:g} s at dt = "
                     f"{d['dt_s'] * 1e3:g} ms, median of {d['repeats']}"),
        ("compile", f"{f(d['compile_s'], '{:.3f}')} s (first call {d['first_call_s']:.3f} s, "
                    f"numba cache hit: {d['numba_cache_hit']})"),
        ("kernel, all threads", f"{f(d['kernel_flight_steps_per_s'], '{:.4g}')} flight-steps/s, "
                                f"{d['flights_per_s']:.1f} flights/s, "
                                f"{d['ns_per_flight_step']:.0f} ns/flight-step"),
        ("kernel, 1 thread", f"{f(d['kernel_flight_steps_per_s_1thread'], '{:.4g}')} "
                             f"flight-steps/s, {d['ns_per_flight_step_1thread']:.0f} "
                             f"ns/flight-step ({d['n_flights_1thread']} flights)"),
        ("thread scaling", f"{d['thread_scaling']:.2f}x on {d['threads']} threads"),
        ("stable box", f"{d['stable_box']} completed {d['stable_box_completed_fraction']:.1%}"),
        ("random box", f"{d['random_box']} completed {d['random_box_completed_fraction']:.1%}"
                       f" ({d['random_box_ns_per_flight_step']:.0f} ns/flight-step, "
                       f"mean t_end {d['random_box_mean_t_end_s']:.2f} s)"),
        ("baseline (scipy)", f"{f(d['baseline_flight_steps_per_s'], '{:.4g}')} flight-steps/s "
                             f"({d['baseline_flights']} flights, {d['baseline_wall_s']:.1f} s)"),
        ("speedup vs baseline", f"{f(d['speedup_vs_baseline'], '{:.0f}')}x"),
        ("agreement", f"max |state diff| {f(d['max_abs_state_diff'], '{:.2e}')} over "
                      f"{d['agreement_duration_s']:g} s "
                      f"({'ok' if d['agreement_ok'] else 'NOT OK'}, tol "
                      f"{d['agreement_tolerance']:g})"),
        ("bench wall time", f"{d['bench_wall_s']:.1f} s"),
    ]
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


__all__ = ["run_bench", "format_report", "ClosedLoop", "baseline_flight", "zoh_reference",
           "cpu_model"]
