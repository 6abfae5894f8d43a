"""Memory layout of the compiled kernel, derived from what each part declares.

Every part of the closed loop (the plant, the reference, the disturbance, the observer, the index
and each controller) declares its own fields once, as ``(name, width, unit, meaning)``:

- ``params``: its rows of the per-flight parameter matrix ``P`` (one row per flight, built by
  :mod:`adaptquad.simulate` from the scenario);
- ``states``: its continuous states, integrated by RK4 with the plant;
- ``scratch``: per-flight working values the kernel keeps between calls (held inputs, running
  integrals of the index);
- ``summary`` / ``record``: its columns of the summary row and of the recorded samples.

This module turns the declarations into integer offsets. The offsets are module-level ints of the
part's module, so numba compiles them as constants; nowhere else is an offset computed.

Flights run in blocks of ``W`` lanes, one flat float64 buffer ``B[row * W + lane]`` per block
(structure of arrays: SIMD across flights). Its rows, in order:

    [Y | YT | DY | ACC | common scratch | controller scratch | P (common, then controller)]

``Y`` is the RK4 state, ``YT`` a stage's input, ``DY`` a stage's derivative and ``ACC`` the sum
k1 + 2 k2 + 2 k3, each ``MAX_Y`` rows: the plant's 12 states and the observer's 8 first (the same
rows for every controller), then the controller's, then (from ``EXT0``) the states a plant
variant adds to the paper's 12 (the rigid body's quaternion, body rates and rotor speeds). The
parameters come last because their number depends on the controller; everything before them has
the same row for every controller. The rows of the controller scratch and of P are known once the
common parts are declared (``seal``); only the accessors below (numba intrinsics) read them, at
compile time.
Summary rows and record rows end with the whole state ``Y`` (then the controller's own columns).

A controller declares its fields with :func:`controller_layout`; see
:mod:`adaptquad.kernels.controllers` for the whole extension route.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, register_jitable

W = 8  # lanes per block (one zmm of float64; 4 and 16 measured slower)
MAX_SCHEDULE = 8  # parameter steps per flight (Sim 1 uses 3)
MAX_CTRL_STATES = 16  # continuous states a controller may declare
MAX_CTRL_SCRATCH = 16  # scratch rows a controller may declare
# states of the variants beyond the paper's: a plant variant's (the rigid body's), then a
# reference variant's (the position tracking's command filter)
MAX_EXT_PLANT = 12
MAX_EXT_REFERENCE = 6
MAX_EXT_STATES = MAX_EXT_PLANT + MAX_EXT_REFERENCE


@dataclass(frozen=True)
class Field:
    """One declared field: ``width`` consecutive float64 values."""

    name: str
    width: int
    unit: str
    doc: str


class Fields:
    """Offsets of a run of declared fields, from ``start``: ``fields["m"]`` is the first index."""

    def __init__(self, part: str, start: int, decl) -> None:
        self.part = part
        self.start = start
        self.fields: dict[str, Field] = {}
        self._at: dict[str, int] = {}
        n = start
        for item in decl:
            f = Field(*item)
            if f.name in self.fields:
                raise ValueError(f"{part}: field {f.name!r} declared twice")
            if f.width < 1:
                raise ValueError(f"{part}: field {f.name!r} has width {f.width}")
            self.fields[f.name] = f
            self._at[f.name] = n
            n += f.width
        self.stop = n

    def __getitem__(self, name: str) -> int:
        return self._at[name]

    @property
    def size(self) -> int:
        return self.stop - self.start

    def slice(self, name: str) -> slice:
        """Column slice of a field (``P[:, fields.slice("lambda")]``)."""
        a = self._at[name]
        return slice(a, a + self.fields[name].width)

    def describe(self) -> list[tuple[str, int, int, str, str]]:
        """(name, offset, width, unit, meaning) of every field, in order."""
        return [(f.name, self._at[f.name], f.width, f.unit, f.doc) for f in self.fields.values()]


class _Region:
    """A run of rows that parts claim in import order (the package imports them in a fixed
    order: plant, reference, disturbance, observer, index)."""

    def __init__(self, name: str, start: int = 0) -> None:
        self.name = name
        self.n = start
        self.sealed = False
        self.parts: list[Fields] = []

    def claim(self, part: str, decl) -> Fields:
        if self.sealed:
            raise RuntimeError(f"{self.name} is sealed: {part} must be declared before it")
        f = Fields(part, self.n, decl)
        self.n = f.stop
        self.parts.append(f)
        return f


# plant (12) + observer (8) + a controller's, then a plant variant's own states (rows from
# EXT0; only the driver of that variant integrates them)
EXT0 = 20 + MAX_CTRL_STATES
MAX_Y = EXT0 + MAX_EXT_STATES
Y = 0
YT = MAX_Y
DY = 2 * MAX_Y
ACC = 3 * MAX_Y

# common regions: parameter columns, scratch rows, RK4 states, summary and record columns
_PARAMS = _Region("common parameters")
_SCRATCH = _Region("common scratch", 4 * MAX_Y)
_STATES = _Region("common states")
_SUMMARY = _Region("common summary")
_RECORD = _Region("common record")
_EXT = _Region("plant variants' states", EXT0)


R_T = _RECORD.claim("time", [("t", 1, "s", "time of the control sample")])["t"]


def part_layout(part: str, *, params=(), states=(), scratch=(), summary=(), record=()):
    """Declare a common part's fields; returns (params, states, scratch, summary, record)."""
    return (_PARAMS.claim(part, params), _STATES.claim(part, states),
            _SCRATCH.claim(part, scratch), _SUMMARY.claim(part, summary),
            _RECORD.claim(part, record))


