"""Benchmark the compiled kernel against a scipy baseline (see adaptquad.bench.run_bench).

    python bench/bench_kernel.py [--flights N] [--json] [--seed S] [--baseline-flights K]
                                 [--duration SECONDS] [--repeats R]
"""

from __future__ import annotations

import argparse
import json

from adaptquad.bench import format_report, run_bench


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Benchmark the closed-loop kernel (sim3).")
    ap.add_argument("--flights", type=int, default=512, help="flights per batch (512)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baseline-flights", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="flight duration (15 s)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--verbose", action="store_true", help="progress on stdout")
    a = ap.parse_args(argv)
    d = run_bench(n_flights=a.flights, seed=a.seed,
                  baseline_flights=a.baseline_flights, duration_s=a.duration,
                  repeats=a.repeats, verbose=a.verbose)
    print(json.dumps(d, indent=1) if a.json else format_report(d))
    return 0 if d.get("agreement_ok") else 1


if __name__ == "__main__":
    raise SystemExit(main())
