"""Simulation front end: scenario -> kernel parameter rows -> compiled batch kernel -> results.

:func:`simulate` runs one flight with its trajectory recorded and returns a :class:`SimResult`;
:func:`simulate_batch` runs many flights (different gains, parameters or initial states) in one
call of the same kernel and returns per-flight summaries. A single flight is a batch of one.
A flight that diverges is a result with a status, never an exception.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from . import libm
from .kernels import controllers, driver_key, kernel
from .kernels import names as K
from .kernels import rigid as KR
from .kernels import tracking as KT
from .kernels.controllers import adaptive as KA
from .kernels.observer import MODELS
from .scenario import ANTIWINDUP, OUTPUTS, PARAMS, Scenario

MAX_RECORD_BYTES = 4e9


def kind_of(sc: Scenario) -> str:
    """The scenario's controller kind (``[controller] kind``; "adaptive" by default)."""
    ctrl = getattr(sc, "controller", None)
    return "adaptive" if ctrl is None else ctrl.kind


def driver_of(sc: Scenario) -> str:
    """The :func:`adaptquad.kernels.kernel` key of the scenario: its controller flying its
    plant (``[plant] dynamics``) on its reference (``[trajectory]``: 3-D position tracking)."""
    return driver_key(kind_of(sc), sc.plant.dynamics,
                      "position" if sc.trajectory.enabled else "outputs")


def controller_of(sc: Scenario):
    """The kernel module of the scenario's controller (its layout, gains, ``fill``)."""
    return controllers.module(kind_of(sc))


@np.errstate(all="ignore")  # overflows are checked below or become the kernel's statuses
def build_params(sc: Scenario, dt: float | None = None) -> np.ndarray:
    """The kernel's parameter row of a scenario: one flight, as :func:`simulate_batch` flies it.

    Everything the compiled kernel reads about a flight is a column of this row: the true
    plant (Table 1 and the parameter schedule), the initial state, the controller's gains and
    initial estimates, the reference, the exosystem's transition matrices expm(A dt) (eq. 43),
    the observer gains (eqs. 45-49), the index's weights and settling band (eqs. 26-31), the
    divergence limits and the rigid body's and outer loop's settings. Stack copies and change
    their gains (:func:`set_gains`) to fly a batch.

    Parameters
    ----------
    sc : Scenario
        The flight.
    dt : float, optional
        Integration step [s] the row is built for (the exosystem's and the turbulence's
        transition matrices depend on it); default ``sc.simulation.dt_s``. Fly the row with
        the same step.

    Returns
    -------
    numpy.ndarray, shape (n_params,)
        float64 row; its width depends on the controller kind (the column offsets are in
        :mod:`adaptquad.kernels.names` and the controller's kernel module).

    Raises
    ------
    ConfigError
        expm(A dt) is not finite at this step, or the observer gains overflow.

    See Also
    --------
    set_gains : Write gains into rows.
    simulate_batch : Fly rows.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> P = aq.build_params(sc)
    >>> P.ndim, P.dtype
    (1, dtype('float64'))
    >>> batch = np.tile(P, (4, 1))  # four copies of the flight
    >>> aq.simulate_batch(batch, sc).status
    ['ok', 'ok', 'ok', 'ok']
    """
    from .errors import ConfigError

    dt = sc.simulation.dt_s if dt is None else dt
    ctrl = controller_of(sc)
    P = np.zeros(ctrl.N_P)
    v = sc.vehicle
    a0 = sc.true_params
    P[K.P_M], P[K.P_IXX], P[K.P_IYY], P[K.P_IZZ] = a0
    P[K.P_JR], P[K.P_L], P[K.P_B], P[K.P_D], P[K.P_G] = v.Jr, v.L, v.b, v.d, v.g
    n = len(sc.plant.schedule_times_s)
    P[K.P_NSCHED] = n
    P[K.P_SCHED_T:K.P_SCHED_T + K.MAX_SCHEDULE] = np.inf
    for j, (t, f) in enumerate(zip(sc.plant.schedule_times_s, sc.plant.schedule_factors,
                                   strict=True)):
        P[K.P_SCHED_T + j] = t
        P[K.P_SCHED_F + 4 * j:K.P_SCHED_F + 4 * j + 4] = f
    P[K.P_LIMITS_ON] = 1.0 if sc.rotors.limits else 0.0
    P[K.P_WMIN], P[K.P_WMAX] = v.w_min, v.w_max
    P[K.P_X0:K.P_X0 + 12] = sc.initial.state()
    ahat0 = sc.initial_estimates
    ctrl.fill(P, sc)
    off, amp = sc.reference.si()
    P[K.P_REF_OFF:K.P_REF_OFF + 4] = off
    P[K.P_REF_AMP:K.P_REF_AMP + 4] = amp
    P[K.P_REF_OMEGA:K.P_REF_OMEGA + 4] = sc.reference.omega_rad_s
    P[K.P_REF_PHASE:K.P_REF_PHASE + 4] = sc.reference.phase_rad
    dist = sc.disturbance
    A = np.asarray(dist.A)
    C = np.asarray(dist.C)
    P[K.P_DIST_ON] = 1.0 if dist.enabled else 0.0
    P[K.P_DIST_TON], P[K.P_DIST_TOFF] = dist.t_on_s, dist.t_off_s
    P[K.P_CHI0:K.P_CHI0 + 8] = dist.chi0
    phi = expm(A * dt)
    phih = expm(A * (0.5 * dt))
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(phih))):
        raise ConfigError("disturbance.A", "(matrix)",
                          f"exp(A dt) is not finite at dt = {dt} s; the exosystem's entries are "
                          "too large for the integration step")
    P[K.P_PHI:K.P_PHI + 64] = phi.ravel()
    P[K.P_C:K.P_C + 32] = C.ravel()
    P[K.P_CPHIH:K.P_CPHIH + 32] = (C @ phih).ravel()
    P[K.P_CPHI:K.P_CPHI + 32] = (C @ phi).ravel()
    obs = sc.observer
    P[K.P_OBS_ON] = 1.0 if obs.enabled else 0.0
    P[K.P_OBS_COMP] = 1.0 if obs.compensate else 0.0
    P[K.P_OBS_MODEL] = MODELS[obs.model]
    P[K.P_GAMMA_MODEL] = MODELS[obs.gamma_model]
    P[K.P_NOMINAL:K.P_NOMINAL + 4] = ahat0
    P[K.P_NOMINAL_INV:K.P_NOMINAL_INV + 4] = 1.0 / ahat0
    if obs.enabled:
        Lv = obs.gain_matrix(A, C)
        if not np.all(np.isfinite(Lv)):
            raise ConfigError("observer.poles", list(obs.poles),
                              "the observer gains they give overflow; choose poles closer to 0")
    else:
        Lv = np.zeros((8, 4))
    _write_observer(P[None, :], np.array([True]), Lv, A, C)
    P[K.P_OBS_BLOCK] = 1.0 if _is_block(A, C, Lv) else 0.0
    cost = sc.cost
    P[K.P_WA:K.P_WA + 4] = cost.a
    P[K.P_WB:K.P_WB + 4] = cost.b
    P[K.P_WC:K.P_WC + 4] = cost.c
    P[K.P_SETTLE_TOL:K.P_SETTLE_TOL + 4] = sc.settling_tolerances()
    P[K.P_NORM:K.P_NORM + 3] = cost.norms()
    lim = sc.limits
    P[K.P_MAX_ANGLE] = math.radians(lim.max_angle_deg)
    P[K.P_MAX_SPEED] = lim.max_speed_m_s
    P[K.P_MAX_RATE] = lim.max_rate_rad_s
    P[K.P_STOP_AT] = np.inf
    P[K.P_PENALTY] = sc.cost.paper_penalty
    P[K.P_XY_ON] = 1.0
    # the true plant's rotor constants: the vehicle's, unless an uncertainty draw replaces them
    P[K.P_B_PLANT], P[K.P_D_PLANT], P[K.P_JR_PLANT] = v.b, v.d, v.Jr
    P[K.P_PLANT_ALLOC] = 0.0
    P[K.P_PRIORITY] = 1.0 if sc.rotors.priority == "attitude" else 0.0
    P[K.P_TRIG_SUM] = 1.0 if sc.angle_sum else 0.0
    pl = sc.plant  # the rigid body's effects (read only by its driver)
    P[KR.P_TAU_M] = pl.tau_m_s
    P[KR.P_DRAG_LIN:KR.P_DRAG_LIN + 3] = pl.drag_linear_N_s_m
    P[KR.P_DRAG_ROTOR] = pl.drag_rotor_N_s2_m
    P[KR.P_WIND:KR.P_WIND + 3] = pl.wind_m_s
    _fill_turbulence(P, sc, dt)
    std, bias = pl.sensor_rows()
    P[KR.P_SENS_ON] = 1.0 if pl.sensors_on else 0.0
    P[KR.P_SENS_STD:KR.P_SENS_STD + 12] = std
    P[KR.P_SENS_BIAS:KR.P_SENS_BIAS + 12] = bias
    P[KR.P_SENS_DELAY] = pl.sensor_delay_samples
    P[KR.P_SENS_SEED] = pl.sensor_seed
    _fill_trajectory(P, sc)
    return P


