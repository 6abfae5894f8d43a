"""Scenarios: frozen, validated descriptions of a flight (vehicle, gains, reference, disturbance,
observer, initial state, uncertainty, cost, tuning settings), loaded from TOML.

A scenario is a tree of frozen dataclasses. It is built from a nested mapping (a TOML file) in
which unknown keys are errors; every field can be overridden by its dotted name
(``gains.lambda``, ``observer.enabled``) with :func:`apply_overrides`. The schema, with units,
defaults and allowed ranges, is in ``docs/scenario-schema.md``.

Units: lengths m, angles in scenario files in degrees where the field name says ``_deg``
(the kernel and all results use radians), time s, rotor speeds rad/s.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import libm
from .errors import ConfigError
from .params import Vehicle, check_finite, check_positive, load_vehicle, vehicle_from_mapping
from .uncertainty import SAMPLINGS, Uncertainty, check_scenario

OUTPUTS = ("z", "phi", "theta", "psi")
PARAMS = ("m", "Ixx", "Iyy", "Izz")
ANTIWINDUP = {"none": 0, "freeze": 1, "projection": 2, "both": 3}
MODELS = {"nominal": 0, "estimate": 1, "true": 2}
OBSERVER_STRUCTURES = ("two-gain", "paper", "matrix")
SETTLING_MODES = ("relative", "absolute")
COST_FORMS = ("tracking", "paper")
TUNING_METHODS = ("cmaes", "de", "spso", "random", "paper-pso")
GAIN_NAMES = ("lambda", "gamma1", "k_d", "gamma2")
# the tunable gains of each controller kind (the kernel modules' GAINS; tests check they agree)
CONTROLLER_GAINS = {"adaptive": GAIN_NAMES, "pid": ("ko", "kp", "ki", "kd"),
                    "lqr": ("q_pos", "q_vel", "r"), "smc": ("lambda", "k", "eta", "phi"),
                    "openloop": ()}
DESIGN_NAMES = ("observer.pole", "observer.model", "adaptation.antiwindup", "rotors.priority",
                "observer.enabled")
MAX_STEPS = 1e8  # integration steps per flight (28 h of flight at 1 ms)
MAX_SUBREGIONS = 100_000
# Bounds that keep J (eq. 31) and the swarm's arithmetic finite: with weights <= MAX_WEIGHT and
# normalisation references >= MIN_COST_REF every weighted term stays below 1e24 x its raw value,
# and the divergence penalty (at most 2 x MAX_PENALTY) cannot overflow; a raw term would have
# to exceed 1e284 (commanded rotor speeds beyond 1e141 rad/s) for J to overflow.
MAX_WEIGHT = 1e12
MIN_COST_REF = 1e-12
MAX_PENALTY = 1e12
MAX_SEARCH_BOUND = 1e12  # tuning.upper
MAX_PSO_COEFF = 10.0  # tuning.w0, xi1, xi2
MAX_NAME = 100
_NAME_RULE = ("must be a plain folder name: 1 to 100 characters, no '/', '\\', ':' or control "
              "characters, not '.' or '..', no leading or trailing space")


def check_name(field_name: str, value: Any) -> str:
    """A scenario or variant name usable as one path component (it names output folders)."""
    if not isinstance(value, str):
        raise ConfigError(field_name, value, "must be a string; " + _NAME_RULE)
    bad = (not value or len(value) > MAX_NAME or value in (".", "..")
           or value != value.strip() or any(c in value for c in "/\\:")
           or any(ord(c) < 32 or ord(c) == 127 for c in value))
    if bad:
        raise ConfigError(field_name, value, _NAME_RULE)
    return value


def check_penalty(field_name: str, value: Any) -> float:
    """A divergence penalty: in (0, MAX_PENALTY] (keeps J finite)."""
    pen = check_positive(field_name, value)
    if pen > MAX_PENALTY:
        raise ConfigError(field_name, value, f"must be <= {MAX_PENALTY:.0e} (keeps J finite)")
    return pen


# tuning.divergence_penalty (the old name of the paper form's divergence penalty) is read as
# cost.paper_penalty, with a deprecation warning
LEGACY_PENALTY = "tuning.divergence_penalty"


def _legacy_penalty(value: Any, cost: dict | None) -> float:
    """Check a ``tuning.divergence_penalty`` value and warn that it is now cost.paper_penalty."""
    import warnings

    from .errors import AdaptquadWarning

    pen = check_penalty(LEGACY_PENALTY, value)
    if cost is not None and "paper_penalty" in cost and cost["paper_penalty"] != pen:
        raise ConfigError(LEGACY_PENALTY, value, f"is the old name of cost.paper_penalty, "
                          f"which is also given ({cost['paper_penalty']}); keep only that one")
    warnings.warn(f"{LEGACY_PENALTY} is deprecated: it is cost.paper_penalty (the penalty of a "
                  f"diverged flight in the paper form of J); {pen:g} is used as that",
                  AdaptquadWarning, stacklevel=4)
    return pen


def control_ratio(control_period: float, dt: float) -> int | None:
    """Integration steps per control period, or None unless it is a whole number >= 1."""
    ratio = _whole_steps(control_period, dt)
    if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) \
            or round(ratio) < 1:
        return None
    return int(round(ratio))


def _whole_steps(span: float, step: float) -> float:
    """span / step, or inf when it overflows."""
    n = span / step
    return n if math.isfinite(n) else math.inf


def paper_exosystem() -> tuple[list[list[float]], list[list[float]], list[float]]:
    """A, C of eq. 43-44 and chi_0 of section 4.2 (6th entry corrected: errata 7)."""
    A = np.zeros((8, 8))
    for i, w in enumerate((2.0, 3.0, 2.0, 1.0)):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i] = -(w**2)
    C = np.zeros((4, 8))
    for i in range(4):
        C[i, 2 * i] = 1.0
    s1, c1 = math.sin(1.0), math.cos(1.0)
    chi0 = [2 * s1, 4 * c1, 0.25 * s1, 0.75 * c1, 0.05 * s1, 0.1 * c1, 0.0, 0.05]
    return A.tolist(), C.tolist(), chi0


_A, _C, _CHI0 = paper_exosystem()


def _vec4(field_name: str, value: Any, *, positive: bool = False, nonneg: bool = False):
    """A scalar (repeated) or a list of four finite numbers, as a tuple."""
    if isinstance(value, list | tuple | np.ndarray):
        vals = list(value)
        if len(vals) != 4:
            raise ConfigError(field_name, value, "must be a number or a list of 4 numbers")
    else:
        vals = [value] * 4
    out = []
    for v in vals:
        x = check_finite(field_name, v)
        if positive and x <= 0.0:
            raise ConfigError(field_name, value, "must be > 0 (a number or a list of 4)")
        if nonneg and x < 0.0:
            raise ConfigError(field_name, value, "must be >= 0 (a number or a list of 4)")
        out.append(x)
    return tuple(out)


def _choice(field_name: str, value: Any, allowed) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ConfigError(field_name, value, f"must be one of {', '.join(map(repr, allowed))}")
    return value


def _bool(field_name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(field_name, value, "must be true or false")
    return value


def _matrix(field_name: str, value: Any, shape) -> tuple:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field_name, value, f"must be a {shape[0]}x{shape[1]} matrix") from None
    if arr.shape != tuple(shape):
        raise ConfigError(field_name, value, f"must be a {shape[0]}x{shape[1]} matrix")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field_name, value, "must be finite (no NaN or infinity)")
    return tuple(tuple(float(x) for x in row) for row in arr)


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Simulation:
    """Integration settings. duration_s > 0; dt_s > 0; control_period_s = k dt_s, k integer;
    trig: how the angles' functions are evaluated at the RK4 stages, ``"angle-sum"`` (eq. 6:
    sin / cos by the C library at every 16th step, the angle sum from it at every other stage,
    each value within 2^-53 of libm's; the rigid body: its Euler angles at a stage by their
    difference from the step's start, atan of a small argument by its series, instead of libm's
    atan2 / asin), ``"libm"`` (the C library's at every stage: the default before 2026-12-24,
    for the earlier releases' numbers bit for bit) or ``"auto"`` (the default: the angle sum)."""

    duration_s: float = 15.0
    dt_s: float = 1e-3
    control_period_s: float = 1e-3
    record_every: int = 1
    trig: str = "auto"

    def __post_init__(self):
        d = check_finite("simulation.duration_s", self.duration_s)
        if d <= 0:
            raise ConfigError("simulation.duration_s", self.duration_s, "must be > 0 s")
        dt = check_positive("simulation.dt_s", self.dt_s)
        tc = check_positive("simulation.control_period_s", self.control_period_s)
        if tc > d:
            raise ConfigError("simulation.control_period_s", self.control_period_s,
                              f"must be <= duration_s = {d} s (the controller would never "
                              "update)")
        if dt > d:
            raise ConfigError("simulation.dt_s", self.dt_s, f"must be <= duration_s = {d} s")
        steps = _whole_steps(d, dt)
        if steps > MAX_STEPS:
            raise ConfigError("simulation.dt_s", self.dt_s,
                              f"duration_s / dt_s = {steps:.3g} steps; at most {MAX_STEPS:.0e} "
                              "steps per flight are allowed")
        ratio = control_ratio(tc, dt)
        if ratio is None:
            raise ConfigError("simulation.control_period_s", self.control_period_s,
                              f"must be an integer multiple (>= 1) of dt_s = {dt}")
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError("simulation.duration_s", self.duration_s,
                              f"must be an integer multiple of dt_s = {dt}")
        if isinstance(self.record_every, bool) or not isinstance(self.record_every, int) \
                or self.record_every < 1:
            raise ConfigError("simulation.record_every", self.record_every,
                              "must be an integer >= 1")
        _choice("simulation.trig", self.trig, ("auto", "libm", "angle-sum"))
        n_ctrl = -(-int(round(steps)) // ratio)
        if self.record_every > n_ctrl:
            raise ConfigError("simulation.record_every", self.record_every,
                              f"must be <= the number of control samples, duration_s / "
                              f"control_period_s = {n_ctrl}")

    @property
    def ratio(self) -> int:
        """Integration steps per control period."""
        return int(round(self.control_period_s / self.dt_s))

    @property
    def n_steps(self) -> int:
        """Number of integration steps."""
        return int(round(self.duration_s / self.dt_s))


@dataclass(frozen=True)
class Initial:
    """Initial state: position [m], attitude [deg], velocity [m/s], Euler rates [deg/s]."""

    position_m: tuple = (0.0, 0.0, 0.0)
    attitude_deg: tuple = (0.0, 0.0, 0.0)
    velocity_m_s: tuple = (0.0, 0.0, 0.0)
    rates_deg_s: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, list | tuple) or len(v) != 3:
                raise ConfigError(f"initial.{f.name}", v, "must be a list of 3 numbers")
            object.__setattr__(self, f.name,
                               tuple(check_finite(f"initial.{f.name}", x) for x in v))
        if max(abs(self.attitude_deg[0]), abs(self.attitude_deg[1])) >= 90.0:
            raise ConfigError("initial.attitude_deg", list(self.attitude_deg),
                              "roll and pitch must lie in (-90, 90) degrees")

    def state(self) -> np.ndarray:
        """The 12-state vector [x, y, z, phi, theta, psi, rates...] in SI units (rad)."""
        return np.concatenate([self.position_m, np.radians(self.attitude_deg),
                               self.velocity_m_s, np.radians(self.rates_deg_s)])


@dataclass(frozen=True)
class Reference:
    """q_d(t) = offset + amplitude sin(omega t + phase); z in m, phi, theta, psi in deg."""

    offset: tuple = (1.0, 0.0, 0.0, 0.0)
    amplitude: tuple = (0.0, 0.0, 0.0, 0.0)
    omega_rad_s: tuple = (0.0, 0.0, 0.0, 0.0)
    phase_rad: tuple = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _vec4(f"reference.{f.name}", getattr(self, f.name)))

    def si(self) -> tuple[np.ndarray, np.ndarray]:
        """(offset, amplitude) with angles in radians."""
        scale = np.array([1.0, math.pi / 180, math.pi / 180, math.pi / 180])
        return np.asarray(self.offset) * scale, np.asarray(self.amplitude) * scale

    def evaluate(self, t) -> np.ndarray:
        """q_d at times t (shape (len(t), 4)), SI units."""
        off, amp = self.si()
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        return off + amp * libm.sin(np.asarray(self.omega_rad_s) * t + np.asarray(self.phase_rad))


