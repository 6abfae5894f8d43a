"""Flight metrics and the performance index (eqs. 26-31), recomputed from a recorded flight.

The compiled kernel accumulates the index online (summary row ``S_*``); this module recomputes
it offline from the recorded trajectory of a :class:`~adaptquad.simulate.SimResult` with the same
rules, so the two can be checked against each other (they agree to rounding when every control
sample is recorded, ``simulation.record_every = 1``), and it collects JSON-serialisable metrics.

Rules (as in the kernel, ``kernels/index.py``):

* IVCL_i (eqs. 26-28): left Riemann sum over control samples of abs(w_cmd,i - w_lim)
  wherever the commanded speed lies outside [w_min, w_max], times the control period T_c. The
  commanded speed is the signed square root of the allocation's squared speed, recorded as
  ``w_cmd``; the violation is counted whether or not the limits are applied
  (``rotors.limits``).
* LRC_i (eq. 30, Table 2 "LRC"): sum of w_cmd,i^2 T_c.
* settling time (eq. 29, :func:`settling_rule`): the last control sample time at which abs(e_i)
  exceeds the band (:meth:`~adaptquad.scenario.Scenario.settling_tolerances`); 0 if it never
  does; the flight's duration if the error is outside the band at the last sample, and for a
  diverged flight. A flight stopped early by the tuner keeps its last exceedance time.
* SIVCL = sum a_i IVCL_i / n_1, SST = sum b_i T_s,i / n_2, SLRS = sum c_i LRC_i / n_3, and
  J = SIVCL + SST + SLRS (eq. 31) with weights and normalisation ``n`` from ``scenario.cost``
  (n = 1 for the paper's J). A diverged flight's kernel cost adds a penalty, reported apart.
"""

from __future__ import annotations

import math

import numpy as np

from . import libm
from .kernels import names as K
from .kernels.controllers import adaptive as KA
from .scenario import OUTPUTS, PARAMS, Scenario

__all__ = ["settling_rule", "last_exceedance", "settling_time", "ivcl", "lrc", "index_terms",
           "flight_metrics", "weighted_cost", "settling_from_summary", "tracking_index",
           "scenario_index"]


# ------------------------------------------------------------------------------------------------
# Low-level terms (plain arrays)
# ------------------------------------------------------------------------------------------------
def settling_rule(last_exceed, last_sample, status, duration):
    """The settling rule (eq. 29): settling times and settled flags from last exceedances.

    The one place the rule is written outside the kernel (whose summary row applies the same
    rule; the tests check that they agree). The settling time of an output is the time of the
    last control sample at which abs(e_i) exceeded its band (0 if it never did); it is the
    flight's ``duration``, and the output is not settled, if the error is outside the band at
    the last sample or the flight diverged; a flight stopped early by the tuner keeps its last
    exceedance (settled unknown: False). All arguments broadcast against each other.

    Parameters
    ----------
    last_exceed : array_like of float
        Time of the last sample with abs(e_i) above the band [s]; < 0 or -inf if there is
        none (as :func:`last_exceedance` returns it).
    last_sample : float or array_like
        Time of the flight's last control sample [s].
    status : int or array_like of int
        The kernel's status code of the flight (0 completed, 6 stopped early, anything else
        diverged; see :class:`adaptquad.Summary`).
    duration : float or array_like
        The flight's planned duration T [s], the settling time of an unsettled output.

    Returns
    -------
    settling : numpy.ndarray
        Settling times [s], the broadcast shape of the arguments.
    settled : numpy.ndarray of bool
        Same shape: the flight completed and the output is inside its band at the last sample.

    See Also
    --------
    settling_time : The rule applied to a recorded error signal.
    settling_from_summary : The rule applied to kernel summary rows.

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.performance import settling_rule
    >>> # outputs that left the band last at 0.5 s, never, and at the last sample (0.999 s)
    >>> settle, settled = settling_rule([0.5, -np.inf, 0.999], 0.999, 0, 1.0)
    >>> settle.tolist(), settled.tolist()
    ([0.5, 0.0, 1.0], [True, True, False])
    >>> settle, settled = settling_rule(0.5, 0.999, 1, 1.0)  # a diverged flight
    >>> float(settle), bool(settled)
    (1.0, False)
    """
    last = np.asarray(last_exceed, dtype=float)
    status = np.asarray(status)
    st = np.maximum(last, 0.0)
    never = last >= last_sample
    ok = status == K.ST_OK
    stopped = status == K.ST_STOPPED
    settle = np.where(stopped, st, np.where(ok & ~never, st, duration))
    return settle, ok & ~never


