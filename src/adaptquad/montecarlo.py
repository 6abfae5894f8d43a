"""Monte-Carlo robustness studies: one scenario's ``[uncertainty]``, thousands of flights, one or
more gain sets flown on the same samples, and the statistics an engineer signs off on.

:func:`run_study` draws samples ``0 .. n-1`` (see :mod:`adaptquad.uncertainty`: sample ``i`` is
the same flight whatever ``n``, the chunking or the executor), flies every gain set on all of
them in the compiled batch kernel, and returns per-flight metrics (:class:`Study`).
:func:`summarise` turns them into per-gain-set statistics, :func:`write_study` into a folder:

``samples.csv``
    one row per (gain set, sample): sample id, every drawn value with its unit, status,
    settling time / RMS / max error per output, SIVCL, per-rotor LRC, each index term;
``summary.json``
    per gain set: success rate with its 95 % Wilson interval, and per metric mean, median,
    IQR, p95, CVaR95, worst and the worst sample's id (replay it with
    ``adaptquad simulate SCENARIO --sample K --seed S``);
``ecdf.png``, ``envelopes.png``, ``sensitivity.png``
    ECDFs with one curve per gain set, time envelopes (median and 5-95 % band) of z and the
    angles from the first ``record`` samples, and the key metric against the drawn quantity of
    largest rank correlation.

Definitions. A flight *succeeds* when it completes (no divergence) and all four outputs are
settled, i.e. inside the scenario's settling band from their settling time to the end. A
never-settled output has settling time = the flight's duration (the paper's rule, eq. 29),
so settling statistics are censored at the duration. CVaR95 is the mean of the worst
``ceil(0.05 n)`` values (the upper tail: larger is worse for every metric here).

Constants: ``CHUNK = 512`` is the execution chunk, the flights of one kernel call (and one
task of the executor, one checkpoint file in ``out_dir/chunks``); any multiple of 8 gives the
same rows, so it changes no result.

This module is reached with ``from adaptquad.montecarlo import ...`` (or
``importlib.import_module("adaptquad.montecarlo")``): the attribute ``adaptquad.montecarlo`` of
the package is the API's function :func:`adaptquad.montecarlo`, a wrapper of :func:`run_study`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError
from .fileio import json_digest
from .kernels import names as K
from .scenario import OUTPUTS, Scenario, scenario_identity, scenario_to_dict, to_toml
from .uncertainty import STREAM_STUDY, draw, sample_rows, value_columns

__all__ = ["GainSet", "load_gain_set", "Study", "run_study", "summarise", "write_study", "combine",
           "wilson_interval", "cvar", "flight_table", "CHUNK"]

#: Flights per kernel call (and per checkpoint file) of a study; changes no result.
CHUNK = 512  # execution chunk (flights per kernel call); any multiple of 8 gives the same rows
MAX_STUDY_SAMPLES = 1_000_000
Z95 = 1.959963984540054


# ------------------------------------------------------------------------------ gain sets
@dataclass(frozen=True)
class GainSet:
    """A labelled set of gains flown in a study: name (``lambda``, ``gamma1.phi``, ...) -> value.

    A study flies every gain set on the same samples (:func:`run_study`); a set replaces the
    scenario's values of the gains it names (and of the design parameters ``observer.pole``,
    ``observer.model``, ... it names) and keeps the others.

    Parameters
    ----------
    label : str
        The name of the set in the study's tables, summaries and figures.
    gains : tuple of (str, float), default ()
        ``(name, value)`` pairs: a controller gain for all four outputs (``"lambda"``) or one
        output's (``"gamma1.phi"``), or a design parameter coded as the tuner codes it.
    source : str, default ""
        Where the gains come from (a file name, ``"python"``, ``"Table 2, row 1"``).

    Attributes
    ----------
    label : str
        As above.
    gains : tuple of (str, float)
        As above.
    source : str
        As above.

    See Also
    --------
    load_gain_set : A gain set from a ``tune`` result.json or a TOML file.

    Examples
    --------
    >>> from adaptquad.montecarlo import GainSet
    >>> g = GainSet("slow", (("lambda", 0.4), ("gamma1.phi", 0.2)), source="python")
    >>> g.label, g.as_dict()
    ('slow', {'lambda': 0.4, 'gamma1.phi': 0.2})
    """

    label: str
    gains: tuple = ()  # ((name, value), ...)
    source: str = ""

    def as_dict(self) -> dict[str, float]:
        """The gains as a dict name -> value."""
        return dict(self.gains)


def _gain_names() -> set[str]:
    from .scenario import CONTROLLER_GAINS
    from .simulate import DESIGN_PARAMETERS

    names = {g for gains in CONTROLLER_GAINS.values() for g in gains}
    return names | {f"{g}.{o}" for g in names for o in OUTPUTS} | set(DESIGN_PARAMETERS)


def _check_gains(field_name: str, gains: dict) -> tuple:
    if not isinstance(gains, dict) or not gains:
        raise ConfigError(field_name, gains, "must hold a table of gains, e.g. lambda = 0.8")
    allowed = _gain_names()
    out = []
    for k, v in gains.items():
        if k not in allowed:
            raise ConfigError(f"{field_name}: {k}", v, "unknown gain; allowed: the controller's "
                              "gains (adaptive: lambda, gamma1, k_d, gamma2; pid: ko, kp, ki, "
                              "kd; lqr: q_pos, q_vel, r; smc: lambda, k, eta, phi), gain.output "
                              "(e.g. gamma1.phi), observer.pole, observer.model, "
                              "adaptation.antiwindup")
        vals = v if isinstance(v, list) else [v]
        if len(vals) == 4 and "." not in k:
            for i, x in enumerate(vals):
                out.append((f"{k}.{OUTPUTS[i]}", _gain_value(field_name, k, x)))
            continue
        if len(vals) != 1:
            raise ConfigError(f"{field_name}: {k}", v, "must be a number or a list of 4")
        out.append((k, _gain_value(field_name, k, vals[0])))
    return tuple(out)


def _gain_value(field_name: str, k: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) or x < 0:
        raise ConfigError(f"{field_name}: {k}", x, "must be a finite number >= 0")
    return float(x)


def load_gain_set(path: str | Path, label: str | None = None) -> GainSet:
    """A gain set from a ``tune`` result.json (its chosen gains) or a TOML file of gains.

    What ``adaptquad montecarlo --gains FILE`` reads.

    Parameters
    ----------
    path : str or path
        A ``result.json`` of ``adaptquad tune`` (its ``chosen_gains``, else its
        ``best_gains``), or a TOML file with ``lambda = 0.8`` ... at its top level or under
        ``[gains]``. A value is a number, or a list of 4 (one per output z, phi, theta, psi).
    label : str, optional
        The set's label; default the folder's name for a ``result.json``, else the file's
        stem.

    Returns
    -------
    GainSet
        One ``(name, value)`` pair per gain or per channel (a list of 4 becomes
        ``gamma1.z``, ``gamma1.phi``, ...); ``source`` is the path.

    Raises
    ------
    ConfigError
        Naming ``--gains``: no such file, a result.json without gains, an unknown gain name, or
        a value that is not a finite number >= 0 (or a list of 4 of them).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from adaptquad.montecarlo import load_gain_set
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "slow.toml"
    ...     _ = path.write_text("[gains]\\nlambda = 0.4\\ngamma1 = [0.3, 0.3, 0.3, 0.2]\\n")
    ...     g = load_gain_set(path)
    >>> g.label, g.gains[:2], len(g.gains)
    ('slow', (('lambda', 0.4), ('gamma1.z', 0.3)), 5)
    """
    from .fileio import read_json, read_toml

    p = Path(path)
    if not p.is_file():
        raise ConfigError("--gains", str(path), "no such file (a tune result.json or a TOML "
                          "file of gains)")
    if p.suffix == ".json":
        data = read_json(p, "--gains")
        gains = data.get("best_gains") if isinstance(data, dict) else None
        if isinstance(data, dict) and isinstance(data.get("chosen_gains"), dict):
            gains = data["chosen_gains"]
        if gains is None:
            raise ConfigError("--gains", str(path), "a result.json needs 'best_gains'")
    else:
        data = read_toml(p, "--gains")
        gains = data.get("gains", data)
    if label is None:
        label = p.parent.name if p.name == "result.json" and p.parent.name else p.stem
    return GainSet(label, _check_gains(f"--gains {p.name}", gains), source=str(p))


def scenario_gain_set(sc: Scenario) -> GainSet:
    """The scenario's own gains (one entry per channel), labelled ``scenario``."""
    kind = sc.controller.kind
    section = "gains" if kind == "adaptive" else kind
    gains = sc.controller_gains()
    return GainSet("scenario", _check_gains(section, gains) if gains else (),
                   source=f"{sc.name} [{section}]")