TRAJECTORY_KINDS = ("none", "circle", "figure8", "waypoints")


def _vec3(field_name: str, value: Any) -> tuple:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ConfigError(field_name, value, "must be a list of 3 numbers [x, y, z]")
    return tuple(check_finite(field_name, x) for x in value)


@dataclass(frozen=True)
class Trajectory:
    """A 3-D position trajectory for the outer loop of ``[outer]`` (docs/plant.md, "3-D
    tracking"); ``kind = "none"`` (the default) keeps the paper's output reference
    ``[reference]``. With a trajectory, z_d follows it, psi_d = ``yaw_deg`` and the outer loop
    commands roll and pitch.

    - ``"circle"``: centre + size [cos(w t), sin(w t), 0], w = 2 pi / period_s;
    - ``"figure8"``: centre + size [sin(w t), sin(2 w t) / 2, 0] (a lemniscate of Gerono);
    - ``"waypoints"``: minimum-jerk segments (rest to rest) between consecutive
      ``waypoints_m``, each ``segment_s`` long (a number, or one per segment), the first from
      t = 0; then it holds the last waypoint.
    """

    kind: str = "none"
    center_m: tuple = (0.0, 0.0, 1.0)
    size_m: float = 1.0
    period_s: float = 10.0
    waypoints_m: tuple = ()
    segment_s: Any = 2.0
    yaw_deg: float = 0.0

    def __post_init__(self):
        from .kernels.tracking import MAX_SEGMENTS

        _choice("trajectory.kind", self.kind, TRAJECTORY_KINDS)
        object.__setattr__(self, "center_m", _vec3("trajectory.center_m", self.center_m))
        object.__setattr__(self, "size_m", check_positive("trajectory.size_m", self.size_m))
        object.__setattr__(self, "period_s",
                           check_positive("trajectory.period_s", self.period_s))
        object.__setattr__(self, "yaw_deg", check_finite("trajectory.yaw_deg", self.yaw_deg))
        wps = self.waypoints_m
        if not isinstance(wps, list | tuple):
            raise ConfigError("trajectory.waypoints_m", wps, "must be a list of [x, y, z] points")
        wps = tuple(_vec3("trajectory.waypoints_m", w) for w in wps)
        object.__setattr__(self, "waypoints_m", wps)
        n = max(len(wps) - 1, 0)
        if self.kind == "waypoints" and not 1 <= n <= MAX_SEGMENTS:
            raise ConfigError("trajectory.waypoints_m", [list(w) for w in wps],
                              f"needs 2 to {MAX_SEGMENTS + 1} waypoints")
        seg = self.segment_s
        segs = list(seg) if isinstance(seg, list | tuple) else [seg] * n
        if len(segs) != n:
            raise ConfigError("trajectory.segment_s", seg,
                              f"must be a number or a list of {n} durations (one per segment)")
        for x in segs:
            if check_finite("trajectory.segment_s", x) <= 0:
                raise ConfigError("trajectory.segment_s", seg, "durations must be > 0 s")
        object.__setattr__(self, "segment_s",
                           seg if not isinstance(seg, list | tuple) else tuple(segs))

    @property
    def enabled(self) -> bool:
        return self.kind != "none"

    def segments(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """The minimum-jerk segments (t0, T, p0, dp) of ``"waypoints"``."""
        if self.kind != "waypoints":
            return []
        wps = np.asarray(self.waypoints_m, dtype=float)
        n = len(wps) - 1
        seg = self.segment_s
        durs = list(seg) if isinstance(seg, tuple) else [float(seg)] * n
        t0 = np.concatenate([[0.0], np.cumsum(durs)[:-1]])
        return [(float(t0[j]), float(durs[j]), wps[j], wps[j + 1] - wps[j]) for j in range(n)]

    def sines(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(offset (3,), amplitude, omega, phase (6,): two sines per axis x, y, z)."""
        amp, om, ph = np.zeros(6), np.zeros(6), np.zeros(6)
        w = 2 * math.pi / self.period_s
        off = np.asarray(self.center_m, dtype=float)
        r = self.size_m
        if self.kind == "circle":
            amp[0], om[0], ph[0] = r, w, math.pi / 2  # x = r cos(w t)
            amp[2], om[2] = r, w  # y = r sin(w t)
        elif self.kind == "figure8":
            amp[0], om[0] = r, w
            amp[2], om[2] = r / 2, 2 * w
        elif self.kind == "waypoints":
            off = np.zeros(3)
        return off, amp, om, ph

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p_d, p_d_dot, p_d_ddot) at times t, each (len(t), 3): the kernel's trajectory,
        in numpy (for plots and tests)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        off, amp, om, ph = self.sines()
        p = np.tile(off, (len(t), 1))
        v = np.zeros_like(p)
        a = np.zeros_like(p)
        for i in range(6):
            ax = i // 2
            arg = om[i] * t + ph[i]
            p[:, ax] += amp[i] * libm.sin(arg)
            v[:, ax] += amp[i] * om[i] * libm.cos(arg)
            a[:, ax] -= amp[i] * om[i] ** 2 * libm.sin(arg)
        segs = self.segments()
        if segs:
            j = np.zeros(len(t), dtype=int)
            for k, (t0, *_rest) in enumerate(segs):
                j[t >= t0] = k
            t0 = np.array([sg[0] for sg in segs])[j]
            T = np.array([sg[1] for sg in segs])[j]
            p0 = np.array([sg[2] for sg in segs])[j]
            dp = np.array([sg[3] for sg in segs])[j]
            s_ = (t - t0) / T
            u = np.clip(s_, 0, 1)[:, None]
            inside = ((s_ > 0) & (s_ < 1))[:, None]
            p += p0 + dp * u ** 3 * (10 - 15 * u + 6 * u ** 2)
            v += np.where(inside, dp * u ** 2 * (30 - 60 * u + 30 * u ** 2) / T[:, None], 0)
            a += np.where(inside, dp * u * (60 - 180 * u + 120 * u ** 2) / T[:, None] ** 2, 0)
        return p, v, a


@dataclass(frozen=True)
class Outer:
    """The outer position loop of a ``[trajectory]``: a = p_d_ddot + kv (p_d_dot - p_dot) +
    kp (p_d - p) + ki int (p_d - p) dt in x and y (the integral rejects a steady wind), turned
    into roll and pitch commands (at most ``max_tilt_deg``),
    smoothed by a critically damped command filter of bandwidth ``filter_rad_s`` that gives the
    inner loop the desired angles' first and second derivatives."""

    kp: Any = 4.0  # 1/s^2, [x, y] or one number
    kv: Any = 4.0  # 1/s
    ki: Any = 1.5  # 1/s^3 (s^3 + kv s^2 + kp s + ki: poles -2.74, -0.63 +- 0.39i)
    filter_rad_s: float = 8.0
    max_tilt_deg: float = 30.0

    def __post_init__(self):
        for name in ("kp", "kv", "ki"):
            v = getattr(self, name)
            vals = list(v) if isinstance(v, list | tuple) else [v, v]
            if len(vals) != 2:
                raise ConfigError(f"outer.{name}", v, "must be a number or a list [x, y]")
            vals = [check_finite(f"outer.{name}", x) for x in vals]
            if any(x < 0 for x in vals):
                raise ConfigError(f"outer.{name}", v, "must be >= 0")
            object.__setattr__(self, name, tuple(vals))
        object.__setattr__(self, "filter_rad_s",
                           check_positive("outer.filter_rad_s", self.filter_rad_s))
        tilt = check_finite("outer.max_tilt_deg", self.max_tilt_deg)
        if not 0 < tilt < 90:
            raise ConfigError("outer.max_tilt_deg", self.max_tilt_deg, "must lie in (0, 90)")
        object.__setattr__(self, "max_tilt_deg", tilt)


@dataclass(frozen=True)
class Gains:
    """Diagonals of Lambda, Gamma1, K_D (> 0) and Gamma2 (>= 0; 0 disables D_hat, eq. 24)."""

    lambda_: tuple = (0.8193,) * 4
    gamma1: tuple = (0.3193,) * 4
    k_d: tuple = (0.5686,) * 4
    gamma2: tuple = (0.0,) * 4

    def __post_init__(self):
        object.__setattr__(self, "lambda_", _vec4("gains.lambda", self.lambda_, positive=True))
        object.__setattr__(self, "gamma1", _vec4("gains.gamma1", self.gamma1, positive=True))
        object.__setattr__(self, "k_d", _vec4("gains.k_d", self.k_d, positive=True))
        object.__setattr__(self, "gamma2", _vec4("gains.gamma2", self.gamma2, nonneg=True))

    def as_dict(self) -> dict:
        """name -> list of 4 (scenario-file names)."""
        return {"lambda": list(self.lambda_), "gamma1": list(self.gamma1),
                "k_d": list(self.k_d), "gamma2": list(self.gamma2)}


@dataclass(frozen=True)
class Estimates:
    """Initial estimates a_hat(0) = factor * a(0) for a = [m, Ixx, Iyy, Izz] (> 0)."""

    factor: tuple = (1.0,) * 4

    def __post_init__(self):
        f = _vec4("estimates.factor", self.factor, positive=True)
        if any(not 1e-6 <= x <= 1e6 for x in f):
            raise ConfigError("estimates.factor", self.factor, "must lie in [1e-6, 1e6]")
        object.__setattr__(self, "factor", f)


@dataclass(frozen=True)
class Plant:
    """The plant (docs/plant.md).

    ``dynamics``: ``"paper"`` (eq. 6, the default) or ``"rigid-body"`` (Newton-Euler with a
    quaternion and body rates, :mod:`adaptquad.kernels.rigid`); the effects below need the
    rigid body. ``tau_m_s``: first-order rotor lag (0: none); ``drag_linear_N_s_m``: linear drag
    along the body axes [x, y, z]; ``drag_rotor_N_s2_m``: rotor-induced drag (force in the rotor
    plane per m/s of air speed and per rad/s of summed rotor speed); ``wind_m_s``: a constant
    wind (world frame), acting through the drag; ``turbulence_*``: Dryden gusts.
    Sensors (``sensor_*``): the controller, the observer and the outer loop see the 12 rows
    [x, y, z, phi, theta, psi, and their rates] plus a bias (per row group, a 3-vector) and
    seeded white noise (a standard deviation per group) sampled at each control sample, and
    ``sensor_delay_samples`` control periods late; the index and the divergence checks keep the
    truth.
    True-parameter schedule: from schedule_times_s[j] on, a = schedule_factors[j] * a(0).
    """

    schedule_times_s: tuple = ()
    schedule_factors: tuple = ()
    dynamics: str = "paper"
    tau_m_s: float = 0.0
    drag_linear_N_s_m: tuple = (0.0, 0.0, 0.0)
    drag_rotor_N_s2_m: float = 0.0
    wind_m_s: tuple = (0.0, 0.0, 0.0)
    turbulence_sigma_m_s: tuple = (0.0, 0.0, 0.0)
    turbulence_length_m: tuple = (36.6, 36.6, 5.0)
    turbulence_airspeed_m_s: float = 0.0
    turbulence_seed: int = 0
    sensor_position_noise_m: float = 0.0
    sensor_angle_noise_rad: float = 0.0
    sensor_velocity_noise_m_s: float = 0.0
    sensor_rate_noise_rad_s: float = 0.0
    sensor_position_bias_m: tuple = (0.0, 0.0, 0.0)
    sensor_angle_bias_rad: tuple = (0.0, 0.0, 0.0)
    sensor_velocity_bias_m_s: tuple = (0.0, 0.0, 0.0)
    sensor_rate_bias_rad_s: tuple = (0.0, 0.0, 0.0)
    sensor_delay_samples: int = 0
    sensor_seed: int = 0

    # the sensor fields of each row group, in the order of the 12 rows (3 rows each)
    SENSOR_GROUPS = (("sensor_position_noise_m", "sensor_position_bias_m"),
                     ("sensor_angle_noise_rad", "sensor_angle_bias_rad"),
                     ("sensor_velocity_noise_m_s", "sensor_velocity_bias_m_s"),
                     ("sensor_rate_noise_rad_s", "sensor_rate_bias_rad_s"))

    @property
    def sensors_on(self) -> bool:
        """Whether the controller sees anything but the true state (a sensor effect is on)."""
        return any(f.startswith("sensor_") for f in self.effects)

    def sensor_rows(self) -> tuple[list[float], list[float]]:
        """(standard deviations, biases) of the 12 measured rows."""
        std, bias = [], []
        for n, b in self.SENSOR_GROUPS:
            std += [getattr(self, n)] * 3
            bias += list(getattr(self, b))
        return std, bias

    @property
    def airspeed(self) -> float:
        """The airspeed V of the turbulence's frozen field (``turbulence_airspeed_m_s``, or the
        mean wind's speed when that is 0)."""
        return self.turbulence_airspeed_m_s or math.sqrt(sum(w * w for w in self.wind_m_s))

    @property
    def effects(self) -> list[str]:
        """The fields of the rigid body's effects that are on."""
        on = []
        if self.tau_m_s > 0:
            on.append("tau_m_s")
        if any(self.drag_linear_N_s_m):
            on.append("drag_linear_N_s_m")
        if self.drag_rotor_N_s2_m > 0:
            on.append("drag_rotor_N_s2_m")
        if any(self.wind_m_s):
            on.append("wind_m_s")
        if any(self.turbulence_sigma_m_s):
            on.append("turbulence_sigma_m_s")
        for n, b in self.SENSOR_GROUPS:
            if getattr(self, n) != 0:
                on.append(n)
            if any(getattr(self, b)):
                on.append(b)
        if self.sensor_delay_samples > 0:
            on.append("sensor_delay_samples")
        return on

    def __post_init__(self):
        from .kernels.layout import MAX_SCHEDULE

        _choice("plant.dynamics", self.dynamics, ("paper", "rigid-body"))
        tau = check_finite("plant.tau_m_s", self.tau_m_s)
        if not 0.0 <= tau <= 10.0:
            raise ConfigError("plant.tau_m_s", self.tau_m_s, "must lie in [0, 10] s (0: no lag)")
        object.__setattr__(self, "tau_m_s", tau)
        for name in ("drag_linear_N_s_m", "wind_m_s", "turbulence_sigma_m_s",
                     "turbulence_length_m"):
            object.__setattr__(self, name, _vec3(f"plant.{name}", getattr(self, name)))
        if any(k < 0 for k in self.drag_linear_N_s_m):
            raise ConfigError("plant.drag_linear_N_s_m", list(self.drag_linear_N_s_m),
                              "must be >= 0")
        kr = check_finite("plant.drag_rotor_N_s2_m", self.drag_rotor_N_s2_m)
        if kr < 0:
            raise ConfigError("plant.drag_rotor_N_s2_m", kr, "must be >= 0")
        object.__setattr__(self, "drag_rotor_N_s2_m", kr)
        if any(x < 0 for x in self.turbulence_sigma_m_s):
            raise ConfigError("plant.turbulence_sigma_m_s", list(self.turbulence_sigma_m_s),
                              "must be >= 0 (m/s, the gusts' standard deviations x, y, z)")
        if any(x <= 0 for x in self.turbulence_length_m):
            raise ConfigError("plant.turbulence_length_m", list(self.turbulence_length_m),
                              "must be > 0 (m, the Dryden scale lengths x, y, z)")
        va = check_finite("plant.turbulence_airspeed_m_s", self.turbulence_airspeed_m_s)
        if va < 0:
            raise ConfigError("plant.turbulence_airspeed_m_s", va, "must be >= 0 (0: the wind's)")
        object.__setattr__(self, "turbulence_airspeed_m_s", va)
        seed = self.turbulence_seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError("plant.turbulence_seed", seed, "must be an integer >= 0")
        from .kernels.rigid import MAX_SENSOR_DELAY

        for n, b in self.SENSOR_GROUPS:
            sd = check_finite(f"plant.{n}", getattr(self, n))
            if sd < 0:
                raise ConfigError(f"plant.{n}", sd, "must be >= 0 (a standard deviation)")
            object.__setattr__(self, n, sd)
            object.__setattr__(self, b, _vec3(f"plant.{b}", getattr(self, b)))
        for name, hi in (("sensor_delay_samples", MAX_SENSOR_DELAY), ("sensor_seed", 2 ** 53 - 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= hi:
                raise ConfigError(f"plant.{name}", v, f"must be an integer in [0, {hi}]")
        if any(self.turbulence_sigma_m_s) and self.airspeed <= 0:
            raise ConfigError("plant.turbulence_airspeed_m_s", va,
                              "turbulence needs an airspeed > 0: set it, or a wind_m_s")
        if self.dynamics == "paper" and self.effects:
            f = self.effects[0]
            raise ConfigError(f"plant.{f}", getattr(self, f),
                              'needs plant.dynamics = "rigid-body" (eq. 6 has no rotor lag, '
                              "drag, wind or sensors)")

        times = self.schedule_times_s
        facs = self.schedule_factors
        if not isinstance(times, list | tuple):
            raise ConfigError("plant.schedule_times_s", times, "must be a list of times")
        if not isinstance(facs, list | tuple) or len(facs) != len(times):
            raise ConfigError("plant.schedule_factors", facs,
                              "must be a list as long as plant.schedule_times_s")
        if len(times) > MAX_SCHEDULE:
            raise ConfigError("plant.schedule_times_s", times, f"at most {MAX_SCHEDULE} steps")
        ts = tuple(check_finite("plant.schedule_times_s", t) for t in times)
        if any(t < 0 for t in ts) or any(b <= a for a, b in zip(ts, ts[1:], strict=False)):
            raise ConfigError("plant.schedule_times_s", list(times),
                              "must be >= 0 and strictly increasing")
        object.__setattr__(self, "schedule_times_s", ts)
        object.__setattr__(self, "schedule_factors",
                           tuple(_vec4("plant.schedule_factors", f, positive=True) for f in facs))


@dataclass(frozen=True)
class Rotors:
    """Rotor-speed limits [vehicle.w_min, vehicle.w_max] applied to the commanded speeds.

    ``priority = "attitude"``: a command outside the limits is desaturated before it is applied
    by moving the collective thrust (and, if the torques alone do not fit, scaling them), so
    the attitude keeps its authority; ``"none"`` (the paper) clips each rotor on its own.
    """

    limits: bool = True
    priority: str = "none"

    def __post_init__(self):
        _bool("rotors.limits", self.limits)
        _choice("rotors.priority", self.priority, ("none", "attitude"))


@dataclass(frozen=True)
class Disturbance:
    """d = C chi with chi_dot = A chi (eq. 43), acting for t_on_s <= t < t_off_s."""

    enabled: bool = False
    t_on_s: float = 0.0
    t_off_s: float = 7.5
    chi0: tuple = tuple(_CHI0)
    A: tuple = tuple(tuple(r) for r in _A)
    C: tuple = tuple(tuple(r) for r in _C)

    def __post_init__(self):
        _bool("disturbance.enabled", self.enabled)
        ton = check_finite("disturbance.t_on_s", self.t_on_s)
        toff = check_finite("disturbance.t_off_s", self.t_off_s)
        if ton < 0 or toff < ton:
            raise ConfigError("disturbance.t_off_s", self.t_off_s,
                              f"must be >= t_on_s = {ton} >= 0")
        object.__setattr__(self, "t_on_s", ton)
        object.__setattr__(self, "t_off_s", toff)
        chi = self.chi0
        if not isinstance(chi, list | tuple) or len(chi) != 8:
            raise ConfigError("disturbance.chi0", chi, "must be a list of 8 numbers")
        object.__setattr__(self, "chi0", tuple(check_finite("disturbance.chi0", x) for x in chi))
        object.__setattr__(self, "A", _matrix("disturbance.A", self.A, (8, 8)))
        object.__setattr__(self, "C", _matrix("disturbance.C", self.C, (4, 8)))


@dataclass(frozen=True)
class Observer:
    """Nonlinear disturbance observer (eqs. 45-49) and composite control (eq. 54).

    structure "two-gain": zeta_i = [l1 v_i, l2 v_i] per 2x2 exosystem block, l1, l2 placing the
    block's error poles at ``poles`` (errata 8); "paper": zeta_i = [L_i v_i, 0] with ``gains``;
    "matrix": zeta = L v with the 8x4 matrix ``L``.
    """

    enabled: bool = False
    compensate: bool = True
    structure: str = "two-gain"
    poles: tuple = (-10.0, -10.0)
    gains: tuple = (4.0, 6.0, 4.0, 2.0)
    L: tuple = ()
    model: str = "nominal"
    gamma_model: str = "estimate"

    def __post_init__(self):
        _bool("observer.enabled", self.enabled)
        _bool("observer.compensate", self.compensate)
        _choice("observer.structure", self.structure, OBSERVER_STRUCTURES)
        _choice("observer.model", self.model, tuple(MODELS))
        _choice("observer.gamma_model", self.gamma_model, tuple(MODELS))
        p = self.poles
        if not isinstance(p, list | tuple) or len(p) != 2:
            raise ConfigError("observer.poles", p, "must be a list of 2 negative numbers")
        pp = tuple(check_finite("observer.poles", x) for x in p)
        if any(x >= 0 for x in pp):
            raise ConfigError("observer.poles", list(p), "poles must be < 0 (stable)")
        object.__setattr__(self, "poles", pp)
        object.__setattr__(self, "gains", _vec4("observer.gains", self.gains, positive=True))
        if self.structure == "matrix":
            object.__setattr__(self, "L", _matrix("observer.L", self.L, (8, 4)))

    def gain_matrix(self, A: np.ndarray, C: np.ndarray) -> np.ndarray:
        """The 8x4 observer gain Lv (zeta = Lv [z_dot, phi_dot, theta_dot, psi_dot])."""
        if self.structure == "matrix":
            return np.asarray(self.L, dtype=float)
        Lv = np.zeros((8, 4))
        blocks = _exo_blocks(A, C)
        for i, (j, Ab) in enumerate(blocks):
            if self.structure == "paper":
                Lv[j, i] = self.gains[i]
                continue
            # place the poles of [[a - l1, b], [c - l2, d]]: s^2 + sig s + pi
            (a, b), (c, d) = Ab
            sig = -(self.poles[0] + self.poles[1])
            pi = self.poles[0] * self.poles[1]
            if b == 0.0:
                raise ConfigError("observer.structure", self.structure,
                                  "two-gain placement needs A[2i, 2i+1] != 0 in every block; "
                                  "use structure = 'matrix'")
            l1 = sig + a + d
            l2 = (pi - (a - l1) * d + b * c) / b
            Lv[j, i] = l1
            Lv[j + 1, i] = l2
        return Lv


def _exo_blocks(A: np.ndarray, C: np.ndarray):
    """Check that (A, C) is 4 decoupled 2x2 blocks with C_i picking the block's first state."""
    out = []
    for i in range(4):
        j = 2 * i
        mask = np.ones(8, dtype=bool)
        mask[j:j + 2] = False
        row_ok = np.all(A[j:j + 2][:, mask] == 0.0)
        c_ok = C[i, j] == 1.0 and np.count_nonzero(C[i]) == 1
        if not (row_ok and c_ok):
            raise ConfigError("disturbance.A", "(matrix)",
                              "the 'two-gain' and 'paper' observer structures need A block-"
                              "diagonal (2x2 per channel) and C[i, 2i] = 1; otherwise give "
                              "observer.structure = 'matrix' with observer.L")
        out.append((j, A[j:j + 2, j:j + 2]))
    return out


@dataclass(frozen=True)
class Adaptation:
    """Anti-windup of the adaptive law (errata 13). ``none`` is the paper's law.

    freeze: a_hat and D_hat held while a rotor command is outside the limits;
    projection: a_hat kept in [projection_lo, projection_hi] * a_hat(0) (no motion outwards);
    both: the two together. ``enabled = false`` holds a_hat and D_hat at their initial values:
    the controller is then a PD on s with gravity and Coriolis compensation from the nominal
    model (the stand-in baseline controller).
    """

    enabled: bool = True
    antiwindup: str = "none"
    projection_lo: float = 0.2
    projection_hi: float = 5.0

    def __post_init__(self):
        _bool("adaptation.enabled", self.enabled)
        _choice("adaptation.antiwindup", self.antiwindup, tuple(ANTIWINDUP))
        lo = check_positive("adaptation.projection_lo", self.projection_lo)
        hi = check_finite("adaptation.projection_hi", self.projection_hi)
        if hi <= lo:
            raise ConfigError("adaptation.projection_hi", self.projection_hi,
                              f"must be > projection_lo = {lo}")
        object.__setattr__(self, "projection_lo", lo)
        object.__setattr__(self, "projection_hi", hi)


CONTROLLER_KINDS = ("adaptive", "pid", "lqr", "smc", "openloop")
PID_ANTIWINDUP = ("freeze", "none")


@dataclass(frozen=True)
class Controller:
    """Which control law flies (docs/controllers.md): the paper's adaptive controller
    (``[gains]``, ``[adaptation]``) or a baseline with its own section ``[pid]``, ``[lqr]``,
    ``[smc]``, or ``"openloop"``: the rotor-speed program of ``[openloop]``, no feedback. The
    baselines use the nominal model a_n = the initial estimates."""

    kind: str = "adaptive"

    def __post_init__(self):
        _choice("controller.kind", self.kind, CONTROLLER_KINDS)


@dataclass(frozen=True)
class PIDGains:
    """Cascaded PID per output: rate set point r = q_d_dot + ko (q_d - q), then PID on the rate
    error with the derivative filtered (time constant tau_d) and the integrator frozen while a
    rotor is saturated (``antiwindup = "freeze"``). Defaults: docs/controllers.md."""

    ko: tuple = (2.0, 6.0, 6.0, 2.0)
    kp: tuple = (6.0, 20.0, 20.0, 4.0)
    ki: tuple = (4.0, 10.0, 10.0, 1.0)
    kd: tuple = (0.0, 0.2, 0.2, 0.0)
    tau_d: float = 0.02
    antiwindup: str = "freeze"

    def __post_init__(self):
        object.__setattr__(self, "ko", _vec4("pid.ko", self.ko, positive=True))
        object.__setattr__(self, "kp", _vec4("pid.kp", self.kp, positive=True))
        object.__setattr__(self, "ki", _vec4("pid.ki", self.ki, nonneg=True))
        object.__setattr__(self, "kd", _vec4("pid.kd", self.kd, nonneg=True))
        tau = check_finite("pid.tau_d", self.tau_d)
        if tau <= 0.0:
            raise ConfigError("pid.tau_d", self.tau_d, "must be > 0 s (derivative filter)")
        object.__setattr__(self, "tau_d", tau)
        _choice("pid.antiwindup", self.antiwindup, PID_ANTIWINDUP)

    def as_dict(self) -> dict:
        """Tunable gain name -> list of 4."""
        return {n: list(getattr(self, n)) for n in ("ko", "kp", "ki", "kd")}


@dataclass(frozen=True)
class LQRWeights:
    """LQR on the hover linearisation: Q = diag(q_pos, q_vel) on the errors of q and q_dot,
    R = diag(r) on v (N, N m). Defaults: double poles at -[3, 6, 6, 2] rad/s with Table 1's
    a = [m, Ixx, Iyy, Izz] as a_n: q_pos = r (a w^2)^2, q_vel = 2 r a^2 w^2 (docs/controllers.md).
    """

    q_pos: tuple = (34.2225, 0.0729, 0.0729, 0.002704)
    q_vel: tuple = (7.605, 0.00405, 0.00405, 0.001352)
    r: tuple = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "q_pos", _vec4("lqr.q_pos", self.q_pos, positive=True))
        object.__setattr__(self, "q_vel", _vec4("lqr.q_vel", self.q_vel, nonneg=True))
        object.__setattr__(self, "r", _vec4("lqr.r", self.r, positive=True))

    def as_dict(self) -> dict:
        """Tunable weight name -> list of 4."""
        return {n: list(getattr(self, n)) for n in ("q_pos", "q_vel", "r")}


@dataclass(frozen=True)
class OpenLoop:
    """Rotor-speed program of ``controller.kind = "openloop"``: rotor i is commanded
    base_i + amplitude_i sin(omega_i t + phase_i) [rad/s] (rotors in eq. 5's order)."""

    base_rad_s: tuple = (0.0,) * 4
    amplitude_rad_s: tuple = (0.0,) * 4
    omega_rad_s: tuple = (0.0,) * 4
    phase_rad: tuple = (0.0,) * 4

    def __post_init__(self):
        for name in ("base_rad_s", "amplitude_rad_s", "omega_rad_s", "phase_rad"):
            object.__setattr__(self, name, _vec4(f"openloop.{name}", getattr(self, name)))


@dataclass(frozen=True)
class SMCGains:
    """Sliding mode with a boundary layer: sigma = e_dot + lambda e, alpha = q_d_ddot -
    lambda e_dot - k sigma - eta sat(sigma / phi). Defaults: docs/controllers.md."""

    lambda_: tuple = (2.0, 6.0, 6.0, 2.0)
    k: tuple = (4.0, 6.0, 6.0, 2.0)
    eta: tuple = (2.0, 5.0, 5.0, 1.0)
    phi: tuple = (0.5, 0.5, 0.5, 0.5)

    def __post_init__(self):
        object.__setattr__(self, "lambda_", _vec4("smc.lambda", self.lambda_, positive=True))
        object.__setattr__(self, "k", _vec4("smc.k", self.k, nonneg=True))
        object.__setattr__(self, "eta", _vec4("smc.eta", self.eta, nonneg=True))
        object.__setattr__(self, "phi", _vec4("smc.phi", self.phi, positive=True))

    def as_dict(self) -> dict:
        """Tunable gain name -> list of 4."""
        return {"lambda": list(self.lambda_), "k": list(self.k), "eta": list(self.eta),
                "phi": list(self.phi)}


@dataclass(frozen=True)
class Cost:
    """Performance index. ``form = "paper"``: J = SIVCL + SST + SLRS (eqs. 26-31), weights a, b,
    c (>= 0). ``form = "tracking"`` (default): the well-posed index of
    :func:`adaptquad.performance.tracking_index`, J = w_track mean_i ISE_i / (e_ref,i^2 1 s) +
    w_settle mean_i T_s,i / T + w_limits sum_r IVCL_r / (w_max T) + w_energy sum_r LRC_r /
    (4 w_hover^2 T), + penalty (2 - t_div / T) for a diverged flight.

    Divergence: each form has its own penalty, read from here by ``simulate``, ``montecarlo``
    and ``tune`` alike: the paper form adds ``paper_penalty`` (2 - t_div / T) to eq. 31 (the
    kernel's J, reported as ``cost.j`` for every form) and reports 3 x ``paper_penalty`` for a J
    that overflows; the tracking form saturates at ``penalty`` and adds ``penalty``
    (2 - t_div / T).

    Settling (eq. 29): the last control sample at which |e_i| exceeds the band; relative mode:
    band * |e_i(0)| (abs_tol where e_i(0) = 0), absolute mode: abs_tol (m for z, rad for angles,
    the convention that reproduces Table 2; errata 17). ``normalise`` divides each term by its
    reference value (errata 16).
    """

    a: tuple = (1.0,) * 4
    b: tuple = (1.0,) * 4
    c: tuple = (1.0,) * 4
    settling: str = "relative"
    band: float = 0.02
    abs_tol: float = 0.01
    normalise: bool = False
    sivcl_ref: float = 1.0
    sst_ref: float = 1.0
    slrs_ref: float = 1.0
    form: str = "tracking"
    track_ref: tuple = (1.0, 10.0, 10.0, 10.0)
    w_track: float = 1.0
    w_settle: float = 1.0
    w_limits: float = 1.0
    w_energy: float = 0.1
    penalty: float = 10.0
    paper_penalty: float = 1e9

    def __post_init__(self):
        _choice("cost.form", self.form, COST_FORMS)
        object.__setattr__(self, "paper_penalty",
                           check_penalty("cost.paper_penalty", self.paper_penalty))
        object.__setattr__(self, "track_ref", _vec4("cost.track_ref", self.track_ref,
                                                    positive=True))
        for n in ("w_track", "w_settle", "w_limits", "w_energy", "penalty"):
            v = check_finite(f"cost.{n}", getattr(self, n))
            if not 0 <= v <= 1e6:
                raise ConfigError(f"cost.{n}", v, "must lie in [0, 1e6]")
            object.__setattr__(self, n, v)
        for n in ("a", "b", "c"):
            w = _vec4(f"cost.{n}", getattr(self, n), nonneg=True)
            if max(w) > MAX_WEIGHT:
                raise ConfigError(f"cost.{n}", getattr(self, n),
                                  f"weights must be <= {MAX_WEIGHT:.0e} (keeps J finite)")
            object.__setattr__(self, n, w)
        _choice("cost.settling", self.settling, SETTLING_MODES)
        object.__setattr__(self, "band", check_positive("cost.band", self.band))
        object.__setattr__(self, "abs_tol", check_positive("cost.abs_tol", self.abs_tol))
        _bool("cost.normalise", self.normalise)
        for n in ("sivcl_ref", "sst_ref", "slrs_ref"):
            r = check_positive(f"cost.{n}", getattr(self, n))
            if r < MIN_COST_REF:
                raise ConfigError(f"cost.{n}", getattr(self, n),
                                  f"must be >= {MIN_COST_REF:.0e} (keeps J finite)")
            object.__setattr__(self, n, r)

    def tolerances(self, e0: np.ndarray) -> np.ndarray:
        """Settling band per output for initial errors e0 (SI units; shape (4,) or (n, 4),
        the result broadcasting alike)."""
        if self.settling == "absolute":
            return np.full(4, self.abs_tol)
        tol = self.band * np.abs(e0)
        return np.where(tol > 0.0, tol, self.abs_tol)

    def norms(self) -> tuple[float, float, float]:
        """Divisors of SIVCL, SST, SLRS."""
        if not self.normalise:
            return (1.0, 1.0, 1.0)
        return (self.sivcl_ref, self.sst_ref, self.slrs_ref)


@dataclass(frozen=True)
class Limits:
    """Divergence limits: a flight beyond them ends with status 'diverged'."""

    max_angle_deg: float = 90.0
    max_speed_m_s: float = 100.0
    max_rate_rad_s: float = 100.0
    max_estimate_factor: float = math.inf

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v) or v <= 0:
                raise ConfigError(f"limits.{f.name}", v, "must be a number > 0 (inf allowed)")
            object.__setattr__(self, f.name, float(v))
        if self.max_angle_deg > 90.0:
            raise ConfigError("limits.max_angle_deg", self.max_angle_deg, "must be <= 90")
        if self.max_estimate_factor < 1.0:
            raise ConfigError("limits.max_estimate_factor", self.max_estimate_factor,
                              "must be >= 1 (a_hat(0) itself would count as wind-up)")


@dataclass(frozen=True)
class Tuning:
    """PSO tuning (eqs. 32-39) over a box split into subregions^dim parts (Remark 2)."""

    parameters: tuple = ("lambda", "gamma1", "k_d")
    lower: tuple = (0.01, 0.01, 0.01)
    upper: tuple = (500.0, 500.0, 500.0)
    subregions: int = 5
    particles: int = 8
    iterations: int = 100
    w0: float = 1.0
    alpha: float = 0.99
    xi1: float = 2.0
    xi2: float = 2.0
    seed: int = 0
    dt_s: float = 1e-3
    early_stop: bool = True
    chunk_size: Any = "auto"
    method: str = "de"
    scale: Any = "log"
    budget: int = 30_000
    samples: int = 16
    aggregate: str = "mean"
    validation_samples: int = 1000
    validate_top: int = 5
    popsize: int = 0
    rescore_top: int = 16
    rescore_samples: int = 256
    starts: int = 1
    sampling: str = "sobol"

    def __post_init__(self):
        params = self.parameters
        if not isinstance(params, list | tuple) or not params:
            raise ConfigError("tuning.parameters", params, "must be a non-empty list of names")
        gains = sorted({g for names in CONTROLLER_GAINS.values() for g in names})
        allowed = gains + [f"{g}.{i}" for g in gains for i in OUTPUTS] + list(DESIGN_NAMES)
        for p in params:
            if p not in allowed:
                raise ConfigError("tuning.parameters", p,
                                  "each must be a gain of the controller (adaptive: lambda, "
                                  "gamma1, k_d, gamma2; pid: ko, kp, ki, kd; lqr: q_pos, q_vel, "
                                  "r; smc: lambda, k, eta, phi), gain.output (e.g. gamma1.phi), "
                                  "observer.pole, observer.model, adaptation.antiwindup or "
                                  "rotors.priority")
        claimed: dict = {}
        for p in params:
            gain, _, out = p.partition(".")
            for o in ((out,) if out else OUTPUTS):
                if (gain, o) in claimed:
                    raise ConfigError("tuning.parameters", list(params),
                                      f"{p!r} overlaps {claimed[(gain, o)]!r}: each gain channel "
                                      "may be searched by one parameter only")
                claimed[(gain, o)] = p
        object.__setattr__(self, "parameters", tuple(params))
        for n in ("lower", "upper"):
            v = getattr(self, n)
            if not isinstance(v, list | tuple) or len(v) != len(params):
                raise ConfigError(f"tuning.{n}", v, f"must be a list of {len(params)} numbers")
            object.__setattr__(self, n, tuple(check_finite(f"tuning.{n}", x) for x in v))
        for lo, hi in zip(self.lower, self.upper, strict=True):
            if not hi > lo:
                raise ConfigError("tuning.upper", list(self.upper),
                                  f"the search box is empty or inverted: need upper > lower = "
                                  f"{list(self.lower)}")
        if any(x < 0 for x in self.lower):
            raise ConfigError("tuning.lower", list(self.lower), "gains must be >= 0")
        if any(x > MAX_SEARCH_BOUND for x in self.upper):
            raise ConfigError("tuning.upper", list(self.upper),
                              f"gains must be <= {MAX_SEARCH_BOUND:.0e}")
        if self.chunk_size != "auto" and (isinstance(self.chunk_size, bool)
                                          or not isinstance(self.chunk_size, int)
                                          or self.chunk_size < 1):
            raise ConfigError("tuning.chunk_size", self.chunk_size,
                              'must be "auto" or an integer >= 1')
        for n in ("subregions", "particles", "iterations", "seed"):
            v = getattr(self, n)
            low = 0 if n in ("iterations", "seed") else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ConfigError(f"tuning.{n}", v, f"must be an integer >= {low}")
        # only the paper's subregion search (paper-pso on the linear scale) splits the box
        split = not self.robust
        if split and self.subregions ** len(self.parameters) > MAX_SUBREGIONS:
            raise ConfigError("tuning.subregions", self.subregions,
                              f"subregions^{len(self.parameters)} must be <= {MAX_SUBREGIONS}")
        # every subregion must have a width (edges as in tuning.split_box)
        lo, hi = np.array(self.lower), np.array(self.upper)
        edges = lo[None, :] + (hi - lo)[None, :] * (np.arange(self.subregions + 1)
                                                    / self.subregions)[:, None]
        edges[0], edges[-1] = lo, hi
        if split and not np.all(np.diff(edges, axis=0) > 0):
            raise ConfigError("tuning.upper", list(self.upper),
                              f"the search box is too narrow to split into tuning.subregions = "
                              f"{self.subregions} parts per axis")
        for n in ("w0", "xi1", "xi2"):
            v = check_finite(f"tuning.{n}", getattr(self, n))
            if not 0.0 <= v <= MAX_PSO_COEFF:
                raise ConfigError(f"tuning.{n}", getattr(self, n),
                                  f"must lie in [0, {MAX_PSO_COEFF:g}]")
            object.__setattr__(self, n, v)
        alpha = check_positive("tuning.alpha", self.alpha)
        if alpha > 1.0:
            raise ConfigError("tuning.alpha", self.alpha,
                              "must lie in (0, 1] (the inertia weight w(t) = alpha^t w0 must "
                              "not grow)")
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "dt_s", check_positive("tuning.dt_s", self.dt_s))
        _bool("tuning.early_stop", self.early_stop)
        _choice("tuning.method", self.method, TUNING_METHODS)
        _choice("tuning.aggregate", self.aggregate, ("mean", "cvar"))
        _choice("tuning.sampling", self.sampling, SAMPLINGS)
        sc_ = self.scale
        scales = [sc_] * len(params) if isinstance(sc_, str) else sc_
        if not isinstance(scales, list | tuple) or len(scales) != len(params) \
                or any(x not in ("linear", "log") for x in scales):
            raise ConfigError("tuning.scale", sc_, f'must be "linear", "log" or a list of '
                              f'{len(params)} of them')
        for x, lo in zip(scales, self.lower, strict=True):
            if x == "log" and lo <= 0:
                raise ConfigError("tuning.lower", list(self.lower),
                                  "a log-scaled parameter needs lower > 0")
        object.__setattr__(self, "scale", sc_ if isinstance(sc_, str) else tuple(sc_))
        for n, low in (("budget", 1), ("samples", 1), ("validation_samples", 1),
                       ("validate_top", 1), ("popsize", 0), ("rescore_top", 1),
                       ("rescore_samples", 0), ("starts", 1)):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ConfigError(f"tuning.{n}", v, f"must be an integer >= {low}")
        if self.budget > 100_000_000:
            raise ConfigError("tuning.budget", self.budget, "at most 1e8 flights")

    @property
    def robust(self) -> bool:
        """True for the robust path (adaptquad.robust); False for the paper's subregion PSO."""
        return not (self.method == "paper-pso" and self.scale == "linear")


@dataclass(frozen=True)
class Variant:
    """A named set of overrides (e.g. observer on/off) run beside the base scenario."""

    name: str
    set: tuple = ()

    def __post_init__(self):
        check_name("variants.name", self.name)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated flight description: vehicle, controller and gains, reference,
    disturbance, observer, initial state, uncertainty, cost and tuning settings.

    A scenario is a tree of frozen dataclasses, one attribute per section of a scenario file
    (the schema, with units, defaults and allowed ranges, is ``docs/scenario-schema.md``).
    It is immutable: assigning to a field raises :class:`dataclasses.FrozenInstanceError`, and
    :meth:`replace` gives a modified copy. Every value is checked when the scenario is built,
    within each section and across sections (the initial roll and pitch must lie within
    ``limits.max_angle_deg``, the vehicle must hover within its rotor limits, ...); a value
    that is not allowed is a :class:`~adaptquad.ConfigError` naming the field.

    Build one with :func:`adaptquad.load_scenario` (a built-in scenario or a TOML file);
    ``Scenario()`` with keyword arguments of the attributes' names builds one directly
    (the defaults: the paper's Table 1 vehicle climbing from rest at the origin to hold
    z = 1 m).
    Units are SI, with two exceptions that follow the file format: fields whose names end in
    ``_deg`` are in degrees, and so are the angles of ``reference.offset`` and
    ``reference.amplitude``. The kernel and every result use radians.

    Parameters
    ----------
    name, description, vehicle, simulation, initial, reference, trajectory : optional
        The attributes of the same names, as keyword arguments; a section left out keeps
        its defaults.
    outer, gains, estimates, plant, rotors, disturbance, observer, adaptation : optional
        As above.
    controller, pid, lqr, smc, openloop, cost, limits, tuning, uncertainty, variants : optional
        As above.

    Attributes
    ----------
    name : str
        Scenario name, usable as one folder name (it names output folders).
    description : str
        One line saying what the scenario flies.
    vehicle : Vehicle
        Mass, inertias, rotor constants and rotor-speed limits (the paper's Table 1 by
        default).
    simulation : adaptquad.scenario.Simulation
        ``duration_s`` [s], integration step ``dt_s`` [s] (RK4), ``control_period_s`` [s] (a
        whole multiple of ``dt_s``; the command is held over each period) and
        ``record_every`` (record every n-th control sample).
    initial : adaptquad.scenario.Initial
        Initial state: ``position_m`` [m], ``attitude_deg`` (roll, pitch, yaw) [deg],
        ``velocity_m_s`` [m/s], Euler rates ``rates_deg_s`` [deg/s]; ``initial.state()`` is
        the 12-state vector in SI units (rad).
    reference : adaptquad.scenario.Reference
        Desired outputs q_d(t) = offset + amplitude sin(omega t + phase) for z [m] and phi,
        theta, psi [deg], with ``omega_rad_s`` [rad/s] and ``phase_rad`` [rad], four values
        each.
    trajectory : adaptquad.scenario.Trajectory
        A 3-D position trajectory (``kind`` = ``"circle"``, ``"figure8"`` or
        ``"waypoints"``) flown by the outer loop; ``"none"`` (the default) keeps
        ``reference``.
    outer : adaptquad.scenario.Outer
        The outer position loop of a trajectory: ``kp`` [1/s^2], ``kv`` [1/s], ``ki``
        [1/s^3], command-filter bandwidth ``filter_rad_s`` [rad/s], ``max_tilt_deg`` [deg].
    gains : adaptquad.scenario.Gains
        The adaptive controller's diagonal gains, four each (outputs z, phi, theta, psi):
        ``lambda_`` (Lambda [1/s], ``lambda`` in files), ``gamma1`` (Gamma1, eq. 23),
        ``k_d`` (K_D, eq. 21) and ``gamma2`` (Gamma2, eq. 24; 0 disables D_hat).
    estimates : adaptquad.scenario.Estimates
        ``factor``: the initial estimates a_hat(0) = factor x a(0), a = [m, Ixx, Iyy, Izz].
    plant : adaptquad.scenario.Plant
        ``dynamics`` (``"paper"``: eq. 6; ``"rigid-body"``: Newton-Euler), a schedule of the
        true parameters over time, and the rigid body's rotor lag, drag, wind, Dryden
        turbulence and sensor noise, bias and delay (``docs/plant.md``).
    rotors : adaptquad.scenario.Rotors
        ``limits``: clip the commanded rotor speeds to [``vehicle.w_min``,
        ``vehicle.w_max``]; ``priority``: ``"none"`` (the paper) or ``"attitude"``
        desaturation.
    disturbance : adaptquad.scenario.Disturbance
        The exosystem d = C chi, chi_dot = A chi (eq. 43; ``A`` 8x8, ``C`` 4x8, ``chi0``
        of eq. 44), acting for ``t_on_s`` <= t < ``t_off_s`` when ``enabled``.
    observer : adaptquad.scenario.Observer
        The disturbance observer (eqs. 45-49) and composite control (eq. 54): ``enabled``,
        ``compensate``, ``structure``, ``poles``, ``gains``, ``L``, ``model``,
        ``gamma_model``.
    adaptation : adaptquad.scenario.Adaptation
        ``enabled`` (False holds a_hat and D_hat at their initial values) and the adaptive
        law's anti-windup (``antiwindup``: ``"none"``, ``"freeze"``, ``"projection"``,
        ``"both"``).
    controller : adaptquad.scenario.Controller
        ``kind``: ``"adaptive"`` (the paper's controller), ``"pid"``, ``"lqr"``, ``"smc"`` or
        ``"openloop"`` (``docs/controllers.md``).
    pid, lqr, smc, openloop : adaptquad.scenario.PIDGains, LQRWeights, SMCGains, OpenLoop
        The baselines' gains (read only when ``controller.kind`` names them).
    cost : adaptquad.scenario.Cost
        The index: ``form`` = ``"tracking"`` (the default, well-posed) or ``"paper"`` (J of
        eqs. 26-31 with weights ``a``, ``b``, ``c``), the settling band (eq. 29) and the
        divergence penalties.
    limits : adaptquad.scenario.Limits
        Divergence limits: ``max_angle_deg``, ``max_speed_m_s``, ``max_rate_rad_s``,
        ``max_estimate_factor``; a flight beyond them ends with status ``"diverged"``.
    tuning : adaptquad.scenario.Tuning
        Settings of :func:`adaptquad.tune` (method, search space, budget, PSO coefficients
        of eqs. 32-39, seeds).
    uncertainty : adaptquad.uncertainty.Uncertainty
        Distributions of the true plant, the initial state and the disturbance flown by
        :func:`adaptquad.montecarlo` and ``simulate(sc, sample=i)``.
    variants : tuple of adaptquad.scenario.Variant
        Named sets of dotted overrides flown beside the base scenario by the command line
        (sim2's observer on and off).
    true_params : numpy.ndarray, shape (4,)
        a(0) = [m, Ixx, Iyy, Izz] of the vehicle [kg, kg m^2] (read-only property).
    initial_estimates : numpy.ndarray, shape (4,)
        a_hat(0) = ``estimates.factor`` x a(0) [kg, kg m^2], also the observer's and the
        baselines' nominal model (read-only property).

    See Also
    --------
    adaptquad.load_scenario : Load a built-in scenario or a scenario file.
    adaptquad.simulate : Fly a scenario.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3")
    >>> sc.name, sc.controller.kind, sc.simulation.duration_s
    ('sim3', 'adaptive', 15.0)
    >>> sc.initial.attitude_deg
    (10.0, 10.0, 10.0)
    >>> sc.true_params.tolist()
    [0.65, 0.0075, 0.0075, 0.013]
    >>> sc.name = "mine"
    Traceback (most recent call last):
    ...
    dataclasses.FrozenInstanceError: cannot assign to field 'name'
    >>> sc.replace(name="mine").name
    'mine'
    """

    name: str = "custom"
    description: str = ""
    vehicle: Vehicle = field(default_factory=Vehicle)
    simulation: Simulation = field(default_factory=Simulation)
    initial: Initial = field(default_factory=Initial)
    reference: Reference = field(default_factory=Reference)
    trajectory: Trajectory = field(default_factory=Trajectory)
    outer: Outer = field(default_factory=Outer)
    gains: Gains = field(default_factory=Gains)
    estimates: Estimates = field(default_factory=Estimates)
    plant: Plant = field(default_factory=Plant)
    rotors: Rotors = field(default_factory=Rotors)
    disturbance: Disturbance = field(default_factory=Disturbance)
    observer: Observer = field(default_factory=Observer)
    adaptation: Adaptation = field(default_factory=Adaptation)
    controller: Controller = field(default_factory=Controller)
    pid: PIDGains = field(default_factory=PIDGains)
    lqr: LQRWeights = field(default_factory=LQRWeights)
    smc: SMCGains = field(default_factory=SMCGains)
    openloop: OpenLoop = field(default_factory=OpenLoop)
    cost: Cost = field(default_factory=Cost)
    limits: Limits = field(default_factory=Limits)
    tuning: Tuning = field(default_factory=Tuning)
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    variants: tuple = ()

    def __post_init__(self):
        check_name("name", self.name)
        if not isinstance(self.description, str):
            raise ConfigError("description", self.description, "must be a string")
        names = [v.name for v in self.variants]
        for n in names:
            if names.count(n) > 1:
                raise ConfigError("variants.name", n, "variant names must be unique (each names "
                                  "its own output folder)")
        self._check_cross_fields()
        if self.rotors.limits and not self.vehicle.can_hover():
            v = self.vehicle
            raise ConfigError("vehicle.w_max", v.w_max,
                              f"the vehicle cannot hover within its rotor limits: hover speed "
                              f"{v.hover_speed:.1f} rad/s must lie in [w_min, w_max] = "
                              f"[{v.w_min}, {v.w_max}]")
        check_scenario(self)

    def _check_cross_fields(self) -> None:
        """Constraints between sections (the ones within a section are checked there)."""
        d = self.simulation.duration_s
        tdt = self.tuning.dt_s
        if not tdt < d:
            raise ConfigError("tuning.dt_s", tdt,
                              f"must be < simulation.duration_s = {d} s")
        steps = _whole_steps(d, tdt)
        if steps > MAX_STEPS:
            raise ConfigError("tuning.dt_s", tdt,
                              f"simulation.duration_s / tuning.dt_s = {steps:.3g} steps; at most "
                              f"{MAX_STEPS:.0e} steps per flight are allowed")
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError("tuning.dt_s", tdt,
                              f"must divide simulation.duration_s = {d} s into whole steps "
                              f"(it gives {steps:.6g})")
        lim = self.limits
        ini = self.initial
        if max(abs(ini.attitude_deg[0]), abs(ini.attitude_deg[1])) >= lim.max_angle_deg:
            raise ConfigError("initial.attitude_deg", list(ini.attitude_deg),
                              f"roll and pitch must be below limits.max_angle_deg = "
                              f"{lim.max_angle_deg:g} (the flight would diverge at t = 0)")
        if math.sqrt(sum(v * v for v in ini.velocity_m_s)) > lim.max_speed_m_s:
            raise ConfigError("initial.velocity_m_s", list(ini.velocity_m_s),
                              f"the speed must be <= limits.max_speed_m_s = "
                              f"{lim.max_speed_m_s:g} (the flight would diverge at t = 0)")
        if max(abs(math.radians(r)) for r in ini.rates_deg_s) > lim.max_rate_rad_s:
            raise ConfigError("initial.rates_deg_s", list(ini.rates_deg_s),
                              f"each rate must be <= limits.max_rate_rad_s = "
                              f"{lim.max_rate_rad_s:g} rad/s (the flight would diverge at t = 0)")
        dist = self.disturbance
        A = np.asarray(dist.A)
        dt_max = max(self.simulation.dt_s, tdt)
        if float(np.abs(A).sum(axis=0).max()) * dt_max > 700.0:  # ||exp(A dt)|| <= e^700
            raise ConfigError("disturbance.A", "(matrix)",
                              f"its entries are too large for the integration step: "
                              f"||A||_1 x dt must be <= 700 at dt = {dt_max} s (exp(A dt) "
                              "would overflow)")
        if self.observer.enabled:
            with np.errstate(all="ignore"):
                Lv = self.observer.gain_matrix(A, np.asarray(dist.C))
            if not np.all(np.isfinite(Lv)):
                raise ConfigError("observer.poles", list(self.observer.poles),
                                  "the observer gains they give overflow; choose poles closer "
                                  "to 0")
        kind = self.controller.kind
        if kind != "adaptive" and self.observer.enabled and self.observer.compensate:
            raise ConfigError("observer.compensate", True,
                              f"composite control (eq. 54) is implemented for controller.kind "
                              f"= 'adaptive' only, not {kind!r}; set observer.compensate = "
                              "false (the observer then only estimates d)")
        if dist.enabled and dist.t_on_s >= d:
            raise ConfigError("disturbance.t_on_s", dist.t_on_s,
                              f"must be < simulation.duration_s = {d} s when the disturbance is "
                              "enabled (it would never act)")

    def controller_gains(self) -> dict:
        """The tunable gains of the scenario's controller kind, one value per output.

        Returns
        -------
        dict of str to list of float
            Gain name (scenario-file form) -> 4 values for the outputs z, phi, theta, psi:
            the ``[gains]`` section for ``controller.kind = "adaptive"`` (``lambda``,
            ``gamma1``, ``k_d``, ``gamma2``), else the kind's own section (pid: ``ko``,
            ``kp``, ``ki``, ``kd``; lqr: ``q_pos``, ``q_vel``, ``r``; smc: ``lambda``,
            ``k``, ``eta``, ``phi``).

        Examples
        --------
        >>> import adaptquad as aq
        >>> aq.load_scenario("sim3").controller_gains()["k_d"]
        [0.5686, 0.5686, 0.5686, 0.5686]
        >>> pid = aq.load_scenario("sim3", {"controller.kind": "pid",
        ...                                 "observer.compensate": False})
        >>> sorted(pid.controller_gains())
        ['kd', 'ki', 'ko', 'kp']
        """
        kind = self.controller.kind
        if kind == "openloop":
            return {}  # a rotor-speed program, no gains
        return (self.gains if kind == "adaptive" else getattr(self, kind)).as_dict()

    def check_tuning(self) -> None:
        """Refuse (ConfigError) ``tuning.parameters`` that the controller kind does not have
        (checked when tuning starts: a scenario that only flies may keep the defaults)."""
        kind = self.controller.kind
        own = CONTROLLER_GAINS.get(kind, ())
        for p in self.tuning.parameters:
            if p in DESIGN_NAMES:
                if p == "adaptation.antiwindup" and kind != "adaptive":
                    raise ConfigError("tuning.parameters", p, f"adaptation.antiwindup is the "
                                      f"adaptive controller's, not controller.kind = {kind!r}'s")
                if p in ("observer.pole", "observer.enabled") and not self.observer.enabled:
                    raise ConfigError("tuning.parameters", p, f"{p} in the search needs the "
                                      "scenario's observer on (observer.enabled = true)")
                continue
            if p.partition(".")[0] not in own:
                raise ConfigError("tuning.parameters", p,
                                  f"controller.kind = {kind!r} tunes {', '.join(own)} (or "
                                  "gain.output); set tuning.parameters, tuning.lower and "
                                  "tuning.upper for it")

    # Derived quantities ---------------------------------------------------------------------
    @property
    def true_params(self) -> np.ndarray:
        """a(0) = [m, Ixx, Iyy, Izz]."""
        v = self.vehicle
        return np.array([v.m, v.Ixx, v.Iyy, v.Izz])

    @property
    def angle_sum(self) -> bool:
        """The kernel evaluates the stages' angles and trig by the angle sum (``simulation.trig =
        "angle-sum"`` or ``"auto"``, the default; :class:`Simulation`)."""
        return self.simulation.trig != "libm"

    @property
    def initial_estimates(self) -> np.ndarray:
        """a_hat(0) = factor * a(0); also the observer's nominal model."""
        return self.true_params * np.asarray(self.estimates.factor)

    def settling_tolerances(self, x0=None) -> np.ndarray:
        """The settling band per output (eq. 29), as the kernel receives it.

        The band of ``cost.settling = "relative"`` is ``cost.band`` x abs(e_i(0)) of the
        initial errors e(0) = q(0) - q_d(0) (``cost.abs_tol`` where e_i(0) = 0); that of
        ``"absolute"`` is ``cost.abs_tol`` (errata 17).

        Parameters
        ----------
        x0 : array_like, shape (12,) or (n, 12), optional
            Initial states in SI units (rad), in the 12-state order of
            :class:`~adaptquad.SimResult`; default the scenario's own, ``initial.state()``.

        Returns
        -------
        numpy.ndarray, shape (4,) or (n, 4)
            Band per output z [m], phi, theta, psi [rad]. In relative mode one row per initial
            state; in absolute mode always (4,) (the same band for every state).

        Examples
        --------
        >>> import adaptquad as aq
        >>> aq.load_scenario("sim3").settling_tolerances().tolist()
        [0.01, 0.01, 0.01, 0.01]
        >>> hover = aq.load_scenario("hover")  # 2 % of a 10 deg initial roll error
        >>> hover.cost.settling, hover.settling_tolerances().round(5).tolist()
        ('relative', [0.01, 0.00349, 0.01, 0.01])
        """
        x0 = self.initial.state() if x0 is None else np.asarray(x0, dtype=float)
        e0 = x0[..., 2:6] - self.reference.evaluate([0.0])[0]
        return np.asarray(self.cost.tolerances(e0), dtype=float)

    def to_dict(self) -> dict:
        """The scenario as a nested plain dict, in scenario-file form.

        Returns
        -------
        dict
            ``"name"``, ``"description"``, ``"vehicle"`` (a table of the vehicle's values)
            and one table per section (field -> value, tuples as lists, file names such as
            ``lambda``), plus ``"variants"`` when there are any; the undrawn quantities of
            ``[uncertainty]`` are left out. It round-trips:
            :func:`adaptquad.scenario.scenario_from_dict` of it equals the scenario, and
            :func:`adaptquad.scenario.to_toml` writes it as a scenario file.

        Examples
        --------
        >>> import adaptquad as aq
        >>> from adaptquad.scenario import scenario_from_dict
        >>> sc = aq.load_scenario("sim3")
        >>> d = sc.to_dict()
        >>> d["gains"]["lambda"], d["simulation"]["dt_s"]
        ([0.8193, 0.8193, 0.8193, 0.8193], 0.001)
        >>> scenario_from_dict(d) == sc
        True
        """
        return scenario_to_dict(self)

    def replace(self, **overrides) -> Scenario:
        """A copy with dotted-name overrides applied, validated again as a whole.

        Parameters
        ----------
        **overrides
            ``section.field`` -> value, in scenario-file form and units, as the command line's
            ``--set`` and the ``overrides`` of :func:`adaptquad.load_scenario`
            (``"gains.lambda": 2.0``; ``"initial.attitude_deg": [5.0, 0.0, 0.0]`` in
            degrees); ``name`` and ``description`` are plain keywords. Dotted names are not
            Python identifiers, so pass them as ``**{...}``.

        Returns
        -------
        Scenario
            The new scenario; the scenario itself is unchanged.

        Raises
        ------
        ConfigError
            An unknown field, or a value that is not allowed (alone or with the rest).

        Examples
        --------
        >>> import adaptquad as aq
        >>> sc = aq.load_scenario("sim3")
        >>> fast = sc.replace(**{"gains.lambda": 2.0, "simulation.duration_s": 5.0})
        >>> fast.gains.lambda_, fast.simulation.duration_s
        ((2.0, 2.0, 2.0, 2.0), 5.0)
        >>> sc.gains.lambda_
        (0.8193, 0.8193, 0.8193, 0.8193)
        """
        return apply_overrides(self, overrides)


