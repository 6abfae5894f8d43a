"""Where does the kernel's time go? ns per flight-step of sim3 with features toggled.

Runs the same "stable" flights (gains from [0.1, 5]^3, seeded) through ``fly_batch`` with one
feature of the closed loop switched off at a time (observer, disturbance, x/y integration, rotor
limits), on one thread (less noise, no load imbalance), median of several repeats, counting the
flight-steps actually simulated.

    python bench/profile_kernel.py [--flights 32] [--duration 5] [--repeats 5] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np

from adaptquad.kernels import kernel
from adaptquad.kernels import names as K
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, set_gains

empty_outputs, fly_batch = kernel().empty_outputs, kernel().fly_batch

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run(kernel, P, dt, ratio, n_steps):
    S, R = empty_outputs(P.shape[0], 0)
    kernel(P, dt, ratio, n_steps, 1, S, R)
    return S


def timed(kernel, P, dt, ratio, n_steps, repeats):
    run(kernel, P, dt, ratio, n_steps)  # warm-up (and compile)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        S = run(kernel, P, dt, ratio, n_steps)
        ts.append(time.perf_counter() - t0)
    wall = statistics.median(ts)
    steps = float(np.sum(np.round(S[:, K.S_T_END] / dt)))
    return wall / steps * 1e9, S


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=32)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    sc = load_scenario("sim3").replace(**{"simulation.duration_s": a.duration})
    sim = sc.simulation
    dt, ratio, n_steps = sim.dt_s, sim.ratio, sim.n_steps
    P0 = build_params(sc)
    rng = np.random.default_rng(a.seed)
    P = np.tile(P0, (a.flights, 1))
    set_gains(P, ["lambda", "gamma1", "k_d"], rng.uniform(0.1, 5.0, (a.flights, 3)))

    def variant(**cols):
        Q = P.copy()
        for k, v in cols.items():
            Q[:, getattr(K, k)] = v
        return Q

    variants = {
        "sim3 (all on)": variant(),
        "observer off": variant(P_OBS_ON=0.0),
        "disturbance off": variant(P_DIST_ON=0.0),
        "observer + disturbance off": variant(P_OBS_ON=0.0, P_DIST_ON=0.0),
        "x/y off (P_XY_ON = 0)": variant(P_XY_ON=0.0),
        "rotor limits off": variant(P_LIMITS_ON=0.0),
        "everything off": variant(P_OBS_ON=0.0, P_DIST_ON=0.0, P_XY_ON=0.0, P_LIMITS_ON=0.0),
    }
    if hasattr(K, "P_OBS_BLOCK"):
        variants["dense observer path (P_OBS_BLOCK = 0)"] = variant(P_OBS_BLOCK=0.0)

    threads = numba.get_num_threads()
    numba.set_num_threads(min(a.threads, threads))
    out = {"flights": a.flights, "duration_s": a.duration, "threads": numba.get_num_threads(),
           "ns_per_flight_step": {}, "completed_fraction": {}}
    try:
        for name, Q in variants.items():
            ns, S = timed(fly_batch, Q, dt, ratio, n_steps, a.repeats)
            out["ns_per_flight_step"][name] = ns
            out["completed_fraction"][name] = float(np.mean(S[:, K.S_STATUS] == K.ST_OK))
            if not a.json:
                print(f"{name:<40s} {ns:8.1f} ns/flight-step   "
                      f"completed {out['completed_fraction'][name]:.0%}", flush=True)
    finally:
        numba.set_num_threads(threads)
    if a.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
