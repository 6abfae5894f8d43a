"""Result folders: one recorded flight written to disk.

A flight folder holds

``scenario.toml``
    the resolved scenario (every field, after overrides), loadable with ``load_scenario``;
``metrics.json``
    :func:`adaptquad.performance.flight_metrics` of the flight (status, per-output settling time
    and errors, rotor usage, cost terms, final estimates);
``trajectory.csv``
    one row per recorded control sample, the header gives names and units (``t_s``, ``z_m``,
    ``phi_rad``, ``w1_cmd_rad_s``, ...);
``trajectory.npz``
    every array of the :class:`~adaptquad.simulate.SimResult` under its attribute name;
``*.png``
    the figures of :func:`adaptquad.plots.standard_figures`;
``provenance.json``
    package, Python, NumPy and Numba versions, command line, scenario name, seed, start and end
    time (ISO 8601), host name and CPU.

Every file is written atomically (temporary file in the same folder, then ``os.replace``), and
the folder follows the protocol of :mod:`adaptquad.outdir`: ``manifest.json`` says whether it is
complete, ``force=True`` replaces the folder's content (never merges with it), an interrupted
run's folder is replaced by a rerun, and nothing else is overwritten.
"""

from __future__ import annotations

import os
import platform
import socket
import sys
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ResultExistsError
from .fileio import write_atomic, write_json

__all__ = ["RESULT_FILES", "write_flight", "has_results", "check_out_dir", "provenance",
           "trajectory_columns", "write_text", "now_iso"]

RESULT_FILES = ("scenario.toml", "metrics.json", "trajectory.csv", "trajectory.npz",
                "provenance.json", "result.json")

_NPZ_FIELDS = ("t", "states", "estimates", "dhat_bias", "kappa", "chi", "reference",
               "reference_rate", "w_cmd", "w_app", "u_cmd", "u_app", "disturbance",
               "disturbance_estimate", "true_params", "s", "lyapunov", "saturated",
               "position_reference", "measured")

# the 12 state rows: (name, unit) of their trajectory.csv columns
_STATE = (("x", "m"), ("y", "m"), ("z", "m"), ("phi", "rad"), ("theta", "rad"), ("psi", "rad"),
          ("vx", "m_s"), ("vy", "m_s"), ("vz", "m_s"), ("phi_dot", "rad_s"),
          ("theta_dot", "rad_s"), ("psi_dot", "rad_s"))
_OUT = ("z", "phi", "theta", "psi")
_OUT_UNIT = ("m", "rad", "rad", "rad")


def trajectory_columns() -> list[tuple[str, str, int]]:
    """(column name with unit, SimResult attribute, column index) of ``trajectory.csv``."""
    cols: list[tuple[str, str, int]] = [("t_s", "t", -1)]
    cols += [(f"{n}_{u}", "states", i) for i, (n, u) in enumerate(_STATE)]
    cols += [(f"{o}_ref_{u}", "reference", i)
             for i, (o, u) in enumerate(zip(_OUT, _OUT_UNIT, strict=True))]
    cols += [(f"w{i + 1}_cmd_rad_s", "w_cmd", i) for i in range(4)]
    cols += [(f"w{i + 1}_app_rad_s", "w_app", i) for i in range(4)]
    u_units = ("N", "N_m", "N_m", "N_m")
    cols += [(f"u{i + 1}_cmd_{u}", "u_cmd", i) for i, u in enumerate(u_units)]
    cols += [(f"u{i + 1}_app_{u}", "u_app", i) for i, u in enumerate(u_units)]
    p_units = (("m", "kg"), ("Ixx", "kg_m2"), ("Iyy", "kg_m2"), ("Izz", "kg_m2"))
    cols += [(f"{p}_hat_{u}", "estimates", i) for i, (p, u) in enumerate(p_units)]
    cols += [(f"{p}_true_{u}", "true_params", i) for i, (p, u) in enumerate(p_units)]
    d_units = ("m_s2", "rad_s2", "rad_s2", "rad_s2")
    cols += [(f"d_{o}_{u}", "disturbance", i)
             for i, (o, u) in enumerate(zip(_OUT, d_units, strict=True))]
    cols += [(f"dhat_{o}_{u}", "disturbance_estimate", i)
             for i, (o, u) in enumerate(zip(_OUT, d_units, strict=True))]
    s_units = ("m_s", "rad_s", "rad_s", "rad_s")
    cols += [(f"s_{o}_{u}", "s", i) for i, (o, u) in enumerate(zip(_OUT, s_units, strict=True))]
    cols += [("lyapunov_V", "lyapunov", -1), ("saturated", "saturated", -1)]
    return cols


def write_text(path: Path, text: str) -> None:
    """Write text atomically."""
    write_atomic(Path(path), lambda fh: fh.write(text))


def now_iso() -> str:
    """The current time, ISO 8601 with the UTC offset."""
    return datetime.now(UTC).astimezone().isoformat(timespec="seconds")


# ------------------------------------------------------------------------------ folder checks
def has_results(out_dir: str | os.PathLike[str]) -> bool:
    """True when ``out_dir`` or one of its immediate sub-folders holds result files."""
    d = Path(out_dir)
    if not d.is_dir():
        return False

    def holds(p: Path) -> bool:
        return any((p / n).exists() for n in RESULT_FILES) or any(p.glob("*.png"))

    return holds(d) or any(holds(s) for s in d.iterdir() if s.is_dir())