_SECTIONS = {
    "simulation": Simulation,
    "initial": Initial,
    "reference": Reference,
    "trajectory": Trajectory,
    "outer": Outer,
    "gains": Gains,
    "estimates": Estimates,
    "plant": Plant,
    "rotors": Rotors,
    "disturbance": Disturbance,
    "observer": Observer,
    "adaptation": Adaptation,
    "controller": Controller,
    "pid": PIDGains,
    "lqr": LQRWeights,
    "smc": SMCGains,
    "openloop": OpenLoop,
    "cost": Cost,
    "limits": Limits,
    "tuning": Tuning,
    "uncertainty": Uncertainty,
}


def _file_key(cls, name: str) -> str:
    return "lambda" if (cls in (Gains, SMCGains) and name == "lambda_") else name


def _section_from_mapping(cls, data: Any, where: str):
    if not isinstance(data, dict):
        raise ConfigError(where, data, "must be a table")
    names = {_file_key(cls, f.name): f.name for f in fields(cls)}
    kwargs = {}
    for key, val in data.items():
        if key not in names:
            raise ConfigError(f"{where}.{key}", val,
                              f"unknown key; allowed: {', '.join(sorted(names))}")
        kwargs[names[key]] = val
    try:
        return cls(**kwargs)
    except TypeError as exc:  # wrong type that the dataclass did not catch itself
        raise ConfigError(where, data, f"invalid value ({exc})") from None


