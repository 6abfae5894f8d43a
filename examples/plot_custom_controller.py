"""
Adding a controller of your own
===============================

The route of docs/controllers.md ("Adding a controller"): one module, ``my_controller.py``
beside this script (a PD on the nominal model: its fields declared with ``controller_layout``,
its law as njit functions), and one registration, ``controllers.register``. ``kernel(NAME)``
then writes a driver for it, which numba compiles on first use (tens of seconds, once: cached
on disk). The scenario's ``[controller] kind`` knows the built-in kinds only, so the rows are
built here and flown by the driver directly: ``sim3`` (section 4.3), beside the adaptive
controller of eqs. 14-24.
"""

import os

import matplotlib.pyplot as plt
import my_controller as C  # the module beside this script
import numpy as np

import adaptquad as aq
from adaptquad.kernels import controllers, kernel, layout
from adaptquad.kernels import names as K

# %%
# The module:
#
# .. literalinclude:: ../../examples/my_controller.py
QUICK = os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"  # tests and docs: a shorter flight
controllers.register(C.NAME, C)
kern = kernel(C.NAME)  # compiled on first use, then loaded from the cache
sc = aq.load_scenario("sim3", {"observer.compensate": False,  # no composite control (eq. 54)
                               "simulation.duration_s": 6.0 if QUICK else 15.0})
w = np.array([2.0, 4.0, 8.0])  # closed-loop double pole at -w [rad/s] on every output
P = np.zeros((w.size, C.N_P))
P[:, :layout.N_P_COMMON] = aq.build_params(sc)[:layout.N_P_COMMON]  # plant, reference, ...
C.fill(P, sc)
aq.set_gains(P, ["kp", "kd"], np.c_[w ** 2, 2 * w], kind=C.NAME)  # set_gains knows its GAINS
sim, every = sc.simulation, 10  # record every 10th control sample
S, R = kern.empty_outputs(w.size, sim.n_steps // sim.ratio // every)
kern.fly_batch(P, sim.dt_s, sim.ratio, sim.n_steps, every, S, R)
summary = aq.Summary(S)  # the kernel's summary rows, as aq.simulate_batch returns them
adaptive = aq.simulate(sc)  # the paper's controller with Table 2 row 1 gains
for wi, st, j, z in zip(w, summary.status, summary.cost, summary.final_state[:, 2], strict=True):
    print(f"PD, poles at -{wi:g} rad/s: {st}, J = {j:.6g} (eq. 31), final z = {z:.4f} m")
z = adaptive.outputs[-1, 0]
print(f"adaptive: {adaptive.status}, J = {adaptive.cost:.6g}, final z = {z:.4f} m")
print(f"RESULT statuses={','.join(summary.status)} final_z={summary.final_state[-1, 2]:.6f}")

# %%
# The PD knows only the nominal model (20 % light) and nothing of the disturbance of eq. 44:
# z keeps an offset and a ripple; the adaptive law (eq. 23, here without the observer's
# compensation) removes the offset and shrinks the ripple.
fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
for i, (ax, scale) in enumerate(zip(axes, (1.0, 180 / np.pi), strict=True)):  # z, phi [deg]
    for k, wi in enumerate(w):
        ax.plot(R[k, :, K.R_T], R[k, :, K.R_Y + 2 + i] * scale, label=f"PD, -{wi:g} rad/s")
    ax.plot(adaptive.t, adaptive.outputs[:, i] * scale, "k", label="adaptive")
    ax.set(xlabel="t [s]", ylabel=("z [m]", "phi [deg]")[i])
axes[0].legend(loc="lower right")
plt.show()
