"""The driver: fixed-step RK4 with the controller sampled every ``ratio`` steps and held
(zero-order hold), over blocks of ``W`` flights (lanes), the blocks on several threads.

This file is a template: :func:`adaptquad.kernels.kernel` writes one copy per controller with the
marked import below naming that controller's module, so that each controller gets its own
compiled driver (no flight pays for controllers it does not run) and numba's cache of each copy
is keyed by the sources of every part (the copy's name carries their hash). Do not import it
directly.

Per step: the schedule and the disturbance at t, t + dt/2, t + dt (parts ``plant``,
``disturbance``); at a control sample: the plant's measurement (a plant variant's sensors: the
controller sees it, the index the truth), the reference, the controller's command, the
observer's estimate and the composite control, the rotor commands and limits, the index's
terms; then the four RK4 stages, each the derivative of the plant, the controller's states and
the observer; then the controller's post-step (projection), the exosystem's exact step and the
divergence check.
Every per-step computation is a loop over the W lanes that calls a part's ``inline="always"``
function of one lane, with compile-time row offsets and one base pointer, so that LLVM's loop
vectoriser packs lanes into SIMD registers: the accessors are intrinsics (no calls in the loop),
the trip count is opaque (``_lanes``: a constant one is unrolled fully, and numba runs the SLP
vectoriser off), min / max are selects (``layout.fmax``), a part loads before it selects (a
load under a condition keeps a loop scalar), and ``bench/vector_report.py`` (LLVM's remarks)
checks that every lane-loop function vectorises. libm sin / cos do not vectorise: they run in
lane loops of their own (``_trig_lanes``), or ``kernels.vecmath``'s take their place. A lane
loop marked ``# @specialise: flag, ...`` is written once; the generator compiles one copy per
value of its flags (constants there, so the branches they select fold away before LLVM
vectorises) behind a dispatcher of the same name.

Strict IEEE arithmetic (no fastmath): with fastmath, LLVM's FMA contraction depends on where code
is inlined, and the same flight differed in its last bits between a process that compiled the
kernel and one that loaded it from the cache.

A lane that finishes (diverged, stopped) is summarised at once, at the step where it ended; it is
then excluded from records and summaries and (on divergence) reset to its initial state so that it
keeps computing finite numbers until the whole block has finished.
"""

from __future__ import annotations

import itertools
import math
import threading

import numba
import numpy as np
from numba import njit
from numba.extending import register_jitable

import adaptquad.kernels.controllers.adaptive as C  # @controller
import adaptquad.kernels.plant as plant  # @plant
import adaptquad.kernels.reference as reference  # @reference
from adaptquad.kernels import disturbance, index, observer
from adaptquad.kernels.layout import (
    ACC,
    DY,
    R_T,
    ST_OK,
    ST_STOPPED,
    YT,
    W,
    Y,
    get,
    load_params,
    opaque,
    par,
    put,
)
from adaptquad.kernels.plant import P_TRIG_SUM  # (a common parameter: every plant's rows)

N_P = C.N_P
N_Y = C.N_Y
N_S = C.N_S
N_R = C.N_R
N_ROWS = C.N_ROWS
S_Y = C.LAYOUT.S_Y
R_Y = C.LAYOUT.R_Y
# the variants' own states (the plant's from plant.EXT0, the reference's from reference.EXT0;
# none for eq. 6 and the paper's reference): rows EXT0 .. EXT1 - 1, integrated like the others
_EXT = [(m.EXT0, m.EXT0 + m.N_EXT) for m in (plant, reference) if m.N_EXT > 0]
EXT0 = min([a for a, _ in _EXT], default=0)
EXT1 = max([b for _, b in _EXT], default=0)
N_EXT = EXT1 - EXT0

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}
# helpers called with constant arguments: overloads, compiled once per argument type (a
# dispatcher would compile once per literal value: _finalize three times)
_CONST = {"fastmath": False, "error_model": "numpy"}
_INL = {**_JIT, "inline": "always"}