# ------------------------------------------------------------------------------ statistics
def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default).

    The interval of a success rate in :func:`summarise`: unlike the normal approximation it
    stays inside [0, 1] and is not empty at 0 or n successes (whose ends are exactly 0 and 1).

    Parameters
    ----------
    successes : int
        Number of successes, 0 <= successes <= n.
    n : int
        Number of trials.
    z : float, default 1.959963984540054
        The normal quantile of the confidence level (1.96: 95 %).

    Returns
    -------
    tuple of (float, float)
        ``(lo, hi)``, the interval of the proportion (fractions); ``(nan, nan)`` when
        ``n <= 0``.

    Examples
    --------
    >>> from adaptquad.montecarlo import wilson_interval
    >>> [round(x, 3) for x in wilson_interval(8, 10)]
    [0.49, 0.943]
    >>> [round(x, 3) for x in wilson_interval(0, 10)]  # no success: [0, 0.28]
    [0.0, 0.278]
    """
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends (rounding aside)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def cvar(x, alpha: float = 0.95, axis: int | None = None):
    """Conditional value at risk: the mean of the worst ``ceil((1 - alpha) n)`` values of ``x``.

    The upper tail (larger is worse), at least one value: CVaR95 of 100 flights is the mean of
    the 5 largest. The robust tuning's ``tuning.aggregate = "cvar"`` and the studies' CVaR95.

    Parameters
    ----------
    x : array_like
        The values (e.g. the index of n flights).
    alpha : float, default 0.95
        The level: the tail holds the worst fraction ``1 - alpha``.
    axis : int, optional
        The axis along which the n values lie; default: all of ``x`` flattened.

    Returns
    -------
    float or numpy.ndarray
        A float when ``axis`` is None (NaN for an empty ``x``), else an array of ``x``'s shape
        without ``axis``.

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.montecarlo import cvar
    >>> cvar(np.arange(40.0))  # the mean of the largest 2 of 40
    38.5
    >>> cvar(np.arange(40.0).reshape(2, 20), axis=1).tolist()  # the largest 1 of 20
    [19.0, 39.0]
    >>> cvar([1.0, 2.0, 3.0, 4.0], alpha=0.5)
    3.5
    """
    x = np.asarray(x, dtype=float)
    x = x.ravel() if axis is None else np.moveaxis(x, axis, -1)
    n = x.shape[-1]
    if n == 0:
        return math.nan if axis is None else np.full(x.shape[:-1], math.nan)
    k = max(1, math.ceil((1.0 - alpha) * n - 1e-9))
    tail = np.sort(x, axis=-1)[..., -k:].mean(axis=-1)
    return float(tail) if axis is None else tail


def _stats(x: np.ndarray, ids: np.ndarray) -> dict:
    x = np.asarray(x, dtype=float)
    q25, med, q75, p95 = np.percentile(x, [25, 50, 75, 95])
    worst = int(np.argmax(x))
    return {"mean": float(np.mean(x)), "median": float(med), "iqr": float(q75 - q25),
            "q25": float(q25), "q75": float(q75), "p95": float(p95), "cvar95": cvar(x),
            "worst": float(x[worst]), "worst_sample": int(ids[worst])}


# ------------------------------------------------------------------------------ metrics
def flight_table(raw: np.ndarray, sc: Scenario, control_period: float | None = None
                 ) -> dict[str, np.ndarray]:
    """Per-flight metrics from kernel summary rows: the columns of a study's tables.

    Parameters
    ----------
    raw : numpy.ndarray, shape (n, n_summary)
        Kernel summary rows (:attr:`adaptquad.Summary.raw`) of flights of ``sc``.
    sc : Scenario
        The scenario flown (duration, settling band, cost form, vehicle).
    control_period : float, optional
        The flights' control period [s]; default ``sc.simulation.control_period_s``.

    Returns
    -------
    dict of str to numpy.ndarray
        Each of shape (n,): ``"status_code"``, ``"t_end_s"`` [s], per output o
        ``"settling_{o}_s"`` [s] (eq. 29), ``"settled_{o}"`` (bool), ``"rms_{o}"`` and
        ``"max_abs_{o}"`` [m or rad], per rotor r ``"lrc_rotor{r}"`` [rad^2/s] and
        ``"ivcl_rotor{r}"`` [rad], ``"sivcl"``, ``"sst"``, ``"slrs"``, ``"j_paper"`` (eq.
        31), ``"index_track"``, ``"index_settle"``, ``"index_limits"``, ``"index_energy"``
        (:func:`adaptquad.performance.tracking_index`), ``"j"`` (the scenario's index) and
        ``"success"`` (bool: completed, every output settled); see :class:`Study`.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.montecarlo import flight_table
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> table = flight_table(aq.simulate(sc).summary.raw, sc)
    >>> len(table), table["j"].shape, table["success"].tolist()
    (36, (1,), [False])
    >>> bool(table["j"][0] == table["j_paper"][0])  # sim3 uses the paper's J
    True
    """
    from .performance import settling_from_summary, tracking_index

    tc = sc.simulation.control_period_s if control_period is None else control_period
    duration = sc.simulation.dt_s * sc.simulation.n_steps
    code = raw[:, K.S_STATUS].astype(int)
    settle, settled = settling_from_summary(raw, duration, tc)
    n_samp = raw[:, K.S_N_SAMPLES]
    flown = np.maximum(n_samp * tc, tc)
    t: dict[str, np.ndarray] = {"status_code": code, "t_end_s": raw[:, K.S_T_END].copy()}
    for i, o in enumerate(OUTPUTS):
        t[f"settling_{o}_s"] = settle[:, i]
        t[f"settled_{o}"] = settled[:, i]
        t[f"rms_{o}"] = np.sqrt(raw[:, K.S_SSE + i] / flown)
        t[f"max_abs_{o}"] = raw[:, K.S_MAXABS + i].copy()
    for r in range(4):
        t[f"lrc_rotor{r + 1}"] = raw[:, K.S_LRC + r].copy()
        t[f"ivcl_rotor{r + 1}"] = raw[:, K.S_IVCL + r].copy()
    t["sivcl"] = raw[:, K.S_SIVCL].copy()
    t["sst"] = raw[:, K.S_SST].copy()
    t["slrs"] = raw[:, K.S_SLRS].copy()
    t["j_paper"] = raw[:, K.S_J].copy()
    ti = tracking_index(raw, sc, tc, duration)
    for k in ("track", "settle", "limits", "energy"):
        t[f"index_{k}"] = ti[k]
    t["j"] = ti["j"] if sc.cost.form == "tracking" else t["j_paper"]
    t["success"] = (code == K.ST_OK) & settled.all(axis=1)
    return t


_UNITS = {"z": "m", "phi": "rad", "theta": "rad", "psi": "rad"}
# metrics summarised in summary.json (every one: larger is worse)
SUMMARY_METRICS = tuple(
    [f"settling_{o}_s" for o in OUTPUTS] + [f"rms_{o}" for o in OUTPUTS]
    + [f"max_abs_{o}" for o in OUTPUTS]
    + ["sivcl", "sst", "slrs", "j_paper", "index_track", "index_settle", "index_limits",
       "index_energy", "j"])


# ------------------------------------------------------------------------------ the study
@dataclass
class Study:
    """A finished Monte-Carlo study, as :func:`adaptquad.montecarlo` returns it.

    Every gain set flew the same ``n`` samples of the scenario's ``[uncertainty]`` (common
    random numbers): row ``i`` of every array is sample ``ids[i]`` for every gain set.
    :func:`adaptquad.summarise` turns it into statistics, :func:`write_study` into files and
    :mod:`adaptquad.plots` (``plot_ecdf``, ``plot_envelopes``, ``plot_sensitivity``) into
    figures.

    Parameters
    ----------
    scenario, seed, gain_sets, ids, values, tables, raw, envelopes, stream : object
        The attributes of the same names (a Study is built by
        :func:`adaptquad.montecarlo`).

    Attributes
    ----------
    scenario : Scenario
        The scenario whose uncertainty was flown.
    seed : int
        The sampling seed (``simulate(scenario, sample=i, seed=seed)`` replays sample i).
    gain_sets : list of GainSet
        The gain sets flown, in order: ``label``, ``gains`` (``(name, value)`` pairs, one
        per channel, e.g. ``("lambda.z", 0.8193)``) and ``source``; the scenario's own gains
        first, labelled ``"scenario"``, unless they were left out.
    ids : numpy.ndarray of int, shape (n,)
        The sample ids, ``0 .. n - 1``.
    values : dict of str to numpy.ndarray
        The drawn value of every uncertain quantity per sample, shape (n,), or (n, 4) for a
        quantity drawn per channel (``disturbance_amplitude``, ``disturbance_phase_rad``):
        factors on the vehicle's values for ``m``, ``Ixx``, ``b``, ...; absolute values for
        the initial state (``roll_deg`` [deg], ``z_m`` [m], ...).
    tables : dict of str to dict of str to numpy.ndarray
        ``tables[label][metric]``, shape (n,), per gain set: ``"status_code"``,
        ``"t_end_s"`` [s], ``"success"`` (bool: completed and every output settled), per
        output o in z, phi, theta, psi ``"settling_{o}_s"`` [s] (eq. 29; the duration if
        never settled), ``"settled_{o}"`` (bool), ``"rms_{o}"`` and ``"max_abs_{o}"`` [m or
        rad], per rotor r in 1-4 ``"lrc_rotor{r}"`` [rad^2/s] and ``"ivcl_rotor{r}"``
        [rad], the paper's ``"sivcl"``, ``"sst"``, ``"slrs"`` and ``"j_paper"`` (eq. 31 with
        the divergence penalty), the tracking form's ``"index_track"``,
        ``"index_settle"``, ``"index_limits"``, ``"index_energy"``, and ``"j"``, the
        scenario's index (``cost.form``).
    raw : dict of str to numpy.ndarray
        Per gain set, the kernel's summary rows, shape (n, n_summary) (see
        :class:`~adaptquad.Summary`).
    envelopes : dict of str to dict of str to numpy.ndarray
        Per gain set with recorded samples, the first r recorded samples' outputs, decimated
        to about 400 times: ``"t"`` (m,) [s] (sample 0's times), ``"q"`` and ``"qd"``
        (r, m, 4) [m, rad], NaN after a flight's divergence (in ``"t"`` after sample 0's).
        Empty when ``record = 0``.
    stream : int
        The sampling stream (0: studies; 1: a tuner's training samples; 2: its held-out
        validation).
    n_samples : int
        n, the number of samples (property).

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3-uncertain")
    >>> study = aq.montecarlo(sc, 8, record=2)
    >>> study.n_samples, study.ids.tolist(), [g.label for g in study.gain_sets]
    (8, [0, 1, 2, 3, 4, 5, 6, 7], ['scenario'])
    >>> study.values["m"].shape, study.values["disturbance_phase_rad"].shape
    ((8,), (8, 4))
    >>> table = study.tables["scenario"]
    >>> table["settling_z_s"].shape, table["success"].dtype
    ((8,), dtype('bool'))
    >>> study.envelopes["scenario"]["q"].shape
    (2, 406, 4)
    """

    scenario: Scenario
    seed: int
    gain_sets: list[GainSet]
    ids: np.ndarray
    values: dict[str, np.ndarray]
    tables: dict[str, dict[str, np.ndarray]]
    raw: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    envelopes: dict[str, dict[str, np.ndarray]] = field(repr=False, default_factory=dict)
    stream: int = STREAM_STUDY

    @property
    def n_samples(self) -> int:
        """The number of samples flown per gain set."""
        return int(self.ids.size)


def _chunks(n: int, record: int) -> list[tuple[int, int, bool]]:
    """(start, stop, recorded) execution chunks: the recorded samples first, then CHUNK each."""
    out = []
    r = min(record, n)
    if r:
        out.append((0, r, True))
    s = r
    while s < n:
        out.append((s, min(n, s + CHUNK), False))
        s += CHUNK
    return out


def _n_control(sc: Scenario) -> int:
    """Control samples of a flight."""
    return -(-sc.simulation.n_steps // sc.simulation.ratio)


def _decimation(sc: Scenario, points: int = 400) -> int:
    """Record every n-th control sample so that a recorded flight has about ``points``."""
    return max(1, _n_control(sc) // points)


def _fly_chunk(task):
    """Worker task: fly samples [start, stop) with one gain set; return (raw, recorded)."""
    from .simulate import _run, driver_of, set_design

    sc, seed, gains, start, stop, recorded, stream = task
    sim = sc.simulation
    P, _ = sample_rows(sc, np.arange(start, stop), seed, stream)
    if gains:
        names = [k for k, _ in gains]
        set_design(P, sc, names, np.array([[v for _, v in gains]] * P.shape[0]))
    every = _decimation(sc) if recorded else 1
    n_rec = -(-_n_control(sc) // every) if recorded else 0
    S, R = _run(P, sim.dt_s, sim.ratio, sim.n_steps, n_rec, every, driver_of(sc))
    rec = None
    if recorded:
        # the record's times: those of any flight still flying (NaN after a divergence)
        with np.errstate(all="ignore"):
            t = np.fmax.reduce(R[:, :, K.R_T], axis=0)
        rec = {"t": t, "q": R[:, :, K.R_Y + 2:K.R_Y + 6].copy(),
               "qd": R[:, :, K.R_QD:K.R_QD + 4].copy()}
    return S, rec


def check_study_args(n_samples: Any, seed: Any) -> None:
    """Validate the sample count and the seed (ConfigError naming the flag)."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) \
            or not 1 <= n_samples <= MAX_STUDY_SAMPLES:
        raise ConfigError("--samples", n_samples, f"must be an integer in [1, "
                          f"{MAX_STUDY_SAMPLES:,}]")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError("--seed", seed, "must be an integer >= 0")