def scenario_from_dict(data: dict, base_dir: Path | None = None, _seen: tuple = ()
                       ) -> Scenario:
    """Build a Scenario from a nested mapping (as read from TOML). Unknown keys are errors.

    ``base = "sim3-uncertain"`` (a built-in name, or a scenario file's path relative to
    ``base_dir``) starts from that scenario: each of this mapping's sections overrides the
    base's fields one by one; ``vehicle`` as a file (a string, or a table with ``file``)
    replaces the base's vehicle, and ``variants`` replaces its variants.
    """
    if not isinstance(data, dict):
        raise ConfigError("scenario", data, "must be a table")
    if "base" in data:
        data = _on_base(data, base_dir, _seen)
    kwargs: dict = {}
    allowed = {"name", "description", "vehicle", "variants", *_SECTIONS}
    for key in data:
        if key not in allowed:
            raise ConfigError(key, data[key], f"unknown key; allowed: {', '.join(sorted(allowed))}")
    if "name" in data:
        kwargs["name"] = check_name("name", data["name"])
    if "description" in data:
        if not isinstance(data["description"], str):
            raise ConfigError("description", data["description"], "must be a string")
        kwargs["description"] = data["description"]
    veh = data.get("vehicle")
    if veh is not None:
        if isinstance(veh, str):
            if not veh:
                raise ConfigError("vehicle", veh, "must be a vehicle file path or a table")
            p = Path(veh)
            if base_dir is not None and not p.is_absolute():
                p = base_dir / p
            kwargs["vehicle"] = load_vehicle(p)
        elif isinstance(veh, dict):
            base = {}
            if "file" in veh:
                if not isinstance(veh["file"], str) or not veh["file"]:
                    raise ConfigError("vehicle.file", veh["file"], "must be a file path")
                p = Path(veh["file"])
                if base_dir is not None and not p.is_absolute():
                    p = base_dir / p
                base = load_vehicle(p).to_dict()
                veh = {k: v for k, v in veh.items() if k != "file"}
            else:
                base = Vehicle().to_dict()
            merged = {**base, **veh}
            kwargs["vehicle"] = vehicle_from_mapping(merged)
        else:
            raise ConfigError("vehicle", veh, "must be a table or a vehicle file path")
    tun = data.get("tuning")
    cost = data.get("cost", {})
    if isinstance(tun, dict) and "divergence_penalty" in tun and isinstance(cost, dict):
        data = {**data, "tuning": {k: v for k, v in tun.items() if k != "divergence_penalty"},
                "cost": {**cost, "paper_penalty": _legacy_penalty(tun["divergence_penalty"],
                                                                  cost)}}
    for sec, cls in _SECTIONS.items():
        if sec in data:
            kwargs[sec] = _section_from_mapping(cls, data[sec], sec)
    if "variants" in data:
        vs = data["variants"]
        if not isinstance(vs, list):
            raise ConfigError("variants", vs, "must be an array of tables [[variants]]")
        out = []
        for i, v in enumerate(vs):
            if not isinstance(v, dict) or set(v) - {"name", "set"} or "name" not in v:
                raise ConfigError(f"variants[{i}]", v, "needs 'name' and optionally 'set'")
            st = v.get("set", {})
            if not isinstance(st, dict):
                raise ConfigError(f"variants[{i}].set", st, "must be a table of dotted keys")
            out.append(Variant(name=check_name(f"variants[{i}].name", v["name"]),
                               set=tuple(_flatten(st).items())))
        kwargs["variants"] = tuple(out)
    sc = Scenario(**kwargs)
    check_variants(sc)
    return sc


