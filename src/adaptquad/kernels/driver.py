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
vectoriser off), min / max are selects (``layout.fmax``). libm sin / cos do not vectorise: they
run in lane loops of their own (``_trig_lanes``). A lane
loop marked ``# @specialise: flag, ...`` is written once; the generator compiles one copy per
value of its flags (constants there, so the branches they select fold away before LLVM
vectorises) behind a dispatcher of the same name.

Strict IEEE arithmetic (no fastmath): with fastmath, LLVM's FMA contraction depends on where code
is inlined, and the same flight differed in its last bits between a process that compiled the
kernel and one that loaded it from the cache.

A lane whose flight ends (completed, diverged, stopped early) is summarised at once, at the step
where it ended, and takes the next flight of the batch at the next refill step (every ``REFILL``
control periods; the lanes of a block share one queue per group of flights with the other threads'
blocks): no lane idles while flights are left, and a flight computes what it computes alone (its
own step count and time; the state of a new block). A lane with no flight left is excluded from
records and summaries and (on divergence) reset to its initial state so that it keeps computing
finite numbers until the block has finished.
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
    fetch_add,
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
# the driver's rows of each lane, after the parts' (a lane's clock: in the block buffer, the
# thread's own, not in small arrays that two threads' blocks may share a cache line of)
_LT = N_ROWS  # the time of the lane's flight [s]: (block step - _LG0) dt
_LG0 = N_ROWS + 1  # the block step at which the flight started
_LR = N_ROWS + 2  # its records
B_ROWS = N_ROWS + 3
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


# The trig lane loops below call no other compiled function and hold no inlined call under a
# condition inside a loop: either keeps numba's reference-count pass from pruning the
# function's incref / decref of B (two atomic operations per call, four calls per step: 7 % of
# a tuning flight's time, perf). Their caller flies the reference's trig (_ref_trig_lanes)
# after them, and the angle sum's rare libm fix (_trig_fix_lanes) is a call of its own.
@register_jitable(**_CONST)
def _trig_lanes(B, do_xy, first, g):
    """libm trig of every lane; ``first`` (the first stage of block step ``g``): a lane past
    its flight's first step reuses what the plant's after_step computed."""
    # a constant trip count here: the libm calls keep these loops scalar whatever the count
    for ln in range(W):
        plant.trig(B, ln, do_xy, first and g > get(B, _LG0, ln))


@register_jitable(**_CONST)
def _ref_trig_lanes(B, h, do_ref):
    """The reference's trig at each lane's time + h."""
    if do_ref:
        for ln in range(W):
            reference.trig(B, ln, get(B, _LT, ln) + h)


@njit(inline="always", **_CONST)
def _trig_save_lanes(B):
    for ln in range(_lanes(B)):
        plant.trig_save(B, ln)


@register_jitable(**_CONST)
def _trig_base_lanes(B, do_xy):
    """simulation.trig = "angle-sum", a base step's first stage: libm, saved as the base."""
    for ln in range(W):
        plant.trig_all(B, ln, do_xy)
    _trig_save_lanes(B)


@njit(inline="always", **_CONST)
def _sum_loop(B, xy):
    n_far = 0
    for ln in range(_lanes(B)):
        n_far += plant.trig_sum(B, ln, xy)
    return n_far


@register_jitable(**_CONST)
def _trig_sum_lanes(B):
    """simulation.trig = "angle-sum", any other stage: the angle sum from the base in a lane
    loop that vectorises (phi, theta; :func:`_trig_sum_xy_lanes` with psi: two functions, as
    a branch between the two loops kept the reference counts, and a store under a condition
    in one loop kept it scalar). Returns how many angles were too far from the base: then the
    caller runs :func:`_trig_fix_lanes` (libm for those lanes); a step's first stage then
    makes the result the base (:func:`_trig_rebase_lanes`, or the fix's ``rebase``)."""
    return _sum_loop(B, False)


@register_jitable(**_CONST)
def _trig_sum_xy_lanes(B):
    """:func:`_trig_sum_lanes` with psi too (x and y flown)."""
    return _sum_loop(B, True)


