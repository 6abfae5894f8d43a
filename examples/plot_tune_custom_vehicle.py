"""
Tuning a vehicle of your own
============================

A vehicle file of our own (30 % heavier than the paper's Table 1, other inertias, faster
rotors), a scenario file that starts from ``sim3-uncertain`` (``base = ...``) and flies it,
and the robust tuning of docs/tuning.md with ``aq.tune``: differential evolution over the gains
and five design choices, each candidate scored on uncertain flights, the best validated on
held-out ones beside the paper's gains (Table 2, row 1). The tuned controller is exported as a
scenario file, ``tune/tuned.toml``, and flown again.
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt

import adaptquad as aq
from adaptquad.robust import describe  # gains and design choices as readable text

QUICK = os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"  # tests and docs: a tiny budget
out = Path("example-output/tune-custom-vehicle")
out.mkdir(parents=True, exist_ok=True)

# SI units (docs/scenario-schema.md, [vehicle]); fields not given keep Table 1's values
(out / "my-vehicle.toml").write_text("""name = "my-quad"
m = { value = 0.845, unit = "kg" }        # 30 % above Table 1's 0.650 kg
Ixx = { value = 9.0e-3, unit = "kg m^2" }
Iyy = { value = 1.0e-2, unit = "kg m^2" }
Izz = { value = 1.6e-2, unit = "kg m^2" }
w_max = { value = 330.0, unit = "rad/s" }  # hover needs 257 rad/s at this mass
""")
(out / "my-quad.toml").write_text('base = "sim3-uncertain"\nname = "my-quad"\n'
                                  'vehicle = "my-vehicle.toml"\n')

small = {"tuning.budget": 600, "tuning.samples": 8, "tuning.rescore_top": 4,
         "tuning.rescore_samples": 16, "tuning.validation_samples": 64,
         "tuning.validate_top": 2, "simulation.duration_s": 6.0} if QUICK else {
    "tuning.budget": 12000, "tuning.samples": 32, "tuning.rescore_top": 16,
    "tuning.rescore_samples": 128, "tuning.validation_samples": 1000, "tuning.validate_top": 5}
sc = aq.load_scenario(out / "my-quad.toml", small)  # sim3-uncertain's [tuning], smaller
res = aq.tune(sc, out / "tune", force=True)  # writes tune/result.json and tune/tuned.toml
print(f"chosen ({res['chosen_label']}): {describe(res['best_gains'])}")
for c in res["validation"]["candidates"]:  # held-out flights; "scenario" = the paper's gains
    print(f"{c['label']:>12}: mean J {c['mean']:.3f}, CVaR95 {c['cvar95']:.3f}, "
          f"success {c['success_rate']:.1%}, diverged {c['diverged']}")

# %%
# The exported scenario (``adaptquad simulate tune/tuned.toml`` flies it too) beside the
# paper's gains, on the nominal vehicle: the outputs against their references.
tuned = aq.load_scenario(out / "tune" / "tuned.toml")
fig = aq.plots.plot_outputs_overlay([("paper (Table 2, row 1)", aq.simulate(sc)),
                                     ("tuned", aq.simulate(tuned))],
                                    fig=plt.figure(figsize=(10, 7), layout="constrained"))
plt.show()