def _on_base(data: dict, base_dir: Path | None, seen: tuple) -> dict:
    """``data`` (without its ``base`` key) laid over the resolved base scenario's mapping."""
    src = data["base"]
    if not isinstance(src, str) or not src:
        raise ConfigError("base", src, "must be a built-in scenario's name or a scenario file")
    if src not in builtin_names():
        p = Path(src)
        src = str(base_dir / p if base_dir is not None and not p.is_absolute() else p)
        if not Path(src).is_file():
            raise ConfigError("base", data["base"], f"no such file ({src}) and not a built-in "
                              f"scenario ({', '.join(builtin_names())})")
        key = str(Path(src).resolve())
    else:
        key = src
    if key in seen:
        raise ConfigError("base", data["base"], "is a base of itself (a cycle of scenario files)")
    merged = scenario_to_dict(_load_scenario(src, (*seen, key)))
    for k, v in data.items():
        if k == "base":
            continue
        file_vehicle = k == "vehicle" and (isinstance(v, str)
                                           or isinstance(v, dict) and "file" in v)
        if isinstance(v, dict) and isinstance(merged.get(k), dict) and not file_vehicle:
            merged[k] = {**merged[k], **v}
        else:
            merged[k] = v
    return merged


def check_variants(sc: Scenario) -> None:
    """Apply each variant's overrides to the base scenario: a bad one is a ConfigError now,
    before any flight is run or written."""
    base = dataclasses.replace(sc, variants=()) if sc.variants else sc
    for i, v in enumerate(sc.variants):
        try:
            apply_overrides(base, dict(v.set))
        except ConfigError as exc:
            raise ConfigError(f"variants[{i}] ({v.name}): {exc.field}", exc.value,
                              exc.allowed) from None


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def scenario_identity(sc: Scenario) -> dict:
    """:func:`scenario_to_dict` without the settings that only say how a run is executed
    (``tuning.chunk_size``): what the checkpoints of a tuning or a study are keyed on."""
    d = scenario_to_dict(sc)
    d["tuning"] = {k: v for k, v in d["tuning"].items() if k != "chunk_size"}
    return d


