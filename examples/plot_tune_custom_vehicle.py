"""
Tuning a vehicle of your own
============================

A vehicle file of our own (30 % heavier than the paper's Table 1, other inertias, faster
rotors), a scenario file that refers to it (``vehicle = "my-vehicle.toml"``: sim3-uncertain's
content otherwise), and the robust tuning of docs/tuning.md with ``aq.tune``: differential
evolution over the gains and five design choices, each candidate scored on uncertain flights,
the best validated on held-out ones beside the paper's gains (Table 2, row 1). The tuned gains
are exported as a TOML file of gains and flown again with ``aq.montecarlo``.
"""

import os
from importlib import resources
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
text = resources.files("adaptquad").joinpath("scenarios/sim3-uncertain.toml").read_text()
text = text.replace('name = "sim3-uncertain"', 'name = "my-quad"\nvehicle = "my-vehicle.toml"')
(out / "my-quad.toml").write_text(text)

small = {"tuning.budget": 600, "tuning.samples": 8, "tuning.rescore_top": 4,
         "tuning.rescore_samples": 16, "tuning.validation_samples": 64,
         "tuning.validate_top": 2, "simulation.duration_s": 6.0} if QUICK else {
    "tuning.budget": 12000, "tuning.samples": 32, "tuning.rescore_top": 16,
    "tuning.rescore_samples": 128, "tuning.validation_samples": 1000, "tuning.validate_top": 5}
sc = aq.load_scenario(out / "my-quad.toml", small)  # the file's [tuning], budgets overridden
res = aq.tune(sc, out / "tune", force=True)  # also writes out/tune/result.json
print(f"chosen ({res['chosen_label']}): {describe(res['best_gains'])}")
for c in res["validation"]["candidates"]:  # held-out flights; "scenario" = the paper's gains
    print(f"{c['label']:>12}: mean J {c['mean']:.3f}, CVaR95 {c['cvar95']:.3f}, "
          f"success {c['success_rate']:.1%}, diverged {c['diverged']}")

# design choices are coordinates in [0, 1] (docs/tuning.md), read as gains by montecarlo
lines = ["[gains]"] + [f'"{k}" = {v!r}' for k, v in res["best_gains"].items()]
(out / "tuned-gains.toml").write_text("\n".join(lines) + "\n")

# %%
# The exported file flown on the first samples of a study (the paper's gains as "scenario"),
# recorded: median and 5-95 % band of each output.
study = aq.montecarlo(sc, 8 if QUICK else 50, gains={"tuned": out / "tuned-gains.toml"},
                      record=50)
aq.plots.plot_envelopes(study, fig=plt.figure(figsize=(10, 7), layout="constrained"))
plt.show()
