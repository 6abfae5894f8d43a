"""Uncertainty: distributions over the true plant, the initial state and the disturbance, and the
reproducible draws that turn a scenario into thousands of uncertain flights.

A scenario's ``[uncertainty]`` section (:class:`Uncertainty`) gives each uncertain quantity a
distribution, written as a string::

    m = "uniform(0.7, 1.3)"             # factor on vehicle.m
    b = "normal(1.0, 0.05, 0.8, 1.2)"   # mean, std, truncated to [lo, hi]
    Jr = "loguniform(0.5, 2.0)"
    roll_deg = "uniform(-15, 15)"       # absolute initial roll [deg]
    z_m = 0.2                           # fixed (a plain number)

Quantities (:data:`QUANTITIES`): the true plant's ``m, Ixx, Iyy, Izz, b, d, Jr`` as factors on
the vehicle's values; the initial position, attitude, velocity and Euler rates as absolute values
(replacing ``[initial]``); ``disturbance_amplitude`` (a factor) and ``disturbance_phase_rad`` (a
phase shift) of each 2x2 block of the exosystem's initial state (eq. 44), drawn independently per
channel; ``schedule_factor``, a factor on every factor of the ``[plant]`` parameter schedule.

Nothing the controller uses knows a draw: its initial estimates a_hat(0), the observer's
nominal model and the allocation inverse keep the scenario's values; only the plant moves. The
observer model ``"true"`` (the plant's own m, I: sim3's reproduction setting) is therefore refused
under uncertainty unless ``oracle_observer = true`` asks for it as an oracle comparison.

Reproducible sampling
    Sample ``i`` of seed ``s`` is a function of ``(s, i)`` alone: samples come in fixed blocks
    of :data:`SAMPLE_BLOCK`; block ``c`` draws from ``default_rng(SeedSequence(s,
    spawn_key=(stream, c)))`` one matrix ``U`` of uniforms of shape ``(N_UNIFORMS,
    SAMPLE_BLOCK)``, one row per quantity component in the fixed order of :data:`QUANTITIES`
    (unused rows are drawn too, so adding an uncertain quantity never changes the others'
    draws), and sample ``i`` is column ``i mod SAMPLE_BLOCK`` of its block. Every distribution
    maps one uniform ``u`` by its inverse CDF. So the draws do not depend on how many samples
    are asked for, on the chunking or on the workers, and every gain set or controller compared
    in one study flies the same samples (common random numbers). ``stream`` separates purposes:
    0 for studies, 1 for the samples a tuner trains on, 2 for its held-out validation
    (:mod:`adaptquad.robust`).

Constants
    ``QUANTITIES``
        name -> ``(width, kind, unit)`` of every uncertain quantity, in the fixed order of the
        uniforms' rows: width 1, or 4 for a quantity drawn per channel; kind ``"factor"`` (it
        multiplies the scenario's value and must be > 0) or ``"value"`` (absolute); the unit as
        written in ``samples.csv``.
    ``SAMPLE_BLOCK``
        64, the samples of one block of uniforms (fixed: changing it changes every draw).
    ``STREAM_STUDY``, ``STREAM_TRAIN``
        0 and 1: the streams of studies and of a tuner's training samples (its held-out
        validation flies stream 2, ``adaptquad.robust.STREAM_VALID``).
    ``SAMPLINGS``
        ``("random", "sobol")``: independent draws, or the points of a scrambled Sobol sequence
        (:func:`sobol_uniforms`, ``tuning.sampling``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import ndtr, ndtri

from . import libm
from .errors import ConfigError

__all__ = ["Dist", "parse_dist", "Uncertainty", "QUANTITIES", "SAMPLE_BLOCK", "uniforms",
           "draw", "apply_draws", "sample_rows", "STREAM_STUDY", "STREAM_TRAIN",
           "SAMPLINGS", "sobol_uniforms"]

#: Samples per block of uniforms (fixed: changing it changes every draw).
SAMPLE_BLOCK = 64
#: The sampling stream of studies.
STREAM_STUDY = 0
#: The sampling stream of a tuner's training samples.
STREAM_TRAIN = 1
MAX_SAMPLES = 10_000_000

#: name -> (width, kind, unit). kind "factor": multiplies a value (> 0); "value": absolute.
QUANTITIES: dict[str, tuple[int, str, str]] = {
    "m": (1, "factor", "1 (x vehicle.m)"),
    "Ixx": (1, "factor", "1 (x vehicle.Ixx)"),
    "Iyy": (1, "factor", "1 (x vehicle.Iyy)"),
    "Izz": (1, "factor", "1 (x vehicle.Izz)"),
    "b": (1, "factor", "1 (x vehicle.b)"),
    "d": (1, "factor", "1 (x vehicle.d)"),
    "Jr": (1, "factor", "1 (x vehicle.Jr)"),
    "x_m": (1, "value", "m"),
    "y_m": (1, "value", "m"),
    "z_m": (1, "value", "m"),
    "roll_deg": (1, "value", "deg"),
    "pitch_deg": (1, "value", "deg"),
    "yaw_deg": (1, "value", "deg"),
    "vx_m_s": (1, "value", "m/s"),
    "vy_m_s": (1, "value", "m/s"),
    "vz_m_s": (1, "value", "m/s"),
    "roll_rate_deg_s": (1, "value", "deg/s"),
    "pitch_rate_deg_s": (1, "value", "deg/s"),
    "yaw_rate_deg_s": (1, "value", "deg/s"),
    "disturbance_amplitude": (4, "factor", "1 (x each block of disturbance.chi0)"),
    "disturbance_phase_rad": (4, "value", "rad (phase shift of each block)"),
    "schedule_factor": (1, "factor", "1 (x every plant.schedule_factors entry)"),
}
_ROW: dict[str, int] = {}
_n = 0
for _name, (_w, _k, _u) in QUANTITIES.items():
    _ROW[_name] = _n
    _n += _w
N_UNIFORMS = _n
_INITIAL = {  # quantity -> index in the 12-state vector, degrees?
    "x_m": (0, False), "y_m": (1, False), "z_m": (2, False),
    "roll_deg": (3, True), "pitch_deg": (4, True), "yaw_deg": (5, True),
    "vx_m_s": (6, False), "vy_m_s": (7, False), "vz_m_s": (8, False),
    "roll_rate_deg_s": (9, True), "pitch_rate_deg_s": (10, True), "yaw_rate_deg_s": (11, True),
}
PLANT_QUANTITIES = ("m", "Ixx", "Iyy", "Izz", "b", "d", "Jr")


# ------------------------------------------------------------------------------ distributions
@dataclass(frozen=True)
class Dist:
    """One distribution of an uncertain quantity, sampled by its inverse CDF.

    Built by :func:`parse_dist` from the text of an ``[uncertainty]`` entry; ``str(dist)`` is
    that text again (``"uniform(0.7, 1.3)"``).

    Parameters
    ----------
    kind : {"fixed", "uniform", "normal", "loguniform"}
        The family: a constant, uniform on [lo, hi], normal truncated to [lo, hi], or
        log-uniform on [lo, hi] (lo > 0).
    params : tuple of float
        ``(v,)`` for fixed, ``(lo, hi)`` for uniform and loguniform, ``(mean, std, lo, hi)``
        for normal; in the quantity's unit (a factor, degrees, ...).

    Attributes
    ----------
    kind : str
        As above.
    params : tuple of float
        As above.
    lo, hi : float
        The smallest and largest value it can return (properties).
    is_fixed : bool
        Whether it returns one value only (property).

    Examples
    --------
    >>> from adaptquad.uncertainty import parse_dist
    >>> d = parse_dist("uncertainty.m", "uniform(0.7, 1.3)")
    >>> d.kind, d.params, d.lo, d.hi, d.is_fixed
    ('uniform', (0.7, 1.3), 0.7, 1.3, False)
    >>> d.ppf([0.0, 0.5]).tolist(), round(d.mean(), 12)
    ([0.7, 1.0], 1.0)
    >>> str(parse_dist("uncertainty.b", "normal(1, 0.05, 0.8, 1.2)"))
    'normal(1.0, 0.05, 0.8, 1.2)'
    """

    kind: str
    params: tuple

    @property
    def lo(self) -> float:
        """Smallest value the distribution can return."""
        return self.params[0] if self.kind == "fixed" else self.params[-2]

    @property
    def hi(self) -> float:
        """Largest value the distribution can return."""
        return self.params[0] if self.kind == "fixed" else self.params[-1]

    @property
    def is_fixed(self) -> bool:
        """Whether the distribution returns one value only (fixed, lo == hi, or a normal of
        standard deviation 0)."""
        return (self.kind == "fixed" or self.lo == self.hi
                or (self.kind == "normal" and self.params[1] == 0.0))

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """The values for uniforms ``u`` in [0, 1) (inverse CDF), an array of ``u``'s shape."""
        u = np.asarray(u, dtype=float)
        k, p = self.kind, self.params
        if k == "fixed":
            return np.full(u.shape, p[0])
        if k == "uniform":
            return p[0] + (p[1] - p[0]) * u
        if k == "loguniform":
            a, b = math.log(p[0]), math.log(p[1])
            return np.clip(libm.exp(a + (b - a) * u), p[0], p[1])
        mean, std, lo, hi = p
        if std == 0.0:
            return np.full(u.shape, mean)
        fa, fb = ndtr((lo - mean) / std), ndtr((hi - mean) / std)
        return np.clip(mean + std * ndtri(fa + (fb - fa) * u), lo, hi)

    def mean(self) -> float:
        """The distribution's mean (for tests and documentation)."""
        k, p = self.kind, self.params
        if k == "fixed":
            return p[0]
        if k == "uniform":
            return 0.5 * (p[0] + p[1])
        if k == "loguniform":
            if p[0] == p[1]:
                return p[0]
            return (p[1] - p[0]) / math.log(p[1] / p[0])
        mean, std, lo, hi = p
        if std == 0.0:
            return mean
        a, b = (lo - mean) / std, (hi - mean) / std
        phi = lambda x: math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)  # noqa: E731
        z = float(ndtr(b) - ndtr(a))
        return mean + std * (phi(a) - phi(b)) / z

    def __str__(self) -> str:
        return f"{self.kind}({', '.join(repr(x) for x in self.params)})"


