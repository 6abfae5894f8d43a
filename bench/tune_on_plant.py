"""Tune on the plant you fly? (issue 12, item 4): sim3-uncertain tuned on the rigid body with
every effect of ``plant_effects.py``, against the default tuner's gains tuned on eq. 6.

    python bench/tune_on_plant.py [--out DIR] [--samples 1000]

1. ``adaptquad tune`` (the scenario's default: ``de``, 2 starts, 40,000 flights, validated on
   1,000 held-out samples) of ``sim3-uncertain`` on the rigid body with rotor lag 0.03 s, linear
   and rotor drag, 2 m/s wind, turbulence and ``figure8``'s sensors (``DIR/rigid-all.toml``,
   ``base = "sim3-uncertain"``); resumable in ``DIR/tune``.
2. A Monte-Carlo study (``--samples``, seed 1) on that plant and on eq. 6 of the scenario's own
   gains (Table 2 row 1), the gains the default tuner chose on eq. 6 (the best validated run of
   ``de, 2 starts`` in ``tuning_study_2026-12-24_40k.json``) and those of step 1, on the same
   samples.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

SCENARIO = """base = "sim3-uncertain"
name = "sim3-uncertain-rigid-all"
description = "sim3-uncertain on the rigid body with every effect of bench/plant_effects.py"

[plant]
dynamics = "rigid-body"
tau_m_s = 0.03
drag_linear_N_s_m = [0.1, 0.1, 0.2]
drag_rotor_N_s2_m = 1e-4
wind_m_s = [2.0, 0.0, 0.0]
turbulence_sigma_m_s = [0.4, 0.4, 0.2]
turbulence_airspeed_m_s = 2.0
sensor_position_noise_m = 0.005
sensor_velocity_noise_m_s = 0.02
sensor_angle_noise_rad = 0.005
sensor_rate_noise_rad_s = 0.01
sensor_delay_samples = 1
"""


def main(argv=None) -> int:
    import adaptquad as aq

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tune-on-plant")
    ap.add_argument("--samples", type=int, default=1000)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "rigid-all.toml").write_text(SCENARIO)
    rigid = aq.load_scenario(out / "rigid-all.toml")
    res = aq.tune(rigid, out / "tune")
    study = Path(__file__).with_name("tuning_study_2026-12-24_40k.json")
    runs = json.loads(study.read_text())["runs"]
    eq6 = min((r for r in runs if r["method"] == "de, 2 starts (default)"),
              key=lambda r: r["validated_mean"])["chosen_gains"]
    gains = {"tuned on eq. 6": eq6, "tuned on the rigid body": res["chosen_gains"]}
    print("tuned on the rigid body:", {k: round(v, 4) for k, v in res["chosen_gains"].items()})
    for plant, sc in (("rigid body, every effect", rigid),
                      ("eq. 6", aq.load_scenario("sim3-uncertain"))):
        st = aq.montecarlo(sc, a.samples, seed=1, record=0, gains=gains)
        for label, g in aq.summarise(st)["gain_sets"].items():
            m, lo, hi = g["metrics"]["j"], *g["success_interval95"]
            print(f"{plant:26s} {label:24s} success {100 * g['success_rate']:.1f} % "
                  f"[{100 * lo:.1f}, {100 * hi:.1f}]  J mean {m['mean']:.3f}  CVaR95 "
                  f"{m['cvar95']:.3f}  diverged {g['diverged']}  z settled "
                  f"{100 * g['settled_rate']['z']:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
