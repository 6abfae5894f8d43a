"""Optimizers for gain tuning behind one ask/tell protocol, all working in the unit cube.

Every optimizer proposes whole generations: ``ask()`` returns an ``(n, d)`` array of points in
``[0, 1]^d`` (map them to gains with :class:`adaptquad.space.SearchSpace`), the caller scores
the whole batch in one vectorised call (one kernel call per generation) and hands the ``n``
costs back with ``tell(costs)``. Non-finite costs (``nan``, ``+inf``, ``-inf``) are stored as
``+inf`` and never become a best. :func:`make_optimizer` builds one by name:

==============  ==========================================================================
``method``      what runs
==============  ==========================================================================
``paper-pso``   :class:`adaptquad.pso.ParticleSwarm` unchanged (the paper's eqs. 32-39),
                run in the unit cube with the paper's settings: 8 particles, w(0) = 1,
                alpha = 0.99, xi1 = xi2 = 2, 100 iterations (808 evaluations), clipping at
                the walls with the velocity component set to zero. ``done`` after
                ``max_iter`` iterations.
``spso``        Standard PSO, implemented here: inertia form of Clerc and Kennedy's
                constriction (w = 0.7298, c1 = c2 = 1.49618), global-best topology by
                default (``topology="ring"``: each particle follows the best of itself
                and its two ring neighbours), velocities initialised to half the way to
                a uniform random point. Bound rule: *reflection with
                random damping* (Huang and Mohan 2005): a coordinate that leaves
                ``[0, 1]`` is folded back into it (mirror at the wall, repeatedly if
                needed) and its velocity component is reversed and multiplied by a
                uniform random factor in [0, 1). No particle is parked on a wall.
                No termination of its own.
``cmaes``       The ``cma`` package (``cma.CMAEvolutionStrategy`` ask/tell) with its own
                bound handling (``bounds=[0, 1]``, ``BoundTransform``), ``sigma0 = 0.3``,
                x0 uniform in the cube (or given). Restarts are done here, IPOP by
                default (``restarts="ipop"``: population doubled at every restart),
                BIPOP (``"bipop"``, the accounting of ``cma.fmin``'s ``bipop``) or
                none; a restart starts when the inner ES reports a termination
                criterion, from a fresh uniform x0. ``done`` after ``max_restarts``
                restarts (or, without restarts, when the ES stops).
``de``          SciPy's own differential evolution,
                ``scipy.optimize._differentialevolution.DifferentialEvolutionSolver``
                with ``vectorized=True``, ``updating="deferred"``, ``polish=False``,
                ``init="sobol"`` (hence a population that is a power of two) and
                SciPy's defaults otherwise (best1bin, mutation (0.5, 1) dithered,
                recombination 0.7); bound rule SciPy's (an out-of-bounds trial
                coordinate is redrawn uniformly). ``done`` when SciPy's own convergence
                test (``tol``, ``atol``) holds. See "DE as ask/tell" below.
``random``      The baseline: scrambled Sobol points (``scipy.stats.qmc.Sobol``) or plain
                uniform points in the cube (so log-uniform over a log-scaled space).
==============  ==========================================================================

Seeding
    Every optimizer takes an explicit ``rng``: an int >= 0, a :class:`numpy.random.SeedSequence`
    or a :class:`numpy.random.Generator` (which is advanced by one draw of four 64-bit words
    used as the seed). ``None`` is refused: no result depends on a global or time-based seed.
    All randomness comes from that seed: ``paper-pso``, ``spso``, ``de`` and ``random`` draw
    from ``numpy.random.default_rng(seed_sequence)`` (so ``paper-pso`` with ``rng=5`` draws
    exactly what ``ParticleSwarm(..., rng=5)`` draws); restart ``k`` of ``cmaes`` takes its
    x0, its BIPOP draws and a 32-bit integer seed from the child sequence
    ``SeedSequence(entropy, spawn_key=spawn_key + (k,))``. cma draws its samples (and a few
    other random numbers) from NumPy's *global* legacy generator. The wrapper gives every
    ``cmaes`` optimizer its own copy of that generator's state, seeded with the restart's
    integer seed, swaps it in around every cma call and restores the caller's state
    afterwards: cma's results do not depend on, and do not disturb, anyone else's use of
    ``np.random``. (cma's own ``seed`` option is not used: it binds ``np.random.randn``,
    whose pickle is a detached copy of the generator, so a resumed run would continue
    differently; the sampler is given a module-level function that draws from the global
    generator at call time instead.) The swap is not thread-safe: do not use ``np.random.*``
    from another thread while a ``cmaes`` optimizer is inside ``ask`` or ``tell``. cma prints
    nothing and writes no files (``verbose=-9``, ``verb_log=0``,
    ``verb_disp=0``).

DE as ask/tell
    SciPy's solver calls the objective itself from inside ``__next__`` (one generation). The
    wrapper hands it an objective that answers from a queue of told cost batches and, when the
    queue is empty, records the batch it was asked for and aborts the generation. ``ask``
    runs one generation on a deep copy of the solver until that abort, which yields exactly
    the points SciPy would evaluate next; ``tell`` queues the costs and replays the
    generation on the real solver, which completes as soon as the queue holds all the batches
    it needs (the first ``__next__`` evaluates the initial population and the first trial
    population, so it completes on the second ``tell``; the replay checks that every batch is
    bit-identical to the one asked). No thread, no re-implementation: initialisation,
    selection, mutation, bound handling and convergence are SciPy's code, and a run is bit for
    bit the run of ``scipy.optimize.differential_evolution`` with the same settings and seed
    (tested). The price is a dependency on SciPy's private module
    ``scipy.optimize._differentialevolution``; a change there shows up as a failing test or a
    checkpoint digest mismatch, not as a silently different optimizer.

Resume
    Two mechanisms, giving the same continuation bit for bit:

    * ``pickle``: every optimizer pickles after any ``tell`` (or with an ask pending). For
      ``de`` the solver holds a closure that cannot be pickled, so its pickle *is* the replay
      checkpoint below, rebuilt on unpickling.
    * :meth:`Optimizer.checkpoint` (JSON-serialisable: method, dimension, seed, population
      size, options and the told costs) and :func:`restore_optimizer`, which rebuilds the
      optimizer from the seed and re-tells the stored costs without evaluating anything. Each
      re-asked batch is checked against a stored digest, so a checkpoint replayed under a
      different library version that would propose other points fails loudly instead of
      drifting. This works for every method and is what a tuning run should store.

Budgets
    :func:`run_optimizer` loops ask/tell until ``n_evaluations`` reaches the budget (or the
    optimizer is ``done``). By default the last generation is *truncated*: only as many of
    its points as the budget allows are evaluated, they count for the result's best, but the
    optimizer is not told (it keeps that generation pending), so every method is compared at
    exactly the same number of evaluations.

Constants
    ``METHODS``: method name -> optimizer class, the table above (``tuning.method``).
"""

from __future__ import annotations

import copy
import hashlib
import inspect
import math
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import OptimizeResult

from .errors import ConfigError
from .pso import ParticleSwarm
from .space import SearchSpace

__all__ = [
    "METHODS",
    "Optimizer",
    "PaperPSO",
    "StandardPSO",
    "CMAES",
    "DifferentialEvolution",
    "RandomSearch",
    "make_optimizer",
    "restore_optimizer",
    "run_optimizer",
    "minimize",
    "seed_sequence",
]

RngLike = int | np.integer | np.random.SeedSequence | np.random.Generator

CHECKPOINT_VERSION = 1


