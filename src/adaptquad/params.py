"""Vehicle parameters (the paper's Table 1) as a frozen, validated dataclass.

Symbols: ``m`` mass [kg], ``Ixx, Iyy, Izz`` inertias [kg m^2], ``Jr`` rotor inertia [kg m^2],
``L`` arm length [m], ``b`` thrust coefficient [N s^2], ``d`` drag coefficient [N m s^2],
``g`` gravity [m/s^2], ``w_min, w_max`` rotor-speed limits [rad/s].
Derived values (hover speed, allocation matrix) are computed, never stored.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from importlib import resources
from pathlib import Path

from .errors import ConfigError

UNITS = {
    "g": "m/s^2",
    "m": "kg",
    "Ixx": "kg m^2",
    "Iyy": "kg m^2",
    "Izz": "kg m^2",
    "Jr": "kg m^2",
    "L": "m",
    "b": "N s^2",
    "d": "N m s^2",
    "w_min": "rad/s",
    "w_max": "rad/s",
}


def check_finite(field: str, value: object) -> float:
    """Return ``value`` as a float, or raise ConfigError if it is not a finite real number."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(field, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(field, value, "must be finite (no NaN or infinity)")
    return v


def check_positive(field: str, value: object) -> float:
    """Return ``value`` as a float, or raise ConfigError unless it is finite and > 0."""
    v = check_finite(field, value)
    if v <= 0.0:
        raise ConfigError(field, value, "must be > 0")
    return v


@dataclass(frozen=True)
class Vehicle:
    """Quadrotor parameters of the model of eq. 6 and the allocation of eq. 5 (SI units).

    Frozen and validated on construction (a value that is not allowed is a
    :class:`~adaptquad.ConfigError` naming ``vehicle.<field>``); derived values are computed,
    never stored. The defaults are the paper's Table 1 (Bouabdallah and Siegwart, 2006),
    which :func:`adaptquad.load_vehicle` also reads from the package's ``table1.toml``.

    Parameters
    ----------
    m, Ixx, Iyy, Izz, Jr, L, b, d, g, w_min, w_max : float, optional
        See Attributes (each a finite number; ``m``, the inertias, ``L``, ``b``, ``d`` and
        ``g`` > 0, ``Jr`` >= 0, 0 <= ``w_min`` < ``w_max``).
    name : str, default "paper-table1"
        A label (written into results).

    Attributes
    ----------
    m : float
        Mass [kg] (0.650).
    Ixx, Iyy, Izz : float
        Moments of inertia about the body axes [kg m^2] (7.5e-3, 7.5e-3, 1.3e-2).
    Jr : float
        Rotor inertia [kg m^2] (6e-5), of the gyroscopic term Jr Omega_r.
    L : float
        Arm length, centre to rotor axis [m] (0.23).
    b : float
        Thrust coefficient [N s^2]: a rotor at w rad/s gives thrust b w^2 (3.13e-5).
    d : float
        Drag (yaw torque) coefficient [N m s^2]: torque d w^2 (7.5e-7).
    g : float
        Gravity [m/s^2] (9.8).
    w_min, w_max : float
        Rotor-speed limits [rad/s] (0 and 279), applied when ``rotors.limits`` is on.
    name : str
        The vehicle's label.
    hover_speed : float
        Rotor speed at which four equal rotors carry the weight, sqrt(m g / (4 b)) [rad/s]
        (read-only property).
    max_thrust : float
        Total thrust with every rotor at ``w_max``, 4 b w_max^2 [N] (read-only property).

    See Also
    --------
    adaptquad.load_vehicle : Read a vehicle file.
    adaptquad.Scenario : Its ``vehicle`` attribute holds one.

    Examples
    --------
    >>> import adaptquad as aq
    >>> v = aq.Vehicle()
    >>> v.m, v.w_max
    (0.65, 279.0)
    >>> round(v.hover_speed, 2), round(v.max_thrust, 3), v.can_hover()
    (225.56, 9.746, True)
    >>> heavy = v.scaled([1.2, 1.0, 1.0, 1.0])  # 20 % heavier, same inertias
    >>> round(heavy.m, 3), heavy.Ixx
    (0.78, 0.0075)
    >>> aq.Vehicle(m=-1.0)
    Traceback (most recent call last):
    ...
    adaptquad.errors.ConfigError: vehicle.m = -1.0: must be > 0
    """

    m: float = 0.650
    Ixx: float = 7.5e-3
    Iyy: float = 7.5e-3
    Izz: float = 1.3e-2
    Jr: float = 6e-5
    L: float = 0.23
    b: float = 3.13e-5
    d: float = 7.5e-7
    g: float = 9.8
    w_min: float = 0.0
    w_max: float = 279.0
    name: str = "paper-table1"

    def __post_init__(self) -> None:
        for f in ("m", "Ixx", "Iyy", "Izz", "L", "b", "d", "g"):
            object.__setattr__(self, f, check_positive(f"vehicle.{f}", getattr(self, f)))
        jr = check_finite("vehicle.Jr", self.Jr)
        if jr < 0.0:
            raise ConfigError("vehicle.Jr", self.Jr, "must be >= 0")
        object.__setattr__(self, "Jr", jr)
        wmin = check_finite("vehicle.w_min", self.w_min)
        wmax = check_finite("vehicle.w_max", self.w_max)
        if wmin < 0.0:
            raise ConfigError("vehicle.w_min", self.w_min, "must be >= 0 rad/s")
        if wmax <= wmin:
            raise ConfigError("vehicle.w_max", self.w_max, f"must be > w_min = {wmin} rad/s")
        object.__setattr__(self, "w_min", wmin)
        object.__setattr__(self, "w_max", wmax)

    # Derived values ---------------------------------------------------------------------------
    @property
    def hover_speed(self) -> float:
        """Rotor speed [rad/s] at which four equal rotors carry the weight: sqrt(m g / (4 b))."""
        return math.sqrt(self.m * self.g / (4.0 * self.b))

    @property
    def max_thrust(self) -> float:
        """Total thrust [N] with all rotors at w_max."""
        return 4.0 * self.b * self.w_max**2

    def can_hover(self) -> bool:
        """Whether the vehicle can hover within its rotor limits.

        Returns
        -------
        bool
            True when :attr:`hover_speed` lies within [``w_min``, ``w_max``].
        """
        return self.w_min <= self.hover_speed <= self.w_max

    def scaled(self, factors) -> Vehicle:
        """A copy with the mass and the inertias scaled.

        Parameters
        ----------
        factors : float or sequence of 4 floats
            Factors on m, Ixx, Iyy, Izz (one number scales all four).

        Returns
        -------
        Vehicle
            The scaled vehicle (rotor constants, ``g`` and limits unchanged).
        """
        scalar = isinstance(factors, int | float)
        f = [float(factors)] * 4 if scalar else [float(x) for x in factors]
        return replace(self, m=self.m * f[0], Ixx=self.Ixx * f[1], Iyy=self.Iyy * f[2],
                       Izz=self.Izz * f[3])

    def to_dict(self) -> dict:
        """The values as a plain dict.

        Returns
        -------
        dict
            Field name -> value, ``name`` included (the vehicle table of a scenario file).
        """
        return asdict(self)