def check_out_dir(out_dir: str | os.PathLike[str], force: bool) -> Path:
    """Raise :class:`ResultExistsError` if ``out_dir`` holds results and ``force`` is false."""
    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise ResultExistsError(f"output path {d} exists and is not a folder")
    if not force and has_results(d):
        raise ResultExistsError(
            f"output folder {d} already holds results; pass --force to overwrite them "
            "or choose another folder with --out")
    return d


# ------------------------------------------------------------------------------ provenance
def _cpu() -> str:
    name = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{name or platform.machine()} ({os.cpu_count()} logical CPUs)"


def provenance(*, command: Sequence[str] | str | None = None, scenario: str | None = None,
               seed: int | None = None, started: str | None = None,
               finished: str | None = None) -> dict:
    """Versions, command line, scenario, seed, times and machine of a run."""
    import numba

    from . import __version__

    if command is None:
        command = sys.argv
    if not isinstance(command, str):
        command = " ".join(str(c) for c in command)
    return {
        "package": "adaptquad",
        "version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "command": command,
        "scenario": scenario,
        "seed": seed,
        "started": started or now_iso(),
        "finished": finished or now_iso(),
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "cpu": _cpu(),
    }


# ------------------------------------------------------------------------------ the writer
def _write_csv(path: Path, result) -> None:
    cols = trajectory_columns()
    if getattr(result, "position_reference", None) is not None:  # 3-D tracking's p_d
        cols += [(f"{a}_ref_m", "position_reference", i) for i, a in enumerate("xyz")]
    if getattr(result, "measured", None) is not None:  # what the controller saw (sensors)
        cols += [(f"{n}_meas_{u}", "measured", i) for i, (n, u) in enumerate(_STATE)]
    data = []
    for _, attr, i in cols:
        a = np.asarray(getattr(result, attr))
        data.append((a if i < 0 else a[:, i]).astype(float))
    table = np.column_stack(data) if data[0].size else np.zeros((0, len(cols)))
    header = ",".join(c[0] for c in cols)

    def write(fh):
        fh.write(header + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.10g")

    write_atomic(path, write)


def _write_npz(path: Path, result) -> None:
    arrays = {n: np.asarray(getattr(result, n)) for n in _NPZ_FIELDS
              if getattr(result, n, None) is not None}
    arrays["control_period_s"] = np.asarray(getattr(result, "control_period_s", np.nan))
    write_atomic(path, lambda fh: np.savez_compressed(fh, **arrays), mode="wb")


def _write_figures(result, out_dir: Path) -> tuple[list[str], str | None]:
    """Figures as PNG; returns (file names, warning or None).

    Numpy and matplotlib warnings (e.g. a diverged flight's huge values) are not shown: the
    flight's status says what happened.
    """
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _write_figures_quiet(result, out_dir)


def _write_figures_quiet(result, out_dir: Path) -> tuple[list[str], str | None]:
    from .plots import standard_figures as make

    # Figures are a view of the result, not the result: values matplotlib cannot draw (a
    # diverged flight's 1e300) skip the figure with a warning instead of failing the folder.
    try:
        figs = make(result)
    except (ValueError, OverflowError, ArithmeticError, RuntimeError) as exc:
        return [], f"figures skipped: the values cannot be drawn ({type(exc).__name__})"
    names, failed = [], []
    for name, fig in figs.items():
        fname = f"{name}.png"
        try:
            write_atomic(out_dir / fname,
                         lambda fh, fig=fig: fig.savefig(fh, format="png", dpi=120), mode="wb")
            names.append(fname)
        except (ValueError, OverflowError, ArithmeticError, RuntimeError):
            failed.append(fname)
        finally:
            if "matplotlib.pyplot" in sys.modules:  # free figures made with pyplot
                sys.modules["matplotlib.pyplot"].close(fig)
    if failed:
        return names, f"figures skipped, their values cannot be drawn: {', '.join(failed)}"
    return names, None


def write_flight(result, out_dir: str | os.PathLike[str], *, command=None, force: bool = False,
                 started: str | None = None, seed: int | None = None,
                 warn: Callable[[str], Any] | None = None) -> Path:
    """Write one flight's result folder and return its path.

    ``command`` (list or string; default ``sys.argv``) and ``started`` (ISO time; default now)
    go into ``provenance.json``. ``warn`` receives warning lines (e.g. figures skipped).

    Raises :class:`ResultExistsError` if the folder already holds results and ``force`` is
    false (see :mod:`adaptquad.outdir`; ``force`` replaces the folder's content).
    """
    from .outdir import open_output
    from .performance import flight_metrics
    from .scenario import scenario_to_dict, to_toml

    started = started or now_iso()
    sc = result.scenario
    with open_output(out_dir, "simulate", force=force) as folder:
        d = check_out_dir(folder.path, force)
        d.mkdir(parents=True, exist_ok=True)
        write_text(d / "scenario.toml", to_toml(scenario_to_dict(sc)))
        write_json(d / "metrics.json", flight_metrics(result))
        _write_csv(d / "trajectory.csv", result)
        _write_npz(d / "trajectory.npz", result)
        _, warning = _write_figures(result, d)
        if warning and warn is not None:
            warn(warning)
        write_json(d / "provenance.json",
                   provenance(command=command, scenario=sc.name, seed=seed, started=started))
        folder.complete()
    return d
