"""
First flight: the paper's Sim 3
===============================

One flight of the built-in scenario ``sim3`` (the paper's section 4.3): a step to z = 1 m from
a 10 deg attitude, initial estimates 20 % below the true mass and inertias, rotor speeds
limited to 0..279 rad/s and the disturbance of eq. 44 with the observer on (eqs. 45-49). The
adaptive controller (eqs. 14-24) flies it with the paper's tuned gains (Table 2, row 1). We
plot the tracking (the paper's Fig. 8) and the parameter estimates, and print settling times
and RMS errors.
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt

import adaptquad as aq

QUICK = os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"  # tests and docs: a shorter flight
out = Path("example-output/first-flight")
out.mkdir(parents=True, exist_ok=True)

sc = aq.load_scenario("sim3", {"simulation.duration_s": 10.0} if QUICK else None)
result = aq.simulate(sc)  # SimResult: t [s], states, estimates, rotor speeds [rad/s], ...
print(result.status_message)

# %%
# Metrics of the flight: settling time (eq. 29: the last sample outside the 0.01 m / 0.01 rad
# band) and RMS error per output q = [z, phi, theta, psi] (m for z, rad for the angles).
m = aq.flight_metrics(result)
for name, o in m["outputs"].items():
    unit = "m" if name == "z" else "rad"
    print(f"{name:>5}: settling {o['settling_time_s']:6.3f} s, "
          f"RMS error {o['rms_error']:.4f} {unit}, max {o['max_abs_error']:.4f} {unit}")
print(f"J = SIVCL + SST + SLRS = {m['cost']['j']:.6g} (eq. 31)")
print(f"RESULT status={result.status} settling_z={m['outputs']['z']['settling_time_s']} "
      f"duration={sc.simulation.duration_s}")

# %%
# The tracking (references dashed) and the estimates a_hat = [m, Ixx, Iyy, Izz] of eq. 23
# against the true values: with the paper's scalar Gamma1 the inertia estimates barely move
# (docs/paper-deviations.md, errata 18). The aq.plots functions draw into the figure they are
# given, here pyplot's (so that ``plt.show()`` and sphinx-gallery see it).
fig = aq.plots.plot_tracking(result, fig=plt.figure(figsize=(10, 7), layout="constrained"))
aq.plots.save_figure(fig, out / "tracking.png")
fig = aq.plots.plot_estimates(result, fig=plt.figure(figsize=(10, 7), layout="constrained"))
aq.plots.save_figure(fig, out / "estimates.png")
plt.show()