def scenario_to_dict(sc: Scenario) -> dict:
    """Nested plain dict of a scenario (tuples as lists), in scenario-file form."""
    out: dict = {"name": sc.name, "description": sc.description}
    out["vehicle"] = {k: v for k, v in sc.vehicle.to_dict().items()}
    for sec, cls in _SECTIONS.items():
        obj = getattr(sc, sec)
        d = {}
        for f in fields(cls):
            v = getattr(obj, f.name)
            if cls is Observer and f.name == "L" and obj.structure != "matrix":
                continue
            if v is None:  # [uncertainty]: a quantity that is not drawn
                continue
            d[_file_key(cls, f.name)] = _plain(v)
        out[sec] = d
    if sc.variants:
        out["variants"] = [{"name": v.name, "set": dict(v.set)} for v in sc.variants]
    return out


def _plain(v):
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def apply_overrides(sc: Scenario, overrides: dict) -> Scenario:
    """Return a new Scenario with dotted-name overrides applied and everything re-validated."""
    if not overrides:
        return sc
    data = copy.deepcopy(scenario_to_dict(sc))
    if LEGACY_PENALTY in overrides:
        overrides = dict(overrides)
        pen = _legacy_penalty(overrides.pop(LEGACY_PENALTY),
                              {"paper_penalty": overrides["cost.paper_penalty"]}
                              if "cost.paper_penalty" in overrides else None)
        overrides["cost.paper_penalty"] = pen
    for key, val in overrides.items():
        parts = key.split(".")
        if parts[0] in ("name", "description") and len(parts) == 1:
            data[parts[0]] = val
            continue
        if len(parts) != 2 or parts[0] not in data or not isinstance(data[parts[0]], dict):
            raise ConfigError(key, val, "unknown field; use section.field, e.g. gains.lambda")
        sec, name = parts
        if name not in data[sec]:
            cls = _SECTIONS.get(sec)
            names = sorted({_file_key(cls, f.name) for f in fields(cls)}) if cls else []
            if name not in names:
                raise ConfigError(key, val, f"unknown field; {sec} has: {', '.join(names)}")
        data[sec][name] = val
    variants = data.pop("variants", None)
    new = scenario_from_dict(data)
    if variants is not None:
        new = dataclasses.replace(new, variants=sc.variants)
        check_variants(new)
    return new


