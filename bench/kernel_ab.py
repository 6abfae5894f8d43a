"""The kernel of two source trees side by side: alternating subprocesses, median of medians.

    python bench/kernel_ab.py OLD_SRC NEW_SRC [--pairs 6] [--dynamics rigid-body] [--tuning]

OLD_SRC / NEW_SRC are ``src`` folders (e.g. of a ``git clone`` at the previous release). Each
subprocess times ``fly_batch`` on 512 sim3 flights (15 s at 1 ms, gains uniform in [0.1, 5]^3,
seed 0; on eq. 6, or on the plant variant ``--dynamics`` names) after a warm call: 5 repeats,
median. Old and new alternate, so drifting load hits both. ``--new-set FIELD=VALUE`` (repeatable)
changes the new tree's scenario only, e.g. ``--new-set simulation.trig=angle-sum`` to run an
option of the new tree against the old tree's default; ``--set FIELD=VALUE`` changes both.
``--tuning`` flies them as the tuning does (x and y off: ``ScenarioObjective``'s rows).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

CHILD = """
import time, statistics, numpy as np
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, set_gains
import sys
sc = load_scenario("sim3")
for kv in sys.argv[3:]:  # --set / --new-set FIELD=VALUE (strings)
    sc = sc.replace(**{kv.split("=", 1)[0]: kv.split("=", 1)[1]})
if sys.argv[1] != "paper":  # a plant variant (a tree with adaptquad.simulate.driver_of)
    from adaptquad.simulate import driver_of
    sc = sc.replace(**{"plant.dynamics": sys.argv[1]})
    key = driver_of(sc)
else:
    key = "adaptive"
try:  # the parts-and-driver kernel (one compiled driver per controller)
    from adaptquad.kernels import kernel
    empty_outputs, fly_batch = kernel(key).empty_outputs, kernel(key).fly_batch
except ImportError:  # the single-file kernel before it
    from adaptquad.kernels.flight import empty_outputs, fly_batch
P = np.tile(build_params(sc), (512, 1))
if sys.argv[2] == "tuning":  # the tuning's rows: x, y off (adaptquad.objective)
    from adaptquad.kernels import names as K
    P[:, K.P_XY_ON] = 0.0
set_gains(P, ["lambda", "gamma1", "k_d"], np.random.default_rng(0).uniform(0.1, 5, (512, 3)))
S, R = empty_outputs(512, 0); fly_batch(P, 1e-3, 1, 15000, 1, S, R)
ts = []
for _ in range(5):
    S, R = empty_outputs(512, 0); t = time.perf_counter(); fly_batch(P, 1e-3, 1, 15000, 1, S, R)
    ts.append(time.perf_counter() - t)
print(statistics.median(ts))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--pairs", type=int, default=6)
    ap.add_argument("--dynamics", default="paper",
                    help='plant.dynamics of the flights (default "paper"; e.g. "rigid-body")')
    ap.add_argument("--new-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a scenario field for the new tree only (a string value)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a scenario field for both trees (a string value)")
    ap.add_argument("--tuning", action="store_true",
                    help="fly x and y off, as the tuning's flights")
    a = ap.parse_args(argv)
    times: dict[str, list[float]] = {"old": [], "new": []}
    for _ in range(a.pairs):
        for label, src in (("old", a.old), ("new", a.new)):
            env = {**os.environ, "PYTHONPATH": os.path.abspath(src)}
            extra = a.set + (a.new_set if label == "new" else [])
            mode = "tuning" if a.tuning else "simulate"
            out = subprocess.run([sys.executable, "-c", CHILD, a.dynamics, mode, *extra], env=env,
                                 check=True, capture_output=True, text=True, cwd="/").stdout
            times[label].append(float(out.split()[-1]))
    steps = 512 * 15000
    old, new = statistics.median(times["old"]), statistics.median(times["new"])
    print(f"old {old:.3f} s ({steps / old / 1e6:.2f} M flight-steps/s), new {new:.3f} s "
          f"({steps / new / 1e6:.2f} M flight-steps/s), new/old time {new / old:.3f}; "
          f"runs old {times['old']}, new {times['new']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
