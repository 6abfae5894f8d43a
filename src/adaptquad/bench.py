"""Benchmark of the compiled closed-loop kernel against a straightforward scipy implementation.

:func:`run_bench` measures, in one process and on the paper's Sim 3 (set point z = 1 m from a
10 deg attitude, 20 % uncertainty, rotor limits, disturbance of eq. 44, observer on):

* compile time: the first call of ``fly_batch`` minus a warm call of the same size, and whether
  numba's on-disk cache was hit (the kernel uses ``cache=True``);
* kernel throughput on all threads and on one thread (``numba.set_num_threads``), counting the
  flight-steps actually simulated (sum over flights of t_end / dt: the kernel stops diverged
  flights early). Two gain sets: the paper's PSO box [0, 500]^3 for (Lambda, Gamma1, K_D), where
  many flights wind up (errata 13), and a "stable" box [0.1, 5]^3, which is the honest figure;
* a baseline: the same closed loop in plain numpy and integrated by one
  ``scipy.integrate.solve_ivp`` call per flight (RK45, rtol 1e-6), controller evaluated inside the
  right-hand side (continuous in time): :meth:`adaptquad.reference_model.ReferenceModel.
  run_continuous`, on a fixed set of flights (sim3 with the paper's row-1 gains, and with
  (Lambda, Gamma1, K_D) scaled by 0.5 and by 2: ``BASELINE_GAIN_FACTORS``), so that its cost, and
  the speed-up against it, do not depend on random draws; the set is flown ``baseline_repeats``
  times, each right after one kernel call, and the speed-up is the median of those pairs'
  ratios (so that a drift of the host's speed during the run does not enter it);
* agreement: the tight-tolerance reference (DOP853, rtol 1e-10, atol 1e-12) with the kernel's
  zero-order hold, integrated piecewise over each step (:func:`adaptquad.reference_model.
  ReferenceModel.run`) of the same flights, against the kernel's final states (28: plant 12,
  a_hat 4, D_hat 4, kappa 8).

Both scipy loops are the one independent reference model of the tests
(:mod:`adaptquad.reference_model`, derived there from the paper and its errata); it shares no
code with the kernel, only the parameter values.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time

import numba
import numpy as np
import scipy

from .kernels import kernel
from .kernels import names as K
from .kernels.controllers import adaptive as KA
from .reference_model import ReferenceModel
from .scenario import Scenario, load_scenario
from .simulate import build_params, set_gains

GAINS = ("lambda", "gamma1", "k_d")
RANDOM_BOX = (0.0, 500.0)
STABLE_BOX = (0.1, 5.0)
BASELINE_RTOL = 1e-6
BASELINE_ATOL = 1e-8
REF_RTOL = 1e-10
REF_ATOL = 1e-12
AGREEMENT_TOL = 1e-6
# the baseline's flights: sim3 with its own gains (the paper's Table 2 row 1) and with
# (Lambda, Gamma1, K_D) all scaled by each of these factors; fixed, so that the baseline costs
# the same in every run (drawn at random, its cost varied about 10x with the flights drawn)
BASELINE_GAIN_FACTORS = (1.0, 0.5, 2.0)


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo, else ``platform.processor()``."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _run_kernel(P: np.ndarray, dt: float, ratio: int, n_steps: int) -> np.ndarray:
    P = np.ascontiguousarray(P, dtype=np.float64)
    kern = kernel("adaptive")
    S, R = kern.empty_outputs(P.shape[0], 0)
    kern.fly_batch(P, float(dt), int(ratio), int(n_steps), 1, S, R)
    return S


def _time_kernel(P, dt, ratio, n_steps, repeats: int, warmup: bool = True):
    """Median wall time of ``repeats`` kernel calls (after one warm-up call) and the summaries."""
    if warmup:
        _run_kernel(P, dt, ratio, n_steps)
    times = []
    S = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        S = _run_kernel(P, dt, ratio, n_steps)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, S


def _draw_gains(P0: np.ndarray, rng: np.random.Generator, n: int, box) -> np.ndarray:
    P = np.tile(P0, (n, 1))
    set_gains(P, GAINS, rng.uniform(box[0], box[1], size=(n, len(GAINS))))
    return P


def _throughput(wall: float, S: np.ndarray, dt: float) -> dict:
    steps = float(np.sum(np.round(S[:, K.S_T_END] / dt)))
    n = S.shape[0]
    return {
        "wall_s": wall,
        "flights": n,
        "flight_steps": steps,
        "flights_per_s": n / wall,
        "flight_steps_per_s": steps / wall,
        "ns_per_flight_step": wall / steps * 1e9 if steps else math.inf,
        "completed_fraction": float(np.mean(S[:, K.S_STATUS] == K.ST_OK)),
    }


# ------------------------------------------------------------------------------------------------
# the scipy closed loop: adaptquad.reference_model (one implementation for tests and bench)
# ------------------------------------------------------------------------------------------------
def baseline_flight(sc: Scenario, duration_s: float):
    """The naive baseline: one solve_ivp call (RK45, rtol 1e-6) for the whole flight with the
    controller inside the right-hand side; returns (final state (28), nfev, solver status)."""
    y, nfev, status = ReferenceModel(sc).run_continuous(duration_s, method="RK45",
                                                        rtol=BASELINE_RTOL, atol=BASELINE_ATOL)
    return y[:KA.N_Y], nfev, status


def zoh_reference(sc: Scenario, duration_s: float):
    """The kernel's sampled-data loop, integrated tightly (DOP853, rtol 1e-10, atol 1e-12, one
    solve_ivp per integration step, zero-order hold of the control): (final state (28), nfev)."""
    r = ReferenceModel(sc, rtol=REF_RTOL, atol=REF_ATOL).run(duration_s)
    return r.final[:KA.N_Y], r.nfev


# ------------------------------------------------------------------------------------------------
# the benchmark
# ------------------------------------------------------------------------------------------------
def _with_gains_of(sc: Scenario, P_row: np.ndarray) -> Scenario:
    """The scenario flown by the kernel row ``P_row`` (its gains)."""
    return sc.replace(**{f"gains.{n}": P_row[KA.PAR.slice(n)].tolist()
                         for n in ("lambda", "gamma1", "k_d", "gamma2")})


def bench_bytes(n_flights: int) -> int:
    """Memory of :func:`run_bench` for ``n_flights``: two gain sets (parameter rows, their tiled
    copy and the summaries, kept while the report is built) and the scipy baselines."""
    return 4 * n_flights * (KA.N_P + KA.N_S) * 8 + 300_000_000


def check_bench_memory(n_flights: int, field: str = "n_flights") -> None:
    """Refuse (ConfigError naming ``field``) a benchmark that cannot fit in memory."""
    from .memory import check

    check(bench_bytes(n_flights), field, n_flights, "benchmark fewer flights")


def run_bench(n_flights: int = 512, seed: int = 0,
              baseline_flights: int = 3, duration_s: float | None = None,
              repeats: int = 5, n_flights_1thread: int | None = 64,
              agreement_duration_s: float = 2.0, verbose: bool = False,
              trig: str = "auto", baseline_repeats: int = 5) -> dict:
    """Run the benchmark; returns a dict (see the module docstring and ``format_report``).

    ``n_flights`` 512 by default: 64 blocks of 8 flights, enough per thread that the two threads
    finish together (with 256, 1.77x scaling was measured against 1.89x with 512).
    ``duration_s`` None: the scenario's 15 s. ``n_flights_1thread``: flights of the one-thread
    run (a throughput per flight-step does not depend on the batch size on one thread; None:
    ``n_flights``). ``agreement_duration_s``: the span of the tight piecewise reference check.
    ``trig``: the kernel's ``simulation.trig`` (``"auto"``, sim3's default: the angle sum;
    ``"libm"`` or ``"angle-sum"``; the baseline and the references are unchanged); the result's
    ``trig`` is the one flown. ``baseline_repeats``: times the baseline's set is flown, each
    right after one kernel call on the stable flights; ``speedup_vs_baseline`` is the median of
    those pairs' ratios (the host's speed drifts between timings minutes apart).
    """
    check_bench_memory(n_flights)
    t_start = time.perf_counter()

    def log(msg):
        if verbose:
            print(f"[bench {time.perf_counter() - t_start:7.1f} s] {msg}", flush=True)

    sc = load_scenario("sim3").replace(**{"simulation.trig": trig})
    if duration_s is not None:
        sc = sc.replace(**{"simulation.duration_s": float(duration_s)})
    sim = sc.simulation
    dt, ratio, n_steps = sim.dt_s, sim.ratio, sim.n_steps
    duration = sim.duration_s
    P0 = build_params(sc)
    threads = numba.get_num_threads()
    out: dict = {
        "scenario": "sim3",
        "n_flights": int(n_flights),
        "duration_s": duration,
        "dt_s": dt,
        "control_period_s": sim.control_period_s,
        "trig": "angle-sum" if sc.angle_sum else "libm",
        "threads": threads,
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "numba_version": numba.__version__,
        "numpy_version": np.__version__,
        "scipy_version": scipy.__version__,
        "python_version": platform.python_version(),
        "threading_layer": None,
        "seed": seed,
        "repeats": repeats,
        "loadavg_start": list(os.getloadavg()),
    }

    # ---- compile time / cache ------------------------------------------------------------
    kern = kernel("adaptive")
    # the compiled entry of fly_batch that these flights' blocks take (driver.plan)
    _, _, dense, _, trig_sum = kern.plan(P0[None, :])[1][0]
    compiled = kern.entry(dense, trig_sum)
    already = len(compiled.signatures) > 0
    Psmall = np.tile(P0, (2, 1))
    small_steps = min(n_steps, 100)
    t0 = time.perf_counter()
    _run_kernel(Psmall, dt, ratio, small_steps)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    _run_kernel(Psmall, dt, ratio, small_steps)
    t_warm = time.perf_counter() - t0
    stats = compiled.stats
    hits = sum(stats.cache_hits.values())
    misses = sum(stats.cache_misses.values())
    out.update({
        "compile_s": max(t_first - t_warm, 0.0),
        "first_call_s": t_first,
        "warm_call_s": t_warm,
        "compiled_before_bench": already,
        "numba_cache_hit": bool(hits > 0) if not already else None,
        "numba_cache_hits": int(hits),
        "numba_cache_misses": int(misses),
        "numba_cache_dir": stats.cache_path,
    })
    # the kernel's blocks run on Python threads, the compiled code without the GIL (fly_batch)
    out["threading_layer"] = "threads (nogil)"
    log(f"compile {out['compile_s']:.3f} s (cache hits {hits}, misses {misses})")

    rng = np.random.default_rng(seed)
    # ---- random gains from the paper's box (many wind up and stop early) -------------------
    P_rand = _draw_gains(P0, rng, n_flights, RANDOM_BOX)
    wall, times, S_rand = _time_kernel(P_rand, dt, ratio, n_steps, repeats, warmup=False)
    r = _throughput(wall, S_rand, dt)
    codes = S_rand[:, K.S_STATUS].astype(int)
    out["random_box"] = list(RANDOM_BOX)
    out["random_box_completed_fraction"] = r["completed_fraction"]
    out["random_box_status_counts"] = {K.STATUS_REASONS[c]: int(np.sum(codes == c))
                                       for c in np.unique(codes)}
    out["random_box_mean_t_end_s"] = float(np.mean(S_rand[:, K.S_T_END]))
    out["random_box_flight_steps_per_s"] = r["flight_steps_per_s"]
    out["random_box_ns_per_flight_step"] = r["ns_per_flight_step"]
    out["random_box_wall_s"] = wall
    ahat = S_rand[:, K.S_Y + KA.Y_AHAT]
    done = codes == K.ST_OK
    out["random_box_completed_wound_up_fraction"] = (
        float(np.mean(np.abs(ahat[done]) > 10.0 * P0[K.P_NOMINAL])) if done.any() else 0.0)
    log(f"random box: {r['flight_steps_per_s']:.3g} steps/s, completed {r['completed_fraction']}")

    # ---- stable gains: the honest throughput ----------------------------------------------
    P_stab = _draw_gains(P0, rng, n_flights, STABLE_BOX)
    wall, times, S_stab = _time_kernel(P_stab, dt, ratio, n_steps, repeats)
    st = _throughput(wall, S_stab, dt)
    out["stable_box"] = list(STABLE_BOX)
    out["stable_box_completed_fraction"] = st["completed_fraction"]
    codes_s = S_stab[:, K.S_STATUS].astype(int)
    out["stable_box_status_counts"] = {K.STATUS_REASONS[c]: int(np.sum(codes_s == c))
                                       for c in np.unique(codes_s)}
    out["kernel_wall_s"] = wall
    out["kernel_wall_s_all"] = times
    out["kernel_flight_steps_per_s_best"] = st["flight_steps"] / min(times)
    out["kernel_flight_steps"] = st["flight_steps"]
    out["kernel_flight_steps_per_s"] = st["flight_steps_per_s"]
    out["flights_per_s"] = st["flights_per_s"]
    out["ns_per_flight_step"] = st["ns_per_flight_step"]
    out["ns_per_flight_step_per_thread"] = st["ns_per_flight_step"] * threads
    log(f"stable box: {st['flight_steps_per_s']:.3g} steps/s")

    # ---- one thread ------------------------------------------------------------------------
    n1 = n_flights if n_flights_1thread is None else min(n_flights, n_flights_1thread)
    P1 = P_stab[:n1]
    numba.set_num_threads(1)
    try:
        wall1, _, S1 = _time_kernel(P1, dt, ratio, n_steps, repeats)
    finally:
        numba.set_num_threads(threads)
    one = _throughput(wall1, S1, dt)
    out["n_flights_1thread"] = n1
    out["kernel_flight_steps_per_s_1thread"] = one["flight_steps_per_s"]
    out["flights_per_s_1thread"] = one["flights_per_s"]
    out["ns_per_flight_step_1thread"] = one["ns_per_flight_step"]
    out["thread_scaling"] = st["flight_steps_per_s"] / one["flight_steps_per_s"]
    out["thread_efficiency"] = out["thread_scaling"] / threads
    same = np.array_equal(S1, S_stab[:n1])
    out["results_independent_of_threads"] = bool(same)
    log(f"1 thread: {one['flight_steps_per_s']:.3g} steps/s, same results {same}")

    # ---- baseline: a fixed set of flights (its cost depends on the flights: not random ones) ---
    factors = BASELINE_GAIN_FACTORS[:max(0, min(baseline_flights, len(BASELINE_GAIN_FACTORS)))]
    P_bl = np.tile(P0, (len(factors), 1))
    for i, f in enumerate(factors):
        for n in GAINS:
            P_bl[i, KA.PAR.slice(n)] *= f
    S_bl = _run_kernel(P_bl, dt, ratio, n_steps) if len(factors) else np.zeros((0, KA.N_S))
    out["baseline_method"] = (f"solve_ivp RK45 rtol {BASELINE_RTOL:g} atol {BASELINE_ATOL:g}, "
                              "numpy, controller inside the RHS (continuous), one call per flight")
    out["baseline_gain_factors"] = list(factors)
    # the ratio of two timings taken minutes apart moves with the host's speed (a VM's
    # neighbours: 20-30 % within a run was seen), so each repeat times the baseline's set right
    # after one kernel call on the stable flights, and the speedup is the median of the pairs'
    # ratios
    bl_walls, kern_walls = [], []
    bl_time = duration * len(factors)
    bl_nfev = []
    bl_diff = []
    bl_scenarios = [_with_gains_of(sc, P_bl[i]) for i in range(len(factors))]
    for rep in range(max(1, baseline_repeats) if len(factors) else 0):
        t0 = time.perf_counter()
        _run_kernel(P_stab, dt, ratio, n_steps)
        kern_walls.append(time.perf_counter() - t0)
        bw = 0.0
        for i, (f, sci) in enumerate(zip(factors, bl_scenarios, strict=True)):
            t0 = time.perf_counter()
            yb, nfev, status = baseline_flight(sci, duration)
            bw += time.perf_counter() - t0
            if rep == 0:
                bl_nfev.append(int(nfev))
                bl_diff.append(float(np.max(np.abs(yb - S_bl[i, K.S_Y:K.S_Y + KA.N_Y]))))
                log(f"baseline flight (gains x {f:g}): nfev {nfev}, status {status}")
        bl_walls.append(bw)
    out["baseline_flights"] = len(factors)
    out["baseline_repeats"] = len(bl_walls)
    out["baseline_wall_s"] = statistics.median(bl_walls) if bl_walls else 0.0
    out["baseline_wall_s_all"] = bl_walls
    out["baseline_nfev"] = bl_nfev
    if bl_walls and min(bl_walls) > 0:
        bl_rate = [(bl_time / dt) / w for w in bl_walls]
        out["baseline_flight_steps_per_s"] = statistics.median(bl_rate)
        out["speedup_vs_baseline_all"] = [st["flight_steps"] / kw / r
                                          for kw, r in zip(kern_walls, bl_rate, strict=True)]
        out["speedup_vs_baseline"] = statistics.median(out["speedup_vs_baseline_all"])
        out["speedup_vs_baseline_1thread"] = out["kernel_flight_steps_per_s_1thread"] / \
            out["baseline_flight_steps_per_s"]
    else:
        out["baseline_flight_steps_per_s"] = None
        out["speedup_vs_baseline"] = None
    # informational: continuous control vs the kernel's zero-order hold differ by O(Tc)
    out["baseline_vs_kernel_max_abs_state_diff"] = max(bl_diff) if bl_diff else None

    # tight zero-order-hold reference over agreement_duration_s
    tc = sim.control_period_s
    ad = min(duration, float(agreement_duration_s))
    ad = round(ad / tc) * tc
    n_ad = int(round(ad / dt))
    S_ad = _run_kernel(P_bl, dt, ratio, n_ad) if len(factors) else None
    diffs = []
    per_group = {"plant": [], "a_hat": [], "D_hat": [], "kappa": []}
    ref_wall = 0.0
    for j, f in enumerate(factors):
        sci = _with_gains_of(sc, P_bl[j])
        t0 = time.perf_counter()
        yr, _ = zoh_reference(sci, ad)
        ref_wall += time.perf_counter() - t0
        yk = S_ad[j, K.S_Y:K.S_Y + KA.N_Y]
        d = np.abs(yk - yr)
        diffs.append(float(np.max(d)))
        per_group["plant"].append(float(np.max(d[:12])))
        per_group["a_hat"].append(float(np.max(d[KA.ST.slice("a_hat")])))
        per_group["D_hat"].append(float(np.max(d[KA.ST.slice("d_hat")])))
        per_group["kappa"].append(float(np.max(d[K.Y_KAPPA:K.Y_KAPPA + 8])))
        log(f"reference flight (gains x {f:g}): max diff {diffs[-1]:.3g}")
    out["agreement_method"] = (f"solve_ivp DOP853 rtol {REF_RTOL:g} atol {REF_ATOL:g}, "
                               "zero-order hold, one call per hold interval")
    out["agreement_duration_s"] = ad
    out["agreement_wall_s"] = ref_wall
    out["max_abs_state_diff"] = max(diffs) if diffs else None
    out["max_abs_state_diff_by_group"] = {k: max(v) if v else None for k, v in per_group.items()}
    out["agreement_ok"] = bool(diffs) and max(diffs) < AGREEMENT_TOL
    out["agreement_tolerance"] = AGREEMENT_TOL
    out["loadavg_end"] = list(os.getloadavg())
    out["bench_wall_s"] = time.perf_counter() - t_start
    return out


def format_report(d: dict) -> str:
    """A human-readable table of a :func:`run_bench` result."""

    def f(x, fmt="{:.4g}"):
        return "n/a" if x is None else fmt.format(x)

    rows = [
        ("CPU", f"{d['cpu']} ({d['cpu_count']} CPUs, numba threads {d['threads']}, "
                f"{d.get('threading_layer')})"),
        ("versions", f"numba {d['numba_version']}, numpy {d['numpy_version']}, "
                     f"scipy {d['scipy_version']}"),
        ("scenario", f"sim3, {d['n_flights']} flights x {d['duration_s']:g} s at dt = "
                     f"{d['dt_s'] * 1e3:g} ms, trig {d.get('trig', 'libm')}, median of "
                     f"{d['repeats']}"),
        ("compile", f"{f(d['compile_s'], '{:.3f}')} s (first call {d['first_call_s']:.3f} s, "
                    f"numba cache hit: {d['numba_cache_hit']})"),
        ("kernel, all threads", f"{f(d['kernel_flight_steps_per_s'], '{:.4g}')} flight-steps/s, "
                                f"{d['flights_per_s']:.1f} flights/s, "
                                f"{d['ns_per_flight_step']:.0f} ns/flight-step"),
        ("kernel, 1 thread", f"{f(d['kernel_flight_steps_per_s_1thread'], '{:.4g}')} "
                             f"flight-steps/s, {d['ns_per_flight_step_1thread']:.0f} "
                             f"ns/flight-step ({d['n_flights_1thread']} flights)"),
        ("thread scaling", f"{d['thread_scaling']:.2f}x on {d['threads']} threads"),
        ("stable box", f"{d['stable_box']} completed {d['stable_box_completed_fraction']:.1%}"),
        ("random box", f"{d['random_box']} completed {d['random_box_completed_fraction']:.1%}"
                       f" ({d['random_box_ns_per_flight_step']:.0f} ns/flight-step, "
                       f"mean t_end {d['random_box_mean_t_end_s']:.2f} s)"),
        ("baseline (scipy)", f"{f(d['baseline_flight_steps_per_s'], '{:.4g}')} flight-steps/s "
                             f"({d['baseline_flights']} flights, {d['baseline_wall_s']:.1f} s)"),
        ("speedup vs baseline", f"{f(d['speedup_vs_baseline'], '{:.0f}')}x"),
        ("agreement", f"max |state diff| {f(d['max_abs_state_diff'], '{:.2e}')} over "
                      f"{d['agreement_duration_s']:g} s "
                      f"({'ok' if d['agreement_ok'] else 'NOT OK'}, tol "
                      f"{d['agreement_tolerance']:g})"),
        ("bench wall time", f"{d['bench_wall_s']:.1f} s"),
    ]
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


__all__ = ["run_bench", "format_report", "baseline_flight", "zoh_reference", "cpu_model"]