# ------------------------------------------------------------------------------------------------
# One lane: the parts in order
# ------------------------------------------------------------------------------------------------
@njit(**_INL)
def _sync_stage(B, ln):
    """yt = y of one lane: the rows RK4 integrates (N_Y, then the variants' EXT0..EXT1)."""
    for i in range(N_Y):
        put(B, YT + i, ln, get(B, Y + i, ln))
    for i in range(EXT0, EXT1):
        put(B, YT + i, ln, get(B, Y + i, ln))


@njit(**_INL)
def _reset(B, ln):
    """Initial state of every part (also the reset of a finished lane)."""
    plant.reset(B, ln)
    reference.reset(B, ln)
    C.reset(B, ln)
    observer.reset(B, ln)
    disturbance.init(B, ln)
    _sync_stage(B, ln)
    index.clear_status(B, ln)


@njit(**_JIT)
def _init_lane(B, ln):
    plant.init(B, ln)
    reference.init(B, ln)
    C.init(B, ln)
    observer.init(B, ln)
    disturbance.init(B, ln)
    index.init(B, ln)
    _sync_stage(B, ln)


# ------------------------------------------------------------------------------------------------
# Lane loops (one call per step / stage)
# ------------------------------------------------------------------------------------------------
@register_jitable(**_CONST)
def _lanes(B):
    """W, as a value LLVM cannot constant-fold (``layout.opaque``). With a constant trip count
    LLVM unrolls a lane loop fully, and numba runs its SLP vectoriser off, so the unrolled lanes
    stay scalar code; with the count unknown the loop vectoriser takes the loop. (``B.size //
    N_ROWS`` was not enough: inlined into ``fly_batch``, B's size is a constant again.)"""
    return opaque(W)


@register_jitable(**_CONST)
def _trig_lanes(B, ts, do_xy, do_ref, after_step_done):
    # a constant trip count here: the libm calls keep these loops scalar whatever the count
    for ln in range(W):
        plant.trig(B, ln, do_xy, after_step_done)
    _ref_trig_lanes(B, ts, do_ref)


@register_jitable(**_CONST)
def _ref_trig_lanes(B, ts, do_ref):
    if do_ref:
        for ln in range(W):
            reference.trig(B, ln, ts)


@register_jitable(**_CONST)
def _trig_base_lanes(B, ts, do_xy, do_ref):
    """simulation.trig = "angle-sum", a base step's first stage (every plant.RESYNC-th): the
    plant's own values (eq. 6: libm's; the rigid body: after_step's), saved as the base."""
    for ln in range(W):
        plant.trig_all(B, ln, do_xy)
    _trig_save_lanes(B)
    _ref_trig_lanes(B, ts, do_ref)


@register_jitable(**_CONST)
def _trig_save_lanes(B):
    for ln in range(_lanes(B)):
        plant.trig_save(B, ln)


@register_jitable(**_CONST)
def _trig_sum_lanes(B, ts, do_xy, do_ref, rebase):
    """simulation.trig = "angle-sum", any other stage: the angle sum from the base in a lane
    loop that vectorises, libm for a lane it cannot take; ``rebase`` (a step's first stage):
    the result becomes the base."""
    n_far = 0
    if do_xy:  # (split: a store under a condition keeps a loop scalar)
        for ln in range(_lanes(B)):
            n_far += plant.trig_sum(B, ln, True)
    else:
        for ln in range(_lanes(B)):
            n_far += plant.trig_sum(B, ln, False)
    if n_far > 0:
        for ln in range(W):
            plant.trig_fix(B, ln, do_xy)
    if rebase:
        _trig_save_lanes(B)
    _ref_trig_lanes(B, ts, do_ref)


# @specialise: dense
@njit(**_JIT)
def _deriv_lanes(B, dense, m1_used):
    """One RK4 stage's derivative of every lane: plant, controller states, observer."""
    for ln in range(_lanes(B)):
        d0, d1, d2, d3 = disturbance.current(B, ln)
        plant.deriv(B, ln, d0, d1, d2, d3)
        # the rest integrate on the held measurement (the stage's YT rows 0..11 are rewritten
        # by the stage update before anything reads them again: nothing to put back)
        plant.sense_in(B, ln, YT, False)
        qd, qd1, qd2 = reference.desired(B, ln)
        reference.deriv(B, ln)
        C.deriv(B, ln, qd, qd1, qd2)
        observer.deriv(B, ln, C.estimate(B, ln, YT), dense, m1_used)