def dryden_psd(omega, sigma: float, length: float, airspeed: float, axis: str) -> np.ndarray:
    """Dryden power spectral density [(m/s)^2 / (rad/s)] of a gust component at temporal
    frequency omega [rad/s] (MIL-F-8785C, with Taylor's frozen field at ``airspeed``):
    longitudinal (``axis = "u"``) sigma^2 2L/(pi V) / (1 + (L w / V)^2); lateral or vertical
    (``"v"``, ``"w"``) sigma^2 L/(pi V) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2. One-sided:
    its integral over [0, inf) is sigma^2."""
    x = (length * np.asarray(omega, dtype=float) / airspeed) ** 2
    if axis == "u":
        return sigma ** 2 * 2 * length / (math.pi * airspeed) / (1 + x)
    return sigma ** 2 * length / (math.pi * airspeed) * (1 + 3 * x) / (1 + x) ** 2


def dryden_sines(sigma, length, airspeed: float, seed: int, n: int = KR.N_GUST,
                 decades: tuple[float, float] = (-1.5, 1.5)):
    """The turbulence as sums of sines, per world axis (x: longitudinal u, y: v, z: w):
    ``(amplitude, omega, phase)``, each (3, n). The frequencies are the geometric centres of n
    bins spaced evenly in log over ``decades`` around each axis's break frequency V / L, and
    amplitude_k = sqrt(2 PSD(omega_k) d_omega_k), so the sum's variance, sum A_k^2 / 2, is the
    midpoint rule of the spectrum's integral over the band: 0.991 sigma^2 on each axis with the
    defaults (tests/test_rigid.py). The phases are uniform, drawn from ``seed``."""
    amp, om = np.zeros((3, n)), np.zeros((3, n))
    for a, axis in enumerate("uvw"):
        wb = airspeed / length[a]
        edges = wb * libm.power(10.0, np.linspace(decades[0], decades[1], n + 1))
        om[a] = np.sqrt(edges[:-1] * edges[1:])
        amp[a] = np.sqrt(2 * dryden_psd(om[a], sigma[a], length[a], airspeed, axis)
                         * np.diff(edges))
    return amp, om, gust_phases(seed, n)


