"""Flight metrics and the performance index (eqs. 26-31), recomputed from a recorded flight.

The compiled kernel accumulates the index online (summary row ``S_*``); this module recomputes
it offline from the recorded trajectory of a :class:`~adaptquad.simulate.SimResult` with the same
rules, so the two can be checked against each other (they agree to rounding when every control
sample is recorded, ``simulation.record_every = 1``), and it collects JSON-serialisable metrics.

Rules (as in the kernel, ``kernels/flight.py``):

* IVCL_i (eqs. 26-28): left Riemann sum over control samples of |w_cmd,i - w_lim| wherever the
  commanded speed lies outside [w_min, w_max], times the control period T_c. The commanded
  speed is the signed square root of the allocation's squared speed, recorded as ``w_cmd``; the
  violation is counted whether or not the limits are applied (``rotors.limits``).
* LRC_i (eq. 30, Table 2 "LRC"): sum of w_cmd,i^2 T_c.
* settling time (eq. 29): the last control sample time at which |e_i| exceeds the band; 0 if it
  never does; the flight's duration if the error is outside the band at the last sample, and
  for a diverged flight. A flight stopped early by the tuner keeps its last exceedance time.
* SIVCL = sum a_i IVCL_i / n_1, SST = sum b_i T_s,i / n_2, SLRS = sum c_i LRC_i / n_3, and
  J = SIVCL + SST + SLRS (eq. 31) with weights and normalisation ``n`` from ``scenario.cost``
  (n = 1 for the paper's J). A diverged flight's kernel cost adds a penalty, reported apart.
"""

from __future__ import annotations

import math

import numpy as np

from .kernels import layout as K
from .scenario import OUTPUTS, PARAMS, Scenario

__all__ = ["settling_time", "ivcl", "lrc", "settling_tolerances", "index_terms",
           "flight_metrics", "weighted_cost"]


# ------------------------------------------------------------------------------------------------
# Low-level terms (plain arrays)
# ------------------------------------------------------------------------------------------------
def settling_time(t, e, tol: float, duration: float) -> float:
    """Settling time of one output (eq. 29) from samples ``t`` and errors ``e``.

    The last sample time with |e| > tol; 0 if |e| never exceeds tol; ``duration`` if |e| is
    outside the band at the last sample (the output never settled within the flight).
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError("t and e must be 1-D arrays of the same length")
    if t.size == 0:
        return float(duration)
    out = np.abs(e) > tol
    if out[-1]:
        return float(duration)
    idx = np.flatnonzero(out)
    if idx.size == 0:
        return 0.0
    return float(t[idx[-1]])


def ivcl(w_cmd, w_min: float, w_max: float, period: float) -> np.ndarray:
    """IVCL per rotor (eqs. 26-28): sum of the limit violation |w - w_lim| times ``period``.

    ``w_cmd`` (n,) or (n, 4) commanded speeds at the control samples [rad/s]; result [rad].
    """
    w = np.asarray(w_cmd, dtype=float)
    over = np.where(w > w_max, w - w_max, 0.0)
    under = np.where(w < w_min, w_min - w, 0.0)
    return (over + under).sum(axis=0) * period


def lrc(w_cmd, period: float) -> np.ndarray:
    """LRC per rotor (eq. 30): sum of w_cmd^2 times ``period`` [rad^2/s]."""
    w = np.asarray(w_cmd, dtype=float)
    return (w * w).sum(axis=0) * period


def weighted_cost(sc: Scenario, ivcl_i, settle_i, lrc_i) -> dict:
    """SIVCL, SST, SLRS and their sum (eq. 31) with the scenario's weights and normalisation."""
    cost = sc.cost
    n1, n2, n3 = cost.norms()
    sivcl = float(np.dot(cost.a, ivcl_i)) / n1
    sst = float(np.dot(cost.b, settle_i)) / n2
    slrs = float(np.dot(cost.c, lrc_i)) / n3
    return {"sivcl": sivcl, "sst": sst, "slrs": slrs, "total": sivcl + sst + slrs}


def settling_tolerances(sc: Scenario) -> np.ndarray:
    """Settling band per output for a scenario (as the kernel receives it)."""
    qd0 = sc.reference.evaluate([0.0])[0]
    e0 = sc.initial.state()[2:6] - qd0
    return np.asarray(sc.cost.tolerances(e0), dtype=float)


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
    """The performance index recomputed from a recorded flight.

    Returns a dict of numpy arrays / floats: ``ivcl`` (4,), ``lrc`` (4,), ``settling`` (4,)
    [s], ``tolerances`` (4,), ``sivcl``, ``sst``, ``slrs``, ``total`` (eq. 31 without penalty),
    ``penalty`` (the kernel's divergence penalty, 0 for a completed flight) and ``j`` (total +
    penalty, comparable with the kernel's ``S_J``). Exact only with ``record_every = 1``.
    """
    sc = result.scenario
    v = sc.vehicle
    tc = _sample_period(result)
    duration = _flight_duration(sc)
    w = np.asarray(result.w_cmd, dtype=float)
    iv = ivcl(w, v.w_min, v.w_max, tc)
    lr = lrc(w, tc)
    tol = settling_tolerances(sc)
    code = int(result.status_code)
    err = result.errors
    settle = np.empty(4)
    for i in range(4):
        if code == K.ST_OK:
            settle[i] = settling_time(result.t, err[:, i], tol[i], duration)
        elif code == K.ST_STOPPED:
            out = np.flatnonzero(np.abs(err[:, i]) > tol[i])
            settle[i] = float(result.t[out[-1]]) if out.size else 0.0
        else:  # diverged: never settled
            settle[i] = duration
    terms = weighted_cost(sc, iv, settle, lr)
    penalty = 0.0
    if code not in (K.ST_OK, K.ST_STOPPED):
        t_end = float(result.summary.t_end[0])
        penalty = sc.tuning.divergence_penalty * (2.0 - t_end / duration)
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
    """JSON-serialisable metrics of one recorded flight (angles in rad, SI units).

    Cost terms, rotor integrals, whole-flight error statistics and final estimates come from
    the kernel's online sums (summary row); ``windows`` (name -> (t0, t1), samples with
    t0 <= t < t1) and the observer error from the recorded trajectory. Non-finite numbers are
    written as null.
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
    ahat = S[K.S_Y + K.Y_AHAT:K.S_Y + K.Y_AHAT + 4]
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
        "estimates_final": {p: _f(x) for p, x in zip(PARAMS, ahat, strict=True)},
        "true_params_final": {p: _f(x) for p, x in zip(PARAMS, a_true, strict=True)},
        "observer": observer,
        "settling": {"mode": sc.cost.settling, "tolerances": _fl(settling_tolerances(sc))},
    }


def _settling_from_summary(S: np.ndarray, duration: float, tc: float) -> np.ndarray:
    """Settling times from the kernel's summary row, with the kernel's own rule."""
    code = int(S[K.S_STATUS])
    last = S[K.S_LAST_EXC:K.S_LAST_EXC + 4]
    last_sample = (int(S[K.S_N_SAMPLES]) - 1) * tc
    st = np.maximum(last, 0.0)
    if code == K.ST_STOPPED:
        return st
    if code != K.ST_OK:
        return np.full(4, duration)
    return np.where(last >= last_sample, duration, st)