VEHICLE_FIELDS = tuple(f.name for f in fields(Vehicle) if f.name != "name")


def vehicle_from_mapping(data: dict, where: str = "vehicle") -> Vehicle:
    """Build a Vehicle from a mapping of name -> value or name -> {value, unit, source}.

    Unknown keys are errors.
    """
    kwargs: dict = {}
    for key, val in data.items():
        if key in ("description",):
            continue
        if key == "name":
            kwargs["name"] = str(val)
            continue
        if key not in VEHICLE_FIELDS:
            raise ConfigError(f"{where}.{key}", val,
                              f"unknown key; allowed: {', '.join(VEHICLE_FIELDS)}")
        if isinstance(val, dict):
            extra = set(val) - {"value", "unit", "source"}
            if extra or "value" not in val:
                raise ConfigError(f"{where}.{key}", val,
                                  "a table must have 'value' and optionally 'unit', 'source'")
            unit = val.get("unit")
            if unit is not None and unit != UNITS[key]:
                raise ConfigError(f"{where}.{key}.unit", unit, f"must be '{UNITS[key]}'")
            val = val["value"]
        kwargs[key] = val
    try:
        return Vehicle(**kwargs)
    except ConfigError as exc:
        if where != "vehicle":
            raise ConfigError(exc.field.replace("vehicle.", f"{where}.", 1), exc.value,
                              exc.allowed) from None
        raise


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load a vehicle file, or the paper's Table 1 shipped with the package.

    A vehicle file is TOML with one entry per parameter (``m``, ``Ixx``, ``Iyy``, ``Izz``,
    ``Jr``, ``L``, ``b``, ``d``, ``g``, ``w_min``, ``w_max``; the ones left out keep Table 1's
    values), each a number in SI units or a table ``{value, unit, source}`` whose ``unit``, if
    given, must be the parameter's (``"kg"``, ``"kg m^2"``, ``"N s^2"``, ...); optional
    ``name`` and ``description``. Unknown keys are errors.

    Parameters
    ----------
    path : str or path, optional
        The vehicle file; ``None`` (the default) loads Table 1 (``data/table1.toml``).

    Returns
    -------
    Vehicle
        Frozen and validated.

    Raises
    ------
    ConfigError
        A missing or unreadable file, an unknown key, a wrong unit, or a value out of range
        (the message names the field, e.g. ``vehicle.m``).

    See Also
    --------
    adaptquad.Vehicle : The parameters and their units.

    Examples
    --------
    >>> import adaptquad as aq
    >>> v = aq.load_vehicle()
    >>> v.name, v.m, v.b
    ('paper-table1', 0.65, 3.13e-05)
    >>> import pathlib, tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     f = pathlib.Path(tmp) / "heavy.toml"
    ...     with open(f, "w") as fh:
    ...         print('name = "heavy"', file=fh)
    ...         print('m = { value = 0.9, unit = "kg" }', file=fh)
    ...     heavy = aq.load_vehicle(f)
    >>> heavy.name, heavy.m, heavy.Ixx
    ('heavy', 0.9, 0.0075)
    """
    from .fileio import decode_text, parse_toml, read_toml

    if path is None:
        raw = resources.files("adaptquad").joinpath("data/table1.toml").read_bytes()
        data = parse_toml(decode_text(raw, "vehicle file", "table1.toml"), "vehicle file",
                          "table1.toml")
    else:
        p = Path(path)
        try:
            exists = p.is_file()
        except (OSError, ValueError):
            exists = False
        if not exists:
            raise ConfigError("vehicle file", str(p), "file does not exist")
        data = read_toml(p, "vehicle file")
    return vehicle_from_mapping(data)


PAPER_VEHICLE = Vehicle()