@register_jitable(**_CONST)
def _trig_rebase_lanes(B):
    """The angle sum's result becomes the base (a step's first stage)."""
    _trig_save_lanes(B)


@register_jitable(**_CONST)
def _trig_fix_lanes(B, do_xy, rebase):
    """After :func:`_trig_sum_lanes` found angles too far: libm for their lanes, the rebase."""
    for ln in range(W):
        plant.trig_fix(B, ln, do_xy)
    if rebase:
        _trig_save_lanes(B)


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


# @specialise: dense
@njit(**_JIT)
def _ctrl_lanes(B, tc, dense):
    """A control sample of every lane (at its time): command, composite control, rotors,
    index terms."""
    for ln in range(_lanes(B)):
        plant.measure(B, ln)
        plant.sense_in(B, ln, Y, True)  # the controller sees the measurement (sensors)
        reference.sample(B, ln)
        qd, qd1, qd2 = reference.desired(B, ln)
        v = C.command(B, ln, qd, qd1, qd2)
        dh = observer.estimate(B, ln, dense)
        v0, v1, v2, v3 = observer.composite(B, ln, v, dh, C.estimate(B, ln, Y))
        w2, wc, sat = plant.actuate(B, ln, v0, v1, v2, v3)
        C.after_sample(B, ln, sat)
        plant.sense_out(B, ln)  # the index scores the truth
        index.sample(B, ln, get(B, _LT, ln), tc, w2, wc, sat, qd)
        reference.hold(B, ln, qd, qd1)


# @specialise: dense
@njit(**_JIT)
def _prepare_lanes(B, g, dt, dense):
    """The start of block step ``g``: each lane's time (its flight's steps dt), what the plant
    and the disturbance hold over the step."""
    for ln in range(_lanes(B)):
        t = (g - get(B, _LG0, ln)) * dt
        put(B, _LT, ln, t)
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
    for ln in range(_lanes(B)):
        plant.after_step(B, ln)  # (e.g. the rigid body's Euler rows of its quaternion: libm)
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
# A block of W lanes flying a queue of flights
# ------------------------------------------------------------------------------------------------
# A lane whose flight ended takes the next flight of its group at the next step that is a
# multiple of REFILL control periods: every lane's steps and samples then keep the block's phase
# (the angle sum's base every plant.RESYNC steps, the early-stop check every 16 samples), so a
# flight computes what it computes in a block of its own.
REFILL = 16


@register_jitable(**_CONST)
def _take(B, ln, P, order, start, cnt, ctl, gi, n_steps, tc, S):
    """Lane ln takes the next flight of group gi (``ctl[1 + gi]`` counts the flights taken,
    shared by the threads): the state of a new block (zeros, the flight's parameters, every
    part's initial state). Returns the flight's row in P, or -1 when the group has none left. A
    flight of no steps is summarised at once and the next one taken."""
    while True:
        j = fetch_add(ctl, 1 + gi, 1)
        if j >= cnt:
            return -1
        src = order[start + j]
        for r in range(B_ROWS):
            put(B, r, ln, 0.0)
        load_params(B, ln, P[src], N_P)
        _init_lane(B, ln)
        if n_steps > 0:
            return src
        _finalize(B, ln, ST_OK, 0.0, 0, 0.0, tc, S[src])


