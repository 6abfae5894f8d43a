"""Memory layout of the compiled kernel: per-flight parameter rows, summary rows, record channels.

Each flight of a batch is one row of a float64 parameter matrix ``P`` (offsets ``P_*``); the kernel
writes one summary row (offsets ``S_*``) and, when recording, one row per recorded sample
(channel offsets ``R_*``). Offsets are plain module-level ints, so numba treats them as compile-time
constants. Symbols follow the paper: q = [z, phi, theta, psi], a = [m, Ixx, Iyy, Izz].
"""

from __future__ import annotations

MAX_SCHEDULE = 8  # parameter steps per flight (Sim 1 uses 3)

# RK4 state vector (the continuous states of plant, controller and observer) -------------------
Y_POS = 0  # x, y, z [m]
Y_ANG = 3  # phi, theta, psi [rad]
Y_VEL = 6  # x_dot, y_dot, z_dot [m/s]
Y_RATE = 9  # phi_dot, theta_dot, psi_dot [rad/s]
Y_AHAT = 12  # a_hat = [m, Ixx, Iyy, Izz] estimates (eq. 23)
Y_DHAT = 16  # D_hat, constant-bias estimate (eq. 24)
Y_KAPPA = 20  # observer auxiliary state kappa (eq. 47)
N_Y = 28
# The exosystem state chi (eq. 43) is propagated exactly (matrix exponential), beside the RK4 state.
N_CHI = 8


class _Counter:
    def __init__(self) -> None:
        self.n = 0

    def take(self, k: int = 1) -> int:
        i = self.n
        self.n += k
        return i


_p = _Counter()
# true plant parameters at t = 0 and known constants
P_M = _p.take()
P_IXX = _p.take()
P_IYY = _p.take()
P_IZZ = _p.take()
P_JR = _p.take()
P_L = _p.take()
P_B = _p.take()
P_D = _p.take()
P_G = _p.take()
# parameter schedule: at t >= time_j the true a becomes factor_j * a(0)
P_NSCHED = _p.take()
P_SCHED_T = _p.take(MAX_SCHEDULE)
P_SCHED_F = _p.take(4 * MAX_SCHEDULE)
# rotors
P_LIMITS_ON = _p.take()
P_WMIN = _p.take()
P_WMAX = _p.take()
# initial state (12) and initial estimates
P_X0 = _p.take(12)
P_AHAT0 = _p.take(4)
P_DHAT0 = _p.take(4)
# gains (diagonals)
P_LAMBDA = _p.take(4)
P_GAMMA1 = _p.take(4)
P_KD = _p.take(4)
P_GAMMA2 = _p.take(4)
P_ADAPT_ON = _p.take()  # 0: a_hat, D_hat held at their initial values (PD + gravity compensation)
# anti-windup: 0 none, 1 freeze while saturated, 2 projection, 3 both
P_AW_MODE = _p.take()
P_PROJ_LO = _p.take(4)
P_PROJ_HI = _p.take(4)
# reference per output: q_d = offset + amplitude * sin(omega t + phase)
P_REF_OFF = _p.take(4)
P_REF_AMP = _p.take(4)
P_REF_OMEGA = _p.take(4)
P_REF_PHASE = _p.take(4)
# disturbance d = window(t) C chi(t), chi(t) = expm(A t) chi0 (eqs. 43-44)
P_DIST_ON = _p.take()
P_DIST_TON = _p.take()
P_DIST_TOFF = _p.take()
P_CHI0 = _p.take(8)
P_PHI = _p.take(64)  # expm(A dt), row-major
P_C = _p.take(32)  # C, row-major 4x8
P_CPHIH = _p.take(32)  # C expm(A dt/2)
P_CPHI = _p.take(32)  # C expm(A dt)
P_A = _p.take(64)  # A, row-major (observer)
P_OBS_BLOCK = _p.take()  # 1: A, C, Lv block-diagonal (2x2 per channel): sparse fast path
# observer: zeta(x) = Lv v with v = [z_dot, phi_dot, theta_dot, psi_dot]; L = dzeta/dx
P_OBS_ON = _p.take()
P_OBS_COMP = _p.take()  # 1: composite control u_c = u + gamma d_hat (eq. 54)
P_OBS_MODEL = _p.take()  # 0 nominal, 1 live estimate, 2 true
P_GAMMA_MODEL = _p.take()  # parameters in gamma (eq. 52): 0 nominal, 1 live estimate, 2 true
P_NOMINAL = _p.take(4)  # nominal [m, Ixx, Iyy, Izz]
P_NOMINAL_INV = _p.take(4)  # their inverses
P_LV = _p.take(32)  # 8x4, row-major
P_AMLC = _p.take(64)  # A - Lv C (8x8), precomputed
P_ALV = _p.take(32)  # A Lv (8x4), precomputed
P_CLV = _p.take(16)  # C Lv (4x4), precomputed
# cost (eqs. 26-31): weights, settling tolerances, normalisation
P_WA = _p.take(4)
P_WB = _p.take(4)
P_WC = _p.take(4)
P_SETTLE_TOL = _p.take(4)
P_NORM = _p.take(3)  # divide SIVCL, SST, SLRS by these (1 = paper's J)
# divergence and early termination
P_MAX_ANGLE = _p.take()
P_MAX_SPEED = _p.take()
P_MAX_RATE = _p.take()
P_MAX_EST = _p.take()  # |a_hat_i| > MAX_EST * nominal_i counts as wind-up divergence
P_STOP_AT = _p.take()  # stop when the cost's lower bound reaches this (inf: never)
P_PENALTY = _p.take()  # divergence penalty added to J
P_XY_ON = _p.take()  # integrate x, y (they feed back into nothing; off in tuning)
# the true plant's rotor constants (an uncertainty draw); P_B, P_D, P_JR above are the values the
# controller and the observer know. Equal unless the scenario's [uncertainty] draws b, d or Jr.
P_B_PLANT = _p.take()
P_D_PLANT = _p.take()
P_JR_PLANT = _p.take()
P_PLANT_ALLOC = _p.take()  # 1: b or d of the plant differ from the controller's (apply eq. 5)
P_PRIORITY = _p.take()  # 1: attitude-priority desaturation of the rotor commands (limits on)
N_P = _p.n