def ext_states(part: str, decl, *, reference: bool = False) -> Fields:
    """Declare a plant variant's own continuous states (rows from ``EXT0``, at most
    ``MAX_EXT_PLANT``) or, with ``reference``, a reference variant's (the next
    ``MAX_EXT_REFERENCE`` rows). Variants of the same kind share rows: one of each flies per
    driver."""
    if _EXT.sealed:
        raise RuntimeError(f"{_EXT.name} is sealed: {part} must be declared before it")
    start, most = (EXT0 + MAX_EXT_PLANT, MAX_EXT_REFERENCE) if reference else (EXT0,
                                                                              MAX_EXT_PLANT)
    f = Fields(part, start, decl)
    if f.size > most:
        raise ValueError(f"{part}: {f.size} extension states, at most {most}")
    _EXT.parts.append(f)
    return f


def seal() -> None:
    """Fix the common layout (called once every common part is imported)."""
    global N_P_COMMON, N_Y_COMMON, N_S_COMMON, N_R_COMMON, CSCR, P0, S_Y, R_Y
    if _PARAMS.sealed:
        return
    for r in (_PARAMS, _SCRATCH, _STATES, _SUMMARY, _RECORD, _EXT):
        r.sealed = True
    if _STATES.n != 20:
        raise RuntimeError(f"common states: {_STATES.n}, the layout reserves 20")
    N_P_COMMON = _PARAMS.n
    N_Y_COMMON = _STATES.n
    N_S_COMMON = _SUMMARY.n
    N_R_COMMON = _RECORD.n
    CSCR = _SCRATCH.n
    P0 = CSCR + MAX_CTRL_SCRATCH
    S_Y = N_S_COMMON  # summary and record rows end with the whole state (then a controller's)
    R_Y = N_R_COMMON


# set by seal() (adaptquad.kernels calls it once the common parts are imported)
N_P_COMMON = N_Y_COMMON = N_S_COMMON = N_R_COMMON = CSCR = P0 = S_Y = R_Y = -1


@dataclass(frozen=True)
class ControllerLayout:
    """A controller's fields on top of the common layout (one kind per kernel call)."""

    name: str
    params: Fields  # columns of P (from N_P_COMMON)
    states: Fields  # state indices (from N_Y_COMMON)
    scratch: Fields  # rows (from CSCR)
    record: Fields  # record columns after the whole state
    N_P: int
    N_Y: int
    N_S: int
    N_R: int
    N_ROWS: int  # rows of a block buffer
    S_Y: int  # first summary column of the state
    R_Y: int  # first record column of the state


def controller_layout(name: str, *, params=(), states=(), scratch=(), record=()):
    """Declare a controller's fields; offsets follow the sealed common layout."""
    if N_P_COMMON < 0:
        raise RuntimeError("the common layout is not sealed: import adaptquad.kernels first")
    p = Fields(name, N_P_COMMON, params)
    s = Fields(name, N_Y_COMMON, states)
    c = Fields(name, CSCR, scratch)
    if s.stop > EXT0:
        raise ValueError(f"controller {name!r}: {s.size} states, at most {MAX_CTRL_STATES}")
    if c.size > MAX_CTRL_SCRATCH:
        raise ValueError(f"controller {name!r}: {c.size} scratch rows, at most "
                         f"{MAX_CTRL_SCRATCH}")
    n_y = s.stop
    r = Fields(name, N_R_COMMON + n_y, record)
    return ControllerLayout(name=name, params=p, states=s, scratch=c, record=r, N_P=p.stop,
                            N_Y=n_y, N_S=N_S_COMMON + n_y, N_R=r.stop, N_ROWS=P0 + p.stop,
                            S_Y=N_S_COMMON, R_Y=N_R_COMMON)


def fingerprint(ctrl: ControllerLayout) -> tuple:
    """Every offset of the common parts and of controller ``ctrl`` (keys the compiled driver)."""
    regions = (_PARAMS, _SCRATCH, _STATES, _SUMMARY, _RECORD, _EXT)
    common = tuple((f.part, *d) for r in regions for f in r.parts for d in f.describe())
    own = tuple(d for f in (ctrl.params, ctrl.states, ctrl.scratch, ctrl.record)
                for d in f.describe())
    return (W, MAX_Y, CSCR, P0, common, own)


