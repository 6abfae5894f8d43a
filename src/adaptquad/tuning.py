"""Subregion PSO search of the controller gains (Remark 2, section 4.3), resumable.

Remark 2 of the paper: the feasible box is divided into equal subregions, the PSO of section
3.2 searches each independently, and the best of the subregion bests is the global optimum.
In section 4.3 the box ``[0, 500]^3`` of ``(Lambda, Gamma_1, K_D)`` is split into
``5^3 = 125`` subregions, each searched with 8 particles and 100 iterations (808 evaluations).

Paper symbol -> code name: ``Lambda, Gamma_1, K_D`` -> ``spec.names`` (e.g.
``["lambda", "gamma1", "k_d"]``); feasible region -> ``spec.lower``, ``spec.upper``; number of
divisions per axis (5 in the paper) -> ``spec.k``; ``J`` -> the objective.

Objective
    Any picklable callable ``objective(X, pbest) -> costs`` with ``X`` of shape ``(m, dim)``
    (the particles of one or more swarms), ``pbest`` of shape ``(m,)`` (each row's particle's
    current personal-best cost, ``inf`` on the initial evaluation) and ``m`` costs returned. It
    may stop a row early and return any value ``>= pbest`` for it (that never becomes a best).
    Each row's cost must depend on that row only (per-row pure).

Determinism
    Subregion ``i`` (order of :func:`split_box`) gets child ``i`` of
    ``SeedSequence(spec.seed).spawn(n_subregions)``, whatever the executor, worker count,
    ``chunk_size`` or resume. A task is a chunk of subregions whose swarms advance in lockstep
    (one objective call per iteration for the whole chunk); as every swarm has its own
    generator and the objective is per-row pure, results are identical bit for bit.

Output folder (``out_dir``)
    ``spec.json`` (written first), ``subregions/NNNN.json`` + ``subregions/NNNN.npz`` (one
    per finished subregion, each written atomically: temporary file then ``os.replace``; the
    ``.npz`` holds ``positions`` (iters+1, n, dim) and ``costs`` (iters+1, n); the ``.json`` is
    written last and marks the subregion finished) and ``result.json`` at the end, inside the
    output-folder protocol of :mod:`adaptquad.outdir` (manifest, lock). Calling
    :func:`run_tuning` again on the folder with the same spec loads the finished subregions and
    runs only the others. ``chunk_size`` is not part of the spec's identity (it does not change
    results). Both files of a subregion carry ``spec_sha256``, the hash of the spec's identity;
    on load a subregion is used only if both hashes match and its record agrees with its own
    arrays (shapes, box, history = running minimum of the costs, best cost and position);
    otherwise it is reported (one warning line) and recomputed.

JSON and non-finite numbers
    JSON has no inf/nan: non-finite floats (e.g. the best cost of a subregion where every
    flight failed) are written as null (:func:`adaptquad.fileio.json_safe`, the convention of
    every JSON file adaptquad writes) and read back as +inf, the only non-finite cost a
    checkpoint may hold; checkpoints of older versions with the strings ``"inf"``... are still
    read. Finite floats round-trip exactly.

Constants
    ``PAPER_NAMES = ("lambda", "gamma1", "k_d")``: the gains the paper searches, (Lambda,
    Gamma_1, K_D), the names of :meth:`TuningSpec.paper`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .errors import AdaptquadWarning, ConfigError, ResultExistsError
from .fileio import json_number, write_atomic, write_json
from .parallel import Executor, SerialExecutor
from .pso import ParticleSwarm, PSOResult, _check_int, _check_real, check_box

__all__ = [
    "PAPER_NAMES",
    "TuningSpec",
    "SubregionResult",
    "TuningResult",
    "split_box",
    "run_tuning",
    "run_chunk",
    "load_tuning",
    "json_float",
]

#: Names of the gains searched in the paper: (Lambda, Gamma_1, K_D).
PAPER_NAMES = ("lambda", "gamma1", "k_d")

Objective = Callable[[np.ndarray, np.ndarray], Any]


# --------------------------------------------------------------------------- JSON helpers
def json_float(v: Any) -> float:
    """Read a cost written by this module's JSON files (module docstring).

    Parameters
    ----------
    v : float, int, str or None
        A number; None (JSON null) for +inf (a subregion where every flight failed); or one of
        the legacy strings ``"inf"``, ``"-inf"``, ``"nan"`` of older checkpoints.

    Returns
    -------
    float
        The cost.

    Raises
    ------
    ValueError
        For anything else (TypeError for a value of another type).

    Examples
    --------
    >>> from adaptquad.tuning import json_float
    >>> json_float(1.5), json_float(None), json_float("inf")
    (1.5, inf, inf)
    """
    return json_number(v, null=math.inf)


# --------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class TuningSpec:
    """What the subregion PSO searches and how: everything that determines its results.

    The box is split into ``k ** dim`` equal subregions (Remark 2, :func:`split_box`), each
    searched by the PSO of eqs. 32-39 (:class:`~adaptquad.pso.ParticleSwarm`) with the
    settings below. Validated on construction (values are normalised: tuples of floats,
    ints); :func:`adaptquad.objective.tuning_spec` builds the spec of a scenario's
    ``[tuning]``.

    Parameters
    ----------
    names : sequence of str
        Names of the searched parameters, e.g. ``("lambda", "gamma1", "k_d")`` (distinct).
    lower, upper : sequence of float
        The feasible box, one bound per name (``[0, 500]^3`` in the paper), finite,
        ``lower < upper``.
    k : int, default 5
        Divisions per axis (>= 1); ``k**dim`` subregions (5 -> 125 in the paper).
    n_particles : int, default 8
        Particles per subregion's swarm.
    max_iter : int, default 100
        PSO iterations after the initial evaluation (>= 0).
    w0, alpha, xi1, xi2 : float, default 1.0, 0.99, 2.0, 2.0
        The inertia weight w(0), its damping ratio and the personal and global learning
        coefficients (eq. 38; section 4.3 defaults).
    seed : int, default 0
        Root of the ``SeedSequence`` spawned once per subregion.
    chunk_size : int, default 1
        Subregions advanced together in one task (does not change results).
    metadata : dict, optional
        JSON-serialisable description of the objective (scenario, weights, ...). It is part of
        the identity checked on resume, so a folder is never resumed with another objective
        that declares different metadata.

    Attributes
    ----------
    names : tuple of str
        As above.
    lower, upper : tuple of float
        As above.
    k, n_particles, max_iter, seed, chunk_size : int
        As above.
    w0, alpha, xi1, xi2 : float
        As above.
    metadata : dict
        As above (a JSON round-tripped copy).
    dim : int
        The number of searched parameters (property).
    n_subregions : int
        ``k ** dim`` (property).
    evaluations_per_subregion : int
        ``n_particles * (max_iter + 1)`` (property).

    Raises
    ------
    ConfigError
        Naming ``tuning.<field>`` for a value out of range (e.g. ``tuning.box`` for an empty
        box, ``tuning.k`` for k < 1, ``tuning.metadata`` for metadata that is not JSON).

    Examples
    --------
    >>> from adaptquad.tuning import TuningSpec
    >>> paper = TuningSpec.paper()  # section 4.3
    >>> paper.names, paper.n_subregions, paper.evaluations_per_subregion
    (('lambda', 'gamma1', 'k_d'), 125, 808)
    >>> spec = TuningSpec(names=["a", "b"], lower=[-1, -1], upper=[1, 1], k=2,
    ...                   n_particles=4, max_iter=10, seed=1)
    >>> spec.lower, spec.dim, spec.n_subregions
    ((-1.0, -1.0), 2, 4)
    >>> TuningSpec.from_json_dict(spec.to_json_dict()) == spec
    True
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    k: int = 5
    n_particles: int = 8
    max_iter: int = 100
    w0: float = 1.0
    alpha: float = 0.99
    xi1: float = 2.0
    xi2: float = 2.0
    seed: int = 0
    chunk_size: int = 1
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = self.names
        if isinstance(names, str) or not all(isinstance(n, str) and n for n in names):
            raise ConfigError("tuning.names", names, "must be a list of non-empty strings")
        names = tuple(names)
        if len(set(names)) != len(names):
            raise ConfigError("tuning.names", list(names), "must be distinct")
        lo, hi = check_box(self.lower, self.upper, "tuning.box")
        if lo.size != len(names):
            raise ConfigError(
                "tuning.box", (lo.tolist(), hi.tolist()), f"must have {len(names)} dimensions"
            )
        set_ = object.__setattr__
        set_(self, "names", names)
        set_(self, "lower", tuple(float(v) for v in lo))
        set_(self, "upper", tuple(float(v) for v in hi))
        set_(self, "k", _check_int("tuning.k", self.k, 1))
        set_(self, "n_particles", _check_int("tuning.n_particles", self.n_particles, 1))
        set_(self, "max_iter", _check_int("tuning.max_iter", self.max_iter, 0))
        set_(self, "w0", _check_real("tuning.w0", self.w0))
        set_(self, "alpha", _check_real("tuning.alpha", self.alpha))
        set_(self, "xi1", _check_real("tuning.xi1", self.xi1, minimum=0.0))
        set_(self, "xi2", _check_real("tuning.xi2", self.xi2, minimum=0.0))
        set_(self, "seed", _check_int("tuning.seed", self.seed, 0))
        set_(self, "chunk_size", _check_int("tuning.chunk_size", self.chunk_size, 1))
        if not isinstance(self.metadata, dict):
            raise ConfigError("tuning.metadata", self.metadata, "must be a dict")
        try:
            meta = json.loads(json.dumps(self.metadata, allow_nan=False))
        except (TypeError, ValueError):
            raise ConfigError(
                "tuning.metadata", self.metadata, "must be JSON-serialisable"
            ) from None
        set_(self, "metadata", meta)

    @classmethod
    def paper(cls, **overrides: Any) -> TuningSpec:
        """Section 4.3: ``[0, 500]^3`` of (Lambda, Gamma_1, K_D), 125 subregions, 8 x 100."""
        kw: dict[str, Any] = dict(names=PAPER_NAMES, lower=(0.0,) * 3, upper=(500.0,) * 3, k=5)
        kw.update(overrides)
        return cls(**kw)

    @property
    def dim(self) -> int:
        """The number of searched parameters."""
        return len(self.names)

    @property
    def n_subregions(self) -> int:
        """``k ** dim``, the number of subregions."""
        return self.k**self.dim

    @property
    def evaluations_per_subregion(self) -> int:
        """``n_particles * (max_iter + 1)``, the objective's rows per subregion."""
        return self.n_particles * (self.max_iter + 1)

    def to_json_dict(self) -> dict[str, Any]:
        """Every field as JSON-ready values (that of ``spec.json``)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["names"] = list(self.names)
        d["lower"] = list(self.lower)
        d["upper"] = list(self.upper)
        return d

    @classmethod
    def from_json_dict(cls, d: dict[str, Any]) -> TuningSpec:
        """Inverse of :meth:`to_json_dict` (ConfigError naming ``tuning`` for unknown keys)."""
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ConfigError("tuning", sorted(unknown), f"unknown keys; allowed: {sorted(known)}")
        return cls(**d)

    def identity(self) -> dict[str, Any]:
        """The fields that determine the results (all but ``chunk_size``)."""
        d = self.to_json_dict()
        del d["chunk_size"]
        return d

    def identity_sha256(self) -> str:
        """SHA-256 of :meth:`identity` (canonical JSON); every checkpoint file carries it."""
        text = json.dumps(self.identity(), sort_keys=True, separators=(",", ":"),
                          allow_nan=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def subregions(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The subregions' boxes ``(lo, hi)``, in the order of :func:`split_box`."""
        return split_box(self.lower, self.upper, self.k)

    def seeds(self) -> list[np.random.SeedSequence]:
        """One child ``SeedSequence`` per subregion, spawned from ``seed``."""
        return np.random.SeedSequence(self.seed).spawn(self.n_subregions)