_ARGS = {"uniform": 2, "loguniform": 2, "normal": 4, "fixed": 1}
_SPEC = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$")


def parse_dist(field: str, value: Any) -> Dist:
    """Parse the distribution of an ``[uncertainty]`` entry.

    Parameters
    ----------
    field : str
        The field's name for error messages (``"uncertainty.m"``).
    value : str or float
        ``"uniform(lo, hi)"``, ``"normal(mean, std, lo, hi)"`` (truncated to [lo, hi]),
        ``"loguniform(lo, hi)"``, ``"fixed(v)"`` or a plain number (fixed).

    Returns
    -------
    Dist
        The distribution, its parameters as floats.

    Raises
    ------
    ConfigError
        Naming ``field``: an unknown form, a wrong number of arguments, a non-finite one,
        ``lo > hi``, a loguniform with lo <= 0, a normal with std < 0 or whose interval holds no
        probability.

    Examples
    --------
    >>> from adaptquad.uncertainty import parse_dist
    >>> parse_dist("uncertainty.roll_deg", "uniform(-15, 15)")
    Dist(kind='uniform', params=(-15.0, 15.0))
    >>> parse_dist("uncertainty.z_m", 0.2)
    Dist(kind='fixed', params=(0.2,))
    >>> parse_dist("uncertainty.m", "uniform(1.3, 0.7)")
    Traceback (most recent call last):
        ...
    adaptquad.errors.ConfigError: uncertainty.m = 'uniform(1.3, 0.7)': needs lo <= hi
    """
    allowed = ('a number or "uniform(lo, hi)", "normal(mean, std, lo, hi)", '
               '"loguniform(lo, hi)", "fixed(v)"')
    if isinstance(value, bool):
        raise ConfigError(field, value, f"must be {allowed}")
    if isinstance(value, int | float):
        x = float(value)
        if not math.isfinite(x):
            raise ConfigError(field, value, "must be finite")
        return Dist("fixed", (x,))
    if not isinstance(value, str):
        raise ConfigError(field, value, f"must be {allowed}")
    m = _SPEC.match(value)
    if not m or m.group(1) not in _ARGS:
        raise ConfigError(field, value, f"unknown distribution; allowed: {allowed}")
    kind = m.group(1)
    try:
        args = tuple(float(a) for a in m.group(2).split(",")) if m.group(2).strip() else ()
    except ValueError:
        raise ConfigError(field, value, "the arguments must be numbers") from None
    if len(args) != _ARGS[kind]:
        raise ConfigError(field, value, f"{kind} takes {_ARGS[kind]} numbers")
    if not all(math.isfinite(a) for a in args):
        raise ConfigError(field, value, "the arguments must be finite")
    if kind in ("uniform", "loguniform") and args[0] > args[1]:
        raise ConfigError(field, value, "needs lo <= hi")
    if kind == "loguniform" and args[0] <= 0:
        raise ConfigError(field, value, "loguniform needs lo > 0")
    if kind == "normal":
        mean, std, lo, hi = args
        if std < 0:
            raise ConfigError(field, value, "needs std >= 0")
        if lo > hi:
            raise ConfigError(field, value, "needs lo <= hi (the truncation bounds)")
        if not lo <= mean <= hi and std == 0:
            raise ConfigError(field, value, "with std = 0 the mean must lie in [lo, hi]")
        if std > 0 and float(ndtr((hi - mean) / std) - ndtr((lo - mean) / std)) < 1e-12:
            raise ConfigError(field, value, "the truncation interval holds no probability")
    return Dist(kind, args)