def last_exceedance(t, e, tol) -> np.ndarray:
    """Time of the last sample at which abs(e) exceeds ``tol``, along axis 0.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], increasing.
    e : array_like, shape (n,) or (n, k)
        Errors at the samples (e.g. e = q - q_d of k outputs [m, rad]).
    tol : float or array_like, shape (k,)
        The band, in the units of ``e`` (one per column).

    Returns
    -------
    numpy.ndarray
        Shape ``e.shape[1:]``: the time [s] of the last sample with abs(e) > tol, -inf for a
        column that never exceeds it (or when there are no samples).

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.performance import last_exceedance
    >>> t = np.array([0.0, 0.25, 0.5, 0.75])
    >>> e = np.array([1.0, 0.5, 0.005, 0.001])
    >>> float(last_exceedance(t, e, 0.01))
    0.25
    >>> last_exceedance(t, np.c_[e, 0 * e], 0.01).tolist()  # two columns
    [0.25, -inf]
    """
    t = np.asarray(t, dtype=float)
    out = np.abs(np.asarray(e, dtype=float)) > tol
    idx = out.shape[0] - 1 - np.argmax(out[::-1], axis=0) if out.shape[0] else 0
    return np.where(out.any(axis=0), t[idx] if t.size else -np.inf, -np.inf)