@register_jitable(**_CONST)
def _measure_lanes(B, k, fast):
    """Control sample k's measurement of every lane (the rigid body's sensors; eq. 6: nothing).
    ``fast`` (simulation.trig = "angle-sum"): the noise and the measured angles' trig by
    vecmath's log, sin and cos, in loops that vectorise; else by libm's (scalar loops)."""
    if fast:
        for ln in range(_lanes(B)):
            plant.measure_fast(B, ln, k)
    else:
        for ln in range(W):
            if plant.senses(B, ln):
                plant.measure(B, ln, k)
    for ln in range(W):  # (each lane its own delay: a gather)
        plant.measure_delay(B, ln, k)
    if fast:
        n_far = 0
        for ln in range(_lanes(B)):
            n_far += plant.measure_trig(B, ln, True)
        if n_far > 0:
            for ln in range(W):
                plant.measure_trig_fix(B, ln)
    else:
        for ln in range(W):
            plant.measure_trig(B, ln, False)


# @specialise: dense
@njit(**_JIT)
def _ctrl_lanes(B, t, tc, dense):
    """A control sample of every lane: command, composite control, rotors, index terms (after
    :func:`_measure_lanes`)."""
    for ln in range(_lanes(B)):
        plant.sense_in(B, ln, Y, True)  # the controller sees the measurement (sensors)
        reference.sample(B, ln)
        qd, qd1, qd2 = reference.desired(B, ln)
        v = C.command(B, ln, qd, qd1, qd2)
        dh = observer.estimate(B, ln, dense)
        v0, v1, v2, v3 = observer.composite(B, ln, v, dh, C.estimate(B, ln, Y))
        w2, wc, sat = plant.actuate(B, ln, v0, v1, v2, v3)
        C.after_sample(B, ln, sat)
        plant.sense_out(B, ln)  # the index scores the truth
        index.sample(B, ln, t, tc, w2, wc, sat, qd)
        reference.hold(B, ln, qd, qd1)


# @specialise: dense
@njit(**_JIT)
def _prepare_lanes(B, t, dense):
    for ln in range(_lanes(B)):
        plant.prepare(B, ln)
        disturbance.prepare(B, ln, t, dense)


@register_jitable(**_CONST)
def _stage_d(B, which):
    for ln in range(_lanes(B)):
        disturbance.stage(B, ln, which)


@register_jitable(**_CONST)
def _stage_rows(B, h, first, lo, hi):
    """After a stage, rows lo..hi-1: acc (+)= c k; yt = y + h k. The rows of the W lanes are
    one contiguous run (row r, lane ln at r W + ln), so each region is one loop over
    (hi - lo) W elements: a single vectorised loop instead of one short loop per row."""
    n = (hi - lo) * _lanes(B)
    if first:
        for j in range(n):
            kk = get(B, DY + lo, j)
            put(B, ACC + lo, j, kk)
            put(B, YT + lo, j, get(B, Y + lo, j) + h * kk)
    else:
        for j in range(n):
            kk = get(B, DY + lo, j)
            put(B, ACC + lo, j, get(B, ACC + lo, j) + 2.0 * kk)
            put(B, YT + lo, j, get(B, Y + lo, j) + h * kk)


@register_jitable(**_CONST)
def _combine_rows(B, h6, lo, hi):
    """After the last stage, rows lo..hi-1: y = y + h6 (k1 + 2 k2 + 2 k3 + k4)."""
    for j in range((hi - lo) * _lanes(B)):
        put(B, Y + lo, j, get(B, Y + lo, j) + h6 * (get(B, ACC + lo, j) + get(B, DY + lo, j)))


@register_jitable(**_CONST)
def _sync_rows(B, lo, hi):
    """yt = y, rows lo..hi-1 of every lane."""
    for j in range((hi - lo) * _lanes(B)):
        put(B, YT + lo, j, get(B, Y + lo, j))


@register_jitable(**_CONST)
def _stage_lanes(B, h, first):
    """After a stage: acc (+)= c k; yt = y + h k."""
    _stage_rows(B, h, first, 0, N_Y)
    if N_EXT > 0:
        _stage_rows(B, h, first, EXT0, EXT1)