def run_study(sc: Scenario, n_samples: int = 1000, *, seed: int | None = None,
              gain_sets: list[GainSet] | None = None, include_scenario: bool = True,
              record: int = 200, workers: int | None = None, dask: str | None = None,
              out_dir: str | Path | None = None, progress: Callable[[int, int], None] | None
              = None, stream: int = STREAM_STUDY) -> Study:
    """Fly ``n_samples`` samples of ``sc``'s uncertainty with each gain set.

    The engine of :func:`adaptquad.montecarlo` (which takes gains as plain Python values):
    samples ``0 .. n - 1`` are drawn by :func:`adaptquad.uncertainty.sample_rows` (sample
    ``i`` is the same flight whatever ``n``, the chunking or the executor), every gain set
    flies all of them (common random numbers) in chunks of ``CHUNK`` flights of the batch
    kernel, and each flight's summary row becomes a row of the tables
    (:func:`flight_table`).

    Parameters
    ----------
    sc : Scenario
        Its ``[uncertainty]`` section defines the samples (an empty section gives ``n``
        identical flights).
    n_samples : int, default 1000
        Samples ``0 .. n_samples - 1`` (1 to 1,000,000).
    seed : int, optional
        The sampling seed; default ``sc.uncertainty.seed``.
    gain_sets : list of GainSet, optional
        Flown beside the scenario's own gains, in order.
    include_scenario : bool, default True
        Fly the scenario's own gains too, first, labelled ``"scenario"``.
    record : int, default 200
        The first ``record`` samples keep their outputs (decimated to about 400 points) for
        the envelopes.
    workers : int, optional
        Worker processes (:func:`adaptquad.parallel.make_executor`); default: this process,
        the kernel on all numba threads.
    dask : str, optional
        A Dask scheduler address instead of local workers.
    out_dir : str or path, optional
        Checkpoint folder: finished chunks are kept in ``out_dir/chunks`` and reused on rerun.
    progress : callable, optional
        ``progress(done, total)`` in chunks, once before the first and after each chunk.
    stream : int, default 0
        Sampling stream (0: studies, :data:`adaptquad.uncertainty.STREAM_STUDY`; the robust
        tuner validates on stream 2, see :mod:`adaptquad.robust`).

    Returns
    -------
    Study
        The per-flight tables of every gain set, the drawn values and the envelopes.

    Raises
    ------
    ConfigError
        ``--samples`` or ``--seed`` out of range, ``--gains`` when there is no gain set to
        fly, two sets share a label, or a set names a gain the scenario's controller does not
        have.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.montecarlo import GainSet, run_study
    >>> sc = aq.load_scenario("sim3-uncertain", {"simulation.duration_s": 1.0})
    >>> study = run_study(sc, 8, gain_sets=[GainSet("slow", (("lambda", 0.4),))], record=0)
    >>> [g.label for g in study.gain_sets], study.tables["slow"]["j"].shape
    (['scenario', 'slow'], (8,))
    >>> again = run_study(sc, 3, include_scenario=False,
    ...                   gain_sets=[GainSet("slow", (("lambda", 0.4),))], record=0)
    >>> bool((again.tables["slow"]["j"] == study.tables["slow"]["j"][:3]).all())
    True
    """
    from .parallel import make_executor

    seed = sc.uncertainty.seed if seed is None else seed
    check_study_args(n_samples, seed)
    sets = ([scenario_gain_set(sc)] if include_scenario else []) + list(gain_sets or [])
    if not sets:
        raise ConfigError("--gains", None, "no gain set to fly")
    labels = [g.label for g in sets]
    if len(set(labels)) != len(labels):
        raise ConfigError("--gains", labels, "gain-set labels must be distinct")
    from .simulate import check_gain_names

    for g in sets:
        check_gain_names(sc, [k for k, _ in g.gains], f"--gains {g.label}")
    record = max(0, min(int(record), n_samples))
    ids = np.arange(n_samples)
    chunks = _chunks(n_samples, record)
    sc_id = json_digest(scenario_identity(sc))
    tasks, keys = [], []
    for gi, g in enumerate(sets):
        for (a, b, rec) in chunks:
            tasks.append((sc, seed, g.gains, a, b, rec, stream))
            keys.append((gi, a, b, rec, json_digest([sc_id, seed, stream, g.gains, a, b, rec,
                                                     _decimation(sc) if rec else 1])))
    results: dict[int, Any] = {}
    cdir = Path(out_dir) / "chunks" if out_dir is not None else None
    if cdir is not None:
        cdir.mkdir(parents=True, exist_ok=True)
        for j, key in enumerate(keys):
            got = _load_chunk(cdir, key)
            if got is not None:
                results[j] = got
    todo = [j for j in range(len(tasks)) if j not in results]
    if progress:
        progress(len(results), len(tasks))
    if todo:
        with make_executor(workers=workers, dask=dask) as ex:
            for k, res in ex.map_unordered(_fly_chunk, [tasks[j] for j in todo]):
                j = todo[k]
                results[j] = res
                if cdir is not None:
                    _save_chunk(cdir, keys[j], res)
                if progress:
                    progress(len(results), len(tasks))
    values = draw(sc.uncertainty, seed, ids, stream)
    tables, raws, envs = {}, {}, {}
    for gi, g in enumerate(sets):
        js = [j for j, k in enumerate(keys) if k[0] == gi]
        raw = np.concatenate([results[j][0] for j in js])
        raws[g.label] = raw
        tables[g.label] = flight_table(raw, sc)
        rec = [results[j][1] for j in js if results[j][1] is not None]
        if rec:
            envs[g.label] = rec[0]
    return Study(sc, int(seed), sets, ids, values, tables, raws, envs, stream)


