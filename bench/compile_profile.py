"""Where a cold compilation of one controller's driver spends its time.

    python bench/compile_profile.py [--kind adaptive] [--src OTHER/src] [--top 20]
    python bench/compile_profile.py --report-drivers [--runs 3] [--src OTHER/src]

Compiles the driver in a new process with empty kernel and numba caches (temporary folders), and
prints the wall time of the first ``simulate("sim1")`` (compilation and a 0.1 s flight) and,
from numba's compile events,
each function's compile time exclusive of the functions it compiled in turn, with the number of
compilations (one per argument-type signature: a count above 1 for a helper means it was
specialised on literal arguments).

With ``--report-drivers``: the wall time of compiling the reproduction's drivers
(``report.REPORT_CONTROLLERS``) side by side in two worker processes
(``kernels.compile_drivers``), as a cold ``adaptquad reproduce`` does, each run in a new
process with empty caches; ``--runs`` of them and their median.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import collections, sys, time
from numba.core import event as ev
stack, excl, cnt = [], collections.defaultdict(float), collections.Counter()

class Timer(ev.Listener):
    def on_start(self, e):
        f = e.data["dispatcher"].py_func
        stack.append([f"{f.__module__.split('.')[-1]}.{f.__qualname__}", time.perf_counter(), 0.0])

    def on_end(self, e):
        name, t0, child = stack.pop()
        dt = time.perf_counter() - t0
        excl[name] += dt - child
        cnt[name] += 1
        if stack:
            stack[-1][2] += dt

ev.register("numba:compile", Timer())
t0 = time.perf_counter()
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate
kind = sys.argv[1]
sc = load_scenario("sim1").replace(**{"simulation.duration_s": 0.1})
if kind != "adaptive":  # (a tree before the baselines has no controller.kind)
    sc = sc.replace(**{"controller.kind": kind, "observer.compensate": False})  # eq. 54
simulate(sc)
print(f"cold first simulate ({kind}): {time.perf_counter() - t0:.1f} s")
print(f"compile events: {sum(excl.values()):.1f} s in {sum(cnt.values())} compilations")
for k, v in sorted(excl.items(), key=lambda kv: -kv[1])[:int(sys.argv[2])]:
    print(f"{v:7.2f} s {cnt[k]:3d}x  {k}")
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="adaptive", help="controller kind (default adaptive)")
    ap.add_argument("--top", type=int, default=20, help="functions listed (default 20)")
    ap.add_argument("--src", help="another source tree's src folder (e.g. the previous release)")
    ap.add_argument("--report-drivers", action="store_true",
                    help="time compile_drivers(REPORT_CONTROLLERS, workers=2) instead")
    ap.add_argument("--runs", type=int, default=3, help="runs of --report-drivers (default 3)")
    a = ap.parse_args(argv)
    if not a.report_drivers:
        with _cold_env(a.src) as env:
            return subprocess.call([sys.executable, "-c", CHILD, a.kind, str(a.top)], env=env)
    walls = []
    for _ in range(a.runs):
        with _cold_env(a.src) as env:
            out = subprocess.run([sys.executable, "-c", DRIVERS], env=env, check=True,
                                 capture_output=True, text=True).stdout.strip().splitlines()[-1]
        print(out)
        walls.append(float(out.split()[1]))
    print(f"median of {len(walls)}: {statistics.median(walls):.1f} s")
    return 0


DRIVERS = r"""
import time
t0 = time.perf_counter()
from adaptquad.report import REPORT_CONTROLLERS
from adaptquad.kernels import compile_drivers
took = compile_drivers(REPORT_CONTROLLERS, workers=2)
each = ", ".join(f"{k} {v:.1f} s" for k, v in took.items())
print("wall", f"{time.perf_counter() - t0:.1f}", "s;", each)
"""


@contextlib.contextmanager
def _cold_env(src):
    """The environment of a child with empty kernel and numba caches (and ``src`` first)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "ADAPTQUAD_KERNEL_DIR": os.path.join(tmp, "kernels"),
               "NUMBA_CACHE_DIR": os.path.join(tmp, "numba")}
        if src:
            env["PYTHONPATH"] = os.path.abspath(src)
        yield env


if __name__ == "__main__":
    sys.exit(main())