def gust_phases(seed: int, n: int = KR.N_GUST) -> np.ndarray:
    """The turbulence's phases (3, n), uniform in [0, 2 pi), drawn from ``seed`` axis by axis."""
    rng = np.random.default_rng(seed)
    return np.array([rng.uniform(0.0, 2 * math.pi, n) for _ in range(3)])


def put_gust_phases(P: np.ndarray, ph: np.ndarray) -> None:
    """The rigid body's columns of the phases ``ph`` (3, N_GUST): their sines and cosines."""
    n = 3 * KR.N_GUST
    P[..., KR.P_GUST_S0:KR.P_GUST_S0 + n] = libm.sin(ph).ravel()
    P[..., KR.P_GUST_C0:KR.P_GUST_C0 + n] = libm.cos(ph).ravel()


def _fill_turbulence(P: np.ndarray, sc: Scenario, dt: float) -> None:
    """The rigid body's turbulence columns (read only by its drivers)."""
    pl = sc.plant
    on = any(pl.turbulence_sigma_m_s)
    P[KR.P_GUST_ON] = 1.0 if on else 0.0
    if not on:
        return
    amp, om, ph = dryden_sines(pl.turbulence_sigma_m_s, pl.turbulence_length_m, pl.airspeed,
                               pl.turbulence_seed)
    n = 3 * KR.N_GUST
    P[KR.P_GUST_AMP:KR.P_GUST_AMP + n] = amp.ravel()
    P[KR.P_GUST_CD:KR.P_GUST_CD + n] = libm.cos(om * dt).ravel()
    P[KR.P_GUST_SD:KR.P_GUST_SD + n] = libm.sin(om * dt).ravel()
    put_gust_phases(P, ph)


def _fill_trajectory(P: np.ndarray, sc: Scenario) -> None:
    """The 3-D tracking's parameter columns (read only by its drivers)."""
    tr, ou = sc.trajectory, sc.outer
    off, amp, om, ph = tr.sines()
    P[KT.P_OFF:KT.P_OFF + 3] = off
    P[KT.P_AMP:KT.P_AMP + 6] = amp
    P[KT.P_OMEGA:KT.P_OMEGA + 6] = om
    P[KT.P_PHASE:KT.P_PHASE + 6] = ph
    segs = tr.segments()
    P[KT.P_NSEG] = len(segs)
    P[KT.P_SEG_T:KT.P_SEG_T + KT.MAX_SEGMENTS] = 1.0
    for j, (t0, T, p0, dp) in enumerate(segs):
        P[KT.P_SEG_T0 + j], P[KT.P_SEG_T + j] = t0, T
        P[KT.P_SEG_P0 + 3 * j:KT.P_SEG_P0 + 3 * j + 3] = p0
        P[KT.P_SEG_DP + 3 * j:KT.P_SEG_DP + 3 * j + 3] = dp
    P[KT.P_YAW] = math.radians(tr.yaw_deg)
    P[KT.P_KP:KT.P_KP + 2] = ou.kp
    P[KT.P_KV:KT.P_KV + 2] = ou.kv
    P[KT.P_KI:KT.P_KI + 2] = ou.ki
    P[KT.P_WF] = ou.filter_rad_s
    P[KT.P_MAXTILT] = math.radians(ou.max_tilt_deg)


def _is_block(A: np.ndarray, C: np.ndarray, Lv: np.ndarray) -> bool:
    """True when A, C, Lv couple only the two exosystem states of each channel."""
    mask = np.zeros((8, 8), dtype=bool)
    cmask = np.zeros((4, 8), dtype=bool)
    lmask = np.zeros((8, 4), dtype=bool)
    for i in range(4):
        mask[2 * i:2 * i + 2, 2 * i:2 * i + 2] = True
        cmask[i, 2 * i:2 * i + 2] = True
        lmask[2 * i:2 * i + 2, i] = True
    return bool(np.all(A[~mask] == 0) and np.all(C[~cmask] == 0) and np.all(Lv[~lmask] == 0))


# design parameters a tuner may search beside the gains (adaptquad.robust): a continuous
# observer pole and two categorical choices, a value v in [0, 1] picking choices[floor(n v)]
DESIGN_CHOICES = {"adaptation.antiwindup": tuple(ANTIWINDUP),
                  "observer.model": ("nominal", "estimate"),
                  "rotors.priority": ("none", "attitude"),
                  "observer.enabled": ("off", "on")}
DESIGN_PARAMETERS = ("observer.pole", *DESIGN_CHOICES)


def design_choice(name: str, v: float) -> str:
    """The categorical value a search coordinate v in [0, 1] stands for."""
    ch = DESIGN_CHOICES[name]
    return ch[min(len(ch) - 1, max(0, int(float(v) * len(ch))))]