def combine(studies: dict[str, Study]) -> Study:
    """One study of several configurations flown on the same samples (e.g. observer on / off).

    Each study's first gain set, relabelled by its key, becomes a gain set of the combined
    study, for side-by-side summaries and figures (the robustness section of ``adaptquad
    reproduce`` compares observer variants so). The first study gives the scenario, the drawn
    values and the stream.

    Parameters
    ----------
    studies : dict of str to Study
        Label -> a study; all must share the seed and the sample ids.

    Returns
    -------
    Study
        One gain set per entry, in order, with its study's table, raw rows and envelopes.

    Raises
    ------
    ConfigError
        Naming ``studies`` when two studies do not share the seed and the sample ids.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.montecarlo import combine, run_study
    >>> sc = aq.load_scenario("sim3-uncertain", {"simulation.duration_s": 1.0})
    >>> on = run_study(sc, 4, record=0)
    >>> off = run_study(sc.replace(**{"observer.enabled": False}), 4, record=0)
    >>> both = combine({"observer on": on, "observer off": off})
    >>> [g.label for g in both.gain_sets], both.n_samples
    (['observer on', 'observer off'], 4)
    """
    first = next(iter(studies.values()))
    sets, tables, raws, envs = [], {}, {}, {}
    for label, st in studies.items():
        if st.seed != first.seed or not np.array_equal(st.ids, first.ids):
            raise ConfigError("studies", label, "must share the seed and the sample ids")
        g0 = st.gain_sets[0]
        sets.append(GainSet(label, g0.gains, source=f"{st.scenario.name}: {g0.source}"))
        tables[label] = st.tables[g0.label]
        raws[label] = st.raw[g0.label]
        if g0.label in st.envelopes:
            envs[label] = st.envelopes[g0.label]
    return Study(first.scenario, first.seed, sets, first.ids, first.values, tables, raws, envs,
                 first.stream)