# @specialise: dense, trig_sum
@njit(**_JIT)
def _fly_block(B, P, dt, ratio, n_steps, record_every, S, R, order, start, cnt, ctl, gi, dense,
               m1_used, trig_sum):
    """Fly the flights order[start : start + cnt] of group gi (:func:`plan`) that this block
    takes from the queue it shares with other threads (``ctl``, :func:`fly_batch`): flight
    ``src`` writes rows S[src], R[src]. ``dense``: the group's observers are dense (not
    block-diagonal); ``m1_used``: one of them uses the live estimate as its model. Returns when
    the queue is empty and the block's flights have ended, or at once when ``ctl[0]`` (abort)
    is set."""
    # what the group's flights need (whichever lane takes them: the flags only skip work
    # that no flight of the group reads)
    any_xy = False
    any_ref = False
    any_sched = False
    any_stop = False
    for j in range(cnt):
        load_params(B, 0, P[order[start + j]], N_P)
        any_xy = any_xy or par(B, plant.P_XY_ON, 0) != 0.0
        any_sched = any_sched or int(par(B, plant.P_NSCHED, 0)) > 0
        any_stop = any_stop or par(B, index.P_STOP_AT, 0) < math.inf
        any_ref = any_ref or reference.active(B, 0)
    tc = dt * ratio
    alive = np.zeros(W, dtype=np.bool_)
    idx = np.zeros(W, dtype=np.int64)  # each lane's flight (its clock: rows _LT.._LR)
    s0 = np.zeros(W, dtype=np.int64)  # the block sample at which it started
    n_alive = 0
    more = True
    for ln in range(W):
        src = _take(B, ln, P, order, start, cnt, ctl, gi, n_steps, tc, S) if more else -1
        if src >= 0:
            idx[ln] = src
            alive[ln] = True
            n_alive += 1
        else:
            more = False
    if n_alive == 0:
        return
    for ln in range(W):
        if not alive[ln]:  # a lane with no flight flies a copy of lane 0's, unrecorded
            for r in range(B_ROWS):
                put(B, r, ln, 0.0)
            load_params(B, ln, P[idx[0]], N_P)
            _init_lane(B, ln)
    t_final = dt * n_steps
    n_rec_cap = R.shape[1]
    period = REFILL * ratio
    h2 = 0.5 * dt
    h6 = dt / 6.0
    g = 0  # the block's steps
    gs = 0  # its control samples (a lane's: gs - s0, a multiple of 16 at its start)
    while True:
        if g % period == 0:
            if fetch_add(ctl, 0, 0) != 0:
                return
            if more and n_alive < W:
                for ln in range(W):
                    if not alive[ln] and more:
                        src = _take(B, ln, P, order, start, cnt, ctl, gi, n_steps, tc, S)
                        if src >= 0:
                            idx[ln] = src
                            alive[ln] = True
                            n_alive += 1
                            put(B, _LG0, ln, g)
                            s0[ln] = gs
                        else:
                            more = False
        if n_alive == 0:  # nothing to fly until the next refill step
            if not more:
                break
            g = (g // period + 1) * period
            gs = g // ratio  # (the samples a block flying on would have taken)
            continue
        if any_sched:  # (before _prepare_lanes: it reads the scheduled parameters)
            for ln in range(W):
                plant.schedule(B, ln, (g - get(B, _LG0, ln)) * dt)
        _prepare_lanes(B, g, dt, dense)
        # (the trig lane loops are called here, not through a helper: see _trig_lanes)
        if not trig_sum:
            _trig_lanes(B, any_xy, True, g)
        elif g % plant.RESYNC == 0:
            _trig_base_lanes(B, any_xy)
        elif (_trig_sum_xy_lanes(B) if any_xy else _trig_sum_lanes(B)) > 0:
            _trig_fix_lanes(B, any_xy, True)
        else:
            _trig_rebase_lanes(B)
        _ref_trig_lanes(B, 0.0, any_ref)
        if g % ratio == 0:
            _ctrl_lanes(B, tc, dense)
            if n_rec_cap > 0:
                for ln in range(W):
                    nr = int(get(B, _LR, ln))
                    if alive[ln] and nr < n_rec_cap and (gs - s0[ln]) % record_every == 0:
                        _record(B, ln, get(B, _LT, ln), R[idx[ln], nr])
                        put(B, _LR, ln, nr + 1)
            gs += 1
            if any_stop and (gs & 15) == 0:  # (every lane's 16th sample: s0 % 16 == 0)
                for ln in range(W):
                    stop_at = par(B, index.P_STOP_AT, ln)
                    if alive[ln] and stop_at < math.inf and index.lower_bound(B, ln) >= stop_at:
                        _finalize(B, ln, ST_STOPPED, get(B, _LT, ln), gs - s0[ln], t_final, tc,
                                  S[idx[ln]])
                        alive[ln] = False
                        n_alive -= 1
            if n_alive == 0:
                continue
        # ---- one RK4 step with held inputs ----
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, h2, True)
        _stage_d(B, 1)
        if not trig_sum:
            _trig_lanes(B, any_xy, False, g)
        elif (_trig_sum_xy_lanes(B) if any_xy else _trig_sum_lanes(B)) > 0:
            _trig_fix_lanes(B, any_xy, False)
        _ref_trig_lanes(B, h2, any_ref)
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, h2, False)
        if not trig_sum:
            _trig_lanes(B, any_xy, False, g)
        elif (_trig_sum_xy_lanes(B) if any_xy else _trig_sum_lanes(B)) > 0:
            _trig_fix_lanes(B, any_xy, False)
        _deriv_lanes(B, dense, m1_used)
        _stage_lanes(B, dt, False)
        _stage_d(B, 2)
        if not trig_sum:
            _trig_lanes(B, any_xy, False, g)
        elif (_trig_sum_xy_lanes(B) if any_xy else _trig_sum_lanes(B)) > 0:
            _trig_fix_lanes(B, any_xy, False)
        _ref_trig_lanes(B, dt, any_ref)
        _deriv_lanes(B, dense, m1_used)
        _combine_lanes(B, h6, dense)
        g += 1
        # ---- the end of a flight: divergence, or its last step ----
        for ln in range(W):
            st = index.status_of(B, ln)
            if st != 0.0:
                if alive[ln]:
                    _finalize(B, ln, int(st), (g - get(B, _LG0, ln)) * dt, gs - s0[ln],
                              t_final, tc, S[idx[ln]])
                    alive[ln] = False
                    n_alive -= 1
                _reset(B, ln)  # keep the finished lane finite
            elif alive[ln] and g - get(B, _LG0, ln) == n_steps:
                _finalize(B, ln, ST_OK, t_final, gs - s0[ln], t_final, tc, S[idx[ln]])
                alive[ln] = False
                n_alive -= 1