# @specialise: dense
@njit(**_JIT)
def _combine_lanes(B, h6, dense):
    """y = y + h6 (k1 + 2 k2 + 2 k3 + k4), the parts' post-step, yt = y."""
    _combine_rows(B, h6, 0, N_Y)
    if N_EXT > 0:
        _combine_rows(B, h6, EXT0, EXT1)
    n_fix = 0
    for ln in range(_lanes(B)):
        n_fix += plant.after_step(B, ln)  # (e.g. the rigid body's Euler rows of its quaternion)
    if n_fix > 0:  # (libm's calls keep a loop scalar: a loop of their own)
        for ln in range(W):
            plant.after_step_fix(B, ln)
    for ln in range(_lanes(B)):  # (one loop: a loop each measured 3 % slower)
        C.after_step(B, ln)
        disturbance.advance(B, ln, dense)
        index.status(B, ln, C.status(B, ln), N_Y)
    _sync_rows(B, 0, N_Y)
    if N_EXT > 0:
        _sync_rows(B, EXT0, EXT1)


# ------------------------------------------------------------------------------------------------
# Per-lane bookkeeping: record, summary
# ------------------------------------------------------------------------------------------------
@njit(**_JIT)
def _record(B, ln, t, row):
    """One record row of lane ln."""
    row[R_T] = t
    for i in range(N_Y):
        row[R_Y + i] = get(B, Y + i, ln)
    plant.record(B, ln, row)
    reference.record(B, ln, row)
    disturbance.record(B, ln, row)
    observer.record(B, ln, row)
    C.record(B, ln, row)


@register_jitable(**_CONST)
def _finalize(B, ln, status, t_end, n_samples, t_final, tc, S):
    """Summary row of lane ln."""
    index.summarise(B, ln, status, t_end, n_samples, t_final, tc, S)
    disturbance.summarise(B, ln, S)
    for i in range(N_Y):
        S[S_Y + i] = get(B, Y + i, ln)