def split_box(lower: Any, upper: Any, k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split a box into ``k`` equal parts per axis: ``k**dim`` subregions ``(lo, hi)``.

    Order: C order over the axes (axis 0 slowest), i.e. subregion number
    ``i = sum_a idx_a * k**(dim-1-a)`` has, on axis ``a``, the cell ``idx_a`` whose edges are
    ``lower + (upper - lower) * idx_a / k`` and ``... * (idx_a + 1) / k``. Adjacent cells share
    the exact same float edge, and the outer edges are exactly ``lower`` and ``upper``
    (Remark 2 of the paper: 5 parts per axis of ``[0, 500]^3``).

    Parameters
    ----------
    lower, upper : array_like, shape (dim,)
        The box.
    k : int
        Parts per axis (>= 1).

    Returns
    -------
    list of tuple of (numpy.ndarray, numpy.ndarray)
        ``k**dim`` pairs ``(lo, hi)``, each of shape (dim,).

    Raises
    ------
    ConfigError
        ``tuning.k`` unless ``k`` is an integer >= 1, ``tuning.box`` unless the box is finite
        with ``lower < upper``.

    Examples
    --------
    >>> from adaptquad.tuning import split_box
    >>> boxes = split_box([0, 0], [500, 500], 2)
    >>> [(lo.tolist(), hi.tolist()) for lo, hi in boxes]  # doctest: +NORMALIZE_WHITESPACE
    [([0.0, 0.0], [250.0, 250.0]), ([0.0, 250.0], [250.0, 500.0]),
     ([250.0, 0.0], [500.0, 250.0]), ([250.0, 250.0], [500.0, 500.0])]
    """
    k = _check_int("tuning.k", k, 1)
    lo, hi = check_box(lower, upper, "tuning.box")
    steps = np.arange(k + 1) / k
    edges = lo[None, :] + (hi - lo)[None, :] * steps[:, None]  # (k+1, dim)
    edges[0], edges[-1] = lo, hi
    out = []
    for idx in np.ndindex(*([k] * lo.size)):
        ii = np.array(idx)
        axes = np.arange(lo.size)
        out.append((edges[ii, axes].copy(), edges[ii + 1, axes].copy()))
    return out


# --------------------------------------------------------------------------- results
@dataclass
class SubregionResult:
    """The best point of one subregion, with the full PSO history.

    Parameters
    ----------
    index : int
        The subregion's number (order of :func:`split_box`).
    names : tuple of str
        The searched parameters' names.
    lower, upper : numpy.ndarray, shape (dim,)
        The subregion's box.
    pso : PSOResult
        The subregion's PSO run (best point, cost, the whole history).

    Attributes
    ----------
    index : int
        As above.
    names : tuple of str
        As above.
    lower, upper : numpy.ndarray
        As above.
    pso : PSOResult
        As above.
    best_position : numpy.ndarray, shape (dim,)
        The subregion's best point (property).
    best_cost : float
        Its cost (inf if every evaluation failed; property).
    best_gains : dict of str to float
        The best point by name (property).
    n_evaluations : int
        The objective's rows evaluated (property).
    history : numpy.ndarray, shape (max_iter + 1,)
        Best cost after the initial evaluation and after each iteration (property).
    bounds : list of list of float
        ``[[lo, hi], ...]`` per parameter (property).

    Examples
    --------
    >>> from adaptquad.tuning import TuningSpec, run_tuning
    >>> spec = TuningSpec(names=["a", "b"], lower=[-1, -1], upper=[1, 1], k=2,
    ...                   n_particles=4, max_iter=10, seed=1)
    >>> sub = run_tuning(spec, lambda X, pbest: ((X - 0.3) ** 2).sum(axis=1)).subregions[0]
    >>> sub.index, sub.bounds, sub.n_evaluations, sub.history.shape
    (0, [[-1.0, 0.0], [-1.0, 0.0]], 44, (11,))
    >>> sub.best_gains, round(sub.best_cost, 6)  # the corner nearest (0.3, 0.3)
    ({'a': 0.0, 'b': 0.0}, 0.18)
    """

    index: int
    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    pso: PSOResult

    @property
    def best_position(self) -> np.ndarray:
        """The subregion's best point, shape (dim,)."""
        return self.pso.x

    @property
    def best_cost(self) -> float:
        """The best point's cost (inf if every evaluation failed)."""
        return float(self.pso.fun)

    @property
    def n_evaluations(self) -> int:
        """The objective's rows evaluated in this subregion."""
        return int(self.pso.nfev)

    @property
    def history(self) -> np.ndarray:
        """Best cost after the initial evaluation and after each iteration."""
        return self.pso.history_best_cost

    @property
    def best_gains(self) -> dict[str, float]:
        """The best point as name -> value."""
        return {n: float(v) for n, v in zip(self.names, self.pso.x, strict=True)}

    @property
    def bounds(self) -> list[list[float]]:
        """The subregion's box as ``[[lo, hi], ...]``, one pair per parameter."""
        return [[float(a), float(b)] for a, b in zip(self.lower, self.upper, strict=True)]

    def to_json_dict(self, *, full: bool = True) -> dict[str, Any]:
        """JSON-ready record (``full``: that of ``subregions/NNNN.json``; else the entry in
        ``result.json``)."""
        d: dict[str, Any] = {
            "index": self.index,
            "bounds": self.bounds,
            "best_gains": self.best_gains,
            "best_position": [float(v) for v in self.pso.x],
            "best_cost": self.best_cost,
            "n_evaluations": self.n_evaluations,
            "history": [float(v) for v in self.history],
        }
        if full:
            d["nit"] = int(self.pso.nit)
            d["message"] = self.pso.message
            d["names"] = list(self.names)
            d["history_file"] = f"{self.index:04d}.npz"
        return d


@dataclass
class TuningResult:
    """The global best over the subregions (Remark 2) and every subregion's record.

    The best is the subregion best of lowest cost (ties: the lowest index).

    Parameters
    ----------
    best_gains : dict of str to float
        The global best point by name.
    best_position : numpy.ndarray, shape (dim,)
        The same point as an array.
    best_cost : float
        Its cost (the objective's value, e.g. J of eq. 31).
    best_subregion : int
        The subregion it was found in.
    n_evaluations : int
        The objective's rows over all subregions (``n_subregions * n_particles * (max_iter +
        1)``).
    seed : int
        ``spec.seed``.
    spec : TuningSpec
        The spec searched.
    subregions : list of SubregionResult
        Every subregion's result, by index.

    Attributes
    ----------
    best_gains : dict of str to float
        As above.
    best_position : numpy.ndarray
        As above.
    best_cost : float
        As above.
    best_subregion, n_evaluations, seed : int
        As above.
    spec : TuningSpec
        As above.
    subregions : list of SubregionResult
        As above.

    Examples
    --------
    >>> from adaptquad.tuning import TuningSpec, run_tuning
    >>> spec = TuningSpec(names=["a", "b"], lower=[-1, -1], upper=[1, 1], k=2,
    ...                   n_particles=4, max_iter=10, seed=1)
    >>> result = run_tuning(spec, lambda X, pbest: ((X - 0.3) ** 2).sum(axis=1))
    >>> result.best_subregion, result.n_evaluations, len(result.subregions)
    (3, 176, 4)
    >>> sorted(result.to_json_dict())[:4]
    ['best_cost', 'best_gains', 'best_position', 'best_subregion']
    """

    best_gains: dict[str, float]
    best_position: np.ndarray
    best_cost: float
    best_subregion: int
    n_evaluations: int
    seed: int
    spec: TuningSpec
    subregions: list[SubregionResult]

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-ready dict (that of ``result.json``).

        The spec is stored without ``chunk_size``, an execution setting like the executor, so
        the content does not depend on how the run was executed.
        """
        return {
            "best_gains": dict(self.best_gains),
            "best_position": [float(v) for v in self.best_position],
            "best_cost": self.best_cost,
            "best_subregion": self.best_subregion,
            "n_evaluations": self.n_evaluations,
            "seed": self.seed,
            "spec": self.spec.identity(),
            "spec_sha256": self.spec.identity_sha256(),
            "subregions": [s.to_json_dict(full=False) for s in self.subregions],
        }


def _combine(spec: TuningSpec, subs: list[SubregionResult]) -> TuningResult:
    subs = sorted(subs, key=lambda s: s.index)
    costs = np.array([s.best_cost for s in subs])
    costs[~np.isfinite(costs)] = np.inf
    best = int(np.argmin(costs))  # first (lowest index) on ties
    b = subs[best]
    return TuningResult(
        best_gains=b.best_gains,
        best_position=b.best_position.copy(),
        best_cost=b.best_cost,
        best_subregion=b.index,
        n_evaluations=sum(s.n_evaluations for s in subs),
        seed=spec.seed,
        spec=spec,
        subregions=subs,
    )


# --------------------------------------------------------------------------- the task
@np.errstate(all="ignore")  # costs that overflow are non-finite, which the swarm treats as inf
def run_chunk(task: tuple[TuningSpec, Objective, list[int]]) -> list[SubregionResult]:
    """Search the subregions ``indices`` of ``spec`` in lockstep (one task of the executor).

    Every iteration the chunk's swarms' ``ask()`` are stacked into one matrix, the objective is
    called once on it, and the costs are split back and told to each swarm. Subregion ``i``'s
    swarm draws from ``spec.seeds()[i]``, so its result does not depend on the chunk.

    Parameters
    ----------
    task : tuple of (TuningSpec, callable, list of int)
        ``(spec, objective, indices)``: the spec, the objective ``objective(X, pbest) ->
        costs`` (module docstring) and the subregions to search.

    Returns
    -------
    list of SubregionResult
        One per index, in the order of ``indices``.

    Raises
    ------
    ConfigError
        Naming ``objective`` when it does not return one cost per row.

    Examples
    --------
    >>> from adaptquad.tuning import TuningSpec, run_chunk
    >>> spec = TuningSpec(names=["a", "b"], lower=[-1, -1], upper=[1, 1], k=2,
    ...                   n_particles=4, max_iter=10, seed=1)
    >>> subs = run_chunk((spec, lambda X, pbest: ((X - 0.3) ** 2).sum(axis=1), [1, 3]))
    >>> [s.index for s in subs], [round(s.best_cost, 2) for s in subs]
    ([1, 3], [0.09, 0.0])
    """
    spec, objective, indices = task
    boxes = spec.subregions()
    seeds = spec.seeds()
    settings = dict(
        n_particles=spec.n_particles, w0=spec.w0, alpha=spec.alpha, xi1=spec.xi1, xi2=spec.xi2
    )
    swarms = [ParticleSwarm(*boxes[i], rng=seeds[i], **settings) for i in indices]
    n = spec.n_particles
    for _ in range(spec.max_iter + 1):  # initial evaluation, then max(t) iterations
        X = np.concatenate([s.ask() for s in swarms])
        pbest = np.concatenate([s.personal_best_cost for s in swarms])
        costs = np.asarray(objective(X, pbest), dtype=float)
        if costs.shape != (X.shape[0],):
            raise ConfigError(
                "objective", costs.shape, f"must return one cost per row, shape ({X.shape[0]},)"
            )
        for j, s in enumerate(swarms):
            s.tell(costs[j * n : (j + 1) * n])
    msg = "Maximum number of iterations reached."
    return [
        SubregionResult(i, spec.names, boxes[i][0], boxes[i][1], s.result(msg))
        for i, s in zip(indices, swarms, strict=True)
    ]


# --------------------------------------------------------------------------- storage
def _sub_paths(out_dir: Path, i: int) -> tuple[Path, Path]:
    d = out_dir / "subregions"
    return d / f"{i:04d}.json", d / f"{i:04d}.npz"


def _save_subregion(out_dir: Path, r: SubregionResult, spec_sha256: str = "") -> None:
    jpath, npath = _sub_paths(out_dir, r.index)

    def write_npz(fh: Any) -> None:
        np.savez(fh, positions=r.pso.history_positions, costs=r.pso.history_costs,
                 spec_sha256=np.array(spec_sha256))

    write_atomic(npath, write_npz, mode="wb")
    d = r.to_json_dict()
    d["spec_sha256"] = spec_sha256
    write_json(jpath, d)  # last: marks the subregion finished


def _load_subregion(out_dir: Path, spec: TuningSpec, i: int) -> SubregionResult | None:
    """A finished subregion from disk, or None if absent, incomplete or not trustworthy."""
    return _check_subregion(out_dir, spec, i)[0]




def _check_subregion(out_dir: Path, spec: TuningSpec, i: int
                     ) -> tuple[SubregionResult | None, str | None]:
    """``(result, None)`` for a trustworthy checkpoint, ``(None, None)`` if there is none
    (never run, or killed between its two writes), ``(None, reason)`` if it is corrupt or
    belongs to another spec. Nothing in the files is trusted that is not checked: the spec
    identity of both files, every key and type, the shapes, the box, and the bests and the
    history against the stored costs."""
    from .fileio import read_json

    jpath, npath = _sub_paths(out_dir, i)
    if not jpath.exists():
        return None, None
    if not npath.exists():
        return None, f"{npath.name} is missing"
    try:
        d = read_json(jpath, jpath.name, limit=64 << 20)
    except ConfigError as exc:
        return None, exc.allowed
    if not isinstance(d, dict):
        return None, f"{jpath.name} is not a JSON object"
    sid = spec.identity_sha256()
    if "spec_sha256" not in d:
        return None, f"{jpath.name} carries no spec identity (written by an older adaptquad)"
    if d["spec_sha256"] != sid:
        return None, f"{jpath.name} belongs to another tuning spec"
    try:
        with open(npath, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            positions, costs = z["positions"], z["costs"]
            zid = str(z["spec_sha256"]) if "spec_sha256" in z.files else None
    except Exception as exc:  # a damaged .npz raises BadZipFile, EOFError, zlib.error, ...
        return None, f"{npath.name} cannot be read ({type(exc).__name__})"
    if zid != sid:
        return None, f"{npath.name} belongs to another tuning spec"
    lo, hi = split_box(spec.lower, spec.upper, spec.k)[i]
    expected = [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]
    shape = (spec.max_iter + 1, spec.n_particles)
    if (positions.dtype != np.float64 or costs.dtype != np.float64
            or positions.shape != (*shape, spec.dim) or costs.shape != shape):
        return None, f"{npath.name} has arrays of the wrong shape or type"
    if not (np.all(np.isfinite(positions)) and np.all(positions >= lo)
            and np.all(positions <= hi)) or np.any(np.isnan(costs)) \
            or np.any(costs == -np.inf):
        return None, f"{npath.name} holds positions outside the subregion or invalid costs"
    try:
        for key in ("index", "bounds", "best_position", "best_cost", "n_evaluations",
                    "history", "nit", "names"):
            if key not in d:
                return None, f"{jpath.name} lacks {key!r}"
        if type(d["index"]) is not int or d["index"] != i:
            return None, f"{jpath.name} holds another index"
        if d["bounds"] != expected or d["names"] != list(spec.names):
            return None, f"{jpath.name} holds other bounds or names"
        pos = d["best_position"]
        if not isinstance(pos, list) or len(pos) != spec.dim:
            return None, f"{jpath.name} best_position is not a list of {spec.dim} numbers"
        best_x = np.array([json_number(v, null=None) for v in pos])
        best = json_float(d["best_cost"])
        if not isinstance(d["history"], list):
            return None, f"{jpath.name} history is not a list"
        history = np.array([json_float(v) for v in d["history"]])
        for key, want in (("nit", spec.max_iter),
                          ("n_evaluations", spec.n_particles * (spec.max_iter + 1))):
            if type(d[key]) is not int or d[key] != want:
                return None, f"{jpath.name} {key} is not {want}"
        message = d.get("message", "")
        if not isinstance(message, str):
            return None, f"{jpath.name} message is not a string"
    except (ValueError, TypeError):  # from json_number
        return None, f"{jpath.name} holds a number of the wrong type"
    # the record must agree with its own arrays
    running = np.minimum.accumulate(costs.min(axis=1))
    if history.shape != running.shape or not np.array_equal(history, running):
        return None, f"{jpath.name} history does not match the costs in {npath.name}"
    if best != running[-1]:
        return None, f"{jpath.name} best_cost does not match the costs in {npath.name}"
    if math.isfinite(best):
        hits = positions[costs == best]
        found = bool(np.any(np.all(hits == best_x, axis=1)))
    else:
        found = bool(np.array_equal(positions[0, 0], best_x))
    if not found:
        return None, f"{jpath.name} best_position is not where {npath.name} has best_cost"
    pso = PSOResult(
        x=best_x,
        fun=best,
        nit=spec.max_iter,
        nfev=spec.n_particles * (spec.max_iter + 1),
        history_best_cost=history,
        history_positions=positions,
        history_costs=costs,
        message=message,
        success=bool(math.isfinite(best)),
    )
    return SubregionResult(i, spec.names, lo, hi, pso), None


def _prepare_dir(out_dir: Path, spec: TuningSpec, force: bool,
                 warn: Callable[[str], Any] | None = None,
                 begin: Callable[[], Any] | None = None) -> None:
    from .fileio import read_json

    spec_path = out_dir / "spec.json"
    ours = [spec_path, out_dir / "result.json", out_dir / "subregions"]
    sub = out_dir / "subregions"
    if (sub.exists() or sub.is_symlink()) and not (sub.is_dir() and not sub.is_symlink()):
        _warn(warn, f"{sub} is not a folder; it is replaced")
        sub.unlink()
    if spec_path.exists():
        try:
            old = TuningSpec.from_json_dict(read_json(spec_path, "spec.json")).identity()
        except (ConfigError, TypeError, ValueError, AttributeError):
            old = None
            _warn(warn, f"{spec_path} is corrupt; it is written again, and every subregion "
                        "checkpoint is checked against the spec it carries")
        if old is not None and old != spec.identity():
            if not force:
                raise ResultExistsError(
                    f"{out_dir} holds a tuning run with a different spec ({spec_path}); "
                    "use another folder, or force=True (--force) to delete it and start over"
                )
            _clear(ours)
    elif (out_dir / "subregions").exists():
        _warn(warn, f"{spec_path} is missing; it is written again, and every subregion "
                    "checkpoint is checked against the spec it carries")
    elif (out_dir / "result.json").exists():
        if not force:
            raise ResultExistsError(
                f"{out_dir} holds tuning results without a spec.json; use another folder, "
                "or force=True (--force) to delete them"
            )
        _clear(ours)
    if begin is not None:
        begin()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(spec_path, spec.to_json_dict())


def _warn(warn: Callable[[str], Any] | None, message: str) -> None:
    if warn is not None:
        warn(message)
    else:
        warnings.warn(message, AdaptquadWarning, stacklevel=3)


def _clear(paths: Sequence[Path]) -> None:
    for p in paths:
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


# --------------------------------------------------------------------------- driver
def run_tuning(
    spec: TuningSpec,
    objective: Objective,
    out_dir: str | os.PathLike[str] | None = None,
    executor: Executor | None = None,
    progress: Callable[[int, int], Any] | None = None,
    *,
    force: bool = False,
    warn: Callable[[str], Any] | None = None,
) -> TuningResult:
    """Search every subregion of ``spec`` and return the global best (Remark 2).

    The box is split into ``spec.k ** dim`` subregions (:func:`split_box`), each searched by
    the paper's PSO (eqs. 32-39, :class:`~adaptquad.pso.ParticleSwarm`, ``spec.max_iter``
    iterations of ``spec.n_particles``) with its own seed; the best of the subregion bests is
    the result. Chunks of ``spec.chunk_size`` subregions are the executor's tasks; the
    result does not depend on the executor, the chunking or a resume (module docstring).
    ``out_dir`` follows the output-folder protocol of :mod:`adaptquad.outdir` (manifest, lock,
    ``force`` replaces the content). Every checkpoint file carries the SHA-256 of the spec's
    identity and is verified on load against the spec and against its own arrays.

    Parameters
    ----------
    spec : TuningSpec
        What to search (box, subregions, PSO settings, seed).
    objective : callable
        ``objective(X, pbest) -> costs`` (see the module docstring); picklable for process or
        Dask executors.
    out_dir : str or path, optional
        Folder for ``spec.json``, ``subregions/`` and ``result.json``. If it already holds a
        run of the same spec (``chunk_size`` aside), finished subregions are loaded, not rerun.
    executor : Executor, optional
        Default :class:`~adaptquad.parallel.SerialExecutor`. An executor passed in is not
        closed here (use it as a context manager), but its outstanding tasks are cancelled if
        the run is interrupted.
    progress : callable, optional
        ``progress(n_done, n_total)`` after each finished subregion (``n_done`` counts
        subregions loaded from ``out_dir`` too).
    force : bool, default False
        Delete everything in ``out_dir`` first (a previous run of any spec) instead of
        resuming or raising.
    warn : callable, optional
        ``warn(line)`` for checkpoints that cannot be trusted (corrupt, truncated, of another
        spec): they are recomputed. Default: :func:`warnings.warn` with
        :class:`~adaptquad.errors.AdaptquadWarning` (the CLI prints it as one line).

    Returns
    -------
    TuningResult
        The global best and every subregion's record (also ``out_dir/result.json``).

    Raises
    ------
    ConfigError
        ``spec`` unless it is a TuningSpec; ``objective`` when it does not return one cost
        per row.
    ResultExistsError
        ``out_dir`` holds a run of a different spec (or another command's results) and
        ``force`` is false; :class:`~adaptquad.errors.FolderInUseError` if another run is
        writing it.
    KeyboardInterrupt
        Re-raised after the executor's tasks are stopped; finished subregions stay on disk.

    See Also
    --------
    adaptquad.objective.tune_scenario : This search on a scenario's flights.
    load_tuning : Load a finished run from its folder.

    Examples
    --------
    >>> from adaptquad.tuning import TuningSpec, run_tuning
    >>> spec = TuningSpec(names=["a", "b"], lower=[-1, -1], upper=[1, 1], k=2,
    ...                   n_particles=4, max_iter=10, seed=1)
    >>> def objective(X, pbest):  # the swarms' rows (n, 2) -> n costs
    ...     return ((X - 0.3) ** 2).sum(axis=1)
    >>> result = run_tuning(spec, objective)
    >>> result.n_evaluations  # 4 subregions x 4 particles x (1 + 10 iterations)
    176
    >>> {k: round(v, 1) for k, v in result.best_gains.items()}, result.best_cost < 1e-3
    ({'a': 0.3, 'b': 0.3}, True)
    """
    if not isinstance(spec, TuningSpec):
        raise ConfigError("spec", type(spec).__name__, "must be a TuningSpec")
    if out_dir is None:
        return _run_tuning(spec, objective, None, executor, progress, force, warn)
    from .outdir import open_output

    with open_output(out_dir, "tune", force=force, resume=True, rerun_complete=True) as folder:
        result = _run_tuning(spec, objective, folder, executor, progress, force, warn)
        folder.complete()
    return result


def _run_tuning(spec, objective, folder, executor, progress, force, warn) -> TuningResult:
    total = spec.n_subregions
    done: dict[int, SubregionResult] = {}
    path = folder.path if folder is not None else None
    sid = spec.identity_sha256()
    if path is not None:
        _prepare_dir(path, spec, force, warn=warn, begin=folder.begin)
        bad = []
        for i in range(total):
            r, problem = _check_subregion(path, spec, i)
            if r is not None:
                done[i] = r
            elif problem is not None:
                bad.append(f"{i:04d}: {problem}")
        if bad:
            shown = "; ".join(bad[:3]) + (f"; and {len(bad) - 3} more" if len(bad) > 3 else "")
            _warn(warn, f"{len(bad)} subregion checkpoint(s) in {path / 'subregions'} cannot be "
                        f"trusted and are recomputed ({shown})")
    todo = [i for i in range(total) if i not in done]
    chunks = [todo[j : j + spec.chunk_size] for j in range(0, len(todo), spec.chunk_size)]
    tasks = [(spec, objective, c) for c in chunks]

    own = executor is None
    ex = SerialExecutor() if own else executor
    try:
        results = ex.map_unordered(run_chunk, tasks)
        try:
            for _, chunk_results in results:
                for r in chunk_results:
                    if path is not None:
                        _save_subregion(path, r, sid)
                    done[r.index] = r
                    if progress is not None:
                        progress(len(done), total)
        finally:
            results.close()  # stops outstanding tasks if we leave early
    finally:
        if own:
            ex.close()

    result = _combine(spec, list(done.values()))
    if path is not None:
        write_json(path / "result.json", result.to_json_dict())
    return result


def load_tuning(out_dir: str | os.PathLike[str]) -> TuningResult:
    """Load a finished run (``spec.json`` and every subregion) from ``out_dir``.

    Every subregion checkpoint is verified as when a run resumes (module docstring).

    Parameters
    ----------
    out_dir : str or path
        The folder of a :func:`run_tuning` (or ``adaptquad tune``) run of the paper's tuning.

    Returns
    -------
    TuningResult
        As :func:`run_tuning` returned it.

    Raises
    ------
    ConfigError
        Naming ``out_dir``: no or a corrupt ``spec.json``, or a subregion missing, incomplete
        or not trustworthy.

    Examples
    --------
    >>> import tempfile
    >>> from adaptquad.tuning import TuningSpec, load_tuning, run_tuning
    >>> spec = TuningSpec(names=["a", "b"], lower=[-1, -1], upper=[1, 1], k=2,
    ...                   n_particles=4, max_iter=10, seed=1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     result = run_tuning(spec, lambda X, pbest: ((X - 0.3) ** 2).sum(axis=1), tmp)
    ...     loaded = load_tuning(tmp)
    >>> loaded.best_gains == result.best_gains, loaded.spec == spec
    (True, True)
    """
    path = Path(out_dir)
    spec_path = path / "spec.json"
    if not spec_path.is_file():
        raise ConfigError("out_dir", str(path), "holds no spec.json (not a tuning folder)")
    from .fileio import read_json

    try:
        spec = TuningSpec.from_json_dict(read_json(spec_path, "spec.json"))
    except (TypeError, AttributeError):
        raise ConfigError("out_dir", str(path), "holds a corrupt spec.json") from None
    subs = []
    for i in range(spec.n_subregions):
        r, problem = _check_subregion(path, spec, i)
        if r is None:
            raise ConfigError(
                "out_dir", str(path), f"subregion {i} is missing or incomplete"
                f"{f' ({problem})' if problem else ''}: run it again"
            )
        subs.append(r)
    return _combine(spec, subs)
