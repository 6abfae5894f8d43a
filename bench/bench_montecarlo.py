"""Monte-Carlo study cost against the raw kernel on the same flights (issue 9, item 5).

    python bench/bench_montecarlo.py [--samples 10000] [--repeats 3] [--scenario sim3-uncertain]
                                     [--json]

In one process, after a warm-up: (a) raw: the kernel alone on the study's parameter rows (built
beforehand, not timed), in the study's chunks, no recording; (b) study: ``run_study`` +
``write_study`` (sampling, the recorded subset, metrics, samples.csv, summary.json, the three
figures) into a temporary folder. Median of ``repeats`` each, alternating. Then (c) peak memory
of ``adaptquad montecarlo`` as a child process (ru_maxrss of the child).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", default="sim3-uncertain")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    import importlib

    import numba
    mc = importlib.import_module("adaptquad.montecarlo")  # the module, not the API function
    from adaptquad.kernels import kernel
    empty_outputs, fly_batch = kernel().empty_outputs, kernel().fly_batch
    from adaptquad.scenario import load_scenario
    from adaptquad.uncertainty import sample_rows

    sc = load_scenario(a.scenario)
    sim = sc.simulation
    n = a.samples
    P, _ = sample_rows(sc, np.arange(n))
    chunks = mc._chunks(n, 200)

    def raw() -> float:
        t0 = time.perf_counter()
        for s, e, _rec in chunks:
            S, R = empty_outputs(e - s, 0)
            fly_batch(np.ascontiguousarray(P[s:e]), sim.dt_s, sim.ratio, sim.n_steps, 1, S, R)
        return time.perf_counter() - t0

    def study() -> float:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            st = mc.run_study(sc, n)
            mc.write_study(st, d)
            return time.perf_counter() - t0

    mc.run_study(sc.replace(**{"simulation.duration_s": 0.1}), 16)  # warm-up (cache load)
    raw_t, study_t = [], []
    for _ in range(a.repeats):
        raw_t.append(raw())
        study_t.append(study())
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "adaptquad.cli", "--quiet", "montecarlo", a.scenario,
               "--samples", str(n), "--out", f"{d}/mc"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        cli_s = time.perf_counter() - t0
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    r, s = statistics.median(raw_t), statistics.median(study_t)
    steps = n * sim.n_steps
    out = {"scenario": a.scenario, "samples": n, "threads": numba.get_num_threads(),
           "raw_kernel_s": r, "study_s": s, "ratio_study_over_raw": s / r,
           "raw_flight_steps_per_s": steps / r, "cli_wall_s": cli_s, "cli_peak_rss_mb": peak_mb,
           "raw_all_s": raw_t, "study_all_s": study_t}
    if a.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"{n} samples of {a.scenario} on {out['threads']} threads: raw kernel {r:.2f} s "
              f"({steps / r / 1e6:.2f} M flight-steps/s), study {s:.2f} s, ratio {s / r:.3f}; "
              f"CLI {cli_s:.1f} s wall, peak RSS {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