# ----------------------------------------------------------------------------- helpers
def seed_sequence(rng: Any, field: str = "rng") -> np.random.SeedSequence:
    """Normalise an explicit seed to a :class:`numpy.random.SeedSequence`.

    Every optimizer's seed goes through it: no result depends on a global or time-based seed.

    Parameters
    ----------
    rng : int, SeedSequence or Generator
        An int >= 0 gives ``SeedSequence(rng)``; a SeedSequence is copied (it is never spawned
        from, so the caller's object is not modified); a Generator is advanced by one draw of
        four 64-bit words, which become the entropy.
    field : str, default "rng"
        Field name used in the error message.

    Returns
    -------
    numpy.random.SeedSequence
        A new sequence (the caller's is not shared).

    Raises
    ------
    ConfigError
        For ``None`` or anything else: results must not depend on a global or time seed.

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.optimizers import seed_sequence
    >>> ss = seed_sequence(np.random.SeedSequence(5, spawn_key=(1,)))
    >>> ss.entropy, ss.spawn_key, seed_sequence(5).entropy
    (5, (1,), 5)
    >>> seed_sequence(None)
    Traceback (most recent call last):
        ...
    adaptquad.errors.ConfigError: rng = None: an explicit seed is required: an int >= 0, ...
    """
    if isinstance(rng, np.random.SeedSequence):
        return np.random.SeedSequence(rng.entropy, spawn_key=rng.spawn_key)
    if isinstance(rng, np.random.Generator):
        words = rng.integers(0, 2**63, size=4, dtype=np.int64)
        return np.random.SeedSequence([int(w) for w in words])
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool) and rng >= 0:
        return np.random.SeedSequence(int(rng))
    raise ConfigError(
        field, rng, "an explicit seed is required: an int >= 0, a SeedSequence or a Generator"
    )


def _child(ss: np.random.SeedSequence, k: int) -> np.random.SeedSequence:
    """Child ``k`` of ``ss`` (what ``ss.spawn`` would give as its k-th child), without state."""
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (k,))


def _seed_dict(ss: np.random.SeedSequence) -> dict[str, Any]:
    entropy = ss.entropy
    if isinstance(entropy, np.ndarray | list | tuple):
        entropy = [int(e) for e in entropy]
    else:
        entropy = int(entropy)
    return {"entropy": entropy, "spawn_key": [int(k) for k in ss.spawn_key]}


def _seed_keyword(cls: Any, generator: np.random.Generator) -> dict[str, Any]:
    """``{"rng": generator}`` for SciPy >= 1.15, ``{"seed": generator}`` before."""
    params = inspect.signature(cls).parameters
    return {"rng": generator} if "rng" in params else {"seed": generator}


def _digest(X: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(X, dtype="<f8").tobytes()).hexdigest()[:16]