def parse_value(text: str, field: str = "--set") -> Any:
    """Parse a ``--set`` value as a TOML value (numbers, booleans, lists, strings).

    Text that is not a TOML value is returned as a string (a bare word); a value nested too
    deeply or too long is a ConfigError naming ``field``.
    """
    import tomllib

    from .fileio import MAX_INPUT_BYTES, check_depth, depth_error

    if len(text) > MAX_INPUT_BYTES:
        raise ConfigError(field, text, f"is longer than {MAX_INPUT_BYTES} characters")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise depth_error(field, text) from None
    check_depth(value, field, text)
    return value


def load_scenario(source: str | Path, overrides: dict | None = None) -> Scenario:
    """Load a built-in scenario by name or a scenario TOML file, and validate it.

    Parameters
    ----------
    source : str or path
        A built-in scenario's name (``"sim1"``, ``"sim2"``, ``"sim3"``, ``"sim3-uncertain"``,
        ``"hover"``, ``"figure8"``, ``"waypoints"``; :func:`list_scenarios`) or the path of a
        scenario file (schema: docs/scenario-schema.md). A file's relative paths (its
        ``vehicle = "my-vehicle.toml"``, its ``base = "other.toml"``) are taken from the
        file's folder; ``base = "sim3-uncertain"`` starts the file from that scenario.
    overrides : dict, optional
        Dotted field -> value, applied after loading as the command line's ``--set`` is:
        ``{"gains.lambda": 2.0, "simulation.duration_s": 5.0}``, in the scenario file's units
        (SI; angles in rad except fields whose name ends in ``_deg``, and the angles of
        ``reference.offset`` and ``reference.amplitude``, in degrees).

    Returns
    -------
    Scenario
        Frozen and validated; :meth:`Scenario.replace` gives a modified copy.

    Raises
    ------
    ConfigError
        A missing file, an unknown field, or a value out of range: the message names the
        field, the value and what is allowed.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"gains.lambda": 2.0})
    >>> sc.gains.lambda_
    (2.0, 2.0, 2.0, 2.0)
    >>> sc.simulation.duration_s, sc.simulation.dt_s
    (15.0, 0.001)
    """
    sc = _load_scenario(source, ())
    return apply_overrides(sc, overrides) if overrides else sc


