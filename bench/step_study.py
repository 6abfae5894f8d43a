"""Step-size convergence study for tuning (issue 6): halve the integration step and the control
period together until the tuned gains, the best cost and the ranking of a swarm stop changing.

    python bench/step_study.py [--json out.json]

For each step h (control period = h): (1) J of a fixed random swarm (gains from the paper's
box and from a small stable box) against the finest step: relative error and Kendall tau of the
ranking; (2) a small seeded subregion tuning run: tuned gains and best cost, re-flown at 1 ms.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.stats import kendalltau

from adaptquad.objective import ScenarioObjective, tuning_spec
from adaptquad.scenario import load_scenario
from adaptquad.tuning import run_tuning

STEPS = (0.25e-3, 0.5e-3, 1e-3, 2e-3, 2.5e-3, 5e-3)


def at_step(sc, h):
    """The scenario with integration step and control period h (tuning flights keep the
    scenario's control period)."""
    return sc.replace(**{"simulation.dt_s": h, "simulation.control_period_s": h,
                         "tuning.dt_s": h})


def swarm_study(sc, X, steps):
    costs = {}
    status = {}
    for h in steps:
        obj = ScenarioObjective(at_step(sc, h), early_stop=False)
        s = obj.evaluate(X)
        costs[h] = s.cost.copy()
        status[h] = s.status_code.copy()
    ref = costs[steps[0]]
    out = []
    for h in steps:
        ok = (status[h] == 0) & (status[steps[0]] == 0)
        rel = np.abs(costs[h][ok] - ref[ok]) / np.abs(ref[ok])
        tau = kendalltau(costs[h], ref).statistic
        same_best = int(np.argmin(costs[h])) == int(np.argmin(ref))
        out.append({"dt_s": h, "max_rel_J_diff_ok_flights": float(rel.max()) if rel.size else None,
                    "median_rel_J_diff": float(np.median(rel)) if rel.size else None,
                    "kendall_tau_vs_finest": float(tau), "same_best_particle": same_best,
                    "diverged": int(np.sum(status[h] != 0)),
                    "status_changed_vs_finest": int(np.sum(status[h] != status[steps[0]]))})
    return out


def tuning_study(sc, steps):
    out = []
    for h in steps:
        s = at_step(sc, h)
        t0 = time.perf_counter()
        res = run_tuning(tuning_spec(s), ScenarioObjective(s))
        el = time.perf_counter() - t0
        x = np.array([res.best_position])
        j1ms = float(ScenarioObjective(at_step(sc, 1e-3), early_stop=False)(x)[0])
        out.append({"dt_s": h, "best_gains": res.best_gains, "best_cost_at_dt": res.best_cost,
                    "best_cost_reflown_1ms": j1ms, "wall_s": el})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", default=None)
    ap.add_argument("--flights", type=int, default=256)
    args = ap.parse_args()
    sc = load_scenario("sim3")
    rng = np.random.default_rng(0)
    result = {}
    for name, (lo, hi) in {"paper box [0,500]^3": (0, 500), "box [0,10]^3": (0, 10),
                           "stable box [0.1,5]^3": (0.1, 5)}.items():
        X = rng.uniform(lo, hi, (args.flights, 3))
        result[name] = swarm_study(sc, X, STEPS)
    small = sc.replace(**{"tuning.subregions": 2, "tuning.particles": 8, "tuning.iterations": 20,
                          "tuning.upper": [10.0, 10.0, 10.0]})
    result["tuning k=2, 8 particles, 20 iterations, box [0,10]^3"] = tuning_study(
        small, (0.5e-3, 1e-3, 2e-3, 2.5e-3))
    from adaptquad.report import normalised_refs

    norm = sc.replace(**{"cost.normalise": True, **normalised_refs(sc), "tuning.subregions": 2,
                         "tuning.particles": 8, "tuning.iterations": 30})
    result["tuning normalised index, k=2, 8 particles, 30 iterations, box [0,500]^3"] = (
        tuning_study(norm, (0.5e-3, 1e-3, 2e-3)))
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