def _chunk_path(cdir: Path, key) -> Path:
    gi, a, b, rec, digest = key
    return cdir / f"g{gi:02d}_{a:07d}_{b:07d}_{digest}.npz"


def _save_chunk(cdir: Path, key, res) -> None:
    from .fileio import write_atomic

    S, rec = res
    arrays = {"raw": S, "digest": np.array(key[4])}
    if rec is not None:
        arrays.update({f"rec_{k}": v for k, v in rec.items()})
    write_atomic(_chunk_path(cdir, key), lambda fh: np.savez(fh, **arrays), mode="wb")


def _load_chunk(cdir: Path, key):
    p = _chunk_path(cdir, key)
    if not p.is_file():
        return None
    try:
        with np.load(p) as z:
            if str(z["digest"]) != key[4]:
                return None
            S = z["raw"]
            rec = None
            if "rec_t" in z:
                rec = {k: z[f"rec_{k}"] for k in ("t", "q", "qd")}
    except Exception:  # a corrupt checkpoint is recomputed, never trusted
        return None
    if S.ndim != 2 or S.shape[0] != key[2] - key[1]:  # (the digest keys the width)
        return None
    return S, rec


# ------------------------------------------------------------------------------ summary
def summarise(study: Study) -> dict:
    """The statistics of a study, per gain set: success rate, intervals, tails, worst samples.

    A flight *succeeds* when it completes (no divergence) with all four outputs settled in the
    scenario's band (eq. 29). This is ``summary.json`` of ``adaptquad montecarlo``.

    Parameters
    ----------
    study : Study
        From :func:`adaptquad.montecarlo`.

    Returns
    -------
    dict
        Plain Python values (JSON-ready):

        - ``"scenario"``, ``"seed"``, ``"n_samples"``, ``"stream"``;
        - ``"uncertainty"``: quantity -> its distribution, as text
          (``"uniform(0.7, 1.3)"``);
        - ``"definitions"``: what success, settling, CVaR95, J and the interval mean here;
        - ``"gain_sets"``: label -> a dict of ``"gains"`` (name -> value), ``"source"``,
          ``"successes"`` (int), ``"success_rate"`` (fraction), ``"success_interval95"``
          (95 % Wilson score interval ``[lo, hi]``), ``"diverged"`` (int),
          ``"settled_rate"`` (output -> fraction settled) and ``"metrics"``: for each
          metric of :data:`SUMMARY_METRICS` (settling times [s], RMS and max errors [m, rad],
          the paper's terms, the tracking terms, ``"j"``), a dict of ``"mean"``,
          ``"median"``, ``"iqr"``, ``"q25"``, ``"q75"``, ``"p95"``, ``"cvar95"`` (mean of
          the worst ceil(0.05 n) values), ``"worst"`` and ``"worst_sample"`` (its sample
          id, to replay with ``simulate(sc, sample=k)``). Larger is worse for every metric.

    Examples
    --------
    >>> import adaptquad as aq
    >>> study = aq.montecarlo(aq.load_scenario("sim3-uncertain"), 8, record=0)
    >>> summary = aq.summarise(study)
    >>> summary["n_samples"], list(summary["gain_sets"])
    (8, ['scenario'])
    >>> entry = summary["gain_sets"]["scenario"]
    >>> entry["successes"], entry["diverged"], entry["success_rate"]
    (1, 0, 0.125)
    >>> [round(x, 3) for x in entry["success_interval95"]]
    [0.022, 0.471]
    >>> sorted(entry["metrics"]["j"])
    ['cvar95', 'iqr', 'mean', 'median', 'p95', 'q25', 'q75', 'worst', 'worst_sample']
    """
    out: dict[str, Any] = {
        "scenario": study.scenario.name, "seed": study.seed, "n_samples": study.n_samples,
        "stream": study.stream,
        "uncertainty": {k: str(v) for k, v in study.scenario.uncertainty.dists().items()},
        "definitions": {
            "success": "completed (no divergence) and all four outputs settled in the band",
            "settling": f"{study.scenario.cost.settling} band (eq. 29); never settled = the "
                        "flight's duration",
            "cvar95": "mean of the worst ceil(0.05 n) values",
            "j": f"the scenario's index, cost.form = {study.scenario.cost.form!r} "
                 "(j_paper: eq. 31 with the divergence penalty)",
            "interval": "95 % Wilson score interval",
        },
        "gain_sets": {},
    }
    for g in study.gain_sets:
        t = study.tables[g.label]
        n = study.n_samples
        s = int(np.sum(t["success"]))
        lo, hi = wilson_interval(s, n)
        div = int(np.sum((t["status_code"] != K.ST_OK) & (t["status_code"] != K.ST_STOPPED)))
        entry = {"gains": dict(g.gains), "source": g.source, "successes": s,
                 "success_rate": s / n, "success_interval95": [lo, hi], "diverged": div,
                 "settled_rate": {o: float(np.mean(t[f"settled_{o}"])) for o in OUTPUTS},
                 "metrics": {m: _stats(t[m], study.ids) for m in SUMMARY_METRICS}}
        out["gain_sets"][g.label] = entry
    return out