# @specialise: dense, trig_sum
@njit(nogil=True, **_JIT)
def fly_block(P, dt, ratio, n_steps, record_every, S, R, order, start, cnt, ctl, gi, dense,
              m1_used, trig_sum):
    """One block of W lanes flying group gi's flights order[start : start + cnt] from the
    queue ``ctl[1 + gi]`` it shares with the other threads' blocks (``ctl[0]``: abort), without
    the GIL. The flags are those :func:`plan` gives the group; each value of ``dense`` and
    ``trig_sum`` is its own compiled entry (``fly_block__00``: block-diagonal observers, libm
    trig; ``fly_block__10``: dense; ``fly_block__01``: the angle sum...), compiled when first
    flown; ``m1_used`` is an argument of each (it only skips four divisions, and a compiled
    entry of its own cost 7.5 s of a cold start)."""
    B = np.zeros(B_ROWS * W)
    _fly_block(B, P, dt, ratio, n_steps, record_every, S, R, order, start, cnt, ctl, gi, dense,
               m1_used, trig_sum)


def plan(P):
    """The groups of the flights P: (order, groups), ``groups`` a list of (start, count, dense,
    m1_used, trig_sum) over ``order``. Flights are grouped by observer structure
    (block-diagonal first), then by ``simulation.trig`` (libm first), then by whether x and y
    are flown (off first), so that a block takes one path and its flags are those of every
    flight it may take; ``m1_used`` when one of the group's observers uses the live estimate as
    its model."""
    P = np.asarray(P)
    blk = P[:, disturbance.P_OBS_BLOCK] != 0.0
    m1 = (P[:, observer.P_OBS_ON] != 0.0) & (P[:, observer.P_OBS_MODEL] == observer.MODEL_ESTIMATE)
    tsum = P[:, P_TRIG_SUM] != 0.0
    xy = P[:, plant.P_XY_ON] != 0.0
    if tsum.any() and not hasattr(plant, "trig_sum"):
        raise ValueError(f"simulation.trig = 'angle-sum' is for eq. 6 (plant.dynamics = "
                         f"'paper'); this driver's plant is {plant.__name__}")
    parts, groups, at = [], [], 0
    for dense, ts, on in itertools.product((False, True), repeat=3):
        fl = np.flatnonzero((blk != dense) & (tsum == ts) & (xy == on))
        if fl.size:
            groups.append((at, fl.size, dense, bool(m1[fl].any()), ts))
            parts.append(fl)
            at += fl.size
    order = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    return order.astype(np.int64), groups