def settling_time(t, e, tol: float, duration: float) -> float:
    """Settling time of one output of a completed flight (eq. 29, :func:`settling_rule`).

    Parameters
    ----------
    t : array_like, shape (n,)
        The control samples' times [s].
    e : array_like, shape (n,)
        The output's error at those samples [m or rad].
    tol : float
        The settling band, in the units of ``e``.
    duration : float
        The flight's duration [s]: the settling time when the error is outside the band at the
        last sample.

    Returns
    -------
    float
        The time [s] of the last sample at which abs(e) > tol, 0 if there is none, ``duration``
        if it is the last sample.

    Raises
    ------
    ValueError
        Unless ``t`` and ``e`` are 1-D arrays of the same length.

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.performance import settling_time
    >>> t = np.array([0.0, 0.25, 0.5, 0.75])
    >>> settling_time(t, [1.0, 0.5, 0.005, 0.001], 0.01, 1.0)
    0.25
    >>> settling_time(t, [1.0, 0.5, 0.005, 0.1], 0.01, 1.0)  # outside the band at the end
    1.0
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError("t and e must be 1-D arrays of the same length")
    last_sample = t[-1] if t.size else -np.inf
    return float(settling_rule(last_exceedance(t, e, tol), last_sample, K.ST_OK, duration)[0])


def ivcl(w_cmd, w_min: float, w_max: float, period: float) -> np.ndarray:
    """IVCL per rotor (eqs. 26-28): the integral of the commanded speed's limit violation.

    A left Riemann sum over the control samples of abs(w_cmd - w_lim) wherever the command
    lies outside [w_min, w_max] (w_lim the limit it crosses), times the control period.

    Parameters
    ----------
    w_cmd : array_like, shape (n,) or (n, 4)
        Commanded rotor speeds at the control samples [rad/s].
    w_min, w_max : float
        The rotor speed limits [rad/s] (``vehicle.w_min``, ``vehicle.w_max``).
    period : float
        The time each sample stands for [s] (the control period T_c).

    Returns
    -------
    numpy.ndarray
        IVCL_i [rad]: shape (4,), one per rotor, for (n, 4) commands; a scalar for (n,).

    See Also
    --------
    lrc : The rotor energy term.

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.performance import ivcl
    >>> w = np.array([[100.0, 500.0], [700.0, 300.0]])  # 2 samples of 2 rotors [rad/s]
    >>> ivcl(w, 200.0, 600.0, 0.001).round(6).tolist()  # (100 below + 100 above) x 1 ms
    [0.2, 0.0]
    """
    w = np.asarray(w_cmd, dtype=float)
    over = np.where(w > w_max, w - w_max, 0.0)
    under = np.where(w < w_min, w_min - w, 0.0)
    return (over + under).sum(axis=0) * period


def lrc(w_cmd, period: float) -> np.ndarray:
    """LRC per rotor (eq. 30, Table 2 "LRC"): the integral of the squared commanded speed.

    Parameters
    ----------
    w_cmd : array_like, shape (n,) or (n, 4)
        Commanded rotor speeds at the control samples [rad/s].
    period : float
        The time each sample stands for [s] (the control period T_c).

    Returns
    -------
    numpy.ndarray
        Sum of w_cmd^2 times ``period`` [rad^2/s]: shape (4,), one per rotor, for (n, 4)
        commands; a scalar for (n,).

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.performance import lrc
    >>> w = np.array([[100.0, 500.0], [700.0, 300.0]])
    >>> lrc(w, 0.001).round(6).tolist()  # (100^2 + 700^2) x 1 ms, (500^2 + 300^2) x 1 ms
    [500.0, 340.0]
    """
    w = np.asarray(w_cmd, dtype=float)
    return (w * w).sum(axis=0) * period


def weighted_cost(sc: Scenario, ivcl_i, settle_i, lrc_i) -> dict:
    """SIVCL, SST, SLRS and their sum J (eq. 31) with the scenario's weights and norms.

    SIVCL = sum a_i IVCL_i / n_1, SST = sum b_i T_s,i / n_2, SLRS = sum c_i LRC_i / n_3,
    with ``cost.a``, ``cost.b``, ``cost.c`` and ``n = cost.norms()`` of the scenario (n = 1
    for the paper's J). No divergence penalty.

    Parameters
    ----------
    sc : Scenario
        Gives the weights and the normalisation (``[cost]``).
    ivcl_i : array_like, shape (4,)
        IVCL per rotor (eqs. 26-28) [rad].
    settle_i : array_like, shape (4,)
        Settling time per output z, phi, theta, psi (eq. 29) [s].
    lrc_i : array_like, shape (4,)
        LRC per rotor (eq. 30) [rad^2/s].

    Returns
    -------
    dict of str to float
        ``"sivcl"``, ``"sst"``, ``"slrs"`` and ``"total"`` (their sum, J of eq. 31).

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.performance import weighted_cost
    >>> sc = aq.load_scenario("sim3")  # weights 1, norms 1: the paper's J
    >>> terms = weighted_cost(sc, [0.1, 0, 0, 0], [1.0, 2.0, 0.5, 0.5], [10, 10, 10, 10])
    >>> {k: round(v, 6) for k, v in terms.items()}
    {'sivcl': 0.1, 'sst': 4.0, 'slrs': 40.0, 'total': 44.1}
    """
    cost = sc.cost
    n1, n2, n3 = cost.norms()
    sivcl = float(np.dot(cost.a, ivcl_i)) / n1
    sst = float(np.dot(cost.b, settle_i)) / n2
    slrs = float(np.dot(cost.c, lrc_i)) / n3
    return {"sivcl": sivcl, "sst": sst, "slrs": slrs, "total": sivcl + sst + slrs}


def _flight_duration(sc: Scenario) -> float:
    """The kernel's planned duration dt * n_steps."""
    return sc.simulation.dt_s * sc.simulation.n_steps


def _sample_period(result) -> float:
    """Time represented by one recorded sample (control period times record_every)."""
    return result.control_period_s * result.scenario.simulation.record_every


# ------------------------------------------------------------------------------------------------
# Index from a recorded flight
# ------------------------------------------------------------------------------------------------
@np.errstate(all="ignore")  # non-finite terms are reported as such (None in JSON)
def index_terms(result) -> dict:
    """The paper's performance index (eqs. 26-31) recomputed from a recorded flight.

    Computed offline from the recorded trajectory with the kernel's rules (module docstring),
    as a check of the kernel's online sums: exact (to rounding) only when every control sample
    is recorded, ``simulation.record_every = 1``; otherwise each recorded sample stands for
    ``record_every`` control periods.

    Parameters
    ----------
    result : SimResult
        A flight from :func:`adaptquad.simulate`.

    Returns
    -------
    dict
        ``"ivcl"`` (4,) [rad] and ``"lrc"`` (4,) [rad^2/s] per rotor, ``"settling"`` (4,)
        [s] and ``"tolerances"`` (4,) [m, rad] per output (numpy arrays); the floats
        ``"sivcl"``, ``"sst"``, ``"slrs"``, ``"total"`` (eq. 31 without penalty),
        ``"penalty"`` (the kernel's divergence penalty, 0 for a completed flight) and ``"j"``
        (total + penalty, comparable with the kernel's J, ``result.cost``).

    See Also
    --------
    flight_metrics : The same terms from the kernel's sums, with more metrics.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> from adaptquad.performance import index_terms
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> terms = index_terms(result)
    >>> terms["ivcl"].shape, terms["settling"].tolist(), terms["penalty"]
    ((4,), [1.0, 1.0, 1.0, 1.0], 0.0)
    >>> bool(np.isclose(terms["j"], result.cost, rtol=1e-9))  # the kernel's own sum
    True
    """
    sc = result.scenario
    v = sc.vehicle
    tc = _sample_period(result)
    duration = _flight_duration(sc)
    w = np.asarray(result.w_cmd, dtype=float)
    iv = ivcl(w, v.w_min, v.w_max, tc)
    lr = lrc(w, tc)
    tol = sc.settling_tolerances()
    code = int(result.status_code)
    t = np.asarray(result.t, dtype=float)
    settle, _ = settling_rule(last_exceedance(t, result.errors, tol),
                              t[-1] if t.size else -np.inf, code, duration)
    terms = weighted_cost(sc, iv, settle, lr)
    penalty = 0.0
    if code not in (K.ST_OK, K.ST_STOPPED):
        t_end = float(result.summary.t_end[0])
        penalty = sc.cost.paper_penalty * (2.0 - t_end / duration)
    return {"ivcl": iv, "lrc": lr, "settling": settle, "tolerances": tol, **terms,
            "penalty": penalty, "j": terms["total"] + penalty}


# ------------------------------------------------------------------------------------------------
# JSON metrics
# ------------------------------------------------------------------------------------------------
def _f(x) -> float | None:
    """A JSON-safe float (None for NaN or infinity)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _fl(xs) -> list:
    return [_f(x) for x in np.asarray(xs, dtype=float).ravel()]


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


@np.errstate(all="ignore")  # non-finite values are written as null
def flight_metrics(result, windows: dict[str, tuple[float, float]] | None = None) -> dict:
    """The metrics of one recorded flight, as a JSON-ready dict (SI units, angles in rad).

    The cost terms (eqs. 26-31), the rotor integrals, the whole-flight error statistics and the
    final estimates come from the kernel's online sums (the flight's summary row, exact
    whatever ``simulation.record_every``); the ``windows`` statistics and the observer's error
    from the recorded trajectory. This is ``metrics.json`` of ``adaptquad simulate``.

    Parameters
    ----------
    result : SimResult
        A flight from :func:`adaptquad.simulate`.
    windows : dict of str to (float, float), optional
        Time windows ``name -> (t0, t1)`` [s] over which each output's error is also
        summarised (the recorded samples with t0 <= t < t1).

    Returns
    -------
    dict
        Plain Python values only (non-finite numbers as None, so ``json.dumps`` writes null):

        - ``"scenario"``, ``"status"`` (``"ok"``, ``"diverged"``, ``"stopped"``),
          ``"status_message"``; ``"duration_s"`` (when the flight ended [s]),
          ``"planned_duration_s"`` [s], ``"control_period_s"`` [s];
        - ``"outputs"``: per output ``"z"``, ``"phi"``, ``"theta"``, ``"psi"``: a dict of
          ``"settling_time_s"`` (eq. 29; the flight's duration if never settled),
          ``"rms_error"``, ``"max_abs_error"`` and ``"final_error"`` of e = q - q_d [m or
          rad], and ``"windows"``: per window ``"t0_s"``, ``"t1_s"``, ``"n_samples"``,
          ``"rms_error"``, ``"max_abs_error"``;
        - ``"rotors"``: ``"max_commanded_rad_s"``, ``"min_commanded_rad_s"``,
          ``"w_min_rad_s"``, ``"w_max_rad_s"``, ``"limits_applied"`` (bool),
          ``"time_limits_active_s"`` (time with a command outside the limits [s]), and lists of
          4 per rotor: ``"ivcl"`` (eqs. 26-28 [rad]), ``"integral_w2"`` (LRC, eq. 30
          [rad^2/s]), ``"integral_w"`` [rad];
        - ``"cost"``: the paper's terms ``"sivcl"``, ``"sst"``, ``"slrs"``, their sum
          ``"total"`` (eq. 31) and the kernel's ``"j"`` (with the divergence penalty),
          ``"weights"`` (``"a"``, ``"b"``, ``"c"``, 4 each) and ``"norms"`` (3);
        - ``"index"``: the scenario's index, ``"form"`` (``cost.form``) and ``"j"``, and the
          ``"tracking_terms"`` of the tracking form (``"track"``, ``"settle"``,
          ``"limits"``, ``"energy"``, ``"penalty"``; dimensionless);
        - ``"estimates_final"`` and ``"true_params_final"``: ``{"m", "Ixx", "Iyy", "Izz"}``
          at the end [kg, kg m^2] (a baseline's estimates are its nominal model);
        - ``"observer"``: None with the observer off, else the RMS and final error of
          d - d_hat per channel (lists of 4 [m/s^2, rad/s^2]), ``"model"`` and
          ``"structure"``;
        - ``"settling"``: the band's ``"mode"`` and its ``"tolerances"`` (4, [m, rad]).

    See Also
    --------
    adaptquad.performance.index_terms : The index recomputed from the record.

    Examples
    --------
    >>> import json
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> m = aq.flight_metrics(aq.simulate(sc), windows={"late": (0.5, 1.0)})
    >>> m["status"], m["index"]["form"], m["settling"]["tolerances"]
    ('ok', 'paper', [0.01, 0.01, 0.01, 0.01])
    >>> z = m["outputs"]["z"]
    >>> round(z["rms_error"], 3), z["windows"]["late"]["n_samples"]
    (0.745, 500)
    >>> m["index"]["j"] == m["cost"]["j"]  # sim3 uses the paper's J
    True
    >>> text = json.dumps(m)  # plain values only
    """
    sc = result.scenario
    S = result.summary.raw[0]
    code = int(S[K.S_STATUS])
    tc = result.control_period_s
    n_samples = int(S[K.S_N_SAMPLES])
    flown = n_samples * tc
    settle = _settling_from_summary(S, _flight_duration(sc), tc)
    err = result.errors
    windows = dict(windows or {})
    outputs = {}
    for i, name in enumerate(OUTPUTS):
        wins = {}
        for wname, (t0, t1) in windows.items():
            m = (result.t >= t0) & (result.t < t1)
            e = err[m, i]
            wins[str(wname)] = {"t0_s": _f(t0), "t1_s": _f(t1), "n_samples": int(m.sum()),
                                "rms_error": _f(_rms(e)),
                                "max_abs_error": _f(np.max(np.abs(e))) if e.size else None}
        sse = S[K.S_SSE + i]
        outputs[name] = {
            "settling_time_s": _f(settle[i]),
            "rms_error": _f(math.sqrt(sse / flown)) if flown > 0 else None,
            "max_abs_error": _f(S[K.S_MAXABS + i]),
            "final_error": _f(S[K.S_FINAL_ERR + i]),
            "windows": wins,
        }
    rotors = {
        "max_commanded_rad_s": _f(S[K.S_WMAX_CMD]),
        "min_commanded_rad_s": _f(S[K.S_WMIN_CMD]),
        "w_min_rad_s": _f(sc.vehicle.w_min),
        "w_max_rad_s": _f(sc.vehicle.w_max),
        "limits_applied": bool(sc.rotors.limits),
        "time_limits_active_s": _f(S[K.S_T_SAT]),
        "ivcl": _fl(S[K.S_IVCL:K.S_IVCL + 4]),
        "integral_w2": _fl(S[K.S_LRC:K.S_LRC + 4]),
        "integral_w": _fl(S[K.S_INTW:K.S_INTW + 4]),
    }
    cost = {"sivcl": _f(S[K.S_SIVCL]), "sst": _f(S[K.S_SST]), "slrs": _f(S[K.S_SLRS]),
            "total": _f(S[K.S_SIVCL] + S[K.S_SST] + S[K.S_SLRS]), "j": _f(S[K.S_J]),
            "weights": {"a": _fl(sc.cost.a), "b": _fl(sc.cost.b), "c": _fl(sc.cost.c)},
            "norms": _fl(sc.cost.norms())}
    ti = tracking_index(S[None, :], sc, tc)
    index = {"form": sc.cost.form, "j": _f(scenario_index(S[None, :], sc, tc)[0]),
             "tracking_terms": {k: _f(ti[k][0]) for k in ("track", "settle", "limits",
                                                          "energy", "penalty")}}
    # the final estimates (a baseline knows the nominal model only)
    ahat = (S[K.S_Y + KA.Y_AHAT:K.S_Y + KA.Y_AHAT + 4] if sc.controller.kind == "adaptive"
            else sc.initial_estimates)
    a_true = result.true_params[-1] if len(result.t) else sc.true_params
    observer = None
    if sc.observer.enabled:
        de = np.asarray(result.disturbance) - np.asarray(result.disturbance_estimate)
        observer = {"rms_error": [_f(_rms(de[:, i])) for i in range(4)],
                    "final_error": _fl(de[-1]) if len(de) else [None] * 4,
                    "model": sc.observer.model, "structure": sc.observer.structure}
    return {
        "scenario": sc.name,
        "status": K.STATUS_NAMES[code],
        "status_message": result.status_message,
        "duration_s": _f(S[K.S_T_END]),
        "planned_duration_s": _f(_flight_duration(sc)),
        "control_period_s": _f(tc),
        "outputs": outputs,
        "rotors": rotors,
        "cost": cost,
        "index": index,
        "estimates_final": {p: _f(x) for p, x in zip(PARAMS, ahat, strict=True)},
        "true_params_final": {p: _f(x) for p, x in zip(PARAMS, a_true, strict=True)},
        "observer": observer,
        "settling": {"mode": sc.cost.settling, "tolerances": _fl(sc.settling_tolerances())},
    }


def _settling_from_summary(S: np.ndarray, duration: float, tc: float) -> np.ndarray:
    """Settling times from the kernel's summary row, with the kernel's own rule."""
    return settling_from_summary(S[None, :], duration, tc)[0][0]


def settling_from_summary(raw: np.ndarray, duration: float, tc: float
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Settling times and settled flags (eq. 29) from kernel summary rows.

    :func:`settling_rule` applied to the last exceedance times the kernel keeps per output.

    Parameters
    ----------
    raw : numpy.ndarray, shape (n, n_summary) or (n_summary,)
        Kernel summary rows (:attr:`adaptquad.Summary.raw`).
    duration : float
        The flights' planned duration T [s].
    tc : float
        The control period [s].

    Returns
    -------
    settling : numpy.ndarray, shape (n, 4)
        Settling times of z, phi, theta, psi [s].
    settled : numpy.ndarray of bool, shape (n, 4)
        Whether each output settled.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.performance import settling_from_summary
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> summary = aq.simulate(sc).summary
    >>> settle, settled = settling_from_summary(summary.raw, 1.0, 0.001)
    >>> settle.shape, bool(settled.any())  # nothing settles within 1 s
    ((1, 4), False)
    """
    raw = np.atleast_2d(raw)
    code = raw[:, K.S_STATUS].astype(int)[:, None]
    last = raw[:, K.S_LAST_EXC:K.S_LAST_EXC + 4]
    last_sample = ((raw[:, K.S_N_SAMPLES].astype(int) - 1) * tc)[:, None]
    return settling_rule(last, last_sample, code, duration)


# ------------------------------------------------------------------------------------------------
# The well-posed index (cost.form = "tracking")
# ------------------------------------------------------------------------------------------------
def tracking_index(raw: np.ndarray, sc: Scenario, control_period: float | None = None,
                   duration: float | None = None) -> dict[str, np.ndarray]:
    """The well-posed index of ``cost.form = "tracking"`` (the default) from summary rows.

    Four terms, each divided by a stated reference scale so that a reasonable flight scores
    O(1) on each and none dominates by orders of magnitude:

    * ``track`` = mean over the outputs of ISE_i / (e_ref,i^2 x 1 s): the integral of the
      squared error against an error of ``cost.track_ref`` (1 m, 10 deg, 10 deg, 10 deg) held
      for one second;
    * ``settle`` = mean over the outputs of T_s,i / T, the settling times of eq. 29 (scenario
      band) as a fraction of the flight (1 = never settled);
    * ``limits`` = sum over the rotors of IVCL_r / (w_max T): the mean speed-limit violation
      (eqs. 26-28) as a fraction of w_max;
    * ``energy`` = sum over the rotors of LRC_r / (4 w_hover^2 T): the rotor energy (eq. 30)
      relative to hovering for the whole flight (about 1 for any flight that stays up).

    raw = w_track track + w_settle settle + w_limits limits + w_energy energy, softly saturated
    at P = ``cost.penalty``: J = P tanh(raw / P) (+ P (2 - t_div / T) if the flight diverged:
    finite, worse than any completed flight, an earlier divergence costs more). A
    controller that does nothing never settles (settle = 1) and accumulates the whole error
    (track >> 1), so it ranks below any controller that flies, unlike the paper's J
    (``docs/paper-deviations.md``).

    Parameters
    ----------
    raw : numpy.ndarray, shape (n, n_summary) or (n_summary,)
        Kernel summary rows (:attr:`adaptquad.Summary.raw`).
    sc : Scenario
        Gives the weights and reference scales (``cost.w_track``, ``cost.track_ref``, ...,
        ``cost.penalty``), the settling band and the vehicle.
    control_period : float, optional
        The flights' control period [s]; default ``sc.simulation.control_period_s``.
    duration : float, optional
        The flights' planned duration T [s]; default ``simulation.dt_s`` x the number of
        steps.

    Returns
    -------
    dict of str to numpy.ndarray
        Each of shape (n,), dimensionless: ``"track"``, ``"settle"``, ``"limits"``,
        ``"energy"`` (the terms above), ``"raw"`` (their weighted sum, inf if it overflowed),
        ``"penalty"`` (0 for a completed flight) and ``"j"`` (the saturated sum plus the
        penalty: the index).

    See Also
    --------
    scenario_index : The index of the scenario's own ``cost.form``.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.performance import tracking_index
    >>> sc = aq.load_scenario("sim3-uncertain", {"simulation.duration_s": 1.0})
    >>> terms = tracking_index(aq.simulate(sc).summary.raw, sc)
    >>> sorted(terms)
    ['energy', 'j', 'limits', 'penalty', 'raw', 'settle', 'track']
    >>> terms["settle"].tolist(), terms["penalty"].tolist()  # never settled in 1 s
    ([1.0], [0.0])
    >>> bool(0 < terms["j"][0] < sc.cost.penalty)
    True
    """
    raw = np.atleast_2d(raw)
    c = sc.cost
    sim = sc.simulation
    tc = sim.control_period_s if control_period is None else control_period
    T = sim.dt_s * sim.n_steps if duration is None else duration
    settle, _settled = settling_from_summary(raw, T, tc)
    e_ref = np.asarray(c.track_ref) * np.array([1.0, math.pi / 180, math.pi / 180,
                                                math.pi / 180])
    ise = raw[:, K.S_SSE:K.S_SSE + 4]
    code = raw[:, K.S_STATUS].astype(int)
    diverged = (code != K.ST_OK) & (code != K.ST_STOPPED)
    t_end = raw[:, K.S_T_END]
    # a diverged flight's error and energy so far are extrapolated to the whole flight
    frac = np.where(diverged, T / np.maximum(t_end, tc), 1.0)
    track = np.mean(ise / (e_ref**2 * 1.0), axis=1) * frac
    settle_t = np.mean(settle, axis=1) / T
    v = sc.vehicle
    limits = np.sum(raw[:, K.S_IVCL:K.S_IVCL + 4], axis=1) / (v.w_max * T) * frac
    energy = np.sum(raw[:, K.S_LRC:K.S_LRC + 4], axis=1) / (4.0 * v.hover_speed**2 * T) * frac
    with np.errstate(over="ignore", invalid="ignore"):
        j = c.w_track * track + c.w_settle * settle_t + c.w_limits * limits \
            + c.w_energy * energy
    raw_j = np.where(np.isfinite(j), j, np.inf)  # an overflowing flight diverged
    # soft saturation at the penalty: monotone (rankings kept), ~ j for j << penalty, < penalty
    # always, so any divergence (>= penalty) ranks below every completed flight and a few
    # flights that fall out of the sky cannot swamp the mean of a robust score
    p = c.penalty
    sat = p * libm.tanh(raw_j / p) if p > 0 else np.minimum(raw_j, 1e6)
    penalty = np.where(diverged, p * (2.0 - t_end / T), 0.0)
    return {"track": track, "settle": settle_t, "limits": limits, "energy": energy,
            "raw": raw_j, "penalty": penalty, "j": sat + penalty}


def scenario_index(raw: np.ndarray, sc: Scenario, control_period: float | None = None,
                   duration: float | None = None) -> np.ndarray:
    """The scenario's index (``cost.form``) of each flight, from kernel summary rows.

    For ``cost.form = "paper"`` the kernel's J (eq. 31 with the divergence penalty,
    :attr:`adaptquad.Summary.cost`); for ``"tracking"`` the ``"j"`` of :func:`tracking_index`.
    This is what the tuners minimise.

    Parameters
    ----------
    raw : numpy.ndarray, shape (n, n_summary) or (n_summary,)
        Kernel summary rows (:attr:`adaptquad.Summary.raw`).
    sc : Scenario
        Its ``cost.form`` picks the index.
    control_period, duration : float, optional
        As for :func:`tracking_index` (unused by the paper's form).

    Returns
    -------
    numpy.ndarray, shape (n,)
        The index per flight (dimensionless).

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.performance import scenario_index, tracking_index
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})  # cost.form = "paper"
    >>> summary = aq.simulate(sc).summary
    >>> bool(scenario_index(summary.raw, sc)[0] == summary.cost[0])
    True
    >>> tracking = sc.replace(**{"cost.form": "tracking"})
    >>> bool(scenario_index(summary.raw, tracking)[0]
    ...      == tracking_index(summary.raw, tracking)["j"][0])
    True
    """
    raw = np.atleast_2d(raw)
    if sc.cost.form == "paper":
        return raw[:, K.S_J].copy()
    return tracking_index(raw, sc, control_period, duration)["j"]
