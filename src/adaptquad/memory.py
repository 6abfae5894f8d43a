"""Memory budgets: what a run will allocate, checked against what the process can get, before
anything is allocated.

:func:`available_bytes` is the least of: free memory (``MemAvailable`` + ``SwapFree`` of
``/proc/meminfo``), the room left in the process's cgroup (``memory.max - memory.current``) and,
per process, the room left under ``RLIMIT_AS`` / ``RLIMIT_DATA`` (the limit minus what the
process already maps). Where none of these can be read (not Linux) nothing is refused.
:func:`check` raises a one-line :class:`~adaptquad.errors.ConfigError` naming the field that
makes the run too large.
"""

from __future__ import annotations

import math
import os

from .errors import ConfigError

__all__ = ["available_bytes", "check", "format_bytes"]


def _meminfo() -> dict[str, int]:
    out = {}
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                key, _, rest = line.partition(":")
                parts = rest.split()
                if parts:
                    out[key] = int(parts[0]) * 1024
    except (OSError, ValueError):
        pass
    return out


def _status(key: str) -> int | None:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_room() -> int | None:
    try:
        with open("/proc/self/cgroup", encoding="utf-8") as fh:
            lines = fh.read().splitlines()
        rel = next(ln.split(":", 2)[2] for ln in lines if ln.startswith("0::"))
        base = os.path.join("/sys/fs/cgroup", rel.lstrip("/"))
        with open(os.path.join(base, "memory.max"), encoding="ascii") as fh:
            limit = fh.read().strip()
        if limit == "max":
            return None
        with open(os.path.join(base, "memory.current"), encoding="ascii") as fh:
            used = int(fh.read().strip())
        return max(0, int(limit) - used)
    except (OSError, ValueError, StopIteration, IndexError):
        return None


def _rlimit_room() -> int | None:
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return None
    rooms = []
    for name, status_key in (("RLIMIT_AS", "VmSize"), ("RLIMIT_DATA", "VmData")):
        lim = getattr(resource, name, None)
        if lim is None:
            continue
        soft, _ = resource.getrlimit(lim)
        if soft == resource.RLIM_INFINITY:
            continue
        used = _status(status_key) or 0
        rooms.append(max(0, soft - used))
    return min(rooms) if rooms else None


def available_bytes(per_process: bool = False) -> int | None:
    """Bytes the machine can still give (``per_process``: this process, under its rlimits)."""
    if per_process:
        return _rlimit_room()
    rooms = []
    info = _meminfo()
    if "MemAvailable" in info:
        rooms.append(info["MemAvailable"] + info.get("SwapFree", 0))
    cg = _cgroup_room()
    if cg is not None:
        rooms.append(cg)
    return min(rooms) if rooms else None


def format_bytes(n: float) -> str:
    """'1.2 GB'-style text."""
    if not math.isfinite(n):
        return "an unbounded amount"
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def as_float(n: int | float) -> float:
    """A byte count as a float (inf where a huge integer does not fit)."""
    try:
        return float(n)
    except OverflowError:
        return math.inf


def check(total_bytes: int | float, field: str, value: object, hint: str,
          per_process_bytes: int | float | None = None) -> None:
    """Raise ConfigError(field, value, ...) when the run cannot fit in memory.

    ``total_bytes``: all processes of the run together; ``per_process_bytes``: the largest single
    process (default: the total), compared with the per-process limits.
    """
    total = as_float(total_bytes)
    single = total if per_process_bytes is None else as_float(per_process_bytes)
    for need, room in ((total, available_bytes()), (single, available_bytes(per_process=True))):
        if room is not None and need > room:
            about = "about " if math.isfinite(need) else ""
            raise ConfigError(field, value, f"the run needs {about}{format_bytes(need)} of "
                                            f"memory but only {format_bytes(room)} is available; "
                                            f"{hint}")