# ------------------------------------------------------------------------------------------------
# One block of W flights
# ------------------------------------------------------------------------------------------------
# @specialise: dense, trig_sum
@njit(**_JIT)
def _fly_block(B, dt, ratio, n_steps, record_every, S, R, idx, n_valid, dense, m1_used,
               trig_sum):
    """Fly the W lanes of B; lane ln < n_valid is flight idx[ln] (rows S[idx[ln]], R[idx[ln]]).
    ``dense``: the lanes' observers are dense (not block-diagonal); ``m1_used``: one of them
    uses the live estimate as its model (:func:`plan`)."""
    alive = np.zeros(W, dtype=np.bool_)
    any_xy = False
    any_ref = False
    any_sched = False
    any_stop = False
    any_sens = False
    for ln in range(W):
        _init_lane(B, ln)
        alive[ln] = ln < n_valid
        if alive[ln]:
            any_xy = any_xy or par(B, plant.P_XY_ON, ln) != 0.0
            any_sched = any_sched or int(par(B, plant.P_NSCHED, ln)) > 0
            any_stop = any_stop or par(B, index.P_STOP_AT, ln) < math.inf
            any_ref = any_ref or reference.active(B, ln)
            any_sens = any_sens or plant.senses(B, ln)
    tc = dt * ratio
    t_final = dt * n_steps
    n_rec_cap = R.shape[1]
    n_alive = n_valid
    n_samples = 0
    n_rec = 0
    h2 = 0.5 * dt
    h6 = dt / 6.0
    k = 0
    while k < n_steps and n_alive > 0:
        t = k * dt
        if any_sched:
            for ln in range(W):
                plant.schedule(B, ln, t)
        _prepare_lanes(B, t, dense)
        if not trig_sum:
            _trig_lanes(B, t, any_xy, any_ref, k > 0)  # (k > 0: after _combine_lanes' after_step)
        elif k % plant.RESYNC == 0:
            _trig_base_lanes(B, t, any_xy, any_ref)
        else:
            _trig_sum_lanes(B, t, any_xy, any_ref, True)
        if k % ratio == 0:
            if any_sens:
                _measure_lanes(B, n_samples, trig_sum)
            _ctrl_lanes(B, t, tc, dense)
            if n_rec < n_rec_cap and n_samples % record_every == 0:
                for ln in range(W):
                    if alive[ln]:
                        _record(B, ln, t, R[idx[ln], n_rec])
                n_rec += 1
            n_samples += 1
            if any_stop and (n_samples & 15) == 0:
                for ln in range(W):
                    if alive[ln]:
                        stop_at = par(B, index.P_STOP_AT, ln)
                        if stop_at < math.inf and index.lower_bound(B, ln) >= stop_at:
                            _finalize(B, ln, ST_STOPPED, t, n_samples, t_final, tc, S[idx[ln]])
                            alive[ln] = False
                            n_alive -= 1
                if n_alive == 0:
                    break
        # ---- one RK4 step with held inputs ----
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, h2, True)
        _stage_d(B, 1)
        if trig_sum:
            _trig_sum_lanes(B, t + h2, any_xy, any_ref, False)
        else:
            _trig_lanes(B, t + h2, any_xy, any_ref, False)
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, h2, False)
        if trig_sum:
            _trig_sum_lanes(B, t + h2, any_xy, False, False)
        else:
            _trig_lanes(B, t + h2, any_xy, False, False)
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, dt, False)
        _stage_d(B, 2)
        if trig_sum:
            _trig_sum_lanes(B, t + dt, any_xy, any_ref, False)
        else:
            _trig_lanes(B, t + dt, any_xy, any_ref, False)
        _deriv_lanes(B, dense, m1_used)
        _combine_lanes(B, h6, dense)
        k += 1
        # ---- divergence ----
        for ln in range(W):
            st = index.status_of(B, ln)
            if st != 0.0:
                if alive[ln]:
                    _finalize(B, ln, int(st), k * dt, n_samples, t_final, tc, S[idx[ln]])
                    alive[ln] = False
                    n_alive -= 1
                _reset(B, ln)  # keep the finished lane finite
    for ln in range(W):
        if alive[ln]:
            _finalize(B, ln, ST_OK, t_final, n_samples, t_final, tc, S[idx[ln]])


# @specialise: dense, trig_sum
@njit(nogil=True, **_JIT)
def fly_block(P, dt, ratio, n_steps, record_every, S, R, order, start, cnt, dense, m1_used,
              trig_sum):
    """One block: the flights order[start : start + cnt] (cnt <= W; the last one pads the
    block), without the GIL. The flags are those :func:`plan` gives the block; each value of
    ``dense`` and ``trig_sum`` is its own compiled entry (``fly_block__00``: block-diagonal
    observers, libm trig; ``fly_block__10``: dense; ``fly_block__01``: the angle sum...),
    compiled when first flown; ``m1_used`` is an argument of each (it only skips four
    divisions, and a compiled entry of its own cost 7.5 s of a cold start)."""
    B = np.zeros(N_ROWS * W)
    idx = np.empty(W, dtype=np.int64)
    for ln in range(W):
        src = order[start + min(ln, cnt - 1)]  # pad with the last valid flight
        idx[ln] = src
        load_params(B, ln, P[src], N_P)
    _fly_block(B, dt, ratio, n_steps, record_every, S, R, idx, cnt, dense, m1_used, trig_sum)


def plan(P):
    """The blocks of the flights P: (order, blocks), ``blocks`` a list of (start, count, dense,
    m1_used, trig_sum) over ``order``. Flights are grouped by observer structure
    (block-diagonal first) and then by ``simulation.trig`` (libm first), so that a block takes
    one path; ``m1_used`` when one of the block's observers uses the live estimate as its
    model; then by x/y on or off (off first): a block with x/y on computes psi's trig in every
    lane, and with the angle sum checks psi's distance from its base in every lane, where an
    x/y-off lane sent to libm by it would differ in its last bits from the same flight alone."""
    P = np.asarray(P)
    blk = P[:, disturbance.P_OBS_BLOCK] != 0.0
    m1 = (P[:, observer.P_OBS_ON] != 0.0) & (P[:, observer.P_OBS_MODEL] == observer.MODEL_ESTIMATE)
    tsum = P[:, P_TRIG_SUM] != 0.0
    xy = P[:, plant.P_XY_ON] != 0.0
    if tsum.any() and not hasattr(plant, "trig_sum"):
        raise ValueError(f"simulation.trig = 'angle-sum' needs a plant with trig_sum; this "
                         f"driver's plant is {plant.__name__}")
    groups, blocks, at = [], [], 0
    for dense, ts, xy_on in itertools.product((False, True), repeat=3):
        fl = np.flatnonzero((blk != dense) & (tsum == ts) & (xy == xy_on))
        for lo in range(0, fl.size, W):
            part = fl[lo:lo + W]
            blocks.append((at + lo, part.size, dense, bool(m1[part].any()), ts))
        groups.append(fl)
        at += fl.size
    return np.concatenate(groups).astype(np.int64), blocks


