"""What a cold cache costs the main job: ``adaptquad reproduce --quick`` with empty caches, then
again with the caches it left, in pairs; median of each and of their difference.

    python bench/cold_start.py [--pairs 3] [--src OTHER/src] [--json FILE]

Each run is a new process (``python -m adaptquad --quiet reproduce --quick --out DIR``) with
``ADAPTQUAD_KERNEL_DIR`` and ``NUMBA_CACHE_DIR`` in a temporary folder: empty for the cold run,
the cold run's for the warm one. Printed per pair: cold and warm wall time and their
difference (the compilation the job waits for, whether it is done up front or beside the job's
own work), and the cold run's wait before its first flight (the reproduction's "kernels" step,
from its progress log). ``--src`` runs another tree (e.g. a ``git archive`` of an earlier
commit) through ``PYTHONPATH``. About 9 minutes per pair on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

# the child: the reproduction with a timestamp on each progress step
CHILD = r"""
import sys, time
import adaptquad.report as R


def main():
    t0 = time.perf_counter()
    step = R._Progress.step

    def timed(self, label, n=1):
        print(f"STEP {time.perf_counter() - t0:.2f} {label}", flush=True)
        step(self, label, n)

    R._Progress.step = timed
    R.reproduce(sys.argv[1], quick=True, progress=True)


if __name__ == "__main__":  # (the compile worker's forkserver imports this file again)
    main()
"""


def _run(src: str | None, caches: str, out: str) -> tuple[float, dict[str, float]]:
    env = dict(os.environ, ADAPTQUAD_KERNEL_DIR=os.path.join(caches, "kernels"),
               NUMBA_CACHE_DIR=os.path.join(caches, "numba"))
    if src:
        env["PYTHONPATH"] = os.path.abspath(src)
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
        fh.write(CHILD)
    try:
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, fh.name, out], env=env, capture_output=True,
                           text=True, check=False)
        wall = time.perf_counter() - t0
    finally:
        os.unlink(fh.name)
    if p.returncode != 0:
        raise SystemExit(f"reproduce failed (rc {p.returncode}):\n{p.stderr[-3000:]}")
    steps = {}
    for line in p.stdout.splitlines():
        if line.startswith("STEP "):
            _, t, label = line.split(" ", 2)
            steps.setdefault(label, float(t))
    return wall, steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=3, help="cold/warm pairs (default 3)")
    ap.add_argument("--src", help="another source tree's src folder")
    ap.add_argument("--json", help="write the runs and medians to this file")
    a = ap.parse_args()
    rows = []
    for i in range(a.pairs):
        with tempfile.TemporaryDirectory(prefix="adaptquad-cold-") as d:
            cold, steps = _run(a.src, d, os.path.join(d, "cold"))
            warm, _ = _run(a.src, d, os.path.join(d, "warm"))
        first = steps.get("kernels", float("nan"))
        rows.append({"cold_s": cold, "warm_s": warm, "compile_s": cold - warm,
                     "first_flight_wait_s": first})
        print(f"pair {i + 1}: cold {cold:.1f} s, warm {warm:.1f} s, difference "
              f"{cold - warm:.1f} s; cold wait before the first flight {first:.1f} s", flush=True)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    print("median: " + ", ".join(f"{k} {v:.1f}" for k, v in med.items()))
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump({"runs": rows, "median": med, "src": a.src}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
