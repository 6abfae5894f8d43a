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
    """Quadrotor parameters of the model of eq. 6 and the allocation of eq. 5 (SI units)."""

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
        """Rotor speed [rad/s] at which four equal rotors carry the weight: sqrt(m g / 4 b)."""
        return math.sqrt(self.m * self.g / (4.0 * self.b))

    @property
    def max_thrust(self) -> float:
        """Total thrust [N] with all rotors at w_max."""
        return 4.0 * self.b * self.w_max**2

    def can_hover(self) -> bool:
        """True when the hover speed lies within [w_min, w_max]."""
        return self.w_min <= self.hover_speed <= self.w_max

    def scaled(self, factors) -> Vehicle:
        """Vehicle with m, Ixx, Iyy, Izz multiplied by four factors (a scalar applies to all)."""
        scalar = isinstance(factors, int | float)
        f = [float(factors)] * 4 if scalar else [float(x) for x in factors]
        return replace(self, m=self.m * f[0], Ixx=self.Ixx * f[1], Iyy=self.Iyy * f[2],
                       Izz=self.Izz * f[3])

    def to_dict(self) -> dict:
        """Plain dict of the values (name included)."""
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
    """Load a vehicle TOML file; ``None`` loads the paper's Table 1 shipped with the package."""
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