def entry(dense, trig_sum=False):
    """The compiled entry of :func:`fly_block` for a block's observer structure and trig
    (``m1_used`` is its last argument but one)."""
    return globals()[f"fly_block__{int(bool(dense))}{int(bool(trig_sum))}"]


def fly_batch(P, dt, ratio, n_steps, record_every, S, R):
    """Run every row of P as an independent flight (blocks of W lanes, on
    ``numba.get_num_threads()`` threads).

    ``P`` (n, N_P) parameter rows; ``S`` (n, N_S) receives the summaries; ``R`` (n, n_rec, N_R)
    the records (n_rec may be 0). Flights are grouped by the observer's structure (block-diagonal
    first), so that a block of lanes takes one path (:func:`plan`). The threads take blocks one at
    a time as they finish the last (a flight's result does not depend on its block, its thread or
    their number); the compiled code runs without the GIL. (Python threads rather than numba's
    ``parallel=True``: the parallel loop's compilation cost 10 s of a cold start, and each call
    here is one block of 8 flights of milliseconds to seconds, against microseconds to hand it
    out.) A block's compiled entry is compiled the first time a block with its flags flies, so
    a first run compiles only the paths its flights take.
    """
    order, blocks = plan(P)
    runs = [(entry(d, ts), start, cnt, m) for start, cnt, d, m, ts in blocks]
    threads = min(numba.get_num_threads(), len(runs))
    nxt = itertools.count()
    errors = []

    def work():
        try:
            for bi in iter(nxt.__next__, None):
                if bi >= len(runs) or errors:
                    return
                f, start, cnt, m1_used = runs[bi]
                f(P, dt, ratio, n_steps, record_every, S, R, order, start, cnt, m1_used)
        except BaseException as e:  # noqa: BLE001 - re-raised in the calling thread
            errors.append(e)

    # this thread works too: with one thread, no other is started
    pool = [threading.Thread(target=work, daemon=True) for _ in range(threads - 1)]
    for th in pool:
        th.start()
    work()
    for th in pool:
        th.join()
    if errors:
        raise errors[0]


@njit(**_JIT)
def derivative(P, t, y, dy, a_true, u_app, jr_omega, dist):
    """dy/dt of one flight's RK4 state ``y`` (N_Y,) at time t, into ``dy``, with the true
    parameters, applied inputs, Jr Omega_r and disturbance given (the stage derivative the
    kernel integrates; for tests of the model)."""
    B = np.zeros(N_ROWS * W)
    for ln in range(W):  # every lane the same flight
        load_params(B, ln, P, N_P)
        C.init(B, ln)
        for i in range(N_Y):
            put(B, YT + i, ln, y[i])
        plant.hold(B, ln, a_true, u_app, jr_omega)
        disturbance.hold(B, ln, dist)
    _trig_lanes(B, t, par(B, plant.P_XY_ON, 0) != 0.0, True, False)
    _deriv_lanes(B, par(B, disturbance.P_OBS_BLOCK, 0) == 0.0, True)
    for i in range(N_Y):
        dy[i] = get(B, DY + i, 0)


def empty_outputs(n_flights: int, n_rec: int):
    """Allocate summary and record arrays for ``fly_batch``."""
    S = np.zeros((n_flights, N_S))
    R = np.full((n_flights, n_rec, N_R), np.nan)
    return S, R
