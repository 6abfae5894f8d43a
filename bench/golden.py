"""Bit-identity of two source trees: capture the kernel's outputs on many configurations, compare.

    PYTHONPATH=OLD/src python bench/golden.py capture old.npz [--variants] [--set FIELD=VALUE]
    PYTHONPATH=NEW/src python bench/golden.py capture new.npz
    python bench/golden.py compare old.npz new.npz      # exit status 1 if any array differs

The configurations (21): sims 1-3, hover and sim3-uncertain; sim3 with every observer model and
structure and every anti-windup mode; pid, lqr and smc on sim1 and sim3. For each, one
``simulate`` (time, states, estimates, kappa, rotor speeds, commands, disturbance estimate,
Lyapunov function) and a batch of 37 copies of it (every summary array), then 300 sim3 flights
with gains uniform in [0.1, 5]^3 (seed 0): 278 arrays. ``--variants`` instead captures the plant
and reference variants (:func:`variant_configurations`: the rigid body on sim3 with no effect,
with each group of effects and with all of them, sensors included; waypoints; figure8 with and
without its sensors), the same arrays plus ``measured``. Compile the drivers first
(``adaptquad.kernels.compile_drivers``) to take the compilation out of the capture's time. A kernel
change that claims "the same results" is checked with this before it is committed.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

RECORDS = ("t", "states", "estimates", "kappa", "w_app", "u_cmd", "disturbance_estimate",
           "lyapunov")


def configurations() -> list[tuple[str, dict]]:
    cfgs = [(s, {}) for s in ("sim1", "sim2", "sim3", "hover", "sim3-uncertain")]
    for model in ("nominal", "estimate", "true"):
        for structure in ("two-gain", "paper"):
            cfgs.append(("sim3", {"observer.model": model, "observer.structure": structure}))
    for aw in ("none", "projection", "freeze", "both"):
        cfgs.append(("sim3", {"adaptation.antiwindup": aw}))
    for kind in ("pid", "lqr", "smc"):
        for sim in ("sim1", "sim3"):
            cfgs.append((sim, {"controller.kind": kind, "observer.compensate": False}))
    return cfgs


def variant_configurations() -> list[tuple[str, dict]]:
    rigid = {"plant.dynamics": "rigid-body", "initial.attitude_deg": [15.0, -10.0, 5.0]}
    lag_drag_wind = {"plant.tau_m_s": 0.03, "plant.drag_linear_N_s_m": [0.1, 0.1, 0.2],
                     "plant.drag_rotor_N_s2_m": 1e-4, "plant.wind_m_s": [2.0, 0.0, 0.0]}
    gusts = {"plant.turbulence_sigma_m_s": [0.4, 0.4, 0.2]}
    sensors = {"plant.sensor_position_noise_m": 0.005, "plant.sensor_velocity_noise_m_s": 0.02,
               "plant.sensor_angle_noise_rad": 0.005, "plant.sensor_rate_noise_rad_s": 0.01,
               "plant.sensor_angle_bias_rad": [0.01, -0.005, 0.0],
               "plant.sensor_delay_samples": 2, "plant.sensor_seed": 7}
    no_sensors = {f"plant.sensor_{f}": 0.0 for f in (
        "position_noise_m", "velocity_noise_m_s", "angle_noise_rad", "rate_noise_rad_s")}
    return [("sim3", rigid), ("sim3", {**rigid, **lag_drag_wind}),
            ("sim3", {**rigid, **lag_drag_wind, **gusts}), ("sim3", {**rigid, **sensors}),
            ("sim3", {**rigid, **lag_drag_wind, **gusts, **sensors}),
            ("waypoints", {}), ("figure8", {}),
            ("figure8", {**no_sensors, "plant.sensor_delay_samples": 0})]


def _summaries(S, prefix: str, out: dict) -> None:
    for f in dir(S):
        v = getattr(S, f)
        if not f.startswith("_") and isinstance(v, np.ndarray):
            out[f"{prefix}S.{f}"] = v


def capture(path: str, variants: bool = False, sets: dict | None = None) -> int:
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import build_params, set_gains, simulate, simulate_batch

    out: dict[str, np.ndarray] = {}
    cfgs = variant_configurations() if variants else configurations()
    records = (*RECORDS, "measured") if variants else RECORDS
    for i, (name, overrides) in enumerate(cfgs):
        overrides = {**overrides, **(sets or {})}
        sc = load_scenario(name).replace(**overrides) if overrides else load_scenario(name)
        r = simulate(sc)
        key = f"{i}:{name}:{overrides}:"
        for f in records:
            if getattr(r, f) is not None:  # (measured: None without sensors)
                out[key + f] = np.asarray(getattr(r, f))
        _summaries(simulate_batch(np.tile(build_params(sc), (37, 1)), sc), key, out)
    if not variants:
        sc = load_scenario("sim3").replace(**(sets or {}))
        P = np.tile(build_params(sc), (300, 1))
        set_gains(P, ["lambda", "gamma1", "k_d"],
                  np.random.default_rng(0).uniform(0.1, 5, (300, 3)))
        _summaries(simulate_batch(P, sc), "rand:", out)
    np.savez(path, **out)
    print(f"{len(out)} arrays -> {path}")
    return 0


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    bad = 0
    for k in a.files:
        if k not in b.files:
            print("missing", k)
            bad += 1
            continue
        x, y = a[k], b[k]
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
            d = np.nanmax(np.abs(x - y)) if x.shape == y.shape else "shape"
            print("DIFF", k, d)
            bad += 1
    bad += sum(1 for k in b.files if k not in a.files)
    print(f"{len(a.files)} compared, {bad} differ")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture")
    c.add_argument("out")
    c.add_argument("--variants", action="store_true",
                   help="the plant and reference variants instead (variant_configurations)")
    c.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="a scenario field for every configuration (repeatable; VALUE a string), "
                        "e.g. simulation.trig=libm")
    m = sub.add_parser("compare")
    m.add_argument("a")
    m.add_argument("b")
    args = ap.parse_args(argv)
    if args.cmd == "capture":
        return capture(args.out, args.variants,
                       dict(kv.split("=", 1) for kv in args.set))
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