def set_design(P: np.ndarray, sc: Scenario, names, values) -> None:
    """Write gains and design parameters (:data:`DESIGN_PARAMETERS`) into rows in place.

    ``observer.pole`` = p > 0 places both error poles of every exosystem block at -p (the
    two-gain structure, errata 8; needs ``observer.structure = "two-gain"``).
    """
    P = np.atleast_2d(P)
    values = np.atleast_2d(np.asarray(values, dtype=float))
    gains = [j for j, n in enumerate(names) if n not in DESIGN_PARAMETERS]
    if gains:
        set_gains(P, [names[j] for j in gains], values[:, gains], kind=kind_of(sc))
    for j, name in enumerate(names):
        if name == "adaptation.antiwindup":
            if kind_of(sc) != "adaptive":
                from .errors import ConfigError

                raise ConfigError("tuning.parameters", name, "adaptation.antiwindup is a "
                                  "design parameter of the adaptive controller only")
            P[:, KA.P_AW_MODE] = [KA.ANTIWINDUP[design_choice(name, v)] for v in values[:, j]]
        elif name == "observer.model":
            P[:, K.P_OBS_MODEL] = [MODELS[design_choice(name, v)] for v in values[:, j]]
        elif name == "observer.enabled":
            if not sc.observer.enabled:
                from .errors import ConfigError

                raise ConfigError("tuning.parameters", name, "observer.enabled in the search "
                                  "needs the scenario's observer on (it switches it off)")
            # off: the flight of observer.enabled = false (the observer's columns unread)
            P[:, K.P_OBS_ON] = [float(design_choice(name, v) == "on") for v in values[:, j]]
        elif name == "rotors.priority":
            P[:, K.P_PRIORITY] = [float(design_choice(name, v) == "attitude")
                                  for v in values[:, j]]
        elif name == "observer.pole":
            if not sc.observer.enabled or sc.observer.structure != "two-gain":
                from .errors import ConfigError

                raise ConfigError("tuning.parameters", name, "observer.pole needs the observer "
                                  "on with observer.structure = 'two-gain'")
            A = np.asarray(sc.disturbance.A)
            C = np.asarray(sc.disturbance.C)
            for pole in np.unique(values[:, j]):
                rows = values[:, j] == pole
                obs = dataclasses.replace(sc.observer, poles=(-float(pole), -float(pole)))
                _write_observer(P, rows, obs.gain_matrix(A, C), A, C)


def _write_observer(P, rows, Lv, A, C) -> None:
    P[rows, K.P_LV:K.P_LV + 32] = Lv.ravel()
    P[rows, K.P_AMLC:K.P_AMLC + 64] = (A - Lv @ C).ravel()
    P[rows, K.P_ALV:K.P_ALV + 32] = (A @ Lv).ravel()
    P[rows, K.P_CLV:K.P_CLV + 16] = (C @ Lv).ravel()


def check_gain_names(sc: Scenario, names, field: str) -> None:
    """Refuse (ConfigError naming ``field``) a name that is neither a gain of the scenario's
    controller (optionally ``.z`` / ``.phi`` / ``.theta`` / ``.psi``) nor a design parameter."""
    from .errors import ConfigError

    kind = kind_of(sc)
    own = controllers.module(kind).GAINS
    for name in names:
        base, _, out = str(name).partition(".")
        if name in DESIGN_PARAMETERS or (base in own and (not out or out in OUTPUTS)):
            continue
        raise ConfigError(field, name, f"not a gain of the {kind} controller ("
                          f"{', '.join(own) or 'none'}, optionally .z/.phi/.theta/.psi) nor a "
                          f"design parameter ({', '.join(DESIGN_PARAMETERS)})")


def _number(field: str, name: str, v) -> float:
    from .errors import ConfigError

    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ConfigError(f"{field}: {name}", v, "must be a number (one value; name one "
                          "output, e.g. gamma1.phi, for a per-output gain)")
    return float(v)


def set_gains(P: np.ndarray, names, values, kind: str = "adaptive") -> None:
    """Write gains of controller ``kind`` into kernel parameter rows, in place.

    The values are written as they are (no check that they are > 0, so that tuned gains on
    the wall of a search box that includes 0 can be flown); quantities derived from the gains
    are updated (the LQR gain matrix of new weights).

    Parameters
    ----------
    P : numpy.ndarray, shape (n_params,) or (n_rows, n_params)
        Rows from :func:`build_params` of a scenario of this controller kind; modified in
        place (a 1-D row too).
    names : sequence of str
        Gain names of the controller (adaptive: ``lambda``, ``gamma1``, ``k_d``, ``gamma2``;
        pid: ``ko``, ``kp``, ``ki``, ``kd``; lqr: ``q_pos``, ``q_vel``, ``r``; smc:
        ``lambda``, ``k``, ``eta``, ``phi``), each for all four outputs, or
        ``gain.output`` for one (``"gamma1.phi"``; outputs ``z``, ``phi``, ``theta``,
        ``psi``).
    values : array_like, shape (n_rows, len(names))
        One row of values per parameter row, in the gains' units (Lambda in 1/s, ...); a
        single row (shape (1, len(names)) or (len(names),)) is written into every row.
    kind : str, default "adaptive"
        The controller kind the rows were built for (``sc.controller.kind``).

    Returns
    -------
    None
        ``P`` is modified in place.

    Raises
    ------
    KeyError
        A name that is not a gain of ``kind``.
    ValueError
        An unknown output after the dot, an unknown ``kind``, or ``values`` of a shape that
        does not fit.

    See Also
    --------
    build_params : The rows.
    simulate_batch : Fly them.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> P = np.tile(aq.build_params(sc), (3, 1))
    >>> aq.set_gains(P, ["lambda", "gamma1.phi"], [[0.5, 0.1], [0.8, 0.2], [2.0, 0.3]])
    >>> batch = aq.simulate_batch(P, sc)
    >>> one = aq.simulate(sc, {"lambda": 2.0, "gamma1.phi": 0.3})  # row 2, recorded
    >>> bool(batch.cost[2] == one.cost)
    True
    """
    P = np.atleast_2d(P)
    values = np.atleast_2d(values)
    ctrl = controllers.module(kind)
    for j, name in enumerate(names):
        base, _, out = name.partition(".")
        o = ctrl.GAINS[base]
        if out:
            P[:, o + OUTPUTS.index(out)] = values[:, j]
        else:
            P[:, o:o + 4] = values[:, j:j + 1]
    derive = getattr(ctrl, "derive", None)
    if derive is not None and len(names):
        derive(P)