# status codes -----------------------------------------------------------------------------
ST_OK = 0
ST_NONFINITE = 1
ST_ATTITUDE = 2
ST_SPEED = 3
ST_RATE = 4
ST_ESTIMATE = 5
ST_STOPPED = 6  # early termination in tuning (the cost's lower bound passed the threshold)
STATUS_NAMES = {
    ST_OK: "ok",
    ST_NONFINITE: "diverged",
    ST_ATTITUDE: "diverged",
    ST_SPEED: "diverged",
    ST_RATE: "diverged",
    ST_ESTIMATE: "diverged",
    ST_STOPPED: "stopped",
}
STATUS_REASONS = {
    ST_OK: "completed",
    ST_NONFINITE: "non-finite state",
    ST_ATTITUDE: "roll or pitch beyond the limit",
    ST_SPEED: "linear speed beyond the limit",
    ST_RATE: "angular rate beyond the limit",
    ST_ESTIMATE: "parameter estimate wound up beyond the limit",
    ST_STOPPED: "stopped early: the cost's lower bound passed the threshold",
}

# summary row --------------------------------------------------------------------------------
_s = _Counter()
S_STATUS = _s.take()
S_T_END = _s.take()  # time of the end (or of divergence / early stop) [s]
S_Y = _s.take(N_Y)  # final RK4 state
S_CHI = _s.take(N_CHI)  # final exosystem state
S_IVCL = _s.take(4)  # integral of |w_cmd - w_lim| over violations [rad/s * s] (eq. 26)
S_LRC = _s.take(4)  # integral of w_cmd^2 [rad^2/s] (eq. 30, Table 2 "LRC")
S_INTW = _s.take(4)  # integral of |w_cmd| [rad]
S_LAST_EXC = _s.take(4)  # last sample time with |e_i| > tol_i (-1: never) [s]
S_SSE = _s.take(4)  # integral of e_i^2 [unit^2 s]
S_MAXABS = _s.take(4)  # max |e_i|
S_FINAL_ERR = _s.take(4)  # e_i at the last control sample
S_WMAX_CMD = _s.take()
S_WMIN_CMD = _s.take()
S_T_SAT = _s.take()  # time with at least one rotor command outside the limits [s]
S_SIVCL = _s.take()
S_SST = _s.take()
S_SLRS = _s.take()
S_J = _s.take()
S_N_SAMPLES = _s.take()  # control samples taken
N_S = _s.n

# recorded channels (one row per recorded control sample) -------------------------------------
_r = _Counter()
R_T = _r.take()
R_Y = _r.take(N_Y)
R_CHI = _r.take(N_CHI)
R_QD = _r.take(4)
R_QD_DOT = _r.take(4)
R_W_CMD = _r.take(4)
R_W_APP = _r.take(4)
R_U_CMD = _r.take(4)  # [u1 (N), u2, u3, u4 (N m)] commanded
R_U_APP = _r.take(4)  # applied (after rotor limits)
R_DIST = _r.take(4)  # true disturbance d (accelerations)
R_DHAT = _r.take(4)  # observer estimate d_hat
R_A_TRUE = _r.take(4)  # true [m, Ixx, Iyy, Izz]
R_S = _r.take(4)  # s = e_dot + Lambda e
R_V = _r.take()  # Lyapunov function of eq. 13
R_SAT = _r.take()  # 1 when a rotor command was outside the limits
N_R = _r.n
