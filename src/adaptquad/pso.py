"""Particle swarm optimisation exactly as in section 3.2 of the paper (eqs. 32-39, Steps 1-8).

Paper symbol -> code name:

==========================  =====================================================
``m`` (dimension)           ``dim``
``n``, ``n_pop``            ``n_particles``
``X_j(t)``, ``pop(t)``      ``positions[j]``, ``positions`` (eqs. 32-33)
``V_j(t)``, ``V(t)``        ``velocities[j]``, ``velocities`` (eqs. 34-35)
``w(t)``, ``w(0)``          ``inertia``, ``w0``
``alpha``                   ``alpha`` (inertia weight damping ratio, Step 3)
``xi_1``, ``xi_2``          ``xi1``, ``xi2`` (personal / global learning coefficients)
``r_1``, ``r_2``            ``r1``, ``r2`` (uniform in [0, 1), per particle and dimension)
``X_j^best(t)``             ``personal_best_position[j]`` (eq. 36)
``J(X_j^best(t))``          ``personal_best_cost[j]``
``X^gbest(t)``              ``best_position`` (eq. 37), cost ``best_cost``
``t``, ``max(t)``           ``iteration``, ``max_iter``
==========================  =====================================================

The paper's settings (section 4.3) are the defaults: 8 particles, 100 iterations, w(0) = 1,
alpha = 0.99, xi_1 = xi_2 = 2, i.e. 8 + 100 * 8 = 808 function evaluations.

Two points the paper leaves open are fixed here (see :class:`ParticleSwarm`): what happens at
the walls of the search box, and how non-finite costs are treated.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult

from .errors import ConfigError

__all__ = ["PSOResult", "ParticleSwarm", "pso_minimize", "check_box"]


def _check_real(name: str, value: object, *, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(name, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(name, value, "must be finite (no NaN or infinity)")
    if minimum is not None and v < minimum:
        raise ConfigError(name, value, f"must be >= {minimum:g}")
    return v


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigError(name, value, f"must be an integer >= {minimum}")
    if value < minimum:
        raise ConfigError(name, value, f"must be an integer >= {minimum}")
    return int(value)


def check_box(lower: Any, upper: Any, field_name: str = "bounds") -> tuple[np.ndarray, np.ndarray]:
    """Validate a search box and return ``(lower, upper)`` as 1-D float arrays.

    Parameters
    ----------
    lower, upper : array_like, shape (dim,)
        The box's corners.
    field_name : str, default "bounds"
        The field named in the error message (``"tuning.box"``, ...).

    Returns
    -------
    lower, upper : numpy.ndarray of float, shape (dim,)
        Copies of the corners.

    Raises
    ------
    ConfigError
        Naming ``field_name`` unless both are non-empty 1-D, same length, finite and
        ``lower < upper`` component-wise.

    Examples
    --------
    >>> from adaptquad.pso import check_box
    >>> lo, hi = check_box([0, 0], [1, 2])
    >>> lo.tolist(), hi.tolist()
    ([0.0, 0.0], [1.0, 2.0])
    >>> check_box([0, 1], [1, 1], "tuning.box")
    Traceback (most recent call last):
        ...
    adaptquad.errors.ConfigError: tuning.box = [[0, 1], [1, 1]]: each lower bound must be ...
    """
    try:
        lo = np.array(lower, dtype=float)
        hi = np.array(upper, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field_name, (lower, upper), "must be numbers") from None
    shown = (np.asarray(lower).tolist(), np.asarray(upper).tolist())
    if lo.ndim != 1 or hi.shape != lo.shape or lo.size == 0:
        raise ConfigError(field_name, shown, "lower and upper must be 1-D of the same length >= 1")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ConfigError(field_name, shown, "must be finite (no NaN or infinity)")
    if not np.all(lo < hi):
        raise ConfigError(field_name, shown, "each lower bound must be < its upper bound")
    return lo, hi


@dataclass
class PSOResult:
    """Outcome of one PSO run (SciPy-like), as :meth:`ParticleSwarm.result` returns it.

    Parameters
    ----------
    x : numpy.ndarray, shape (dim,)
        Global best position ``X^gbest`` (eq. 37).
    fun : float
        Its cost (``inf`` if no finite cost was ever seen).
    nit : int
        Iterations performed (Steps 2-7), not counting the initial evaluation.
    nfev : int
        Number of cost evaluations, ``n_particles * (nit + 1)``.
    history_best_cost : numpy.ndarray, shape (nit + 1,)
        Best cost after the initial evaluation and after each iteration (non-increasing).
    history_positions : numpy.ndarray, shape (nit + 1, n_particles, dim)
        Every evaluated position, initial population first.
    history_costs : numpy.ndarray, shape (nit + 1, n_particles)
        The corresponding costs (non-finite values stored as ``inf``).
    message : str, default ""
        Why the run ended.
    success : bool, default True
        Whether a finite cost was found.

    Attributes
    ----------
    x : numpy.ndarray, shape (dim,)
        As above.
    fun : float
        As above.
    nit, nfev : int
        As above.
    history_best_cost, history_positions, history_costs : numpy.ndarray
        As above.
    message : str
        As above.
    success : bool
        As above.

    Examples
    --------
    >>> from adaptquad.pso import pso_minimize
    >>> res = pso_minimize(lambda x: float((x ** 2).sum()), [(-1, 1), (-1, 1)], max_iter=20,
    ...                    rng=0)
    >>> res.nit, res.nfev, res.history_positions.shape, res.history_costs.shape
    (20, 168, (21, 8, 2), (21, 8))
    >>> bool(res.fun == res.history_best_cost[-1] == res.history_costs.min()), res.success
    (True, True)
    """

    x: np.ndarray
    fun: float
    nit: int
    nfev: int
    history_best_cost: np.ndarray
    history_positions: np.ndarray
    history_costs: np.ndarray
    message: str = ""
    success: bool = True


class ParticleSwarm:
    """Ask/tell PSO following the paper's Steps 1-8.

    Step 1 (constructor + first ``tell``): positions ``X_j(0)`` drawn uniformly in the box with
    ``rng.uniform(lower, upper, size=(n, dim))``, velocities zero; after they are evaluated each
    particle is its own personal best and the global best is the best of them.

    Each later ``ask()`` performs Steps 2-5: ``w(t) = alpha * w(t-1)`` (so the first move uses
    ``w0 * alpha``), draws ``r1 = rng.random((n, dim))`` then ``r2 = rng.random((n, dim))``,
    updates the velocities with eq. 38 (using the personal and global bests of ``t-1``) and the
    positions with eq. 39. ``tell(costs)`` is Steps 6-7: a personal best is replaced only when the
    new cost is strictly lower, and the global best is the personal best of lowest cost (first
    particle on ties).

    Bound handling (not specified in the paper): after eq. 39 positions are clipped to the box
    ``[lower, upper]``, and each velocity component of a particle that ends at a wall (clipped,
    or exactly on the bound) is set to zero, so the particle does not keep pushing outward. Hence
    every evaluated position lies inside the box.

    Non-finite costs: ``nan``, ``+inf`` and ``-inf`` are all treated as ``+inf`` (stored as such
    in ``history_costs``) and therefore never become a personal or global best.

    Parameters
    ----------
    lower, upper : array_like (dim,)
        Search box, finite, ``lower < upper``.
    n_particles : int
        Population size ``n``.
    w0, alpha, xi1, xi2 : float
        ``w(0)``, inertia damping ratio, personal and global learning coefficients.
    rng : int, SeedSequence, Generator or None
        Normalised with :func:`numpy.random.default_rng`. All randomness of the swarm comes
        from this generator, in the order stated above.

    Attributes
    ----------
    lower, upper : numpy.ndarray, shape (dim,)
        The search box.
    dim : int
        ``m``, the dimension.
    n_particles : int
        ``n``.
    w0, alpha, xi1, xi2 : float
        As given.
    rng : numpy.random.Generator
        The swarm's generator.
    positions, velocities : numpy.ndarray, shape (n, dim)
        ``X_j(t)`` and ``V_j(t)``, the positions last asked and their velocities.
    inertia : float
        ``w(t)``.
    iteration : int
        ``t``: iterations told after the initial evaluation.
    n_evaluations : int
        Costs told so far.
    personal_best_position : numpy.ndarray, shape (n, dim)
        ``X_j^best(t)`` (eq. 36).
    personal_best_cost : numpy.ndarray, shape (n,)
        ``J(X_j^best(t))``, ``inf`` before the first ``tell``.
    best_position : numpy.ndarray, shape (dim,)
        ``X^gbest(t)`` (eq. 37; property).
    best_cost : float
        Its cost (property).
    history_best_cost, history_positions, history_costs : list
        Per told generation: the best cost, the positions and their costs.

    See Also
    --------
    pso_minimize : The whole run (Steps 1-8) on a cost function.
    adaptquad.optimizers.PaperPSO : This swarm behind the optimizers' ask/tell protocol.

    Examples
    --------
    Ask for positions, evaluate them, tell their costs: Step 1, then one iteration per pair.

    >>> from adaptquad.pso import ParticleSwarm
    >>> swarm = ParticleSwarm([-1.0, -1.0], [1.0, 1.0], n_particles=8, rng=0)
    >>> for _ in range(1 + 30):
    ...     X = swarm.ask()  # (8, 2) positions
    ...     swarm.tell((X ** 2).sum(axis=1))
    >>> swarm.iteration, swarm.n_evaluations, round(swarm.inertia, 4)  # w(30) = 0.99^30
    (30, 248, 0.7397)
    >>> bool(swarm.best_cost < 1e-2), swarm.result().nfev
    (True, 248)
    """

    def __init__(
        self,
        lower: Any,
        upper: Any,
        *,
        n_particles: int = 8,
        w0: float = 1.0,
        alpha: float = 0.99,
        xi1: float = 2.0,
        xi2: float = 2.0,
        rng: int | np.random.SeedSequence | np.random.Generator | None = None,
    ):
        self.lower, self.upper = check_box(lower, upper)
        self.n_particles = _check_int("n_particles", n_particles, 1)
        self.w0 = _check_real("w0", w0)
        self.alpha = _check_real("alpha", alpha)
        self.xi1 = _check_real("xi1", xi1, minimum=0.0)
        self.xi2 = _check_real("xi2", xi2, minimum=0.0)
        self.rng = np.random.default_rng(rng)
        n, dim = self.n_particles, self.lower.size
        self.dim = dim
        # Step 1: random initial population, zero velocities, counter t = 0.
        self.positions = self.rng.uniform(self.lower, self.upper, size=(n, dim))
        self.velocities = np.zeros((n, dim))
        self.inertia = self.w0
        self.iteration = 0
        self.n_evaluations = 0
        self.personal_best_position = self.positions.copy()
        self.personal_best_cost = np.full(n, np.inf)
        self._best_index = 0
        self._pending = True  # self.positions are waiting for their costs
        self.history_best_cost: list[float] = []
        self.history_positions: list[np.ndarray] = []
        self.history_costs: list[np.ndarray] = []

    @property
    def best_position(self) -> np.ndarray:
        """Global best position ``X^gbest`` (eq. 37)."""
        return self.personal_best_position[self._best_index].copy()

    @property
    def best_cost(self) -> float:
        """Cost of the global best (``inf`` before the first ``tell``)."""
        return float(self.personal_best_cost[self._best_index])

    def ask(self) -> np.ndarray:
        """Return a copy of the positions to evaluate next, shape ``(n, dim)``.

        The first call returns the initial population. After a ``tell``, the next call moves the
        swarm (Steps 2-5). Calling ``ask`` again before ``tell`` returns the same positions.
        """
        if not self._pending:
            self._move()
            self._pending = True
        return self.positions.copy()

    @np.errstate(all="ignore")  # extreme settings: non-finite positions are clipped to the box
    def _move(self) -> None:
        n, dim = self.n_particles, self.dim
        self.inertia = self.alpha * self.inertia  # Step 3
        r1 = self.rng.random((n, dim))
        r2 = self.rng.random((n, dim))
        x_prev = self.positions
        gbest = self.personal_best_position[self._best_index]
        v = (
            self.inertia * self.velocities
            + r1 * self.xi1 * (self.personal_best_position - x_prev)
            + r2 * self.xi2 * (gbest - x_prev)
        )  # eq. 38
        x = v + x_prev  # eq. 39
        # Bound handling: clip to the box and stop the velocity component at a wall.
        x = np.clip(np.nan_to_num(x, nan=np.inf), self.lower, self.upper)
        v[(x <= self.lower) | (x >= self.upper)] = 0.0
        self.positions = x
        self.velocities = v

    def tell(self, costs: Any) -> None:
        """Give the costs of the positions returned by the last :meth:`ask` (Steps 6-7)."""
        if not self._pending:
            raise RuntimeError("tell() called twice without ask() in between")
        c = np.array(costs, dtype=float)
        if c.shape != (self.n_particles,):
            raise ConfigError(
                "costs", np.shape(costs), f"must hold one cost per particle ({self.n_particles})"
            )
        c[~np.isfinite(c)] = np.inf  # nan / -inf / inf never become a best
        if self.n_evaluations > 0:
            self.iteration += 1  # Step 2 (counted when the moved swarm has been evaluated)
        better = c < self.personal_best_cost  # strict: Step 7, individual best
        self.personal_best_cost[better] = c[better]
        self.personal_best_position[better] = self.positions[better]
        self._best_index = int(np.argmin(self.personal_best_cost))  # first index on ties
        self.n_evaluations += self.n_particles
        self._pending = False
        self.history_best_cost.append(self.best_cost)
        self.history_positions.append(self.positions.copy())
        self.history_costs.append(c)

    def result(self, message: str = "", success: bool | None = None) -> PSOResult:
        """Snapshot of the run so far as a :class:`PSOResult` (RuntimeError before the first
        ``tell``); ``success`` defaults to "a finite cost was found"."""
        if self.n_evaluations == 0:
            raise RuntimeError("no population has been evaluated yet")
        return PSOResult(
            x=self.best_position,
            fun=self.best_cost,
            nit=self.iteration,
            nfev=self.n_evaluations,
            history_best_cost=np.array(self.history_best_cost),
            history_positions=np.array(self.history_positions),
            history_costs=np.array(self.history_costs),
            message=message,
            success=bool(np.isfinite(self.best_cost)) if success is None else success,
        )


def pso_minimize(
    func: Callable[..., Any],
    bounds: Sequence[Sequence[float]],
    *,
    n_particles: int = 8,
    max_iter: int = 100,
    w0: float = 1.0,
    alpha: float = 0.99,
    xi1: float = 2.0,
    xi2: float = 2.0,
    rng: int | np.random.SeedSequence | np.random.Generator | None = None,
    vectorized: bool = False,
    callback: Callable[[OptimizeResult], Any] | None = None,
    thresholds: bool = False,
) -> PSOResult:
    """Minimise ``func`` over a box with the paper's PSO (Steps 1-8).

    Parameters
    ----------
    func : callable
        ``func(x) -> float`` with ``x`` of shape ``(dim,)``; if ``vectorized``,
        ``func(X) -> (n,)`` with the whole swarm ``X`` of shape ``(n, dim)``. If ``thresholds``,
        a second argument is passed: the current personal-best cost of the particle (a scalar,
        or the ``(n,)`` array if vectorized; ``inf`` on the initial evaluation). ``func`` may
        stop evaluating a particle early and return any value ``>= pbest`` for it: such a value
        never replaces a personal best, so the run is unchanged.
    bounds : sequence of (low, high)
        One pair per dimension, finite, ``low < high``.
    n_particles : int, default 8
        Particles ``n`` (section 4.3 of the paper, as the other defaults).
    max_iter : int, default 100
        Iterations ``max(t)`` after the initial evaluation (Step 8).
    w0, alpha, xi1, xi2 : float, default 1.0, 0.99, 2.0, 2.0
        ``w(0)``, the inertia damping ratio, the personal and global learning coefficients
        (eq. 38).
    rng : int, SeedSequence, Generator or None
        Source of randomness (see :class:`ParticleSwarm`).
    vectorized : bool, default False
        Call ``func`` once per iteration on the whole swarm.
    callback : callable, optional
        ``callback(intermediate_result)`` after every iteration, with ``x``, ``fun``, ``nit``,
        ``nfev`` attributes; returning ``True`` stops the run.
    thresholds : bool, default False
        Pass the personal-best costs to ``func`` (see ``func``).

    Returns
    -------
    PSOResult
        The global best, its cost and the whole history; ``message`` says why the run ended.

    Raises
    ------
    ConfigError
        Naming ``bounds``, ``max_iter`` or a PSO setting that is out of range.

    Examples
    --------
    >>> from adaptquad.pso import pso_minimize
    >>> res = pso_minimize(lambda X: (X ** 2).sum(axis=1), [(-1, 1), (-1, 1)], max_iter=50,
    ...                    rng=0, vectorized=True)
    >>> res.nit, res.nfev, bool(res.fun < 1e-2), res.message
    (50, 408, True, 'Maximum number of iterations reached.')
    >>> res = pso_minimize(lambda X: (X ** 2).sum(axis=1), [(-1, 1), (-1, 1)], rng=0,
    ...                    vectorized=True, callback=lambda r: r.nit >= 5)
    >>> res.nit, res.message
    (5, 'Stopped by the callback.')
    """
    try:
        b = np.array(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("bounds", bounds, "must be a sequence of (low, high) pairs") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
        raise ConfigError("bounds", bounds, "must be a non-empty sequence of (low, high) pairs")
    max_iter = _check_int("max_iter", max_iter, 0)
    swarm = ParticleSwarm(
        b[:, 0], b[:, 1], n_particles=n_particles, w0=w0, alpha=alpha, xi1=xi1, xi2=xi2, rng=rng
    )

    def evaluate(X: np.ndarray) -> np.ndarray:
        pbest = swarm.personal_best_cost.copy()
        if vectorized:
            out = func(X, pbest) if thresholds else func(X)
            return np.asarray(out, dtype=float)
        if thresholds:
            return np.array([func(x, p) for x, p in zip(X, pbest, strict=True)], dtype=float)
        return np.array([func(x) for x in X], dtype=float)

    swarm.tell(evaluate(swarm.ask()))  # Step 1
    message = "Maximum number of iterations reached."
    for _ in range(max_iter):  # Step 8
        swarm.tell(evaluate(swarm.ask()))  # Steps 2-7
        if callback is not None:
            info = OptimizeResult(
                x=swarm.best_position,
                fun=swarm.best_cost,
                nit=swarm.iteration,
                nfev=swarm.n_evaluations,
            )
            if callback(info) is True:
                message = "Stopped by the callback."
                break
    return swarm.result(message)
