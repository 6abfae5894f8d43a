"""The compiled closed loop, as parts (one module each, declaring its own fields in ``layout``):

- :mod:`.plant`: the model (eq. 6), rotor allocation (eq. 5) and limits;
- :mod:`.rigid`: a plant variant, the Newton-Euler rigid body with rotor lag, drag and wind;
- :mod:`.tracking`: a reference variant, 3-D position tracking by an outer loop;
- :mod:`.reference`: desired outputs and their derivatives;
- :mod:`.disturbance`: the exosystem (eqs. 43-44);
- :mod:`.observer`: the disturbance observer (eqs. 45-49) and composite control (eq. 54);
- :mod:`.index`: the performance index (eqs. 26-31) and the divergence checks;
- :mod:`.controllers`: one module per controller (the paper's adaptive one: eqs. 9-25);
- :mod:`.inlining`: a faster ``inline="always"`` for these parts' compilation (numba's IR
  inliner without its per-block scope copies);
- :mod:`.driver`: RK4, zero-order hold and the lanes over flights, written once; one compiled
  copy per controller and plant variant (:func:`kernel`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import itertools
import os
import re
import sys
import tempfile
import time
import types
from pathlib import Path

from . import inlining  # isort: split

# the common parts, in this order (their rows follow it), then the layout is fixed
from . import layout, plant  # isort: split

from . import reference  # isort: split

from . import disturbance  # isort: split

from . import observer  # isort: split

from . import index  # isort: split

from . import rigid  # isort: split

from . import tracking  # isort: split

from . import controllers

layout.seal()
# numba's inline="always" without its per-block scope copies (before anything compiles)
inlining.install()
_BUILTIN = tuple(controllers.names())  # registered on import (so in every worker process too)

_HERE = Path(__file__).resolve().parent
# the parts every driver is compiled from; a variant's module counts only in its own drivers
_PARTS = ("__init__", "inlining", "layout", "plant", "reference", "disturbance", "observer",
          "index", "driver", "vecmath", "controllers/defaults")
_MARK = "import adaptquad.kernels.controllers.adaptive as C  # @controller"
# variants: [plant] dynamics -> the plant module the driver flies (eq. 6 is "paper"), and
# whether the reference is the outputs' (the paper's) or a 3-D position trajectory's
PLANTS = {"paper": "plant", "rigid-body": "rigid"}
REFERENCES = {"outputs": "reference", "position": "tracking"}
_VARIANT_MARKS = {"plant": "import adaptquad.kernels.plant as plant  # @plant",
                  "reference": "import adaptquad.kernels.reference as reference  # @reference"}
_KEEP = 8  # generated drivers kept per controller and variant (older ones are removed)
_loaded: dict[str, types.ModuleType] = {}
# the sources as this process loaded them (hashed now, not when a driver is first asked for: a
# file edited or upgraded later must not key a driver compiled from the modules in memory)
_PART_HASH = hashlib.sha256(b"".join((_HERE / f"{n}.py").read_bytes() for n in _PARTS))
# the variants' sources (the defaults, plant and reference, are among _PARTS)
_VARIANT_SRC = {m: (_HERE / f"{m}.py").read_bytes()
                for m in (*PLANTS.values(), *REFERENCES.values()) if m not in _PARTS}
_TEMPLATE = (_HERE / "driver.py").read_text(encoding="utf-8")
_CTRL_HASH: dict[str, bytes] = {}


def cache_dir() -> Path:
    """Where the generated drivers (and numba's cache of them) live:
    ``$ADAPTQUAD_KERNEL_DIR``, else ``$XDG_CACHE_HOME/adaptquad/kernels`` (default
    ``~/.cache``), else a folder in the temporary directory when that is not writable."""
    env = os.environ.get("ADAPTQUAD_KERNEL_DIR")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    d = base / "adaptquad" / "kernels"
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        return d
    except OSError:
        return Path(tempfile.gettempdir()) / f"adaptquad-kernels-{os.getuid()}"


def driver_key(kind: str, dynamics: str = "paper", reference: str = "outputs") -> str:
    """The :func:`kernel` key of controller ``kind`` flying plant variant ``dynamics``
    (:data:`PLANTS`) on reference variant ``reference`` (:data:`REFERENCES`): ``"adaptive"``,
    ``"adaptive+rigid-body"``, ``"adaptive+rigid-body+position"``..."""
    if dynamics not in PLANTS:
        raise ValueError(f"unknown plant dynamics {dynamics!r}; known: {', '.join(PLANTS)}")
    if reference not in REFERENCES:
        raise ValueError(f"unknown reference {reference!r}; known: {', '.join(REFERENCES)}")
    return "+".join([kind] + [v for v in (dynamics, reference) if v not in ("paper", "outputs")])


def _split(key: str) -> tuple[str, str, str]:
    """(controller, plant variant, reference variant) of a driver key."""
    kind, *rest = key.split("+")
    dynamics = next((v for v in rest if v in PLANTS), "paper")
    ref = next((v for v in rest if v in REFERENCES), "outputs")
    if driver_key(kind, dynamics, ref) != key:
        raise ValueError(f"bad driver key {key!r}; e.g. {driver_key('adaptive', 'rigid-body')!r}")
    return kind, dynamics, ref


def _source(key: str) -> tuple[str, str]:
    """(module name, source) of the driver of ``key`` (:func:`driver_key`)."""
    kind, dynamics, ref = _split(key)
    ctrl = controllers.module(kind)
    if ctrl.__name__ not in _CTRL_HASH:  # first use in this process, just after its import
        _CTRL_HASH[ctrl.__name__] = Path(ctrl.__file__).read_bytes()
    h = _PART_HASH.copy()
    h.update(_CTRL_HASH[ctrl.__name__])
    h.update(ctrl.__name__.encode())
    h.update(repr(layout.fingerprint(ctrl.LAYOUT)).encode())  # the offsets compiled in
    template = _TEMPLATE
    if _MARK not in template:
        raise RuntimeError("driver.py lost its controller import mark")
    template = template.replace(_MARK, f"import {ctrl.__name__} as C")
    for part, mod in (("plant", PLANTS[dynamics]), ("reference", REFERENCES[ref])):
        mark = _VARIANT_MARKS[part]
        if mark not in template:
            raise RuntimeError(f"driver.py lost its {part} import mark")
        if mod != part:
            h.update(mod.encode() + _VARIANT_SRC[mod])
            template = template.replace(mark, f"import adaptquad.kernels.{mod} as {part}")
    digest = h.hexdigest()[:16]
    text = _specialise(template)
    header = (f"# Generated by adaptquad.kernels from driver.py for controller {kind!r} "
              f"({ctrl.__name__}), plant {dynamics!r}, reference {ref!r}; sources {digest}. "
              "Do not edit.\n")
    return f"adaptquad_driver_{_stem(key)}_{digest}", header + text


def _stem(key: str) -> str:
    """The file-name stem of a driver key: the controller, then its variants' modules
    ("adaptive", "adaptive_rigid", "adaptive_rigid_tracking")."""
    kind, dynamics, ref = _split(key)
    mods = [m for m in (PLANTS[dynamics], REFERENCES[ref]) if m not in ("plant", "reference")]
    return "_".join([kind, *mods])


# (a marked function's arguments may wrap onto more lines)
_SPEC = re.compile(r"^# @specialise: (.+)\n(@njit\(.*\))\ndef (\w+)\(([^)]*)\):\n", re.M)


def _specialise(text: str) -> str:
    """Expand every function marked ``# @specialise: f1, f2`` (boolean arguments): one copy
    per combination of the flags, with the flags as constants, and a dispatcher under the
    original name that calls the copy for the values it is given. Inside a copy, a call of
    another marked function whose flags are passed as this copy's constants calls that
    function's copy directly, so that compiling one copy compiles only the copies it uses."""
    marks = list(_SPEC.finditer(text))
    specs = {m.group(3): ([f.strip() for f in m.group(1).split(",")],
                          [a.strip() for a in m.group(4).split(",")]) for m in marks}
    out, pos = [], 0
    for m in marks:
        deco, name = m.group(2), m.group(3)
        flags, args = specs[name]
        nxt = re.compile(r"^\S", re.M).search(text, m.end())
        end = nxt.start() if nxt else len(text)
        body = text[m.end():end].rstrip() + "\n"
        rest = [a for a in args if a not in flags]
        code, cases = [], []
        for vals in itertools.product((False, True), repeat=len(flags)):
            vname = _copy_name(name, vals)
            consts = dict(zip(flags, vals, strict=True))
            head = "".join(f"    {f} = {v}\n" for f, v in consts.items())
            code.append(f"{deco}\ndef {vname}({', '.join(rest)}):\n{head}"
                        f"{_direct_calls(body, specs, consts)}\n\n")
            cond = " and ".join(f"{f}" if v else f"not {f}" for f, v in consts.items())
            cases.append(f"    {'if' if not cases else 'elif'} {cond}:\n"
                         f"        {vname}({', '.join(rest)})\n")
        code.append(f"{deco}\ndef {name}({', '.join(args)}):\n{''.join(cases)}\n\n")
        out += [text[pos:m.start()], *code]
        pos = end
    return "".join(out) + text[pos:]


def _copy_name(name: str, vals) -> str:
    return f"{name}__" + "".join("1" if v else "0" for v in vals)


def _direct_calls(body: str, specs: dict, consts: dict) -> str:
    """``g(a, dense, b)`` -> ``g__1(a, b)`` for a marked g whose flags are all passed as names
    of constants (``consts``) of the copy being written."""
    for g, (flags, args) in specs.items():
        def repl(mm, flags=flags, args=args, g=g):
            actual = [a.strip() for a in mm.group(1).split(",")]
            if len(actual) != len(args) or any(actual[args.index(f)] not in consts
                                               for f in flags):
                return mm.group(0)
            vals = [consts[actual[args.index(f)]] for f in flags]
            kept = [a for a, formal in zip(actual, args, strict=True) if formal not in flags]
            return f"{_copy_name(g, vals)}({', '.join(kept)})"

        body = re.sub(rf"\b{g}\(([^()]*)\)", repl, body)
    return body


def kernel(kind: str = "adaptive") -> types.ModuleType:
    """The compiled driver of controller ``kind`` (with ``+dynamics`` for a plant variant, e.g.
    ``"adaptive+rigid-body"``: :func:`driver_key`): a module with ``fly_batch``,
    ``empty_outputs``, ``derivative`` and the layout sizes ``N_P``, ``N_Y``, ``N_S``, ``N_R``.

    The first call in a process writes the driver's source into :func:`cache_dir` (once per
    version of the sources) and imports it; numba compiles it on first use and caches the
    machine code beside it.
    """
    mod = _loaded.get(kind)
    if mod is not None:
        return mod
    name, text = _source(kind)
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{name}.py"
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        tmp = d / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
        _prune(d, _stem(kind), keep=path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    mod.KIND, mod.DYNAMICS, mod.REFERENCE = _split(kind)
    mod.CONTROLLER = controllers.module(mod.KIND)
    _loaded[kind] = mod
    return mod


def warm(kind: str = "adaptive") -> float:
    """Compile controller ``kind``'s driver (or load it from the cache): a flight of no steps
    with the argument types every caller passes, through the block entry the built-in
    scenarios fly (block-diagonal observers, the default trig, the angle sum; the live-estimate
    model is a run-time argument of it; a dense observer's entry, or libm's trig, compiles
    when one first flies). Returns the seconds it took."""
    t0 = time.perf_counter()
    mod = kernel(kind)
    S, R = mod.empty_outputs(1, 0)
    mod.fly_batch(warm_params(mod), 1e-3, 1, 0, 1, S, R)
    return time.perf_counter() - t0


def warm_params(mod):
    """The parameter row :func:`warm` flies on driver ``mod``: its block flags (driver.plan)
    are those of the built-in scenarios' rows."""
    import numpy as np

    P = np.zeros((1, mod.N_P))
    P[:, disturbance.P_OBS_BLOCK] = 1.0  # a block-diagonal observer (the paper's)
    P[:, plant.P_TRIG_SUM] = 1.0  # simulation.trig's default ("auto": the angle sum)
    return P


def compile_drivers(kinds=None, workers: int | None = None, log=None) -> dict[str, float]:
    """Compile the drivers ``kinds`` (:func:`kernel` keys; default: every registered controller
    with the paper's plant) side by side in
    ``workers`` processes (default: one per core, at most one per driver), so that a first run
    with an empty cache waits for the slowest compilation rather than their sum. Each process
    leaves its driver in the on-disk cache; this process then loads them (:func:`warm`).
    Returns the seconds each took. ``log(message)`` reports each driver as it is ready. A
    controller registered at run time (not on import of adaptquad) compiles in this process."""
    from ..parallel import ProcessExecutor

    kinds = list(controllers.names() if kinds is None else kinds)
    todo = [k for k in kinds if k not in _loaded and _split(k)[0] in _BUILTIN]
    n = min(len(todo), workers or os.cpu_count() or 1)
    took: dict[str, float] = {}
    if n > 1:
        with ProcessExecutor(n) as ex:
            for i, dt in ex.map_unordered(warm, todo):
                took[todo[i]] = dt
                if log is not None:
                    log(f"kernel driver {todo[i]!r} ready ({dt:.0f} s)")
    for k in kinds:  # loads from the cache (compiles here when n <= 1)
        dt = warm(k)
        took.setdefault(k, dt)
    return took


def _warm_each(kinds, conn) -> None:
    """A background compilation's worker: warm each driver in turn, sending (kind, seconds) or
    (kind, None) when it failed (the waiting process then compiles that one itself). At the
    lowest priority: it takes the cycles the job it runs beside leaves idle (its single-flight
    sections, its Python between batches), and the job waits for it only if it needs a driver
    before it is ready."""
    try:
        os.nice(19)
    except (AttributeError, OSError):  # (no nice on this platform)
        pass
    for k in kinds:
        try:
            conn.send((k, warm(k)))
        except BaseException:  # noqa: BLE001 - reported as a failure, compiled again by wait()
            conn.send((k, None))
    conn.close()


class BackgroundCompile:
    """Drivers compiling in one worker process while this process goes on
    (:func:`compile_in_background`)."""

    def __init__(self, kinds, log=None):
        import multiprocessing
        import threading

        from ..parallel import _mp_context

        self.kinds = list(kinds)
        self.took: dict[str, float] = {}
        self._log = log
        for k in self.kinds:  # unknown kinds and variants fail here, not in the worker
            controllers.module(_split(k)[0])
        todo = [k for k in self.kinds if k not in _loaded and _split(k)[0] in _BUILTIN]
        self._proc = self._reader = None
        if not todo:
            return
        ctx = _mp_context()
        recv, send = multiprocessing.Pipe(duplex=False)
        proc = ctx.Process(target=_warm_each, args=(todo, send), daemon=True,
                           name="adaptquad-compile")
        try:
            proc.start()
        except OSError:  # no worker process to be had: wait() compiles them here
            recv.close()
            return
        finally:
            send.close()
        self._proc = proc

        def read() -> None:  # notes each driver as it is ready
            while True:
                try:
                    k, dt = recv.recv()
                except (EOFError, OSError):
                    return
                if dt is not None:
                    self.took[k] = dt
                    if self._log is not None:
                        self._log(f"kernel driver {k!r} ready ({dt:.0f} s, in the background)")

        self._reader = threading.Thread(target=read, daemon=True)
        self._reader.start()

    def wait(self) -> dict[str, float]:
        """Block until the worker has finished, then load every driver here (compiling any the
        worker did not deliver). Returns the seconds each took (in the worker when it compiled
        there)."""
        if self._proc is not None:
            self._proc.join()
            self._reader.join()
            self._proc = None
        for k in self.kinds:
            dt = warm(k)
            self.took.setdefault(k, dt)
        return dict(self.took)

    def cancel(self) -> None:
        """Stop the worker (what it finished stays in the cache)."""
        if self._proc is not None:
            self._proc.terminate()
            self._proc.join()
            self._proc = None


def compile_in_background(kinds, log=None) -> BackgroundCompile:
    """Start compiling the drivers ``kinds`` (:func:`kernel` keys) one after the other in a
    worker process, and return at once; :meth:`BackgroundCompile.wait` before flying them.
    For a job that needs some drivers only later (``adaptquad reproduce`` flies the baselines
    last): their compilation then runs beside the job's own work instead of before it.
    ``log(message)`` reports each driver as it is ready (from a thread of this process)."""
    return BackgroundCompile(kinds, log)


def _prune(d: Path, stem: str, keep: Path) -> None:
    """Remove all but the newest generated drivers of ``stem`` and their numba cache files."""
    old = sorted((p for p in d.glob(f"adaptquad_driver_{stem}_" + "[0-9a-f]" * 16 + ".py")
                  if p != keep),
                 key=lambda p: p.stat().st_mtime, reverse=True)[_KEEP - 1:]
    for p in old:
        for f in [p, *(d / "__pycache__").glob(f"{p.stem}.*")]:
            try:
                f.unlink()
            except OSError:
                pass


__all__ = ["kernel", "warm", "compile_drivers", "compile_in_background", "BackgroundCompile",
           "cache_dir", "driver_key", "PLANTS", "REFERENCES", "layout", "plant", "rigid",
           "reference", "tracking", "disturbance", "observer", "index", "controllers"]
