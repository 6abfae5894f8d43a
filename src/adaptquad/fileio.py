"""Atomic file writes (a temporary file in the target folder, then ``os.replace``), the one
JSON writer (non-finite numbers as null) and the one reader of every TOML and JSON file the
tool opens.

A reader (or a resumed run) never sees a half-written file.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def json_digest(obj: Any) -> str:
    """A short, stable identity of a JSON-able object (16 hex digits of its sorted-key SHA-256)."""
    import hashlib
    import json

    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------ JSON numbers
# JSON has no inf or nan: every JSON file adaptquad writes has a non-finite float as null
# (:func:`json_safe`); a reader that needs the value back maps null to what it stands for
# there (:func:`json_number`; e.g. a cost is +inf). Tuning files of older versions wrote the
# strings "inf", "-inf" and "nan"; json_number still reads them.
_LEGACY_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def json_safe(obj: Any) -> Any:
    """``obj`` as plain JSON: non-finite floats as None (null), arrays as lists, numpy scalars
    as Python numbers, keys as strings."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def json_text(obj: Any) -> str:
    """The text of every JSON file adaptquad writes (:func:`json_safe`, indented, newline)."""
    import json

    return json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as JSON atomically (non-finite floats as null, see :func:`json_safe`)."""
    text = json_text(obj)
    write_atomic(Path(path), lambda fh: fh.write(text))


def json_number(v: Any, null: float | None = math.nan) -> float:
    """A float read from an adaptquad JSON file: a number; null as ``null`` (what a non-finite
    value stands for where it is read; ``null=None``: null is refused); the legacy strings
    "inf", "-inf", "nan". Anything else (a bool, another string) raises ValueError."""
    if v is None:
        if null is None:
            raise ValueError("null where a number is required")
        return float(null)
    if isinstance(v, str):
        if v not in _LEGACY_NONFINITE:
            raise ValueError(f"not a number: {v!r}")
        return _LEGACY_NONFINITE[v]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"not a number: {v!r}")
    return float(v)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, write: Callable[[Any], None], mode: str = "w") -> None:
    """Write ``path`` through ``write(file_object)``, atomically; parents are created."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600
        kw = {"encoding": "utf-8", "newline": ""} if "b" not in mode else {}
        with os.fdopen(fd, mode, **kw) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        if path.is_dir() and not path.is_symlink():  # a damaged folder: a file's place is taken
            import shutil

            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


# ------------------------------------------------------------------------------ readers
# Every TOML and JSON file the tool opens (scenario and vehicle files, ``--set`` values, tuning
# checkpoints, manifests) goes through :func:`read_toml` / :func:`parse_toml` or
# :func:`read_json`: size capped, UTF-8 checked, nesting depth checked, and every failure a
# one-line :class:`~adaptquad.errors.ConfigError`.

MAX_INPUT_BYTES = 1 << 20  # 1 MiB: a scenario file is a few kB, a tuning record a few MB at most
MAX_JSON_BYTES = 256 << 20  # a subregion record of a large swarm
MAX_DEPTH = 16  # nested tables / arrays; a scenario needs at most 7 (variants with a matrix)


def depth_error(field: str, label: str) -> Exception:
    """The ConfigError of an input nested deeper than MAX_DEPTH."""
    from .errors import ConfigError

    return ConfigError(field, label, f"is nested deeper than {MAX_DEPTH} levels of tables or "
                                     "arrays; adaptquad inputs need at most 7")


def check_depth(data: Any, field: str, label: str, limit: int = MAX_DEPTH) -> None:
    """Raise ConfigError if dicts / lists in ``data`` nest deeper than ``limit`` (iterative)."""
    stack = [(data, 1)]
    while stack:
        obj, depth = stack.pop()
        if isinstance(obj, dict):
            children = obj.values()
        elif isinstance(obj, list | tuple):
            children = obj
        else:
            continue
        if depth > limit:
            raise depth_error(field, label)
        stack.extend((c, depth + 1) for c in children)


def _read_bytes(path: Path, field: str, limit: int) -> bytes:
    import stat

    from .errors import ConfigError

    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(field, str(path), "is not a regular file")
        if st.st_size > limit:
            raise ConfigError(field, str(path), f"is {st.st_size} bytes; at most {limit} bytes "
                                                "are read")
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except ConfigError:
        raise
    except OSError as exc:
        raise ConfigError(field, str(path), f"cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:  # e.g. an embedded NUL byte in the path
        raise ConfigError(field, str(path), f"is not a usable path ({exc})") from None
    if len(data) > limit:
        raise ConfigError(field, str(path), f"is larger than {limit} bytes")
    return data


def decode_text(data: bytes, field: str, label: str) -> str:
    """UTF-8 text of ``data`` (a leading byte-order mark is dropped), else a ConfigError."""
    from .errors import ConfigError

    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(field, label, f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at "
                                        f"offset {exc.start}); save it as UTF-8") from None
    return text[1:] if text.startswith("\ufeff") else text


def parse_toml(text: str, field: str, label: str) -> dict:
    """Parse TOML text; syntax errors, excessive nesting and size are one-line ConfigErrors."""
    import tomllib

    from .errors import ConfigError

    if len(text) > MAX_INPUT_BYTES:
        raise ConfigError(field, label, f"is larger than {MAX_INPUT_BYTES} characters")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(field, label, f"TOML syntax error: {exc}") from None
    except RecursionError:
        raise depth_error(field, label) from None
    check_depth(data, field, label)
    return data


def read_toml(path: str | os.PathLike[str], field: str = "scenario file") -> dict:
    """Read a TOML file: at most MAX_INPUT_BYTES, UTF-8, nesting checked (one-line errors)."""
    p = Path(path)
    return parse_toml(decode_text(_read_bytes(p, field, MAX_INPUT_BYTES), field, str(p)), field,
                      str(p))


def read_json(path: str | os.PathLike[str], field: str = "file",
              limit: int = MAX_JSON_BYTES) -> Any:
    """Read a JSON file written by adaptquad; any failure is a one-line ConfigError."""
    import json

    from .errors import ConfigError

    p = Path(path)
    text = decode_text(_read_bytes(p, field, limit), field, str(p))
    try:
        data = json.loads(text)
    except RecursionError:
        raise depth_error(field, str(p)) from None
    except ValueError as exc:
        raise ConfigError(field, str(p), f"is not valid JSON ({exc})") from None
    check_depth(data, field, str(p), limit=64)
    return data
