"""Robust tuning: an optimizer of :mod:`adaptquad.optimizers` over a :class:`~adaptquad.space.
SearchSpace`, each candidate scored on K uncertain flights, the best few validated on M fresh
ones.

Scoring. Each candidate (a point of the search space, mapped to gains) flies the same K
*training* samples of the scenario's ``[uncertainty]`` (stream 1 of ``tuning.seed``,
samples ``0 .. K-1``; common random numbers: every candidate of every generation sees the same
K flights, so costs are comparable across generations; the set is not rotated, and overfitting
to it is what the validation measures). The candidate's cost is the mean, or the CVaR95, of
the K flights' index (``cost.form``, see :func:`adaptquad.performance.scenario_index`). A
scenario without ``[uncertainty]`` is scored on its nominal flight (K = 1).

Starts. ``tuning.starts`` independent runs of the method (seeds spawned from ``tuning.seed``)
share the search budget equally, one after the other; the racing stage then compares the best
points of all of them. Independent starts make the result depend less on the seed: one start
of CMA-ES lands in the better of two basins of sim3-uncertain in about 3 seeds out of 4.

Budget. ``tuning.budget`` counts flights: each candidate costs K. The optimizer asks whole
generations (one kernel call each, split into chunks over the executor's workers); the last
generation is truncated to the budget (evaluated, counted for the best, not told).

Racing. With ``tuning.rescore_samples`` > 0 the ``tuning.rescore_top`` best diverse candidates
of the search are re-scored on that many training samples (stream 1, a superset of the K) and
only the best ``validate_top`` of them go on; their flights count in the budget.

Validation. The ``tuning.validate_top`` best candidates so chosen, the scenario's own gains and
the paper's Table 2 row-1 gains fly ``tuning.validation_samples`` *held-out* samples (stream 2
of ``uncertainty.seed``, whatever ``tuning.seed``: runs with other tuning seeds are validated on
the same samples; disjoint from the training samples and from ``adaptquad montecarlo``'s
stream 0) through
:func:`adaptquad.montecarlo.run_study`; the chosen gains are the best validated candidate by the
same aggregate. ``result.json`` holds the history (best-so-far against flights), the
validation block and ``chosen_gains``.

Resume. After every generation ``state.json`` holds the optimizer's checkpoint (its seed and
the costs it was told; :func:`adaptquad.optimizers.restore_optimizer` replays them) and the
history; a rerun with the same spec continues from it and ends with the same result.json.

Constants: ``PAPER_ROW1`` is the paper's Table 2 row-1 gains, ``{"lambda": 0.8193, "gamma1":
0.3193, "k_d": 0.5686}``, validated beside the candidates of an adaptive controller (label
``"paper row 1"``); ``STREAM_VALID = 2`` is the sampling stream of the held-out validation
(:mod:`adaptquad.uncertainty`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, ResultExistsError
from .fileio import json_digest
from .kernels import names as K
from .scenario import Scenario, scenario_identity
from .uncertainty import STREAM_TRAIN, sample_rows

__all__ = ["PAPER_ROW1", "RobustObjective", "tune_robust", "STREAM_VALID", "space_of"]

#: The sampling stream of the held-out validation.
STREAM_VALID = 2
#: The paper's Table 2 row-1 gains, validated beside the candidates.
PAPER_ROW1 = {"lambda": 0.8193, "gamma1": 0.3193, "k_d": 0.5686}  # Table 2, row 1
ROWS_PER_TASK = 512


def space_of(sc: Scenario):
    """The scenario's search space: ``tuning.parameters`` in their box on ``tuning.scale``.

    Parameters
    ----------
    sc : Scenario
        Its ``[tuning]`` section gives the names, ``lower`` / ``upper`` and the scale (one
        for all, or one per parameter).

    Returns
    -------
    SearchSpace
        The box, mapped to the unit cube the optimizers work in.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.robust import space_of
    >>> space = space_of(aq.load_scenario("sim3-uncertain"))
    >>> space.dim, space.names[:4], space.scales[:4]
    (8, ('lambda', 'gamma1', 'k_d', 'observer.pole'), ('log', 'log', 'log', 'log'))
    """
    from .space import SearchSpace

    t = sc.tuning
    scale = t.scale if isinstance(t.scale, str) else list(t.scale)
    return SearchSpace(list(t.parameters), list(t.lower), list(t.upper), scale=scale)


def _fly_rows(task):
    """Worker task: fly kernel rows; return the summaries."""
    from .simulate import _run

    P, dt, ratio, n_steps, kind = task
    return _run(P, dt, ratio, n_steps, 0, 1, kind)[0]


class RobustObjective:
    """The robust tuning's cost: gains -> the aggregated index over K training flights.

    Every candidate flies the same K training samples of the scenario's ``[uncertainty]``
    (stream 1 of the seed, samples ``0 .. K - 1``, drawn by ``tuning.sampling``; common random
    numbers) at ``tuning.dt_s`` with the scenario's control period; each flight is scored by
    the scenario's index (:func:`adaptquad.performance.scenario_index`) and a candidate's cost
    is the mean or the CVaR95 of its K indices. Without ``[uncertainty]``, K = 1 (the nominal
    flight). ``objective(X)`` scores a whole batch in one kernel call (split in chunks of 512
    flights over the executor).

    Parameters
    ----------
    sc : Scenario
        The scenario tuned (its ``[tuning]``, ``[cost]`` and ``[uncertainty]``).
    names : sequence of str
        The searched gains and design parameters, the columns of ``X``
        (``tuning.parameters`` names).
    samples : int, optional
        K, the training flights per candidate; default ``tuning.samples``.
    aggregate : {"mean", "cvar"}, optional
        How the K indices are aggregated; default ``tuning.aggregate``.
    seed : int, optional
        The training samples' seed; default ``tuning.seed``.
    executor : Executor, optional
        Runs the kernel chunks (:mod:`adaptquad.parallel`); default a
        :class:`~adaptquad.parallel.SerialExecutor` (this process, the kernel on all numba
        threads).

    Attributes
    ----------
    sc : Scenario
        As given.
    names : list of str
        As given.
    k : int
        K, the number of training flights per candidate.
    base : numpy.ndarray, shape (k, n_params)
        The training samples' kernel rows (before the candidate's gains are set).
    aggregate : str
        ``"mean"`` or ``"cvar"``.
    dt : float
        The integration step [s] (``tuning.dt_s``).
    ratio : int
        Integration steps per control period.
    n_steps : int
        Integration steps per flight.
    executor : Executor
        As given.

    See Also
    --------
    tune_robust : The tuning that minimises it.
    adaptquad.objective.ScenarioObjective : The paper's tuning's cost (one nominal flight).

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> from adaptquad.robust import RobustObjective
    >>> sc = aq.load_scenario("sim3-uncertain", {"simulation.duration_s": 1.0,
    ...                                          "tuning.samples": 4})
    >>> objective = RobustObjective(sc, ["lambda", "gamma1", "k_d"])
    >>> X = np.array([[0.8193, 0.3193, 0.5686], [5.2, 0.05, 2.4]])
    >>> objective.k, objective(X).shape, objective.flights(X).shape
    (4, (2,), (2, 4))
    >>> bool(np.allclose(objective(X), objective.flights(X).mean(axis=1)))
    True
    """

    def __init__(self, sc: Scenario, names, *, samples: int | None = None,
                 aggregate: str | None = None, seed: int | None = None, executor=None):
        t = sc.tuning
        self.sc = sc
        self.names = list(names)
        from .objective import tuning_ratio

        self.dt = float(t.dt_s)
        self.ratio = tuning_ratio(sc, self.dt)  # the scenario's control period
        self.n_steps = int(round(sc.simulation.duration_s / self.dt))
        self.aggregate = t.aggregate if aggregate is None else aggregate
        seed = t.seed if seed is None else seed
        from .simulate import build_params

        base = build_params(sc, dt=self.dt)
        base[K.P_XY_ON] = 0.0  # x, y feed back into nothing and enter no index term
        if sc.uncertainty.active:
            k = t.samples if samples is None else samples
            self.base, _ = sample_rows(sc, np.arange(k), seed, STREAM_TRAIN, base=base,
                                       sampling=t.sampling)
        else:
            self.base = base[None, :]
        self.k = self.base.shape[0]
        if executor is None:
            from .parallel import SerialExecutor

            executor = SerialExecutor()
        self.executor = executor

    def flights(self, X: np.ndarray) -> np.ndarray:
        """The index of every (candidate, training sample), shape (n, K), for gains ``X``
        of shape (n, dim) (or (dim,))."""
        from .performance import scenario_index
        from .simulate import driver_of, set_design

        X = np.atleast_2d(np.asarray(X, dtype=float))
        n = X.shape[0]
        P = np.tile(self.base, (n, 1))
        set_design(P, self.sc, self.names, np.repeat(X, self.k, axis=0))
        tasks = [(P[a:a + ROWS_PER_TASK], self.dt, self.ratio, self.n_steps, driver_of(self.sc))
                 for a in range(0, P.shape[0], ROWS_PER_TASK)]
        out: list[Any] = [None] * len(tasks)
        for i, S in self.executor.map_unordered(_fly_rows, tasks):
            out[i] = S
        raw = np.concatenate(out)
        tc = self.sc.simulation.control_period_s
        return scenario_index(raw, self.sc, control_period=tc).reshape(n, self.k)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        J = self.flights(X)
        return aggregate_costs(J, self.aggregate)


def aggregate_costs(J: np.ndarray, how: str) -> np.ndarray:
    """Mean or CVaR95 (:func:`adaptquad.montecarlo.cvar`) of each row of J (n, K)."""
    from .montecarlo import cvar

    return J.mean(axis=1) if how == "mean" else cvar(J, axis=1)


@dataclass
class _Run:
    U: list  # evaluated generations (unit cube), one array each
    costs: list
    flights: list  # cumulative flights after each generation


def _spec(sc: Scenario) -> dict:
    t = sc.tuning
    spec = {"scenario": sc.name, "scenario_sha256": json_digest(scenario_identity(sc)),
            "method": t.method, "budget": t.budget, "samples": t.samples,
            "aggregate": t.aggregate, "seed": t.seed, "popsize": t.popsize,
            "parameters": list(t.parameters), "lower": list(t.lower), "upper": list(t.upper),
            "scale": t.scale if isinstance(t.scale, str) else list(t.scale),
            "validation_samples": t.validation_samples, "validate_top": t.validate_top,
            "rescore_top": t.rescore_top, "rescore_samples": t.rescore_samples,
            "starts": t.starts}
    if t.sampling != "random":  # older versions drew the training samples at random
        spec["sampling"] = t.sampling
    tc, dt = sc.simulation.control_period_s, t.dt_s
    if abs(tc - dt) > 1e-12 * tc:  # older versions flew the training flights at ratio 1
        spec["control_period_s"] = tc
    return spec


def check_budget(sc: Scenario, validate: bool = True) -> int:
    """The racing stage's flights; ConfigError naming tuning.budget when the budget leaves the
    search less than two generations' worth of candidates per start."""
    t = sc.tuning
    k = t.samples if sc.uncertainty.active else 1
    rescore = t.rescore_samples * t.rescore_top if (validate and sc.uncertainty.active
                                                     and t.rescore_samples) else 0
    if rescore and t.budget - rescore < 2 * k * t.starts:
        raise ConfigError("tuning.budget", t.budget,
                          f"must exceed the racing stage's rescore_top x rescore_samples = "
                          f"{rescore} flights by at least 2 x samples x starts = "
                          f"{2 * k * t.starts}")
    return rescore


