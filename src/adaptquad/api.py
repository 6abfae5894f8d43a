"""The functions of the top-level API that are not simply re-exported from a submodule.

:func:`montecarlo` flies a robustness study with gains given as plain Python values,
:func:`tune` runs whichever tuning the scenario's ``[tuning]`` section asks for (the paper's
subregion PSO, or the robust tuning with held-out validation), as ``adaptquad montecarlo`` and
``adaptquad tune`` do, and :func:`apply_gains` writes tuned gains back into a scenario. All
three are re-exported at the top level (``adaptquad.tune``, ...).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .scenario import Scenario

__all__ = ["montecarlo", "tune", "apply_gains"]


def _gain_sets(gains) -> list:
    from .montecarlo import GainSet, _check_gains, load_gain_set

    if gains is None:
        return []
    if isinstance(gains, str | Path | GainSet):
        gains = [gains]
    if isinstance(gains, Mapping):
        items = list(gains.items())
    elif isinstance(gains, list | tuple):
        items = [(None, g) for g in gains]
    else:
        raise ConfigError("gains", type(gains).__name__, "must be a dict label -> gains, or a "
                          "list of result.json / TOML paths or GainSets")
    out = []
    for label, g in items:
        if isinstance(g, GainSet):
            out.append(g if label is None else GainSet(str(label), g.gains, g.source))
        elif isinstance(g, str | Path):
            out.append(load_gain_set(g, None if label is None else str(label)))
        elif isinstance(g, Mapping) and label is not None:
            out.append(GainSet(str(label), _check_gains(f"gains[{label!r}]", dict(g)),
                               source="python"))
        else:
            raise ConfigError("gains", g, "each entry must be a dict of gains (under a label), "
                              "a result.json / TOML path, or a GainSet")
    return out


def montecarlo(sc: Scenario, n_samples: int = 1000, *, gains=None, seed: int | None = None,
               include_scenario: bool = True, record: int = 200, workers: int | None = None,
               dask: str | None = None, out_dir: str | Path | None = None,
               progress: Callable[[int, int], None] | None = None):
    """Fly a Monte-Carlo robustness study: ``n_samples`` draws of the scenario's uncertainty.

    Every gain set flies the same samples (common random numbers): sample ``i`` is the same
    flight whatever ``n_samples``, the chunking or the workers, and
    ``simulate(sc, sample=i)`` replays it with its trajectory recorded. The same study as
    ``adaptquad montecarlo``; :func:`adaptquad.montecarlo.write_study` writes its files.

    Parameters
    ----------
    sc : Scenario
        Its ``[uncertainty]`` section draws the true plant (mass, inertias, rotor constants as
        factors), the initial state and the disturbance's amplitude and phase; an empty
        section gives ``n_samples`` identical flights.
    n_samples : int, default 1000
        Samples ``0 .. n_samples - 1`` (at most 1,000,000).
    gains : dict or list, optional
        Gain sets flown beside the scenario's own gains: a dict ``label -> gains``, where
        ``gains`` is a dict of gain values (``{"lambda": 0.8, "gamma1": 0.3}``; a list of 4
        gives one value per output z, phi, theta, psi), the path of a ``tune`` result.json or
        of a TOML file of gains; or a list of such paths.
    seed : int, optional
        Sampling seed; default ``sc.uncertainty.seed``.
    include_scenario : bool, default True
        Fly the scenario's own gains too, labelled ``"scenario"``.
    record : int, default 200
        The first ``record`` samples keep their outputs (about 400 points each) for
        :func:`adaptquad.plots.plot_envelopes`.
    workers : int, optional
        Worker processes (default: this process, the kernel on every core).
    dask : str, optional
        A Dask scheduler address instead of local workers.
    out_dir : path, optional
        Checkpoint folder: finished chunks are reused when the study is run again.
    progress : callable, optional
        ``progress(done, total)`` after each chunk of flights.

    Returns
    -------
    Study
        ``study.tables[label][metric]`` holds one value per sample (``"j"``, ``"success"``,
        ``"settling_z"`` in s, ``"rms_phi"`` in rad, ...); :func:`adaptquad.summarise` gives
        success rates with 95 % intervals, means, CVaR95 and the worst samples.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3-uncertain")
    >>> study = aq.montecarlo(sc, 16, gains={"slow": {"lambda": 0.4}}, record=0)
    >>> sorted(study.tables)
    ['scenario', 'slow']
    >>> study.tables["slow"]["j"].shape
    (16,)
    >>> summary = aq.summarise(study)
    >>> 0.0 <= summary["gain_sets"]["slow"]["success_rate"] <= 1.0
    True
    """
    from .montecarlo import run_study

    return run_study(sc, n_samples, seed=seed, gain_sets=_gain_sets(gains),
                     include_scenario=include_scenario, record=record, workers=workers,
                     dask=dask, out_dir=out_dir, progress=progress)


def tune(sc: Scenario, out_dir: str | Path | None = None, *, workers: int | None = None,
         dask: str | None = None, progress: Callable[[int, int], None] | None = None,
         force: bool = False) -> dict[str, Any]:
    """Tune the scenario's gains as its ``[tuning]`` section says; return ``result.json``.

    Two tunings, chosen by the section (as ``adaptquad tune`` chooses):

    * the paper's (``tuning.method = "paper-pso"`` with ``tuning.scale = "linear"``, as in
      ``sim3``): the PSO of eqs. 32-39 over ``tuning.subregions ** d`` subregions of the
      box (Remark 2), each candidate scored by one flight on the scenario's index
      (eqs. 26-31);
    * the robust tuning (any other method or scale, as in ``sim3-uncertain``):
      ``tuning.method`` (``de``, ``cmaes``, ``spso``, ``random``,
      ``paper-pso``) over the search space, each candidate scored on ``tuning.samples``
      uncertain flights, the best re-scored and validated on ``tuning.validation_samples``
      held-out flights beside the paper's Table 2 row-1 gains (:mod:`adaptquad.robust`).

    Seeded (``tuning.seed``): the result is the same for any number of workers and executor.

    Parameters
    ----------
    sc : Scenario
        The scenario whose gains are tuned (``tuning.parameters``, ``tuning.lower`` /
        ``tuning.upper`` or ``tuning.box``, ``tuning.budget`` in flights, ...; see the
        scenario schema).
    out_dir : path, optional
        Folder for checkpoints, ``result.json`` and ``tuned.toml`` (the scenario with the
        chosen gains in its fields, :func:`apply_gains`; not written when a gain is 0, which
        a scenario file cannot hold); a run with the same spec resumes from it. ``None``
        keeps everything in memory.
    workers : int, optional
        Worker processes (default: this process, the kernel on every core).
    dask : str, optional
        A Dask scheduler address instead of local workers.
    progress : callable, optional
        ``progress(done, total)``: subregions (paper's tuning) or flights (robust tuning).
    force : bool, default False
        Replace a tuning of another spec found in ``out_dir`` instead of refusing it.

    Returns
    -------
    dict
        The content of ``result.json``. Both tunings give ``"best_gains"`` (gain name ->
        value, e.g. ``{"lambda": 0.82, "gamma1": 0.32, "k_d": 0.57}``) and ``"best_cost"``
        (the index, dimensionless). For the paper's tuning ``best_cost`` is the cost of
        ``best_gains``. The robust tuning's ``best_gains`` equals ``"chosen_gains"``, the best
        *validated* candidate, while ``best_cost`` is the best *training* cost of the search
        (of ``result["best_training"]["gains"]``, which may be another point); the chosen
        candidate's validated cost is ``result["validation"]["chosen"]``. It adds
        ``"validation"`` (per candidate: mean, CVaR95, success rate, each term) and
        ``"history"``.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 2.0,
    ...     "tuning.subregions": 1, "tuning.particles": 4, "tuning.iterations": 2})
    >>> res = aq.tune(sc)
    >>> sorted(res["best_gains"])
    ['gamma1', 'k_d', 'lambda']
    >>> res["n_evaluations"]  # 4 particles x (1 + 2 iterations)
    12
    """
    if sc.tuning.robust:
        from .robust import tune_robust

        res = tune_robust(sc, out_dir, workers=workers, dask=dask, progress=progress,
                          force=force)
    else:
        from .objective import tune_scenario

        res = tune_scenario(sc, out_dir, workers=workers, dask=dask, progress=progress,
                            force=force).to_json_dict()
    if out_dir is not None:
        try:
            write_tuned(Path(out_dir), sc, res["best_gains"])
        except ConfigError as exc:  # a gain of 0 (a linear box from 0): result.json stays
            import warnings

            from .errors import AdaptquadWarning

            warnings.warn(f"no tuned.toml: {exc}", AdaptquadWarning, stacklevel=2)
    return res


def write_tuned(out_dir: Path, sc: Scenario, gains: Mapping[str, float]) -> Path:
    """Write ``out_dir/tuned.toml``: ``sc`` with ``gains`` in its fields (:func:`apply_gains`).

    Raises ConfigError, before writing anything, when a scenario file cannot hold the gains
    (a gain of 0)."""
    from .results import write_text
    from .scenario import scenario_to_dict, to_toml

    text = to_toml(scenario_to_dict(apply_gains(sc, gains)))
    path = Path(out_dir) / "tuned.toml"
    write_text(path, text)
    return path


def apply_gains(sc: Scenario, gains: Mapping[str, float]) -> Scenario:
    """The scenario with tuned gains (and design choices) written into its fields.

    The inverse of a tuning's search space: ``result["chosen_gains"]`` of :func:`tune` (or
    ``best_gains``) becomes a scenario whose flight is the validated one, ready to be saved as
    a scenario file (``adaptquad tune`` writes it as ``tuned.toml``) or flown again.

    Parameters
    ----------
    sc : Scenario
        The tuned scenario.
    gains : dict
        Gain name -> value, names as in ``tuning.parameters``: the controller's gains
        (``lambda``, ``gamma1``, ``k_d``, ``gamma2`` for the adaptive controller, eqs. 9-25;
        ``kp`` ... for the baselines) for all four outputs, or one output's (``gamma1.phi``);
        and the design parameters ``observer.pole`` (p > 0: both error poles of each
        exosystem block at -p, rad/s), ``observer.model``, ``adaptation.antiwindup``,
        ``rotors.priority`` and ``observer.enabled`` as the search codes them (a number in
        [0, 1] picking a choice) or as the choice itself (``"estimate"``, ``"on"``, ...).

    Returns
    -------
    Scenario
        A validated copy; its ``[gains]`` (or the baseline's own section), ``[observer]``,
        ``[adaptation]`` and ``[rotors]`` hold the values.

    Raises
    ------
    ConfigError
        A gain the scenario's controller does not have, or a value a scenario file refuses
        (gains must be > 0: a tuning box whose wall is 0 can return one that only
        ``simulate(sc, gains=...)`` flies).

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3-uncertain")
    >>> tuned = aq.apply_gains(sc, {"lambda": 5.2, "k_d": 2.4, "gamma1.z": 0.05,
    ...                             "observer.enabled": 0.2})
    >>> tuned.gains.lambda_, tuned.gains.gamma1
    ((5.2, 5.2, 5.2, 5.2), (0.05, 0.3193, 0.3193, 0.3193))
    >>> tuned.observer.enabled
    False
    """
    return sc.replace(**gain_overrides(sc, gains))


def gain_overrides(sc: Scenario, gains: Mapping[str, float]) -> dict[str, Any]:
    """The dotted field overrides (``Scenario.replace``, ``--set``) that :func:`apply_gains`
    applies: e.g. ``{"gains.lambda": [5.2] * 4, "observer.enabled": False}``."""
    from .scenario import DESIGN_NAMES, OUTPUTS
    from .simulate import check_gain_names, design_choice

    gains = dict(gains)
    check_gain_names(sc, list(gains), "gains")
    section = "gains" if sc.controller.kind == "adaptive" else sc.controller.kind
    current = sc.controller_gains()
    overrides: dict[str, Any] = {}
    for name, v in gains.items():
        if name in DESIGN_NAMES:
            if name == "observer.pole":
                overrides["observer.poles"] = [-float(v), -float(v)]
                continue
            choice = v if isinstance(v, str) else design_choice(name, v)
            overrides[name] = (choice == "on") if name == "observer.enabled" else choice
            continue
        base, _, out = name.partition(".")
        key = f"{section}.{base}"
        vec = list(overrides.get(key, current[base]))
        if out:
            vec[OUTPUTS.index(out)] = float(v)
        else:
            vec = [float(v)] * 4
        overrides[key] = vec
    return overrides
