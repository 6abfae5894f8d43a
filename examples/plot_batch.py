"""
A batch of flights: J against the gains
=======================================

Many flights of ``sim3`` in one call of the compiled kernel: one parameter row per flight
(``aq.build_params``), gains written into the rows (``aq.set_gains``), then
``aq.simulate_batch``, which returns a ``Summary`` of arrays over the flights. We sweep Lambda
on a grid and draw (Lambda, K_D) at random, the other gains at the paper's Table 2 row 1, and
plot the paper's index J = SIVCL + SST + SLRS (eq. 31), the quantity its PSO minimises.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

import adaptquad as aq

QUICK = os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"  # tests and docs: fewer flights
n_grid, n_random = (16, 32) if QUICK else (96, 400)

sc = aq.load_scenario("sim3")
row = aq.build_params(sc)  # the kernel's parameter row of the scenario

lam = np.geomspace(0.01, 500.0, n_grid)  # Lambda [1/s], log-spaced grid
P = np.tile(row, (n_grid, 1))
aq.set_gains(P, ["lambda"], lam[:, None])  # one column per gain name, one row per flight
grid = aq.simulate_batch(P, sc)

rng = np.random.default_rng(0)
X = 10.0 ** rng.uniform(-2, np.log10(500.0), (n_random, 2))  # log-uniform Lambda, K_D
P = np.tile(row, (n_random, 1))
aq.set_gains(P, ["lambda", "k_d"], X)
rand = aq.simulate_batch(P, sc)

# %%
# The Summary's fields: ``cost`` (J of eq. 31, with the divergence penalty of a diverged
# flight), ``status`` ("ok", "diverged", ...), ``t_end`` (s, when the flight ended) and
# ``final_state`` (the 12 states at the end: z [m] is column 2). Below Lambda ~ 2 1/s, J is
# nearly flat: SLRS (the rotor-speed integral, ~3.06e6) dominates it; above, the commands leave
# the rotor limits (SIVCL) and J grows by orders of magnitude.
best = int(np.argmin(grid.cost))
print(f"grid: best Lambda = {lam[best]:.4g} 1/s, J = {grid.cost[best]:.6g}, "
      f"final z = {grid.final_state[best, 2]:.4f} m, flew {grid.t_end[best]:g} s")
div = np.array(rand.status) != "ok"
print(f"random: {div.sum()} of {len(rand)} flights diverged; best J = {rand.cost.min():.6g}")
print(f"RESULT n={len(grid) + len(rand)} best_lambda={lam[best]:.6g} best_j={grid.cost[best]:.6g}")

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
ax1.loglog(lam, grid.cost, "o-", ms=3)
ax1.axvline(0.8193, color="k", ls="--", lw=0.8, label="Table 2 row 1")
ax1.set(xlabel="Lambda [1/s]", ylabel="J (eq. 31)", title="grid over Lambda")
ax1.legend()
sca = ax2.scatter(X[~div, 0], X[~div, 1], c=np.log10(rand.cost[~div]), s=12, cmap="viridis")
ax2.scatter(X[div, 0], X[div, 1], marker="x", color="r", s=16, label="diverged")
ax2.set(xscale="log", yscale="log", xlabel="Lambda [1/s]", ylabel="K_D", title="random gains")
ax2.legend(loc="lower left")
fig.colorbar(sca, ax=ax2, label="log10 J")
plt.show()