# ------------------------------------------------------------------------------ the section
@dataclass(frozen=True)
class Uncertainty:
    """The ``[uncertainty]`` section of a scenario: a distribution per uncertain quantity.

    Each quantity is a distribution string (:func:`parse_dist`) or a number (fixed); ``None``
    (absent) keeps the scenario's value. Plant quantities are factors on the vehicle's values,
    the initial state absolute values (replacing ``[initial]``), the disturbance an amplitude
    factor and a phase shift per channel of the exosystem (eq. 44); see the module docstring.

    Parameters
    ----------
    m, Ixx, Iyy, Izz, b, d, Jr : str or float, optional
        Factors on the true plant's mass, inertias, thrust and drag constants and rotor
        inertia (> 0 everywhere).
    x_m, y_m, z_m : str or float, optional
        The initial position [m].
    roll_deg, pitch_deg, yaw_deg : str or float, optional
        The initial attitude [deg] (roll and pitch within (-90, 90)).
    vx_m_s, vy_m_s, vz_m_s : str or float, optional
        The initial velocity [m/s].
    roll_rate_deg_s, pitch_rate_deg_s, yaw_rate_deg_s : str or float, optional
        The initial Euler rates [deg/s].
    disturbance_amplitude : str or float, optional
        A factor on each 2x2 block of ``disturbance.chi0``, drawn per channel.
    disturbance_phase_rad : str or float, optional
        A phase shift [rad] of each block, drawn per channel (needs undamped oscillator
        blocks in ``disturbance.A``).
    schedule_factor : str or float, optional
        A factor on every factor of the ``[plant]`` parameter schedule.
    seed : int, default 0
        The default seed of studies and of the held-out validation.
    oracle_observer : bool, default False
        Allow ``observer.model = "true"`` (the drawn plant handed to the observer) as an
        explicitly labelled oracle; refused otherwise when the plant is drawn.

    Attributes
    ----------
    m, Ixx, Iyy, Izz, b, d, Jr, x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg : str, float or None
        As given, a distribution normalised to its canonical text (``"uniform(0.7, 1.3)"``).
    vx_m_s, vy_m_s, vz_m_s, roll_rate_deg_s, pitch_rate_deg_s, yaw_rate_deg_s : str, float or None
        As above.
    disturbance_amplitude, disturbance_phase_rad, schedule_factor : str, float or None
        As above.
    seed : int
        As above.
    oracle_observer : bool
        As above.
    active : bool
        Whether any quantity is given (property).
    draws_plant : bool
        Whether a true-plant parameter is drawn, not fixed at its factor 1 (property).

    Raises
    ------
    ConfigError
        Naming the field: a bad distribution, a factor that can be <= 0, a roll or pitch
        reaching 90 degrees, a seed that is not an integer >= 0.

    Examples
    --------
    >>> from adaptquad.uncertainty import Uncertainty
    >>> unc = Uncertainty(m="uniform(0.7, 1.3)", roll_deg=5.0, seed=3)
    >>> unc.active, unc.draws_plant, sorted(unc.dists())
    (True, True, ['m', 'roll_deg'])
    >>> Uncertainty().active
    False
    >>> import adaptquad as aq
    >>> aq.load_scenario("sim3-uncertain").uncertainty.m
    'uniform(0.7, 1.3)'
    """

    m: Any = None
    Ixx: Any = None
    Iyy: Any = None
    Izz: Any = None
    b: Any = None
    d: Any = None
    Jr: Any = None
    x_m: Any = None
    y_m: Any = None
    z_m: Any = None
    roll_deg: Any = None
    pitch_deg: Any = None
    yaw_deg: Any = None
    vx_m_s: Any = None
    vy_m_s: Any = None
    vz_m_s: Any = None
    roll_rate_deg_s: Any = None
    pitch_rate_deg_s: Any = None
    yaw_rate_deg_s: Any = None
    disturbance_amplitude: Any = None
    disturbance_phase_rad: Any = None
    schedule_factor: Any = None
    seed: int = 0
    oracle_observer: bool = False

    def __post_init__(self):
        for name, (_w, kind, _u) in QUANTITIES.items():
            v = getattr(self, name)
            if v is None:
                continue
            dist = parse_dist(f"uncertainty.{name}", v)
            if kind == "factor" and dist.lo <= 0:
                raise ConfigError(f"uncertainty.{name}", v, "a factor must be > 0 everywhere "
                                  "(lo > 0)")
            if name in ("roll_deg", "pitch_deg") and max(abs(dist.lo), abs(dist.hi)) >= 90:
                raise ConfigError(f"uncertainty.{name}", v,
                                  "roll and pitch must lie in (-90, 90) degrees")
            object.__setattr__(self, name, str(dist) if isinstance(v, str) else dist.params[0])
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError("uncertainty.seed", s, "must be an integer >= 0")
        if not isinstance(self.oracle_observer, bool):
            raise ConfigError("uncertainty.oracle_observer", self.oracle_observer,
                              "must be true or false")

    def dists(self) -> dict[str, Dist]:
        """The uncertain quantities (those given), name -> :class:`Dist`, in the order of
        ``QUANTITIES``."""
        return {n: parse_dist(f"uncertainty.{n}", getattr(self, n)) for n in QUANTITIES
                if getattr(self, n) is not None}

    @property
    def active(self) -> bool:
        """True when any quantity is given."""
        return any(getattr(self, n) is not None for n in QUANTITIES)

    @property
    def draws_plant(self) -> bool:
        """True when a true-plant parameter is drawn (not fixed at its factor 1)."""
        d = self.dists()
        return any(n in d and not (d[n].is_fixed and d[n].lo == 1.0) for n in PLANT_QUANTITIES)