@dataclass
class Summary:
    """Per-flight scalar results of a batch of flights, from the kernel's online sums.

    What :func:`simulate_batch` returns (and ``SimResult.summary``, a batch of one): one
    summary row per flight, accumulated while the flight runs (nothing is recorded over
    time). ``len(summary)`` is the number of flights. The row's columns (their offsets are the
    ``S_*`` names of :mod:`adaptquad.kernels.names`) also hold, per output, the settling
    time's last exceedance, the integral of e^2, the largest and the final abs(e), and, per
    rotor, IVCL (eqs. 26-28) and LRC (eq. 30); :func:`adaptquad.montecarlo.flight_table`
    turns summary rows into named per-flight metrics.

    Parameters
    ----------
    raw : numpy.ndarray, shape (n, n_summary)
        The kernel's summary rows.

    Attributes
    ----------
    raw : numpy.ndarray, shape (n, n_summary)
        The kernel's summary rows, float64.
    status : list of str, length n
        Per flight: ``"ok"`` (completed), ``"diverged"`` (beyond ``[limits]``, a non-finite
        state or a wound-up estimate) or ``"stopped"`` (stopped early by the paper's tuner).
    status_code : numpy.ndarray of int, shape (n,)
        The kernel's status codes: 0 completed, 1 non-finite state, 2 roll or pitch, 3
        linear speed, 4 angular rate, 5 parameter estimate beyond its limit, 6 stopped early.
    t_end : numpy.ndarray, shape (n,)
        Time at which each flight ended [s]: its duration, or the time of divergence or early
        stop.
    final_state : numpy.ndarray, shape (n, n_states)
        The state at the end: the 12 plant states in the order of :class:`SimResult`
        (SI units, rad), the observer's 8, then the controller's own (for the adaptive
        controller a_hat [kg, kg m^2] and D_hat), then any plant variant's.
    cost : numpy.ndarray, shape (n,)
        The kernel's J: the paper's index of eq. 31 (SIVCL + SST + SLRS with ``cost.a``,
        ``b``, ``c`` and the normalisation), plus ``cost.paper_penalty`` x (2 - t_end / T)
        for a diverged flight (3 x the penalty if J overflows; a flight stopped early
        reports its lower bound). It is the paper's J whatever ``cost.form``; the scenario's
        index (the default ``"tracking"`` form) is
        :func:`adaptquad.performance.scenario_index` of :attr:`raw`.

    See Also
    --------
    simulate_batch : Returns one.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> P = np.tile(aq.build_params(sc), (2, 1))
    >>> aq.set_gains(P, ["lambda"], [[0.8], [2.0]])
    >>> summary = aq.simulate_batch(P, sc)
    >>> len(summary), summary.status, summary.status_code.tolist()
    (2, ['ok', 'ok'], [0, 0])
    >>> summary.t_end.tolist(), summary.cost.shape, summary.final_state.shape[0]
    ([1.0, 1.0], (2,), 2)
    """

    raw: np.ndarray  # (n, N_S)

    def __len__(self) -> int:
        return self.raw.shape[0]

    @property
    def status_code(self) -> np.ndarray:
        """The kernel's status code per flight (0: completed), shape (n,)."""
        return self.raw[:, K.S_STATUS].astype(int)

    @property
    def status(self) -> list[str]:
        """``"ok"``, ``"diverged"`` or ``"stopped"`` per flight."""
        return [K.STATUS_NAMES[c] for c in self.status_code]

    @property
    def t_end(self) -> np.ndarray:
        """End time of each flight [s], shape (n,)."""
        return self.raw[:, K.S_T_END]

    @property
    def final_state(self) -> np.ndarray:
        """The whole state at the end of each flight, shape (n, n_states)."""
        return self.raw[:, K.S_Y:]  # the state ends the row

    @property
    def cost(self) -> np.ndarray:
        """J of eq. 31 (with the divergence penalty where a flight diverged), shape (n,)."""
        return self.raw[:, K.S_J]


