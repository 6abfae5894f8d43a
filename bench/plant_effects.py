"""Which plant effect breaks the paper's adaptive controller first (issue 12, item 4).

    python bench/plant_effects.py [--samples 1000] [--json OUT.json]

1. sim3 (Table 2 row-1 gains) and figure8 (its own gains), one flight each, flown on eq. 6, on
   the rigid body, and on the rigid body with each effect on its own and then all together:
   status, J (the scenario's index), settling of z, largest roll / pitch and, for figure8, the
   RMS position error after the first lap.
2. The rotor lag alone, swept: the largest time constant at which sim3 with the row-1 gains
   still completes, and the share of 512 sim3 flights with gains log-uniform in
   [0.1, 5]^3 (seed 0) that complete, at each time constant.
3. A Monte-Carlo study of ``sim3-uncertain`` (``--samples``, seed of the scenario), the row-1
   gains, on eq. 6 and on the rigid body with all effects: the success rate and the mean J.
4. A Monte-Carlo study of ``figure8`` (``--samples``, seed 0) with the uncertainty of
   ``sim3-uncertain``'s plant (m, Ixx, Iyy, Izz x uniform(0.7, 1.3), b x uniform(0.9, 1.1)) and
   the initial attitude uniform in +-5 deg: how many flights diverge, and the RMS position error
   of the completed ones after the first lap (recorded flights).

Parts 1 and 3 also fly the **tuned gains**: the chosen point of the best validated run of the
default method (``de``, 2 starts) in ``bench/tuning_study_2026-12-24_40k.json`` (the tuning
study of 2026-12-24 at the then default budget of 40,000 flights, seed 0, the same gains as in
the study of 2026-12-22; tuned on ``sim3-uncertain``
on eq. 6: Lambda, Gamma1, K_D and the five design choices, the observer on or off among them;
docs/tuning.md), on the same plants, written into
the scenarios by ``adaptquad.api.gain_overrides``. (Until 2026-12-22 they were those of
``bench/tuning_study_2026-12-15.json``, before the observer was in the search.)

``--only figure8`` runs part 4 alone.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

SENSORS = {"plant.sensor_position_noise_m": 0.005, "plant.sensor_velocity_noise_m_s": 0.02,
           "plant.sensor_angle_noise_rad": 0.005, "plant.sensor_rate_noise_rad_s": 0.01}
EFFECTS = {
    "rotor lag 0.03 s": {"plant.tau_m_s": 0.03},
    "linear drag [0.1, 0.1, 0.2] N s/m": {"plant.drag_linear_N_s_m": [0.1, 0.1, 0.2]},
    "rotor drag 1e-4 N s^2/m": {"plant.drag_rotor_N_s2_m": 1e-4},
    "wind 2 m/s (through the linear drag)": {"plant.drag_linear_N_s_m": [0.1, 0.1, 0.2],
                                             "plant.wind_m_s": [2.0, 0.0, 0.0]},
    "turbulence sigma [0.4, 0.4, 0.2] m/s (V = 2 m/s, through the linear drag)": {
        "plant.drag_linear_N_s_m": [0.1, 0.1, 0.2], "plant.turbulence_sigma_m_s": [0.4, 0.4, 0.2],
        "plant.turbulence_airspeed_m_s": 2.0},
    "sensors: noise, one control period late": dict(SENSORS, **{"plant.sensor_delay_samples": 1}),
}
CLEAN = {"plant.tau_m_s": 0.0, "plant.drag_linear_N_s_m": [0.0, 0.0, 0.0],
         "plant.drag_rotor_N_s2_m": 0.0, "plant.wind_m_s": [0.0, 0.0, 0.0],
         "plant.turbulence_sigma_m_s": [0.0, 0.0, 0.0], "plant.turbulence_airspeed_m_s": 0.0,
         **{k: 0.0 for k in SENSORS}, "plant.sensor_delay_samples": 0}


def _configs(sc):
    rigid = {"plant.dynamics": "rigid-body"}
    everything = dict(rigid)
    for v in EFFECTS.values():
        everything.update(v)
    everything["plant.drag_rotor_N_s2_m"] = 1e-4
    everything["plant.wind_m_s"] = [2.0, 0.0, 0.0]
    out = {"eq. 6 (paper)": sc.replace(**{"plant.dynamics": "paper", **CLEAN}),
           "rigid body": sc.replace(**rigid, **CLEAN)}
    for label, v in EFFECTS.items():
        out[f"rigid body + {label}"] = out["rigid body"].replace(**v)
    out["rigid body, all effects"] = sc.replace(**everything)
    return out


def tuned_gains() -> tuple[str, dict]:
    """(label, scenario overrides) of the tuned gains (see the module's docstring)."""
    from pathlib import Path

    from adaptquad.api import gain_overrides
    from adaptquad.scenario import load_scenario

    study = Path(__file__).with_name("tuning_study_2026-12-24_40k.json")
    runs = json.loads(study.read_text())["runs"]
    best = min((r for r in runs if r["method"] == "de, 2 starts (default)"),
               key=lambda r: r["validated_mean"])
    over = gain_overrides(load_scenario("sim3-uncertain"), best["chosen_gains"])
    return f"tuned (de, 2 starts, seed {best['seed']})", over


def _flight(sc) -> dict:
    from adaptquad.performance import flight_metrics
    from adaptquad.simulate import simulate

    r = simulate(sc)
    m = flight_metrics(r)
    row = {"status": r.status_message, "J": round(r.cost, 4),
           "settle_z_s": m["outputs"]["z"]["settling_time_s"],
           "max_tilt_deg": round(math.degrees(float(np.max(np.abs(r.states[:, 3:5])))), 2)}
    if r.position_reference is not None:
        err = np.linalg.norm(r.states[:, :3] - r.position_reference, axis=1)
        lap = r.t > sc.trajectory.period_s
        row["rms_position_m"] = (round(float(np.sqrt(np.mean(err[lap] ** 2))), 4)
                                 if lap.any() else None)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--json", default=None)
    ap.add_argument("--only", choices=["figure8"], default=None)
    a = ap.parse_args(argv)
    res: dict = {"flights": {}, "lag_sweep": [], "montecarlo": {}}
    if a.only != "figure8":
        _parts_1_to_3(a.samples, res)
    res["figure8_montecarlo"] = _figure8_mc(a.samples)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=1, default=str)
    return 0


