"""
Monte-Carlo study: the paper's gains against stiffer ones
=========================================================

``sim3-uncertain`` draws the true plant for each flight (mass and inertias 0.7..1.3 x, thrust
coefficient 0.9..1.1 x), the initial attitude (+-15 deg) and the disturbance's amplitude and
phase (eq. 44). ``aq.montecarlo`` flies the scenario's gains (the paper's Table 2, row 1) and
a stiffer set on the same samples; ``aq.summarise`` gives the success rate (completed and all
four outputs settled) with its 95 % interval, and the mean and CVaR95 (mean of the worst 5 %)
of the well-posed tracking index J (docs/tuning.md).
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt

import adaptquad as aq
from adaptquad.montecarlo import write_study

QUICK = os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"  # tests and docs: fewer samples
n = 64 if QUICK else 2000
out = Path("example-output/montecarlo")

sc = aq.load_scenario("sim3-uncertain")
stiffer = {"lambda": 3.0, "k_d": 4.0}  # gamma1 keeps the scenario's 0.3193
study = aq.montecarlo(sc, n, gains={"stiffer": stiffer}, record=0)
summary = aq.summarise(study)  # per gain set: success rate, statistics of every metric
write_study(study, out, figures=False)  # samples.csv (one row per flight), summary.json

for label, g in summary["gain_sets"].items():
    j = g["metrics"]["j"]
    lo, hi = g["success_interval95"]
    print(f"{label:>9}: success {g['success_rate']:6.1%} [{lo:.1%}, {hi:.1%}], mean J "
          f"{j['mean']:.3f}, CVaR95 {j['cvar95']:.3f}, diverged {g['diverged']}, "
          f"worst sample {j['worst_sample']}")
    print(f"RESULT {label} success={g['success_rate']:.6f} mean_j={j['mean']:.6f}")

# %%
# The stiffer gains settle far more often and lower the mean J, but their tail is worse: a
# few flights diverge and CVaR95 rises. The ECDFs show where the two sets differ.
fig = aq.plots.plot_ecdf(study, fig=plt.figure(figsize=(10, 7), layout="constrained"))
aq.plots.save_figure(fig, out / "ecdf.png")

# %%
# Sample i is the same flight whatever n: replay the stiffer set's worst one, recorded.
worst = summary["gain_sets"]["stiffer"]["metrics"]["j"]["worst_sample"]
replay = aq.simulate(sc, stiffer, sample=worst)
print(f"sample {worst} replayed: {replay.status_message}")
aq.plots.plot_tracking(replay, fig=plt.figure(figsize=(10, 7), layout="constrained"))
plt.show()