def check_scenario(sc) -> None:
    """Cross-field checks of [uncertainty] against the rest of a scenario (ConfigError)."""
    unc = sc.uncertainty
    if not unc.active:
        return
    if unc.draws_plant and not unc.oracle_observer and sc.observer.enabled:
        for f in ("model", "gamma_model"):
            if getattr(sc.observer, f) == "true":
                raise ConfigError(f"observer.{f}", "true",
                                  "must be 'nominal' or 'estimate' when [uncertainty] draws the "
                                  "plant's parameters ('true' hands the observer the drawn "
                                  "plant; set uncertainty.oracle_observer = true to compare "
                                  "against that oracle on purpose)")
    d = unc.dists()
    ph = d.get("disturbance_phase_rad")
    if ph is not None and not (ph.is_fixed and ph.lo == 0.0):
        A = np.asarray(sc.disturbance.A)
        for i in range(4):
            blk = A[2 * i:2 * i + 2, 2 * i:2 * i + 2]
            mask = np.ones(8, dtype=bool)
            mask[2 * i:2 * i + 2] = False
            ok = (blk[0, 0] == 0 and blk[1, 1] == 0 and blk[0, 1] * blk[1, 0] < 0
                  and np.all(A[2 * i:2 * i + 2][:, mask] == 0))
            if not ok:
                raise ConfigError("uncertainty.disturbance_phase_rad",
                                  unc.disturbance_phase_rad,
                                  "a phase shift needs every 2x2 block of disturbance.A to be an "
                                  "undamped oscillator [[0, a], [-b, 0]] with a b > 0")


