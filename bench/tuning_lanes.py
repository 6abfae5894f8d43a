"""Where the paper's tuning spends its lanes: flights' lengths and what blocks make of them.

    python bench/tuning_lanes.py [--subregions 5] [--json out.json]

Runs ``adaptquad tune sim3``'s search (the paper's subregion PSO, 101,000 flights with early
termination) in this process with the objective wrapped to keep every flight's end time, and
reports, from those lengths alone (a model of the schedule, not a timing):

- the useful lane-time: the flights' own lengths (a stopped or diverged flight ends early);
- the makespan of the blocks of W lanes the kernel flew before its lanes took the next flight
  (each block as long as its longest flight; blocks handed to 2 threads in order, the next one
  to the thread that is free first), per kernel call (one call per swarm evaluation of a task
  of ``chunk_size`` subregions, 8 flights per subregion);
- the makespan with a queue of flights for the lanes (a lane takes the next flight of the call
  at the next multiple of 16 steps after its flight ended; 2 threads' lanes share the queue:
  tried in c6097b2 and reverted, bench/README.md, "The paper's tuning: lanes and chunks").

Each as a ratio to the ideal (useful lane-time / the 2 threads' 16 lanes), for chunk sizes 5
(the old default), 25 (``"auto"`` in one process) and 125 (a task's calls merged 5 or 25 at a
time from the chunk-size-5 run: the same flights, other groupings). The PSO's decisions do not
depend on the chunk size, so one run gives all of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import json
import math
import time

import numpy as np

W = 8
THREADS = 2
REFILL_S = 0.016  # 16 steps of 1 ms


def _blocks(tends: np.ndarray) -> float:
    """Blocks of W in order, each as long as its longest flight, greedily on the threads."""
    th = [0.0] * THREADS
    for i in range(0, tends.size, W):
        j = th.index(min(th))
        th[j] += float(tends[i:i + W].max())
    return max(th)


def _queue(tends: np.ndarray) -> float:
    """THREADS x W lanes taking the flights in order, each at the refill step after it is free."""
    h = [(0.0, th, ln) for th in range(THREADS) for ln in range(W)]
    heapq.heapify(h)
    end = [0.0] * THREADS
    i = 0
    while h:
        free, th, ln = heapq.heappop(h)
        end[th] = max(end[th], free)
        if i < tends.size:
            start = math.ceil(free / REFILL_S - 1e-9) * REFILL_S
            heapq.heappush(h, (start + float(tends[i]), th, ln))
            i += 1
    return max(end)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subregions", type=int, default=5, help="per axis (the paper: 5)")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)

    import adaptquad as aq
    from adaptquad.objective import ScenarioObjective, tuning_spec
    from adaptquad.tuning import run_tuning

    sc = aq.load_scenario("sim3", {"tuning.subregions": a.subregions})
    obj = ScenarioObjective(sc)
    calls: list[np.ndarray] = []
    evaluate = obj.evaluate

    def logged(X, pbest=None):
        S = evaluate(X, pbest)
        calls.append(S.t_end.copy())
        return S

    obj.evaluate = logged
    spec = dataclasses.replace(tuning_spec(sc), chunk_size=5)
    t0 = time.perf_counter()
    run_tuning(spec, obj)
    wall = time.perf_counter() - t0
    n_tasks = -(-spec.n_subregions // 5)
    per_task = spec.max_iter + 1
    tasks = [calls[i * per_task:(i + 1) * per_task] for i in range(n_tasks)]
    useful = float(sum(c.sum() for c in calls))
    n = sum(c.size for c in calls)
    ideal = useful / (THREADS * W)
    out = {"flights": n, "wall_s_chunk5": wall,
           "useful_fraction_of_full": useful / (n * sc.simulation.duration_s)}
    print(f"{n} flights in {wall:.1f} s; useful lane-time {useful:.0f} s "
          f"({100 * out['useful_fraction_of_full']:.1f} % of {n} full flights)")
    for chunk in (5, 25, 125):
        merge = max(1, chunk // 5)
        blk = que = 0.0
        for g in range(0, n_tasks, merge):
            group = tasks[g:g + merge]
            for i in range(per_task):
                te = np.concatenate([t[i] for t in group])
                blk += _blocks(te)
                que += _queue(te)
        out[f"blocks_chunk{chunk}"] = blk / ideal
        out[f"queue_chunk{chunk}"] = que / ideal
        print(f"chunk size {chunk:3d}: makespan / ideal {blk / ideal:.3f} with blocks of {W}, "
              f"{que / ideal:.3f} with the lanes' queue")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