# ------------------------------------------------------------------------------------------------
# The only row arithmetic: a value of lane ``ln`` in row ``row`` of a block buffer
# ------------------------------------------------------------------------------------------------
# The accessors are numba intrinsics: each call site becomes one address computation and one
# load or store in the caller's LLVM IR. As functions (register_jitable or njit) they were calls
# until LLVM's final inlining, after its loop vectoriser had already seen them: no lane loop
# vectorised (issue 13, bench/README.md). Inlined at numba's IR level instead, at thousands of call
# sites, they doubled the compile time. The address is the buffer's data pointer plus
# (row * W + ln), with no wraparound of negative indices (every row and lane is >= 0) and, like
# numba's own indexing by default, no bounds check.
_INL = {"cache": True, "fastmath": False, "error_model": "numpy"}


def _is_block(B) -> bool:
    return (isinstance(B, types.Array) and B.ndim == 1 and B.dtype == types.float64
            and B.layout == "C")


def _address(context, builder, sig, args, base):
    """Pointer to element (base + row) * W + ln of block buffer args[0]."""
    intp = types.intp
    row = context.cast(builder, args[1], sig.args[1], intp)
    lane = context.cast(builder, args[2], sig.args[2], intp)
    ary = context.make_array(sig.args[0])(context, builder, args[0])
    if base:
        row = builder.add(row, context.get_constant(intp, base))
    idx = builder.add(builder.mul(row, context.get_constant(intp, W)), lane)
    return builder.gep(ary.data, [idx], inbounds=True)


@intrinsic
def par(typingctx, B, col, ln):
    """Parameter column ``col`` (a P offset) of lane ``ln``."""
    if not (_is_block(B) and isinstance(col, types.Integer) and isinstance(ln, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(_address(context, builder, sig, args, P0))

    return types.float64(B, col, ln), codegen


@intrinsic
def get(typingctx, B, row, ln):
    """Row ``row`` (a scratch row, or a state row ``Y + i`` / ``YT + i``...) of lane ``ln``."""
    if not (_is_block(B) and isinstance(row, types.Integer) and isinstance(ln, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(_address(context, builder, sig, args, 0))

    return types.float64(B, row, ln), codegen


@intrinsic
def put(typingctx, B, row, ln, v):
    """Set row ``row`` of lane ``ln`` to ``v`` (a number, stored as float64)."""
    if not (_is_block(B) and isinstance(row, types.Integer) and isinstance(ln, types.Integer)
            and isinstance(v, (types.Float, types.Integer, types.Boolean))):
        return None

    def codegen(context, builder, sig, args):
        val = context.cast(builder, args[3], sig.args[3], types.float64)
        builder.store(val, _address(context, builder, sig, args, 0))
        return context.get_dummy_value()

    return types.void(B, row, ln, v), codegen


@intrinsic
def opaque(typingctx, x):
    """``x`` unchanged, through an empty inline-assembly statement that LLVM cannot see through
    (a loop bound it cannot constant-fold: see ``driver._lanes``)."""
    if not isinstance(x, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        v = context.cast(builder, args[0], sig.args[0], types.intp)
        llty = context.get_value_type(types.intp)
        return builder.asm(ir.FunctionType(llty, [llty]), "", "=r,0", [v], side_effect=False)

    return types.intp(x), codegen


# Python's max(a, b) / min(a, b) of two floats, the same values (NaN and signed zeros included:
# max returns b only if b > a), written as a select: numba's builtin calls a comparison helper,
# and a call keeps the lane loop around it from vectorising
@numba.njit(**_INL, inline="always")
def fmax(a, b):
    return b if b > a else a


@numba.njit(**_INL, inline="always")
def fmin(a, b):
    return b if b < a else a


# status codes -----------------------------------------------------------------------------
ST_OK = 0
ST_NONFINITE = 1
ST_ATTITUDE = 2
ST_SPEED = 3
ST_RATE = 4
ST_ESTIMATE = 5
ST_STOPPED = 6  # early termination in tuning (the cost's lower bound passed the threshold)
STATUS_NAMES = {
    ST_OK: "ok",
    ST_NONFINITE: "diverged",
    ST_ATTITUDE: "diverged",
    ST_SPEED: "diverged",
    ST_RATE: "diverged",
    ST_ESTIMATE: "diverged",
    ST_STOPPED: "stopped",
}
STATUS_REASONS = {
    ST_OK: "completed",
    ST_NONFINITE: "non-finite state",
    ST_ATTITUDE: "roll or pitch beyond the limit",
    ST_SPEED: "linear speed beyond the limit",
    ST_RATE: "angular rate beyond the limit",
    ST_ESTIMATE: "parameter estimate wound up beyond the limit",
    ST_STOPPED: "stopped early: the cost's lower bound passed the threshold",
}


# compiled inside each driver, never cached on its own: P0 and W are baked in, and numba keys its
# cache of a function on this file's source, not on the values of its globals (a cached copy
# outlived a change of P0 made elsewhere and loaded parameters into the state rows)
@register_jitable(fastmath=False, error_model="numpy")
def load_params(B, ln, p, n):
    """Parameter row ``p`` (n values) into lane ``ln`` of a block buffer."""
    for j in range(n):
        B[(P0 + j) * W + ln] = p[j]