def csv_columns(study: Study) -> list[str]:
    """The header of samples.csv (names with units)."""
    cols = ["gain_set", "sample"]
    cols += [f"{n} [{u}]" for n, u, _ in value_columns(study.scenario.uncertainty)]
    cols += ["status"]
    for o in OUTPUTS:
        u = _UNITS[o]
        cols += [f"settling_{o} [s]", f"settled_{o}", f"rms_{o} [{u}]", f"max_abs_{o} [{u}]"]
    cols += [f"lrc_rotor{r} [rad^2/s]" for r in range(1, 5)]
    cols += [f"ivcl_rotor{r} [rad]" for r in range(1, 5)]
    cols += ["sivcl", "sst", "slrs", "j_paper", "index_track", "index_settle", "index_limits",
             "index_energy", "j"]
    return cols


def _csv_text(study: Study) -> str:
    unc_cols = value_columns(study.scenario.uncertainty)
    lines = [",".join(csv_columns(study))]
    vals = []
    for name, _u, ch in unc_cols:
        base = name.split(".")[0]
        v = study.values[base]
        vals.append(v[:, ch] if ch is not None else v)
    for g in study.gain_sets:
        t = study.tables[g.label]
        cols = []
        for o in OUTPUTS:
            cols += [t[f"settling_{o}_s"], t[f"settled_{o}"].astype(int), t[f"rms_{o}"],
                     t[f"max_abs_{o}"]]
        cols += [t[f"lrc_rotor{r}"] for r in range(1, 5)]
        cols += [t[f"ivcl_rotor{r}"] for r in range(1, 5)]
        cols += [t[k] for k in ("sivcl", "sst", "slrs", "j_paper", "index_track",
                                "index_settle", "index_limits", "index_energy", "j")]
        status = [K.STATUS_NAMES[c] for c in t["status_code"]]
        for i, sid in enumerate(study.ids):
            row = [g.label, str(int(sid))] + [repr(float(v[i])) for v in vals] + [status[i]]
            row += [repr(float(c[i])) if c.dtype.kind == "f" else str(int(c[i])) for c in cols]
            lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def write_study(study: Study, out_dir: str | Path, *, command=None, started=None,
                figures: bool = True) -> dict:
    """Write a study's files into ``out_dir``, as ``adaptquad montecarlo`` does.

    ``samples.csv`` (one row per gain set and sample: the drawn values with their units and
    every metric of the tables), ``summary.json`` (:func:`summarise`), ``scenario.toml``
    (the scenario flown), ``provenance.json`` (versions, command, seed, times, machine) and the
    figures ``ecdf.png``, ``envelopes.png`` and ``sensitivity.png``.

    Parameters
    ----------
    study : Study
        A finished study.
    out_dir : str or path
        The folder (created if needed); files of the same names are replaced.
    command : str or sequence of str, optional
        The command line recorded in provenance.json; default ``sys.argv``.
    started : str, optional
        When the run started (ISO 8601) for provenance.json; default now.
    figures : bool, default True
        Draw and write the figures (matplotlib); a figure that has nothing to show (no
        recorded samples, no drawn quantity) is left out.

    Returns
    -------
    dict
        The summary written to summary.json (:func:`summarise`), with ``"figures"``, the names
        of the figures written, when ``figures`` is True.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import adaptquad as aq
    >>> from adaptquad.montecarlo import write_study
    >>> study = aq.montecarlo(aq.load_scenario("sim3-uncertain",
    ...                                        {"simulation.duration_s": 1.0}), 4, record=0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     summary = write_study(study, tmp, figures=False)
    ...     files = sorted(p.name for p in Path(tmp).iterdir())
    >>> files
    ['provenance.json', 'samples.csv', 'scenario.toml', 'summary.json']
    >>> summary["n_samples"]
    4
    """
    from .fileio import write_json
    from .results import provenance, write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(study)
    write_text(out / "samples.csv", _csv_text(study))
    write_text(out / "scenario.toml", to_toml(scenario_to_dict(study.scenario)))
    if figures:
        from . import plots

        figs = {"ecdf.png": plots.plot_ecdf(study),
                "envelopes.png": plots.plot_envelopes(study),
                "sensitivity.png": plots.plot_sensitivity(study)}
        for name, fig in figs.items():
            if fig is not None:
                plots.save_figure(fig, out / name)
        summary["figures"] = [n for n, f in figs.items() if f is not None]
    write_json(out / "summary.json", summary)
    write_json(out / "provenance.json",
               provenance(command=command, scenario=study.scenario.name, seed=study.seed,
                          started=started))
    return summary


def rank_correlations(study: Study, label: str, metric: str = "j") -> list[tuple[str, float]]:
    """Spearman rank correlation of ``metric`` with every drawn value column, largest |rho|
    first (NaN-free columns with spread only)."""
    from scipy.stats import spearmanr

    y = study.tables[label][metric]
    out = []
    for name, _u, ch in value_columns(study.scenario.uncertainty):
        v = study.values[name.split(".")[0]]
        x = v[:, ch] if ch is not None else v
        if np.ptp(x) == 0 or np.ptp(y) == 0:
            continue
        rho = float(spearmanr(x, y).statistic)
        if math.isfinite(rho):
            out.append((name, rho))
    return sorted(out, key=lambda p: -abs(p[1]))