# ------------------------------------------------------------------------------ sampling
def _check_ids(ids) -> np.ndarray:
    ids = np.asarray(ids)
    if ids.ndim != 1 or (ids.size and (not np.issubdtype(ids.dtype, np.integer)
                                       or ids.min() < 0 or ids.max() >= MAX_SAMPLES)):
        raise ConfigError("samples", ids.tolist()[:5],
                          f"sample ids must be integers in [0, {MAX_SAMPLES})")
    return ids.astype(np.int64)


def uniforms(seed: int, ids, stream: int = STREAM_STUDY) -> np.ndarray:
    """The uniforms of samples ``ids``, independent of which other samples are drawn.

    Sample ``i`` is column ``i mod SAMPLE_BLOCK`` of block ``i // SAMPLE_BLOCK``'s matrix,
    drawn from ``default_rng(SeedSequence(seed, spawn_key=(stream, block)))`` (module
    docstring): a function of ``(seed, stream, i)`` alone.

    Parameters
    ----------
    seed : int
        The sampling seed (>= 0).
    ids : array_like of int, shape (n,)
        Sample ids in [0, 10,000,000), in any order, repeats allowed.
    stream : int, default 0
        The sampling stream (``STREAM_STUDY``, ``STREAM_TRAIN``, 2 for validation).

    Returns
    -------
    numpy.ndarray, shape (n, N_UNIFORMS)
        Uniforms in [0, 1): one row per sample, one column per quantity component in the order
        of ``QUANTITIES`` (28 columns).

    Raises
    ------
    ConfigError
        Naming ``samples`` unless the ids are integers in range.

    Examples
    --------
    >>> from adaptquad.uncertainty import uniforms
    >>> U = uniforms(0, [0, 1, 70])
    >>> U.shape
    (3, 28)
    >>> bool((uniforms(0, [70]) == U[2]).all())  # sample 70 alone: the same uniforms
    True
    >>> bool((uniforms(0, [70], stream=1) == U[2]).any())  # another stream: others
    False
    """
    ids = _check_ids(ids)
    out = np.empty((ids.size, N_UNIFORMS))
    blocks = ids // SAMPLE_BLOCK
    for c in np.unique(blocks):
        ss = np.random.SeedSequence(int(seed), spawn_key=(int(stream), int(c)))
        U = np.random.default_rng(ss).random((N_UNIFORMS, SAMPLE_BLOCK))
        sel = blocks == c
        out[sel] = U[:, ids[sel] % SAMPLE_BLOCK].T
    return out