def _int_option(name: str, value: Any, minimum: int, *, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        extra = " or None" if allow_none else ""
        raise ConfigError(name, value, f"must be an integer >= {minimum}{extra}")
    return int(value)


def _real_option(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(name, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(name, value, "must be finite")
    if low is not None and (v < low or (low_open and v == low)):
        raise ConfigError(name, value, f"must be {'>' if low_open else '>='} {low:g}")
    if high is not None and v > high:
        raise ConfigError(name, value, f"must be <= {high:g}")
    return v


def _choice_option(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ConfigError(name, value, f"must be one of {list(allowed)}")
    return str(value)


# ----------------------------------------------------------------------------- base class
class Optimizer:
    """Common ask/tell machinery: batch bookkeeping, best-so-far, history, checkpoints.

    The base class of every optimizer of :data:`METHODS` (module docstring): ``ask()`` returns
    a generation of points of ``[0, 1]^d``, ``tell(costs)`` gives their costs back. It keeps
    the best point so far, the told costs and a digest of every told generation (the
    checkpoint). Subclasses implement ``_ask() -> (n, d) array`` and ``_tell(X, costs)``;
    ``X`` is the array ``_ask`` returned and ``costs`` are already sanitised (non-finite ->
    ``+inf``).

    Parameters
    ----------
    dim : int
        Dimension ``d`` of the unit cube.
    rng : int, SeedSequence or Generator
        Explicit seed (required; :func:`seed_sequence`).
    popsize : int
        Points per generation.
    options : dict
        The method's options, complete and normalised: ``normalise_options({**defaults,
        **given})``. :func:`make_optimizer` builds it so (and checks the names), the way to
        construct an optimizer.

    Attributes
    ----------
    method : str
        Name under which :func:`make_optimizer` builds it.
    dim : int
        Dimension ``d`` of the unit cube.
    popsize : int
        Size of the next generation (``cmaes`` changes it at restarts).
    history_of_costs : list of ndarray
        The told costs, one array per generation (sanitised). With the seed, method and
        options they determine the optimizer's state completely (see :meth:`checkpoint`).
    best_position : numpy.ndarray or None
        The best point so far, shape (d,) (property).
    best_cost : float
        Its cost (property).
    n_evaluations, n_generations : int
        Costs and generations told so far (properties).
    done : bool
        Whether the method's own termination has been reached (property).
    stop_reason : str
        Why it stopped (property).
    pending : bool
        Whether an asked generation waits for its costs (property).

    See Also
    --------
    make_optimizer : Build one by name.
    run_optimizer : The ask/tell loop under a budget.

    Examples
    --------
    The protocol: ask for a generation, evaluate it in one batch, tell the costs.

    >>> from adaptquad.optimizers import make_optimizer
    >>> opt = make_optimizer("spso", 3, rng=0)
    >>> while opt.n_evaluations < 160:
    ...     U = opt.ask()  # (16, 3) points of the unit cube
    ...     opt.tell(((U - 0.3) ** 2).sum(axis=1))
    >>> opt.n_generations, opt.n_evaluations, opt.pending, opt.best_position.shape
    (10, 160, False, (3,))
    >>> bool(opt.best_cost < 0.01)
    True
    """

    method: ClassVar[str] = ""

    def __init__(self, dim: int, rng: Any, popsize: int, options: dict[str, Any]):
        self.dim = dim
        self.popsize = popsize
        self._seed = seed_sequence(rng)
        self._options = options  # normalised, JSON-serialisable: used by checkpoint()
        self._requested_popsize = popsize  # as asked (DE rounds it), for checkpoint()
        self._pending: np.ndarray | None = None  # what the caller evaluates (clipped)
        self._pending_raw: Any = None  # what the method produced (told back to it)
        self._best_x: np.ndarray | None = None
        self._best_cost = math.inf
        self._n_evaluations = 0
        self.history_of_costs: list[np.ndarray] = []
        self._digests: list[str] = []
        self._stop_reason = ""

    # --------------------------------------------------------------- protocol
    def ask(self) -> np.ndarray:
        """Return the next generation to evaluate, shape ``(n, dim)``, inside ``[0, 1]^dim``.

        Calling ``ask`` again before :meth:`tell` returns the same points.

        Returns
        -------
        numpy.ndarray, shape (n, dim)
            A copy of the points; n is the generation's size (:attr:`popsize`).

        Raises
        ------
        RuntimeError
            If the optimizer is :attr:`done`.

        Examples
        --------
        >>> from adaptquad.optimizers import make_optimizer
        >>> opt = make_optimizer("random", 2, rng=0, popsize=8)
        >>> U = opt.ask()
        >>> U.shape, bool((opt.ask() == U).all()), opt.pending  # the same until told
        ((8, 2), True, True)
        """
        if self._pending is None:
            if self.done:
                raise RuntimeError(
                    f"{self.method}: the optimizer has stopped ({self._stop_reason})"
                )
            raw = self._ask()
            X = np.array(raw, dtype=float)
            if X.ndim != 2 or X.shape[1] != self.dim or X.shape[0] == 0:
                raise RuntimeError(f"{self.method} proposed an array of shape {X.shape}")
            if not np.all(np.isfinite(X)):
                raise RuntimeError(f"{self.method} proposed non-finite points")
            self._pending_raw = raw
            self._pending = np.clip(X, 0.0, 1.0)
        return self._pending.copy()

    def tell(self, costs: Any) -> None:
        """Give the costs of the points returned by the last :meth:`ask`.

        Parameters
        ----------
        costs : array_like (n,)
            One cost per row of the last ``ask``; ``nan`` and ``+-inf`` are stored as ``+inf``.

        Returns
        -------
        None
            The optimizer's state advances (its best, history and the method's state).

        Raises
        ------
        RuntimeError
            Without a pending ``ask``.
        ConfigError
            ``costs`` unless it holds exactly one number per asked point.

        Examples
        --------
        >>> import math
        >>> from adaptquad.optimizers import make_optimizer
        >>> opt = make_optimizer("cmaes", 2, rng=0)
        >>> U = opt.ask()
        >>> opt.tell([math.nan] + [1.0] * (len(U) - 1))  # a failed evaluation: +inf
        >>> opt.history_of_costs[0][:2].tolist(), opt.best_cost, opt.n_evaluations
        ([inf, 1.0], 1.0, 6)
        """
        if self._pending is None:
            raise RuntimeError("tell() without a pending ask()")
        X = self._pending
        try:
            c = np.array(costs, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError("costs", costs, "must be numbers") from None
        if c.shape != (X.shape[0],):
            raise ConfigError(
                "costs", np.shape(costs), f"must hold one cost per asked point ({X.shape[0]})"
            )
        c[~np.isfinite(c)] = np.inf
        raw = self._pending_raw
        self._pending = None
        self._pending_raw = None
        self._digests.append(_digest(X))
        self.history_of_costs.append(c.copy())
        self._n_evaluations += c.size
        i = int(np.argmin(c))
        if c[i] < self._best_cost:  # strict: the earliest of equal costs stays the best
            self._best_cost = float(c[i])
            self._best_x = X[i].copy()
        self._tell(raw, c)

    def _ask(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _tell(self, X: Any, costs: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # --------------------------------------------------------------- state
    @property
    def best_position(self) -> np.ndarray | None:
        """Point of the lowest finite cost told so far (earliest on ties), or ``None``."""
        return None if self._best_x is None else self._best_x.copy()

    @property
    def best_cost(self) -> float:
        """Lowest cost told so far (``inf`` if no finite cost has been told)."""
        return self._best_cost

    @property
    def n_evaluations(self) -> int:
        """Number of costs told so far."""
        return self._n_evaluations

    @property
    def n_generations(self) -> int:
        """Number of generations told so far."""
        return len(self.history_of_costs)

    @property
    def done(self) -> bool:
        """Whether the method's own termination has been reached (``ask`` would raise)."""
        return bool(self._stop_reason)

    @property
    def stop_reason(self) -> str:
        """Why the optimizer stopped, ``""`` while it runs."""
        return self._stop_reason

    @property
    def pending(self) -> bool:
        """Whether an asked generation is waiting for its costs."""
        return self._pending is not None

    def checkpoint(self) -> dict[str, Any]:
        """JSON-serialisable state: rebuild with :func:`restore_optimizer`.

        Holds the method, dimension, seed, requested population size, options and the told
        costs (``inf`` stored as ``None``), plus a digest of every told generation so that the
        replay can check it proposes the same points. A pending ``ask`` is not stored: the
        restored optimizer proposes the same generation again.

        Returns
        -------
        dict
            Keys ``"version"``, ``"method"``, ``"dim"``, ``"seed"``, ``"popsize"``,
            ``"options"``, ``"costs"`` and ``"digests"``; plain JSON values.

        Examples
        --------
        >>> import json
        >>> from adaptquad.optimizers import make_optimizer, restore_optimizer
        >>> opt = make_optimizer("de", 2, rng=0, popsize=8)
        >>> for _ in range(3):
        ...     U = opt.ask()
        ...     opt.tell(((U - 0.3) ** 2).sum(axis=1))
        >>> state = json.loads(json.dumps(opt.checkpoint()))
        >>> again = restore_optimizer(state)  # replays the 3 told generations
        >>> again.n_evaluations, bool((again.ask() == opt.ask()).all())
        (24, True)
        """
        return {
            "version": CHECKPOINT_VERSION,
            "method": self.method,
            "dim": self.dim,
            "seed": _seed_dict(self._seed),
            "popsize": self._requested_popsize,
            "options": copy.deepcopy(self._options),
            "costs": [
                [None if math.isinf(v) else float(v) for v in c] for c in self.history_of_costs
            ],
            "digests": list(self._digests),
        }

    def __repr__(self) -> str:
        return (
            f"<{type(self).__name__} {self.method!r} dim={self.dim} popsize={self.popsize} "
            f"evaluations={self.n_evaluations} best={self.best_cost:.6g}>"
        )


# ----------------------------------------------------------------------------- paper-pso
class PaperPSO(Optimizer):
    """The paper's PSO (:class:`adaptquad.pso.ParticleSwarm`, unchanged) in the unit cube.

    Options: ``w0`` (1.0), ``alpha`` (0.99), ``xi1`` (2.0), ``xi2`` (2.0), ``max_iter`` (100, or
    ``None`` for no limit). Population: 8 particles. ``done`` once ``max_iter`` iterations after
    the initial population have been told (8 + 100 * 8 = 808 evaluations by default). The
    swarm draws from ``default_rng(seed_sequence(rng))``: ``rng=5`` draws exactly what
    ``ParticleSwarm(zeros(d), ones(d), rng=numpy.random.default_rng(SeedSequence(5)))`` draws.

    Parameters
    ----------
    dim : int
        Dimension ``d`` of the unit cube.
    rng : int, SeedSequence or Generator
        Explicit seed (required; :func:`seed_sequence`).
    popsize : int
        Points per generation (particles).
    options : dict
        The method's options, complete and normalised: ``normalise_options({**defaults,
        **given})``. :func:`make_optimizer` builds it so (and checks the names), the way to
        construct an optimizer.

    Attributes
    ----------
    swarm : ParticleSwarm
        The paper's swarm in the unit cube (eqs. 32-39).
    defaults : dict
        The options' defaults (class attribute).
    method, dim, popsize, history_of_costs
        As in :class:`Optimizer`.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer
    >>> opt = make_optimizer("paper-pso", 2, rng=5, max_iter=3)
    >>> while not opt.done:
    ...     U = opt.ask()
    ...     opt.tell(((U - 0.3) ** 2).sum(axis=1))
    >>> opt.n_evaluations, opt.stop_reason  # 8 + 3 x 8
    (32, 'max_iter = 3 iterations reached')
    """

    method = "paper-pso"
    defaults: ClassVar[dict[str, Any]] = {
        "w0": 1.0,
        "alpha": 0.99,
        "xi1": 2.0,
        "xi2": 2.0,
        "max_iter": 100,
    }

    @staticmethod
    def default_popsize(dim: int) -> int:
        """The paper's 8 particles."""
        return 8

    @classmethod
    def normalise_options(cls, o: dict[str, Any]) -> dict[str, Any]:
        """Check the complete options ``o`` (defaults merged in) and return them as plain,
        JSON-ready values (ConfigError naming ``tuning.<option>`` for a bad one)."""
        return {
            "w0": _real_option("tuning.w0", o["w0"]),
            "alpha": _real_option("tuning.alpha", o["alpha"]),
            "xi1": _real_option("tuning.xi1", o["xi1"], low=0.0),
            "xi2": _real_option("tuning.xi2", o["xi2"], low=0.0),
            "max_iter": _int_option("tuning.max_iter", o["max_iter"], 0, allow_none=True),
        }

    def __init__(self, dim: int, *, rng: Any, popsize: int, options: dict[str, Any]):
        super().__init__(dim, rng, popsize, options)
        o = options
        self.swarm = ParticleSwarm(
            np.zeros(dim),
            np.ones(dim),
            n_particles=popsize,
            w0=o["w0"],
            alpha=o["alpha"],
            xi1=o["xi1"],
            xi2=o["xi2"],
            rng=np.random.default_rng(self._seed),
        )

    def _ask(self) -> np.ndarray:
        return self.swarm.ask()

    def _tell(self, X: Any, costs: np.ndarray) -> None:
        self.swarm.tell(costs)
        max_iter = self._options["max_iter"]
        if max_iter is not None and self.swarm.iteration >= max_iter:
            self._stop_reason = f"max_iter = {max_iter} iterations reached"


# ----------------------------------------------------------------------------- spso
class StandardPSO(Optimizer):
    """Standard PSO with Clerc-Kennedy constriction and reflecting walls.

    Update, per particle ``i`` and coordinate (``r1``, ``r2`` uniform in [0, 1))::

        v <- w v + c1 r1 (p_i - x) + c2 r2 (l_i - x),    x <- x + v

    with ``p_i`` the particle's best and ``l_i`` the best of its neighbourhood: the whole swarm
    (``topology="global"``, the default) or itself and its two ring neighbours
    (``topology="ring"``). ``w = 0.7298`` and
    ``c1 = c2 = 1.49618`` are Clerc and Kennedy's constriction chi = 0.7298 with phi = 4.1
    written in inertia form, inside the region where the swarm converges (the paper's w = 1,
    xi = 2 is not).

    Initialisation: positions uniform in the cube, velocities ``(u - x) / 2`` with ``u``
    another uniform point (SPSO 2007). Bound rule: a coordinate that leaves [0, 1] is
    reflected back (folded, so any overshoot lands inside) and its velocity component becomes
    ``-r v`` with ``r`` uniform in [0, 1) (random damping), so particles bounce off a wall
    instead of sticking to it, while a best on a wall can still be approached arbitrarily
    closely. Random draws per move, in this order: ``r1``, ``r2``, then the damping factors
    ``r3`` (all of shape ``(n, d)``).

    Topology: on the test functions of ``tests/test_optimizers.py`` at 4,000 evaluations (20
    seeds, 16 particles) the global best beat the ring on every one (median best cost, global
    vs ring: sphere d=10 1.9e-10 vs 1.6e-6, Rosenbrock d=3 2.0e-2 vs 1.2e-1, shifted
    Rastrigin d=3 5.8e-11 vs 2.6e-6); the ring's slower spread of information pays off only
    at budgets larger than a tuning run affords. Hence ``"global"`` by default.

    Options: ``w`` (0.7298), ``c1`` (1.49618), ``c2`` (1.49618), ``topology`` ("global" or
    "ring"). Default population: ``10 + 2 sqrt(d)`` (SPSO 2007's rule, 13-17 for d = 3-12)
    rounded up to a multiple of 8, the flight kernel's lane block: 16 for d <= 10 and 24 for
    d = 11-12. No termination of its own.

    Parameters
    ----------
    dim : int
        Dimension ``d`` of the unit cube.
    rng : int, SeedSequence or Generator
        Explicit seed (required; :func:`seed_sequence`).
    popsize : int
        Points per generation (particles).
    options : dict
        The method's options, complete and normalised: ``normalise_options({**defaults,
        **given})``. :func:`make_optimizer` builds it so (and checks the names), the way to
        construct an optimizer.

    Attributes
    ----------
    positions, velocities : numpy.ndarray, shape (popsize, dim)
        The particles' current positions (the last generation asked) and velocities.
    personal_best_position : numpy.ndarray, shape (popsize, dim)
        Each particle's best point.
    personal_best_cost : numpy.ndarray, shape (popsize,)
        Its cost (``inf`` before the first ``tell``).
    rng : numpy.random.Generator
        The swarm's generator.
    defaults : dict
        The options' defaults (class attribute).
    method, dim, popsize, history_of_costs
        As in :class:`Optimizer`.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer
    >>> opt = make_optimizer("spso", 3, rng=0, topology="ring")
    >>> opt.popsize, type(opt).default_popsize(12)
    (16, 24)
    >>> U = opt.ask()
    >>> opt.tell(((U - 0.3) ** 2).sum(axis=1))
    >>> opt.personal_best_cost.shape, bool((opt.ask() >= 0).all() & (opt.ask() <= 1).all())
    ((16,), True)
    """

    method = "spso"
    defaults: ClassVar[dict[str, Any]] = {
        "w": 0.7298,
        "c1": 1.49618,
        "c2": 1.49618,
        "topology": "global",
    }

    @staticmethod
    def default_popsize(dim: int) -> int:
        """``round(10 + 2 sqrt(dim))`` rounded up to a multiple of 8."""
        return 8 * math.ceil(round(10 + 2 * math.sqrt(dim)) / 8)

    @classmethod
    def normalise_options(cls, o: dict[str, Any]) -> dict[str, Any]:
        """Check the complete options ``o`` (defaults merged in) and return them as plain,
        JSON-ready values (ConfigError naming ``tuning.<option>`` for a bad one)."""
        return {
            "w": _real_option("tuning.w", o["w"], low=0.0, high=1.0),
            "c1": _real_option("tuning.c1", o["c1"], low=0.0),
            "c2": _real_option("tuning.c2", o["c2"], low=0.0),
            "topology": _choice_option("tuning.topology", o["topology"], ("ring", "global")),
        }

    def __init__(self, dim: int, *, rng: Any, popsize: int, options: dict[str, Any]):
        super().__init__(dim, rng, popsize, options)
        self.rng = np.random.default_rng(self._seed)
        n = popsize
        self.positions = self.rng.random((n, dim))
        self.velocities = (self.rng.random((n, dim)) - self.positions) / 2.0
        self.personal_best_position = self.positions.copy()
        self.personal_best_cost = np.full(n, np.inf)
        self._evaluated = False  # have the current positions been told?
        self._first = True

    def _neighbourhood_best(self) -> np.ndarray:
        c = self.personal_best_cost
        n = c.size
        if self._options["topology"] == "global" or n < 3:
            return np.broadcast_to(self.personal_best_position[int(np.argmin(c))], (n, self.dim))
        i = np.arange(n)
        cand = np.stack([(i - 1) % n, i, (i + 1) % n], axis=1)  # left, self, right
        pick = cand[i, np.argmin(c[cand], axis=1)]  # first of equal costs: left, then self
        return self.personal_best_position[pick]

    def _ask(self) -> np.ndarray:
        if not self._first:
            o = self._options
            n, d = self.popsize, self.dim
            r1 = self.rng.random((n, d))
            r2 = self.rng.random((n, d))
            r3 = self.rng.random((n, d))
            x, v = self.positions, self.velocities
            lbest = self._neighbourhood_best()
            v = (
                o["w"] * v
                + o["c1"] * r1 * (self.personal_best_position - x)
                + o["c2"] * r2 * (lbest - x)
            )
            x = x + v
            out = (x < 0.0) | (x > 1.0)
            if np.any(out):
                folded = np.mod(x, 2.0)
                folded = np.where(folded > 1.0, 2.0 - folded, folded)
                x = np.where(out, folded, x)
                v = np.where(out, -r3 * v, v)
            self.positions = x
            self.velocities = v
        self._first = False
        return self.positions.copy()

    def _tell(self, X: Any, costs: np.ndarray) -> None:
        better = costs < self.personal_best_cost
        self.personal_best_cost[better] = costs[better]
        self.personal_best_position[better] = self.positions[better]


# ----------------------------------------------------------------------------- cmaes
def _global_randn(*shape: int) -> np.ndarray:
    """cma's sampler: standard normals from NumPy's global legacy generator (picklable)."""
    return np.random.randn(*shape)


@contextmanager
def _private_global_rng(owner: CMAES):
    """Run a cma call on ``owner``'s own copy of NumPy's global legacy generator."""
    saved = np.random.get_state()
    try:
        if owner._np_state is not None:
            np.random.set_state(owner._np_state)
        yield
    finally:
        owner._np_state = np.random.get_state()
        np.random.set_state(saved)


class CMAES(Optimizer):
    """CMA-ES from the ``cma`` package in the unit cube, with IPOP or BIPOP restarts.

    Each run is a ``cma.CMAEvolutionStrategy(x0, sigma, opts)`` with ``bounds=[0, 1]`` (cma's
    ``BoundTransform``), asked and told one generation at a time. When ``es.stop()`` reports
    a termination criterion, the next run starts from a fresh uniform x0 (restart ``k`` draws
    from child ``k`` of the seed sequence) with:

    * ``restarts="ipop"`` (default): population ``popsize0 * incpopsize ** k``, ``sigma0``;
    * ``restarts="bipop"``: the regime that has spent fewer evaluations runs next,
      as in ``cma.fmin(..., bipop=True)``: a *large* run doubles the population of the last
      large run (``sigma0``); a *small* run draws ``u1, u2`` uniform and uses
      ``sigma0 * 0.01 ** u1``, population ``int(popsize0 * m ** (u2 ** 2))`` with
      ``m = incpopsize ** (number of large runs)`` and at most half the large runs' evaluations.
      The first run counts as small; small runs do not count as restarts;
    * ``restarts="none"``: ``done`` when the first run stops.

    IPOP is the default because at tuning budgets it did better: on the shifted Rastrigin of
    ``tests/test_optimizers.py`` (d = 3, seeds 0-19) IPOP found the global basin in 14 of 20
    runs at 6,000 evaluations against 8 for BIPOP (17 and 17 at 15,000), whose small-population
    runs spend the budget on local searches; on the unimodal tests the first run decides and the
    two are equal. docs/tuning.md compares the methods on the tuning problem itself.

    Options: ``sigma0`` (0.3), ``x0`` (``None``: uniform in the cube; the first run only),
    ``restarts`` ("ipop"), ``max_restarts`` (9, counting IPOP / large runs), ``incpopsize``
    (2), ``cma_options`` (a dict of further ``cma`` options, e.g. ``{"tolfun": 1e-9}``; the
    options set here -- bounds, seed, popsize, verbosity, logging -- cannot be overridden).
    Default initial population: cma's ``4 + floor(3 ln d)``.

    Parameters
    ----------
    dim : int
        Dimension ``d`` of the unit cube.
    rng : int, SeedSequence or Generator
        Explicit seed (required; :func:`seed_sequence`).
    popsize : int
        Points per generation of the first run (``popsize0``).
    options : dict
        The method's options, complete and normalised: ``normalise_options({**defaults,
        **given})``. :func:`make_optimizer` builds it so (and checks the names), the way to
        construct an optimizer.

    Attributes
    ----------
    runs : list of dict
        One entry per finished run: ``kind``, ``popsize``, ``sigma0``, ``evaluations``,
        ``best_cost``, ``stop`` (cma's termination dict, as strings).
    es : cma.CMAEvolutionStrategy
        The current run's evolution strategy.
    popsize0 : int
        The first run's population.
    defaults : dict
        The options' defaults (class attribute).
    method, dim, popsize, history_of_costs
        As in :class:`Optimizer`.

    Raises
    ------
    ConfigError
        ``tuning.dim`` for d < 2, ``tuning.x0`` for an ``x0`` outside the cube.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer, run_optimizer
    >>> opt = make_optimizer("cmaes", 2, rng=1, max_restarts=1)
    >>> res = run_optimizer(opt, lambda U: ((U - 0.3) ** 2).sum(axis=1), 5000)
    >>> res.message, [run["kind"] for run in opt.runs]
    ('optimizer stopped: max_restarts = 1 restarts done', ['first', 'large'])
    >>> opt.runs[0]["popsize"], opt.runs[1]["popsize"], bool(res.fun < 1e-8)  # IPOP: x 2
    (6, 12, True)
    """

    method = "cmaes"
    defaults: ClassVar[dict[str, Any]] = {
        "sigma0": 0.3,
        "x0": None,
        "restarts": "ipop",
        "max_restarts": 9,
        "incpopsize": 2,
        "cma_options": None,
    }
    _reserved = ("bounds", "seed", "popsize", "verbose", "verb_log", "verb_disp", "randn")

    @staticmethod
    def default_popsize(dim: int) -> int:
        """cma's default population ``4 + floor(3 ln dim)``."""
        return 4 + int(3 * math.log(dim))

    @classmethod
    def normalise_options(cls, o: dict[str, Any]) -> dict[str, Any]:
        """Check the complete options ``o`` (defaults merged in) and return them as plain,
        JSON-ready values (ConfigError naming ``tuning.<option>`` for a bad one)."""
        x0 = o["x0"]
        if x0 is not None:
            try:
                x0 = [float(v) for v in np.asarray(x0, dtype=float).ravel()]
            except (TypeError, ValueError):
                raise ConfigError(
                    "tuning.x0", o["x0"], "must be a point of the unit cube"
                ) from None
        extra = o["cma_options"]
        if extra is None:
            extra = {}
        if not isinstance(extra, Mapping):
            raise ConfigError("tuning.cma_options", extra, "must be a dict of cma options")
        clash = sorted(set(extra) & set(cls._reserved))
        if clash:
            raise ConfigError(
                "tuning.cma_options", sorted(extra), f"{clash} are set by the wrapper"
            )
        import cma

        unknown = sorted(set(extra) - set(cma.CMAOptions()))
        if unknown:
            raise ConfigError("tuning.cma_options", sorted(extra), f"unknown cma options {unknown}")
        return {
            "sigma0": _real_option("tuning.sigma0", o["sigma0"], low=0.0, high=1.0, low_open=True),
            "x0": x0,
            "restarts": _choice_option("tuning.restarts", o["restarts"], ("bipop", "ipop", "none")),
            "max_restarts": _int_option("tuning.max_restarts", o["max_restarts"], 0),
            "incpopsize": _real_option("tuning.incpopsize", o["incpopsize"], low=1.0),
            "cma_options": dict(extra),
        }

    def __init__(self, dim: int, *, rng: Any, popsize: int, options: dict[str, Any]):
        if dim < 2:  # cma 4.x fails in its first tell in 1-D with bounds
            raise ConfigError("tuning.dim", dim, "cmaes needs at least 2 dimensions")
        super().__init__(dim, rng, popsize, options)
        x0 = options["x0"]
        if x0 is not None and (len(x0) != dim or not all(0.0 <= v <= 1.0 for v in x0)):
            raise ConfigError("tuning.x0", x0, f"must be a point of [0, 1]^{dim}")
        self.popsize0 = popsize
        self._np_state: Any = None
        self.runs: list[dict[str, Any]] = []
        self._n_large = 0  # IPOP / large runs after the first
        self._n_small = 0  # BIPOP small runs
        self._evals_small = 0  # BIPOP accounting (first run counts as small)
        self._evals_large = 0
        self._start_run(0, "first")

    def _start_run(self, k: int, kind: str) -> None:
        import cma

        o = self._options
        ss = _child(self._seed, k)
        g = np.random.default_rng(ss)
        x0 = np.array(o["x0"]) if (k == 0 and o["x0"] is not None) else g.random(self.dim)
        sigma = o["sigma0"]
        popsize = self.popsize0
        opts: dict[str, Any] = dict(o["cma_options"])
        if kind == "large":
            popsize = int(round(self.popsize0 * o["incpopsize"] ** self._n_large))
        elif kind == "small":
            u1, u2 = g.random(2)
            sigma = o["sigma0"] * 0.01**u1
            m = o["incpopsize"] ** self._n_large
            popsize = max(2, int(self.popsize0 * m ** (u2**2)))
            default_maxiter = 100 + 150 * (self.dim + 3) ** 2 / math.sqrt(popsize)
            opts["maxiter"] = max(1, int(min(default_maxiter, 0.5 * self._evals_large / popsize)))
        # cma samples with opts["randn"]; _global_randn draws from NumPy's global legacy
        # generator at call time, which _private_global_rng swaps for this optimizer's own
        # state, seeded here. With a randn other than np.random.randn cma only records its
        # "seed" option (and says so only at verbose >= -2); seeding through cma would bind
        # np.random.randn, whose pickle is a detached copy of the generator, so a resumed run
        # would continue differently. seed=None would make cma warn.
        seed = int(ss.generate_state(1, np.uint32)[0]) % (2**31 - 2) + 1
        opts.update(
            bounds=[0.0, 1.0],
            popsize=popsize,
            seed=seed,
            randn=_global_randn,
            verbose=-9,
            verb_log=0,
            verb_disp=0,
        )
        with _private_global_rng(self):
            np.random.seed(seed)
            self.es = cma.CMAEvolutionStrategy(x0.tolist(), sigma, opts)
        self.popsize = popsize
        self._run = {
            "kind": kind,
            "popsize": popsize,
            "sigma0": sigma,
            "evaluations": 0,
            "best_cost": math.inf,
            "stop": {},
        }

    def _ask(self) -> list[np.ndarray]:
        with _private_global_rng(self):
            return self.es.ask()

    def _tell(self, X: Any, costs: np.ndarray) -> None:
        with _private_global_rng(self):
            self.es.tell(X, costs.tolist())
            stop = dict(self.es.stop())
        run = self._run
        run["evaluations"] += costs.size
        run["best_cost"] = min(run["best_cost"], float(np.min(costs)))
        if not stop:
            return
        run["stop"] = {str(k): str(v) for k, v in stop.items()}
        self.runs.append(run)
        if run["kind"] == "large":
            self._evals_large += run["evaluations"]
        else:  # BIPOP counts the first run on the small side, as cma.fmin does
            self._evals_small += run["evaluations"]
        o = self._options
        k = len(self.runs)
        if o["restarts"] == "none":
            self._stop_reason = "the CMA-ES run stopped: " + ", ".join(run["stop"])
            return
        if o["restarts"] == "bipop" and self._evals_small < max(1, self._evals_large):
            self._n_small += 1
            self._start_run(k, "small")
            return
        if self._n_large >= o["max_restarts"]:
            self._stop_reason = f"max_restarts = {o['max_restarts']} restarts done"
            return
        self._n_large += 1
        self._start_run(k, "large")


# ----------------------------------------------------------------------------- de
class _NeedCosts(Exception):
    """Raised by the DE oracle to abort a generation at the point it needs costs."""

    def __init__(self, X: np.ndarray):
        super().__init__("costs needed")
        self.X = X


class _Oracle:
    """The objective given to SciPy's solver: answers from told batches, else asks for one."""

    def __init__(self) -> None:
        self.queue: list[tuple[np.ndarray, np.ndarray]] = []

    def __call__(self, xt: np.ndarray) -> np.ndarray:
        X = np.array(np.asarray(xt, dtype=float).T)  # SciPy passes (d, S)
        if not self.queue:
            raise _NeedCosts(X)
        asked, costs = self.queue.pop(0)
        if X.shape != asked.shape or not np.array_equal(X, asked):
            raise RuntimeError(
                "differential evolution: the replayed generation differs from the asked one"
            )
        return costs


class DifferentialEvolution(Optimizer):
    """SciPy's differential evolution driven one generation at a time (ask/tell).

    ``DifferentialEvolutionSolver(func, [(0, 1)] * d, vectorized=True, updating="deferred",
    polish=False, init="sobol", rng=default_rng(seed), ...)``. The first ``ask`` returns the
    Sobol initial population, each later one the trial population of the next generation;
    ``tell`` completes the generation with SciPy's greedy selection. How the solver is driven
    without a thread is described in the module docstring.

    Options (passed to SciPy): ``strategy`` ("best1bin"), ``mutation`` ((0.5, 1)),
    ``recombination`` (0.7), ``tol`` (0.01), ``atol`` (0). ``done`` when SciPy's convergence
    test ``std(energies) <= atol + tol * |mean(energies)|`` holds after a generation.
    Population: SciPy's Sobol initialisation needs a power of two, so the requested ``popsize``
    (points per generation) is rounded up to a power of two (and to at least ``d``); the actual
    size is :attr:`popsize`. Default 32 (for d <= 16): on the test functions at 4,000
    evaluations (20 seeds) 16 converged fastest on the unimodal ones but missed Rastrigin's
    global basin more often, and 64 or more (SciPy's default is 15 d) had not converged on the
    10-dimensional sphere (median 1.6e-3 at 64, 1.3e-1 at 128, against 9e-8 at 32).

    Pickling stores :meth:`checkpoint` (the solver holds a closure that cannot be pickled);
    unpickling rebuilds the optimizer from the seed and replays the told costs.

    Parameters
    ----------
    dim : int
        Dimension ``d`` of the unit cube.
    rng : int, SeedSequence or Generator
        Explicit seed (required; :func:`seed_sequence`).
    popsize : int
        Points per generation (rounded up to a power of two).
    options : dict
        The method's options, complete and normalised: ``normalise_options({**defaults,
        **given})``. :func:`make_optimizer` builds it so (and checks the names), the way to
        construct an optimizer.

    Attributes
    ----------
    solver : scipy.optimize._differentialevolution.DifferentialEvolutionSolver
        The underlying SciPy solver (property).
    defaults : dict
        The options' defaults (class attribute).
    method, dim, popsize, history_of_costs
        As in :class:`Optimizer`.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer
    >>> opt = make_optimizer("de", 2, rng=0, popsize=10)
    >>> opt.popsize  # a power of two
    16
    >>> while not opt.done:
    ...     U = opt.ask()
    ...     opt.tell(((U - 0.3) ** 2).sum(axis=1))
    >>> opt.stop_reason.startswith("converged"), opt.solver.population.shape
    (True, (16, 2))
    """

    method = "de"
    defaults: ClassVar[dict[str, Any]] = {
        "strategy": "best1bin",
        "mutation": (0.5, 1.0),
        "recombination": 0.7,
        "tol": 0.01,
        "atol": 0.0,
    }

    @staticmethod
    def default_popsize(dim: int) -> int:
        """32 points per generation for d <= 16, else ``2 * dim`` (then a power of two)."""
        return max(32, 2 * dim)

    @classmethod
    def normalise_options(cls, o: dict[str, Any]) -> dict[str, Any]:
        """Check the complete options ``o`` (defaults merged in) and return them as plain,
        JSON-ready values (ConfigError naming ``tuning.<option>`` for a bad one)."""
        from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

        strategies = sorted(getattr(DifferentialEvolutionSolver, "_binomial", {})) + sorted(
            getattr(DifferentialEvolutionSolver, "_exponential", {})
        )
        if not isinstance(o["strategy"], str) or (strategies and o["strategy"] not in strategies):
            raise ConfigError("tuning.strategy", o["strategy"], f"must be one of {strategies}")
        mutation = o["mutation"]
        if isinstance(mutation, list | tuple | np.ndarray):
            if len(mutation) != 2:
                raise ConfigError("tuning.mutation", mutation, "must be a number or (min, max)")
            lo = _real_option("tuning.mutation", mutation[0], low=0.0, high=2.0)
            hi = _real_option("tuning.mutation", mutation[1], low=0.0, high=2.0)
            if not (lo < hi < 2.0):
                raise ConfigError("tuning.mutation", list(mutation), "need min < max < 2")
            mutation = [lo, hi]
        else:
            mutation = _real_option("tuning.mutation", mutation, low=0.0, high=2.0)
            if mutation >= 2.0:
                raise ConfigError("tuning.mutation", mutation, "must be < 2")
        return {
            "strategy": o["strategy"],
            "mutation": mutation,
            "recombination": _real_option(
                "tuning.recombination", o["recombination"], low=0.0, high=1.0
            ),
            "tol": _real_option("tuning.tol", o["tol"], low=0.0),
            "atol": _real_option("tuning.atol", o["atol"], low=0.0),
        }

    def __init__(self, dim: int, *, rng: Any, popsize: int, options: dict[str, Any]):
        from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

        super().__init__(dim, rng, popsize, options)
        o = options
        target = 2 ** math.ceil(math.log2(max(popsize, 5)))
        mutation = tuple(o["mutation"]) if isinstance(o["mutation"], list) else o["mutation"]
        self._oracle = _Oracle()
        self._solver = DifferentialEvolutionSolver(
            self._oracle,
            [(0.0, 1.0)] * dim,
            strategy=o["strategy"],
            popsize=max(1, target // dim),  # SciPy: max(5, popsize * d), then a power of two
            tol=o["tol"],
            atol=o["atol"],
            mutation=mutation,
            recombination=o["recombination"],
            **_seed_keyword(DifferentialEvolutionSolver, np.random.default_rng(self._seed)),
            maxiter=np.iinfo(np.int32).max,
            maxfun=np.inf,
            polish=False,
            init="sobol",
            updating="deferred",
            vectorized=True,
        )
        self.popsize = int(self._solver.num_population_members)
        self._next: np.ndarray | None = None
        self._advance()

    def _advance(self) -> None:
        """Complete every generation the queued costs allow, then find the next batch."""
        while True:
            probe, oracle = copy.deepcopy((self._solver, self._oracle))
            try:
                next(probe)
            except _NeedCosts as need:
                self._next = need.X
                return
            except StopIteration:  # pragma: no cover - maxfun is infinite
                self._stop_reason = "SciPy's solver stopped"
                return
            self._solver, self._oracle = probe, oracle
            if self._solver.converged():
                self._stop_reason = (
                    f"converged: std(energies) <= atol + tol * |mean| "
                    f"(tol = {self._options['tol']:g}, atol = {self._options['atol']:g})"
                )
                return

    def _ask(self) -> np.ndarray:
        assert self._next is not None
        return self._next

    def _tell(self, X: Any, costs: np.ndarray) -> None:
        self._oracle.queue.append((np.asarray(X, dtype=float), costs.copy()))
        self._next = None
        self._advance()

    @property
    def solver(self) -> Any:
        """The underlying SciPy solver (population in ``solver.population``)."""
        return self._solver

    def __getstate__(self) -> dict[str, Any]:
        return {"checkpoint": self.checkpoint(), "pending": self._pending is not None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        rebuilt = restore_optimizer(state["checkpoint"])
        self.__dict__.update(rebuilt.__dict__)
        if state["pending"]:
            self.ask()


# ----------------------------------------------------------------------------- random
class RandomSearch(Optimizer):
    """The baseline: Sobol or uniform points in the unit cube, one batch per ``ask``.

    ``sampler="sobol"`` (default): ``scipy.stats.qmc.Sobol(d, scramble=True, rng=...)``, drawn
    in consecutive batches (the balance properties hold for totals that are powers of two, so
    the default batch is 64); ``sampler="uniform"``: ``rng.random((n, d))``. Over a log-scaled
    :class:`~adaptquad.space.SearchSpace` either is log-uniform in the gains. No termination.

    Parameters
    ----------
    dim : int
        Dimension ``d`` of the unit cube.
    rng : int, SeedSequence or Generator
        Explicit seed (required; :func:`seed_sequence`).
    popsize : int
        Points per generation (default 64).
    options : dict
        The method's options, complete and normalised: ``normalise_options({**defaults,
        **given})``. :func:`make_optimizer` builds it so (and checks the names), the way to
        construct an optimizer.

    Attributes
    ----------
    defaults : dict
        The options' defaults (class attribute).
    method, dim, popsize, history_of_costs
        As in :class:`Optimizer`.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer
    >>> opt = make_optimizer("random", 2, rng=0, popsize=8)
    >>> U = opt.ask()
    >>> opt.tell(((U - 0.3) ** 2).sum(axis=1))
    >>> opt.ask().shape, bool((opt.ask() != U).any())  # the next 8 Sobol points
    ((8, 2), True)
    """

    method = "random"
    defaults: ClassVar[dict[str, Any]] = {"sampler": "sobol"}

    @staticmethod
    def default_popsize(dim: int) -> int:
        """64 points per batch."""
        return 64

    @classmethod
    def normalise_options(cls, o: dict[str, Any]) -> dict[str, Any]:
        """Check the complete options ``o`` (defaults merged in) and return them as plain,
        JSON-ready values (ConfigError naming ``tuning.<option>`` for a bad one)."""
        return {"sampler": _choice_option("tuning.sampler", o["sampler"], ("sobol", "uniform"))}

    def __init__(self, dim: int, *, rng: Any, popsize: int, options: dict[str, Any]):
        super().__init__(dim, rng, popsize, options)
        g = np.random.default_rng(self._seed)
        if options["sampler"] == "sobol":
            from scipy.stats import qmc

            self._sobol = qmc.Sobol(dim, scramble=True, **_seed_keyword(qmc.Sobol, g))
            self._g = None
        else:
            self._sobol = None
            self._g = g

    def _ask(self) -> np.ndarray:
        if self._sobol is not None:
            import warnings

            with warnings.catch_warnings():  # batches that are not powers of two are fine here
                warnings.simplefilter("ignore", UserWarning)
                return self._sobol.random(self.popsize)
        return self._g.random((self.popsize, self.dim))

    def _tell(self, X: Any, costs: np.ndarray) -> None:
        pass


# ----------------------------------------------------------------------------- factory
#: method name -> optimizer class (``tuning.method``).
METHODS: dict[str, type[Optimizer]] = {
    "paper-pso": PaperPSO,
    "spso": StandardPSO,
    "cmaes": CMAES,
    "de": DifferentialEvolution,
    "random": RandomSearch,
}

_MIN_POPSIZE = {"paper-pso": 1, "spso": 2, "cmaes": 2, "de": 5, "random": 1}


def make_optimizer(
    method: str, dim: int, *, rng: RngLike, popsize: int | None = None, **options: Any
) -> Optimizer:
    """Build an ask/tell optimizer working in ``[0, 1]^dim``.

    Parameters
    ----------
    method : {"paper-pso", "spso", "cmaes", "de", "random"}
        See the module docstring.
    dim : int
        Dimension of the search space (>= 1).
    rng : int, SeedSequence or Generator
        Explicit seed (required); see :func:`seed_sequence`.
    popsize : int, optional
        Points per generation (the initial one for ``cmaes``; rounded up to a power of two for
        ``de``). ``None`` takes the method's default (``type(opt).default_popsize(dim)``).
    **options
        Method options, listed in each class's docstring and its ``defaults``.

    Returns
    -------
    Optimizer
        An instance of ``METHODS[method]``, nothing asked yet.

    Raises
    ------
    ConfigError
        ``tuning.method`` for an unknown method, ``tuning.dim``, ``tuning.popsize``,
        ``tuning.options`` for an option the method does not have, ``tuning.<option>`` for a bad
        option value, ``rng`` for a missing seed.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer
    >>> opt = make_optimizer("cmaes", 3, rng=0, sigma0=0.2)
    >>> type(opt).__name__, opt.popsize, opt.ask().shape  # cma's 4 + floor(3 ln 3)
    ('CMAES', 7, (7, 3))
    >>> make_optimizer("spso", 2, rng=0, sigma0=0.2)
    Traceback (most recent call last):
        ...
    adaptquad.errors.ConfigError: tuning.options = ['sigma0']: not options of method 'spso'; ...
    """
    if method not in METHODS:
        raise ConfigError("tuning.method", method, f"must be one of {list(METHODS)}")
    cls = METHODS[method]
    dim = _int_option("tuning.dim", dim, 1)
    unknown = sorted(set(options) - set(cls.defaults))
    if unknown:
        raise ConfigError(
            "tuning.options",
            unknown,
            f"not options of method {method!r}; allowed: {sorted(cls.defaults)}",
        )
    requested = _int_option("tuning.popsize", popsize, _MIN_POPSIZE[method], allow_none=True)
    opts = cls.normalise_options({**cls.defaults, **options})
    n = requested if requested is not None else cls.default_popsize(dim)
    return cls(dim, rng=rng, popsize=n, options=opts)


def restore_optimizer(state: Mapping[str, Any], *, verify: bool = True) -> Optimizer:
    """Rebuild an optimizer from :meth:`Optimizer.checkpoint` by replaying its told costs.

    Parameters
    ----------
    state : mapping
        A checkpoint (possibly after a JSON round trip).
    verify : bool, default True
        Check every replayed generation against the stored digest.

    Returns
    -------
    Optimizer
        In the state it had when the checkpoint was taken (no pending ``ask``).

    Raises
    ------
    ConfigError
        ``checkpoint`` for a malformed checkpoint.
    RuntimeError
        If a replayed generation differs from the one originally asked (another library version
        or platform would continue differently).

    Examples
    --------
    >>> import json
    >>> from adaptquad.optimizers import make_optimizer, restore_optimizer
    >>> opt = make_optimizer("spso", 2, rng=3)
    >>> for _ in range(4):
    ...     U = opt.ask()
    ...     opt.tell(((U - 0.3) ** 2).sum(axis=1))
    >>> again = restore_optimizer(json.loads(json.dumps(opt.checkpoint())))
    >>> again.n_generations, again.best_cost == opt.best_cost
    (4, True)
    >>> bool((again.ask() == opt.ask()).all())  # it continues as the original would
    True
    """
    try:
        if state["version"] != CHECKPOINT_VERSION:
            raise ConfigError(
                "checkpoint.version", state["version"], f"must be {CHECKPOINT_VERSION}"
            )
        seed = state["seed"]
        ss = np.random.SeedSequence(seed["entropy"], spawn_key=tuple(seed["spawn_key"]))
        opt = make_optimizer(
            state["method"], state["dim"], rng=ss, popsize=state["popsize"], **state["options"]
        )
        costs = state["costs"]
        digests = state["digests"]
    except (KeyError, TypeError) as e:
        raise ConfigError(
            "checkpoint", type(state).__name__, f"malformed checkpoint ({e})"
        ) from None
    if len(digests) != len(costs):
        raise ConfigError("checkpoint", len(costs), "needs one digest per generation")
    for g, (c, dg) in enumerate(zip(costs, digests, strict=True)):
        X = opt.ask()
        if verify and _digest(X) != dg:
            raise RuntimeError(
                f"checkpoint replay: generation {g} proposes other points than the original run "
                "(different library version or platform?)"
            )
        opt.tell([math.inf if v is None else v for v in c])
    return opt


# ----------------------------------------------------------------------------- drivers
def run_optimizer(
    opt: Optimizer,
    f: Callable[[np.ndarray], Any],
    budget: int,
    *,
    truncate: bool = True,
    callback: Callable[[Optimizer], Any] | None = None,
) -> OptimizeResult:
    """Loop ask / evaluate / tell until ``budget`` evaluations or the optimizer is done.

    Parameters
    ----------
    opt : Optimizer
        Fresh or already started (e.g. restored): evaluations it has already been told count
        toward the budget, so a resumed run ends at the same total.
    f : callable
        ``f(U) -> costs``: a whole generation ``U`` of shape ``(n, d)`` in the unit cube to
        ``n`` costs (non-finite allowed).
    budget : int
        Total number of evaluations (>= 1).
    truncate : bool, default True
        If the next generation does not fit in the remaining budget, evaluate only its first
        ``remaining`` points: they count for the result, the optimizer is not told (it keeps
        the generation pending) and ``nfev == budget`` exactly. With ``False`` the last
        generation is evaluated whole and ``nfev`` may exceed the budget by less than a
        generation.
    callback : callable, optional
        ``callback(opt)`` after every told generation; returning ``True`` stops the run.

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``x`` (unit cube, ``None`` if no finite cost), ``fun``, ``nfev``, ``nit`` (told
        generations), ``history_nfev`` and ``history_best`` (best-so-far after every
        generation, from the optimizer's first one), ``message``, ``success`` (a finite cost
        was found), ``method``, ``stop_reason``.

    Raises
    ------
    ConfigError
        ``tuning.budget`` unless it is an integer >= 1; ``costs`` when ``f`` does not return
        one cost per point.

    Examples
    --------
    >>> from adaptquad.optimizers import make_optimizer, run_optimizer
    >>> opt = make_optimizer("de", 3, rng=0)  # 32 points per generation
    >>> res = run_optimizer(opt, lambda U: ((U - 0.3) ** 2).sum(axis=1), 200)
    >>> res.nfev, res.nit, opt.n_evaluations  # 6 told generations + 8 points of the 7th
    (200, 6, 192)
    >>> res.history_nfev.tolist()[-2:], res.message
    ([192, 200], 'budget of 200 evaluations spent')
    """
    budget = _int_option("tuning.budget", budget, 1)
    message = f"budget of {budget} evaluations spent"
    x_best, f_best = opt.best_position, opt.best_cost
    extra = 0
    while opt.n_evaluations < budget:
        if opt.done:
            message = f"optimizer stopped: {opt.stop_reason}"
            break
        U = opt.ask()
        remaining = budget - opt.n_evaluations
        if truncate and U.shape[0] > remaining:
            c = _costs(f(U[:remaining]), remaining)
            i = int(np.argmin(c))
            if c[i] < f_best:
                x_best, f_best = U[i].copy(), float(c[i])
            extra = remaining
            break
        opt.tell(_costs(f(U), U.shape[0]))
        if opt.best_cost < f_best:
            x_best, f_best = opt.best_position, opt.best_cost
        if callback is not None and callback(opt) is True:
            message = "stopped by the callback"
            break
    nfev_hist = np.cumsum([c.size for c in opt.history_of_costs])
    best_hist = (
        np.minimum.accumulate([float(np.min(c)) for c in opt.history_of_costs])
        if (opt.history_of_costs)
        else np.array([])
    )
    if extra:
        nfev_hist = np.append(nfev_hist, opt.n_evaluations + extra)
        best_hist = np.append(best_hist, f_best)
    return OptimizeResult(
        x=x_best,
        fun=f_best,
        nfev=opt.n_evaluations + extra,
        nit=opt.n_generations,
        history_nfev=np.asarray(nfev_hist, dtype=int),
        history_best=np.asarray(best_hist, dtype=float),
        message=message,
        success=bool(math.isfinite(f_best)),
        method=opt.method,
        stop_reason=opt.stop_reason,
    )


def _costs(values: Any, n: int) -> np.ndarray:
    c = np.array(values, dtype=float)
    if c.shape != (n,):
        raise ConfigError("costs", np.shape(values), f"the objective must return {n} costs")
    c[~np.isfinite(c)] = np.inf
    return c


def minimize(
    f: Callable[[np.ndarray], Any],
    space: SearchSpace,
    method: str,
    budget: int,
    *,
    rng: RngLike,
    popsize: int | None = None,
    truncate: bool = True,
    **options: Any,
) -> OptimizeResult:
    """Minimise a vectorised cost of the gains over a :class:`SearchSpace`.

    Parameters
    ----------
    f : callable
        ``f(X) -> costs`` with ``X`` of shape ``(n, d)`` in gains (not the unit cube).
    space : SearchSpace
        The box and its scales.
    method, rng, popsize, **options
        As for :func:`make_optimizer`.
    budget, truncate
        As for :func:`run_optimizer`.

    Returns
    -------
    scipy.optimize.OptimizeResult
        As :func:`run_optimizer`, with ``x`` in gains, ``x_unit`` in the cube and ``gains``
        (``{name: value}``) added, and ``optimizer`` (for checkpoints or continuing).

    Examples
    --------
    >>> import numpy as np
    >>> from adaptquad.optimizers import minimize
    >>> from adaptquad.space import SearchSpace
    >>> space = SearchSpace(["lambda", "k_d"], [0.1, 0.1], [10.0, 10.0], scale="log")
    >>> res = minimize(lambda X: (np.log10(X) ** 2).sum(axis=1), space, "cmaes", 400, rng=0)
    >>> {k: round(v, 3) for k, v in res.gains.items()}, res.nfev  # the optimum: 1, 1
    ({'lambda': 1.0, 'k_d': 1.0}, 400)
    >>> res.x_unit.round(3).tolist()  # the middle of the log-scaled box
    [0.5, 0.5]
    """
    opt = make_optimizer(method, space.dim, rng=rng, popsize=popsize, **options)
    res = run_optimizer(opt, lambda U: f(space.to_gains(U)), budget, truncate=truncate)
    res.x_unit = res.x
    res.x = None if res.x is None else space.to_gains(res.x)
    res.gains = None if res.x is None else space.gains_dict(res.x)
    res.optimizer = opt
    return res
