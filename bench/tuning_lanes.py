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

Every row is flown (``ScenarioObjective(memory=False)``) so that each flight's length is known;
the rows the objective's memory answers without flying (the same gains and threshold as a
flight before in the run) are counted with their lane-time, and the blocks' makespan is given
for the flights left to fly too.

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


def _status_line(label: str, te: np.ndarray, st: np.ndarray) -> str:
    parts = [f"{int((st == c).sum())} {name}" for c, name in ((0, "full"), (6, "stopped"))]
    parts.append(f"{int(((st != 0) & (st != 6)).sum())} diverged")
    return f"{label}: {te.size} flights, lane-time {te.sum():.0f} s ({', '.join(parts)})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subregions", type=int, default=5, help="per axis (the paper: 5)")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)

    import adaptquad as aq
    from adaptquad.objective import ScenarioObjective, tuning_spec
    from adaptquad.tuning import run_tuning

    sc = aq.load_scenario("sim3", {"tuning.subregions": a.subregions})
    obj = ScenarioObjective(sc, memory=False)  # every row flown: each one's length is known
    calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    evaluate = obj.evaluate

    def logged(X, pbest=None):
        S = evaluate(X, pbest)
        calls.append((S.t_end.copy(), S.status_code.copy(), obj.memory_keys(X, pbest)))
        return S

    obj.evaluate = logged
    spec = dataclasses.replace(tuning_spec(sc), chunk_size=5)
    t0 = time.perf_counter()
    run_tuning(spec, obj)
    wall = time.perf_counter() - t0
    # the flights ScenarioObjective's memory leaves to fly: a row (gains and threshold) not
    # asked before in the run
    seen: set[bytes] = set()
    left = []
    for _, _, keys in calls:
        new = np.zeros(len(keys), dtype=bool)
        for i, k in enumerate(keys):
            if k not in seen:
                seen.add(k)
                new[i] = True
        left.append(new)
    te_all = np.concatenate([c[0] for c in calls])
    st_all = np.concatenate([c[1] for c in calls])
    kept = np.concatenate(left)
    n = te_all.size
    useful = float(te_all.sum())
    out = {"flights": n, "wall_s_chunk5_no_memory": wall,
           "useful_fraction_of_full": useful / (n * sc.simulation.duration_s),
           "asked_again": int(n - kept.sum()),
           "asked_again_lane_time_fraction": float(te_all[~kept].sum() / useful)}
    print(f"{n} flights in {wall:.1f} s (every row flown); useful lane-time {useful:.0f} s "
          f"({100 * out['useful_fraction_of_full']:.1f} % of {n} full flights)")
    print(_status_line("all", te_all, st_all))
    print(_status_line("asked again (the same gains and threshold as a flight before)",
                       te_all[~kept], st_all[~kept])
          + f": {100 * out['asked_again_lane_time_fraction']:.1f} % of the lane-time")
    print(_status_line("left to fly with ScenarioObjective's memory", te_all[kept], st_all[kept]))
    n_tasks = -(-spec.n_subregions // 5)
    per_task = spec.max_iter + 1
    idx = [calls[i * per_task:(i + 1) * per_task] for i in range(n_tasks)]
    masks = [left[i * per_task:(i + 1) * per_task] for i in range(n_tasks)]
    ideal = useful / (THREADS * W)
    ideal_left = float(te_all[kept].sum()) / (THREADS * W)
    for chunk in (5, 25, 125):
        merge = max(1, chunk // 5)
        blk = que = blk_left = 0.0
        for g in range(0, n_tasks, merge):
            for i in range(per_task):
                te = np.concatenate([t[i][0] for t in idx[g:g + merge]])
                m = np.concatenate([mk[i] for mk in masks[g:g + merge]])
                blk += _blocks(te)
                que += _queue(te)
                blk_left += _blocks(te[m])
        out[f"blocks_chunk{chunk}"] = blk / ideal
        out[f"queue_chunk{chunk}"] = que / ideal
        out[f"blocks_left_chunk{chunk}"] = blk_left / ideal_left
        out[f"makespan_left_over_all_chunk{chunk}"] = blk_left / blk
        print(f"chunk size {chunk:3d}: makespan / ideal {blk / ideal:.3f} with blocks of {W}, "
              f"{que / ideal:.3f} with the lanes' queue; the flights left to fly "
              f"{blk_left / ideal_left:.3f} of theirs, {blk_left / blk:.3f} of all flights' "
              f"makespan")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
