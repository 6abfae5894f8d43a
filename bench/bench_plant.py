"""The plant variants' cost per flight-step, side by side in one process (issue 12, item 5).

    python bench/bench_plant.py [--flights 512] [--repeats 5]

The same 512 sim3 flights (Table 2 row-1 gains, initial roll, pitch and yaw uniform in
+-15 deg, seed 0; 15 s at 1 ms), flown by the adaptive controller on:

- ``paper``: eq. 6 (the reproduction's plant), with its default trig (the angle sum since
  2026-12-24), and ``paper, libm`` (``simulation.trig = "libm"``, the default when issue 12's
  2x target was set: the ratios to it are the ``ratio_to_paper_libm`` column);
- ``rigid-body``: the Newton-Euler rigid body, no effects;
- ``rigid-body, all effects``: rotor lag 0.03 s, linear drag [0.1, 0.1, 0.2] N s/m, rotor drag
  1e-4 N s^2/m, wind [2, 0, 0] m/s;
- the same with figure8's turbulence and sensors (noise on the 12 rows at every control sample,
  one control period late);
- ``figure8``: the built-in 3-D tracking scenario (rigid body, the same effects, the outer loop
  and its command filter, its own gains), 15 s of it.

Each: one warm call (compiles or loads the driver), then ``--repeats`` timed calls of
``fly_batch``; the median, in ns per flight-step, and its ratios to ``paper`` and to
``paper, libm``. The flights are
chosen so that every one completes on every plant (with gains drawn from [0.1, 5]^3, as in
``kernel_ab.py``, the rotor lag makes almost all of them diverge; a diverged lane keeps
computing until its block ends, which would inflate the cost per integrated step).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np

# figure8's turbulence and sensors (noise at every control sample, one period late)
SENSORS = {"plant.turbulence_sigma_m_s": [0.4, 0.4, 0.2],
           "plant.sensor_position_noise_m": 0.005, "plant.sensor_velocity_noise_m_s": 0.02,
           "plant.sensor_angle_noise_rad": 0.005, "plant.sensor_rate_noise_rad_s": 0.01,
           "plant.sensor_delay_samples": 1}


def _rows(sc, n, seed=0, spread_deg=15.0):
    from adaptquad.kernels import names as K
    from adaptquad.simulate import build_params

    P = np.tile(build_params(sc), (n, 1))
    P[:, K.P_X0 + 3:K.P_X0 + 6] += np.radians(
        np.random.default_rng(seed).uniform(-spread_deg, spread_deg, (n, 3)))
    return P


def main(argv=None) -> int:
    from adaptquad.kernels import kernel
    from adaptquad.kernels import names as K
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import driver_of

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--split", action="store_true",
                    help="also the turbulence alone and the sensors alone (on all effects)")
    a = ap.parse_args(argv)
    sim3 = load_scenario("sim3")
    effects = {"plant.dynamics": "rigid-body", "plant.tau_m_s": 0.03,
               "plant.drag_linear_N_s_m": [0.1, 0.1, 0.2], "plant.drag_rotor_N_s2_m": 1e-4,
               "plant.wind_m_s": [2.0, 0.0, 0.0]}
    configs = {
        "paper": sim3,
        "paper, libm": sim3.replace(**{"simulation.trig": "libm"}),
        "rigid-body": sim3.replace(**{"plant.dynamics": "rigid-body"}),
        "rigid-body, all effects": sim3.replace(**effects),
        "rigid-body, all effects, turbulence, sensors": sim3.replace(**effects, **SENSORS),
        "figure8 (3-D tracking, all effects)": load_scenario("figure8").replace(
            **{"simulation.duration_s": sim3.simulation.duration_s}),
    }
    if a.split:  # the turbulence alone and the sensors alone
        for label, prefix in (("turbulence", "plant.turbulence"), ("sensors", "plant.sensor")):
            only = {k: v for k, v in SENSORS.items() if k.startswith(prefix)}
            configs[f"rigid-body, all effects, {label}"] = sim3.replace(**effects, **only)
    sim = sim3.simulation
    out = {}
    for label, sc in configs.items():
        kern = kernel(driver_of(sc))
        # (figure8 from +-15 deg of attitude diverges in about a third of the flights: +-2 deg)
        P = _rows(sc, a.flights, spread_deg=2.0 if sc.trajectory.enabled else 15.0)
        S, R = kern.empty_outputs(a.flights, 0)
        kern.fly_batch(P, sim.dt_s, sim.ratio, sim.n_steps, 1, S, R)  # warm
        times = []
        for _ in range(a.repeats):
            S, R = kern.empty_outputs(a.flights, 0)
            t0 = time.perf_counter()
            kern.fly_batch(P, sim.dt_s, sim.ratio, sim.n_steps, 1, S, R)
            times.append(time.perf_counter() - t0)
        steps = float(np.sum(np.round(S[:, K.S_T_END] / sim.dt_s)))
        med = statistics.median(times)
        out[label] = {"ns_per_flight_step": 1e9 * med / steps, "median_s": med,
                      "flight_steps": steps, "ok": int(np.sum(S[:, K.S_STATUS] == 0))}
    base = out["paper"]["ns_per_flight_step"]
    base_libm = out["paper, libm"]["ns_per_flight_step"]
    for v in out.values():
        v["ratio_to_paper"] = v["ns_per_flight_step"] / base
        v["ratio_to_paper_libm"] = v["ns_per_flight_step"] / base_libm
    meta = {"cpu": _cpu(), "threads": _threads(), "flights": a.flights, "repeats": a.repeats}
    if a.json:
        print(json.dumps({"meta": meta, "results": out}, indent=2))
    else:
        print(f"{a.flights} sim3 flights x 15 s at 1 ms, {meta['threads']} threads, "
              f"{meta['cpu']}, median of {a.repeats}")
        for label, v in out.items():
            print(f"  {label:46s} {v['ns_per_flight_step']:7.1f} ns/flight-step  "
                  f"x{v['ratio_to_paper']:.2f} (libm's x{v['ratio_to_paper_libm']:.2f})  "
                  f"({v['ok']} of {a.flights} completed)")
    return 0


def _cpu() -> str:
    try:
        import llvmlite.binding as ll

        return f"{platform.processor() or platform.machine()} ({ll.get_host_cpu_name()})"
    except Exception:  # pragma: no cover - informational only
        return platform.machine()


def _threads() -> int:
    import numba

    return int(os.environ.get("NUMBA_NUM_THREADS", numba.config.NUMBA_NUM_THREADS))


if __name__ == "__main__":
    raise SystemExit(main())