@dataclass
class SimResult:
    """One recorded flight, as :func:`simulate` returns it.

    Every array runs over the recorded control samples, times ``t``: every
    ``simulation.record_every``-th control sample from t = 0, up to the end of the flight
    (or the sample before it diverged), n of them. Values are those at the sample; the
    commands are then held over the control period. States use the 12-state order [x, y, z,
    phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot] (Euler angles and
    their rates; m, rad, m/s, rad/s; for the rigid-body plant too), outputs the order q = [z,
    phi, theta, psi], parameters the order a = [m, Ixx, Iyy, Izz]. Angles are in radians
    (the figures of :mod:`adaptquad.plots` show degrees). A diverged flight is a result with
    :attr:`status` ``"diverged"``, never an exception.

    Parameters
    ----------
    scenario, t, states, estimates, dhat_bias, kappa, chi, reference, reference_rate : object
        The attributes of the same names (a SimResult is built by :func:`simulate`).
    w_cmd, w_app, u_cmd, u_app, disturbance, disturbance_estimate, true_params : object
        As above.
    s, lyapunov, saturated, summary, control_period_s, controller_states : object
        As above.
    position_reference, measured, controller_record : object
        As above.

    Attributes
    ----------
    scenario : Scenario
        The scenario flown.
    t : numpy.ndarray, shape (n,)
        Sample times [s].
    states : numpy.ndarray, shape (n, 12)
        The plant's state (order above).
    estimates : numpy.ndarray, shape (n, 4)
        a_hat [kg, kg m^2] of the adaptive law (eq. 23); the constant nominal model a_n for a
        controller without estimates.
    dhat_bias : numpy.ndarray, shape (n, 4)
        D_hat of eq. 24 [N, N m] (0 for the baselines and while Gamma2 = 0).
    kappa : numpy.ndarray, shape (n, 8)
        The disturbance observer's state (eq. 47).
    chi : numpy.ndarray, shape (n, 8)
        The exosystem's state (eq. 43; d = C chi).
    reference : numpy.ndarray, shape (n, 4)
        q_d [m, rad]: the desired outputs (with a ``[trajectory]``: z_d, the outer loop's
        filtered roll and pitch commands, and psi_d).
    reference_rate : numpy.ndarray, shape (n, 4)
        q_d_dot [m/s, rad/s].
    w_cmd : numpy.ndarray, shape (n, 4)
        Commanded rotor speeds [rad/s]: the signed square root of the allocation's squared
        speeds (eq. 5 inverted), possibly outside the limits.
    w_app : numpy.ndarray, shape (n, 4)
        Applied rotor speeds [rad/s]: after the rotor limits (``rotors.limits``), and with
        ``plant.tau_m_s`` > 0 the lagging rotors' speeds.
    u_cmd, u_app : numpy.ndarray, shape (n, 4)
        Commanded and applied inputs [u1, u2, u3, u4]: total thrust [N] and roll, pitch and
        yaw torques [N m].
    disturbance : numpy.ndarray, shape (n, 4)
        The true disturbance d [m/s^2, rad/s^2] (accelerations, errata 9; 0 while off).
    disturbance_estimate : numpy.ndarray, shape (n, 4)
        The observer's d_hat [m/s^2, rad/s^2] (0 with the observer off).
    true_params : numpy.ndarray, shape (n, 4)
        The true a = [m, Ixx, Iyy, Izz] [kg, kg m^2] (they change over a
        ``plant.schedule_times_s`` schedule).
    s : numpy.ndarray, shape (n, 4)
        The sliding variable s = e_dot + Lambda e [m/s, rad/s] (adaptive, errata 1), sigma
        (smc), NaN for the other controllers.
    lyapunov : numpy.ndarray, shape (n,)
        V of eq. 13 with D = 0 (adaptive; mixed units), NaN for the other controllers.
    saturated : numpy.ndarray of bool, shape (n,)
        A rotor command was outside [``w_min``, ``w_max``] at the sample.
    summary : Summary
        The kernel's summary of the flight (a batch of one): status, end time, J.
    control_period_s : float
        The control period T_c [s].
    controller_states : numpy.ndarray, shape (n, n_c)
        The controller's continuous states (adaptive: a_hat, then D_hat; n_c = 0 for a
        controller without states).
    position_reference : numpy.ndarray, shape (n, 3), or None
        p_d [m] of a ``[trajectory]``; None without one.
    measured : numpy.ndarray, shape (n, 12), or None
        The 12 rows the controller saw (noise, bias, delay of ``plant.sensor_*``); None when
        every sensor effect is off (the controller sees the true state).
    controller_record : dict of str to numpy.ndarray
        The controller's own recorded arrays, each (n, ...) (pid: ``"integral"``,
        ``"rate_error"``); empty for the adaptive controller.
    outputs : numpy.ndarray, shape (n, 4)
        q = [z, phi, theta, psi] [m, rad] (columns 2-5 of ``states``; property).
    errors : numpy.ndarray, shape (n, 4)
        e = q - q_d [m, rad] (property).
    status : str
        ``"ok"``, ``"diverged"`` or ``"stopped"`` (property).
    status_code : int
        The kernel's status code (0 completed; see :class:`Summary`; property).
    status_message : str
        ``"completed 15 s"``, or why and when the flight diverged (property).
    cost : float
        The kernel's J (``Summary.cost``): the paper's index of eq. 31 with the divergence
        penalty, whatever ``cost.form``; :func:`adaptquad.flight_metrics` gives the
        scenario's index too (property).

    See Also
    --------
    simulate : Returns one.
    flight_metrics : Its metrics as a JSON-ready dict.
    adaptquad.plots.plot_tracking : Figures of it.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> result = aq.simulate(sc)
    >>> result.t.shape, result.states.shape, result.estimates.shape
    ((1000,), (1000, 12), (1000, 4))
    >>> float(result.t[-1]), result.control_period_s
    (0.999, 0.001)
    >>> result.status, result.status_message
    ('ok', 'completed 1 s')
    >>> result.errors[0].round(3).tolist()  # z from 0 to 1 m, angles 10 deg off
    [-1.0, 0.175, 0.175, 0.175]
    >>> result.position_reference is None, result.measured is None
    (True, True)
    """

    scenario: Scenario
    t: np.ndarray
    states: np.ndarray  # (n, 12)
    estimates: np.ndarray  # (n, 4) a_hat (the nominal a_n for a controller without estimates)
    dhat_bias: np.ndarray  # (n, 4) D_hat of eq. 24 (0 for the baselines)
    kappa: np.ndarray  # (n, 8)
    chi: np.ndarray  # (n, 8)
    reference: np.ndarray  # (n, 4)
    reference_rate: np.ndarray  # (n, 4)
    w_cmd: np.ndarray  # (n, 4) commanded rotor speeds (signed sqrt of M^-1 u) [rad/s]
    w_app: np.ndarray  # (n, 4) applied rotor speeds [rad/s]
    u_cmd: np.ndarray  # (n, 4) commanded [u1..u4]
    u_app: np.ndarray  # (n, 4) applied [u1..u4]
    disturbance: np.ndarray  # (n, 4) true d
    disturbance_estimate: np.ndarray  # (n, 4) d_hat
    true_params: np.ndarray  # (n, 4)
    s: np.ndarray  # (n, 4) s = e_dot + Lambda e (adaptive), sigma (smc), NaN otherwise
    lyapunov: np.ndarray  # (n,) V of eq. 13 (adaptive), NaN otherwise
    saturated: np.ndarray  # (n,) bool
    summary: Summary = field(repr=False, default=None)
    control_period_s: float = 1e-3
    controller_states: np.ndarray | None = None  # (n, n_c) the controller's continuous states
    position_reference: np.ndarray | None = None  # (n, 3) p_d of a [trajectory] (else None)
    measured: np.ndarray | None = None  # (n, 12) what the controller saw (plant.sensor_*)
    controller_record: dict = field(default_factory=dict)  # its own named record arrays

    @property
    def status(self) -> str:
        """``"ok"``, ``"diverged"`` or ``"stopped"``."""
        return self.summary.status[0]

    @property
    def status_code(self) -> int:
        """The kernel's status code (0: completed)."""
        return int(self.summary.status_code[0])

    @property
    def status_message(self) -> str:
        """How the flight ended, e.g. ``"completed 15 s"`` or the reason and time of its
        divergence."""
        code = self.status_code
        t = float(self.summary.t_end[0])
        if code == K.ST_OK:
            return f"completed {t:g} s"
        return f"{K.STATUS_REASONS[code]} at t = {t:.3f} s"

    @property
    def outputs(self) -> np.ndarray:
        """q = [z, phi, theta, psi] over time [m, rad], shape (n, 4)."""
        return self.states[:, 2:6]

    @property
    def errors(self) -> np.ndarray:
        """e = q - q_d over time [m, rad], shape (n, 4)."""
        return self.outputs - self.reference

    @property
    def cost(self) -> float:
        """The kernel's J: eq. 31 with the divergence penalty (the paper's form)."""
        return float(self.summary.cost[0])