def entry(dense, trig_sum=False):
    """The compiled entry of :func:`fly_block` for a block's observer structure and trig
    (``m1_used`` is its last argument but one)."""
    return globals()[f"fly_block__{int(bool(dense))}{int(bool(trig_sum))}"]


def fly_batch(P, dt, ratio, n_steps, record_every, S, R):
    """Run every row of P as an independent flight (blocks of W lanes, on
    ``numba.get_num_threads()`` threads).

    ``P`` (n, N_P) parameter rows; ``S`` (n, N_S) receives the summaries; ``R`` (n, n_rec, N_R)
    the records (n_rec may be 0). Flights are grouped so that a block of lanes takes one path
    (:func:`plan`). Each thread flies one block per group, whose lanes take the group's flights
    one at a time from a queue the threads share (an atomic counter): a lane whose flight ended
    takes the next one, so no lane idles while flights are left, and the threads finish
    together (a flight's result does not depend on its lane, its block, its thread or their
    number). The compiled code runs without the GIL on threads of their own while this thread
    waits, so that Ctrl-C and signals are handled at once: the blocks are told to stop (``ctl[0]``)
    and the exception is raised here. (Python threads rather than numba's ``parallel=True``:
    the parallel loop's compilation cost 10 s of a cold start.) A group's compiled entry is
    compiled the first time a block with its flags flies, so a first run compiles only the
    paths its flights take.
    """
    order, groups = plan(P)
    if not groups:
        return
    ctl = np.zeros(1 + len(groups), dtype=np.int64)  # abort flag, then each group's queue
    runs = [(entry(d, ts), start, cnt, m) for start, cnt, d, m, ts in groups]
    n_blocks = sum(-(-cnt // W) for _, _, cnt, _ in runs)
    threads = max(1, min(numba.get_num_threads(), n_blocks))
    errors = []

    def work():
        try:
            for gi, (f, start, cnt, m1_used) in enumerate(runs):
                if ctl[0] != 0:
                    return
                f(P, dt, ratio, n_steps, record_every, S, R, order, start, cnt, ctl, gi, m1_used)
        except BaseException as e:  # noqa: BLE001 - re-raised in the calling thread
            errors.append(e)
            ctl[0] = 1

    pool = [threading.Thread(target=work, daemon=True) for _ in range(threads)]
    for th in pool:
        th.start()
    try:
        for th in pool:
            while th.is_alive():
                th.join(0.2)
    except BaseException:
        ctl[0] = 1  # the blocks return at their next refill step
        for th in pool:
            th.join()
        raise
    if errors:
        raise errors[0]


@njit(**_JIT)
def derivative(P, t, y, dy, a_true, u_app, jr_omega, dist):
    """dy/dt of one flight's RK4 state ``y`` (N_Y,) at time t, into ``dy``, with the true
    parameters, applied inputs, Jr Omega_r and disturbance given (the stage derivative the
    kernel integrates; for tests of the model)."""
    B = np.zeros(B_ROWS * W)
    for ln in range(W):  # every lane the same flight
        load_params(B, ln, P, N_P)
        C.init(B, ln)
        for i in range(N_Y):
            put(B, YT + i, ln, y[i])
        plant.hold(B, ln, a_true, u_app, jr_omega)
        disturbance.hold(B, ln, dist)
        put(B, _LT, ln, t)
    _trig_lanes(B, par(B, plant.P_XY_ON, 0) != 0.0, False, 0)
    _ref_trig_lanes(B, 0.0, True)
    _deriv_lanes(B, par(B, disturbance.P_OBS_BLOCK, 0) == 0.0, True)
    for i in range(N_Y):
        dy[i] = get(B, DY + i, 0)


def empty_outputs(n_flights: int, n_rec: int):
    """Allocate summary and record arrays for ``fly_batch``."""
    S = np.zeros((n_flights, N_S))
    R = np.full((n_flights, n_rec, N_R), np.nan)
    return S, R