SAMPLINGS = ("random", "sobol")
QMC_BLOCK = 2**32 - 1  # the spawn key of the Sobol points (no block of random ones has it)


def sobol_uniforms(unc: Uncertainty, seed: int, n: int, stream: int = STREAM_TRAIN
                   ) -> np.ndarray:
    """The uniforms of the first ``n`` points of a scrambled Sobol sequence (quasi-random).

    The sequence runs over the components of the quantities that are drawn (not fixed), in
    the order of ``QUANTITIES``; the other columns hold 0.5 (unused). Point i depends on
    (seed, stream, i) and on which quantities are drawn, not on n, so the first K points of a
    longer set are the K points of a shorter one. A prefix of 2^m points is stratified in
    every drawn component (one point per 1/2^m of each range) and in the leading pairs: the
    training set of a tuner has its share of hard samples (e.g. heavy vehicles with a strong
    disturbance) instead of a binomial one (``tuning.sampling = "sobol"``).

    Parameters
    ----------
    unc : Uncertainty
        The section whose drawn quantities span the sequence.
    seed : int
        The sampling seed.
    n : int
        The number of points (>= 0).
    stream : int, default 1
        The sampling stream (``STREAM_TRAIN``).

    Returns
    -------
    numpy.ndarray, shape (n, N_UNIFORMS)
        Uniforms in [0, 1), one row per point (28 columns).

    Examples
    --------
    >>> import adaptquad as aq
    >>> from adaptquad.uncertainty import sobol_uniforms
    >>> unc = aq.load_scenario("sim3-uncertain").uncertainty
    >>> U = sobol_uniforms(unc, 0, 8)
    >>> U.shape
    (8, 28)
    >>> sorted((U[:, 0] * 8).astype(int).tolist())  # column m: one point per eighth
    [0, 1, 2, 3, 4, 5, 6, 7]
    >>> bool((sobol_uniforms(unc, 0, 4) == U[:4]).all())  # a prefix of a longer set
    True
    """
    from scipy.stats import qmc

    from .optimizers import _seed_keyword

    rows = [(_ROW[name] + c) for name, d in unc.dists().items() if not d.is_fixed
            for c in range(QUANTITIES[name][0])]
    out = np.full((n, N_UNIFORMS), 0.5)
    if not rows or n == 0:
        return out
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(stream), QMC_BLOCK))
    m = max(1, (n - 1).bit_length())
    sob = qmc.Sobol(len(rows), scramble=True, **_seed_keyword(qmc.Sobol,
                                                             np.random.default_rng(ss)))
    out[:, rows] = sob.random_base2(m)[:n]
    return out


def draw(unc: Uncertainty, seed: int, ids, stream: int = STREAM_STUDY,
         sampling: str = "random") -> dict[str, np.ndarray]:
    """The drawn values of the uncertain quantities of samples ``ids``.

    Each distribution maps its uniform (:func:`uniforms`) by its inverse CDF.

    Parameters
    ----------
    unc : Uncertainty
        The distributions.
    seed : int
        The sampling seed.
    ids : array_like of int, shape (n,)
        Sample ids.
    stream : int, default 0
        The sampling stream.
    sampling : {"random", "sobol"}, default "random"
        ``"sobol"``: the samples are the points ``ids`` of :func:`sobol_uniforms` (ids must
        then be 0 .. n-1), not independent draws.

    Returns
    -------
    dict of str to numpy.ndarray
        Per quantity given in ``unc``: shape (n,), or (n, 4) for a quantity drawn per channel
        (``disturbance_amplitude``, ``disturbance_phase_rad``); factors or absolute values in
        the quantity's unit (``QUANTITIES``).

    Raises
    ------
    ConfigError
        Naming ``samples`` for bad ids (or ids other than 0 .. n-1 with Sobol sampling),
        ``sampling`` for an unknown sampling.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> from adaptquad.uncertainty import draw
    >>> unc = aq.load_scenario("sim3-uncertain").uncertainty
    >>> values = draw(unc, 0, np.arange(4))
    >>> values["m"].shape, values["disturbance_phase_rad"].shape
    ((4,), (4, 4))
    >>> bool(((0.7 <= values["m"]) & (values["m"] <= 1.3)).all())
    True
    >>> bool(draw(unc, 0, [2])["m"][0] == values["m"][2])  # sample 2 alone
    True
    """
    if sampling == "sobol":
        ids = _check_ids(ids)
        if not np.array_equal(ids, np.arange(ids.size)):
            raise ConfigError("samples", ids.tolist()[:5],
                              "Sobol samples are the first n points: ids must be 0 .. n-1")
        U = sobol_uniforms(unc, seed, ids.size, stream)
    elif sampling == "random":
        U = uniforms(seed, ids, stream)
    else:
        raise ConfigError("sampling", sampling, f"must be one of {', '.join(SAMPLINGS)}")
    out = {}
    for name, dist in unc.dists().items():
        w = QUANTITIES[name][0]
        r = _ROW[name]
        vals = dist.ppf(U[:, r:r + w])
        out[name] = vals[:, 0] if w == 1 else vals
    return out