def _load_scenario(source: str | Path, seen: tuple) -> Scenario:
    from .fileio import decode_text, parse_toml, read_toml

    src = str(source)
    if src in builtin_names():
        raw = resources.files("adaptquad").joinpath(f"scenarios/{src}.toml").read_bytes()
        label = f"built-in scenario {src}"
        data = parse_toml(decode_text(raw, "scenario file", label), "scenario file", label)
        base = None
    else:
        p = Path(src)
        try:
            exists = p.is_file()
        except (OSError, ValueError):  # a name too long for the file system, a NUL byte
            exists = False
        if not exists:
            raise ConfigError("scenario", src,
                              f"no such file and not a built-in scenario "
                              f"({', '.join(builtin_names())})")
        data = read_toml(p, "scenario file")
        base = p.parent
    return scenario_from_dict(data, base_dir=base, _seen=seen)


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    d = resources.files("adaptquad").joinpath("scenarios")
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def list_scenarios() -> list[tuple[str, str]]:
    """The scenarios shipped with the package, with their descriptions.

    Each is loaded (and validated) to read its description, as ``adaptquad scenarios``
    lists them.

    Returns
    -------
    list of tuple of (str, str)
        ``(name, description)`` of every built-in scenario, sorted by name; each name is a
        valid ``source`` of :func:`adaptquad.load_scenario`.

    See Also
    --------
    adaptquad.load_scenario : Load one of them.

    Examples
    --------
    >>> import adaptquad as aq
    >>> names = [name for name, _ in aq.list_scenarios()]
    >>> names
    ['figure8', 'hover', 'sim1', 'sim2', 'sim3', 'sim3-uncertain', 'waypoints']
    >>> dict(aq.list_scenarios())["sim3"].startswith("Paper Sim 3")
    True
    """
    return [(n, load_scenario(n).description) for n in builtin_names()]


def to_toml(data: dict) -> str:
    """Serialise a scenario dict (as from scenario_to_dict) to TOML text."""
    lines: list[str] = []
    top = {k: v for k, v in data.items() if not isinstance(v, dict) and k != "variants"}
    for k, v in top.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{k}]")
            for kk, vv in v.items():
                lines.append(f"{kk} = {_toml_value(vv)}")
    for var in data.get("variants", []):
        lines.append("")
        lines.append("[[variants]]")
        lines.append(f"name = {_toml_value(var['name'])}")
        sets = ", ".join(f'"{k}" = {_toml_value(v)}' for k, v in var["set"].items())
        lines.append(f"set = {{ {sets} }}")
    return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")