def tune_robust(sc: Scenario, out_dir: str | Path | None = None, *, workers: int | None = None,
                dask: str | None = None, progress: Callable[[int, int], None] | None = None,
                force: bool = False, validate: bool = True) -> dict:
    """Tune ``sc``'s gains with ``tuning.method`` on robust scores, validated on held-out flights.

    The robust tuning of :func:`adaptquad.tune` (any method or scale but the paper's
    ``paper-pso`` on a linear scale): ``tuning.starts`` runs of ``tuning.method``
    (:func:`adaptquad.optimizers.make_optimizer`) over :func:`space_of`, each candidate scored
    by :class:`RobustObjective`, then the racing and the held-out validation described in the
    module docstring. Seeded: the same result for any workers or executor, and after a
    resume.

    Parameters
    ----------
    sc : Scenario
        The scenario tuned (``[tuning]``: method, parameters, box, scale, budget in flights,
        samples, aggregate, starts, rescore_*, validation_samples, validate_top, seed).
    out_dir : str or path, optional
        Folder for ``state.json`` (the checkpoint after every generation) and
        ``result.json``; a run with the same spec resumes from it. None keeps everything in
        memory.
    workers : int, optional
        Worker processes (:func:`adaptquad.parallel.make_executor`); default this process.
    dask : str, optional
        A Dask scheduler address instead of local workers.
    progress : callable, optional
        ``progress(done, total)`` in flights of the search, after each generation.
    force : bool, default False
        Replace the state of a run of another spec found in ``out_dir`` instead of refusing.
    validate : bool, default True
        Run the racing and the validation; False chooses the best training candidate
        (``chosen_label = "best training"``).

    Returns
    -------
    dict
        The content of result.json (plain Python values): ``"spec"``, ``"method"``,
        ``"space"`` (:meth:`SearchSpace.as_dict <adaptquad.space.SearchSpace.as_dict>`),
        ``"flights_used"``, ``"candidates_evaluated"``, ``"samples_per_candidate"`` (K),
        ``"aggregate"``, ``"starts"``, ``"stopped_early"``, ``"stop_reason"``,
        ``"history"`` (``"flights"`` and ``"best_cost"``, the best training cost so far after
        each generation), ``"best_training"`` (``"gains"`` and ``"cost"``), with racing
        ``"rescore"``, with validation ``"validation"`` (``"samples"``, ``"stream"``,
        ``"seed"``, ``"aggregate"``, per gain set in ``"candidates"`` its ``"label"``,
        ``"gains"``, ``"training_cost"``, ``"mean"``, ``"cvar95"``, ``"success_rate"``,
        ``"terms"``, ... and the ``"chosen"`` one), ``"chosen_gains"`` and
        ``"chosen_label"``, ``"best_gains"`` (= ``chosen_gains``) and ``"best_cost"`` (the best
        training cost). Costs are the scenario's index (dimensionless).

    Raises
    ------
    ConfigError
        A searched parameter the controller does not have, a budget too small for the racing
        stage, ``tuning.dt_s`` that does not divide the control period.
    ResultExistsError
        ``out_dir`` holds the state of a run of another spec and ``force`` is False.

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.robust import tune_robust
    >>> sc = aq.load_scenario("sim3-uncertain", {
    ...     "simulation.duration_s": 1.0, "tuning.parameters": ["lambda", "gamma1", "k_d"],
    ...     "tuning.scale": "log", "tuning.lower": [0.1] * 3, "tuning.upper": [10.0] * 3,
    ...     "tuning.starts": 1, "tuning.samples": 4, "tuning.popsize": 8,
    ...     "tuning.budget": 160, "tuning.rescore_samples": 0,
    ...     "tuning.validation_samples": 8, "tuning.validate_top": 2})
    >>> res = tune_robust(sc)
    >>> res["method"], res["candidates_evaluated"], res["flights_used"]
    ('de', 40, 160)
    >>> [c["label"] for c in res["validation"]["candidates"]]
    ['scenario', 'candidate 1', 'candidate 2', 'paper row 1']
    >>> res["best_gains"] == res["chosen_gains"], sorted(res["best_gains"])
    (True, ['gamma1', 'k_d', 'lambda'])
    """
    from .fileio import write_json
    from .optimizers import make_optimizer, restore_optimizer
    from .parallel import make_executor

    sc.check_tuning()
    t = sc.tuning
    space = space_of(sc)
    spec = _spec(sc)
    out = Path(out_dir) if out_dir is not None else None
    state_path = out / "state.json" if out is not None else None
    starts: list[dict] = []  # per start: optimizer checkpoint, evaluated U, costs, flights
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        if state_path.is_file():
            try:
                state = json.loads(state_path.read_text())
                if state.get("spec") != spec:
                    if not force:
                        raise ResultExistsError(
                            f"{out} holds a tuning run of another spec; pass --force to "
                            "replace it or choose another folder with --out")
                else:
                    starts = list(state["starts"])
                    for st in starts:
                        restore_optimizer(st["optimizer"])  # fails loudly if corrupt
            except (ValueError, KeyError, TypeError, RuntimeError):
                starts = []  # a corrupt state is recomputed

    def seed_of(r: int) -> np.random.SeedSequence:
        # start 0 is the single-start run; start r > 0 an independent one
        return np.random.SeedSequence(t.seed, spawn_key=(3,) if r == 0 else (3, r))

    run = _Run([], [], [])
    for st in starts:
        run.U += [np.asarray(u, dtype=float) for u in st["U"]]
        run.costs += [np.asarray([np.inf if c is None else c for c in cs]) for cs in st["costs"]]
        run.flights += list(st["flights"])
    opt = None
    with make_executor(workers=workers, dask=dask) as ex:
        objective = RobustObjective(sc, space.names, executor=ex)
        k = objective.k
        rescore = check_budget(sc, validate)
        budget_c = max(t.starts, (t.budget - rescore) // k)  # candidates of the search
        share = [budget_c // t.starts + (1 if r < budget_c % t.starts else 0)
                 for r in range(t.starts)]
        used = sum(len(c) for c in run.costs)
        if progress:
            progress(used * k, budget_c * k)
        for r in range(t.starts):
            if r < len(starts) - 1:
                continue  # finished earlier
            if r == len(starts) - 1:
                opt = restore_optimizer(starts[r]["optimizer"])
                done_r = sum(len(c) for c in starts[r]["costs"])
            else:
                opt = make_optimizer(t.method, space.dim, rng=seed_of(r),
                                     popsize=t.popsize or None)
                starts.append({"optimizer": opt.checkpoint(), "U": [], "costs": [],
                               "flights": []})
                done_r = 0
            cur = starts[r]
            while done_r < share[r] and not opt.done:
                U = opt.ask()
                take = min(len(U), share[r] - done_r)
                costs = objective(space.to_gains(U[:take]))
                full = take == len(U)
                if full:
                    opt.tell(costs)
                run.U.append(U[:take])
                run.costs.append(costs)
                used += take
                done_r += take
                run.flights.append(used * k)
                if full:  # a truncated last generation is not checkpointed: it is re-asked
                    cur["optimizer"] = opt.checkpoint()
                    cur["U"].append(U.tolist())
                    cur["costs"].append([None if not math.isfinite(x) else float(x)
                                         for x in costs])
                    cur["flights"].append(used * k)
                    if state_path is not None:
                        write_json(state_path, {"spec": spec, "starts": starts})
                if progress:
                    progress(used * k, budget_c * k)
    allU = np.concatenate(run.U) if run.U else np.zeros((0, space.dim))
    allc = np.concatenate(run.costs) if run.costs else np.zeros(0)
    allc = np.where(np.isfinite(allc), allc, np.inf)
    best_so_far = np.minimum.accumulate(np.array([c.min() for c in run.costs])) \
        if run.costs else np.zeros(0)
    order = np.argsort(allc, kind="stable")
    X = space.to_gains(allU) if allU.size else allU
    ib = int(order[0]) if order.size else None
    result: dict[str, Any] = {
        "spec": spec, "method": t.method, "space": space.as_dict(),
        "flights_used": int(used * k + rescore), "candidates_evaluated": int(used),
        "samples_per_candidate": k, "aggregate": t.aggregate,
        "starts": t.starts, "stopped_early": bool(used < budget_c),
        "stop_reason": "" if opt is None else opt.stop_reason,
        "history": {"flights": run.flights, "best_cost": best_so_far.tolist()},
        "best_training": None if ib is None else {
            "gains": dict(zip(space.names, X[ib].tolist(), strict=True)),
            "cost": float(allc[ib])},
    }
    if validate and ib is not None:
        picked = _diverse(allU, allc, order, t.rescore_top if rescore else t.validate_top,
                          RESCORE_DIVERSITY if rescore else DIVERSITY)
        train = allc[picked]
        second = None
        if rescore:
            # racing: the best diverse candidates on a larger training set (stream 1, samples
            # 0 .. rescore_samples - 1, a superset of the search's K), the best of them validated
            with make_executor(workers=workers, dask=dask) as ex:
                big = RobustObjective(sc, space.names, samples=t.rescore_samples, executor=ex)
                second = big(X[picked])
            result["rescore"] = {"samples": t.rescore_samples, "flights": int(rescore),
                                 "candidates": [
                                     {"gains": dict(zip(space.names, X[i].tolist(),
                                                        strict=True)),
                                      "training_cost": float(c), "rescore_cost": float(c2)}
                                     for i, c, c2 in zip(picked, train, second, strict=True)]}
            keep = np.argsort(second, kind="stable")[:t.validate_top]
            picked = [picked[j] for j in keep]
            train, second = train[keep], second[keep]
        result["validation"] = validate_candidates(sc, space, X[picked], train, second,
                                                   workers=workers, dask=dask)
        best = result["validation"]["chosen"]
        result["chosen_gains"] = best["gains"]
        result["chosen_label"] = best["label"]
    elif ib is not None:
        result["chosen_gains"] = result["best_training"]["gains"]
        result["chosen_label"] = "best training"
    result["best_gains"] = result.get("chosen_gains")
    result["best_cost"] = None if ib is None else float(allc[ib])
    if out is not None:
        write_json(out / "result.json", result)
    return result


DIVERSITY = 0.05  # validated candidates differ by more than this in some unit-cube coordinate
RESCORE_DIVERSITY = 0.02


def _diverse(U: np.ndarray, costs: np.ndarray, order, n: int, tol: float) -> list[int]:
    """Up to n indices in order of cost, each more than ``tol`` (max-norm in the unit cube)
    from those taken before: the best points of different basins, not near-copies of one."""
    picked: list[int] = []
    for i in order:
        if not math.isfinite(costs[i]):
            break
        if all(np.max(np.abs(U[i] - U[j])) > tol for j in picked):
            picked.append(int(i))
        if len(picked) >= n:
            break
    return picked


def validate_candidates(sc: Scenario, space, X: np.ndarray, train, rescore=None, *,
                        workers=None, dask=None) -> dict:
    """Fly candidates ``X`` (best first), the scenario's gains and the paper's row-1 gains on
    the held-out samples; statistics per candidate and the chosen (best validated) one."""
    from .montecarlo import GainSet, cvar, summarise

    t = sc.tuning
    sets = [GainSet(f"candidate {r + 1}", tuple(zip(space.names, x.tolist(), strict=True)))
            for r, x in enumerate(X)]
    if sc.controller.kind == "adaptive":  # (the paper's gains are the adaptive controller's)
        sets.append(GainSet("paper row 1", tuple(PAPER_ROW1.items()), "Table 2, row 1"))
    n = t.validation_samples if sc.uncertainty.active else 1
    st = _study(sc, n, sets, workers, dask)
    summary = summarise(st)
    rows = []
    for label, e in summary["gain_sets"].items():
        js = st.tables[label]["j"]
        r = int(label.split()[1]) - 1 if label.startswith("candidate") else None
        rows.append({
            "label": label, "gains": {k: v for k, v in e["gains"].items()},
            "training_cost": None if r is None else float(train[r]),
            "rescore_cost": None if r is None or rescore is None else float(rescore[r]),
            "mean": float(np.mean(js)), "cvar95": cvar(js),
            "success_rate": e["success_rate"], "success_interval95": e["success_interval95"],
            "diverged": e["diverged"], "settled_rate": e["settled_rate"],
            "terms": {k: float(np.mean(st.tables[label][f"index_{k}"]))
                      for k in ("track", "settle", "limits", "energy")},
            "settling_z_p95_s": e["metrics"]["settling_z_s"]["p95"],
            "worst_sample": e["metrics"]["j"]["worst_sample"]})
    key = "mean" if t.aggregate == "mean" else "cvar95"
    cands = [r for r in rows if r["label"].startswith("candidate")]
    chosen = min(cands, key=lambda r: (r[key], r["label"]))
    return {"samples": n, "stream": STREAM_VALID, "seed": sc.uncertainty.seed,
            "aggregate": key, "candidates": rows, "chosen": chosen}


def _study(sc: Scenario, n: int, sets, workers, dask):
    """run_study on the validation stream (a thin wrapper so the stream is explicit)."""
    from .montecarlo import run_study

    return run_study(sc, n, seed=sc.uncertainty.seed, gain_sets=sets, record=0,
                        workers=workers, dask=dask, stream=STREAM_VALID)


ABLATIONS = ("full", "no-adaptation", "no-observer")


def ablation(sc: Scenario, name: str) -> Scenario:
    """The scenario with adaptation or the observer switched off and their parameters removed
    from the search space ("Does adaptation earn its place?"); "full" returns it unchanged."""
    if name == "full":
        return sc
    if name not in ABLATIONS:
        raise ConfigError("ablation", name, f"must be one of {', '.join(ABLATIONS)}")
    t = sc.tuning
    drop = {"no-adaptation": ("gamma1", "adaptation.antiwindup"),
            "no-observer": ("observer.pole", "observer.model", "observer.enabled")}[name]
    keep = [i for i, p in enumerate(t.parameters) if p.partition(".")[0] not in drop
            and p not in drop]
    scales = [t.scale] * len(t.parameters) if isinstance(t.scale, str) else list(t.scale)
    sets = {"tuning.parameters": [t.parameters[i] for i in keep],
            "tuning.lower": [t.lower[i] for i in keep],
            "tuning.upper": [t.upper[i] for i in keep],
            "tuning.scale": [scales[i] for i in keep]}
    if name == "no-adaptation":
        sets["adaptation.enabled"] = False
    else:
        sets["observer.enabled"] = False
    return sc.replace(**sets)


def describe(gains: dict) -> str:
    """Readable text of a tuned point: gains with 4 digits, design choices by name."""
    from .simulate import DESIGN_CHOICES, design_choice

    parts = []
    for k, v in gains.items():
        if k in DESIGN_CHOICES:
            parts.append(f"{k} = {design_choice(k, v)}")
        elif k == "observer.pole":
            parts.append(f"observer poles = -{v:.4g}")
        else:
            parts.append(f"{k} = {v:.4g}")
    return ", ".join(parts)