def apply_draws(P: np.ndarray, sc, values: dict[str, np.ndarray]) -> None:
    """Write drawn values into kernel rows built from ``sc``, in place.

    The controller's and the observer's parameters (a_hat(0), the nominal model, the
    allocation inverse's b, d, Jr) are left as built: only the plant and the initial state move
    (relative settling bands follow the drawn initial errors).

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n_params)
        Kernel parameter rows of ``sc`` (:func:`adaptquad.build_params`), one per sample;
        modified in place.
    sc : Scenario
        The scenario the rows were built from (the vehicle's values the factors multiply).
    values : dict of str to numpy.ndarray
        Drawn values, as :func:`draw` returns them for the n samples.

    Returns
    -------
    None
        ``P`` is modified in place.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> from adaptquad.uncertainty import apply_draws, draw
    >>> sc = aq.load_scenario("sim3-uncertain")
    >>> values = draw(sc.uncertainty, 0, np.arange(3))
    >>> P = np.tile(aq.build_params(sc), (3, 1))
    >>> apply_draws(P, sc, values)
    >>> summary = aq.simulate_batch(P, sc.replace(**{"simulation.duration_s": 1.0}))
    >>> summary.status
    ['ok', 'ok', 'ok']
    """
    from .kernels import names as K

    v = sc.vehicle
    for name, off in (("m", K.P_M), ("Ixx", K.P_IXX), ("Iyy", K.P_IYY), ("Izz", K.P_IZZ)):
        if name in values:
            P[:, off] = getattr(v, name) * values[name]
    for name, off in (("b", K.P_B_PLANT), ("d", K.P_D_PLANT), ("Jr", K.P_JR_PLANT)):
        if name in values:
            P[:, off] = getattr(v, name) * values[name]
    if "b" in values or "d" in values:
        P[:, K.P_PLANT_ALLOC] = np.where((P[:, K.P_B_PLANT] != v.b) | (P[:, K.P_D_PLANT] != v.d),
                                         1.0, 0.0)
    moved_outputs = False  # z or an angle: the initial errors, hence relative bands, change
    for name, (i, deg) in _INITIAL.items():
        if name in values:
            x = np.asarray(values[name], dtype=float)
            P[:, K.P_X0 + i] = np.radians(x) if deg else x
            moved_outputs = moved_outputs or 2 <= i <= 5
    if moved_outputs:
        P[:, K.P_SETTLE_TOL:K.P_SETTLE_TOL + 4] = sc.settling_tolerances(
            P[:, K.P_X0:K.P_X0 + 12])
    if "disturbance_amplitude" in values or "disturbance_phase_rad" in values:
        A = np.asarray(sc.disturbance.A)
        chi0 = np.asarray(sc.disturbance.chi0)
        n = P.shape[0]
        amp = values.get("disturbance_amplitude", np.ones((n, 4)))
        ph = values.get("disturbance_phase_rad", np.zeros((n, 4)))
        for i in range(4):
            c0, c1 = chi0[2 * i], chi0[2 * i + 1]
            if "disturbance_phase_rad" in values:
                # eq. 44 block [[0, a], [-bb, 0]] (checked): chi_1 = r sin(w t + phi),
                # chi_2 = (r w / a) cos(w t + phi), w = sqrt(a bb); a phase shift delta rotates
                # (chi_1, chi_2 a / w); exact (no rounding) at delta = 0
                a, bb = A[2 * i, 2 * i + 1], -A[2 * i + 1, 2 * i]
                w = math.sqrt(a * bb)
                cd, sd = libm.cos(ph[:, i]), libm.sin(ph[:, i])
                r0 = c0 * cd + (c1 * (a / w)) * sd
                r1 = c1 * cd - (c0 * (w / a)) * sd
            else:
                r0, r1 = c0, c1
            P[:, K.P_CHI0 + 2 * i] = amp[:, i] * r0
            P[:, K.P_CHI0 + 2 * i + 1] = amp[:, i] * r1
    if "schedule_factor" in values:
        f = values["schedule_factor"][:, None]
        P[:, K.P_SCHED_F:K.P_SCHED_F + 4 * K.MAX_SCHEDULE] *= f


