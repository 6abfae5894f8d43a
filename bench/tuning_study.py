"""Tuning methods at equal flight budget on a scenario (issue 10, item 7).

    python bench/tuning_study.py [--scenario sim3-uncertain] [--budget N] [--seeds 10]
                                 [--methods cmaes,de,spso,random,paper-pso]
                                 [--ablations no-adaptation,no-observer] [--validation M]
                                 [--validate-top N] [--set KEY=VALUE ...]
                                 [--out bench/tuning_study_results.json]

Each (method, seed) is one ``tune_robust`` run with ``tuning.seed = seed`` (the training
samples depend on the seed too), the best ``--validate-top`` candidates validated on
``--validation`` held-out samples (the same held-out samples for every run; both, and
``--budget``, default to the scenario's ``[tuning]``). The ablations
(adaptation off, observer off: ``adaptquad.robust.ablation``) are tuned with the first method
and the same budget. Reports per method the median and IQR over seeds of the best
training score at fractions of the budget and of the chosen gains' validated mean and CVaR95.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="sim3-uncertain")
    ap.add_argument("--budget", type=int, default=None, help="default: tuning.budget")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--methods", default="cmaes,de,spso,random,paper-pso")
    ap.add_argument("--validation", type=int, default=None,
                    help="default: tuning.validation_samples")
    ap.add_argument("--ablations", default="no-adaptation,no-observer",
                    help="also tune these (adaptquad.robust.ablation) with the first method")
    ap.add_argument("--validate-top", type=int, default=None,
                    help="default: tuning.validate_top")
    ap.add_argument("--seed-start", type=int, default=0, help="first seed (to extend a study)")
    ap.add_argument("--other-seeds", type=int, default=None,
                    help="seeds for the methods after the first (default: --seeds)")
    ap.add_argument("--ablation-seeds", type=int, default=None,
                    help="seeds for the ablations (default: --seeds)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario field for every run (repeatable), e.g. "
                         "--set tuning.samples=64; VALUE as in adaptquad's --set (TOML)")
    ap.add_argument("--out", default="bench/tuning_study_results.json")
    ap.add_argument("--merge", nargs="+", metavar="FILE",
                    help="do not run: combine these result files into --out and print the table")
    a = ap.parse_args(argv)
    if a.merge:
        return merge(a.merge, a.out)

    from adaptquad.cli import parse_sets
    from adaptquad.robust import ablation, describe, tune_robust
    from adaptquad.scenario import load_scenario

    base = load_scenario(a.scenario)
    overrides = parse_sets(a.set)
    if overrides:
        base = base.replace(**overrides)
    t0 = base.tuning
    a.budget = t0.budget if a.budget is None else a.budget
    a.validate_top = t0.validate_top if a.validate_top is None else a.validate_top
    a.validation = t0.validation_samples if a.validation is None else a.validation
    runs = []
    methods = a.methods.split(",")
    configs = [(m, "full") for m in methods]
    configs += [(methods[0], ab) for ab in a.ablations.split(",") if ab]
    def n_seeds(method, ab):
        if ab != "full":
            return a.ablation_seeds or a.seeds
        return a.seeds if method == methods[0] else (a.other_seeds or a.seeds)

    for method, ab in configs:
        for seed in range(a.seed_start, a.seed_start + n_seeds(method, ab)):
            sc = ablation(base, ab).replace(**{
                "tuning.method": method, "tuning.seed": seed, "tuning.budget": a.budget,
                "tuning.validate_top": a.validate_top,
                "tuning.validation_samples": a.validation})
            t0 = time.perf_counter()
            r = tune_robust(sc)
            wall = time.perf_counter() - t0
            ch = r["validation"]["chosen"]
            paper = next(c for c in r["validation"]["candidates"] if c["label"] == "paper row 1")
            runs.append({"method": method if ab == "full" else f"{method} {ab}",
                         "seed": seed, "wall_s": wall,
                         "flights": r["flights_used"], "history": r["history"],
                         "best_training": r["best_cost"], "chosen_gains": ch["gains"],
                         "validated_mean": ch["mean"], "validated_cvar95": ch["cvar95"],
                         "validated_success": ch["success_rate"], "diverged": ch["diverged"],
                         "paper_mean": paper["mean"], "paper_cvar95": paper["cvar95"],
                         "validated": [{"mean": c["mean"], "label": c["label"],
                                        "rescore_cost": c.get("rescore_cost")}
                                       for c in r["validation"]["candidates"]]})
            print(f"{runs[-1]['method']:>9} seed {seed}: {wall:6.1f} s, training "
                  f"{r['best_cost']:.4g}, validated mean {ch['mean']:.4g} CVaR95 "
                  f"{ch['cvar95']:.4g} success {100 * ch['success_rate']:.1f} % diverged "
                  f"{ch['diverged']} ({describe(ch['gains'])})", flush=True)
            with open(a.out, "w") as fh:  # partial results survive an interruption
                json.dump({"scenario": a.scenario, "budget": a.budget, "set": overrides,
                           "runs": runs}, fh,
                          indent=1)
    table = summarise(runs, a.budget)
    out = {"scenario": a.scenario, "budget": a.budget, "seeds": a.seeds, "set": overrides,
           "validation_samples": a.validation, "table": table, "runs": runs}
    with open(a.out, "w") as fh:
        json.dump(out, fh, indent=1)
    print(markdown(table))
    return 0


def summarise(runs: list, budget: int) -> dict:
    """Per method: median and IQR over seeds of the training best at budget fractions and of
    the validated scores; divergences; spread of the validated mean (max - min) / median."""
    table = {}
    for method in dict.fromkeys(r["method"] for r in runs):
        rs = [r for r in runs if r["method"] == method]

        def q(key, rs=rs):
            v = np.array([r[key] for r in rs])
            return [float(np.median(v)), float(np.percentile(v, 25)), float(np.percentile(v, 75))]

        at = {}
        for frac in (0.1, 0.25, 0.5, 1.0):
            vals = []
            for r in rs:
                f = np.array(r["history"]["flights"])
                b = np.array(r["history"]["best_cost"])
                k = np.searchsorted(f, frac * budget, side="right") - 1
                vals.append(float(b[k]) if k >= 0 else float("nan"))
            at[str(frac)] = [float(np.median(vals)), float(np.percentile(vals, 25)),
                             float(np.percentile(vals, 75))]
        table[method] = {"n": len(rs), "training_at_budget_fraction": at,
                         "validated_mean": q("validated_mean"),
                         "validated_cvar95": q("validated_cvar95"),
                         "validated_success": q("validated_success"), "wall_s": q("wall_s"),
                         "diverged_total": int(sum(r["diverged"] for r in rs)),
                         "spread_validated_mean": float(
                             (max(r["validated_mean"] for r in rs)
                              - min(r["validated_mean"] for r in rs))
                             / np.median([r["validated_mean"] for r in rs]))}
    return table


def markdown(table: dict) -> str:
    """The study as a markdown table."""
    lines = ["| method | seeds | validated mean J: median [IQR] | spread over seeds | CVaR95 "
             "median | success median | diverged (all runs) | training best at 10 % / 50 % / "
             "100 % of the budget (median) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m, t in table.items():
        vm = t["validated_mean"]
        tr = t["training_at_budget_fraction"]
        lines.append(f"| {m} | {t['n']} | {vm[0]:.4f} [{vm[1]:.4f}, {vm[2]:.4f}] | "
                     f"{100 * t['spread_validated_mean']:.1f} % | "
                     f"{t['validated_cvar95'][0]:.3f} | {100 * t['validated_success'][0]:.1f} % | "
                     f"{t['diverged_total']} | {tr['0.1'][0]:.4f} / {tr['0.5'][0]:.4f} / "
                     f"{tr['1.0'][0]:.4f} |")
    return "\n".join(lines)


def merge(files: list, out: str) -> int:
    """Combine the runs of several result files (later files add runs) and print the table."""
    runs, budget = [], None
    for f in files:
        with open(f) as fh:
            d = json.load(fh)
        budget = d["budget"] if budget is None else budget
        if d["budget"] != budget:
            raise SystemExit(f"{f}: budget {d['budget']} differs from {budget}")
        runs += d["runs"]
    table = summarise(runs, budget)
    with open(out, "w") as fh:
        json.dump({"budget": budget, "table": table, "runs": runs}, fh, indent=1)
    print(markdown(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
