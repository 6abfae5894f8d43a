"""Search spaces for gain tuning: named parameters in a box, each on a linear or a log scale.

Every optimizer of :mod:`adaptquad.optimizers` works in the unit cube ``[0, 1]^d``; a
:class:`SearchSpace` maps that cube to the gains and back, one coordinate per parameter:

* ``"linear"``: ``x = lower * (1 - u) + upper * u``, i.e. uniform in ``[lower, upper]``;
* ``"log"``: ``x = lower * (upper / lower) ** u``, i.e. log-uniform (requires ``lower > 0``).

Both maps are exact at the corners of the box (``u = 0`` gives ``lower`` and ``u = 1`` gives
``upper`` bit for bit, whatever rounding the formula would otherwise do) and round-trip to a
few ulps. Parameter names are free strings such as ``"lambda"`` or per-channel names such as
``"gamma1.phi"``, so 3 to 12 dimensional spaces use the same code path.

Constants: ``SCALES = ("linear", "log")``, the scales a parameter can have.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import libm
from .errors import ConfigError

__all__ = ["SCALES", "SearchSpace"]

#: The scales a parameter can have.
SCALES = ("linear", "log")


class SearchSpace:
    """A box of named parameters, each on a linear or log scale, mapped to the unit cube.

    The tuners' search space (:func:`adaptquad.robust.space_of` builds a scenario's): the
    optimizers of :mod:`adaptquad.optimizers` propose points ``u`` of ``[0, 1]^d``,
    :meth:`to_gains` maps them to gains, ``x = lower * (1 - u) + upper * u`` on a linear scale
    and ``x = lower * (upper / lower) ** u`` on a log scale (exact at the corners), and
    :meth:`to_unit` maps gains back. Immutable; equal spaces compare equal and hash alike.

    Parameters
    ----------
    names : sequence of str
        Distinct, non-empty parameter names, e.g. ``["lambda", "gamma1", "k_d"]`` or
        ``["lambda.z", "gamma1.phi", ...]``.
    lower, upper : array_like (d,)
        The box: finite, ``lower < upper`` component-wise.
    scale : str or sequence of str, default ``"linear"``
        ``"linear"`` or ``"log"`` for all parameters, or one entry per parameter, or a mapping
        ``{name: scale}`` (names not in it are ``"linear"``). ``"log"`` requires ``lower > 0``.
    field : str, default ``"tuning"``
        Prefix of the field names in error messages (``tuning.names``, ``tuning.box``,
        ``tuning.scale``).

    Raises
    ------
    ConfigError
        ``<field>.names`` for empty, non-string or repeated names; ``<field>.box`` for a box that
        is not finite, has the wrong length or ``lower >= upper``, or a log-scaled parameter
        with ``lower <= 0``; ``<field>.scale`` for an unknown scale or a wrong number of scales.

    Attributes
    ----------
    names : tuple of str
        Parameter names, in coordinate order (property).
    lower, upper : numpy.ndarray, shape (d,)
        The box's corners, read-only (properties).
    scales : tuple of str
        ``"linear"`` or ``"log"`` per parameter (property).
    dim : int
        ``d``, the number of parameters (property).

    Examples
    --------
    >>> from adaptquad.space import SearchSpace
    >>> s = SearchSpace(["lambda", "gamma1", "observer.model"], [1e-2, 1e-2, 0.0],
    ...                 [5e2, 5e2, 1.0], scale=["log", "log", "linear"])
    >>> s
    SearchSpace(lambda: [0.01, 500] log; gamma1: [0.01, 500] log; observer.model: [0, 1] linear)
    >>> s.to_gains([[0.0, 1.0, 0.5], [0.5, 0.5, 0.25]]).round(4).tolist()  # 0.5: sqrt(5)
    [[0.01, 500.0, 0.5], [2.2361, 2.2361, 0.25]]
    >>> s.to_unit([[0.01, 500.0, 0.5]]).tolist()
    [[0.0, 1.0, 0.5]]
    >>> SearchSpace.from_dict(s.as_dict()) == s
    True
    """

    def __init__(
        self,
        names: Sequence[str],
        lower: Any,
        upper: Any,
        scale: str | Sequence[str] | Mapping[str, str] = "linear",
        *,
        field: str = "tuning",
    ):
        if isinstance(names, str) or not isinstance(names, Sequence):
            raise ConfigError(f"{field}.names", names, "must be a list of non-empty strings")
        names = list(names)
        if not names or not all(isinstance(n, str) and n.strip() for n in names):
            raise ConfigError(f"{field}.names", names, "must be a list of non-empty strings")
        if len(set(names)) != len(names):
            raise ConfigError(f"{field}.names", names, "must be distinct")
        d = len(names)
        try:
            lo = np.array(lower, dtype=float)
            hi = np.array(upper, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{field}.box", (lower, upper), "must be numbers") from None
        shown = (lo.tolist(), hi.tolist())
        if lo.shape != (d,) or hi.shape != (d,):
            raise ConfigError(
                f"{field}.box", shown, f"lower and upper must each hold {d} numbers (one per name)"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError(f"{field}.box", shown, "must be finite (no NaN or infinity)")
        if not np.all(lo < hi):
            raise ConfigError(f"{field}.box", shown, "each lower bound must be < its upper bound")

        if isinstance(scale, str):
            scales = [scale] * d
        elif isinstance(scale, Mapping):
            unknown = sorted(set(scale) - set(names))
            if unknown:
                raise ConfigError(f"{field}.scale", dict(scale), f"unknown names {unknown}")
            scales = [scale.get(n, "linear") for n in names]
        else:
            scales = list(scale)
            if len(scales) != d:
                raise ConfigError(
                    f"{field}.scale", scales, f"must be one string or {d} strings (one per name)"
                )
        for s in scales:
            if s not in SCALES:
                raise ConfigError(f"{field}.scale", s, f"must be one of {list(SCALES)}")
        is_log = np.array([s == "log" for s in scales])
        bad = [n for n, lg, low in zip(names, is_log, lo, strict=True) if lg and not low > 0.0]
        if bad:
            raise ConfigError(
                f"{field}.box", shown, f"log-scaled parameters {bad} need a lower bound > 0"
            )

        self._names = tuple(names)
        self._lower = lo
        self._upper = hi
        self._scales = tuple(scales)
        self._is_log = is_log
        self._lower.flags.writeable = False
        self._upper.flags.writeable = False
        with np.errstate(divide="ignore", invalid="ignore"):
            self._log_lower = np.where(is_log, libm.log(np.where(is_log, lo, 1.0)), 0.0)
            self._log_ratio = np.where(is_log, libm.log(np.where(is_log, hi / lo, 2.0)), 1.0)

    # ------------------------------------------------------------------ description
    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, in coordinate order."""
        return self._names

    @property
    def lower(self) -> np.ndarray:
        """Lower corner of the box (read-only array)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper corner of the box (read-only array)."""
        return self._upper

    @property
    def scales(self) -> tuple[str, ...]:
        """Scale of each parameter, ``"linear"`` or ``"log"``."""
        return self._scales

    @property
    def dim(self) -> int:
        """Number of parameters ``d``."""
        return len(self._names)

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable description; ``SearchSpace.from_dict`` rebuilds the space."""
        return {
            "names": list(self._names),
            "lower": self._lower.tolist(),
            "upper": self._upper.tolist(),
            "scale": list(self._scales),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, field: str = "tuning") -> SearchSpace:
        """Inverse of :meth:`as_dict` (keys ``names``, ``lower``, ``upper``, optional ``scale``)."""
        missing = sorted({"names", "lower", "upper"} - set(data))
        if missing:
            raise ConfigError(field, sorted(data), f"missing keys {missing}")
        return cls(
            data["names"], data["lower"], data["upper"], data.get("scale", "linear"), field=field
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SearchSpace):
            return NotImplemented
        return self.as_dict() == other.as_dict()

    def __hash__(self) -> int:
        return hash((self._names, tuple(self._lower), tuple(self._upper), self._scales))

    def __repr__(self) -> str:
        rows = zip(self._names, self._lower, self._upper, self._scales, strict=True)
        parts = [f"{n}: [{lo:g}, {hi:g}] {s}" for n, lo, hi, s in rows]
        return "SearchSpace(" + "; ".join(parts) + ")"

    # ------------------------------------------------------------------ maps
    def _check_shape(self, A: Any, what: str) -> np.ndarray:
        a = np.asarray(A, dtype=float)
        if a.ndim == 0 or a.shape[-1] != self.dim:
            raise ConfigError(what, np.shape(A), f"last axis must have length {self.dim}")
        return a

    def to_gains(self, U: Any) -> np.ndarray:
        """Map points of the unit cube to gains.

        Parameters
        ----------
        U : array_like (..., d)
            Points in ``[0, 1]^d`` (one per row). Values outside ``[0, 1]`` are clipped to it,
            so the result always lies in the box.

        Returns
        -------
        ndarray (..., d)
            Gains; ``U = 0`` gives ``lower`` and ``U = 1`` gives ``upper`` exactly.

        Examples
        --------
        >>> from adaptquad.space import SearchSpace
        >>> s = SearchSpace(["lambda", "k_d"], [0.1, 0.0], [10.0, 4.0], scale=["log", "linear"])
        >>> s.to_gains([[0.5, 0.5], [1.5, -1.0]]).round(6).tolist()  # clipped to the box
        [[1.0, 2.0], [10.0, 0.0]]
        """
        u = np.clip(self._check_shape(U, "unit point"), 0.0, 1.0)
        lo, hi = self._lower, self._upper
        lin = lo * (1.0 - u) + hi * u
        logv = libm.exp(self._log_lower + u * self._log_ratio)
        x = np.where(self._is_log, logv, lin)
        x = np.where(u == 0.0, lo, np.where(u == 1.0, hi, x))  # exact corners
        return np.clip(x, lo, hi)

    def to_unit(self, X: Any) -> np.ndarray:
        """Map gains to the unit cube (inverse of :meth:`to_gains`).

        Parameters
        ----------
        X : array_like (..., d)
            Gains. Values outside the box map outside ``[0, 1]`` (no clipping), so
            ``to_gains(to_unit(X)) == X`` only holds inside the box; see :meth:`contains`.

        Returns
        -------
        ndarray (..., d)
            ``lower`` maps to 0 and ``upper`` to 1 exactly.

        Examples
        --------
        >>> from adaptquad.space import SearchSpace
        >>> s = SearchSpace(["lambda", "k_d"], [0.1, 0.0], [10.0, 4.0], scale=["log", "linear"])
        >>> s.to_unit([[1.0, 2.0], [100.0, 4.0]]).round(6).tolist()  # outside: beyond 1
        [[0.5, 0.5], [1.5, 1.0]]
        """
        x = self._check_shape(X, "gains")
        lo, hi = self._lower, self._upper
        lin = (x - lo) / (hi - lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(self._is_log, x / np.where(self._is_log, lo, 1.0), 1.0)
            logu = libm.log(ratio) / self._log_ratio
        u = np.where(self._is_log, logu, lin)
        return np.where(x == lo, 0.0, np.where(x == hi, 1.0, u))

    def contains(self, X: Any) -> np.ndarray:
        """Whether each row of ``X`` (shape ``(..., d)``) lies in the closed box: a bool array
        of shape ``X.shape[:-1]``."""
        x = self._check_shape(X, "gains")
        return np.all((x >= self._lower) & (x <= self._upper), axis=-1)

    def gains_dict(self, x: Any) -> dict[str, float]:
        """One point of gains ``x`` (shape ``(d,)``) as ``{name: value}``."""
        v = self._check_shape(x, "gains")
        if v.ndim != 1:
            raise ConfigError("gains", v.shape, f"must be one point of shape ({self.dim},)")
        return {n: float(g) for n, g in zip(self._names, v, strict=True)}