def sample_rows(sc, ids, seed: int | None = None, stream: int = STREAM_STUDY,
                base: np.ndarray | None = None, dt: float | None = None,
                sampling: str = "random") -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Kernel rows for samples ``ids`` of ``sc``'s uncertainty, ready to fly.

    :func:`draw` and :func:`apply_draws` on copies of the scenario's row; each sample also gets
    its own sensor-noise and gust seeds (a function of the scenario's seeds, ``seed``,
    ``stream`` and the sample), so a sample flies the same signals in any study.

    Parameters
    ----------
    sc : Scenario
        The scenario and its ``[uncertainty]``.
    ids : array_like of int, shape (n,)
        Sample ids.
    seed : int, optional
        The sampling seed; default ``sc.uncertainty.seed``.
    stream : int, default 0
        The sampling stream.
    base : numpy.ndarray, optional
        A row of :func:`adaptquad.build_params` to start from; built from ``sc`` if None.
    dt : float, optional
        The integration step [s] of the row built when ``base`` is None; default
        ``simulation.dt_s``.
    sampling : {"random", "sobol"}, default "random"
        As for :func:`draw`.

    Returns
    -------
    P : numpy.ndarray, shape (n, n_params)
        One kernel row per sample, for :func:`adaptquad.simulate_batch`.
    values : dict of str to numpy.ndarray
        The drawn values (:func:`draw`).

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> from adaptquad.uncertainty import sample_rows
    >>> sc = aq.load_scenario("sim3-uncertain", {"simulation.duration_s": 1.0})
    >>> P, values = sample_rows(sc, np.arange(4))
    >>> P.shape[0], values["roll_deg"].shape
    (4, (4,))
    >>> len(aq.simulate_batch(P, sc))
    4
    """
    from .simulate import build_params

    seed = sc.uncertainty.seed if seed is None else seed
    if base is None:
        base = build_params(sc, dt=dt)
    ids = _check_ids(ids)
    P = np.tile(base, (ids.size, 1))
    values = draw(sc.uncertainty, seed, ids, stream, sampling)
    apply_draws(P, sc, values)
    _own_realisations(P, sc, seed, stream, ids)
    return P, values


SEED_SENSORS, SEED_TURBULENCE = 0, 1  # the ``what`` of :func:`sample_seed`


def sample_seed(base: int, seed: int, stream: int, sample: int, what: int) -> int:
    """The seed of a random signal ``what`` (``SEED_SENSORS``, ``SEED_TURBULENCE``) in
    Monte-Carlo sample ``sample``: a hash of the scenario's seed of that signal (``base``), the
    study's seed, its stream and the sample, below 2^53 (a kernel parameter holds it exactly)."""
    st = np.random.SeedSequence([base, seed, stream, sample, what]).generate_state(1, np.uint64)
    return int(st[0] >> np.uint64(11))


def _own_realisations(P: np.ndarray, sc, seed: int, stream: int, ids: np.ndarray) -> None:
    """Each sample its own sensor noise and its own gusts (the rigid body's random signals):
    the seeds of :func:`sample_seed`, so a sample flies the same signals in any study of the
    same seed and stream (common random numbers in tuning)."""
    from .kernels import rigid as KR
    from .simulate import gust_phases, put_gust_phases

    pl = sc.plant
    if pl.sensors_on:
        P[:, KR.P_SENS_SEED] = [sample_seed(pl.sensor_seed, seed, stream, int(i), SEED_SENSORS)
                                for i in ids]
    if any(pl.turbulence_sigma_m_s):  # the same spectrum (amplitudes, frequencies): new phases
        for row, i in zip(P, ids, strict=True):
            put_gust_phases(row, gust_phases(
                sample_seed(pl.turbulence_seed, seed, stream, int(i), SEED_TURBULENCE)))


def value_columns(unc: Uncertainty) -> list[tuple[str, str, int | None]]:
    """(column name, unit, channel) of every drawn value, in sample-file order."""
    from .scenario import OUTPUTS

    cols = []
    for name in unc.dists():
        w, _k, unit = QUANTITIES[name]
        if w == 1:
            cols.append((name, unit, None))
        else:
            cols += [(f"{name}.{OUTPUTS[i]}", unit, i) for i in range(w)]
    return cols