def _parts_1_to_3(samples: int, res: dict) -> None:
    import importlib
    mc = importlib.import_module("adaptquad.montecarlo")  # the module, not the API function
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import build_params, set_gains, simulate, simulate_batch

    tlabel, tuned = tuned_gains()
    res["tuned_gains"] = {"label": tlabel, "overrides": tuned}
    print(f"tuned gains: {tlabel}: {tuned}")
    for gl, over in (("", {}), (f" ({tlabel})", tuned)):
        for name in ("sim3", "figure8"):
            base = load_scenario(name).replace(**over) if over else load_scenario(name)
            for label, sc in _configs(base).items():
                res["flights"][f"{name}{gl}: {label}"] = row = _flight(sc)
                print(f"{name + gl:28s} {label:45s} {row}")
    sim3 = load_scenario("sim3").replace(**{"plant.dynamics": "rigid-body"})
    rng = np.random.default_rng(0)
    gains = np.exp(rng.uniform(math.log(0.1), math.log(5.0), (512, 3)))
    for tau in (0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12):
        sc = sim3.replace(**{"plant.tau_m_s": tau})
        P = np.tile(build_params(sc), (512, 1))
        set_gains(P, ["lambda", "gamma1", "k_d"], gains)
        ok = float(np.mean(np.array(simulate_batch(P, sc).status) == "ok"))
        row1 = simulate(sc).status_message
        res["lag_sweep"].append({"tau_m_s": tau, "row1": row1, "random_gains_completed": ok})
        print(f"tau_m {tau:5.3f} s: row-1 gains {row1}; random gains completed {ok:.1%}")
    unc = load_scenario("sim3-uncertain")
    everything = {"plant.dynamics": "rigid-body", "plant.tau_m_s": 0.03,
                  "plant.drag_linear_N_s_m": [0.1, 0.1, 0.2], "plant.drag_rotor_N_s2_m": 1e-4,
                  "plant.wind_m_s": [2.0, 0.0, 0.0], "plant.turbulence_sigma_m_s": [0.4, 0.4, 0.2],
                  **SENSORS, "plant.sensor_delay_samples": 1}
    for label, sets in (("eq. 6", {}), ("rigid body, all effects", everything),
                        (f"eq. 6, {tlabel}", tuned),
                        (f"rigid body, all effects, {tlabel}", {**everything, **tuned})):
        g = mc.summarise(mc.run_study(unc.replace(**sets), samples))["gain_sets"]
        e = next(iter(g.values()))
        res["montecarlo"][label] = row = {
            "success_rate": e["success_rate"], "diverged": e["diverged"],
            "settled_rate": e["settled_rate"], "j_mean": e["metrics"]["j"]["mean"]}
        print(f"sim3-uncertain, {samples} samples, {label}: {row}")


def _figure8_mc(n: int) -> dict:
    from adaptquad.kernels import names as K
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import simulate, simulate_batch
    from adaptquad.uncertainty import sample_rows

    sc = load_scenario("figure8").replace(**{
        "uncertainty.m": "uniform(0.7, 1.3)", "uncertainty.Ixx": "uniform(0.7, 1.3)",
        "uncertainty.Iyy": "uniform(0.7, 1.3)", "uncertainty.Izz": "uniform(0.7, 1.3)",
        "uncertainty.b": "uniform(0.9, 1.1)", "uncertainty.roll_deg": "uniform(-5.0, 5.0)",
        "uncertainty.pitch_deg": "uniform(-5.0, 5.0)", "uncertainty.yaw_deg": "uniform(-5.0, 5.0)",
        "uncertainty.seed": 0})
    P, _ = sample_rows(sc, np.arange(n), 0)
    S = simulate_batch(P, sc)
    ok = np.array(S.status) == "ok"
    rms = []
    for i in np.flatnonzero(ok)[:50]:  # recorded flights of the first 50 completed samples
        r = simulate(sc, sample=int(i), seed=0)
        err = np.linalg.norm(r.states[:, :3] - r.position_reference, axis=1)
        rms.append(float(np.sqrt(np.mean(err[r.t > sc.trajectory.period_s] ** 2))))
    out = {"samples": n, "completed": int(ok.sum()),
           "diverged": int(np.sum(S.status_code != K.ST_OK)),
           "rms_position_m_first50": {"median": float(np.median(rms)), "max": float(np.max(rms))}}
    print(f"figure8 Monte-Carlo, {n} samples: {out}")
    return out


if __name__ == "__main__":
    raise SystemExit(main())