def _run(P: np.ndarray, sim_dt: float, ratio: int, n_steps: int, n_rec: int,
         record_every: int, kind: str = "adaptive"):
    """Fly the rows of P on driver ``kind`` (a :func:`driver_of` key)."""
    P = np.ascontiguousarray(np.atleast_2d(P), dtype=np.float64)
    kern = kernel(kind)
    S, R = kern.empty_outputs(P.shape[0], n_rec)
    kern.fly_batch(P, float(sim_dt), int(ratio), int(n_steps), int(record_every), S, R)
    return S, R


def n_records(sc: Scenario) -> int:
    """Recorded samples of a flight of ``sc`` (every record_every-th control sample)."""
    sim = sc.simulation
    n_ctrl = -(-sim.n_steps // sim.ratio)
    return -(-n_ctrl // sim.record_every)


# bytes per recorded sample: the kernel's record and the SimResult's copies (2 x N_R doubles);
# writing adds the CSV table and its columns (2 x 55) and the figures' working arrays (~32)
_FLIGHT_BYTES = 8 * 2 * KA.N_R  # (every controller's record is about as wide)
_WRITE_BYTES = 8 * (2 * 55 + 32)


def check_flight_memory(sc: Scenario, writing: bool = True) -> None:
    """Refuse (ConfigError naming simulation.duration_s) a flight whose record, and with
    ``writing`` its result files, cannot fit in the memory this process can get."""
    from .memory import check

    per_sample = _FLIGHT_BYTES + (_WRITE_BYTES if writing else 0)
    check(n_records(sc) * per_sample + 64e6, "simulation.duration_s", sc.simulation.duration_s,
          "shorten the flight or raise simulation.record_every (records every n-th sample)")


def simulate(sc: Scenario, gains: dict | None = None, *, sample: int | None = None,
             seed: int | None = None) -> SimResult:
    """Fly one flight of a scenario with its trajectory recorded.

    The closed loop of the scenario (by default the paper's: the model of eq. 6 with the
    allocation of eq. 5, the adaptive controller of eqs. 9-25, the disturbance of eq. 43 and
    its observer, eqs. 45-49 and 54) is integrated by RK4 at ``simulation.dt_s`` with the
    command held over each control period, in the same compiled kernel as
    :func:`simulate_batch`: the flight is bit for bit the one a batch flies. The index
    (eqs. 26-31) is accumulated online into ``result.summary``.

    Parameters
    ----------
    sc : Scenario
        The flight (``simulation.duration_s``, ``dt_s``, ``control_period_s``,
        ``record_every``, ...).
    gains : dict of str to float, optional
        Gains flown instead of the scenario's: name -> value, the names of
        :func:`set_gains` (``{"lambda": 0.8}`` for all four outputs, ``{"gamma1.phi":
        1000.0}`` for one), and the tuner's design parameters (``observer.pole``, ... as
        coded in its search: a tune result's ``chosen_gains`` flies as validated). Written
        without the > 0 check of scenario files, so that tuned gains on the wall of a search
        box that includes 0 can be flown; a name the controller does not have is a
        ConfigError.
    sample : int, optional
        Fly sample ``sample`` (>= 0) of the scenario's ``[uncertainty]`` instead of the
        nominal scenario: bit for bit that sample's flight in
        :func:`adaptquad.montecarlo` (whose worst samples are replayed this way).
    seed : int, optional
        The sampling seed of ``sample``; default ``sc.uncertainty.seed``.

    Returns
    -------
    SimResult
        The recorded flight: about ``duration_s / (control_period_s * record_every)``
        samples of every signal, the status, and the summary (J, settling data).

    Raises
    ------
    ConfigError
        The record would not fit in memory (raise ``simulation.record_every``), ``sample``
        or ``seed`` is out of range, or a name in ``gains`` is neither a gain of the
        scenario's controller nor a design parameter (or its value is not one number).

    See Also
    --------
    simulate_batch : Many flights at once, summaries only.
    flight_metrics : The flight's metrics.
    adaptquad.plots.plot_tracking : Its figures.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> result = aq.simulate(sc)
    >>> result.status, len(result.t)
    ('ok', 1000)
    >>> round(float(result.outputs[-1, 0]), 3)  # z [m] after 1 s, climbing to 1 m
    0.609
    >>> stiff = aq.simulate(sc, {"lambda": 2.0, "k_d": 1.0})
    >>> stiff.status
    'ok'

    A sample of the uncertainty, as a Monte-Carlo study flies it:

    >>> unc = aq.load_scenario("sim3-uncertain", {"simulation.duration_s": 1.0})
    >>> flight = aq.simulate(unc, sample=3)
    >>> bool(flight.true_params[0, 0] != unc.vehicle.m)  # a drawn mass
    True
    """
    sim = sc.simulation
    n_rec = n_records(sc)
    rec_bytes = n_rec * controller_of(sc).N_R * 8
    if rec_bytes > MAX_RECORD_BYTES:
        from .errors import ConfigError

        raise ConfigError("simulation.record_every", sim.record_every,
                          f"the record would take {rec_bytes / 1e9:.1f} GB; raise "
                          f"record_every so that it stays below {MAX_RECORD_BYTES / 1e9:.0f} GB")
    check_flight_memory(sc, writing=False)
    with np.errstate(all="ignore"):
        if sample is not None:
            from .uncertainty import sample_rows

            P = sample_rows(sc, [sample], seed)[0][0]
        else:
            P = build_params(sc)
        if gains:
            check_gain_names(sc, list(gains), "gains")
            set_design(P[None, :], sc, list(gains),
                       np.array([[_number("gains", k, v) for k, v in gains.items()]]))
    ctrl = controller_of(sc)
    S, R = _run(P, sim.dt_s, sim.ratio, sim.n_steps, n_rec, sim.record_every, driver_of(sc))
    r = R[0]
    n = int(np.sum(np.isfinite(r[:, K.R_T])))
    r = r[:n]
    y = r[:, K.R_Y:K.R_Y + ctrl.N_Y]

    def ch(o, w=4):
        return r[:, o:o + w]

    return SimResult(
        scenario=sc,
        t=r[:, K.R_T].copy(),
        states=y[:, :12].copy(),
        kappa=y[:, K.Y_KAPPA:K.Y_KAPPA + 8].copy(),
        chi=ch(K.R_CHI, 8).copy(),
        reference=ch(K.R_QD).copy(),
        reference_rate=ch(K.R_QD_DOT).copy(),
        w_cmd=ch(K.R_W_CMD).copy(),
        w_app=ch(K.R_W_APP).copy(),
        u_cmd=ch(K.R_U_CMD).copy(),
        u_app=ch(K.R_U_APP).copy(),
        disturbance=ch(K.R_DIST).copy(),
        disturbance_estimate=ch(K.R_DHAT).copy(),
        true_params=ch(K.R_A_TRUE).copy(),
        controller_states=y[:, K.N_Y_COMMON:].copy(),
        position_reference=(ch(KT.R_POS_REF, 3).copy() if sc.trajectory.enabled else None),
        measured=ch(KR.R_Y_MEAS, 12).copy() if sc.plant.sensors_on else None,
        **ctrl.results(y, r, P),
        saturated=r[:, K.R_SAT] > 0.5,
        summary=Summary(S),
        control_period_s=sim.control_period_s,
    )


def simulate_batch(P: np.ndarray, sc: Scenario, dt: float | None = None,
                   control_period: float | None = None) -> Summary:
    """Fly many flights in one call of the compiled kernel; return their summaries.

    Each row of ``P`` is an independent flight of the scenario's closed loop (as
    :func:`simulate` flies it, without the record), run in blocks of 8 lanes on every numba
    thread. A flight's result does not depend on the batch, its position in it or the
    number of threads.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n_params)
        Kernel parameter rows, e.g. copies of :func:`build_params` of ``sc`` with gains
        written by :func:`set_gains`. They must be built for the scenario's controller kind
        and plant (the row layout), and for the integration step flown.
    sc : Scenario
        Gives the kernel (controller kind, plant, reference), the duration
        (``simulation.duration_s``) and, unless given, the step and the control period.
    dt : float, optional
        Integration step [s]; default ``sc.simulation.dt_s``.
    control_period : float, optional
        Control period [s], a whole multiple of ``dt``; default
        ``sc.simulation.control_period_s``.

    Returns
    -------
    Summary
        One summary row per flight (``summary.status``, ``summary.t_end`` [s],
        ``summary.cost``, ...).

    See Also
    --------
    build_params, set_gains : Build the rows.
    simulate : One flight with its trajectory recorded.
    adaptquad.montecarlo : Batches of uncertain flights, with statistics.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> lambdas = np.array([[0.5], [1.0], [2.0], [4.0]])
    >>> P = np.tile(aq.build_params(sc), (len(lambdas), 1))
    >>> aq.set_gains(P, ["lambda"], lambdas)
    >>> summary = aq.simulate_batch(P, sc)
    >>> summary.status
    ['ok', 'ok', 'ok', 'ok']
    >>> summary.cost.shape, bool(np.all(np.isfinite(summary.cost)))
    ((4,), True)
    """
    from .errors import ConfigError

    sim = sc.simulation
    dt = sim.dt_s if dt is None else dt
    tc = sim.control_period_s if control_period is None else control_period
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ConfigError("dt", dt, "must be a finite number > 0 [s]")
    ratio = int(round(tc / dt)) if isinstance(tc, int | float) and math.isfinite(tc) else 0
    if ratio < 1 or abs(ratio * dt - tc) > 1e-9 * tc:
        raise ConfigError("control_period", tc, f"must be a whole multiple (>= 1) of the "
                          f"integration step dt = {dt:g} s")
    P = np.asarray(P, dtype=float)
    width = kernel(driver_of(sc)).N_P  # the driver's row layout (build_params' width)
    if P.ndim != 2 or P.shape[1] != width:
        raise ConfigError("P", f"shape {P.shape}", f"must be (n, {width}): rows of "
                          f"build_params for this scenario (controller.kind = "
                          f"{sc.controller.kind!r}, plant.dynamics = {sc.plant.dynamics!r})")
    n_steps = int(round(sim.duration_s / dt))
    S, _ = _run(P, dt, ratio, n_steps, 0, 1, driver_of(sc))
    return Summary(S)


__all__ = ["simulate", "simulate_batch", "build_params", "set_gains", "SimResult", "Summary",
           "OUTPUTS", "PARAMS", "n_records", "check_flight_memory"]
