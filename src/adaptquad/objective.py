"""The tuning objective: gains -> closed-loop flights in the compiled batch kernel -> J (eq. 31).

:class:`ScenarioObjective` maps a swarm of search vectors (e.g. Lambda, Gamma1, K_D as scalars,
the paper's choice) to the performance index of each flight, evaluating the whole swarm in one
kernel call. It is picklable, so process pools and Dask workers can run it.

Early termination (issue 6): SIVCL and SLRS only grow during a flight and the settling time of
each output is at least the last time its error left the band so far, so
``SIVCL(t) + SLRS(t) + sum_i b_i last_exceed_i(t)`` is a lower bound of the final J. When it
reaches the particle's personal best, the PSO cannot accept the flight (a personal best changes
only on a strictly lower cost), so the kernel stops it and reports the bound. The PSO's
decisions are unchanged; ``tests/test_objective.py`` checks it on a seeded run.

Diverged flights get a finite penalty, the cost's (``cost.paper_penalty`` for the paper form,
``cost.penalty`` for the tracking form; see :class:`~adaptquad.scenario.Cost`), exactly as in
``simulate``: J = (terms so far, with every output unsettled) + penalty (2 - t_div / T), so
earlier divergence costs more.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .kernels import names as K
from .scenario import Scenario
from .simulate import build_params, controller_of, driver_of, kind_of, set_gains


class ScenarioObjective:
    """The paper's tuning cost: gains -> the scenario's index of one flight each (eq. 31).

    ``objective(X, pbest)`` flies one nominal flight of the scenario per row of ``X`` (the
    searched gains in the order of ``names``), the whole batch in one kernel call at
    ``tuning.dt_s`` with the scenario's control period, and returns each flight's index
    (:func:`adaptquad.performance.scenario_index`). With early termination (module docstring;
    ``cost.form = "paper"`` only) a flight whose lower bound of J reaches its particle's
    personal best ``pbest`` is stopped and reports a value >= ``pbest``. Picklable: the
    process and Dask executors run it in workers. The objective of :func:`tune_scenario` and
    :func:`adaptquad.tuning.run_tuning`.

    Parameters
    ----------
    scenario : Scenario
        The scenario tuned (its ``[tuning]``, ``[cost]``, gains not searched).
    names : sequence of str, optional
        The searched gains, the columns of ``X``; default ``tuning.parameters``.
    dt : float, optional
        The integration step [s]; default ``tuning.dt_s`` (it must divide the control
        period).
    early_stop : bool, optional
        Stop hopeless flights early; default ``tuning.early_stop`` (always off unless
        ``cost.form = "paper"``).
    memory : bool, default True
        Answer a row asked again from memory (``n_reused``); the costs are the same either
        way (off: to measure what flying every row costs).

    Attributes
    ----------
    scenario : Scenario
        As given.
    names : tuple of str
        The searched gains.
    dt : float
        The integration step [s].
    early_stop : bool
        Whether flights are stopped early.
    ratio : int
        Integration steps per control period.
    n_steps : int
        Integration steps per flight.
    base : numpy.ndarray, shape (n_params,)
        The scenario's kernel row the gains are written into.
    n_evaluations : int
        Flights flown so far.
    n_reused : int
        Costs returned from memory instead of flown: a call's row equal (bit for bit, with its
        threshold when early termination is on) to a row flown before gets that row's cost,
        which a flight would reproduce exactly (the kernel is deterministic and a flight does
        not depend on the other flights of its batch). The paper's PSO parks particles on the
        box's walls (the velocity is zeroed there), where they are asked the same position
        with the same personal best iteration after iteration: about a quarter of
        ``adaptquad tune sim3``'s flights.

    Raises
    ------
    ConfigError
        Naming ``tuning.dt_s`` when ``dt`` does not divide the control period.

    See Also
    --------
    adaptquad.robust.RobustObjective : The robust tuning's cost (K uncertain flights).

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> from adaptquad.objective import ScenarioObjective
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> objective = ScenarioObjective(sc)  # tuning.parameters: lambda, gamma1, k_d
    >>> X = np.array([[0.8193, 0.3193, 0.5686], [5.2, 0.05, 2.4]])
    >>> J = objective(X)
    >>> J.shape, objective.n_evaluations
    ((2,), 2)
    >>> bool(J[1] == aq.simulate(sc, gains={"lambda": 5.2, "gamma1": 0.05, "k_d": 2.4}).cost)
    True
    >>> objective.evaluate(X, pbest=np.array([np.inf, 1.0])).status  # hopeless: stopped
    ['ok', 'stopped']
    """

    def __init__(self, scenario: Scenario, names=None, dt: float | None = None,
                 early_stop: bool | None = None, memory: bool = True):
        tun = scenario.tuning
        self.scenario = scenario
        self.names = tuple(names if names is not None else tun.parameters)
        self.dt = float(tun.dt_s if dt is None else dt)
        self.early_stop = tun.early_stop if early_stop is None else bool(early_stop)
        # the kernel's lower bound is that of the paper's J: no early stop for the other forms
        self.early_stop = self.early_stop and scenario.cost.form == "paper"
        self.ratio = tuning_ratio(scenario, self.dt)  # the scenario's control period
        self.n_steps = int(round(scenario.simulation.duration_s / self.dt))
        base = build_params(scenario, dt=self.dt)
        base[K.P_XY_ON] = 0.0  # x, y feed back into nothing and enter no cost term
        self.base = base
        self.n_evaluations = 0
        self.n_reused = 0
        self.memory = bool(memory)
        self._memo: dict[bytes, float] = {}

    _MEMO_MAX = 1 << 18  # entries (~50 MB at most); forgotten all at once when full

    def __getstate__(self) -> dict:
        d = self.__dict__.copy()
        d["_memo"] = {}  # a worker starts with an empty memory
        return d

    def rows(self, X: np.ndarray, pbest: np.ndarray | None = None) -> np.ndarray:
        """Kernel parameter rows (n, n_params) for the search vectors ``X`` (n, dim), with the
        early-stop thresholds ``pbest`` (n,) when early termination is on."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        P = np.tile(self.base, (X.shape[0], 1))
        set_gains(P, self.names, X, kind=kind_of(self.scenario))
        thr = self.thresholds(X, pbest)
        if thr is not None:
            P[:, K.P_STOP_AT] = thr
        return P

    def evaluate(self, X: np.ndarray, pbest: np.ndarray | None = None):
        """Fly the rows of ``X`` (thresholds ``pbest``); return the kernel's
        :class:`~adaptquad.Summary` of the n flights."""
        from .kernels import kernel

        P = self.rows(X, pbest)
        kern = kernel(driver_of(self.scenario))
        S, R = kern.empty_outputs(P.shape[0], 0)
        kern.fly_batch(P, self.dt, self.ratio, self.n_steps, 1, S, R)
        self.n_evaluations += P.shape[0]
        from .simulate import Summary

        return Summary(S)

    def thresholds(self, X: np.ndarray, pbest: np.ndarray | None) -> np.ndarray | None:
        """The early-stop thresholds the rows of ``X`` fly with (None: no early stop)."""
        if not self.early_stop or pbest is None:
            return None
        return np.broadcast_to(np.asarray(pbest, dtype=float), (len(X),))

    def memory_keys(self, X: np.ndarray, pbest: np.ndarray | None = None) -> list[bytes]:
        """What the memory knows a row by: its gains and its threshold, bit for bit."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        thr = self.thresholds(X, pbest)
        if thr is None:
            return [x.tobytes() for x in X]
        return [x.tobytes() + t.tobytes() for x, t in zip(X, thr, strict=True)]

    def _costs(self, X: np.ndarray, thr: np.ndarray | None) -> np.ndarray:
        from .performance import scenario_index

        S = self.evaluate(X, thr)
        return scenario_index(S.raw, self.scenario,
                              control_period=self.scenario.simulation.control_period_s)

    @np.errstate(all="ignore")
    def __call__(self, X: np.ndarray, pbest: np.ndarray | None = None) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        thr = self.thresholds(X, pbest)
        if not self.memory:
            return self._costs(X, thr)
        out = np.empty(X.shape[0])
        first: dict[bytes, int] = {}  # rows to fly: each key once, not known before
        again: list[tuple[int, bytes]] = []
        for i, k in enumerate(self.memory_keys(X, pbest)):
            known = self._memo.get(k)
            if known is not None:
                out[i] = known
                self.n_reused += 1
            elif k in first:
                again.append((i, k))
            else:
                first[k] = i
        if first:
            idx = np.fromiter(first.values(), dtype=np.intp, count=len(first))
            costs = self._costs(X[idx], None if thr is None else thr[idx])
            if len(self._memo) + len(first) > self._MEMO_MAX:
                self._memo.clear()
            self._memo.update(zip(first, costs.tolist(), strict=True))
            out[idx] = costs
        for i, k in again:  # a row asked twice in this call
            out[i] = out[first[k]]
            self.n_reused += 1
        return out


def tuning_ratio(sc: Scenario, dt: float) -> int:
    """Integration steps of ``dt`` per control period of the scenario: tuning flights keep the
    scenario's control period (``simulation.control_period_s``), so they are the flights
    ``simulate`` flies when ``dt`` is ``simulation.dt_s``. ConfigError naming tuning.dt_s
    unless ``dt`` divides the control period (checked when tuning, so that a scenario with a
    shorter control period can still be simulated)."""
    from .errors import ConfigError
    from .scenario import control_ratio

    tc = sc.simulation.control_period_s
    ratio = control_ratio(tc, dt)
    if ratio is None:
        raise ConfigError("tuning.dt_s", dt, f"must divide simulation.control_period_s = {tc} s "
                          "into whole steps (tuning flights keep the scenario's control period)")
    return ratio


def chunk_size_for(t, workers: int | None = None, dask: str | None = None) -> int:
    """``tuning.chunk_size`` (subregions per task), ``"auto"`` resolved for the executor: 5
    tasks in this process (each kernel call then flies 25 swarms of the paper's 125, 200
    flights in 25 blocks for the threads, and a finished task checkpoints a fifth of the run;
    5 swarms left one thread waiting for the other's last block), 4 tasks per
    worker process (each runs cpu_count / workers kernel threads: 2 workers, chunks of 16), 40
    on a Dask cluster (its size is not known here). Results do not depend on it."""
    if t.chunk_size != "auto":
        return int(t.chunk_size)
    n_sub = t.subregions ** len(t.parameters)
    if dask:
        tasks = 40
    elif workers is not None and workers > 1:
        tasks = 4 * workers
    else:
        tasks = 5
    return max(1, -(-n_sub // tasks))


def tuning_spec(sc: Scenario, workers: int | None = None, dask: str | None = None):
    """The TuningSpec of a scenario's [tuning] section (``tuning.chunk_size`` for the executor
    of ``workers`` / ``dask``: :func:`chunk_size_for`)."""
    import hashlib

    from .scenario import scenario_identity, to_toml
    from .tuning import TuningSpec

    t = sc.tuning
    d = scenario_identity(sc)
    digest = hashlib.sha256(to_toml(d).encode()).hexdigest()[:16]
    meta = {"scenario": sc.name, "scenario_sha256": digest, "dt_s": t.dt_s,
            "early_stop": t.early_stop}
    ratio = tuning_ratio(sc, t.dt_s)
    if ratio != 1:  # older versions flew every tuning flight at ratio 1: not the same spec
        meta["control_ratio"] = ratio
    return TuningSpec(
        names=list(t.parameters),
        lower=list(t.lower),
        upper=list(t.upper),
        k=t.subregions,
        n_particles=t.particles,
        max_iter=t.iterations,
        w0=t.w0,
        alpha=t.alpha,
        xi1=t.xi1,
        xi2=t.xi2,
        seed=t.seed,
        chunk_size=chunk_size_for(t, workers, dask),
        metadata=meta,
    )


# memory of one worker process with numpy, numba and the kernel loaded (measured: ~185 MB)
WORKER_BYTES = 250e6


def check_tuning_memory(sc: Scenario, workers: int | None = None,
                        workers_field: str = "workers") -> None:
    """Refuse, before anything is allocated, a tuning run that cannot fit in memory.

    Per task (one objective call over ``chunk_size`` swarms): the kernel's parameter and summary
    rows; per subregion: the PSO history (positions and costs of every iteration), kept for every
    subregion by the parent; per worker process: ``WORKER_BYTES``. The error names the field
    that dominates the estimate.
    """
    from .memory import as_float, check

    t = sc.tuning
    dim = len(t.parameters)
    n_sub = t.subregions ** dim
    chunk_size = chunk_size_for(t, workers)
    chunk = min(chunk_size, n_sub)
    rows = chunk * t.particles
    ctrl = controller_of(sc)
    task = rows * 8 * 2 * (ctrl.N_P + ctrl.N_S)
    hist_one = (t.iterations + 1) * t.particles * (dim + 1) * 8
    chunk_hist = 3 * chunk * hist_one
    parent_hist = 2 * n_sub * hist_one
    n_tasks = -(-n_sub // chunk_size)
    n_workers = min(workers, n_tasks) if workers is not None and workers > 1 else 0
    # (integers: a budget of 10**400 particles must not overflow a float before it is refused)
    per_worker = task + chunk_hist
    total = parent_hist + (n_workers * (WORKER_BYTES + per_worker) if n_workers else per_worker)
    single = max(parent_hist, per_worker)
    parts = {"workers": n_workers * WORKER_BYTES, "task": max(n_workers, 1) * task,
             "history": parent_hist + max(n_workers, 1) * chunk_hist}
    worst = max(parts, key=lambda k: parts[k])
    if worst == "workers":
        field, value, hint = workers_field, workers, "use fewer worker processes"
    elif worst == "task":
        field, value = "tuning.particles", t.particles
        hint = "lower tuning.particles or tuning.chunk_size (swarms evaluated together)"
    else:
        ratios = {"tuning.particles": as_float(t.particles) / 8,
                  "tuning.iterations": as_float(t.iterations + 1) / 101,
                  "tuning.subregions": as_float(n_sub) / 125}
        field = max(ratios, key=ratios.get)
        value = {"tuning.particles": t.particles, "tuning.iterations": t.iterations,
                 "tuning.subregions": t.subregions}[field]
        hint = ("the search history (subregions x iterations x particles) is kept in memory; "
                "lower tuning.particles, tuning.iterations or tuning.subregions")
    check(total, field, value, hint, per_process_bytes=single)


def tune_scenario(sc: Scenario, out_dir: str | Path | None = None, *, workers: int | None = None,
                  dask: str | None = None, progress=None, force: bool = False, warn=None):
    """Tune a scenario's gains by the paper's subregion PSO; resumable when ``out_dir`` is given.

    The paper's tuning of :func:`adaptquad.tune` (``tuning.method = "paper-pso"`` on a linear
    scale): the box of ``tuning.parameters`` split into ``tuning.subregions ** d`` parts
    (Remark 2), each searched by the PSO of eqs. 32-39 with ``tuning.particles`` particles and
    ``tuning.iterations`` iterations, every candidate scored by one flight
    (:class:`ScenarioObjective`, the index of eqs. 26-31). The memory the run needs is checked
    first.

    Parameters
    ----------
    sc : Scenario
        The scenario tuned (its ``[tuning]``: parameters, lower, upper, subregions,
        particles, iterations, w0, alpha, xi1, xi2, seed, dt_s, early_stop, chunk_size).
    out_dir : str or path, optional
        The run's folder (:func:`adaptquad.tuning.run_tuning`): ``spec.json``,
        ``subregions/``, ``result.json``; a run of the same spec resumes from it. None keeps
        everything in memory.
    workers : int, optional
        Worker processes (:func:`adaptquad.parallel.make_executor`); default this process.
    dask : str, optional
        A Dask scheduler address instead of local workers.
    progress : callable, optional
        ``progress(done, total)`` in subregions, after each finished one.
    force : bool, default False
        Replace a run of another spec found in ``out_dir`` instead of refusing.
    warn : callable, optional
        ``warn(line)`` receives a line for each group of checkpoints that cannot be trusted
        (they are recomputed); default a :class:`~adaptquad.errors.AdaptquadWarning`.

    Returns
    -------
    TuningResult
        The global best (``best_gains``, ``best_cost``: the index, dimensionless) and every
        subregion's PSO history; ``to_json_dict()`` is ``result.json``.

    Raises
    ------
    ConfigError
        A searched gain the controller does not have, a run that cannot fit in memory
        (naming the field that dominates), ``tuning.dt_s`` that does not divide the control
        period.
    ResultExistsError
        ``out_dir`` holds a run of another spec and ``force`` is False.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.objective import tune_scenario
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0,
    ...     "tuning.subregions": 1, "tuning.particles": 4, "tuning.iterations": 2})
    >>> result = tune_scenario(sc)
    >>> result.n_evaluations, len(result.subregions), sorted(result.best_gains)
    (12, 1, ['gamma1', 'k_d', 'lambda'])
    >>> result.to_json_dict()["best_cost"] == aq.tune(sc)["best_cost"]
    True
    """
    from .parallel import make_executor
    from .tuning import run_tuning

    sc.check_tuning()
    check_tuning_memory(sc, workers)
    spec = tuning_spec(sc, workers, dask)
    objective = ScenarioObjective(sc)
    with make_executor(workers=workers, dask=dask) as ex:
        return run_tuning(spec, objective, out_dir=out_dir, executor=ex, progress=progress,
                          force=force, warn=warn)
